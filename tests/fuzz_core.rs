//! Property tests ("fuzzing") of the core: whatever the input, the model inverse, the optimizers
//! and the calibration answer with a value or a clean `Err`, never a panic (proptest turns a
//! panic into a failure and shrinks the input). Kept brief (128-256 cases per property) so that
//! `cargo test` stays fast. The runs are seeded (repeatable); set PROPTEST_RNG_SEED (and
//! PROPTEST_CASES) to explore further. Failure persistence is off so a failing run leaves no
//! `proptest-regressions/` file in the repository; the printed minimal input is the reproducer.

use beetlecal::calib::{self, Gauge, Procedure, Settings};
use beetlecal::model::{self, Loss, Params, Sensor, SimulationSettings, N_PARAMS};
use beetlecal::optim::{self, Algorithm, Bas, BasSettings, Bsas, BsasSettings, FnObjective};
use beetlecal::optim::{Minimum, SearchSpace};
use beetlecal::Error;
use nalgebra::Vector3;
use proptest::prelude::*;
use proptest::test_runner::{Config, RngSeed};

const G: f64 = 9.80665;

fn config(cases: u32) -> Config {
    let from_env = Config::default();
    Config {
        cases: if std::env::var_os("PROPTEST_CASES").is_some() {
            from_env.cases
        } else {
            cases
        },
        rng_seed: if std::env::var_os("PROPTEST_RNG_SEED").is_some() {
            from_env.rng_seed
        } else {
            RngSeed::Fixed(0x5EED_BEE7)
        },
        failure_persistence: None,
        ..from_env
    }
}

/// Any f64 at all (NaN, infinities, subnormals, huge), mixed with ordinary values so that the
/// valid paths are exercised too.
fn any_f64() -> impl Strategy<Value = f64> {
    prop_oneof![
        3 => -1e4..1e4f64,
        1 => prop::num::f64::ANY,
        1 => prop::sample::select(vec![
            0.0,
            -0.0,
            f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::MIN_POSITIVE,
            1e-300,
            1e300,
            -1e300,
            f64::MAX,
            G,
        ]),
    ]
}

/// A plausible sensor: |K| in [50, 5000] with either sign, |b| <= 1 m/s^2, |S| <= 0.02 and
/// |K2| <= 1e-5 |K| per m/s^2 (the paper's Table 1 sensor has |K2/K| ~ 5e-6).
fn plausible_params() -> impl Strategy<Value = Params> {
    (
        prop::array::uniform3((50.0..5000.0f64, any::<bool>())),
        prop::array::uniform3(-1.0..1.0f64),
        prop::array::uniform6(-0.02..0.02f64),
        prop::array::uniform3(-1e-5..1e-5f64),
    )
        .prop_map(|(k, b, s, k2)| {
            let mut theta = [0.0; N_PARAMS];
            for j in 0..3 {
                theta[j] = if k[j].1 { k[j].0 } else { -k[j].0 };
                theta[3 + j] = b[j];
                theta[12 + j] = k2[j] * k[j].0;
            }
            theta[6..12].copy_from_slice(&s);
            Params(theta)
        })
}

/// Valid but unusual sensors: |K| log-uniform in [1e-3, 1e6] with either sign, |b| <= 100,
/// |S| <= 0.5, |K2| <= 0.1 |K|.
fn wide_params() -> impl Strategy<Value = Params> {
    (
        prop::array::uniform3((-3.0..6.0f64, any::<bool>())),
        prop::array::uniform3(-100.0..100.0f64),
        prop::array::uniform6(-0.5..0.5f64),
        prop::array::uniform3(-0.1..0.1f64),
    )
        .prop_map(|(k, b, s, k2)| {
            let mut theta = [0.0; N_PARAMS];
            for j in 0..3 {
                let magnitude = 10f64.powf(k[j].0);
                theta[j] = if k[j].1 { magnitude } else { -magnitude };
                theta[3 + j] = b[j];
                theta[12 + j] = k2[j] * magnitude;
            }
            theta[6..12].copy_from_slice(&s);
            Params(theta)
        })
}

/// The paper's Table 1 parameters.
fn paper_params() -> Params {
    Params(beetlecal::model::PAPER_TABLE_1)
}

fn is_invalid(e: &Error) -> bool {
    matches!(e, Error::InvalidArgument { .. })
}

