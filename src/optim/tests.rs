//! Unit tests of the optimizers.

use super::Rng;
use super::*;
use approx::assert_relative_eq;
use proptest::prelude::*;

// ------------------------------------------------------------------------------------ helpers

fn sphere(x: &[f64]) -> f64 {
    x.iter().map(|v| v * v).sum()
}

fn rastrigin(x: &[f64]) -> f64 {
    10.0 * x.len() as f64
        + x.iter()
            .map(|v| v * v - 10.0 * (2.0 * std::f64::consts::PI * v).cos())
            .sum::<f64>()
}

fn bas(max_iter: usize) -> Bas {
    Bas::new(BasSettings {
        max_iter,
        ..BasSettings::default()
    })
    .unwrap()
}

fn bsas(beetles: usize, max_iter: usize) -> Bsas {
    Bsas::new(BsasSettings {
        beetles,
        base: BasSettings {
            max_iter,
            ..BasSettings::default()
        },
        ..BsasSettings::default()
    })
    .unwrap()
}

fn run(alg: &dyn Algorithm, f: fn(&[f64]) -> f64, x0: &[f64], seed: u64) -> Minimum {
    let space = SearchSpace::new(x0).unwrap();
    minimize(alg, &space, &mut FnObjective(f), &mut (), None, seed).unwrap()
}

/// Records every batch it is asked to evaluate (row-major points) and answers with `f`.
struct Recorder<F> {
    f: F,
    batches: Vec<Vec<f64>>,
}

impl<F: FnMut(&[f64]) -> f64> Recorder<F> {
    fn new(f: F) -> Self {
        Recorder {
            f,
            batches: Vec::new(),
        }
    }

    fn calls(&self) -> usize {
        self.batches.len()
    }

    fn points(&self) -> usize {
        self.batches.iter().map(Vec::len).sum()
    }
}

impl<F: FnMut(&[f64]) -> f64> Objective for Recorder<F> {
    fn evaluate(&mut self, points: &[f64], dim: usize, values: &mut [f64]) -> Result<()> {
        self.batches.push(points.to_vec());
        for (p, v) in points.chunks_exact(dim).zip(values.iter_mut()) {
            *v = (self.f)(p);
        }
        Ok(())
    }
}

/// Records the progress after every iteration; optionally stops or fails at iteration `at`.
#[derive(Default)]
struct Log {
    nit: Vec<usize>,
    fun: Vec<f64>,
    nfev: Vec<usize>,
    step: Vec<f64>,
    antenna: Vec<f64>,
    stop_at: Option<usize>,
    fail_at: Option<usize>,
}

#[derive(Debug)]
struct UserError(&'static str);

impl std::fmt::Display for UserError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.0)
    }
}

impl std::error::Error for UserError {}

impl Observer for Log {
    fn observe(&mut self, p: &Progress) -> Result<Control> {
        self.nit.push(p.nit);
        self.fun.push(p.fun);
        self.nfev.push(p.nfev);
        self.step.push(p.step);
        self.antenna.push(p.antenna);
        if self.fail_at == Some(p.nit) {
            return Err(Error::Callback(Box::new(UserError("observer failed"))));
        }
        if self.stop_at == Some(p.nit) {
            return Ok(Control::Stop);
        }
        Ok(Control::Continue)
    }
}

fn field_of(err: Error) -> String {
    match err {
        Error::InvalidArgument { field, .. } => field,
        other => panic!("expected InvalidArgument, got {other:?}"),
    }
}

/// True at each iteration whose step is smaller than the previous one.
fn shrinks(log: &Log, initial: f64) -> Vec<bool> {
    std::iter::once(initial)
        .chain(log.step.iter().copied())
        .collect::<Vec<_>>()
        .windows(2)
        .map(|w| w[1] < w[0])
        .collect()
}

// ------------------------------------------------------------------------------------ convergence

#[test]
fn bas_converges_on_sphere_2d() {
    for seed in 0..5 {
        let m = run(&bas(300), sphere, &[2.0, -1.5], seed);
        assert!(m.fun < 1e-12, "seed {seed}: {}", m.fun);
    }
}

#[test]
fn bas_with_slow_decay_converges_on_sphere_10d() {
    let alg = Bas::new(BasSettings {
        step_decay: 0.99,
        antenna_decay: 0.99,
        max_iter: 3000,
        ..BasSettings::default()
    })
    .unwrap();
    let m = run(&alg, sphere, &[2.0; 10], 1);
    assert!(m.fun < 1e-12, "{}", m.fun);
}

