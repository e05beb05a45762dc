"""The independent numpy/scipy reference (a test oracle): the public name of
:mod:`beetlecal.testing.reference`."""

from .testing.reference import *  # noqa: F403
from .testing.reference import __all__  # noqa: F401
