"""Tests of the independent numpy/scipy reference (``beetlecal.reference``) alone.

These need neither the Rust core nor the rest of the package: if
``beetlecal`` cannot be imported yet, the module is loaded from its file.
"""

from __future__ import annotations

import numpy as np
import pytest

from beetlecal.testing import reference as ref

G = 9.80665

# The paper's Table 1 ("real values" of the simulation).
PAPER = np.array(
    [
        -734.949141, -738.738914, -714.409875,
        0.00654668, -0.04285332, 0.01471738,
        0.00050230, 0.00068317, -0.00048500, -0.00035363, 0.00023193, -0.00003365,
        0.003654, 0.000644, -0.002654,
    ]
)  # fmt: skip


def random_theta(rng: np.random.Generator) -> np.ndarray:
    """A parameter set of random magnitudes and signs, invertible up to +-60 g."""
    k = rng.choice([-1.0, 1.0], 3) * 10.0 ** rng.uniform(-2, 4, 3)
    b = rng.choice([-1.0, 1.0], 3) * 10.0 ** rng.uniform(-4, 0.5, 3)
    s = rng.uniform(-0.05, 0.05, 6)
    k2 = k * rng.uniform(-1e-4, 1e-4, 3)  # |2 K2 A / K| <= 0.12 at 60 g
    return np.asarray(np.concatenate([k, b, s, k2]))


def random_rotation(rng: np.random.Generator, angle: float | None = None) -> np.ndarray:
    """A random rotation matrix (of a given angle, if given)."""
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    phi = rng.uniform(0, np.pi) if angle is None else angle
    w = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.asarray(np.eye(3) + np.sin(phi) * w + (1 - np.cos(phi)) * (w @ w))


def residuals_from_m(m: np.ndarray, c: np.ndarray, n: np.ndarray, g: float) -> np.ndarray:
    """Residuals of the linear model ``N = M A + c`` (``K2 = 0``), given ``M`` directly."""
    a = np.linalg.solve(m, (n - c).T).T
    return np.asarray(np.linalg.norm(a, axis=1) - g)


def theta_from_m(m: np.ndarray, c: np.ndarray, k2: np.ndarray) -> np.ndarray:
    """Refactor ``M = diag(K) Ta`` (unit-diagonal Ta) and ``c = K b0`` into theta."""
    k = np.diag(m).copy()
    ta = m / k[:, None]
    s = [ta[0, 1], ta[0, 2], ta[1, 0], ta[1, 2], ta[2, 0], ta[2, 1]]
    return np.concatenate([k, c / k, s, k2])


def random_forces(rng: np.random.Generator, n: int, max_g: float = 60.0) -> np.ndarray:
    return rng.uniform(-max_g * G, max_g * G, (n, 3))


# ----------------------------------------------------------------------------
# names, layout, design
# ----------------------------------------------------------------------------


def test_names() -> None:
    assert ref.NAMES == (
        "K_ax", "K_ay", "K_az", "b_x0", "b_y0", "b_z0",
        "S_axz", "S_axy", "S_ayz", "S_ayx", "S_azy", "S_azx",
        "K2_ax", "K2_ay", "K2_az",
    )  # fmt: skip
    assert ref.INVARIANT_NAMES == (
        "MMt_xx", "MMt_yy", "MMt_zz", "MMt_xy", "MMt_xz", "MMt_yz",
        "Kb_x", "Kb_y", "Kb_z", "K2_ax", "K2_ay", "K2_az",
    )  # fmt: skip


def test_misalignment_matrix_layout() -> None:
    theta = np.zeros(15)
    theta[6:12] = [1, 2, 3, 4, 5, 6]  # S_axz S_axy S_ayz S_ayx S_azy S_azx
    np.testing.assert_array_equal(ref.misalignment_matrix(theta), [[1, 1, 2], [3, 1, 4], [5, 6, 1]])