#[test]
fn bsas_converges_on_sphere() {
    // Paper settings: the 30-D precision is limited by the step left after 300 iterations.
    for (n, threshold) in [(2, 1e-10), (10, 1e-10), (30, 1e-5)] {
        for seed in 0..3 {
            let m = run(&bsas(10, 300), sphere, &vec![2.0; n], seed);
            assert!(m.fun < threshold, "n {n} seed {seed}: {}", m.fun);
        }
    }
}

#[test]
fn bsas_beats_bas_on_rastrigin_10d() {
    let median = |mut v: Vec<f64>| {
        v.sort_by(f64::total_cmp);
        (v[v.len() / 2 - 1] + v[v.len() / 2]) / 2.0
    };
    let x0 = [2.5; 10];
    let fb = median(
        (0..20)
            .map(|s| run(&bas(300), rastrigin, &x0, s).fun)
            .collect(),
    );
    let fs = median(
        (0..20)
            .map(|s| run(&bsas(10, 300), rastrigin, &x0, s).fun)
            .collect(),
    );
    assert!(fs < fb, "BSAS {fs} vs BAS {fb}");
    assert!(fs < 0.5 * rastrigin(&x0));
}

// ------------------------------------------------------------------------------------ determinism

#[test]
fn same_seed_is_bit_identical_and_seeds_differ() {
    for alg in [&bas(100) as &dyn Algorithm, &bsas(5, 100)] {
        let a = run(alg, rastrigin, &[1.5, -0.5, 2.0], 42);
        let b = run(alg, rastrigin, &[1.5, -0.5, 2.0], 42);
        let c = run(alg, rastrigin, &[1.5, -0.5, 2.0], 43);
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&a.x), bits(&b.x));
        assert_eq!(bits(&a.history), bits(&b.history));
        assert_eq!(a.nfev, b.nfev);
        assert_ne!(bits(&a.x), bits(&c.x));
    }
}

// ------------------------------------------------------------------------------------ accounting

#[test]
fn nfev_is_one_plus_three_m_per_iteration() {
    for (alg, m) in [
        (&bas(40) as &dyn Algorithm, 1),
        (&bsas(1, 40), 1),
        (&bsas(4, 40), 4),
        (&bsas(10, 40), 10),
    ] {
        let space = SearchSpace::new(&[1.0, 2.0, 3.0]).unwrap();
        let mut rec = Recorder::new(rastrigin);
        let mut log = Log::default();
        let found = minimize(alg, &space, &mut rec, &mut log, None, 7).unwrap();
        assert_eq!(found.nit, 40);
        assert_eq!(found.nfev, 1 + 3 * m * found.nit);
        assert_eq!(rec.points() / 3, found.nfev);
        // One batch for x0, then two per iteration: 2m antennae, then m positions.
        assert_eq!(rec.calls(), 1 + 2 * found.nit);
        assert_eq!(rec.batches[0].len(), 3);
        for pair in rec.batches[1..].chunks(2) {
            assert_eq!(pair[0].len(), 2 * m * 3);
            assert_eq!(pair[1].len(), m * 3);
        }
        assert_eq!(log.nit, (1..=40).collect::<Vec<_>>());
        assert_eq!(
            log.nfev,
            (1..=40).map(|k| 1 + 3 * m * k).collect::<Vec<_>>()
        );
    }
}

#[test]
fn history_is_the_monotone_best_so_far() {
    for alg in [&bas(150) as &dyn Algorithm, &bsas(6, 150)] {
        let x0 = [2.5, -1.5, 0.7, 3.1];
        let space = SearchSpace::new(&x0).unwrap();
        let mut log = Log::default();
        let m = minimize(alg, &space, &mut FnObjective(rastrigin), &mut log, None, 3).unwrap();
        assert_eq!(m.history.len(), m.nit + 1);
        assert_eq!(m.history[0], rastrigin(&x0));
        assert_eq!(*m.history.last().unwrap(), m.fun);
        assert_eq!(m.fun, rastrigin(&m.x));
        assert!(m.history.windows(2).all(|w| w[1] <= w[0]));
        assert_eq!(log.fun, m.history[1..]);
        assert!(m.fun < m.history[0]);
        assert_eq!(m.termination, Termination::MaxIterations);
    }
}

// ------------------------------------------------------------------------------------ termination

#[test]
fn max_iter_zero_returns_x0() {
    let m = run(&bsas(10, 0), sphere, &[0.5, -2.0], 0);
    assert_eq!(m.x, vec![0.5, -2.0]);
    assert_eq!((m.nit, m.nfev), (0, 1));
    assert_eq!(m.history, vec![4.25]);
    assert_eq!(m.termination, Termination::MaxIterations);
}

