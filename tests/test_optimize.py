"""Tests of the BAS and BSAS optimizers (``beetlecal.Bas``, ``beetlecal.Bsas``).

Everything here is observable from Python: final costs, the history, the callback's progress
(``step``, ``antenna``), and the points the objective is asked to evaluate. Runs are seeded, so
every assertion is deterministic; thresholds are set well clear of the values these seeds give,
so that they test the algorithm, not one lucky draw.
"""

from __future__ import annotations

import copy
import itertools
import pickle

import numpy as np
import pytest

import beetlecal as bc

# --------------------------------------------------------------------------- test functions


def sphere(x: np.ndarray) -> float:
    return float(np.sum(np.square(x)))


def rosenbrock(x: np.ndarray) -> float:
    return float(np.sum(100.0 * (x[1:] - x[:-1] ** 2) ** 2 + (1.0 - x[:-1]) ** 2))


def rastrigin(x: np.ndarray) -> float:
    return float(10.0 * x.size + np.sum(x * x - 10.0 * np.cos(2.0 * np.pi * x)))


def v_sphere(X: np.ndarray) -> np.ndarray:
    return np.sum(X * X, axis=1)


def v_rosenbrock(X: np.ndarray) -> np.ndarray:
    return np.sum(100.0 * (X[:, 1:] - X[:, :-1] ** 2) ** 2 + (1.0 - X[:, :-1]) ** 2, axis=1)


def v_rastrigin(X: np.ndarray) -> np.ndarray:
    return 10.0 * X.shape[1] + np.sum(X * X - 10.0 * np.cos(2.0 * np.pi * X), axis=1)


def v_griewank(X: np.ndarray) -> np.ndarray:
    i = np.arange(1, X.shape[1] + 1)
    return 1.0 + np.sum(X * X, axis=1) / 4000.0 - np.prod(np.cos(X / np.sqrt(i)), axis=1)


def rosenbrock_start(n: int) -> np.ndarray:
    """The classical start (-1.2, 1, -1.2, 1, ...)."""
    x0 = np.full(n, -1.2)
    x0[1::2] = 1.0
    return x0


class Counting:
    """A scalar objective that counts its calls and records every point it sees."""

    def __init__(self, fun):
        self.fun = fun
        self.calls = 0
        self.points: list[np.ndarray] = []

    def __call__(self, x: np.ndarray) -> float:
        self.calls += 1
        self.points.append(np.array(x, copy=True))
        return self.fun(x)


class Batches:
    """A vectorized objective that records every batch (shape (k, n)) and the values it returned."""

    def __init__(self, vfun):
        self.vfun = vfun
        self.batches: list[np.ndarray] = []
        self.values: list[np.ndarray] = []

    def __call__(self, X: np.ndarray) -> np.ndarray:
        X = np.array(X, copy=True)
        v = np.asarray(self.vfun(X), dtype=float)
        self.batches.append(X)
        self.values.append(v)
        return v

    def iterations(self):
        """(antennae, antenna values, positions, position values) of each iteration, in order.

        Call 0 is f(x0); each iteration then makes one call for the 2m antennae (rows 2b and
        2b+1: beetle b's left and right antenna) and one for the m new positions."""
        b, v = self.batches[1:], self.values[1:]
        return [(b[i], v[i], b[i + 1], v[i + 1]) for i in range(0, len(b), 2)]


def steps_of(opt, fun, x0, **kwargs):
    """Runs opt and returns (result, [progress dicts]) with the callback's progress recorded."""
    seen = []
    result = opt.minimize(fun, x0, callback=lambda p: seen.append(p), **kwargs)
    return result, seen


def constant(x: np.ndarray) -> float:
    return 1.0


# --------------------------------------------------------------------------- convergence

# Settings for BAS in more than 2 dimensions: with the paper's c_s = 0.9 the step is gone after
# ~40 iterations, far too few for one beetle in 10-30 dimensions; slower decays and more
# iterations let it converge (the budget is still fewer evaluations than BSAS's default).
BAS_SLOW = {
    2: {},
    10: dict(step_decay=0.99, antenna_decay=0.99, max_iter=3000),
    30: dict(step_decay=0.995, antenna_decay=0.995, max_iter=6000),
}


@pytest.mark.parametrize("n", [2, 10, 30])
def test_bsas_converges_on_sphere(n):
    x0 = np.full(n, 2.0)
    # Default (paper) settings: 300 iterations, 10 beetles. The achievable precision is limited
    # by the step left after 300 iterations (~1e-7 in 30-D), hence the looser 30-D threshold.
    threshold = 1e-10 if n <= 10 else 1e-5
    for seed in range(5):
        r = bc.Bsas(seed=seed).minimize(v_sphere, x0, vectorized=True)
        assert r.fun < threshold, (seed, r.fun)
        # fun is f(x) at the reported x, not a value from elsewhere in the run.
        assert r.fun == v_sphere(r.x[None])[0]


@pytest.mark.parametrize("n", [2, 10, 30])
def test_bas_converges_on_sphere(n):
    x0 = np.full(n, 2.0)
    for seed in range(5):
        r = bc.Bas(seed=seed, **BAS_SLOW[n]).minimize(v_sphere, x0, vectorized=True)
        assert r.fun < 1e-12, (seed, r.fun)


def test_bas_with_paper_settings_stalls_in_high_dimension():
    """Documents a limitation rather than a bug: one beetle with c_s = 0.9 has a total travel of
    about s/(1-c_s) ~ 10 and far too few iterations to find descent directions in 30-D."""
    r = bc.Bas(seed=0).minimize(v_sphere, np.full(30, 2.0), vectorized=True)
    assert r.fun > 1.0
    assert r.fun < 120.0  # but it does improve on f(x0) = 120


def test_rosenbrock_2d():
    x0 = rosenbrock_start(2)
    for seed in range(5):
        r = bc.Bsas(seed=seed).minimize(v_rosenbrock, x0, vectorized=True)
        assert r.fun < 1e-10, (seed, r.fun)
        np.testing.assert_allclose(r.x, [1.0, 1.0], atol=1e-4)
    # One beetle creeps along the valley: it gets close, not to 1e-10.
    bas = [bc.Bas(seed=s, **BAS_SLOW[10]).minimize(v_rosenbrock, x0, vectorized=True).fun for s in range(5)]
    assert np.median(bas) < 0.1