def test_positions() -> None:
    p45, p30 = ref.positions(45.0), ref.positions(30.0)
    assert p45.shape == (24, 3) and p30.shape == (36, 3)
    assert ref.positions().shape == (24, 3)
    for p in (p45, p30):
        np.testing.assert_allclose(np.linalg.norm(p, axis=1), 1.0, rtol=0, atol=1e-15)
    # group x: (0, cos t, sin t); group y: (sin t, 0, cos t); group z: (cos t, sin t, 0)
    np.testing.assert_array_equal(p45[0], [0, 1, 0])
    np.testing.assert_array_equal(p45[2], [0, 0, 1])
    np.testing.assert_array_equal(p45[8], [0, 0, 1])
    np.testing.assert_array_equal(p45[10], [1, 0, 0])
    np.testing.assert_array_equal(p45[16], [1, 0, 0])
    np.testing.assert_array_equal(p45[20], [-1, 0, 0])
    np.testing.assert_allclose(p45[1], [0, np.sqrt(0.5), np.sqrt(0.5)], rtol=1e-15)
    assert np.all(p45[0:8, 0] == 0) and np.all(p45[8:16, 1] == 0) and np.all(p45[16:24, 2] == 0)
    # exact zeros (no 6e-17 left over from cos(pi/2))
    assert np.count_nonzero(p45 == 0.0) == 24 + 3 * 4  # + cos 90/270, sin 0/180 per group
    with pytest.raises(ValueError):
        ref.positions(0.0)


# ----------------------------------------------------------------------------
# forward / inverse
# ----------------------------------------------------------------------------


def test_forward_matches_eq10() -> None:
    rng = np.random.default_rng(1)
    a = random_forces(rng, 50, 3.0)
    k, b, s, k2 = PAPER[0:3], PAPER[3:6], PAPER[6:12], PAPER[12:15]
    s_axz, s_axy, s_ayz, s_ayx, s_azy, s_azx = s
    ax, ay, az = a.T
    expected = np.column_stack(
        [
            k[0] * ax + s_axz * k[0] * ay + s_axy * k[0] * az + b[0] * k[0] + k2[0] * ax**2,
            s_ayz * k[1] * ax + k[1] * ay + s_ayx * k[1] * az + b[1] * k[1] + k2[1] * ay**2,
            s_azy * k[2] * ax + s_azx * k[2] * ay + k[2] * az + b[2] * k[2] + k2[2] * az**2,
        ]
    )
    np.testing.assert_allclose(ref.forward(PAPER, a), expected, rtol=1e-14, atol=1e-12)


def _assert_roundtrip(theta: np.ndarray, a: np.ndarray) -> None:
    back = ref.inverse(theta, ref.forward(theta, a))
    err = np.linalg.norm(back - a, axis=1) / np.linalg.norm(a, axis=1)
    assert err.max() < 1e-12, err.max()


def test_roundtrip_paper_parameters() -> None:
    rng = np.random.default_rng(2)
    _assert_roundtrip(PAPER, random_forces(rng, 5000))
    _assert_roundtrip(PAPER, G * ref.positions(30.0))
    _assert_roundtrip(PAPER, 60 * G * ref.positions(45.0))
    _assert_roundtrip(PAPER, -60 * G * ref.positions(45.0))


@pytest.mark.parametrize("seed", range(20))
def test_roundtrip_random_parameters(seed: int) -> None:
    rng = np.random.default_rng(100 + seed)
    theta = random_theta(rng)
    _assert_roundtrip(theta, random_forces(rng, 1000))
    _assert_roundtrip(theta, 60 * G * ref.positions(30.0))


def test_inverse_zero_force() -> None:
    # N = K b0 is the image of A = 0: convergence is judged at the round-off floor
    a = ref.inverse(PAPER, (PAPER[0:3] * PAPER[3:6])[None, :])
    assert np.abs(a).max() < 1e-12


def test_inverse_raises_without_real_preimage() -> None:
    theta = np.zeros(15)
    theta[0:3] = 1.0
    theta[12] = 1.0  # N_x = A_x + A_x**2 >= -1/4
    with pytest.raises(ValueError, match="converge"):
        ref.inverse(theta, np.array([[-1.0, 0.5, 0.5]]))


