"""The paper's experiments (Sec. 4-5): the public name of :mod:`beetlecal.paper.experiments`."""

from .paper.experiments import *  # noqa: F403
from .paper.experiments import __all__  # noqa: F401
