"""Tests for the static-navigation simulation (paper Sec. 5.2, Eq. 23, Table 6)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

import beetlecal as bc
import beetlecal.paper.navigation as nav
from beetlecal.paper.navigation import static_navigation

from conftest import THETA as TRUTH  # Table 1

LAT = 45.75
R = nav.EARTH_RADIUS_M
G = nav.normal_gravity(LAT)
W = nav.EARTH_RATE
DEG_PER_H = math.radians(1.0) / 3600.0
SCHULER_MIN = 2.0 * math.pi * math.sqrt(R / G) / 60.0


def with_bias_error(db, axis=0):
    est = TRUTH.copy()
    est[3 + axis] += db
    return est


def zero_crossings(t, y):
    """Times of sign changes of y (linear interpolation), excluding t = 0."""
    t, y = np.asarray(t)[1:], np.asarray(y)[1:]
    idx = np.flatnonzero(np.sign(y[:-1]) * np.sign(y[1:]) < 0)
    return t[idx] - y[idx] * (t[idx + 1] - t[idx]) / (y[idx + 1] - y[idx])


# ---------------------------------------------------------------- basics


def test_schuler_constant_is_84_4_minutes():
    assert SCHULER_MIN == pytest.approx(84.4, abs=0.1)


def test_zero_error_when_estimate_equals_truth():
    res = static_navigation(TRUTH, TRUTH.copy())
    assert np.max(np.abs(res.position_error_m)) < 1e-9
    assert res.max_error_nmi < 1e-9 / 1852
    assert np.all(res.accel_error == 0.0)
    assert res.time_s[0] == 0.0 and res.time_s[-1] == pytest.approx(5 * 3600)
    assert res.time_s.size == 5 * 3600 + 1


def test_zero_error_at_arbitrary_attitude_and_latitude():
    res = static_navigation(TRUTH, TRUTH, attitude=(33.0, -71.0, 123.0), latitude=-12.3, hours=2)
    assert np.max(np.abs(res.position_error_m)) < 1e-9


def test_duck_typed_to_array():
    class Params:
        def __init__(self, a):
            self._a = a

        def to_array(self):
            return self._a

    est = with_bias_error(1e-4)
    a = static_navigation(Params(TRUTH), Params(est), hours=1)
    b = static_navigation(TRUTH, est, hours=1)
    np.testing.assert_array_equal(a.position_error_m, b.position_error_m)


def test_newton_inverse_roundtrip_and_increment_form():
    rng = np.random.default_rng(1)
    est = TRUTH + rng.normal(size=15) * np.r_[[3e-3] * 3, [1e-4] * 3, [1e-5] * 6, [1e-3] * 3]
    for _ in range(5):
        f = rng.normal(size=3)
        f *= G / np.linalg.norm(f)
        n = bc.AccelParams.from_array(TRUTH).forward(f)[0]
        back = bc.AccelParams.from_array(TRUTH).forward(bc.AccelParams.from_array(TRUTH).inverse(n))[0]
        np.testing.assert_allclose(back, n, rtol=0, atol=1e-10)
        np.testing.assert_allclose(bc.AccelParams.from_array(TRUTH).inverse(n)[0], f, rtol=0, atol=1e-13)
        d_direct = bc.AccelParams.from_array(est).inverse(n)[0] - f
        d_incr = nav._accel_error(TRUTH, est, f)
        np.testing.assert_allclose(d_incr, d_direct, rtol=0, atol=1e-13)


def test_pure_bias_maps_to_minus_bias_in_body_frame():
    res = static_navigation(TRUTH, with_bias_error(1e-4), hours=0.1)
    # Ta couples a little into the other axes; the x error is -delta b.
    assert res.accel_error[0] == pytest.approx(-1e-4, rel=1e-6)
    assert np.all(np.abs(res.accel_error[1:]) < 1e-6)
    # attitude (0, 0, 0): body x = north
    np.testing.assert_allclose(res.accel_error_nav, res.accel_error, atol=1e-18)


def test_error_model_eigenvalues():
    # Schuler split by Foucault: +-i(sqrt(ws^2 + Wz^2) +- Wz); Earth rate +-iW; 0 (longitude).
    f = nav._error_matrix(math.radians(LAT), G, R)
    ev = np.sort(np.abs(np.linalg.eigvals(f).imag))
    ws, wz = math.sqrt(G / R), W * math.sin(math.radians(LAT))
    ws2 = math.sqrt(ws**2 + wz**2)
    expected = np.sort([0.0, W, W, ws2 - wz, ws2 - wz, ws2 + wz, ws2 + wz])
    np.testing.assert_allclose(ev, expected, rtol=1e-9, atol=1e-15)
    assert np.max(np.abs(np.linalg.eigvals(f).real)) < 1e-12  # undamped


# ------------------------------------------------------------ pure bias


def test_pure_bias_schuler_period_from_velocity_zero_crossings():
    res = static_navigation(TRUTH, with_bias_error(1e-4))
    vn = res.velocity_error[:, 0]
    zc = zero_crossings(res.time_s, vn)
    assert len(zc) >= 6  # 300 min / 42.2 min
    period_min = 2.0 * np.mean(np.diff(zc)) / 60.0
    assert period_min == pytest.approx(84.4, abs=1.0)
    # first crossing at half a Schuler period
    assert zc[0] / 60.0 == pytest.approx(SCHULER_MIN / 2, abs=0.5)


def test_pure_bias_position_error_period_and_amplitude():
    db = 1e-4
    res = static_navigation(TRUTH, with_bias_error(db))
    p = res.position_error_m
    t_min = res.time_s / 60.0
    # major peaks of P_e(t) ~ (1 - cos) shape at odd multiples of half a period.
    # (Foucault rotation makes the error miss the origin at each return, which
    # adds small secondary maxima there; they are excluded by the threshold.)
    inner = (p[1:-1] > p[:-2]) & (p[1:-1] >= p[2:]) & (p[1:-1] > 0.5 * np.max(p))
    peaks = t_min[1:-1][inner]
    assert len(peaks) >= 3
    assert np.mean(np.diff(peaks)) == pytest.approx(84.4, abs=1.0)
    expected_peak = 2.0 * db * R / G  # ~130 m
    assert expected_peak == pytest.approx(130.0, rel=0.02)
    assert np.max(p) == pytest.approx(expected_peak, rel=0.05)
    # bounded oscillation: comes back near zero each Schuler period (missing
    # the origin by ~ peak * sin(W sinL T_s) / 2 because of Foucault rotation)
    assert np.min(p[(t_min > 70) & (t_min < 100)]) < 0.2 * expected_peak
    # velocity amplitude df / omega_s
    assert np.max(np.abs(res.velocity_error)) == pytest.approx(db * math.sqrt(R / G), rel=0.05)


def test_error_scales_linearly_with_small_bias():
    a = static_navigation(TRUTH, with_bias_error(1e-5), hours=2)
    b = static_navigation(TRUTH, with_bias_error(3e-5), hours=2)
    np.testing.assert_allclose(b.lat_error_rad, 3 * a.lat_error_rad, rtol=1e-5, atol=1e-18)
    np.testing.assert_allclose(b.lon_error_rad, 3 * a.lon_error_rad, rtol=1e-5, atol=1e-18)
    assert b.max_error_nmi == pytest.approx(3 * a.max_error_nmi, rel=1e-5)
    c = static_navigation(TRUTH, with_bias_error(-1e-5), hours=2)
    np.testing.assert_allclose(c.lat_error_rad, -a.lat_error_rad, rtol=1e-5, atol=1e-18)


def test_result_independent_of_step():
    est = with_bias_error(1e-4)
    a = static_navigation(TRUTH, est, hours=1, dt=1.0)
    b = static_navigation(TRUTH, est, hours=1, dt=7.3)  # 3600/7.3 not integer
    assert b.time_s[-1] == pytest.approx(3600.0)
    assert b.position_error_m[-1] == pytest.approx(a.position_error_m[-1], rel=1e-9)
    assert b.mean_error_nmi == pytest.approx(a.mean_error_nmi, rel=1e-3)


def test_numpy_expm_fallback_matches(monkeypatch):
    est = with_bias_error(1e-4)
    gb = np.full(3, 0.01 * DEG_PER_H)
    a = static_navigation(TRUTH, est, hours=2, gyro_bias=gb)
    monkeypatch.setattr(nav, "_expm", nav._expm_numpy)
    b = nav.static_navigation(TRUTH, est, hours=2, gyro_bias=gb)
    np.testing.assert_allclose(b.position_error_m, a.position_error_m, rtol=1e-9, atol=1e-9)


# ------------------------------------------------------------ alignment


@pytest.mark.parametrize("axis", [0, 1])
def test_alignment_removes_schuler_oscillation(axis):
    db = 1e-4
    free = static_navigation(TRUTH, with_bias_error(db, axis))
    lev = static_navigation(TRUTH, with_bias_error(db, axis), aligned=True)
    assert lev.aligned == "level"
    # no Schuler-amplitude velocity error (free run: df/omega_s ~ 0.08 m/s)
    assert np.max(np.abs(lev.velocity_error)) < 0.1 * np.max(np.abs(free.velocity_error))
    # and over the first ten minutes almost no position error (free: ~18 m)
    early = lev.time_s <= 600
    assert np.max(lev.position_error_m[early]) < 0.02 * np.max(free.position_error_m[early])
    # what alignment cannot absorb (Earth-rate coupling of the tilt) stays smaller
    assert lev.max_error_nmi < 0.6 * free.max_error_nmi


def test_gyrocompass_alignment_absorbs_east_bias_completely():
    # attitude (0, 0, 0): body y = east; Ta leaks ~5e-8 m/s^2 into north,
    # which is what remains.
    free = static_navigation(TRUTH, with_bias_error(1e-4, axis=1))
    res = static_navigation(TRUTH, with_bias_error(1e-4, axis=1), aligned="gyrocompass")
    assert res.max_error_nmi < 1e-3 * free.max_error_nmi
    # with an error exactly along east nothing at all remains
    est = TRUTH.copy()
    est[3:6] += nav._split(TRUTH)[2] @ [0.0, 1e-4, 0.0]  # df = -Ta^-1 delta_b
    exact = static_navigation(TRUTH, est, aligned="gyrocompass")
    assert exact.accel_error_nav[1] == pytest.approx(-1e-4, rel=1e-9)
    assert abs(exact.accel_error_nav[0]) < 1e-15
    assert exact.max_error_nmi * 1852 < 1e-6


def test_north_bias_after_alignment_leaves_earth_rate_residual():
    # The tilt that cancels a north bias is rotated by Earth rate (-W sinL phi_E
    # acts like a north gyro drift); a static equilibrium would need a latitude
    # offset dL = df_N / g that no alignment produces.
    db = 1e-4
    res = static_navigation(TRUTH, with_bias_error(db, 0), aligned="gyrocompass", hours=5)
    equivalent_drift = W * math.sin(math.radians(LAT)) * db / G
    scale = R * equivalent_drift * 5 * 3600  # ~61 m
    assert 0.3 * scale < np.max(res.position_error_m) < 2.0 * scale


def test_gyrocompass_absorbs_east_gyro_bias():
    gb = np.array([0.0, 0.01 * DEG_PER_H, 0.0])  # body y = east
    free = static_navigation(TRUTH, TRUTH, gyro_bias=gb)
    gc = static_navigation(TRUTH, TRUTH, gyro_bias=gb, aligned="gyrocompass")
    assert free.max_error_nmi > 1.0
    assert gc.max_error_nmi * 1852 < 1e-6


def test_east_gyro_bias_matches_earth_rate_closed_form():
    # Schuler-averaged solution: dL(t) = -(eps_E / W) sin(W t)
    eps = 0.01 * DEG_PER_H
    res = static_navigation(TRUTH, TRUTH, gyro_bias=[0.0, eps, 0.0])
    t = res.time_s
    expected = -(eps / W) * np.sin(W * t)
    ripple = eps / math.sqrt(G / R)  # Schuler ripple amplitude in latitude
    assert np.max(np.abs(res.lat_error_rad - expected)) < 1.5 * ripple


def test_north_gyro_bias_matches_earth_rate_closed_form():
    eps = 0.01 * DEG_PER_H
    lat = math.radians(LAT)
    s, c = math.sin(lat), math.cos(lat)
    res = static_navigation(TRUTH, TRUTH, gyro_bias=[eps, 0.0, 0.0])
    t = res.time_s
    dlat = -(s * eps / W) * (1 - np.cos(W * t))
    dlon = eps * (c**2 * t + s**2 * np.sin(W * t) / W) / c
    ripple = eps / math.sqrt(G / R)
    assert np.max(np.abs(res.lat_error_rad - dlat)) < 1.5 * ripple
    assert np.max(np.abs(res.lon_error_rad * c - dlon * c)) < 1.5 * ripple


# ------------------------------------------------------------ result object


def test_result_is_frozen_readonly_and_readable():
    res = static_navigation(TRUTH, with_bias_error(1e-4), hours=1)
    with pytest.raises(dataclasses.FrozenInstanceError):
        res.max_error_nmi = 0.0  # type: ignore[misc]
    with pytest.raises(ValueError):
        res.position_error_m[0] = 1.0
    text = repr(res)
    assert text.startswith("NavigationResult(")
    assert "nmi" in text and "max" in text and "mean" in text
    assert len(text) < 400
    np.testing.assert_allclose(res.position_error_nmi * 1852.0, res.position_error_m)
    assert res.max_error_nmi == pytest.approx(np.max(res.position_error_nmi))
    lat = math.radians(LAT)
    np.testing.assert_allclose(
        res.position_error_m,
        R * np.sqrt(res.lat_error_rad**2 + (res.lon_error_rad * math.cos(lat)) ** 2),
    )


# ------------------------------------------------------------ validation


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"hours": 0}, r"^hours: got 0, expected .*> 0"),
        ({"hours": -1.5}, r"hours.*got -1\.5"),
        ({"hours": float("nan")}, r"hours"),
        ({"dt": 0}, r"^dt: got 0, expected .*0 < dt < 60"),
        ({"dt": 60}, r"dt.*got 60"),
        ({"dt": -1}, r"dt.*got -1"),
        ({"latitude": 90}, r"^latitude: got 90, expected .*\(-90, 90\)"),
        ({"latitude": -95.0}, r"latitude.*got -95"),
        ({"attitude": (1, 2)}, r"attitude.*3 finite"),
        ({"gyro_bias": [0, 0, np.inf]}, r"gyro_bias"),
        ({"g": -9.8}, r"^g: got -9\.8, expected .*> 0"),
        ({"aligned": "sometimes"}, r"aligned.*'sometimes'"),
        ({"hours": 1000, "dt": 0.001}, r"steps.*larger dt"),
    ],
)
def test_validation_messages(kwargs, match):
    with pytest.raises(ValueError, match=match):
        static_navigation(TRUTH, TRUTH, **kwargs)


def test_parameter_validation_messages():
    with pytest.raises(ValueError, match=r"^truth: got 14 values, expected .*15 values"):
        static_navigation(TRUTH[:14], TRUTH)
    bad = TRUTH.copy()
    bad[4] = np.nan
    with pytest.raises(ValueError, match=r"^estimate: bias: got \[.*nan.*\], expected finite values"):
        static_navigation(TRUTH, bad)
    with pytest.raises(TypeError, match=r"^truth: got 'not numbers', expected .*15 values"):
        static_navigation("not numbers", TRUTH)
    bad = TRUTH.copy()
    bad[1] = 0.0
    with pytest.raises(ValueError, match=r"^estimate: scale: got K_ay = 0, expected non-zero scale factors"):
        static_navigation(TRUTH, bad)


# ------------------------------------------------------------ paper scenario


def test_paper_scenario() -> None:
    """Table 6 scenario: Cramer-Rao-sized calibration errors, with and without gyro drift.

    Paper (Table 6, proposed method): max 3.0273 nmi, mean 1.7583 nmi in 5 h. The figures of
    every attitude and alignment: python benchmarks/accuracy.py
    """
    est = TRUTH.copy()
    est[0:3] += 3e-3  # K
    est[3:6] += 1.1e-4  # b0
    est[12:15] += 1e-3  # K2
    cal = static_navigation(TRUTH, est)
    gyr = static_navigation(TRUTH, est, gyro_bias=np.full(3, 0.01 * DEG_PER_H))
    # Calibration errors of Cramer-Rao size give ~0.1 nmi (0.109 when this was written, printed by
    # benchmarks/accuracy.py): far below Table 6. The windows are a factor ~5 about those values, and
    # put the gyro case within a factor ~3 of Table 6's max 3.03 and mean 1.76 nmi (4.79, 2.33 here).
    assert 0.02 < cal.max_error_nmi < 0.5
    # Gyro drift of the paper's class gives errors of the Table 6 order.
    assert 1.0 < gyr.max_error_nmi < 10.0
    assert 0.5 < gyr.mean_error_nmi < 5.0