def test_input_validation() -> None:
    with pytest.raises(ValueError):
        ref.forward(PAPER[:14], np.zeros((2, 3)))
    with pytest.raises(ValueError):
        ref.inverse(PAPER, np.zeros((2, 2)))
    with pytest.raises(ValueError):
        ref.cost(PAPER, ref.forward(PAPER, G * ref.positions()), G, loss="l3")


def test_residuals_and_cost() -> None:
    rng = np.random.default_rng(3)
    dirs = ref.positions(45.0)
    radius = G * (1 + rng.uniform(-1e-3, 1e-3, len(dirs)))
    n = ref.forward(PAPER, radius[:, None] * dirs)
    e = ref.residuals(PAPER, n, G)
    np.testing.assert_allclose(e, radius - G, rtol=1e-9, atol=1e-13)
    assert ref.cost(PAPER, n, G) == pytest.approx(np.abs(radius - G).sum(), rel=1e-9)
    assert ref.cost(PAPER, n, G, loss="l2") == pytest.approx(0.5 * ((radius - G) ** 2).sum(), rel=1e-8)
    assert np.abs(ref.residuals(PAPER, ref.forward(PAPER, G * dirs), G)).max() < 1e-13


# ----------------------------------------------------------------------------
# Jacobians
# ----------------------------------------------------------------------------


def _assert_jacobians_agree(theta: np.ndarray, n: np.ndarray, g: float) -> None:
    ja = ref.jacobian_analytic(theta, n, g)
    jf = ref.jacobian(theta, n, g)
    assert ja.shape == jf.shape == (len(n), 15)
    scale = np.abs(ja).max(axis=0)
    assert np.all(scale > 0)
    rel = np.abs(ja - jf).max(axis=0) / scale
    assert rel.max() < 1e-7, dict(zip(ref.NAMES, rel, strict=True))


def test_jacobian_paper_parameters() -> None:
    rng = np.random.default_rng(4)
    _assert_jacobians_agree(PAPER, ref.forward(PAPER, G * ref.positions(45.0)), G)
    _assert_jacobians_agree(PAPER, ref.forward(PAPER, random_forces(rng, 200, 5.0)), G)


@pytest.mark.parametrize("seed", range(8))
def test_jacobian_random_parameters(seed: int) -> None:
    rng = np.random.default_rng(200 + seed)
    theta = random_theta(rng)
    _assert_jacobians_agree(theta, ref.forward(theta, random_forces(rng, 60, 20.0)), G)


# ----------------------------------------------------------------------------
# invariants and symmetries
# ----------------------------------------------------------------------------


def test_invariants_definition() -> None:
    inv = ref.invariants(PAPER)
    m = PAPER[0:3, None] * ref.misalignment_matrix(PAPER)
    mmt = m @ m.T
    np.testing.assert_allclose(inv[:6], [mmt[0, 0], mmt[1, 1], mmt[2, 2], mmt[0, 1], mmt[0, 2], mmt[1, 2]])
    np.testing.assert_allclose(inv[6:9], PAPER[0:3] * PAPER[3:6])
    np.testing.assert_array_equal(inv[9:], PAPER[12:])


@pytest.mark.parametrize("seed", range(5))
def test_rotation_invariance_linear_model(seed: int) -> None:
    rng = np.random.default_rng(300 + seed)
    theta = PAPER.copy() if seed == 0 else random_theta(rng)
    theta[12:15] = 0.0
    m = theta[0:3, None] * ref.misalignment_matrix(theta)
    c = theta[0:3] * theta[3:6]
    rot = random_rotation(rng)
    mr = m @ rot
    # M M^T level, directly
    np.testing.assert_allclose(mr @ mr.T, m @ m.T, rtol=1e-12, atol=1e-12 * np.abs(m).max() ** 2)
    # residuals through the M-level helper are unchanged by M -> M R ...
    n = ref.forward(theta, G * (1 + 0.01 * rng.normal(size=(36, 1))) * ref.positions(30.0))
    e = residuals_from_m(m, c, n, G)
    np.testing.assert_allclose(residuals_from_m(mr, c, n, G), e, rtol=0, atol=1e-12)
    # ... and agree with the module
    np.testing.assert_allclose(ref.residuals(theta, n, G), e, rtol=0, atol=1e-12)
    # a small rotation keeps diag(M R) away from zero, so M R refactors into a theta
    small = m @ random_rotation(rng, angle=0.05)
    theta_r = theta_from_m(small, c, theta[12:15])
    np.testing.assert_allclose(ref.residuals(theta_r, n, G), e, rtol=0, atol=1e-11)
    inv, inv_r = ref.invariants(theta), ref.invariants(theta_r)
    np.testing.assert_allclose(inv_r, inv, rtol=1e-11, atol=1e-11 * np.abs(inv[:6]).max())