#[test]
fn target_stops_at_the_first_iteration_reaching_it() {
    let space = SearchSpace::new(&[1.0, -1.0]).unwrap();
    let m = minimize(
        &bsas(10, 300),
        &space,
        &mut FnObjective(sphere),
        &mut (),
        Some(1e-4),
        3,
    )
    .unwrap();
    assert_eq!(m.termination, Termination::TargetReached);
    assert!(m.fun <= 1e-4 && m.history[m.nit - 1] > 1e-4);
    // Already met at x0: no iteration at all.
    let m = minimize(
        &bas(300),
        &space,
        &mut FnObjective(sphere),
        &mut (),
        Some(5.0),
        3,
    )
    .unwrap();
    assert_eq!(
        (m.termination, m.nit, m.nfev),
        (Termination::TargetReached, 0, 1)
    );
}

#[test]
fn step_resolution_ends_the_run() {
    // The antenna decays more slowly than the step: the run ends only once *both* are within
    // twice their resolutions s_0/(1-c_s) = 2e-3 and d_0/(1-c_d) = 1e-3/0.3.
    let alg = Bas::new(BasSettings {
        step: 1.0,
        antenna: 1.0,
        step_decay: 0.5,
        antenna_decay: 0.7,
        min_step: 1e-3,
        min_antenna: 1e-3,
        max_iter: 1000,
    })
    .unwrap();
    let (fs, fd) = alg.base().resolutions();
    assert_relative_eq!(fs, 2e-3, max_relative = 1e-12);
    assert_relative_eq!(fd, 1e-3 / 0.3, max_relative = 1e-12);
    let space = SearchSpace::new(&[1.0, 2.0]).unwrap();
    let mut log = Log::default();
    let m = minimize(&alg, &space, &mut FnObjective(sphere), &mut log, None, 0).unwrap();
    assert_eq!(m.termination, Termination::StepConverged);
    assert!(m.nit < 100);
    let k = log.step.len() - 1;
    assert!(log.step[k] <= 2.0 * fs && log.antenna[k] <= 2.0 * fd);
    assert!(log.antenna[k - 1] > 2.0 * fd);
    // The step was at its resolution well before the end.
    let first_small_step = log.step.iter().position(|&s| s <= 2.0 * fs).unwrap();
    assert!(first_small_step + 3 < k, "{first_small_step} {k}");
}

#[test]
fn observer_stop_ends_the_run_cleanly() {
    for alg in [&bas(300) as &dyn Algorithm, &bsas(10, 300)] {
        let space = SearchSpace::new(&[1.0, 2.0]).unwrap();
        let mut log = Log {
            stop_at: Some(5),
            ..Log::default()
        };
        let m = minimize(alg, &space, &mut FnObjective(sphere), &mut log, None, 0).unwrap();
        assert_eq!(m.termination, Termination::Stopped);
        assert_eq!(m.nit, 5);
        assert_eq!(m.history.len(), 6);
        assert_eq!(log.nit, vec![1, 2, 3, 4, 5]);
    }
}

#[test]
fn observer_error_propagates_unchanged() {
    let space = SearchSpace::new(&[1.0, 2.0]).unwrap();
    let mut log = Log {
        fail_at: Some(3),
        ..Log::default()
    };
    let err = minimize(
        &bsas(4, 300),
        &space,
        &mut FnObjective(sphere),
        &mut log,
        None,
        0,
    )
    .unwrap_err();
    match err {
        Error::Callback(inner) => {
            let user = inner
                .downcast::<UserError>()
                .expect("the observer's own error");
            assert_eq!(user.0, "observer failed");
        }
        other => panic!("expected Error::Callback, got {other:?}"),
    }
    assert_eq!(log.nit, vec![1, 2, 3]); // nothing ran after the failure
}

/// Fails at its `fail_at`-th batch.
struct Failing(usize);

impl Objective for Failing {
    fn evaluate(&mut self, _: &[f64], _: usize, values: &mut [f64]) -> Result<()> {
        if self.0 == 0 {
            return Err(Error::Callback(Box::new(UserError("objective failed"))));
        }
        self.0 -= 1;
        values.iter_mut().for_each(|v| *v = 1.0);
        Ok(())
    }
}

#[test]
fn objective_error_propagates_unchanged() {
    let space = SearchSpace::new(&[1.0, 2.0]).unwrap();
    for after in [0, 1, 6] {
        let err =
            minimize(&bsas(3, 50), &space, &mut Failing(after), &mut (), None, 0).unwrap_err();
        assert!(
            matches!(&err, Error::Callback(e) if e.to_string() == "objective failed"),
            "{err:?}"
        );
    }
}

