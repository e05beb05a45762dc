"""The BAS and BSAS optimizers (Sensors 2020, 20, 947, Sec. 2, Algorithms 1 and 2).

BAS: Jiang & Li, "BAS: Beetle Antennae Search Algorithm for Optimization Problems",
arXiv:1710.10724 (2017). BSAS: Wang & Chen, "Beetle Swarm Antenna Search Algorithm for
Optimization Problems", arXiv:1807.10470 (2018). The search loop runs in Rust.
"""

from __future__ import annotations

import enum
from collections.abc import Callable, Mapping
from typing import Any, cast

import numpy as np
from numpy.typing import ArrayLike

from . import _core
from ._checks import _brief, _float_vector, _integer, _real, _seed

__all__ = ["Bas", "Bsas", "OptimizeResult", "Status"]

#: Table 2's settings (the core's defaults), the defaults of :class:`Bas` and :class:`Bsas`.
_BSAS = _core.BSAS_DEFAULTS

#: Why a run ended: ``OptimizeResult.status``, with the core's codes and names.
# Made from the core's list (not retyped), so mypy cannot see the members.
Status = enum.IntEnum(  # type: ignore[misc]
    "Status", [(name, code) for name, code, _, _ in _core.STATUSES], module=__name__
)
Status.__doc__ = (
    "Why a run ended (``OptimizeResult.status``), as scipy's optimizers say it: "
    + "; ".join(f"{code} {name} ({message}; success={success})" for name, code, success, message in _core.STATUSES)
    + (
        "\n\nExamples\n--------\n>>> import beetlecal as bc\n>>> bc.Status(3).name, bc.Status.STEP_CONVERGED == 3\n"
        "('STEP_CONVERGED', True)\n"
    )
)


class _AttrDict(dict):
    """A dict whose keys are also attributes (the results of scipy.optimize, and ours)."""

    def __getattr__(self, name: str) -> Any:
        try:
            return self[name]
        except KeyError as exc:
            raise AttributeError(name) from exc

    def __dir__(self) -> list[str]:
        return list(self.keys())


class OptimizeResult(_AttrDict):
    """The result of a minimisation, with scipy's names.

    Attributes
    ----------
    x : ndarray
        Best position found (x_best).
    fun : float
        Its cost (f_best).
    nit : int
        Iterations done.
    nfev : int
        Objective evaluations, antennae included (1 + 3 m per iteration).
    success : bool
        As scipy's optimizers: False when the iteration budget ``max_iter`` ended the run (BAS
        and BSAS have no evaluation budget of their own: ``max_iter`` fixes it), True when the
        target was reached, step and antenna reached their resolution, or the callback raised
        ``StopIteration``.
    status : int
        A :class:`Status`: 1 ``MAX_ITERATIONS`` (success False), 2 ``TARGET_REACHED``,
        3 ``STEP_CONVERGED`` (step and antenna at their resolution), 4 ``STOPPED`` (the callback).
    message : str
        Says which, in words.
    history : ndarray
        Best cost after each iteration, f(x0) first (length nit + 1), non-increasing.

    Examples
    --------
    >>> import numpy as np
    >>> import beetlecal as bc
    >>> res = bc.Bsas(seed=0).minimize(lambda x: float(np.sum(x**2)), np.ones(3))
    >>> res.success, int(res.status), res.nfev == 1 + 3 * 10 * res.nit   # max_iter ended it: no success
    (False, 1, True)
    >>> len(res.history) == res.nit + 1 and bool(np.all(np.diff(res.history) <= 0))
    True
    >>> res["fun"] == res.fun      # a dict whose keys are also attributes, as scipy's
    True
    """

    __setattr__ = dict.__setitem__  # type: ignore[assignment]
    __delattr__ = dict.__delitem__  # type: ignore[assignment]

    def __repr__(self) -> str:
        if not self:
            return "OptimizeResult()"
        width = max(map(len, self.keys())) + 1
        lines = []
        for key, value in self.items():
            text = np.array2string(value, threshold=8, precision=6) if isinstance(value, np.ndarray) else repr(value)
            lines.append(f"{key.rjust(width)}: {text}")
        return "\n".join(lines)

    def __reduce__(self) -> tuple:
        return (OptimizeResult, (dict(self),))


