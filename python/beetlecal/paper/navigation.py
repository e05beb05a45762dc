"""Static strapdown-INS navigation error caused by accelerometer mis-calibration.

This is the Sec. 5.2 experiment of Sensors 2020, 20, 947 (5 h static navigation,
positioning error of Eq. 23, Table 6) reproduced *in simulation*: a strapdown
INS sits still on the ground while its accelerometer triad, which really
behaves like the ``truth`` calibration, is compensated with the ``estimate``
calibration.  The difference shows up as a constant specific-force error that
drives the classic INS error equations; the horizontal position error is
reported in metres and nautical miles.

The error dynamics are plain numpy (scipy is used for the matrix exponential
when it is importable, with an equivalent numpy fallback).  The sensor's output
comes from the core's forward model (``AccelParams.forward``); only the
*difference* of two inverses (:func:`_accel_error`) is solved here, by Newton on
parameter differences, which the core's inverse cannot give without
cancellation.

Conventions
-----------
* Parameter vector (15 values, paper order)::

      K_ax K_ay K_az | b_x0 b_y0 b_z0 | S_axz S_axy S_ayz | S_ayx S_azy S_azx | K2_ax K2_ay K2_az

  with the model (paper Eq. 10)::

      N = diag(K) (Ta A + b0) + diag(K2) A**2
      Ta = [[1, S_axz, S_axy], [S_ayz, 1, S_ayx], [S_azy, S_azx, 1]]

  ``A`` is specific force in m/s^2 (body frame), ``N`` the raw output in the
  sensor's units (pulses).  The S terms are treated as dimensionless small
  angles (radians), exactly as they enter Ta.
* Navigation frame: local level **NED** (x north, y east, z down).
* Body frame: x forward, y right, z down (FRD); with ``attitude=(0, 0, 0)`` the
  body axes coincide with north, east, down.
* ``attitude = (roll, pitch, yaw)`` in degrees, aerospace Z-Y-X Euler sequence:
  ``C_b^n = Rz(yaw) @ Ry(pitch) @ Rx(roll)``; yaw is heading clockwise from north.
* Specific force at rest points **up**: ``f^n = (0, 0, -g)`` in NED, so a level
  sensor's z axis reads about ``-g``.
* Earth: sphere of radius ``R = 6 371 000 m`` (Eq. 23 uses a single "radius of
  earth"), rotation rate ``7.292115e-5 rad/s``; gravity magnitude from the
  WGS-84 Somigliana normal-gravity formula at the latitude (sea level) unless
  ``g`` is given.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .. import _core
from .._checks import _brief, _finite, _num, _vector3
from .._imports import optional_import
from ..model import _theta
from ..params import _misalignment_matrix

__all__ = ["NavigationResult", "static_navigation"]

#: Mean Earth radius used for the Schuler loop and Eq. 23 [m].
EARTH_RADIUS_M = 6_371_000.0
#: Earth rotation rate (WGS-84) [rad/s], the core's (the gyroscope's Earth-rate bias uses it too).
EARTH_RATE = float(_core.EARTH_RATE)
#: One international nautical mile [m].
NAUTICAL_MILE_M = 1852.0

_MAX_STEPS = 10_000_000

# WGS-84 Somigliana constants.
_GE = 9.7803253359
_SOMIGLIANA_K = 0.00193185265241
_E2 = 0.00669437999013

# Indices of the 7-state horizontal error model.
_DLAT, _DLON, _DVN, _DVE, _PHN, _PHE, _PHD = range(7)


def normal_gravity(latitude_deg: float) -> float:
    """WGS-84 Somigliana normal gravity at sea level [m/s^2]."""
    s2 = math.sin(math.radians(latitude_deg)) ** 2
    return _GE * (1.0 + _SOMIGLIANA_K * s2) / math.sqrt(1.0 - _E2 * s2)


# --------------------------------------------------------------------------
# Calibration model (private, self-contained)
# --------------------------------------------------------------------------


def _split(p: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Return K (3,), b0 (3,), Ta (3, 3), K2 (3,) from a 15-vector."""
    return p[0:3], p[3:6], _misalignment_matrix(p), p[12:15]