def test_rosenbrock_10d_and_30d():
    x0 = rosenbrock_start(10)
    slow = dict(step_decay=0.99, antenna_decay=0.99, max_iter=3000)
    fs = [bc.Bsas(seed=s, **slow).minimize(v_rosenbrock, x0, vectorized=True).fun for s in range(5)]
    # Below ~3.99, the value of Rosenbrock's local minimum near (-1, 1, ..., 1) in 4-7 D.
    assert np.median(fs) < 1.0, fs
    x0 = rosenbrock_start(30)
    f0 = rosenbrock(x0)  # 702.2
    fs = [bc.Bsas(seed=s).minimize(v_rosenbrock, x0, vectorized=True).fun for s in range(5)]
    assert max(fs) < 0.05 * f0, fs


def _medians(vfun, n, box, seeds):
    """Median final costs of BAS and BSAS (paper settings) and of f(x0), x0 uniform in the box."""
    bas, bsas, f0 = [], [], []
    for s in seeds:
        x0 = np.random.default_rng(1000 + s).uniform(-box, box, n)
        f0.append(vfun(x0[None])[0])
        bas.append(bc.Bas(seed=s).minimize(vfun, x0, vectorized=True).fun)
        bsas.append(bc.Bsas(seed=s).minimize(vfun, x0, vectorized=True).fun)
    return np.median(bas), np.median(bsas), np.median(f0)


@pytest.mark.parametrize("n", [2, 10, 30])
def test_bsas_beats_bas_on_rastrigin(n):
    """The paper's claim (Sec. 2): the swarm finds better minima of multimodal functions.
    Medians over 20 seeds (same budget of iterations, as in the paper)."""
    bas, bsas, f0 = _medians(v_rastrigin, n, 5.12, range(20))
    assert bsas < bas, (bsas, bas)
    # And an absolute level: in 2-D BSAS usually ends in the global basin or the first ring
    # of local minima (f ~ 1); in 10-30 D it at least removes a third of the start cost.
    if n == 2:
        assert bsas < 2.0
    else:
        assert bsas < 0.67 * f0, (bsas, f0)


@pytest.mark.parametrize("n", [10, 30])
def test_bsas_beats_bas_on_griewank(n):
    bas, bsas, f0 = _medians(v_griewank, n, 10.0, range(20))
    assert bsas < 0.5 * bas, (bsas, bas)
    assert bsas < 0.2, bsas  # global minimum 0; f(x0) ~ 1


def test_rastrigin_scalar_runs_converge_too():
    """The convergence tests above use vectorized=True for speed; one scalar check. With the
    paper's step (0.98) and antenna (2.0) the first moves leave any basin of Rastrigin (period 1);
    short ones make BSAS a local search that finds the bottom of the basin it starts in."""
    r = bc.Bsas(seed=3, step=0.1, antenna=0.2).minimize(rastrigin, np.array([0.3, -0.2]))
    assert r.fun < 1e-8
    r = bc.Bsas(seed=3, step=0.1, antenna=0.2).minimize(rastrigin, np.array([1.3, -2.2]))
    np.testing.assert_allclose(r.x, [1.0, -2.0], atol=0.02)  # the local minimum near (1, -2)


# --------------------------------------------------------------------------- determinism


@pytest.mark.parametrize("cls", [bc.Bas, bc.Bsas])
def test_same_seed_is_bit_identical(cls):
    x0 = np.array([1.5, -0.5, 2.0])
    a = cls(seed=42).minimize(rastrigin, x0)
    b = cls(seed=42).minimize(rastrigin, x0)
    assert a.x.tobytes() == b.x.tobytes()
    assert a.history.tobytes() == b.history.tobytes()
    assert a.fun == b.fun and a.nfev == b.nfev and a.nit == b.nit
    # The same optimizer object run twice: its seed is not consumed.
    opt = cls(seed=42)
    c = opt.minimize(rastrigin, x0)
    d = opt.minimize(rastrigin, x0)
    assert c.history.tobytes() == d.history.tobytes() == a.history.tobytes()


@pytest.mark.parametrize("cls", [bc.Bas, bc.Bsas])
def test_seed_accepts_numpy_integers_and_the_full_u64_range(cls):
    x0 = np.array([1.0, 1.0])
    a = cls(seed=7, max_iter=20).minimize(sphere, x0)
    b = cls(seed=np.uint64(7), max_iter=20).minimize(sphere, x0)
    assert a.history.tobytes() == b.history.tobytes()
    big = cls(seed=2**64 - 1, max_iter=20).minimize(sphere, x0)
    assert big.nit == 20


@pytest.mark.parametrize("cls", [bc.Bas, bc.Bsas])
def test_different_seeds_differ(cls):
    x0 = np.array([1.5, -0.5, 2.0])
    runs = [cls(seed=s, max_iter=50).minimize(sphere, x0) for s in range(5)]
    xs = {r.x.tobytes() for r in runs}
    assert len(xs) == 5


@pytest.mark.parametrize("cls", [bc.Bas, bc.Bsas])
def test_seed_none_draws_a_fresh_seed_each_run(cls):
    x0 = np.array([1.5, -0.5, 2.0])
    opt = cls(max_iter=50)
    assert opt.seed is None
    runs = [opt.minimize(sphere, x0) for _ in range(4)]
    assert len({r.x.tobytes() for r in runs}) == 4


# --------------------------------------------------------------------------- accounting


