"""The 15 parameters of the paper's accelerometer model (Sensors 2020, 20, 947, Eq. 8-10, Table 1)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import _core
from ._checks import _as_rows, _brief

__all__ = ["AccelParams", "PAPER_TRUE_PARAMS", "PAPER_BSAS_SETTINGS", "INVARIANT_NAMES"]

#: The parameter names in Table 1 order, from the core (``_core.PARAMETER_NAMES``).
_NAMES: tuple[str, ...] = tuple(_core.PARAMETER_NAMES)
#: Their units with raw data in pulses, from the core (``_core.PARAMETER_UNITS``).
_UNITS: tuple[str, ...] = tuple(_core.PARAMETER_UNITS)

#: The (S_axz, S_ayz), (S_axy, S_azy), (S_ayx, S_azx) pairs (indices into theta) whose sums are
#: observable, and the sums' names.
SYMMETRIC_PAIRS: tuple[tuple[int, int], ...] = tuple(_core.SYMMETRIC_PAIRS)
#: The names of the three observable sums of installation terms, in
#: :attr:`~beetlecal.AccelParams.symmetric_misalignment` order (the gauge leaves only these to the data).
#:
#: Examples
#: --------
#: >>> import beetlecal as bc
#: >>> from beetlecal import experiments as ex
#: >>> dict(zip(ex.SYMMETRIC_NAMES, bc.PAPER_TRUE_PARAMS.symmetric_misalignment.round(8).tolist()))
#: {'S_axz+S_ayz': 1.73e-05, 'S_axy+S_azy': 0.0009151, 'S_ayx+S_azx': -0.00038728}
SYMMETRIC_NAMES: tuple[str, ...] = tuple(f"{_NAMES[i]}+{_NAMES[j]}" for i, j in SYMMETRIC_PAIRS)

#: The quantities a rotation of the sensor frame leaves unchanged, in :meth:`AccelParams.invariants` order.
#:
#: Examples
#: --------
#: >>> import beetlecal as bc
#: >>> len(bc.INVARIANT_NAMES), bc.INVARIANT_NAMES[:3], bc.INVARIANT_NAMES[-3:]
#: (12, ('MMt_xx', 'MMt_yy', 'MMt_zz'), ('K2_ax', 'K2_ay', 'K2_az'))
#: >>> invariants = dict(zip(bc.INVARIANT_NAMES, bc.PAPER_TRUE_PARAMS.invariants().tolist()))
#: >>> round(invariants["K2_ax"], 6)
#: 0.003654
INVARIANT_NAMES = (
    "MMt_xx",
    "MMt_yy",
    "MMt_zz",
    "MMt_xy",
    "MMt_xz",
    "MMt_yz",
    "Kb_x",
    "Kb_y",
    "Kb_z",
    "K2_ax",
    "K2_ay",
    "K2_az",
)


_UPPER = ([0, 1, 2, 0, 0, 1], [0, 1, 2, 1, 2, 2])
#: Where S_axz, S_axy, S_ayz, S_ayx, S_azy, S_azx sit in Ta (rows, columns).
_CELLS = ([0, 0, 1, 1, 2, 2], [1, 2, 0, 2, 0, 1])


def _misalignment_matrix(theta: NDArray[np.float64]) -> NDArray[np.float64]:
    """Ta (Eq. 9) of parameter vectors ``theta``, shape (..., 15) -> (..., 3, 3)."""
    ta = np.empty(theta.shape[:-1] + (3, 3))
    ta[..., [0, 1, 2], [0, 1, 2]] = 1.0
    ta[..., _CELLS[0], _CELLS[1]] = theta[..., 6:12]
    return ta


def invariants_of(theta: NDArray[np.float64]) -> NDArray[np.float64]:
    """The 12 rotation invariants (:data:`INVARIANT_NAMES`) of parameter vectors ``theta``,
    shape (..., 15) -> (..., 12): the upper triangle of M M^T with M = diag(K) Ta, K*b0, K2."""
    theta = np.asarray(theta, dtype=np.float64)
    m = theta[..., 0:3, None] * _misalignment_matrix(theta)
    mmt = m @ np.swapaxes(m, -1, -2)
    return np.concatenate([mmt[..., _UPPER[0], _UPPER[1]], theta[..., 0:3] * theta[..., 3:6], theta[..., 12:15]], -1)


def _one_hot(index: list[int], size: int) -> NDArray[np.float64]:
    return np.eye(size)[index]


# For the Jacobian of (M M^T)_ij = K_i K_j (Ta Ta^T)_ij, row by row of the upper triangle (i, j):
# which K it holds (as i and as j), and whether the S term of each Ta cell (r, c) is in row i or j.
_ROW_I, _ROW_J = _one_hot(_UPPER[0], 3), _one_hot(_UPPER[1], 3)
_S_IN_I = (np.array(_UPPER[0])[:, None] == np.array(_CELLS[0])[None, :]).astype(float)
_S_IN_J = (np.array(_UPPER[1])[:, None] == np.array(_CELLS[0])[None, :]).astype(float)
# M_jc and M_ic for each row (i, j) of the triangle and each S cell's column c, as index pairs.
_J_C = (np.array(_UPPER[1])[:, None].repeat(6, 1), np.array(_CELLS[1])[None, :].repeat(6, 0))
_I_C = (np.array(_UPPER[0])[:, None].repeat(6, 1), np.array(_CELLS[1])[None, :].repeat(6, 0))
# d(K b0)_j/dK_j, d(K b0)_j/db_j, dK2_j/dK2_j: (row, column) pairs.
_DIAG_ROWS = [6, 7, 8, 6, 7, 8, 9, 10, 11]
_DIAG_COLS = [0, 1, 2, 3, 4, 5, 12, 13, 14]


def _invariant_jacobian(theta: NDArray[np.float64]) -> NDArray[np.float64]:
    """d invariants / d theta, (..., 12, 15) for theta of shape (..., 15), exactly:
    d(MM^T)_ij/dK_m = (delta_im K_j + delta_jm K_i) (Ta Ta^T)_ij,
    d(MM^T)_ij/dS_rc = delta_ir K_i M_jc + delta_jr K_j M_ic (S_rc the entry (r, c) of Ta),
    d(K b0)_j = b_j dK_j + K_j db_j, dK2 = 1."""
    theta = np.asarray(theta, dtype=np.float64)
    k = theta[..., 0:3]
    ta = _misalignment_matrix(theta)
    m = k[..., :, None] * ta
    i, j = _UPPER
    t_ij = (ta[..., i, :] * ta[..., j, :]).sum(-1)  # (Ta Ta^T)_ij, one per row of the triangle
    out = np.zeros(theta.shape[:-1] + (12, 15))
    out[..., 0:6, 0:3] = t_ij[..., :, None] * (k[..., j, None] * _ROW_I + k[..., i, None] * _ROW_J)
    out[..., 0:6, 6:12] = (
        _S_IN_I * k[..., i, None] * m[..., _J_C[0], _J_C[1]] + _S_IN_J * k[..., j, None] * m[..., _I_C[0], _I_C[1]]
    )
    out[..., _DIAG_ROWS, _DIAG_COLS] = np.concatenate([theta[..., 3:6], k, np.ones_like(k)], -1)
    return out


class AccelParams:
    """The paper's 15 calibration parameters (Table 1 order, Eq. 8-10).

    N = diag(K) (Ta A + b0) + diag(K2) A**2, with
    Ta = [[1, S_axz, S_axy], [S_ayz, 1, S_ayx], [S_azy, S_azx, 1]] (Eq. 9).

    Parameters
    ----------
    scale : array_like (3,)
        K_ax, K_ay, K_az, pulses/(m/s^2).
    bias : array_like (3,)
        b_x0, b_y0, b_z0, m/s^2.
    misalignment : array_like (6,)
        S_axz, S_axy, S_ayz, S_ayx, S_azy, S_azx, dimensionless. Only the symmetric sums
        S_axz+S_ayz, S_axy+S_azy, S_ayx+S_azx are observable from |A|.
    nonlinear : array_like (3,)
        K2_ax, K2_ay, K2_az, pulses/(m/s^2)^2.

    Examples
    --------
    >>> import numpy as np
    >>> import beetlecal as bc
    >>> p = bc.AccelParams(scale=[700.0, 710.0, 690.0], bias=[0.01, -0.02, 0.03],
    ...                    misalignment=[1e-4, 0, 2e-4, 0, 0, -1e-4])
    >>> p.to_array().shape, bc.AccelParams.NAMES[:3]
    ((15,), ('K_ax', 'K_ay', 'K_az'))
    >>> A = 9.80665 * bc.positions(45)            # specific force at the 24 positions (m/s^2)
    >>> N = p.forward(A)                          # raw pulses, Eq. (10)
    >>> bool(np.allclose(p.inverse(N), A, rtol=0, atol=1e-12))   # the exact inverse
    True
    >>> p.symmetric_misalignment.round(9).tolist()    # the observable sums S_axz+S_ayz, ...
    [0.0003, 0.0, -0.0001]
    >>> p.invariants().shape                      # what a rotation of the frame leaves unchanged
    (12,)
    >>> bc.AccelParams.from_dict(p.to_dict()) == p
    True
    """

    NAMES = _NAMES
    UNITS = _UNITS

    def __init__(
        self, scale: ArrayLike, bias: ArrayLike, misalignment: ArrayLike = (0.0,) * 6, nonlinear: ArrayLike = (0.0,) * 3
    ) -> None:
        parts = {"scale": (scale, 3), "bias": (bias, 3), "misalignment": (misalignment, 6), "nonlinear": (nonlinear, 3)}
        arrays = []
        for name, (value, size) in parts.items():
            try:
                array = np.array(value, dtype=np.float64).reshape(-1)
            except (TypeError, ValueError) as exc:
                raise TypeError(f"{name}: got {value!r}, expected {size} real numbers") from exc
            if array.size != size:
                raise ValueError(f"{name}: got {array.size} values, expected {size}")
            if not np.all(np.isfinite(array)):
                raise ValueError(f"{name}: got {array.tolist()}, expected finite values")
            arrays.append(array)
        self._theta = np.concatenate(arrays)
        self._theta.setflags(write=False)
        zero = [_NAMES[j] for j in range(3) if self._theta[j] == 0.0]
        if zero:
            raise ValueError(f"scale: got {', '.join(z + ' = 0' for z in zero)}, expected non-zero scale factors")
        det = float(np.linalg.det(self.Ta))
        if abs(det) < 1e-9:
            raise ValueError(
                f"misalignment: got a matrix Ta with determinant {det:.3e}, expected an invertible Ta (|det| >= 1e-9)"
            )

    # -- conversions -------------------------------------------------------------------------
    @classmethod
    def from_array(cls, theta: ArrayLike) -> AccelParams:
        """From 15 values in Table 1 order."""
        try:
            array = np.array(theta, dtype=np.float64).reshape(-1)
        except (TypeError, ValueError) as exc:
            raise TypeError(
                f"theta: got {_brief(theta)}, expected 15 real numbers in the order {', '.join(_NAMES)}"
            ) from exc
        if array.size != 15:
            raise ValueError(f"theta: got {array.size} values, expected 15 in the order {', '.join(_NAMES)}")
        try:
            return cls(array[0:3], array[3:6], array[6:12], array[12:15])
        except ValueError as exc:  # the constructor names its part (scale, ...): theta is what was given
            raise ValueError(f"theta: {exc}") from None

    @classmethod
    def _from_core(cls, theta: NDArray[np.float64]) -> AccelParams:
        """From 15 values the native core has already validated (a calibration's answer): the
        checks of the constructor are not repeated."""
        params = cls.__new__(cls)
        params._theta = np.array(theta, dtype=np.float64).reshape(15)
        params._theta.setflags(write=False)
        return params

    def to_array(self) -> NDArray[np.float64]:
        """The 15 values in Table 1 order (a copy)."""
        return self._theta.copy()

    def to_dict(self) -> dict[str, float]:
        """{name: value} in Table 1 order, for JSON."""
        return {name: float(v) for name, v in zip(_NAMES, self._theta, strict=True)}

    @classmethod
    def from_dict(cls, values: Mapping[str, Any]) -> AccelParams:
        """From {name: value} with all 15 names (as :meth:`to_dict` writes)."""
        if not isinstance(values, Mapping):
            raise TypeError(f"params: got {type(values).__name__}, expected a mapping of names to numbers")
        missing = [n for n in _NAMES if n not in values]
        unknown = [k for k in values if k not in _NAMES]
        if missing or unknown:
            raise ValueError(f"params: missing {missing}, unknown {unknown}; expected exactly the names {list(_NAMES)}")
        numbers = []
        for name in _NAMES:
            value = values[name]
            try:
                if isinstance(value, (str, bytes, bool, np.bool_)):
                    raise TypeError
                numbers.append(float(value))
            except (TypeError, ValueError):
                raise TypeError(f"{name}: got {_brief(value)}, expected a real number") from None
        return cls.from_array(numbers)

    # -- parts -------------------------------------------------------------------------------
    @property
    def scale(self) -> NDArray[np.float64]:
        return self._theta[0:3].copy()

    @property
    def bias(self) -> NDArray[np.float64]:
        return self._theta[3:6].copy()

    @property
    def misalignment(self) -> NDArray[np.float64]:
        return self._theta[6:12].copy()

    @property
    def nonlinear(self) -> NDArray[np.float64]:
        return self._theta[12:15].copy()

    @property
    def Ta(self) -> NDArray[np.float64]:
        """The installation-error matrix Ta of Eq. (9)."""
        return _misalignment_matrix(self._theta)

    @property
    def symmetric_misalignment(self) -> NDArray[np.float64]:
        """The observable sums S_axz+S_ayz, S_axy+S_azy, S_ayx+S_azx (:data:`SYMMETRIC_NAMES`)."""
        return np.array([self._theta[i] + self._theta[j] for i, j in SYMMETRIC_PAIRS])

    def invariants(self) -> NDArray[np.float64]:
        """The 12 quantities a rotation of the sensor frame leaves unchanged (:data:`INVARIANT_NAMES`):
        the upper triangle of M M^T with M = diag(K) Ta (xx, yy, zz, xy, xz, yz), K*b0 (pulses) and K2.
        Compare fits on these, never on the six S terms one by one."""
        return invariants_of(self._theta)

    # -- model -------------------------------------------------------------------------------
    def forward(self, A: ArrayLike) -> NDArray[np.float64]:
        """Raw output N (pulses), shape (n, 3), for specific force A (m/s^2), Eq. (10), noise-free."""
        return _core.forward(self._theta, _as_rows(A, "A"))

    def inverse(self, N: ArrayLike) -> NDArray[np.float64]:
        """Specific force A from raw output N, the implicit Eq. (10) solved exactly (to about 1e-14
        relative) rather than by Eq. (14)'s approximation. ValueError if it does not converge."""
        return _core.inverse(self._theta, _as_rows(N, "N"))

    # -- comparisons -------------------------------------------------------------------------
    def isclose(self, other: AccelParams, *, rtol: float = 1e-9, atol: float = 0.0) -> bool:
        """True when every parameter agrees within rtol/atol."""
        if not isinstance(other, AccelParams):
            raise TypeError(f"other: got {type(other).__name__}, expected an AccelParams")
        return bool(np.allclose(self._theta, other._theta, rtol=rtol, atol=atol))

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, AccelParams):
            return NotImplemented
        return self.isclose(other, rtol=1e-12, atol=1e-300)

    __hash__ = None  # type: ignore[assignment]

    def __reduce__(self) -> tuple:
        return (AccelParams.from_array, (self._theta.copy(),))

    def __repr__(self) -> str:
        lines = ["AccelParams("]
        for name, value, unit in zip(_NAMES, self._theta, _UNITS, strict=True):
            lines.append(f"  {name:<6} = {value: .9g}{' ' + unit if unit else ''}")
        return "\n".join(lines) + "\n)"