/// When the sensor is valid and forward(A) finite: inverse(forward(A)) is None or a B that
/// solves forward(B) = forward(A) to rounding (the size of the terms that cancel sets it).
fn check_inverse_solves(theta: [f64; N_PARAMS], a: [f64; 3]) -> Result<(), TestCaseError> {
    let Ok(sensor) = Sensor::new(Params(theta)) else {
        return Ok(());
    };
    let a = Vector3::from(a);
    let n = sensor.forward(&a);
    if !n.iter().all(|v| v.is_finite()) {
        return Ok(());
    }
    if let Some(b) = sensor.inverse(&n) {
        let again = sensor.forward(&b);
        let mut scale = n.norm() + (sensor.jacobian_a(&b) * b).norm();
        for j in 0..3 {
            scale += (theta[j] * theta[3 + j]).abs() + (theta[12 + j] * b[j] * b[j]).abs();
        }
        prop_assert!(
            (again - n).norm() <= 1e-9 * scale,
            "inverse returned B = {b:?}, forward(B) = {again:?}, but N = forward(A) = {n:?} (A = {a:?}, theta = {theta:?})"
        );
    }
    Ok(())
}

proptest! {
    #![proptest_config(config(256))]

    /// inverse(forward(A)) == A to 1e-10 (relative to max(|A|, g)) for plausible sensors and
    /// specific forces within +-60 g.
    #[test]
    fn inverse_undoes_forward(
        params in plausible_params(),
        a in prop::array::uniform3(-60.0 * G..60.0 * G),
    ) {
        let sensor = Sensor::new(params).expect("a plausible sensor is valid");
        let a = Vector3::from(a);
        let n = sensor.forward(&a);
        let back = sensor.inverse(&n);
        prop_assert!(back.is_some(), "inverse failed for A = {a:?}, N = {n:?}");
        let back = back.unwrap_or_else(Vector3::zeros);
        let tolerance = 1e-10 * a.norm().max(G);
        prop_assert!(
            (back - a).norm() <= tolerance,
            "A = {a:?}, inverse(forward(A)) = {back:?}, error {:e} > {tolerance:e}",
            (back - a).norm()
        );
    }

    /// Valid but unusual sensors (wide_params) and |A| <= 1000: the inverse of forward(A) is
    /// None or a solution, a B with forward(B) = forward(A) (with a strong K2 the model is not
    /// one-to-one, so B need not be A).
    #[test]
    fn inverse_of_unusual_sensors_is_a_solution_or_none(
        params in wide_params(),
        a in prop::array::uniform3(-1e3..1e3f64),
    ) {
        check_inverse_solves(params.0, a)?;
    }

    /// The same for any parameters the constructor accepts and any specific force.
    #[test]
    fn inverse_of_any_sensor_is_a_solution_or_none(
        theta in prop::array::uniform15(any_f64()),
        a in prop::array::uniform3(any_f64()),
    ) {
        check_inverse_solves(theta, a)?;
    }

    /// Arbitrary parameters and raw rows: construction is Ok or InvalidArgument; the inverse is
    /// a finite vector or None; residuals/jacobian are Ok or Err; cost is a number. No panic.
    #[test]
    fn model_never_panics(
        theta in prop::collection::vec(any_f64(), 0..18),
        raw in prop::collection::vec(any_f64(), 0..40),
        g in any_f64(),
        l1 in any::<bool>(),
    ) {
        let params = match Params::from_slice(&theta) {
            Ok(p) => p,
            Err(e) => {
                prop_assert!(is_invalid(&e), "Params::from_slice: {e:?}");
                return Ok(());
            }
        };
        let sensor = match Sensor::new(params) {
            Ok(s) => s,
            Err(e) => {
                prop_assert!(is_invalid(&e), "Sensor::new: {e:?}");
                return Ok(());
            }
        };
        for row in raw.chunks_exact(3) {
            if let Some(a) = sensor.inverse(&Vector3::new(row[0], row[1], row[2])) {
                prop_assert!(a.iter().all(|v| v.is_finite()), "inverse gave {a:?}");
            }
        }
        if let Err(e) = model::residuals(&sensor, &raw, g) {
            prop_assert!(is_invalid(&e) || matches!(e, Error::NotConverged(_)), "{e:?}");
        }
        if let Err(e) = model::jacobian(&sensor, &raw, g) {
            prop_assert!(is_invalid(&e) || matches!(e, Error::NotConverged(_)), "{e:?}");
        }
        let whole_rows = &raw[..raw.len() / 3 * 3];
        if model::check_g(g).is_ok() {
            let loss = if l1 { Loss::L1 } else { Loss::L2 };
            let c = model::cost(&sensor, whole_rows, g, loss);
            prop_assert!(!c.is_nan() || whole_rows.iter().any(|v| !v.is_finite()), "cost NaN");
        }
    }

    /// The design: Ok (whole rows) or InvalidArgument for any step. (Steps are drawn from a
    /// list: a fine but valid step such as 1e-5 degrees would legitimately ask for 10^8 rows.)
    #[test]
    fn positions_never_panic(
        step in prop::sample::select(vec![
            45.0, 30.0, 90.0, 180.0, 120.0, 7.0, 0.0, -45.0, 360.0, 1e300, f64::NAN,
            f64::INFINITY, 1e-300, f64::MIN_POSITIVE, 5e-324,
        ]),
    ) {
        match model::positions(step) {
            Ok(rows) => prop_assert_eq!(rows.len() % 3, 0),
            Err(e) => prop_assert!(is_invalid(&e), "positions({step}): {e:?}"),
        }
    }

    /// The simulator: finite raw output or InvalidArgument for any gravity, noise, sample
    /// count and directions.
    #[test]
    fn simulation_never_panics(
        directions in prop::collection::vec(any_f64(), 0..30),
        g in any_f64(),
        noise in any_f64(),
        samples in 0usize..4,
        seed in any::<u64>(),
    ) {
        let sensor = Sensor::new(paper_params()).expect("Table 1 is valid");
        let settings = SimulationSettings { g, noise, samples, seed };
        match model::simulate_static(&sensor, &directions, &settings) {
            Ok(raw) => {
                prop_assert_eq!(raw.len(), directions.len());
                prop_assert!(
                    raw.iter().all(|v| v.is_finite()),
                    "simulate_static returned non-finite raw output {raw:?} (g = {g:e}, noise = {noise:e})"
                );
            }
            Err(e) => prop_assert!(is_invalid(&e), "simulate_static: {e:?}"),
        }
    }
}

