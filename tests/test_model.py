"""The sensor model of the package (Rust core behind ``beetlecal``) against the independent
numpy reference ``beetlecal.reference``: forward and inverse model (Eq. 10), residuals and cost
(Eq. 12-13), Jacobian, the position design (Sec. 3.3), the simulator, the Cramer-Rao bounds of
``observability`` and the ``AccelParams`` container."""

from __future__ import annotations

import pickle

import numpy as np
import pytest

import beetlecal as bc
from beetlecal import reference as ref

from conftest import THETA as PAPER
from conftest import G

# (row, column) of S_axz, S_axy, S_ayz, S_ayx, S_azy, S_azx in Ta (Eq. 9).
S_CELLS = ((0, 1), (0, 2), (1, 0), (1, 2), (2, 0), (2, 1))


def random_theta(rng: np.random.Generator) -> np.ndarray:
    """A sensor unlike the paper's: |K| log-uniform in [0.5, 5000] with random signs, |b| <= 0.5
    m/s^2, |S| <= 1e-2, |K2| <= 1e-4 |K| (so |2 K2 A / K| <= 0.12 at 60 g: invertible)."""
    k = rng.choice([-1.0, 1.0], 3) * 10.0 ** rng.uniform(np.log10(0.5), np.log10(5000.0), 3)
    b = rng.uniform(-0.5, 0.5, 3)
    s = rng.uniform(-1e-2, 1e-2, 6)
    k2 = k * rng.uniform(-1e-4, 1e-4, 3)
    return np.concatenate([k, b, s, k2])


def random_directions(rng: np.random.Generator, n: int) -> np.ndarray:
    u = rng.normal(size=(n, 3))
    return u / np.linalg.norm(u, axis=1, keepdims=True)


def sign_flip(theta: np.ndarray, j: int) -> np.ndarray:
    """The exact symmetry M -> M P: K_j, b_j and the S terms of row and column j change sign."""
    out = theta.copy()
    out[j] *= -1
    out[3 + j] *= -1
    for m, (r, c) in enumerate(S_CELLS):
        if r == j or c == j:
            out[6 + m] *= -1
    return out


SENSORS = {"paper": PAPER, **{f"random{s}": random_theta(np.random.default_rng(1000 + s)) for s in range(12)}}


@pytest.fixture(params=list(SENSORS), ids=list(SENSORS))
def theta(request: pytest.FixtureRequest) -> np.ndarray:
    return SENSORS[request.param].copy()


# ------------------------------------------------------------------------------------------
# forward, inverse, residuals, cost, Jacobian
# ------------------------------------------------------------------------------------------


def test_forward_matches_reference(theta: np.ndarray) -> None:
    rng = np.random.default_rng(1)
    a = rng.uniform(-60 * G, 60 * G, (300, 3))
    n = bc.AccelParams.from_array(theta).forward(a)
    expected = ref.forward(theta, a)
    assert n.shape == (300, 3)
    np.testing.assert_allclose(n, expected, rtol=0, atol=1e-13 * np.abs(expected).max())


def test_inverse_of_forward_is_identity(theta: np.ndarray) -> None:
    """inverse(forward(A)) == A to 1e-12 relative for |A_j| <= 60 g."""
    p = bc.AccelParams.from_array(theta)
    rng = np.random.default_rng(2)
    a = np.vstack(
        [
            rng.uniform(-60 * G, 60 * G, (300, 3)),
            G * random_directions(rng, 100),
            60 * G * np.array([[1, 1, 1], [-1, -1, -1], [1, -1, 1], [-1, 1, -1.0]]),
        ]
    )
    back = p.inverse(p.forward(a))
    rel = np.linalg.norm(back - a, axis=1) / np.linalg.norm(a, axis=1)
    assert rel.max() <= 1e-12


def test_inverse_matches_reference(theta: np.ndarray) -> None:
    rng = np.random.default_rng(3)
    n = ref.forward(theta, rng.uniform(-60 * G, 60 * G, (200, 3)))
    a = bc.AccelParams.from_array(theta).inverse(n)
    a_ref = ref.inverse(theta, n)
    rel = np.linalg.norm(a - a_ref, axis=1) / np.linalg.norm(a_ref, axis=1)
    assert rel.max() <= 1e-12