#: The true parameters of the paper's simulations, Table 1 (the core's ``PAPER_TABLE_1``).
#:
#: Examples
#: --------
#: >>> import beetlecal as bc
#: >>> bc.PAPER_TRUE_PARAMS.scale  # K_ax, K_ay, K_az, pulses/(m/s^2)
#: array([-734.949141, -738.738914, -714.409875])
#: >>> raw = bc.simulate_static(bc.PAPER_TRUE_PARAMS, bc.positions(45), noise=10e-6, seed=0)
#: >>> raw.shape  # the raw outputs of the paper's 24 positions
#: (24, 3)
PAPER_TRUE_PARAMS = AccelParams.from_array(_core.PAPER_TABLE_1)

#: The BSAS settings of the paper's Table 2 (s_0 = d_0 from Sec. 4.1), as Bsas keywords: the
#: core's defaults (``_core.BSAS_DEFAULTS``).
#:
#: Examples
#: --------
#: >>> import beetlecal as bc
#: >>> bc.PAPER_BSAS_SETTINGS["beetles"], bc.PAPER_BSAS_SETTINGS["max_iter"]
#: (10, 300)
#: >>> bc.Bsas(**{**bc.PAPER_BSAS_SETTINGS, "beetles": 6}).beetles  # Table 2 with one setting changed
#: 6
PAPER_BSAS_SETTINGS: dict[str, Any] = dict(_core.BSAS_DEFAULTS)