@pytest.mark.parametrize(
    "opt, m",
    [
        (bc.Bas(seed=1, max_iter=40), 1),
        (bc.Bsas(seed=1, max_iter=40, beetles=1), 1),
        (bc.Bsas(seed=1, max_iter=40, beetles=4), 4),
        (bc.Bsas(seed=1, max_iter=40), 10),
    ],
)
def test_nfev_counts_every_evaluation(opt, m):
    f = Counting(rastrigin)
    seen = []
    r = opt.minimize(f, np.array([1.0, 2.0, 3.0]), callback=seen.append)
    assert r.nit == 40
    assert r.nfev == f.calls == 1 + 3 * m * r.nit
    # The progress seen by the callback is counted the same way after every iteration.
    assert [p.nit for p in seen] == list(range(1, 41))
    assert [p.nfev for p in seen] == [1 + 3 * m * k for k in range(1, 41)]


@pytest.mark.parametrize("cls", [bc.Bas, bc.Bsas])
def test_nfev_after_early_stops(cls):
    f = Counting(sphere)
    r = cls(seed=2).minimize(f, np.array([1.0, 1.0]), target=1e-3)
    assert r.status == 2
    m = 1 if cls is bc.Bas else 10
    assert r.nfev == f.calls == 1 + 3 * m * r.nit

    def stop(p):
        if p.nit == 7:
            raise StopIteration

    f = Counting(sphere)
    r = cls(seed=2).minimize(f, np.array([1.0, 1.0]), callback=stop)
    assert r.nit == 7 and r.nfev == f.calls == 1 + 3 * m * 7


# --------------------------------------------------------------------------- history


@pytest.mark.parametrize("cls", [bc.Bas, bc.Bsas])
@pytest.mark.parametrize("fun", [sphere, rastrigin, rosenbrock])
def test_history_is_the_best_so_far(cls, fun):
    x0 = np.array([2.5, -1.5, 0.7, 3.1])
    seen = []
    r = cls(seed=5, max_iter=120).minimize(fun, x0, callback=seen.append)
    h = r.history
    assert isinstance(h, np.ndarray) and h.dtype == np.float64
    assert h.shape == (r.nit + 1,)
    assert h[0] == fun(x0)
    assert h[-1] == r.fun
    assert np.all(np.diff(h) <= 0.0)
    assert r.fun == fun(r.x)  # fun is the value at x, not a stale one
    assert [p.fun for p in seen] == list(h[1:])
    assert r.fun < h[0]


def test_bas_moves_to_worse_points_but_history_keeps_the_best():
    """BAS (Algorithm 1) moves every iteration, improving or not; the best is kept aside.
    Checked on the points it evaluates: each iteration's antennae are centred on the previous
    *position*, which is sometimes worse than the best so far."""
    rec = Batches(v_rastrigin)
    r = bc.Bas(seed=0, max_iter=100).minimize(rec, np.array([2.2, -3.1]), vectorized=True)
    its = rec.iterations()
    assert len(its) == r.nit
    prev = rec.batches[0][0]
    worse = 0
    for k, (ant, _, pos, vals) in enumerate(its, start=1):
        np.testing.assert_allclose((ant[0] + ant[1]) / 2, prev, rtol=0, atol=1e-12)
        worse += vals[0] > r.history[k - 1]
        assert r.history[k] == min(r.history[k - 1], vals[0])
        prev = pos[0]
    assert worse > 10  # it does wander uphill


# --------------------------------------------------------------------------- vectorized


@pytest.mark.parametrize("opt", [bc.Bas(seed=9, max_iter=60), bc.Bsas(seed=9, max_iter=60, beetles=6)])
def test_vectorized_equals_scalar_bit_for_bit(opt):
    x0 = np.array([1.2, -0.3, 2.2, 0.1])
    scalar = opt.minimize(rastrigin, x0)
    rec = Batches(v_rastrigin)
    vector = opt.minimize(rec, x0, vectorized=True)
    assert scalar.x.tobytes() == vector.x.tobytes()
    assert scalar.history.tobytes() == vector.history.tobytes()
    assert scalar.nfev == vector.nfev
    # Exactly one call for x0, then two per iteration: 2m antennae, then m positions.
    m = opt.settings.get("beetles", 1)
    assert len(rec.batches) == 1 + 2 * vector.nit
    assert rec.batches[0].shape == (1, 4)
    np.testing.assert_array_equal(rec.batches[0][0], x0)
    for ant, _, pos, _ in rec.iterations():
        assert ant.shape == (2 * m, 4)
        assert pos.shape == (m, 4)


def test_vectorized_accepts_a_list_and_any_float_dtype():
    x0 = np.array([1.0, 2.0])
    ref = bc.Bsas(seed=1, max_iter=30).minimize(sphere, x0)
    as_list = bc.Bsas(seed=1, max_iter=30).minimize(lambda X: [float(v) for v in v_sphere(X)], x0, vectorized=True)
    as_f32 = bc.Bsas(seed=1, max_iter=30).minimize(lambda X: v_sphere(X).astype(np.float32), x0, vectorized=True)
    assert ref.history.tobytes() == as_list.history.tobytes()
    assert as_f32.nit == 30 and np.all(np.diff(as_f32.history) <= 0)


def test_inputs_are_not_mutated_and_fun_may_scribble_on_its_argument():
    x0 = np.array([1.0, 2.0, 3.0])
    keep = x0.copy()
    ref = bc.Bsas(seed=4, max_iter=30).minimize(sphere, x0)

    def vandal(x):
        value = sphere(x)
        x[:] = 1e9  # must not leak into the search
        return value

    r = bc.Bsas(seed=4, max_iter=30).minimize(vandal, x0, callback=lambda p: p.x.fill(-1e9))
    np.testing.assert_array_equal(x0, keep)
    assert r.history.tobytes() == ref.history.tobytes()
    assert r.x is not x0


# --------------------------------------------------------------------------- callback and errors


@pytest.mark.parametrize("cls", [bc.Bas, bc.Bsas])
def test_stopiteration_in_callback_ends_the_run_as_a_success(cls):
    calls = []

    def cb(p):
        calls.append(p)
        assert isinstance(p, bc.OptimizeResult)
        assert set(p) >= {"x", "fun", "nit", "nfev", "step", "antenna"}
        if p.nit == 5:
            raise StopIteration

    r = cls(seed=0).minimize(sphere, np.array([1.0, 2.0]), callback=cb)
    assert r.success is True
    assert r.status == 4
    assert "callback" in r.message
    assert r.nit == 5 and len(calls) == 5 and len(r.history) == 6
    np.testing.assert_array_equal(r.x, calls[-1].x)
    assert r.fun == calls[-1].fun