def test_rotation_symmetry_is_broken_by_k2() -> None:
    # With K2 != 0, M -> M R changes the residuals, though only weakly: this is
    # why the antisymmetric part of Ta is held by the "preset" gauge.
    rng = np.random.default_rng(5)
    m = PAPER[0:3, None] * ref.misalignment_matrix(PAPER)
    theta_r = theta_from_m(m @ random_rotation(rng, angle=1e-3), PAPER[0:3] * PAPER[3:6], PAPER[12:15])
    n = ref.forward(PAPER, G * ref.positions(45.0))
    shift = np.abs(ref.residuals(theta_r, n, G)).max()
    assert 1e-8 < shift < 1e-5  # m/s^2: far below the 1e-4 m/s^2 noise of the paper's sensor
    np.testing.assert_allclose(ref.invariants(theta_r), ref.invariants(PAPER), rtol=1e-10)


def test_sign_symmetry() -> None:
    # (K, b0, S_ij, K2) -> (p K, p b0, p_i p_j S_ij, K2) is exact even with K2 != 0
    p = np.array([-1.0, 1.0, -1.0])
    flipped = PAPER.copy()
    flipped[0:3] *= p
    flipped[3:6] *= p
    for m, (i, j) in enumerate([(0, 1), (0, 2), (1, 0), (1, 2), (2, 0), (2, 1)]):
        flipped[6 + m] *= p[i] * p[j]
    rng = np.random.default_rng(6)
    n = ref.forward(PAPER, random_forces(rng, 100, 2.0))
    np.testing.assert_allclose(ref.residuals(flipped, n, G), ref.residuals(PAPER, n, G), rtol=0, atol=1e-12)
    np.testing.assert_allclose(ref.invariants(flipped), ref.invariants(PAPER), rtol=1e-14)


# ----------------------------------------------------------------------------
# gauges
# ----------------------------------------------------------------------------


def test_gauge_basis_shapes_and_columns() -> None:
    b = ref.gauge_basis("preset")
    assert b.shape == (15, 12)
    np.testing.assert_array_equal(b[:6, :6], np.eye(6))
    np.testing.assert_array_equal(b[12:, 9:], np.eye(3))
    sym = b[6:12, 6:9]
    np.testing.assert_array_equal(sym[:, 0], [0.5, 0, 0.5, 0, 0, 0])  # S_axz + S_ayz
    np.testing.assert_array_equal(sym[:, 1], [0, 0.5, 0, 0, 0.5, 0])  # S_axy + S_azy
    np.testing.assert_array_equal(sym[:, 2], [0, 0, 0, 0.5, 0, 0.5])  # S_ayx + S_azx
    tri = ref.gauge_basis("triangular")
    assert tri.shape == (15, 12)
    np.testing.assert_array_equal(tri[6:12, 6:9], np.eye(6)[:, [2, 4, 5]])
    np.testing.assert_array_equal(ref.gauge_basis("free"), np.eye(15))