def test_single_row_is_accepted(theta: np.ndarray) -> None:
    p = bc.AccelParams.from_array(theta)
    a = np.array([1.0, -2.0, 9.0])
    assert p.forward(a).shape == (1, 3)
    np.testing.assert_allclose(p.inverse(p.forward(a))[0], a, rtol=1e-12)


@pytest.fixture
def noisy_raw(theta: np.ndarray) -> np.ndarray:
    """Raw outputs near 1 g with residuals far from zero (noise 1e-3 g), 40 random directions."""
    rng = np.random.default_rng(4)
    return bc.simulate_static(theta, random_directions(rng, 40), noise=1e-3, seed=5)


def test_residuals_match_reference(theta: np.ndarray, noisy_raw: np.ndarray) -> None:
    e = bc.residuals(theta, noisy_raw, G)
    e_ref = ref.residuals(theta, noisy_raw, G)
    assert e.shape == (40,)
    assert np.abs(e_ref).max() > 1e-4 * G  # the residuals are not trivially zero
    np.testing.assert_allclose(e, e_ref, rtol=0, atol=1e-12 * G)
    # an AccelParams and an array of 15 values are the same thing
    np.testing.assert_array_equal(bc.residuals(bc.AccelParams.from_array(theta), noisy_raw, G), e)


def test_residuals_depend_on_g(theta: np.ndarray, noisy_raw: np.ndarray) -> None:
    np.testing.assert_allclose(
        bc.residuals(theta, noisy_raw, 9.0), ref.residuals(theta, noisy_raw, 9.0), rtol=0, atol=1e-12 * G
    )


@pytest.mark.parametrize("loss", ["l1", "l2"])
def test_cost_matches_reference(theta: np.ndarray, noisy_raw: np.ndarray, loss: str) -> None:
    c = bc.cost(theta, noisy_raw, G, loss=loss)
    c_ref = ref.cost(theta, noisy_raw, G, loss)
    assert c == pytest.approx(c_ref, rel=1e-10)
    e = bc.residuals(theta, noisy_raw, G)
    # L2 as scipy's least_squares reports its cost: 1/2 sum e^2.
    assert c == pytest.approx(np.abs(e).sum() if loss == "l1" else 0.5 * (e**2).sum(), rel=1e-12)


def test_cost_default_is_l1(noisy_raw: np.ndarray, theta: np.ndarray) -> None:
    """Eq. (13) is the default cost."""
    assert bc.cost(theta, noisy_raw, G) == bc.cost(theta, noisy_raw, G, loss="l1")


def test_jacobian_matches_reference_analytic(theta: np.ndarray, noisy_raw: np.ndarray) -> None:
    jac = bc.jacobian(theta, noisy_raw, G)
    jac_ref = ref.jacobian_analytic(theta, noisy_raw, G)
    assert jac.shape == (40, 15)
    scale = np.linalg.norm(jac_ref, axis=0)
    assert np.all(scale > 0)
    assert (np.abs(jac - jac_ref) / scale).max() <= 1e-9


def test_jacobian_matches_finite_differences(theta: np.ndarray, noisy_raw: np.ndarray) -> None:
    jac = bc.jacobian(theta, noisy_raw, G)
    jac_fd = ref.jacobian(theta, noisy_raw, G)
    scale = np.linalg.norm(jac_fd, axis=0)
    assert (np.abs(jac - jac_fd) / scale).max() <= 1e-6


def test_jacobian_predicts_residual_change(theta: np.ndarray, noisy_raw: np.ndarray) -> None:
    """A small step along a random direction changes the residuals by J dtheta (to second order)."""
    rng = np.random.default_rng(6)
    typical = np.concatenate([np.abs(theta[:3]), np.full(3, 1.0), np.full(6, 1.0), np.abs(theta[:3]) / G])
    dtheta = 1e-7 * typical * rng.normal(size=15)
    change = bc.residuals(theta + dtheta, noisy_raw, G) - bc.residuals(theta - dtheta, noisy_raw, G)
    predicted = 2 * bc.jacobian(theta, noisy_raw, G) @ dtheta
    np.testing.assert_allclose(change, predicted, rtol=0, atol=1e-6 * np.abs(predicted).max())