class Boom(Exception):
    pass


def _raising_fun(after: int, err: BaseException, vectorized: bool = False):
    state = {"calls": 0}

    def exploding_fun(x):
        state["calls"] += 1
        if state["calls"] > after:
            raise err
        return v_sphere(x) if vectorized else sphere(x)

    return exploding_fun


@pytest.mark.parametrize("cls", [bc.Bas, bc.Bsas])
@pytest.mark.parametrize("after", [0, 17])  # at x0, and mid-run
@pytest.mark.parametrize("vectorized", [False, True])
def test_exception_from_fun_propagates_unchanged(cls, after, vectorized):
    err = Boom("from fun")
    with pytest.raises(Boom) as info:
        cls(seed=0).minimize(_raising_fun(after, err, vectorized), np.array([1.0, 2.0]), vectorized=vectorized)
    assert info.value is err
    assert any(entry.name == "exploding_fun" for entry in info.traceback)


@pytest.mark.parametrize("err", [KeyboardInterrupt(), StopIteration(), ZeroDivisionError("x")])
def test_any_exception_from_fun_propagates_even_stopiteration(err):
    """Only the callback's StopIteration means "stop"; from fun it is an error like any other."""
    with pytest.raises(type(err)) as info:
        bc.Bsas(seed=0).minimize(_raising_fun(5, err), np.array([1.0, 2.0]))
    assert info.value is err


@pytest.mark.parametrize("cls", [bc.Bas, bc.Bsas])
def test_exception_from_callback_propagates_unchanged(cls):
    err = Boom("from callback")

    def exploding_callback(p):
        if p.nit == 3:
            raise err

    with pytest.raises(Boom) as info:
        cls(seed=0).minimize(sphere, np.array([1.0, 2.0]), callback=exploding_callback)
    assert info.value is err
    assert any(entry.name == "exploding_callback" for entry in info.traceback)


# --------------------------------------------------------------------------- target, max_iter, resolution


@pytest.mark.parametrize("cls", [bc.Bas, bc.Bsas])
def test_target_stops_at_the_first_iteration_reaching_it(cls):
    r = cls(seed=3).minimize(sphere, np.array([1.0, -1.0]), target=1e-4)
    assert r.status == 2 and r.success
    assert "target" in r.message
    assert r.fun <= 1e-4 < r.history[-2]
    assert r.nit < 300


def test_target_already_met_at_x0():
    f = Counting(sphere)
    r = bc.Bsas(seed=0).minimize(f, np.array([0.1, 0.1]), target=1.0)
    assert r.status == 2 and r.nit == 0 and r.nfev == f.calls == 1
    assert list(r.history) == [sphere(np.array([0.1, 0.1]))]


@pytest.mark.parametrize("cls", [bc.Bas, bc.Bsas])
def test_max_iter_zero_returns_x0(cls):
    x0 = np.array([0.5, -2.0, 3.0])
    f = Counting(rastrigin)
    r = cls(max_iter=0, seed=0).minimize(f, x0)
    np.testing.assert_array_equal(r.x, x0)
    assert r.x is not x0
    assert r.nit == 0 and r.nfev == f.calls == 1
    assert r.fun == rastrigin(x0)
    assert list(r.history) == [rastrigin(x0)]
    # scipy's convention: a run that only used up its budget is not a success.
    assert r.status == 1 and not r.success


@pytest.mark.parametrize("cls", [bc.Bas, bc.Bsas])
def test_max_iter_reached(cls):
    r = cls(seed=0, max_iter=25).minimize(sphere, np.array([1.0, 2.0]))
    assert r.status == 1 and r.nit == 25 and r.success is False
    assert "maximum number of iterations" in r.message


def test_step_resolution_ends_the_run_with_status_3():
    # Resolutions s_0/(1-c_s) = 2e-3 and d_0/(1-c_d) = 1e-3/0.3; the run ends once *both*
    # lengths are within twice theirs, long before max_iter. The antenna decays more slowly, so
    # the step reaches its resolution first and the run goes on until the antenna does too.
    opt = bc.Bas(
        seed=0, step=1.0, antenna=1.0, step_decay=0.5, antenna_decay=0.7, min_step=1e-3, min_antenna=1e-3, max_iter=1000
    )
    r, seen = steps_of(opt, sphere, np.array([1.0, 2.0]))
    assert r.status == 3 and r.success
    assert "resolution" in r.message
    assert r.nit == len(seen) < 100
    step_floor, antenna_floor = 2e-3, 1e-3 / 0.3
    assert seen[-1].step <= 2 * step_floor and seen[-1].antenna <= 2 * antenna_floor
    assert seen[-2].antenna > 2 * antenna_floor
    first_small_step = next(k for k, p in enumerate(seen) if p.step <= 2 * step_floor)
    assert first_small_step + 3 < len(seen) - 1


def test_bsas_step_resolution_on_a_constant_function():
    opt = bc.Bsas(seed=0, p_st=1.0, step_decay=0.5, antenna_decay=0.5, min_step=1e-3, min_antenna=1e-3, max_iter=1000)
    r = opt.minimize(constant, np.zeros(3))
    assert r.status == 3 and r.nit < 50


# --------------------------------------------------------------------------- bounds and scale


@pytest.mark.parametrize("cls", [bc.Bas, bc.Bsas])
def test_bounds_clip_every_evaluated_point(cls):
    lower, upper = np.array([-1.0, 0.0, -0.5]), np.array([1.0, 0.5, 2.0])
    f = Counting(lambda x: sphere(x - np.array([3.0, -2.0, 0.7])))  # optimum outside the box
    r = cls(seed=1).minimize(f, np.array([0.5, 0.25, 0.0]), bounds=(lower, upper))
    pts = np.array(f.points)
    assert len(pts) == r.nfev
    assert np.all(pts >= lower) and np.all(pts <= upper)
    assert np.all(r.x >= lower) and np.all(r.x <= upper)
    if cls is bc.Bsas:  # the constrained optimum is the box's nearest point
        np.testing.assert_allclose(r.x, [1.0, 0.0, 0.7], atol=1e-6)
    # Clipping really happened: some antennae landed exactly on a face of the box.
    assert np.any(pts == upper) or np.any(pts == lower)