/// The field an InvalidArgument names.
fn invalid_field(e: &Error) -> Option<&str> {
    match e {
        Error::InvalidArgument { field, .. } => Some(field),
        _ => None,
    }
}

/// A simulated output that overflows must be refused, not returned as inf: the largest gravity
/// accepted (1e6) on a sensor with K2 = 1e300 (K2 g^2 = 1e312). Gravity beyond 1e6 is refused as
/// g.
#[test]
fn simulation_refuses_overflowing_output_and_gravity() {
    let mut theta = paper_params().0;
    theta[12..15].fill(1e300);
    let sensor = Sensor::new(Params(theta)).expect("a valid (absurd) sensor");
    let settings = |g: f64| SimulationSettings {
        g,
        noise: 0.0,
        samples: 1,
        seed: 0,
    };
    let overflow = model::simulate_static(&sensor, &[0.0, 0.0, 1.0], &settings(1e6));
    assert!(
        matches!(&overflow, Err(e) if is_invalid(e)),
        "simulate_static with an overflowing output gave {overflow:?}"
    );
    let sensor = Sensor::new(paper_params()).expect("Table 1 is valid");
    let huge = model::simulate_static(&sensor, &[0.0, 0.0, 1.0], &settings(1e300)).unwrap_err();
    assert_eq!(invalid_field(&huge), Some("g"), "{huge:?}");
}

/// Found by `inverse_of_any_sensor_is_a_solution_or_none` (PROPTEST_CASES=20000): with
/// K_ax ~ 8e132 and S_ayx ~ -3e167 the product M^-1 N underflows to 0, the first sweep changes
/// nothing, and `inverse` returned A = 0 as converged although forward(0) = 0 != N.
#[test]
fn inverse_does_not_return_an_underflowed_non_solution() {
    let theta = [
        8.260584342112804e132,
        -8577.346266523362,
        3336.800779222866,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
        -2.710013967317401e167,
        2.2250738585072014e-308,
        -6036.357253094516,
        0.0,
        0.0,
        0.0,
    ];
    let outcome = check_inverse_solves(theta, [0.0, 670.5366660028105, 0.0]);
    assert!(outcome.is_ok(), "{outcome:?}");
}