def _accel_error(truth: np.ndarray, estimate: np.ndarray, f: np.ndarray, *, tol: float = 1e-15) -> np.ndarray:
    """``f_hat - f`` where ``f_hat = inverse(estimate, forward(truth, f))``.

    Newton on the estimate's model, as the core's inverse, but written for the increment
    ``d = f_hat - f`` and with the residual ``forward(truth, f) -
    forward(estimate, f)`` formed from parameter *differences*.  That avoids the
    cancellation of two ~1e3-pulse numbers (and of ``f_hat - f``), so the error
    is accurate to a few ulp of itself and exactly zero when the two parameter
    sets are identical.
    """
    kt, bt, tt, k2t = _split(truth)
    ke, be, te, k2e = _split(estimate)
    # forward(t, f) - forward(e, f), term by term.
    r = (kt - ke) * (tt @ f + bt) + ke * ((tt - te) @ f + (bt - be)) + (k2t - k2e) * f * f
    if not np.any(r):
        return np.zeros(3)
    kte = ke[:, None] * te
    d = np.zeros(3)
    for _ in range(60):
        # forward(e, f + d) - forward(e, f) - r
        res = kte @ d + k2e * d * (2.0 * f + d) - r
        jac = kte + np.diag(2.0 * k2e * (f + d))
        try:
            step = np.linalg.solve(jac, res)
        except np.linalg.LinAlgError as exc:
            raise ValueError("estimate calibration model Jacobian is singular") from exc
        d = d - step
        if np.max(np.abs(step)) <= tol * np.max(np.abs(d)):
            return d
    # Converged to round-off level but oscillating in the last ulp?
    if np.max(np.abs(step)) <= 1e-12 * np.max(np.abs(d)):
        return d
    raise ValueError("Newton inverse of the calibration model did not converge")


# --------------------------------------------------------------------------
# Geometry and error dynamics
# --------------------------------------------------------------------------


def _dcm_body_to_nav(roll_deg: float, pitch_deg: float, yaw_deg: float) -> np.ndarray:
    """``C_b^n = Rz(yaw) Ry(pitch) Rx(roll)`` (NED nav frame, FRD body frame)."""
    r, p, y = np.radians([roll_deg, pitch_deg, yaw_deg])
    cr, sr = math.cos(r), math.sin(r)
    cp, sp = math.cos(p), math.sin(p)
    cy, sy = math.cos(y), math.sin(y)
    return np.array(
        [
            [cp * cy, -cr * sy + sr * sp * cy, sr * sy + cr * sp * cy],
            [cp * sy, cr * cy + sr * sp * sy, -sr * cy + cr * sp * sy],
            [-sp, sr * cp, cr * cp],
        ]
    )


def _error_matrix(lat_rad: float, g: float, radius: float) -> np.ndarray:
    """System matrix F of the stationary 7-state phi-angle error model (NED).

    State ``x = [dL, dlambda, dV_N, dV_E, phi_N, phi_E, phi_D]``::

        dL'     =  dV_N / R
        dlambda' =  dV_E / (R cos L)
        dV_N'   =  g phi_E - 2 W sinL dV_E            + df_N
        dV_E'   = -g phi_N + 2 W sinL dV_N            + df_E
        phi_N'  = -W sinL dL + dV_E / R - W sinL phi_E            - eps_N
        phi_E'  = -dV_N / R + W sinL phi_N + W cosL phi_D         - eps_E
        phi_D'  = -W cosL dL - dV_E tanL / R - W cosL phi_E       - eps_D
    """
    w = EARTH_RATE
    sl, cl = math.sin(lat_rad), math.cos(lat_rad)
    f = np.zeros((7, 7))
    f[_DLAT, _DVN] = 1.0 / radius
    f[_DLON, _DVE] = 1.0 / (radius * cl)
    f[_DVN, _DVE] = -2.0 * w * sl
    f[_DVN, _PHE] = g
    f[_DVE, _DVN] = 2.0 * w * sl
    f[_DVE, _PHN] = -g
    f[_PHN, _DLAT] = -w * sl
    f[_PHN, _DVE] = 1.0 / radius
    f[_PHN, _PHE] = -w * sl
    f[_PHE, _DVN] = -1.0 / radius
    f[_PHE, _PHN] = w * sl
    f[_PHE, _PHD] = w * cl
    f[_PHD, _DLAT] = -w * cl
    f[_PHD, _DVE] = -math.tan(lat_rad) / radius
    f[_PHD, _PHE] = -w * cl
    return f