def test_x0_outside_the_bounds_is_clipped_into_them():
    f = Counting(sphere)
    r = bc.Bsas(seed=0, max_iter=5).minimize(f, np.array([5.0, -5.0]), bounds=([-1, -1], [1, 1]))
    np.testing.assert_array_equal(f.points[0], [1.0, -1.0])
    assert r.history[0] == 2.0


def test_infinite_bounds_change_nothing():
    x0 = np.array([1.0, -2.0])
    free = bc.Bsas(seed=8, max_iter=50).minimize(rastrigin, x0)
    boxed = bc.Bsas(seed=8, max_iter=50).minimize(rastrigin, x0, bounds=([-np.inf] * 2, [np.inf] * 2))
    assert free.history.tobytes() == boxed.history.tobytes()


def test_equal_bounds_pin_a_coordinate():
    f = Counting(sphere)
    r = bc.Bsas(seed=0).minimize(f, np.array([1.0, 3.0]), bounds=([-5, 3.0], [5, 3.0]))
    assert np.all(np.array(f.points)[:, 1] == 3.0)
    assert r.x[1] == 3.0 and abs(r.x[0]) < 1e-6


def test_first_antennae_and_step_have_the_documented_lengths():
    """Eq. (2)-(5): antennae at x0 +- d*dir and the move s*dir, with |dir| = 1; with a scale,
    the lengths are in units of the scale: x = x0 + scale * u."""
    x0 = np.array([1.0, 2.0, 3.0])
    scale = np.array([1e-3, 1.0, 1e3])
    for sc in (None, scale):
        rec = Batches(v_sphere)
        bc.Bas(seed=2, max_iter=1, step=0.5, antenna=2.0).minimize(rec, x0, scale=sc, vectorized=True)
        ant, _, pos, _ = rec.iterations()[0]
        u = 1.0 if sc is None else sc
        np.testing.assert_allclose(np.linalg.norm((ant - x0) / u, axis=1), [2.0, 2.0], rtol=1e-12)
        np.testing.assert_allclose(np.linalg.norm((pos[0] - x0) / u), 0.5, rtol=1e-12)


def test_scale_makes_a_badly_scaled_problem_solvable():
    s = np.array([1e-3, 1.0, 1e3])
    c = np.array([1.0, 1.0, 1.0]) * s  # the optimum is one scale unit away on every coordinate

    def badly_scaled(X):
        return np.sum(((X - c) / s) ** 2, axis=1)

    x0 = np.zeros(3)  # f(x0) = 3
    for seed in range(3):
        with_scale = bc.Bsas(seed=seed).minimize(badly_scaled, x0, scale=s, vectorized=True)
        without = bc.Bsas(seed=seed).minimize(badly_scaled, x0, vectorized=True)
        assert with_scale.fun < 1e-8, with_scale.fun
        np.testing.assert_allclose(with_scale.x, c, rtol=1e-4)
        # Unscaled, the 1e3 coordinate cannot travel 1000 with steps <= 0.98 in 300 iterations.
        assert without.fun > 0.1, without.fun


# --------------------------------------------------------------------------- non-finite values


def _nan_outside(value=np.nan):
    def f(x):
        if np.any(np.abs(x) > 1.0):
            return value
        return sphere(x - 0.5)

    return f


@pytest.mark.parametrize("cls", [bc.Bas, bc.Bsas])
@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_values_count_as_worse(cls, bad):
    f = Counting(_nan_outside(bad))
    r = cls(seed=0).minimize(f, np.zeros(2))
    values = np.array([f.fun(p) for p in f.points])
    assert not np.all(np.isfinite(values))  # the run did see non-finite values
    assert np.isfinite(r.fun) and np.all(np.isfinite(r.history))
    assert np.all(np.abs(r.x) <= 1.0)
    assert r.fun <= r.history[0]
    if cls is bc.Bsas:
        assert r.fun < 1e-10


def test_a_swarm_in_a_non_finite_region_keeps_its_best():
    """Every point but x0 is nan: nothing ever improves, x stays x0."""
    x0 = np.array([0.25, -0.5])

    def only_x0(x):
        return 1.0 if np.array_equal(x, x0) else np.nan

    r = bc.Bsas(seed=0, max_iter=20).minimize(only_x0, x0)
    np.testing.assert_array_equal(r.x, x0)
    assert r.fun == 1.0 and np.all(r.history == 1.0)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_f_at_x0_is_a_value_error(bad):
    with pytest.raises(ValueError, match=r"fun\(x0\)"):
        bc.Bsas(seed=0).minimize(lambda x: bad, np.zeros(2))
    with pytest.raises(ValueError, match=r"fun\(x0\)"):
        bc.Bas(seed=0).minimize(lambda X: np.full(len(X), bad), np.zeros(2), vectorized=True)


# --------------------------------------------------------------------------- BSAS choices


def _bsas_record(vfun, x0, **settings):
    rec = Batches(vfun)
    seen = []
    r = bc.Bsas(**settings).minimize(rec, x0, vectorized=True, callback=seen.append)
    return r, rec.iterations(), seen


def test_bsas_every_beetle_starts_from_the_best_position():
    x0 = np.array([2.5, -1.0, 0.5])
    r, its, seen = _bsas_record(v_rastrigin, x0, seed=3, beetles=5, max_iter=80)
    prev = x0
    for (ant, _, _, _), p in zip(its, seen, strict=True):
        np.testing.assert_allclose((ant[0::2] + ant[1::2]) / 2, np.tile(prev, (5, 1)), rtol=0, atol=1e-12)
        prev = p.x