#[test]
fn termination_codes_and_messages() {
    let all = [
        Termination::MaxIterations,
        Termination::TargetReached,
        Termination::StepConverged,
        Termination::Stopped,
    ];
    assert_eq!(all.map(Termination::status), [1, 2, 3, 4]);
    assert!(Termination::Stopped.message().contains("callback"));
    assert!(Termination::TargetReached.message().contains("target"));
}

// ------------------------------------------------------------------------------------ validation

#[test]
fn settings_validation_names_the_field() {
    let base = BasSettings::default();
    let bad_bas = [
        (BasSettings { step: 0.0, ..base }, "step"),
        (
            BasSettings {
                step: f64::INFINITY,
                ..base
            },
            "step",
        ),
        (
            BasSettings {
                antenna: -1.0,
                ..base
            },
            "antenna",
        ),
        (
            BasSettings {
                step_decay: 1.0,
                ..base
            },
            "step_decay",
        ),
        (
            BasSettings {
                step_decay: f64::NAN,
                ..base
            },
            "step_decay",
        ),
        (
            BasSettings {
                antenna_decay: 0.0,
                ..base
            },
            "antenna_decay",
        ),
        (
            BasSettings {
                min_step: -1e-3,
                ..base
            },
            "min_step",
        ),
        (
            BasSettings {
                min_antenna: f64::NAN,
                ..base
            },
            "min_antenna",
        ),
    ];
    for (settings, field) in bad_bas {
        assert_eq!(field_of(Bas::new(settings).unwrap_err()), field);
        let swarm = BsasSettings {
            base: settings,
            ..BsasSettings::default()
        };
        assert_eq!(field_of(Bsas::new(swarm).unwrap_err()), field);
    }
    let d = BsasSettings::default();
    let bad_bsas = [
        (BsasSettings { beetles: 0, ..d }, "beetles"),
        (BsasSettings { p_pos: 1.5, ..d }, "p_pos"),
        (
            BsasSettings {
                p_pos: f64::NAN,
                ..d
            },
            "p_pos",
        ),
        (BsasSettings { p_st: -0.1, ..d }, "p_st"),
    ];
    for (settings, field) in bad_bsas {
        assert_eq!(field_of(Bsas::new(settings).unwrap_err()), field);
    }
    // The edges of the valid domain are accepted.
    assert!(Bsas::new(BsasSettings {
        beetles: 1,
        p_pos: 0.0,
        p_st: 1.0,
        n_st: 0,
        base: BasSettings {
            min_step: 0.0,
            min_antenna: 0.0,
            max_iter: 0,
            ..base
        },
    })
    .is_ok());
    let msg = Bas::new(BasSettings { step: 0.0, ..base })
        .unwrap_err()
        .to_string();
    assert!(msg.starts_with("step: got 0"), "{msg}");
}

#[test]
fn search_space_validation_names_the_argument() {
    assert_eq!(field_of(SearchSpace::new(&[]).unwrap_err()), "x0");
    assert_eq!(
        field_of(SearchSpace::new(&[1.0, f64::NAN]).unwrap_err()),
        "x0[1]"
    );
    assert_eq!(
        field_of(SearchSpace::new(&[f64::INFINITY]).unwrap_err()),
        "x0[0]"
    );
    let s = || SearchSpace::new(&[1.0, 2.0]).unwrap();
    assert_eq!(field_of(s().with_scale(&[1.0]).unwrap_err()), "scale");
    assert_eq!(
        field_of(s().with_scale(&[1.0, 0.0]).unwrap_err()),
        "scale[1]"
    );
    assert_eq!(
        field_of(s().with_scale(&[-1.0, 1.0]).unwrap_err()),
        "scale[0]"
    );
    assert_eq!(
        field_of(s().with_scale(&[1.0, f64::INFINITY]).unwrap_err()),
        "scale[1]"
    );
    assert_eq!(
        field_of(s().with_bounds(&[0.0; 3], &[1.0; 2]).unwrap_err()),
        "bounds lower"
    );
    assert_eq!(
        field_of(s().with_bounds(&[0.0; 2], &[1.0; 3]).unwrap_err()),
        "bounds upper"
    );
    assert_eq!(
        field_of(s().with_bounds(&[0.0, 2.0], &[1.0, 1.0]).unwrap_err()),
        "bounds[1]"
    );
    assert_eq!(
        field_of(s().with_bounds(&[f64::NAN, 0.0], &[1.0, 1.0]).unwrap_err()),
        "bounds[0]"
    );
    assert!(s()
        .with_bounds(&[f64::NEG_INFINITY, 2.0], &[f64::INFINITY, 2.0])
        .is_ok());
}