def test_gauge_basis_fix() -> None:
    b = ref.gauge_basis("preset", fix=("K_ay", "S_azy", "K2_az"))
    assert b.shape == (15, 9)
    assert not b[1].any() and not b[14].any()
    assert not b[7].any() and not b[10].any()  # the S_axy + S_azy pair is gone
    assert b[6].any() and b[8].any() and b[9].any() and b[11].any()
    assert ref.gauge_basis("triangular", fix=("S_axz",)).shape == (15, 12)  # already held
    assert ref.gauge_basis("triangular", fix=("S_ayz",)).shape == (15, 11)
    assert ref.gauge_basis("free", fix=("b_x0", "S_ayx")).shape == (15, 13)
    with pytest.raises(ValueError):
        ref.gauge_basis("preset", fix=("K_aw",))
    with pytest.raises(ValueError):
        ref.gauge_basis("diagonal")
    with pytest.raises(ValueError):
        ref.gauge_basis("triangular", theta_preset=PAPER)
    preset = PAPER.copy()
    preset[[6, 7, 9]] = 0.0
    assert ref.gauge_basis("triangular", theta_preset=preset).shape == (15, 12)


# ----------------------------------------------------------------------------
# Cramer-Rao bound
# ----------------------------------------------------------------------------


def test_crlb_paper_sensor() -> None:
    out = ref.crlb(PAPER, ref.positions(45.0), g=G, noise=10e-6)
    std = out["std_theta"]
    k, b, k2, sym = std[0:3], std[3:6], std[12:15], out["std_sym"]
    for values, expected in ((k, 3e-3), (b, 1.1e-4), (sym, 1e-5), (k2, 1e-3)):
        assert np.all(values > expected / 1.5) and np.all(values < expected * 1.5), (values, expected)
    assert out["cov_theta"].shape == (15, 15)
    assert out["cov_invariants"].shape == (12, 12)
    np.testing.assert_allclose(out["cov_theta"], out["cov_theta"].T, rtol=1e-10, atol=0)
    # the antisymmetric differences are held by the gauge
    for p, q in ((6, 8), (7, 10), (9, 11)):
        diff = out["cov_theta"][p, p] + out["cov_theta"][q, q] - 2 * out["cov_theta"][p, q]
        assert abs(diff) < 1e-12 * out["cov_theta"][p, p]


def test_crlb_invariants_do_not_depend_on_gauge() -> None:
    a = ref.crlb(PAPER, ref.positions(45.0), gauge="preset")
    b = ref.crlb(PAPER, ref.positions(45.0), gauge="triangular")
    np.testing.assert_allclose(a["std_invariants"], b["std_invariants"], rtol=1e-5)
    np.testing.assert_allclose(a["std_sym"], b["std_sym"], rtol=1e-5)


def test_crlb_scales_with_noise_and_fix() -> None:
    a = ref.crlb(PAPER, ref.positions(45.0), noise=10e-6)
    b = ref.crlb(PAPER, ref.positions(45.0), noise=20e-6)
    np.testing.assert_allclose(b["std_theta"], 2 * a["std_theta"], rtol=1e-10)
    c = ref.crlb(PAPER, ref.positions(45.0), fix=("K2_ax", "K2_ay", "K2_az"))
    assert np.all(c["std_theta"][12:] == 0)
    assert np.all(c["std_theta"][3:6] < a["std_theta"][3:6] / 2)  # b and K2 are strongly correlated


# ----------------------------------------------------------------------------
# reference fit
# ----------------------------------------------------------------------------


def _antisymmetric_preset(raw: np.ndarray) -> np.ndarray:
    """Crude preset whose antisymmetric misalignment equals the truth's.

    The crude preset has K > 0 while the paper's K < 0; by the sign symmetry
    (all p = -1) that leaves S unchanged.
    """
    preset = ref.crude_preset(raw, G)
    preset[6:12] = PAPER[6:12]
    for p, q in ((6, 8), (7, 10), (9, 11)):
        mean = 0.5 * (PAPER[p] + PAPER[q])
        preset[p] -= mean
        preset[q] -= mean
    return np.asarray(preset)


def test_crude_preset() -> None:
    raw = ref.forward(PAPER, G * ref.positions(45.0))
    preset = ref.crude_preset(raw, G)
    np.testing.assert_allclose(preset[0:3], np.abs(PAPER[0:3]), rtol=1e-2)
    np.testing.assert_allclose(preset[3:6], -PAPER[3:6], atol=1e-2)
    assert not preset[6:].any()