def _expm_numpy(a: np.ndarray) -> np.ndarray:
    """Matrix exponential by scaling and squaring with a Taylor series."""
    norm = float(np.max(np.sum(np.abs(a), axis=1))) if a.size else 0.0
    s = max(0, int(math.ceil(math.log2(norm / 0.25)))) if norm > 0.25 else 0
    b = a / (2.0**s)
    result = np.eye(a.shape[0])
    term = np.eye(a.shape[0])
    for j in range(1, 30):
        term = term @ b / j
        result = result + term
        if np.max(np.abs(term)) <= 1e-18 * np.max(np.abs(result)):
            break
    for _ in range(s):
        result = result @ result
    return result


def _expm(a: np.ndarray) -> np.ndarray:
    linalg = optional_import("scipy.linalg")
    if linalg is None:  # pragma: no cover - exercised via _expm_numpy directly
        return _expm_numpy(a)
    return np.asarray(linalg.expm(a))


# --------------------------------------------------------------------------
# Input handling
# --------------------------------------------------------------------------


def _as_params(value: Any, name: str) -> np.ndarray:
    """15 parameters of a plausible sensor (finite, non-zero scale factors, invertible Ta), from an
    AccelParams, an AccelCalibration or 15 values in Table 1 order (or any object with
    ``to_array()`` giving them)."""
    if not hasattr(value, "params") and hasattr(value, "to_array"):
        value = value.to_array()
    return _theta(value, name).copy()


def _in_range(value: Any, name: str, expected: str, low: float, high: float) -> float:
    """A finite number in the open interval (low, high)."""
    x = _finite(value, name, expected)
    if not low < x < high:
        raise ValueError(f"{name}: got {_num(value)}, expected {expected}")
    return x


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.ascontiguousarray(a)
    a.setflags(write=False)
    return a