#[test]
fn non_finite_start_is_an_error_and_non_finite_values_later_are_worse() {
    for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
        let space = SearchSpace::new(&[0.0, 0.0]).unwrap();
        let err = minimize(
            &bas(10),
            &space,
            &mut FnObjective(move |_: &[f64]| bad),
            &mut (),
            None,
            0,
        )
        .unwrap_err();
        assert_eq!(field_of(err), "fun(x0)");
        // nan/inf outside the unit box: the best stays finite and inside it.
        let outside = move |x: &[f64]| {
            if x.iter().any(|v| v.abs() > 1.0) {
                bad
            } else {
                (x[0] - 0.5).powi(2) + (x[1] - 0.5).powi(2)
            }
        };
        for alg in [&bas(300) as &dyn Algorithm, &bsas(10, 300)] {
            let mut seen_bad = false;
            let mut obj = FnObjective(|x: &[f64]| {
                let v = outside(x);
                seen_bad |= !v.is_finite();
                v
            });
            let m = minimize(alg, &space, &mut obj, &mut (), None, 1).unwrap();
            assert!(seen_bad);
            assert!(m.history.iter().all(|v| v.is_finite()));
            assert!(m.x.iter().all(|v| v.abs() <= 1.0));
            assert!(m.fun <= m.history[0]);
        }
    }
}

// ------------------------------------------------------------------------------------ bounds, scale

#[test]
fn bounds_clip_every_evaluated_point() {
    let (lower, upper) = ([-1.0, 0.0, -0.5], [1.0, 0.5, 2.0]);
    let shifted = |x: &[f64]| (x[0] - 3.0).powi(2) + (x[1] + 2.0).powi(2) + (x[2] - 0.7).powi(2);
    for alg in [&bas(300) as &dyn Algorithm, &bsas(10, 300)] {
        let space = SearchSpace::new(&[5.0, 0.25, 0.0])
            .unwrap()
            .with_bounds(&lower, &upper)
            .unwrap();
        assert_eq!(space.x0(), &[1.0, 0.25, 0.0]); // x0 clipped
        let mut rec = Recorder::new(shifted);
        let m = minimize(alg, &space, &mut rec, &mut (), None, 2).unwrap();
        let mut on_face = false;
        for batch in &rec.batches {
            for p in batch.chunks_exact(3) {
                for j in 0..3 {
                    assert!(lower[j] <= p[j] && p[j] <= upper[j]);
                    on_face |= p[j] == lower[j] || p[j] == upper[j];
                }
            }
        }
        assert!(on_face);
        assert_eq!(m.history[0], shifted(&[1.0, 0.25, 0.0]));
    }
    // BSAS finds the box's nearest point to the outside optimum.
    let space = SearchSpace::new(&[0.5, 0.25, 0.0])
        .unwrap()
        .with_bounds(&lower, &upper)
        .unwrap();
    let m = minimize(
        &bsas(10, 300),
        &space,
        &mut FnObjective(shifted),
        &mut (),
        None,
        1,
    )
    .unwrap();
    for (got, want) in m.x.iter().zip([1.0, 0.0, 0.7]) {
        assert!((got - want).abs() < 1e-6, "{:?}", m.x);
    }
}

#[test]
fn scale_sets_the_units_of_step_and_antenna() {
    let x0 = [1.0, 2.0, 3.0];
    let scale = [1e-3, 1.0, 1e3];
    let space = SearchSpace::new(&x0).unwrap().with_scale(&scale).unwrap();
    let alg = Bas::new(BasSettings {
        step: 0.5,
        antenna: 2.0,
        max_iter: 1,
        ..BasSettings::default()
    })
    .unwrap();
    let mut rec = Recorder::new(sphere);
    minimize(&alg, &space, &mut rec, &mut (), None, 5).unwrap();
    let norm_u = |p: &[f64]| {
        p.iter()
            .zip(x0.iter().zip(scale))
            .map(|(v, (x, s))| ((v - x) / s).powi(2))
            .sum::<f64>()
            .sqrt()
    };
    for p in rec.batches[1].chunks_exact(3) {
        assert_relative_eq!(norm_u(p), 2.0, max_relative = 1e-12);
    }
    assert_relative_eq!(norm_u(&rec.batches[2]), 0.5, max_relative = 1e-12);

    // A badly scaled problem: solved with the scale, not without.
    let bad = move |x: &[f64]| {
        x.iter()
            .zip(scale)
            .map(|(v, s)| ((v - s) / s).powi(2))
            .sum::<f64>()
    };
    let free = SearchSpace::new(&[0.0; 3]).unwrap();
    let scaled = free.clone().with_scale(&scale).unwrap();
    let with = minimize(
        &bsas(10, 300),
        &scaled,
        &mut FnObjective(bad),
        &mut (),
        None,
        0,
    )
    .unwrap();
    let without = minimize(
        &bsas(10, 300),
        &free,
        &mut FnObjective(bad),
        &mut (),
        None,
        0,
    )
    .unwrap();
    assert!(with.fun < 1e-8, "{}", with.fun);
    assert!(without.fun > 0.1, "{}", without.fun);
}