# ------------------------------------------------------------------------------------------
# the position design
# ------------------------------------------------------------------------------------------


@pytest.mark.parametrize("step, rows", [(45, 24), (30, 36), (90, 12), (60, 18), (15, 72)])
def test_positions_match_reference(step: float, rows: int) -> None:
    d = bc.positions(step)
    assert d.shape == (rows, 3)
    np.testing.assert_allclose(d, ref.positions(step), rtol=0, atol=1e-15)
    np.testing.assert_allclose(np.linalg.norm(d, axis=1), 1.0, rtol=0, atol=1e-15)


def test_positions_default_is_the_papers_24() -> None:
    d = bc.positions()
    np.testing.assert_array_equal(d, bc.positions(45.0))
    # Sec. 3.3: every axis points straight up and straight down
    for j in range(3):
        assert np.isclose(d[:, j].max(), 1.0) and np.isclose(d[:, j].min(), -1.0)


@pytest.mark.parametrize("step", [0.0, -45.0, float("nan"), float("inf"), 7.0, 200.0, 360.0])
def test_positions_reject_bad_step(step: float) -> None:
    with pytest.raises(ValueError, match="step_deg"):
        bc.positions(step)


# ------------------------------------------------------------------------------------------
# the simulator
# ------------------------------------------------------------------------------------------


def test_simulate_static_is_seeded_and_repeatable() -> None:
    d = bc.positions(45)
    a = bc.simulate_static(PAPER, d, seed=7)
    assert a.shape == (24, 3)
    np.testing.assert_array_equal(a, bc.simulate_static(PAPER, d, seed=7))
    assert not np.array_equal(a, bc.simulate_static(PAPER, d, seed=8))
    # seed=None draws a fresh seed
    assert not np.array_equal(bc.simulate_static(PAPER, d), bc.simulate_static(PAPER, d))


def test_simulate_static_without_noise_is_the_forward_model(theta: np.ndarray) -> None:
    d = random_directions(np.random.default_rng(9), 50)
    raw = bc.simulate_static(theta, d, noise=0.0, seed=1)
    np.testing.assert_allclose(raw, ref.forward(theta, G * d), rtol=0, atol=1e-13 * np.abs(raw).max())
    np.testing.assert_allclose(bc.residuals(theta, raw, G), 0.0, rtol=0, atol=1e-12 * G)


def test_simulate_static_normalises_directions() -> None:
    d = random_directions(np.random.default_rng(10), 20)
    scaled = d * np.random.default_rng(11).uniform(0.1, 10, (20, 1))
    np.testing.assert_allclose(
        bc.simulate_static(PAPER, scaled, seed=3), bc.simulate_static(PAPER, d, seed=3), rtol=1e-13
    )


@pytest.mark.parametrize("samples", [1, 4, 16])
def test_simulate_static_noise_statistics(samples: int) -> None:
    """Noise is white, per axis, noise*g in the specific-force domain, and averaging k samples
    divides it by sqrt(k): the inverse model of the truth recovers A = g u + noise; the residual
    |A| - g has spread noise*g/sqrt(k)."""
    rng = np.random.default_rng(12)
    n, noise = 20000, 1e-3
    d = random_directions(rng, n)
    theta = random_theta(rng)
    raw = bc.simulate_static(theta, d, noise=noise, samples=samples, seed=13)
    sigma = noise * G / np.sqrt(samples)
    # per-axis noise of the specific force
    err = bc.AccelParams.from_array(theta).inverse(raw) - G * d
    rel_se = 1 / np.sqrt(2 * n)  # relative standard error of a standard deviation
    np.testing.assert_allclose(err.std(axis=0), sigma, rtol=5 * rel_se)
    assert np.abs(err.mean(axis=0)).max() <= 5 * sigma / np.sqrt(n)
    corr = np.corrcoef(err.T)
    assert np.abs(corr[np.triu_indices(3, 1)]).max() <= 5 / np.sqrt(n)
    # residual spread of the inverse model at the truth
    e = bc.residuals(theta, raw, G)
    assert e.std() == pytest.approx(sigma, rel=5 * rel_se)
    assert abs(e.mean()) <= 5 * sigma / np.sqrt(n) + sigma**2 / G