/// Found by `calibrate_never_panics` (PROPTEST_RNG_SEED=7, PROPTEST_CASES=3000): g = f64::MAX
/// passed `check_g`, the observability check scaled the bias columns by g to inf, and
/// nalgebra's SVD (no iteration limit) never returned. `check_g` now refuses it at once.
#[test]
fn calibrate_with_the_largest_gravity_is_refused_as_g() {
    let sensor = Sensor::new(paper_params()).expect("Table 1 is valid");
    let dirs = model::positions(45.0).expect("a valid step");
    let settings = SimulationSettings {
        g: G,
        noise: 1e-5,
        samples: 1,
        seed: 1,
    };
    let raw = model::simulate_static(&sensor, &dirs, &settings).expect("a valid simulation");
    let bsas = Bsas::new(BsasSettings::default()).expect("valid settings");
    let settings = Settings {
        g: f64::MAX,
        preset: Some(paper_params()),
        loss: Loss::L2,
        procedure: Procedure::Joint,
        gauge: Gauge::Preset,
        fixed: [false; N_PARAMS],
        optimizer: &bsas,
        rounds: Some(1),
        polish: true,
        robust: None,
        seed: 1,
    };
    let refused = calib::calibrate(&raw, &settings, &mut ()).unwrap_err();
    assert_eq!(invalid_field(&refused), Some("g"), "{refused:?}");
}

/// Bas or Bsas from fuzzed settings, or the error of its constructor.
#[derive(Debug, Clone)]
struct FuzzedOptimizer {
    swarm: bool,
    base: BasSettings,
    beetles: usize,
    p_pos: f64,
    p_st: f64,
    n_st: usize,
}

fn fuzzed_optimizer() -> impl Strategy<Value = FuzzedOptimizer> {
    let length = prop_oneof![4 => 1e-3..10.0f64, 1 => any_f64()];
    let decay = prop_oneof![4 => 0.01..0.99f64, 1 => any_f64()];
    let resolution = prop_oneof![4 => 0.0..1e-3f64, 1 => any_f64()];
    let probability = prop_oneof![4 => 0.0..=1.0f64, 1 => any_f64()];
    (
        any::<bool>(),
        (
            length.clone(),
            decay.clone(),
            length,
            decay,
            resolution.clone(),
            resolution,
            0usize..40,
        ),
        prop_oneof![6 => 1usize..12, 1 => Just(0usize)],
        probability.clone(),
        probability,
        0usize..5,
    )
        .prop_map(
            |(
                swarm,
                (step, step_decay, antenna, antenna_decay, min_step, min_antenna, max_iter),
                beetles,
                p_pos,
                p_st,
                n_st,
            )| {
                FuzzedOptimizer {
                    swarm,
                    base: BasSettings {
                        step,
                        step_decay,
                        antenna,
                        antenna_decay,
                        min_step,
                        min_antenna,
                        max_iter,
                    },
                    beetles,
                    p_pos,
                    p_st,
                    n_st,
                }
            },
        )
}

enum Built {
    Bas(Bas),
    Bsas(Bsas),
}

impl Built {
    fn algorithm(&self) -> &dyn Algorithm {
        match self {
            Built::Bas(b) => b,
            Built::Bsas(b) => b,
        }
    }

    fn beetles(&self) -> usize {
        match self {
            Built::Bas(_) => 1,
            Built::Bsas(b) => b.settings().beetles,
        }
    }
}

fn build(o: &FuzzedOptimizer) -> beetlecal::Result<Built> {
    if o.swarm {
        Bsas::new(BsasSettings {
            beetles: o.beetles,
            p_pos: o.p_pos,
            p_st: o.p_st,
            n_st: o.n_st,
            base: o.base,
        })
        .map(Built::Bsas)
    } else {
        Bas::new(o.base).map(Built::Bas)
    }
}

/// The sum of squares with, on request, NaN at some points (a NaN must count as worse than any
/// finite value, never as an error after x0).
fn objective(nan_sometimes: bool) -> impl FnMut(&[f64]) -> f64 {
    let mut calls = 0usize;
    move |x: &[f64]| {
        calls += 1;
        if nan_sometimes && calls > 1 && calls.is_multiple_of(3) {
            f64::NAN
        } else {
            x.iter().map(|v| v * v).sum()
        }
    }
}