// ------------------------------------------------------------------------------------ the moves

#[test]
fn random_directions_are_unit_and_centred() {
    let mut rng = Rng::seed_from_u64(0);
    let n = 5;
    let dirs = random_directions(4000, n, &mut rng);
    let mut mean = vec![0.0; n];
    for d in dirs.chunks_exact(n) {
        assert_relative_eq!(
            d.iter().map(|v| v * v).sum::<f64>(),
            1.0,
            max_relative = 1e-12
        );
        mean.iter_mut().zip(d).for_each(|(m, v)| *m += v / 4000.0);
    }
    // Each coordinate has variance 1/n: the mean of 4000 has sd ~ 0.007.
    assert!(mean.iter().all(|m| m.abs() < 0.04), "{mean:?}");
}

#[test]
fn equal_antennae_do_not_move_the_beetle() {
    let space = SearchSpace::new(&[0.3, 0.4]).unwrap();
    let mut rec = Recorder::new(|_: &[f64]| 1.0);
    minimize(&bas(10), &space, &mut rec, &mut (), None, 0).unwrap();
    for pair in rec.batches[1..].chunks(2) {
        assert_eq!(pair[1], vec![0.3, 0.4]);
    }
}

#[test]
fn bas_antennae_are_centred_on_the_last_position_not_the_best() {
    let space = SearchSpace::new(&[2.2, -3.1]).unwrap();
    let mut rec = Recorder::new(rastrigin);
    let m = minimize(&bas(100), &space, &mut rec, &mut (), None, 0).unwrap();
    let mut prev = vec![2.2, -3.1];
    let mut uphill = 0;
    for (k, pair) in rec.batches[1..].chunks(2).enumerate() {
        let (ant, pos) = (&pair[0], &pair[1]);
        for j in 0..2 {
            assert!(((ant[j] + ant[2 + j]) / 2.0 - prev[j]).abs() < 1e-12);
        }
        let f = rastrigin(pos);
        uphill += usize::from(f > m.history[k]);
        assert_eq!(m.history[k + 1], f.min(m.history[k]));
        prev.clone_from(pos);
    }
    assert!(uphill > 10);
}

#[test]
fn bsas_beetles_start_from_the_best_and_p_pos_1_takes_the_best_improver() {
    let alg = Bsas::new(BsasSettings {
        beetles: 8,
        p_pos: 1.0,
        base: BasSettings {
            max_iter: 100,
            ..BasSettings::default()
        },
        ..BsasSettings::default()
    })
    .unwrap();
    let n = 4;
    let x0 = [2.5, -1.0, 0.5, 1.5];
    let space = SearchSpace::new(&x0).unwrap();
    let mut rec = Recorder::new(rastrigin);
    let m = minimize(&alg, &space, &mut rec, &mut (), None, 1).unwrap();
    let mut best = x0.to_vec();
    let mut successes = 0;
    for (k, pair) in rec.batches[1..].chunks(2).enumerate() {
        for pts in pair[0].chunks_exact(2 * n) {
            for j in 0..n {
                assert!(((pts[j] + pts[n + j]) / 2.0 - best[j]).abs() < 1e-12);
            }
        }
        let values: Vec<f64> = pair[1].chunks_exact(n).map(rastrigin).collect();
        let (i, fmin) = values
            .iter()
            .copied()
            .enumerate()
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .unwrap();
        if fmin < m.history[k] {
            successes += 1;
            assert_eq!(m.history[k + 1], fmin);
            best = pair[1][i * n..(i + 1) * n].to_vec();
        } else {
            assert_eq!(m.history[k + 1], m.history[k]);
        }
    }
    assert_eq!(best, m.x);
    assert!(successes > 10);
}

#[test]
fn bsas_p_pos_0_takes_a_random_improver() {
    let alg = Bsas::new(BsasSettings {
        beetles: 8,
        p_pos: 0.0,
        base: BasSettings {
            max_iter: 100,
            ..BasSettings::default()
        },
        ..BsasSettings::default()
    })
    .unwrap();
    let space = SearchSpace::new(&[3.0; 4]).unwrap();
    let mut rec = Recorder::new(sphere);
    let m = minimize(&alg, &space, &mut rec, &mut (), None, 1).unwrap();
    let (mut took_min, mut took_other) = (0, 0);
    for (k, pair) in rec.batches[1..].chunks(2).enumerate() {
        let values: Vec<f64> = pair[1].chunks_exact(4).map(sphere).collect();
        let improving: Vec<f64> = values
            .iter()
            .copied()
            .filter(|&v| v < m.history[k])
            .collect();
        if improving.is_empty() {
            assert_eq!(m.history[k + 1], m.history[k]);
            continue;
        }
        assert!(improving.contains(&m.history[k + 1]));
        if improving.len() >= 2 {
            if m.history[k + 1] == improving.iter().copied().fold(f64::INFINITY, f64::min) {
                took_min += 1;
            } else {
                took_other += 1;
            }
        }
    }
    assert!(
        took_other > took_min && took_min > 0,
        "{took_other} {took_min}"
    );
}