def test_bsas_p_pos_1_takes_the_best_improving_beetle():
    x0 = np.array([2.5, -1.0, 0.5, 1.5])
    r, its, seen = _bsas_record(v_rastrigin, x0, seed=1, beetles=8, p_pos=1.0, max_iter=100)
    h = r.history
    successes = 0
    for k, ((_, _, pos, vals), p) in enumerate(zip(its, seen, strict=True), start=1):
        if np.any(vals < h[k - 1]):
            successes += 1
            i = int(np.argmin(vals))
            assert h[k] == vals[i]
            np.testing.assert_array_equal(p.x, pos[i])
        else:
            assert h[k] == h[k - 1]
    assert successes > 10


def test_bsas_p_pos_0_takes_a_random_improving_beetle():
    x0 = np.full(4, 3.0)
    r, its, seen = _bsas_record(v_sphere, x0, seed=1, beetles=8, p_pos=0.0, max_iter=100)
    h = r.history
    took_min = took_other = 0
    for k, ((_, _, pos, vals), p) in enumerate(zip(its, seen, strict=True), start=1):
        improving = np.flatnonzero(vals < h[k - 1])
        if improving.size == 0:
            assert h[k] == h[k - 1]
            continue
        chosen = [i for i in improving if np.array_equal(pos[i], p.x)]
        assert len(chosen) == 1 and h[k] == vals[chosen[0]]  # always one of the improvers
        if improving.size >= 2:
            if vals[chosen[0]] == vals[improving].min():
                took_min += 1
            else:
                took_other += 1
    # Uniform among M >= 2 improvers: mostly not the best one, but sometimes.
    assert took_other > took_min > 0


def _shrunk(seen, initial):
    """True at each iteration whose step is smaller than the one before."""
    steps = [initial] + [p.step for p in seen]
    return [b < a for a, b in itertools.pairwise(steps)]


def _expected_lengths(n, shrinks, s, c, s0):
    out = []
    for k in range(n):
        if shrinks[k]:
            s = c * s + s0  # Eq. (6), in the same float operations as the core
        out.append(s)
    return out


def test_bsas_constant_function_p_st_0_shrinks_every_n_st_plus_1_failures():
    """Nothing ever improves on a constant; with p_st = 0 only the forced shrink acts: after
    n_st = 2 failures without a shrink, the 3rd shrinks, so the step shrinks exactly at
    iterations 3, 6, 9, ..."""
    opt = bc.Bsas(seed=0, p_st=0.0, n_st=2, max_iter=60)
    r, seen = steps_of(opt, constant, np.zeros(3))
    shrinks = [k % 3 == 0 for k in range(1, 61)]
    assert _shrunk(seen, 0.98) == shrinks
    # Exact values: s <- c_s s + s_0 and d <- c_d d + d_0 at those iterations only.
    assert [p.step for p in seen] == _expected_lengths(60, shrinks, 0.98, 0.9, 2.22e-16)
    assert [p.antenna for p in seen] == _expected_lengths(60, shrinks, 2.0, 0.9, 2.22e-16)
    assert np.all(r.history == 1.0)


@pytest.mark.parametrize("n_st", [0, 1, 4])
def test_bsas_forced_shrink_period_is_n_st_plus_1(n_st):
    r, seen = steps_of(bc.Bsas(seed=0, p_st=0.0, n_st=n_st, max_iter=40), constant, np.zeros(2))
    assert _shrunk(seen, 0.98) == [k % (n_st + 1) == 0 for k in range(1, 41)]


def test_bsas_p_st_1_shrinks_on_every_failure():
    r, seen = steps_of(bc.Bsas(seed=0, p_st=1.0, n_st=10**6, max_iter=40), constant, np.zeros(2))
    assert all(_shrunk(seen, 0.98))
    assert [p.step for p in seen] == _expected_lengths(40, [True] * 40, 0.98, 0.9, 2.22e-16)


def test_bsas_p_st_0_large_n_st_never_shrinks():
    r, seen = steps_of(bc.Bsas(seed=0, p_st=0.0, n_st=10**6, max_iter=100), constant, np.zeros(2))
    assert all(p.step == 0.98 for p in seen)
    assert all(p.antenna == 2.0 for p in seen)


def test_bsas_intermediate_p_st_shrinks_at_random_but_never_later_than_forced():
    r, seen = steps_of(bc.Bsas(seed=0, p_st=0.5, n_st=2, max_iter=300), constant, np.zeros(2))
    at = [k for k, s in enumerate(_shrunk(seen, 0.98), start=1) if s]
    gaps = np.diff([0] + at)
    assert set(gaps) == {1, 2, 3}  # random, and the 3rd failure in a row always shrinks
    # Gap 1 with probability 1/2, 2 with 1/4, 3 (forced) with 1/4: ~150 gaps here.
    assert 0.35 < np.mean(gaps == 1) < 0.65


def test_bsas_success_keeps_the_step_and_resets_the_failure_count():
    """On a function with successes and failures: a success never changes the step, and with
    p_st = 0 the shrinks are exactly those of a counter reset by successes and shrinks."""
    x0 = np.array([2.5, -1.0, 0.5])
    opt = bc.Bsas(seed=2, beetles=3, p_st=0.0, n_st=2, max_iter=200)
    r, seen = steps_of(opt, rastrigin, x0)
    h = r.history
    failures, expected = 0, []
    for k in range(1, r.nit + 1):
        if h[k] < h[k - 1]:
            failures = 0
            expected.append(False)
        else:
            failures += 1
            expected.append(failures > 2)
            if failures > 2:
                failures = 0
    assert _shrunk(seen, 0.98) == expected
    assert 10 < sum(expected) and sum(h[1:] < h[:-1]) > 10  # both kinds of iterations occur


def test_bsas_default_p_st_only_shrinks_on_failures():
    r, seen = steps_of(bc.Bsas(seed=4, beetles=3), rastrigin, np.array([2.5, -1.0, 0.5]))
    h = r.history
    shrunk = _shrunk(seen, 0.98)
    run = 0
    for k in range(1, r.nit + 1):
        improved = h[k] < h[k - 1]
        assert not (improved and shrunk[k - 1])
        run = 0 if (improved or shrunk[k - 1]) else run + 1
        assert run <= 2  # n_st = 2 failures without a shrink at most