# --------------------------------------------------------------------------
# Public API
# --------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class NavigationResult:
    """Result of :func:`static_navigation`.  Arrays are read-only.

    Attributes
    ----------
    time_s : (n,) sample times [s], starting at 0.
    lat_error_rad, lon_error_rad : (n,) latitude / longitude errors [rad].
    position_error_m, position_error_nmi : (n,) horizontal position error,
        paper Eq. 23 ``P_e = R sqrt(dL^2 + dlambda^2 cos^2 L)`` [m] / [nmi].
    max_error_nmi : maximum of ``position_error_nmi``.
    mean_error_nmi : time average of ``position_error_nmi`` (trapezoidal rule
        over the run, i.e. independent of the sample spacing).
    accel_error : (3,) body-frame specific-force error ``f_hat - f`` [m/s^2].
    accel_error_nav : (3,) the same in the NED frame [m/s^2].
    velocity_error : (n, 2) north / east velocity error [m/s].
    attitude_error_rad : (n, 3) attitude errors phi_N, phi_E, phi_D [rad].
    latitude_deg, gravity : scenario latitude [deg] and gravity used [m/s^2].
    aligned : alignment mode used ("none", "level" or "gyrocompass").

    Examples
    --------
    >>> import beetlecal as bc
    >>> truth = bc.PAPER_TRUE_PARAMS
    >>> nav = bc.static_navigation(truth, truth, hours=1, gyro_bias=[1e-8, 1e-8, 1e-8], dt=10.0)
    >>> round(nav.hours, 6), nav.max_error_nmi > 0
    (1.0, True)
    """

    time_s: np.ndarray
    lat_error_rad: np.ndarray
    lon_error_rad: np.ndarray
    position_error_m: np.ndarray
    position_error_nmi: np.ndarray
    max_error_nmi: float
    mean_error_nmi: float
    accel_error: np.ndarray
    accel_error_nav: np.ndarray = field(repr=False)
    velocity_error: np.ndarray = field(repr=False)
    attitude_error_rad: np.ndarray = field(repr=False)
    latitude_deg: float = 0.0
    gravity: float = 0.0
    aligned: str = "none"

    @property
    def hours(self) -> float:
        return float(self.time_s[-1]) / 3600.0

    @property
    def final_error_nmi(self) -> float:
        return float(self.position_error_nmi[-1])

    def __repr__(self) -> str:
        df = ", ".join(f"{v:+.3e}" for v in self.accel_error)
        return (
            f"NavigationResult({self.hours:g} h static at {self.latitude_deg:g} deg, "
            f"{self.time_s.size} samples, alignment={self.aligned}: "
            f"max {self.max_error_nmi:.4f} nmi, mean {self.mean_error_nmi:.4f} nmi, "
            f"final {self.final_error_nmi:.4f} nmi "
            f"({float(np.max(self.position_error_m)):.1f} m max); "
            f"body accel error [{df}] m/s^2)"
        )