def test_simulate_static_bad_input() -> None:
    d = bc.positions(45)
    with pytest.raises(ValueError, match="noise"):
        bc.simulate_static(PAPER, d, noise=-1e-6)
    with pytest.raises(ValueError, match="noise"):
        bc.simulate_static(PAPER, d, noise=float("nan"))
    with pytest.raises(ValueError, match="samples"):
        bc.simulate_static(PAPER, d, samples=0)
    with pytest.raises(ValueError, match="directions"):
        bc.simulate_static(PAPER, np.zeros((3, 2)))
    with pytest.raises(ValueError, match="directions"):
        bc.simulate_static(PAPER, [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
    with pytest.raises(ValueError, match="^g: got"):
        bc.simulate_static(PAPER, d, g=0.0)


# ------------------------------------------------------------------------------------------
# observability and the Cramer-Rao bound
# ------------------------------------------------------------------------------------------


def test_observability_crlb_matches_reference_for_the_paper() -> None:
    d = bc.positions(45)
    obs = bc.observability(bc.PAPER_TRUE_PARAMS, d, noise=10e-6)
    expected = ref.crlb(PAPER, d, G, 10e-6)
    std, sym = expected["std_theta"], expected["std_sym"]
    names = bc.AccelParams.NAMES
    want = {names[i]: std[i] for i in (0, 1, 2, 3, 4, 5, 12, 13, 14)}
    want.update({"S_axz+S_ayz": sym[0], "S_axy+S_azy": sym[1], "S_ayx+S_azx": sym[2]})
    assert set(obs.crlb) == set(want)
    for key, value in want.items():
        assert obs.crlb[key] == pytest.approx(value, rel=1e-8), key
    assert list(obs.crlb_invariants) == list(bc.INVARIANT_NAMES)
    np.testing.assert_allclose(list(obs.crlb_invariants.values()), expected["std_invariants"], rtol=1e-8)
    assert obs.noise == 10e-6


def test_observability_crlb_magnitudes_for_the_paper() -> None:
    """The values quoted in the project brief for the paper's sensor, 24 positions and 10 micro-g
    (computed from the reference's Fisher matrix): ~3e-3 on K, 1.1e-4 on b, 1e-5 on each symmetric
    sum and 1e-3 on K2 -- the paper's Table 3 errors lie far below them."""
    obs = bc.observability(bc.PAPER_TRUE_PARAMS, bc.positions(45), noise=10e-6)
    bounds = {
        ("K_ax", "K_ay", "K_az"): 3e-3,
        ("b_x0", "b_y0", "b_z0"): 1.1e-4,
        ("S_axz+S_ayz", "S_axy+S_azy", "S_ayx+S_azx"): 1e-5,
        ("K2_ax", "K2_ay", "K2_az"): 1.05e-3,
    }
    for keys, value in bounds.items():
        for key in keys:
            assert obs.crlb[key] == pytest.approx(value, rel=0.06), key


def test_observability_scales_with_noise() -> None:
    d = bc.positions(45)
    a = bc.observability(PAPER, d, noise=10e-6)
    b = bc.observability(PAPER, d, noise=40e-6)
    for key in a.crlb:
        assert b.crlb[key] == pytest.approx(4 * a.crlb[key], rel=1e-9)


@pytest.mark.parametrize("name", ["random0", "random3", "random7"])
def test_observability_crlb_matches_reference_random(name: str) -> None:
    theta = SENSORS[name]
    d = bc.positions(30)
    obs = bc.observability(theta, d, noise=3e-5)
    expected = ref.crlb(theta, d, G, 3e-5)
    got = [obs.crlb[n] for n in ("K_ax", "K_ay", "K_az", "b_x0", "b_y0", "b_z0")]
    # The reference differentiates numerically (about 1e-9 relative); the two agree to ~1e-12.
    np.testing.assert_allclose(got, expected["std_theta"][:6], rtol=1e-8)
    np.testing.assert_allclose(
        [obs.crlb[n] for n in ("S_axz+S_ayz", "S_axy+S_azy", "S_ayx+S_azx")], expected["std_sym"], rtol=1e-8
    )
    np.testing.assert_allclose(list(obs.crlb_invariants.values()), expected["std_invariants"], rtol=1e-8)


def test_observability_of_the_24_position_design() -> None:
    d = bc.positions(45)
    obs = bc.observability(PAPER, d)
    assert obs.rank == 12
    assert obs.jacobian.shape == (24, 15)
    assert len(obs.singular_values) == 15
    assert np.all(np.diff(obs.singular_values) <= 0)
    assert obs.relative_singular_values[0] == pytest.approx(1.0)
    assert len(obs.null_directions) == 3  # the rotation of the frame
    assert len(obs.unobservable) == 2  # rotation and signs only: nothing "further"
    assert not any("further" in u for u in obs.unobservable)
    assert "rank 12 of 15" in str(obs)


def test_observability_from_raw_equals_from_directions() -> None:
    d = bc.positions(45)
    a = bc.observability(PAPER, d)
    b = bc.observability(PAPER, ref.forward(PAPER, G * d), kind="raw")
    assert b.rank == a.rank
    np.testing.assert_allclose(b.singular_values, a.singular_values, rtol=1e-9, atol=1e-12 * a.singular_values[0])
    for key in a.crlb:
        assert b.crlb[key] == pytest.approx(a.crlb[key], rel=1e-6)


@pytest.mark.parametrize("design", ["plane-z-15deg", "plane-z-30deg", "eleven"])
def test_observability_reports_degenerate_designs(design: str) -> None:
    """All positions in one plane (only the group about z) or fewer than 12 positions leave more
    than the rotation unobservable."""
    if design == "plane-z-15deg":
        d = bc.positions(15)[48:]  # 24 positions, all with z = 0
    elif design == "plane-z-30deg":
        d = bc.positions(30)[24:]  # 12 positions, all with z = 0
    else:
        d = bc.positions(45)[::2][:11]
    if design.startswith("plane"):
        assert np.all(d[:, 2] == 0)
    obs = bc.observability(PAPER, d)
    assert obs.rank < 12
    assert len(obs.null_directions) > 3
    assert len(obs.unobservable) == 3 and "further" in obs.unobservable[2]


def test_observability_bad_input() -> None:
    with pytest.raises(ValueError, match="noise"):
        bc.observability(PAPER, bc.positions(45), noise=0.0)
    with pytest.raises(ValueError, match="kind"):
        bc.observability(PAPER, bc.positions(45), kind="both")
    with pytest.raises(ValueError, match="directions_or_N"):
        bc.observability(PAPER, np.ones((4, 2)))
    with pytest.raises(ValueError, match="^g: got"):
        bc.observability(PAPER, bc.positions(45), g=-9.8)


# ------------------------------------------------------------------------------------------
# AccelParams
# ------------------------------------------------------------------------------------------


def test_names_units_and_order() -> None:
    assert bc.AccelParams.NAMES == ref.NAMES
    assert tuple(bc.INVARIANT_NAMES) == ref.INVARIANT_NAMES
    assert len(bc.AccelParams.UNITS) == 15
    assert bc.AccelParams.UNITS[0] == "pulses/(m/s^2)" and bc.AccelParams.UNITS[3] == "m/s^2"
    assert bc.AccelParams.UNITS[12] == "pulses/(m/s^2)^2" and bc.AccelParams.UNITS[6] == ""


def test_paper_true_params_are_table_1() -> None:
    # Table 1 of Sensors 2020, 20, 947 ("real values"), frozen here as printed in the paper.
    table1 = [
        -734.949141,
        -738.738914,
        -714.409875,
        0.00654668,
        -0.04285332,
        0.01471738,
        0.00050230,
        0.00068317,
        -0.00048500,
        -0.00035363,
        0.00023193,
        -0.00003365,
        0.003654,
        0.000644,
        -0.002654,
    ]
    np.testing.assert_array_equal(PAPER, table1)


def test_parts_and_round_trips(theta: np.ndarray) -> None:
    p = bc.AccelParams.from_array(theta)
    np.testing.assert_array_equal(p.to_array(), theta)
    np.testing.assert_array_equal(p.scale, theta[0:3])
    np.testing.assert_array_equal(p.bias, theta[3:6])
    np.testing.assert_array_equal(p.misalignment, theta[6:12])
    np.testing.assert_array_equal(p.nonlinear, theta[12:15])
    q = bc.AccelParams(theta[0:3], theta[3:6], theta[6:12], theta[12:15])
    assert q == p
    d = p.to_dict()
    assert list(d) == list(bc.AccelParams.NAMES)
    assert all(isinstance(v, float) for v in d.values())
    np.testing.assert_array_equal(bc.AccelParams.from_dict(d).to_array(), theta)
    np.testing.assert_array_equal(bc.AccelParams.from_array(list(theta)).to_array(), theta)
    # to_array is a copy: the parameters cannot be changed through it
    arr = p.to_array()
    arr[0] = 123.0
    assert p.to_array()[0] == theta[0]


def test_defaults_of_constructor() -> None:
    p = bc.AccelParams([1.0, 2.0, 3.0], [0.1, 0.2, 0.3])
    np.testing.assert_array_equal(p.misalignment, np.zeros(6))
    np.testing.assert_array_equal(p.nonlinear, np.zeros(3))


def test_ta_symmetric_sums_and_invariants(theta: np.ndarray) -> None:
    p = bc.AccelParams.from_array(theta)
    np.testing.assert_array_equal(p.Ta, ref.misalignment_matrix(theta))
    s = theta[6:12]
    np.testing.assert_allclose(p.symmetric_misalignment, [s[0] + s[2], s[1] + s[4], s[3] + s[5]], rtol=1e-15)
    np.testing.assert_allclose(p.invariants(), ref.invariants(theta), rtol=1e-14)
    assert p.invariants().shape == (12,)


def _invariants_complex(theta: np.ndarray) -> np.ndarray:
    """The invariants written out again in complex arithmetic, for complex-step derivatives."""
    s = theta[6:12]
    one = np.ones((), dtype=complex)
    ta = np.array([[one, s[0], s[1]], [s[2], one, s[3]], [s[4], s[5], one]])
    m = theta[0:3, None] * ta
    mmt = m @ m.T
    i, j = [0, 1, 2, 0, 0, 1], [0, 1, 2, 1, 2, 2]
    return np.concatenate([mmt[i, j], theta[0:3] * theta[3:6], theta[12:15]])


def test_invariant_jacobian_is_exact(theta: np.ndarray) -> None:
    """The analytic d invariants / d theta against complex-step derivatives (exact to rounding:
    f(x + ih) = f(x) + ih f'(x) + O(h^2) with no subtraction), for one theta and for a stack."""
    from beetlecal.params import _invariant_jacobian

    h = 1e-30
    steps = theta + 1j * h * np.eye(15)
    want = np.stack([_invariants_complex(x).imag / h for x in steps], -1)
    got = _invariant_jacobian(theta)
    scale = np.abs(want).max(axis=-1, keepdims=True)
    assert np.max(np.abs(got - want) / scale) < 1e-14
    stack = _invariant_jacobian(np.stack([theta, 2 * theta]))
    assert stack.shape == (2, 12, 15)
    np.testing.assert_array_equal(stack[0], got)


def test_repr_shows_names_values_and_units() -> None:
    text = repr(bc.PAPER_TRUE_PARAMS)
    for name in bc.AccelParams.NAMES:
        assert name in text
    for unit in set(bc.AccelParams.UNITS) - {""}:
        assert unit in text
    assert "-734.949141" in text


def test_pickle_round_trip(theta: np.ndarray) -> None:
    p = bc.AccelParams.from_array(theta)
    q = pickle.loads(pickle.dumps(p))
    assert q == p
    np.testing.assert_array_equal(q.to_array(), theta)


def test_equality_within_tolerance() -> None:
    p = bc.PAPER_TRUE_PARAMS
    assert p == bc.AccelParams.from_array(PAPER * (1 + 1e-14))
    assert p != bc.AccelParams.from_array(PAPER * (1 + 1e-9))
    assert p.isclose(bc.AccelParams.from_array(PAPER * (1 + 1e-10)))
    assert not p.isclose(bc.AccelParams.from_array(PAPER * (1 + 1e-7)))
    assert p.isclose(bc.AccelParams.from_array(PAPER * (1 + 1e-7)), rtol=1e-6)
    assert p != "not params"
    with pytest.raises(TypeError):
        hash(p)


@pytest.mark.parametrize("j", [0, 1, 2])
def test_sign_flip_symmetry(theta: np.ndarray, j: int, noisy_raw: np.ndarray) -> None:
    """K_j, b_j -> -K_j, -b_j with the S terms of row and column j flipped maps M to M P: every
    norm, hence every residual, and every invariant are unchanged."""
    flipped = sign_flip(theta, j)
    assert not np.array_equal(flipped, theta)
    np.testing.assert_allclose(
        bc.residuals(flipped, noisy_raw, G), bc.residuals(theta, noisy_raw, G), rtol=0, atol=1e-12 * G
    )
    np.testing.assert_allclose(
        bc.AccelParams.from_array(flipped).invariants(),
        bc.AccelParams.from_array(theta).invariants(),
        rtol=1e-14,
        atol=0,
    )
    # the forward model of the flipped sensor sees the mirrored specific force
    a = np.random.default_rng(14).normal(size=(10, 3))
    mirror = np.ones(3)
    mirror[j] = -1
    np.testing.assert_allclose(
        bc.AccelParams.from_array(flipped).forward(a * mirror), bc.AccelParams.from_array(theta).forward(a), rtol=1e-14
    )


def test_invariants_unchanged_by_a_rotation_of_the_frame() -> None:
    """M -> M R refactored as diag(K') Ta' (unit-diagonal Ta'), K' b0' = K b0: invariants equal, and
    with K2 = 0 the residuals too (the rotation cannot be observed)."""
    theta = SENSORS["random2"].copy()
    theta[12:15] = 0.0
    w = np.array([[0, -0.02, 0.01], [0.02, 0, -0.03], [-0.01, 0.03, 0]])
    r = np.linalg.solve(np.eye(3) - w, np.eye(3) + w)  # Cayley transform: an exact rotation
    assert np.allclose(r @ r.T, np.eye(3))
    m = np.diag(theta[:3]) @ ref.misalignment_matrix(theta) @ r
    k = np.diag(m).copy()
    ta = m / k[:, None]
    rotated = np.concatenate([k, theta[:3] * theta[3:6] / k, [ta[i, j] for i, j in S_CELLS], np.zeros(3)])
    np.testing.assert_allclose(
        bc.AccelParams.from_array(rotated).invariants(), bc.AccelParams.from_array(theta).invariants(), rtol=1e-12
    )
    raw = bc.simulate_static(theta, bc.positions(45), noise=1e-4, seed=2)
    np.testing.assert_allclose(bc.residuals(rotated, raw, G), bc.residuals(theta, raw, G), rtol=0, atol=1e-11 * G)


# ------------------------------------------------------------------------------------------
# bad input
# ------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "part, value",
    [
        ("scale", [np.nan, 1.0, 1.0]),
        ("bias", [0.0, np.inf, 0.0]),
        ("misalignment", [0.0] * 5 + [-np.inf]),
        ("nonlinear", [0.0, 0.0, np.nan]),
        ("scale", [1.0, 2.0]),
        ("bias", [0.0] * 4),
        ("misalignment", [0.0] * 3),
        ("nonlinear", [[0.0, 0.0], [0.0, 0.0]]),
    ],
)
def test_accelparams_rejects_bad_parts(part: str, value: list) -> None:
    parts = dict(scale=[1.0, 1.0, 1.0], bias=[0.0] * 3, misalignment=[0.0] * 6, nonlinear=[0.0] * 3)
    parts[part] = value
    with pytest.raises(ValueError, match=part):
        bc.AccelParams(**parts)


def test_from_array_and_from_dict_reject_bad_input() -> None:
    with pytest.raises(ValueError, match="theta"):
        bc.AccelParams.from_array(np.ones(14))
    with pytest.raises(ValueError, match="scale"):
        bc.AccelParams.from_array(np.r_[np.nan, PAPER[1:]])
    d = bc.PAPER_TRUE_PARAMS.to_dict()
    del d["S_ayx"]
    with pytest.raises(ValueError, match="S_ayx"):
        bc.AccelParams.from_dict(d)
    d = bc.PAPER_TRUE_PARAMS.to_dict()
    d["K_aw"] = 1.0
    with pytest.raises(ValueError, match="K_aw"):
        bc.AccelParams.from_dict(d)


@pytest.mark.parametrize("j", [0, 1, 2])
def test_zero_scale_is_rejected_by_the_model(j: int) -> None:
    theta = PAPER.copy()
    theta[j] = 0.0
    name = bc.AccelParams.NAMES[j]
    raw = ref.forward(PAPER, G * bc.positions(45))
    for call in (
        lambda: bc.AccelParams.from_array(theta).inverse(raw),
        lambda: bc.AccelParams.from_array(theta).forward(raw),
        lambda: bc.residuals(theta, raw, G),
        lambda: bc.cost(theta, raw, G),
        lambda: bc.jacobian(theta, raw, G),
        lambda: bc.simulate_static(theta, bc.positions(45), seed=1),
    ):
        with pytest.raises(ValueError, match=name):
            call()


def test_singular_ta_is_rejected_by_the_model() -> None:
    theta = PAPER.copy()
    theta[6] = theta[8] = 1.0  # rows x and y of Ta equal: [1, 1, .], [1, 1, .]
    theta[7] = theta[9] = 0.0
    assert abs(np.linalg.det(ref.misalignment_matrix(theta))) < 1e-12
    raw = ref.forward(PAPER, G * bc.positions(45))
    for call in (
        lambda: bc.residuals(theta, raw, G),
        lambda: bc.AccelParams.from_array(theta).inverse(raw),
        lambda: bc.simulate_static(theta, bc.positions(45), seed=1),
    ):
        with pytest.raises(ValueError, match="misalignment"):
            call()


def test_model_functions_reject_bad_input() -> None:
    raw = ref.forward(PAPER, G * bc.positions(45))
    p = bc.PAPER_TRUE_PARAMS
    with pytest.raises(ValueError, match="^A: "):
        p.forward(np.zeros((4, 2)))
    with pytest.raises(ValueError, match="^A: "):
        p.forward([[np.nan, 0.0, 0.0]])
    with pytest.raises(ValueError, match="^N: "):
        p.inverse(np.zeros((2, 4)))
    with pytest.raises(ValueError, match="^N: "):
        bc.residuals(p, np.where(np.arange(72).reshape(24, 3) == 7, np.inf, raw), G)
    with pytest.raises(ValueError, match="^N: "):
        bc.jacobian(p, raw[:, :2], G)
    with pytest.raises(ValueError, match="^g: got"):
        bc.residuals(p, raw, 0.0)
    with pytest.raises(ValueError, match="^g: got"):
        bc.cost(p, raw, float("nan"))
    with pytest.raises(ValueError, match="loss"):
        bc.cost(p, raw, G, loss="l3")
    with pytest.raises(ValueError, match="params"):
        bc.residuals(np.ones(14), raw, G)
    with pytest.raises(ValueError, match="params"):
        bc.residuals(np.r_[PAPER[:5], np.nan, PAPER[6:]], raw, G)


@pytest.mark.parametrize("rows", ["one plane", "eleven positions"])
def test_observability_gives_no_error_bars_where_the_design_cannot_determine_the_model(rows: str) -> None:
    """The covariance is the core's, which refuses a design that cannot determine the model: the
    Cramer-Rao numbers are then NaN, not a pseudo-inverse's value for what the data do not see."""
    d = bc.positions(45.0)
    design = d[:8] if rows == "one plane" else d[::2][:11]
    obs = bc.observability(PAPER, design, g=G)
    assert obs.rank < 12
    assert np.all(np.isnan(obs.covariance)) and all(np.isnan(v) for v in obs.crlb.values())