def test_bas_shrinks_every_iteration():
    r, seen = steps_of(bc.Bas(seed=0, max_iter=50), rastrigin, np.array([2.5, -1.0]))
    assert [p.step for p in seen] == _expected_lengths(50, [True] * 50, 0.98, 0.9, 2.22e-16)
    assert [p.antenna for p in seen] == _expected_lengths(50, [True] * 50, 2.0, 0.9, 2.22e-16)


def test_equal_antennae_do_not_move():
    """Eq. (5) with sign(0) = 0: on a constant, BAS's position never leaves x0."""
    rec = Batches(lambda X: np.ones(len(X)))
    bc.Bas(seed=0, max_iter=10).minimize(rec, np.array([0.3, 0.4]), vectorized=True)
    for _, _, pos, _ in rec.iterations():
        np.testing.assert_array_equal(pos, [[0.3, 0.4]])


# --------------------------------------------------------------------------- validation


@pytest.mark.parametrize(
    "kwargs, exc, field",
    [
        (dict(beetles=0), ValueError, "beetles"),
        (dict(beetles=-3), ValueError, "beetles"),
        (dict(p_pos=1.5), ValueError, "p_pos"),
        (dict(p_pos=float("nan")), ValueError, "p_pos"),
        (dict(p_st=-0.1), ValueError, "p_st"),
        (dict(n_st=-1), ValueError, "n_st"),
        (dict(step=0), ValueError, "step"),
        (dict(step=float("inf")), ValueError, "step"),
        (dict(step="1"), TypeError, "step"),
        (dict(antenna=-1), ValueError, "antenna"),
        (dict(step_decay=1), ValueError, "step_decay"),
        (dict(step_decay=float("nan")), ValueError, "step_decay"),
        (dict(antenna_decay=0), ValueError, "antenna_decay"),
        (dict(min_step=-1e-3), ValueError, "min_step"),
        (dict(min_antenna=float("inf")), ValueError, "min_antenna"),
        (dict(max_iter=-1), ValueError, "max_iter"),
        (dict(max_iter=2.5), TypeError, "max_iter"),
        (dict(seed=-1), ValueError, "seed"),
        (dict(seed=2**64), ValueError, "seed"),
        (dict(seed=1.5), TypeError, "seed"),
        (dict(seed=True), TypeError, "seed"),
        (dict(seed="7"), TypeError, "seed"),
    ],
)
def test_constructor_validation_names_the_field(kwargs, exc, field):
    with pytest.raises(exc, match=rf"^{field}: got "):
        bc.Bsas(**kwargs)
    if not set(kwargs) & {"beetles", "p_pos", "p_st", "n_st"}:
        with pytest.raises(exc, match=rf"^{field}: got "):
            bc.Bas(**kwargs)


def test_bas_has_no_swarm_settings():
    with pytest.raises(TypeError):
        bc.Bas(beetles=3)  # type: ignore[call-arg]
    with pytest.raises(TypeError):
        bc.Bas(0.5)  # type: ignore[misc]  # keyword-only


@pytest.mark.parametrize(
    "call, exc, pattern",
    [
        (dict(x0=[[1.0, 2.0]]), ValueError, r"^x0: .*1-D"),
        (dict(x0=1.0), ValueError, r"^x0: .*1-D"),
        (dict(x0=[]), ValueError, r"^x0: "),
        (dict(x0=[1.0, np.nan]), ValueError, r"^x0\[1\]: got NaN"),
        (dict(x0=[np.inf, 1.0]), ValueError, r"^x0\[0\]: got inf"),
        (dict(x0=["a", "b"]), TypeError, r"^x0: "),
        (dict(bounds=([0, 0, 0], [1, 1, 1])), ValueError, r"^bounds lower: got 3 values"),
        (dict(bounds=([0, 0], [1, 1, 1])), ValueError, r"^bounds upper: got 3 values"),
        (dict(bounds=np.zeros((2, 2, 2))), ValueError, r"^bounds lower: .*1-D"),
        (dict(bounds=([0, 0], [1, 1], [2, 2])), ValueError, r"^bounds: got 3 items"),
        (dict(bounds=([0, 2], [1, 1])), ValueError, r"^bounds\[1\]: got lower 2 > upper 1"),
        (dict(bounds=([0, np.nan], [1, 1])), ValueError, r"^bounds\[1\]: got NaN"),
        (dict(scale=[1.0, 0.0]), ValueError, r"^scale\[1\]: got 0"),
        (dict(scale=[-1.0, 1.0]), ValueError, r"^scale\[0\]: got -1"),
        (dict(scale=[1.0, np.nan]), ValueError, r"^scale\[1\]: got NaN"),
        (dict(scale=[1.0, 1.0, 1.0]), ValueError, r"^scale: got 3 values"),
        (dict(fun=3), TypeError, r"^fun: got int, expected a callable"),
        (dict(callback=3), TypeError, r"^callback: got int"),
        (dict(fun=lambda x: "a"), ValueError, r"^fun: returned 'a', expected a real number"),
        (dict(fun=lambda x: None), ValueError, r"^fun: returned None"),
        (dict(fun=lambda x: x), ValueError, r"^fun: returned array"),
        (dict(fun=lambda x: 1j), ValueError, r"^fun: returned 1j"),
        (
            dict(fun=lambda X: np.zeros(len(X) + 1), vectorized=True),
            ValueError,
            r"^fun: with vectorized=True it returned 2 values for 1 points",
        ),
        (dict(fun=lambda X: np.zeros((len(X), 1)), vectorized=True), ValueError, r"^fun: with vectorized=True"),
        (dict(fun=lambda X: 1.0, vectorized=True), ValueError, r"^fun: with vectorized=True"),
        (dict(fun=lambda X: "abc", vectorized=True), ValueError, r"^fun: with vectorized=True"),
    ],
)
def test_minimize_validation_names_the_argument(call, exc, pattern):
    args = dict(fun=sphere, x0=[1.0, 2.0])
    args.update(call)
    fun, x0 = args.pop("fun"), args.pop("x0")
    for opt in (bc.Bas(seed=0, max_iter=3), bc.Bsas(seed=0, max_iter=3)):
        with pytest.raises(exc, match=pattern):
            opt.minimize(fun, x0, **args)