def static_navigation(
    truth: Any,
    estimate: Any,
    *,
    hours: float = 5.0,
    latitude: float = 45.75,
    attitude: Sequence[float] = (0.0, 0.0, 0.0),
    gyro_bias: Sequence[float] | None = None,
    dt: float = 1.0,
    g: float | None = None,
    aligned: bool | str = False,
) -> NavigationResult:
    """Simulate the paper's static-navigation test (Sec. 5.2, Eq. 23, Table 6).

    Model
    -----
    1. True specific force in the body frame: ``f = C_n^b (0, 0, -g)`` (NED,
       pointing up), ``g`` from the WGS-84 normal-gravity formula at
       ``latitude`` unless given.
    2. True raw output ``N = forward(truth, f)``; compensated output
       ``f_hat = inverse(estimate, N)`` (Newton); constant body-frame error
       ``df = f_hat - f``, rotated to NED with ``C_b^n(attitude)``.
       ``gyro_bias`` (body frame, rad/s) is rotated the same way.
    3. The linear stationary INS error equations (phi-angle form, NED, spherical
       Earth, see :func:`_error_matrix`) for ``dL, dlambda, dV_N, dV_E, phi_N,
       phi_E, phi_D`` are integrated exactly: the constant forcing is appended
       as an extra state and the step transition matrix is ``expm(F dt)``
       (scipy if importable, otherwise a numpy scaling-and-squaring Taylor
       series).  This contains the Schuler loop (period ``2 pi sqrt(R/g)`` ~
       84.4 min), its Foucault modulation (``W sin L``) and the 24 h Earth-rate
       mode.
    4. Position error, paper Eq. 23: ``P_e = R sqrt(dL^2 + dlambda^2 cos^2 L)``.

    Assumptions and limits
    ----------------------
    * The vehicle is at rest, at sea level, on a spherical Earth; the
      velocity-dependent error terms vanish.
    * The vertical channel (``dh``, ``dV_D``) is unstable in a free INS and is
      excluded (treated as perfectly damped / aided): the vertical
      accelerometer error, and hence most of the effect of scale-factor and
      K2 errors on a level sensor, does not reach the result.
    * Sensor errors are constant: no noise, no random walk, no temperature
      effects; gyro errors only if ``gyro_bias`` is given.
    * Linear error theory: valid while errors stay small (always the case here).
    * Initial alignment is *not* modelled by default (``aligned=False``): the
      INS starts with zero attitude, velocity and position error, which is the
      worst case for an accelerometer bias.  A real fine alignment absorbs a
      constant horizontal accelerometer error into tilt, so real errors are
      smaller.  ``aligned=True`` (or ``"level"``) sets the initial tilt
      ``phi_N = df_E/g, phi_E = -df_N/g`` that cancels the horizontal
      accelerometer error at t = 0, leaving only what alignment cannot absorb
      (the Schuler loop is then not excited; what remains is the slow
      Earth-rate coupling of the tilt).  ``aligned="gyrocompass"`` additionally
      sets the heading error that nulls ``phi_E'`` at t = 0,
      ``phi_D = (eps_E - W sinL phi_N) / (W cosL)``, as gyrocompassing would
      (it also absorbs the east gyro bias).  Neither removes the part of a
      north accelerometer error that would need a latitude offset.

    Parameters
    ----------
    truth, estimate : length-15 arrays (paper order) or objects with
        ``to_array()``.
    hours : run length, > 0.
    latitude : geodetic latitude in degrees, in (-90, 90).
    attitude : (roll, pitch, yaw) in degrees.
    gyro_bias : body-frame gyro bias in rad/s (3 values), default zero.
        0.01 deg/h = ``np.radians(0.01) / 3600``.
    dt : output / integration step in seconds, 0 < dt < 60.  The last step is
        shortened so that the run ends exactly at ``hours``.
    g : gravity magnitude [m/s^2] overriding the normal-gravity formula.
    aligned : False / "none", True / "level", or "gyrocompass" (see above).

    Examples
    --------
    A perfect accelerometer navigates without error; one with a bias error drifts (Schuler loop).

    >>> import numpy as np
    >>> import beetlecal as bc
    >>> truth = bc.PAPER_TRUE_PARAMS
    >>> bc.static_navigation(truth, truth, hours=2, dt=10.0).max_error_nmi
    0.0
    >>> biased = bc.AccelParams(truth.scale, truth.bias + 1e-4, truth.misalignment, truth.nonlinear)
    >>> nav = bc.static_navigation(truth, biased, hours=2, dt=10.0)
    >>> bool(nav.max_error_nmi > 0.01), nav.position_error_nmi.shape == nav.time_s.shape
    (True, True)
    """
    sc = _scenario(truth, estimate, hours, latitude, attitude, gyro_bias, dt, g, aligned)
    c_bn = _dcm_body_to_nav(*sc.attitude)
    f_body = c_bn.T @ np.array([0.0, 0.0, -sc.gravity])
    df_body = _specific_force_error(sc.truth, sc.estimate, f_body, sc.gravity)
    df_nav = c_bn @ df_body
    eps_nav = c_bn @ sc.gyro_bias
    lat = math.radians(sc.latitude_deg)
    system = _augmented_system(lat, sc.gravity, df_nav, eps_nav)
    x0 = _initial_state(sc.aligned, lat, sc.gravity, df_nav, eps_nav)
    time, states = _propagate(system, x0, sc.dt, sc.total_s)
    return _navigation_result(sc, time, states, df_body, df_nav)


@dataclass(frozen=True)
class _Scenario:
    """The validated arguments of :func:`static_navigation`."""

    truth: np.ndarray
    estimate: np.ndarray
    total_s: float
    dt: float
    latitude_deg: float
    attitude: np.ndarray
    gyro_bias: np.ndarray
    gravity: float
    aligned: str