fn bsas_shrink_run(p_st: f64, n_st: usize, max_iter: usize) -> Log {
    let alg = Bsas::new(BsasSettings {
        p_st,
        n_st,
        base: BasSettings {
            max_iter,
            ..BasSettings::default()
        },
        ..BsasSettings::default()
    })
    .unwrap();
    let space = SearchSpace::new(&[0.0; 3]).unwrap();
    let mut log = Log::default();
    minimize(
        &alg,
        &space,
        &mut FnObjective(|_: &[f64]| 1.0),
        &mut log,
        None,
        0,
    )
    .unwrap();
    log
}

#[test]
fn bsas_forced_shrink_every_n_st_plus_1_failures() {
    // A constant never improves: with p_st = 0 only the forced shrink acts, at the
    // (n_st+1)-th failure in a row.
    for n_st in [0, 1, 2, 5] {
        let log = bsas_shrink_run(0.0, n_st, 60);
        let expected: Vec<bool> = (1..=60).map(|k| k % (n_st + 1) == 0).collect();
        assert_eq!(shrinks(&log, 0.98), expected, "n_st {n_st}");
    }
    // The lengths follow Eq. (4) and (6) exactly at those iterations.
    let log = bsas_shrink_run(0.0, 2, 9);
    let (mut s, mut d) = (0.98_f64, 2.0_f64);
    for k in 1..=9 {
        if k % 3 == 0 {
            s = 0.9 * s + 2.22e-16;
            d = 0.9 * d + 2.22e-16;
        }
        assert_eq!((log.step[k - 1], log.antenna[k - 1]), (s, d));
    }
}

#[test]
fn bsas_p_st_decides_the_shrink_on_failure() {
    assert!(shrinks(&bsas_shrink_run(1.0, 1_000_000, 40), 0.98)
        .iter()
        .all(|&s| s));
    let never = bsas_shrink_run(0.0, 1_000_000, 100);
    assert!(never.step.iter().all(|&s| s == 0.98));
    assert!(never.antenna.iter().all(|&d| d == 2.0));
    // p_st = 1/2, n_st = 2: gaps of 1 (p 1/2), 2 (1/4) and 3 (forced, 1/4), never more.
    let half = shrinks(&bsas_shrink_run(0.5, 2, 400), 0.98);
    let at: Vec<usize> = (0..400).filter(|&k| half[k]).map(|k| k + 1).collect();
    let gaps: Vec<usize> = std::iter::once(at[0])
        .chain(at.windows(2).map(|w| w[1] - w[0]))
        .collect();
    assert!(gaps.iter().all(|g| (1..=3).contains(g)));
    for g in 1..=3 {
        assert!(gaps.contains(&g));
    }
    let ones = gaps.iter().filter(|&&g| g == 1).count() as f64 / gaps.len() as f64;
    assert!((0.35..0.65).contains(&ones), "{ones}");
}

#[test]
fn bsas_success_keeps_the_step_and_resets_the_count() {
    let alg = Bsas::new(BsasSettings {
        beetles: 3,
        p_st: 0.0,
        n_st: 2,
        base: BasSettings {
            max_iter: 200,
            ..BasSettings::default()
        },
        ..BsasSettings::default()
    })
    .unwrap();
    let space = SearchSpace::new(&[2.5, -1.0, 0.5]).unwrap();
    let mut log = Log::default();
    let m = minimize(&alg, &space, &mut FnObjective(rastrigin), &mut log, None, 2).unwrap();
    let mut failures = 0;
    let mut expected = Vec::new();
    for k in 1..=m.nit {
        if m.history[k] < m.history[k - 1] {
            failures = 0;
            expected.push(false);
        } else {
            failures += 1;
            expected.push(failures > 2);
            if failures > 2 {
                failures = 0;
            }
        }
    }
    assert_eq!(shrinks(&log, 0.98), expected);
    assert!(expected.iter().filter(|&&s| s).count() > 10);
}