def test_wrong_shape_later_in_a_vectorized_run_is_caught():
    """The (1, n) call at x0 is fine; the first antenna batch (2m, n) is answered with m values."""

    def half(X):
        return v_sphere(X) if len(X) == 1 else v_sphere(X)[: len(X) // 2]

    with pytest.raises(ValueError, match=r"^fun: with vectorized=True it returned 5 values for 10 points"):
        bc.Bsas(seed=0, beetles=5).minimize(half, [1.0, 2.0], vectorized=True)


def test_fun_may_return_numpy_scalars_and_ints():
    x0 = np.array([1.0, 2.0])
    ref = bc.Bsas(seed=0, max_iter=20).minimize(sphere, x0)
    for wrap in (np.float64, np.float32, lambda v: np.array(v), lambda v: int(round(v))):
        r = bc.Bsas(seed=0, max_iter=20).minimize(lambda x, w=wrap: w(sphere(x)), x0)
        assert r.nit == 20 and np.isclose(r.history[0], ref.history[0], rtol=1e-6)


# --------------------------------------------------------------------------- pickling, repr, settings


@pytest.mark.parametrize(
    "opt",
    [
        bc.Bas(),
        bc.Bas(step=0.5, antenna=3.0, max_iter=10, seed=123),
        bc.Bsas(),
        bc.Bsas(beetles=4, p_pos=0.3, p_st=0.1, n_st=5, step_decay=0.95, max_iter=10, seed=2**63),
    ],
)
def test_optimizers_pickle_and_repr_round_trip(opt):
    back = pickle.loads(pickle.dumps(opt))
    assert type(back) is type(opt) and back == opt
    assert back.settings == opt.settings and back.seed == opt.seed
    assert copy.deepcopy(opt) == opt
    text = repr(opt)
    assert text.startswith(type(opt).__name__ + "(") and "seed=" in text
    assert eval(text, {"Bas": bc.Bas, "Bsas": bc.Bsas}) == opt  # readable: it is the constructor call
    if opt.seed is not None:
        x0 = np.array([1.0, -1.0])
        assert back.minimize(sphere, x0).history.tobytes() == opt.minimize(sphere, x0).history.tobytes()


def test_settings_and_attributes():
    opt = bc.Bsas(beetles=4, p_pos=0.3, max_iter=10, seed=5)
    assert opt.beetles == 4 and opt.p_pos == 0.3 and opt.max_iter == 10 and opt.seed == 5
    assert opt.settings == dict(
        beetles=4,
        p_pos=0.3,
        p_st=0.8,
        n_st=2,
        step=0.98,
        step_decay=0.9,
        antenna=2.0,
        antenna_decay=0.9,
        min_step=2.22e-16,
        min_antenna=2.22e-16,
        max_iter=10,
    )
    opt.settings["beetles"] = 99  # a copy
    assert opt.beetles == 4
    assert bc.Bsas(seed=1) != bc.Bsas(seed=2) and bc.Bas() != bc.Bsas()
    with pytest.raises(AttributeError):
        opt.no_such_setting  # noqa: B018


def test_paper_settings_construct_a_bsas():
    opt = bc.Bsas(**bc.PAPER_BSAS_SETTINGS)
    for key, value in bc.PAPER_BSAS_SETTINGS.items():
        assert getattr(opt, key) == value


def test_optimize_result_pickles_and_behaves_like_a_dict():
    r = bc.Bsas(seed=0, max_iter=15).minimize(sphere, np.array([1.0, 2.0]))
    assert isinstance(r, dict) and isinstance(r, bc.OptimizeResult)
    assert set(r) == {"x", "fun", "nit", "nfev", "success", "status", "message", "history"}
    assert r["fun"] is r.fun
    back = pickle.loads(pickle.dumps(r))
    assert type(back) is bc.OptimizeResult and set(back) == set(r)
    np.testing.assert_array_equal(back.x, r.x)
    np.testing.assert_array_equal(back.history, r.history)
    assert (back.fun, back.nit, back.nfev, back.status, back.message) == (r.fun, r.nit, r.nfev, r.status, r.message)
    deep = copy.deepcopy(r)
    assert type(deep) is bc.OptimizeResult and deep.fun == r.fun
    with pytest.raises(AttributeError):
        r.no_such_key  # noqa: B018
    assert not hasattr(r, "jac")
    r.extra = 1
    assert r["extra"] == 1
    del r.extra
    assert "extra" not in r


def test_optimize_result_repr_is_readable():
    r = bc.Bsas(seed=0, max_iter=400).minimize(sphere, np.array([1.0, 2.0]))
    text = repr(r)
    lines = text.splitlines()
    assert [line.split(":")[0].strip() for line in lines[:8]] == list(r)[:8]
    assert "..." in text  # the 401-value history is summarised, not dumped
    assert len(text) < 1500
    assert repr(bc.OptimizeResult()) == "OptimizeResult()"


@pytest.mark.parametrize("target, exc", [(float("nan"), ValueError), ("x", TypeError), (True, TypeError)])
def test_bad_target_names_the_field(target, exc):
    with pytest.raises(exc, match=r"^target: got "):
        bc.Bsas(seed=0).minimize(sphere, np.ones(2), target=target)


def test_defaults_are_the_papers_table_2():
    """The constructors' defaults, BAS's included, are PAPER_BSAS_SETTINGS (Table 2)."""
    assert bc.Bsas().settings == bc.PAPER_BSAS_SETTINGS
    swarm_only = {"beetles", "p_pos", "p_st", "n_st"}
    assert bc.Bas().settings == {k: v for k, v in bc.PAPER_BSAS_SETTINGS.items() if k not in swarm_only}