def _scenario(
    truth: Any, estimate: Any, hours: Any, latitude: Any, attitude: Any, gyro_bias: Any, dt: Any, g: Any, aligned: Any
) -> _Scenario:
    """Every argument checked (``name: got X, expected Y``), the run's step count included."""
    hours_f = _in_range(hours, "hours", "a finite number of hours > 0", 0.0, math.inf)
    dt_f = _in_range(dt, "dt", "a finite step in seconds with 0 < dt < 60", 0.0, 60.0)
    lat_deg = _in_range(latitude, "latitude", "a latitude in degrees in (-90, 90)", -90.0, 90.0)
    att = _vector3(attitude, "attitude", "3 finite numbers (roll, pitch, yaw in degrees)")
    eps_b = (
        np.zeros(3)
        if gyro_bias is None
        else _vector3(gyro_bias, "gyro_bias", "3 finite numbers (body-frame gyro bias in rad/s)")
    )
    g_f = (
        normal_gravity(lat_deg)
        if g is None
        else _in_range(g, "g", "a finite gravity magnitude > 0 in m/s^2", 0.0, math.inf)
    )
    n_steps = hours_f * 3600.0 / dt_f  # a float: inf for hours near the largest double
    if n_steps > _MAX_STEPS:
        raise ValueError(
            f"hours: got {_num(hours_f)} (hours / dt = {n_steps:.3g} steps at dt={_num(dt_f)}), "
            f"expected at most {_MAX_STEPS} steps: use a larger dt"
        )
    return _Scenario(
        truth=_as_params(truth, "truth"),
        estimate=_as_params(estimate, "estimate"),
        total_s=hours_f * 3600.0,
        dt=dt_f,
        latitude_deg=lat_deg,
        attitude=att,
        gyro_bias=eps_b,
        gravity=g_f,
        aligned=_alignment_mode(aligned),
    )


def _step_count(total_s: float, dt: float) -> tuple[int, float, int]:
    """(full steps, the shortened last step in seconds (0 if none), all steps) of a run."""
    n_full = int(math.floor(total_s / dt * (1.0 + 1e-12)))
    rem = total_s - n_full * dt
    if rem <= 1e-9 * dt:
        rem = 0.0
    return n_full, rem, n_full + (1 if rem > 0.0 else 0)


def _specific_force_error(truth: np.ndarray, estimate: np.ndarray, f_body: np.ndarray, g: float) -> np.ndarray:
    """``f_hat - f`` in the body frame: the truth's output (the core's forward model) compensated
    by the estimate; a ValueError naming the parameters that give no finite answer."""
    with np.errstate(over="ignore", invalid="ignore"):
        try:
            truth_raw = _core.forward(truth, f_body[None, :])
        except ValueError as exc:
            raise ValueError(
                f"truth: got parameters whose output at the sensor's specific force ({g:.6g} m/s^2) "
                f"cannot be formed ({exc}), expected the parameters of a plausible sensor"
            ) from exc
    if not np.all(np.isfinite(truth_raw)):
        raise ValueError(
            f"truth: got parameters whose output at the sensor's specific force ({g:.6g} m/s^2) "
            f"is not finite ({truth_raw.tolist()}), expected the parameters of a plausible sensor"
        )
    expected = "expected the parameters of a plausible sensor"
    try:
        with np.errstate(over="ignore", invalid="ignore"):
            df_body = _accel_error(truth, estimate, f_body)
    except ValueError as exc:
        raise ValueError(
            f"estimate: got parameters whose model cannot be inverted at the sensor's specific "
            f"force ({g:.6g} m/s^2; {exc}), {expected}"
        ) from exc
    if not np.all(np.isfinite(df_body)):
        raise ValueError(
            f"estimate: got parameters whose model cannot be inverted at the sensor's specific "
            f"force ({g:.6g} m/s^2; the inverse gives {df_body.tolist()}), {expected}"
        )
    return df_body