#[test]
fn bas_shrinks_every_iteration() {
    let space = SearchSpace::new(&[2.5, -1.0]).unwrap();
    let mut log = Log::default();
    minimize(
        &bas(30),
        &space,
        &mut FnObjective(rastrigin),
        &mut log,
        None,
        0,
    )
    .unwrap();
    let mut s = 0.98_f64;
    for &step in &log.step {
        s = 0.9 * s + 2.22e-16;
        assert_eq!(step, s);
    }
}

// ------------------------------------------------------------------------------------ properties

proptest! {
    // Repeatable, as the fuzz tests: a fixed seed and no failure files written into src/.
    #![proptest_config(ProptestConfig {
        cases: 32,
        rng_seed: proptest::test_runner::RngSeed::Fixed(0x5EED_BEE7),
        failure_persistence: None,
        ..ProptestConfig::default()
    })]

    #[test]
    fn any_run_keeps_its_invariants(
        seed in any::<u64>(),
        x0 in prop::collection::vec(-5.0..5.0_f64, 1..6),
        beetles in 1..6_usize,
        max_iter in 0..40_usize,
        half_width in 0.1..3.0_f64,
    ) {
        let n = x0.len();
        let lower = vec![-half_width; n];
        let upper = vec![half_width; n];
        let space = SearchSpace::new(&x0).unwrap().with_bounds(&lower, &upper).unwrap();
        let alg = Bsas::new(BsasSettings {
            beetles,
            base: BasSettings { max_iter, ..BasSettings::default() },
            ..BsasSettings::default()
        }).unwrap();
        let mut rec = Recorder::new(rastrigin);
        let m = minimize(&alg, &space, &mut rec, &mut (), None, seed).unwrap();
        prop_assert_eq!(m.nit, max_iter);
        prop_assert_eq!(m.nfev, 1 + 3 * beetles * m.nit);
        prop_assert_eq!(rec.points(), n * m.nfev);
        prop_assert_eq!(m.history.len(), m.nit + 1);
        prop_assert!(m.history.windows(2).all(|w| w[1] <= w[0]));
        prop_assert_eq!(m.fun, rastrigin(&m.x));
        prop_assert!(rec.batches.iter().flatten().all(|v| v.abs() <= half_width));
        let again = minimize(&alg, &space, &mut FnObjective(rastrigin), &mut (), None, seed).unwrap();
        prop_assert_eq!(again.history, m.history);
    }
}

// ------------------------------------------------------------------------------------ status and sizes

#[test]
fn only_the_iteration_budget_is_not_a_success() {
    // scipy's convention: the budget ran out is status 1 and success False.
    let codes: Vec<i32> = Termination::ALL.iter().map(|t| t.status()).collect();
    assert_eq!(codes, [1, 2, 3, 4]);
    for t in Termination::ALL {
        assert_eq!(t.success(), t != Termination::MaxIterations, "{t:?}");
        assert!(!t.message().is_empty() && !t.name().is_empty());
    }
    let m = run(&bsas(10, 3), sphere, &[0.5, -2.0], 0);
    assert_eq!(m.termination, Termination::MaxIterations);
    assert!(!m.termination.success());
}

/// An objective that must never be called (the run is refused before it starts).
struct Untouchable;

impl Objective for Untouchable {
    fn evaluate(&mut self, _: &[f64], _: usize, _: &mut [f64]) -> Result<()> {
        panic!("the objective was evaluated");
    }
}

proptest! {
    /// A swarm of beetles x dim values beyond MAX_SWARM_VALUES is refused, naming `beetles`,
    /// before anything of that size is allocated (10^6 beetles x 10^5 coordinates is 800 GB).
    #[test]
    fn a_swarm_too_large_is_refused_before_allocating(beetles in 1usize..=MAX_BEETLES, dim in 1usize..200_000) {
        let fits = beetles.checked_mul(dim).is_some_and(|v| v <= MAX_SWARM_VALUES);
        let checked = check_swarm_size(beetles, dim);
        prop_assert_eq!(checked.is_ok(), fits);
        if !fits {
            let alg = bsas(beetles, 1);
            let x0 = vec![0.0; dim];
            let space = SearchSpace::new(&x0).unwrap();
            let err = minimize(&alg, &space, &mut Untouchable, &mut (), None, 0).unwrap_err();
            prop_assert_eq!(err.field(), Some("beetles"));
        }
    }
}

#[test]
fn the_issue_s_swarm_is_refused() {
    let alg = bsas(1_000_000, 1);
    let x0 = vec![0.0; 100_000];
    let space = SearchSpace::new(&x0).unwrap();
    let err = minimize(&alg, &space, &mut Untouchable, &mut (), None, 0).unwrap_err();
    assert!(
        err.to_string()
            .starts_with("beetles: got 1000000 beetles x 100000 coordinates"),
        "{err}"
    );
}