def test_fit_noise_free_recovers_invariants() -> None:
    raw = ref.forward(PAPER, G * ref.positions(45.0))
    truth = ref.invariants(PAPER)
    # exact recovery when the held gauge directions agree with the truth ...
    fit = ref.fit_least_squares(raw, G, preset=_antisymmetric_preset(raw))
    assert fit["status"] > 0
    np.testing.assert_allclose(fit["invariants"], truth, rtol=1e-9)
    assert fit["cost_l2"] < 1e-24
    # ... or with all 15 parameters free, from the crude preset (K2 makes the
    # rotation weakly observable, and noise-free data pins it down)
    free = ref.fit_least_squares(raw, G, gauge="free")
    np.testing.assert_allclose(free["invariants"], truth, rtol=1e-9)
    # holding the antisymmetric part at zero (crude preset) leaves a tiny model
    # error because K2 breaks the rotation symmetry; far below the CRLB
    std = ref.crlb(PAPER, ref.positions(45.0))["std_invariants"]
    for gauge in ("preset", "triangular"):
        fit = ref.fit_least_squares(raw, G, gauge=gauge)
        assert fit["status"] > 0
        assert np.all(np.abs(fit["invariants"] - truth) < 1e-2 * std), gauge
        assert fit["cost_l2"] < 1e-10


@pytest.mark.parametrize("seed", range(3))
def test_fit_noisy_within_crlb(seed: int) -> None:
    rng = np.random.default_rng(400 + seed)
    dirs = ref.positions(45.0)
    a = G * dirs + rng.normal(scale=10e-6 * G, size=dirs.shape)
    raw = ref.forward(PAPER, a)
    std = ref.crlb(PAPER, dirs, g=G, noise=10e-6)["std_invariants"]
    fit = ref.fit_least_squares(raw, G)
    assert fit["status"] > 0
    z = (fit["invariants"] - ref.invariants(PAPER)) / std
    assert np.all(np.abs(z) < 5.0), dict(zip(ref.INVARIANT_NAMES, z, strict=True))
    assert fit["cost_l2"] == pytest.approx(np.sum(fit["residuals"] ** 2))
    assert fit["cost_l1"] == pytest.approx(ref.cost(fit["x"], raw, G, "l1"))
    l1 = ref.fit_least_squares(raw, G, loss="l1")
    assert l1["cost_l1"] <= fit["cost_l1"] * (1 + 1e-12)
    z1 = (l1["invariants"] - ref.invariants(PAPER)) / std
    # L1 is less efficient (std ~1.1-1.5 CRLB)
    assert np.all(np.abs(z1) < 6.0), dict(zip(ref.INVARIANT_NAMES, z1, strict=True))


def test_fit_triangular_zeroes_held_members() -> None:
    raw = ref.forward(PAPER, G * ref.positions(45.0))
    preset = ref.crude_preset(raw, G)
    preset[6:12] = 1e-3
    fit = ref.fit_least_squares(raw, G, preset=preset, gauge="triangular")
    assert np.all(fit["x"][[6, 7, 9]] == 0.0)


def test_fit_fix_holds_parameters() -> None:
    raw = ref.forward(PAPER, G * ref.positions(45.0))
    preset = _antisymmetric_preset(raw)
    preset[12:15] = PAPER[12:15]
    fit = ref.fit_least_squares(raw, G, preset=preset, fix=("K2_ax", "K2_ay", "K2_az"))
    np.testing.assert_array_equal(fit["x"][12:15], PAPER[12:15])
    np.testing.assert_allclose(fit["invariants"], ref.invariants(PAPER), rtol=1e-9)


def test_fit_too_few_residuals() -> None:
    raw = ref.forward(PAPER, G * ref.positions(45.0)[:10])
    with pytest.raises(ValueError, match="unknowns"):
        ref.fit_least_squares(raw, G, preset=PAPER)