def _wrap_callback(callback: Any) -> Callable[[Any], Any] | None:
    """A user's ``callback(OptimizeResult)`` as the core calls it (with a progress dict); None
    stays None. TypeError for a callback that is not callable."""
    if callback is None:
        return None
    if not callable(callback):
        raise TypeError(f"callback: got {type(callback).__name__}, expected a callable or None")

    def wrapped(progress: dict) -> Any:
        return callback(OptimizeResult(progress))

    return wrapped


class _Beetle:
    """What BAS and BSAS share: validated settings, minimize, pickling, repr."""

    _method = ""
    _fields: tuple[str, ...] = ()

    def __init__(self, **settings: Any) -> None:
        for key in ("max_iter", "beetles", "n_st"):
            if key in settings:
                least = 1 if key == "beetles" else 0
                value = _integer(settings[key], key, least, f"an integer >= {least}")
                if value >= 2**64:  # the core counts in 64 bits
                    raise ValueError(f"{key}: got {value}, expected an integer in [{least}, 2**64)")
                settings[key] = value
        for key, value in settings.items():
            if key not in ("max_iter", "beetles", "n_st", "seed"):
                if not isinstance(value, (int, float, np.integer, np.floating)):  # not a Decimal or an array
                    raise TypeError(f"{key}: got {_brief(value)}, expected a real number")
                settings[key] = _real(value, key, "a real number")
        seed = settings.pop("seed")
        if seed is not None:
            _seed(seed)
        _core.check_optimizer(cast(Any, self._method), cast(Any, settings))
        self._settings = settings
        self.seed: int | None = seed

    @property
    def settings(self) -> dict[str, Any]:
        """The settings (without the seed), as keyword arguments of the constructor."""
        return dict(self._settings)

    def __getattr__(self, name: str) -> Any:
        settings = self.__dict__.get("_settings", {})
        if name in settings:
            return settings[name]
        raise AttributeError(name)

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={self._settings[k]!r}" for k in self._fields)
        return f"{type(self).__name__}({args}, seed={self.seed!r})"

    def __eq__(self, other: object) -> bool:
        return type(other) is type(self) and other._settings == self._settings and other.seed == self.seed  # type: ignore[attr-defined]

    def __reduce__(self) -> tuple:
        return (_rebuild, (type(self), self._settings, self.seed))

    def minimize(
        self,
        fun: Callable[..., Any],
        x0: ArrayLike,
        *,
        bounds: tuple[ArrayLike, ArrayLike] | None = None,
        scale: ArrayLike | None = None,
        vectorized: bool = False,
        callback: Callable[[OptimizeResult], Any] | None = None,
        target: float | None = None,
    ) -> OptimizeResult:
        """Minimise ``fun`` from ``x0``.

        Parameters
        ----------
        fun : callable
            ``fun(x) -> float`` for x of shape (n,); with ``vectorized=True``,
            ``fun(X) -> (k,)`` for X of shape (k, n): all antennae of an iteration in one call,
            the new positions in a second. A non-finite value counts as worse than any finite one.
        x0 : array_like, shape (n,)
            Start point; ``fun(x0)`` must be finite.
        bounds : (lower, upper), optional
            Arrays of shape (n,) with lower <= upper (+-inf allowed); every antenna and position
            is clipped into the box.
        scale : array_like, shape (n,), optional
            The search runs on u with x = x0 + scale * u, so the step s and antenna d are in units
            of ``scale``: parameters of very different magnitudes share one step size.
        vectorized : bool
            See ``fun``. The same seed gives the same result either way.
        callback : callable, optional
            ``callback(result_so_far)`` after each iteration, with ``x``, ``fun``, ``nit``,
            ``nfev``, ``step``, ``antenna``. Raising ``StopIteration`` ends the run as a success
            (status 4); any other exception propagates unchanged.
        target : float, optional
            Stop once the best cost is at or below it.

        Returns
        -------
        OptimizeResult
            ``success`` is False when ``max_iter`` ended the run (see :class:`Status`).

        Examples
        --------
        >>> import numpy as np
        >>> import beetlecal as bc
        >>> sphere = lambda x: float(np.sum((x - 1.0) ** 2))
        >>> res = bc.Bsas(seed=1).minimize(sphere, np.zeros(2), bounds=([-5, -5], [5, 5]))
        >>> bool(res.fun < 1e-6), np.round(res.x, 3)
        (True, array([1., 1.]))

        Vectorized: ``fun`` gets all the antennae of an iteration at once, same result.

        >>> batch = lambda X: np.sum((X - 1.0) ** 2, axis=1)
        >>> same = bc.Bsas(seed=1).minimize(batch, np.zeros(2), bounds=([-5, -5], [5, 5]), vectorized=True)
        >>> bool(np.array_equal(same.x, res.x))
        True
        """
        if not callable(fun):
            raise TypeError(f"fun: got {type(fun).__name__}, expected a callable")
        wrapped = _wrap_callback(callback)
        x = _float_vector(x0, "x0")
        lower = upper = None
        if bounds is not None:
            if isinstance(bounds, (str, bytes, Mapping)):
                raise TypeError(f"bounds: got {type(bounds).__name__}, expected (lower, upper)")
            try:
                pair = list(bounds)
            except TypeError:  # not iterable: a number, None inside, a 0-d array...
                raise TypeError(f"bounds: got {type(bounds).__name__}, expected (lower, upper)") from None
            if len(pair) != 2:
                raise ValueError(f"bounds: got {len(pair)} items, expected (lower, upper)")
            lower = _float_vector(pair[0], "bounds lower", x.size).tolist()
            upper = _float_vector(pair[1], "bounds upper", x.size).tolist()
        scale_list = None if scale is None else _float_vector(scale, "scale", x.size).tolist()
        if target is not None:
            if not isinstance(target, (int, float, np.integer, np.floating)):
                raise TypeError(f"target: got {_brief(target)}, expected None or a real number")
            target = _real(target, "target", "None or a real number")
            if np.isnan(target):
                raise ValueError("target: got nan, expected None or a number (the run stops once f_best <= target)")
        result = _core.minimize(
            cast(Any, self._method),
            cast(Any, self._settings),
            _refusing_bools(fun, bool(vectorized)),
            x.tolist(),
            lower,
            upper,
            scale_list,
            bool(vectorized),
            wrapped,
            target,
            _seed(self.seed),
        )
        return OptimizeResult({**result, "status": Status(result["status"])})