def _augmented_system(lat: float, g: float, df_nav: np.ndarray, eps_nav: np.ndarray) -> np.ndarray:
    """The constant forcing u appended as a state: x' = F x + u  ->  [x; 1]' = [[F, u], [0, 0]] [x; 1]."""
    u = np.zeros(7)
    u[_DVN] = df_nav[0]
    u[_DVE] = df_nav[1]
    u[_PHN] = -eps_nav[0]
    u[_PHE] = -eps_nav[1]
    u[_PHD] = -eps_nav[2]
    m = np.zeros((8, 8))
    m[:7, :7] = _error_matrix(lat, g, EARTH_RADIUS_M)
    m[:7, 7] = u
    return m


def _initial_state(mode: str, lat: float, g: float, df_nav: np.ndarray, eps_nav: np.ndarray) -> np.ndarray:
    """The augmented state at t = 0: zero errors, or the tilt (and heading) an alignment leaves."""
    x0 = np.zeros(8)
    x0[7] = 1.0
    if mode in ("level", "gyrocompass"):
        x0[_PHN] = df_nav[1] / g
        x0[_PHE] = -df_nav[0] / g
    if mode == "gyrocompass":
        w = EARTH_RATE
        x0[_PHD] = (eps_nav[1] - w * math.sin(lat) * x0[_PHN]) / (w * math.cos(lat))
    return x0


def _propagate(system: np.ndarray, x0: np.ndarray, dt: float, total_s: float) -> tuple[np.ndarray, np.ndarray]:
    """(times, states) of the exact discrete solution, steps of ``dt`` and a shortened last one."""
    n_full, rem, n_steps = _step_count(total_s, dt)
    states = np.empty((n_steps + 1, 8))
    states[0] = x0
    phi = _expm(system * dt)
    x = x0
    for k in range(1, n_full + 1):
        x = phi @ x
        states[k] = x
    if n_steps > n_full:
        states[-1] = _expm(system * rem) @ x
    time = np.arange(n_steps + 1, dtype=float) * dt
    time[-1] = total_s if rem > 0.0 else time[-1]
    return time, states


def _navigation_result(
    sc: _Scenario, time: np.ndarray, states: np.ndarray, df_body: np.ndarray, df_nav: np.ndarray
) -> NavigationResult:
    """Eq. 23's position error and its statistics, with the states, as a read-only result."""
    lat = math.radians(sc.latitude_deg)
    dlat = states[:, _DLAT]
    dlon = states[:, _DLON]
    pos_m = EARTH_RADIUS_M * np.sqrt(dlat**2 + (dlon * math.cos(lat)) ** 2)
    pos_nmi = pos_m / NAUTICAL_MILE_M
    if time.size > 1:
        trap = getattr(np, "trapezoid", None) or getattr(np, "trapz")  # noqa: B009 - numpy < 2 has only trapz
        mean_nmi = float(trap(pos_nmi, time) / (time[-1] - time[0]))
    else:  # a run shorter than a billionth of a step has no step at all
        mean_nmi = float(pos_nmi[0])
    return NavigationResult(
        time_s=_readonly(time),
        lat_error_rad=_readonly(dlat.copy()),
        lon_error_rad=_readonly(dlon.copy()),
        position_error_m=_readonly(pos_m),
        position_error_nmi=_readonly(pos_nmi),
        max_error_nmi=float(np.max(pos_nmi)),
        mean_error_nmi=mean_nmi,
        accel_error=_readonly(df_body),
        accel_error_nav=_readonly(df_nav),
        velocity_error=_readonly(states[:, [_DVN, _DVE]].copy()),
        attitude_error_rad=_readonly(states[:, [_PHN, _PHE, _PHD]].copy()),
        latitude_deg=sc.latitude_deg,
        gravity=sc.gravity,
        aligned=sc.aligned,
    )


def _alignment_mode(aligned: Any) -> str:
    if aligned is False or aligned is None:
        return "none"
    if aligned is True:
        return "level"
    if isinstance(aligned, str) and aligned.lower() in ("none", "level", "gyrocompass"):
        return aligned.lower()
    raise ValueError(f"aligned: got {_brief(aligned)}, expected False/'none', True/'level' or 'gyrocompass'")