fn check_minimum(
    m: &Minimum,
    beetles: usize,
    bounds: &Option<(Vec<f64>, Vec<f64>)>,
) -> Result<(), TestCaseError> {
    prop_assert_eq!(m.history.len(), m.nit + 1);
    prop_assert_eq!(m.nfev, 1 + 3 * beetles * m.nit);
    prop_assert!(
        m.history.windows(2).all(|w| w[1] <= w[0]),
        "history rises: {:?}",
        m.history
    );
    prop_assert_eq!(m.fun.to_bits(), m.history[m.nit].to_bits());
    let again: f64 = m.x.iter().map(|v| v * v).sum();
    prop_assert_eq!(again.to_bits(), m.fun.to_bits(), "fun is not f(x)");
    if let Some((lo, hi)) = bounds {
        for (j, &x) in m.x.iter().enumerate() {
            prop_assert!(
                lo[j] <= x && x <= hi[j],
                "x[{}] = {} outside [{}, {}]",
                j,
                x,
                lo[j],
                hi[j]
            );
        }
    }
    Ok(())
}

proptest! {
    #![proptest_config(config(256))]

    /// Random settings, start points, bounds and scales: every constructor answers Ok or
    /// InvalidArgument, and `minimize` Ok (with a consistent result) or InvalidArgument.
    #[test]
    fn optimizers_never_panic(
        o in fuzzed_optimizer(),
        x0 in prop::collection::vec(prop_oneof![4 => -10.0..10.0f64, 1 => any_f64()], 0..6),
        bounds in prop::option::of(prop::collection::vec((any_f64(), any_f64()), 0..6)),
        scale in prop::option::of(prop::collection::vec(prop_oneof![4 => 1e-3..10.0f64, 1 => any_f64()], 0..6)),
        nan_sometimes in any::<bool>(),
        seed in any::<u64>(),
    ) {
        let built = match build(&o) {
            Ok(b) => b,
            Err(e) => {
                prop_assert!(is_invalid(&e), "constructor: {e:?}");
                return Ok(());
            }
        };
        let mut space = match SearchSpace::new(&x0) {
            Ok(s) => s,
            Err(e) => {
                prop_assert!(is_invalid(&e), "SearchSpace::new: {e:?}");
                return Ok(());
            }
        };
        if let Some(scale) = &scale {
            space = match space.with_scale(scale) {
                Ok(s) => s,
                Err(e) => {
                    prop_assert!(is_invalid(&e), "with_scale: {e:?}");
                    return Ok(());
                }
            };
        }
        let bounds: Option<(Vec<f64>, Vec<f64>)> =
            bounds.map(|b| b.into_iter().unzip());
        if let Some((lo, hi)) = &bounds {
            space = match space.with_bounds(lo, hi) {
                Ok(s) => s,
                Err(e) => {
                    prop_assert!(is_invalid(&e), "with_bounds: {e:?}");
                    return Ok(());
                }
            };
        }
        let mut fun = FnObjective(objective(nan_sometimes));
        match optim::minimize(built.algorithm(), &space, &mut fun, &mut (), None, seed) {
            Ok(m) => check_minimum(&m, built.beetles(), &bounds)?,
            Err(e) => prop_assert!(is_invalid(&e), "minimize: {e:?}"),
        }
    }

    /// The same seed gives a bit-identical run.
    #[test]
    fn optimizers_are_deterministic(
        x0 in prop::collection::vec(-10.0..10.0f64, 1..5),
        beetles in 1usize..6,
        seed in any::<u64>(),
    ) {
        let bsas = Bsas::new(BsasSettings {
            beetles,
            base: BasSettings { max_iter: 30, ..BasSettings::default() },
            ..BsasSettings::default()
        })
        .expect("valid settings");
        let space = SearchSpace::new(&x0).expect("finite x0");
        let run = || {
            let mut fun = FnObjective(objective(false));
            optim::minimize(&bsas, &space, &mut fun, &mut (), None, seed).expect("a clean run")
        };
        let (a, b) = (run(), run());
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        prop_assert_eq!(bits(&a.x), bits(&b.x));
        prop_assert_eq!(bits(&a.history), bits(&b.history));
        prop_assert_eq!(a.nfev, b.nfev);
    }
}

/// A swarm so large that 2 * beetles * n overflows must be refused (by `Bsas::new` or by
/// `minimize`), not crash with "capacity overflow" (from Python: `Bsas(beetles=2**62)`).
#[test]
fn huge_swarm_is_refused_not_a_panic() {
    let settings = BsasSettings {
        beetles: usize::MAX / 2,
        base: BasSettings {
            max_iter: 1,
            ..BasSettings::default()
        },
        ..BsasSettings::default()
    };
    let outcome = std::panic::catch_unwind(|| {
        let bsas = match Bsas::new(settings) {
            Ok(b) => b,
            Err(e) => return Err(e),
        };
        let space = SearchSpace::new(&[1.0]).expect("finite x0");
        let mut fun = FnObjective(|x: &[f64]| x[0] * x[0]);
        optim::minimize(&bsas, &space, &mut fun, &mut (), None, 1).map(|_| ())
    });
    match outcome {
        Ok(Err(e)) => assert!(is_invalid(&e), "expected InvalidArgument, got {e:?}"),
        Ok(Ok(())) => panic!("a swarm of usize::MAX/2 beetles ran"),
        Err(_) => {
            panic!("Bsas with beetles = usize::MAX/2 panicked instead of returning InvalidArgument")
        }
    }
}