def _refusing_bools(fun: Callable[..., Any], vectorized: bool) -> Callable[..., Any]:
    """``fun`` with its answers checked for bools: True is a comparison, not a cost of 1.0 (the
    core takes any real number, and a bool converts to one)."""

    def scalar(x: Any) -> Any:
        value = fun(x)
        if isinstance(value, (bool, np.bool_)):
            # ValueError, as the core answers any other value that is not a real number.
            raise ValueError(f"fun: returned {value!r}, expected a real number (a bool is not a cost)")  # noqa: TRY004
        return value

    def batch(xs: Any) -> Any:
        values = fun(xs)
        if (
            isinstance(values, (bool, np.bool_))
            or getattr(values, "dtype", None) == np.bool_
            or (isinstance(values, (list, tuple)) and any(isinstance(v, (bool, np.bool_)) for v in values))
        ):
            raise ValueError(
                "fun: with vectorized=True it returned booleans, expected an array of real numbers "
                "(a bool is not a cost)"
            )
        return values

    return batch if vectorized else scalar


def _named(fields: tuple[str, ...], arguments: dict[str, Any]) -> dict[str, Any]:
    """The settings among a constructor's arguments: the signatures stay explicit (help, stubs,
    editors) while the list of fields is written once, in ``_fields``."""
    return {name: arguments[name] for name in fields}


def _rebuild(cls: type, settings: dict, seed: int | None) -> _Beetle:
    return cls(**settings, seed=seed)