/// Raw data: either arbitrary values or a simulation of a plausible sensor at random (possibly
/// degenerate) directions.
fn fuzzed_raw() -> impl Strategy<Value = Vec<f64>> {
    prop_oneof![
        prop::collection::vec(any_f64(), 0..45),
        (
            plausible_params(),
            prop::collection::vec(-1.0..1.0f64, 0..45),
            prop::sample::select(vec![0.0, 1e-5, 1e-3]),
            any::<u64>(),
        )
            .prop_map(|(params, directions, noise, seed)| {
                let sensor = Sensor::new(params).expect("a plausible sensor is valid");
                let settings = SimulationSettings {
                    g: G,
                    noise,
                    samples: 1,
                    seed,
                };
                model::simulate_static(&sensor, &directions[..directions.len() / 3 * 3], &settings)
                    .unwrap_or_default()
            }),
        (
            prop::sample::select(vec![45.0, 90.0]),
            plausible_params(),
            any::<u64>()
        )
            .prop_map(|(step, params, seed)| {
                let sensor = Sensor::new(params).expect("a plausible sensor is valid");
                let dirs = model::positions(step).expect("a valid step");
                let settings = SimulationSettings {
                    g: G,
                    noise: 1e-5,
                    samples: 1,
                    seed,
                };
                model::simulate_static(&sensor, &dirs, &settings).expect("a valid simulation")
            }),
    ]
}

proptest! {
    #![proptest_config(config(128))]

    /// Random raw data and settings: `calibrate` answers Ok (finite, no worse than its preset)
    /// or InvalidArgument / NotConverged. No panic.
    #[test]
    fn calibrate_never_panics(
        raw in fuzzed_raw(),
        g in prop_oneof![4 => Just(G), 1 => any_f64()],
        preset in prop::option::of(prop_oneof![
            3 => plausible_params(),
            1 => prop::array::uniform15(any_f64()).prop_map(Params),
        ]),
        l1 in any::<bool>(),
        staged in any::<bool>(),
        gauge in prop::sample::select(vec![Gauge::Preset, Gauge::Triangular, Gauge::Free]),
        fixed in prop::array::uniform15(prop::bool::weighted(0.1)),
        swarm in any::<bool>(),
        max_iter in 0usize..8,
        // rounds = None (up to 20 rounds until no gain) is slow in a debug build; 1-2 rounds
        // exercise the same code.
        rounds in (1usize..3).prop_map(Some),
        polish in any::<bool>(),
        seed in any::<u64>(),
    ) {
        let base = BasSettings { max_iter, ..BasSettings::default() };
        let bas = Bas::new(base).expect("valid settings");
        let bsas = Bsas::new(BsasSettings { beetles: 3, base, ..BsasSettings::default() })
            .expect("valid settings");
        let optimizer: &dyn Algorithm = if swarm { &bsas } else { &bas };
        let settings = Settings {
            g,
            preset,
            loss: if l1 { Loss::L1 } else { Loss::L2 },
            procedure: if staged { Procedure::Staged } else { Procedure::Joint },
            gauge,
            fixed,
            optimizer,
            rounds,
            polish,
            robust: None,
            seed,
        };
        match calib::calibrate(&raw, &settings, &mut ()) {
            Ok(c) => {
                prop_assert!(c.theta.iter().all(|v| v.is_finite()), "theta {:?}", c.theta);
                prop_assert!(c.cost.is_finite(), "cost {}", c.cost);
                let start = Sensor::new(Params(c.preset)).expect("the preset used is valid");
                let start_cost = model::cost(&start, &raw, g, settings.loss);
                prop_assert!(c.cost <= start_cost, "cost {} above the preset's {}", c.cost, start_cost);
            }
            Err(e) => prop_assert!(
                is_invalid(&e) || matches!(e, Error::NotConverged(_)),
                "calibrate: {e:?}"
            ),
        }
    }
}