class Bas(_Beetle):
    """Beetle Antennae Search (Algorithm 1 of Sensors 2020, 20, 947; Jiang & Li 2017).

    One beetle. Each iteration it draws a direction uniform on the sphere (Eq. 1), smells the
    objective at x +- d*dir (Eq. 2-3) and moves x - s*dir*sign(f(x_r) - f(x_l)) (Eq. 5), whether or
    not that improves; the best point seen is kept, and step and antenna shrink every iteration
    (Eq. 4, 6). Three evaluations per iteration. Defaults: the paper's Table 2 and Sec. 4.1.

    Parameters
    ----------
    step : float
        Initial step s (> 0).
    step_decay : float
        c_s in (0, 1): s <- c_s s + s_0 (Eq. 6).
    antenna : float
        Initial antenna length (search distance) d (> 0).
    antenna_decay : float
        c_d in (0, 1): d <- c_d d + d_0 (Eq. 4).
    min_step, min_antenna : float
        The resolutions s_0 and d_0 of Eq. (4) and (6) (>= 0).
    max_iter : int
        k_max, the iteration budget (>= 0).
    seed : int or None
        The same seed gives a bit-identical run; None draws a fresh one from the OS every call.

    Examples
    --------
    >>> import numpy as np
    >>> import beetlecal as bc
    >>> opt = bc.Bas(seed=1, max_iter=500)
    >>> res = opt.minimize(lambda x: float(np.sum((x - 1.0) ** 2)), np.zeros(2))
    >>> int(res.status), res.message             # it stopped before max_iter: the step shrank to nothing
    (3, 'step and antenna reached their minimum resolution')
    >>> res.nfev == 1 + 3 * res.nit, bool(res.fun < 1e-3)     # three evaluations per iteration
    (True, True)
    """

    _method = "bas"
    _fields = ("step", "step_decay", "antenna", "antenna_decay", "min_step", "min_antenna", "max_iter")

    def __init__(
        self,
        *,
        step: float = _BSAS["step"],
        step_decay: float = _BSAS["step_decay"],
        antenna: float = _BSAS["antenna"],
        antenna_decay: float = _BSAS["antenna_decay"],
        min_step: float = _BSAS["min_step"],
        min_antenna: float = _BSAS["min_antenna"],
        max_iter: int = _BSAS["max_iter"],
        seed: int | None = None,
    ) -> None:
        super().__init__(**_named(self._fields, locals()), seed=seed)


class Bsas(_Beetle):
    """Beetle Swarm Antenna Search (Algorithm 2 of Sensors 2020, 20, 947; Wang & Chen 2018).

    Each iteration all m beetles start from the current chosen position (always the best so
    far) and search as BAS does (Eq. 7). If M >= 1 beetles improve on the best, with probability
    p_pos the best of them is taken, otherwise one of the M at random. If none improves, step and
    antenna shrink (Eq. 4, 6) with probability p_st, or for certain once more than n_st searches
    in a row have failed without a shrink; the count restarts after a shrink or a success.
    3 m evaluations per iteration. Defaults: the paper's Table 2 and Sec. 4.1.

    Parameters
    ----------
    beetles : int
        Number of beetles m (>= 1).
    p_pos : float
        Position-update probability p_pos in [0, 1].
    p_st : float
        Step-update probability p_st in [0, 1].
    n_st : int
        Maximum number of invalid searches n_st (>= 0).
    step, step_decay, antenna, antenna_decay, min_step, min_antenna, max_iter, seed
        As for :class:`Bas` (s, c_s, d, c_d, s_0, d_0, k_max).

    Examples
    --------
    >>> import numpy as np
    >>> import beetlecal as bc
    >>> bc.Bsas() == bc.Bsas(**bc.PAPER_BSAS_SETTINGS)      # the defaults are Table 2's
    True
    >>> res = bc.Bsas(seed=1).minimize(lambda x: float(np.sum((x - 1.0) ** 2)), np.zeros(2))
    >>> bool(res.fun < 1e-6), res.message
    (True, 'maximum number of iterations reached...')
    """

    _method = "bsas"
    _fields = ("beetles", "p_pos", "p_st", "n_st") + Bas._fields

    def __init__(
        self,
        *,
        beetles: int = _BSAS["beetles"],
        p_pos: float = _BSAS["p_pos"],
        p_st: float = _BSAS["p_st"],
        n_st: int = _BSAS["n_st"],
        step: float = _BSAS["step"],
        step_decay: float = _BSAS["step_decay"],
        antenna: float = _BSAS["antenna"],
        antenna_decay: float = _BSAS["antenna_decay"],
        min_step: float = _BSAS["min_step"],
        min_antenna: float = _BSAS["min_antenna"],
        max_iter: int = _BSAS["max_iter"],
        seed: int | None = None,
    ) -> None:
        super().__init__(**_named(self._fields, locals()), seed=seed)
