//! The hot path allocates nothing: the cost (Eq. 12-13) on any sensor and row count, the
//! optimizer's per-point preparation, and BSAS's iterations (beyond the doublings of the
//! returned history of best values), and the gyroscope's closure evaluation. Counted by a
//! global allocator, per thread, so that the test harness's own threads do not count.

use beetlecal::calib::{Basis, Fit, Gauge};
use beetlecal::gyro::{free_parameters, Closure, Motion, Series, K_AT, N_GYRO};
use beetlecal::model::{self, Loss, MatrixCache, Params, Sensor, SimulationSettings, N_PARAMS};
use beetlecal::optim::{self, Bsas, BsasSettings, FnObjective, SearchSpace};
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::hint::black_box;

struct Counting;

thread_local! {
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
}

// SAFETY: every call is passed on to the system allocator unchanged; the counter is a
// thread-local Cell with a const initialiser, which never allocates.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.with(|n| n.set(n.get() + 1));
        unsafe { System.alloc(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCATIONS.with(|n| n.set(n.get() + 1));
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// Allocations made by `f` on this thread.
fn allocations(f: impl FnOnce()) -> usize {
    let before = ALLOCATIONS.with(Cell::get);
    f();
    ALLOCATIONS.with(Cell::get) - before
}

const G: f64 = 9.80665;

/// Table 1 (K2 about 1e-4 of K: three sweeps), its linear twin, and a strong K2 whose rows
/// need more sweeps and Newton.
fn sensors() -> Vec<Sensor> {
    let table_1 = model::PAPER_TABLE_1;
    let mut linear = table_1;
    linear[12..15].fill(0.0);
    let mut strong = table_1;
    for j in 0..3 {
        strong[12 + j] = 0.3 * table_1[j].abs() / (2.0 * G);
    }
    [table_1, linear, strong]
        .iter()
        .map(|t| Sensor::new(Params(*t)).expect("valid sensor"))
        .collect()
}

fn raw(rows: usize) -> Vec<f64> {
    let sensor = Sensor::new(Params(model::PAPER_TABLE_1)).expect("valid sensor");
    let design = model::positions(45.0).expect("24 positions");
    let directions: Vec<f64> = design.iter().copied().cycle().take(3 * rows).collect();
    let settings = SimulationSettings {
        g: G,
        noise: 1e-3,
        samples: 1,
        seed: 1,
    };
    model::simulate_static(&sensor, &directions, &settings).expect("valid simulation")
}

#[test]
fn the_cost_allocates_nothing() {
    let sensors = sensors();
    for rows in [24, 23, 2401] {
        let raw = raw(rows);
        for sensor in &sensors {
            for loss in [Loss::L1, Loss::L2] {
                let made = allocations(|| {
                    for _ in 0..50 {
                        black_box(model::cost(black_box(sensor), black_box(&raw), G, loss));
                    }
                });
                assert_eq!(made, 0, "{rows} rows, {loss:?}");
            }
        }
    }
}

#[test]
fn preparing_each_point_allocates_nothing() {
    let raw = raw(24);
    let basis = Basis::new(Gauge::Preset, &[false; N_PARAMS]);
    let fit = Fit {
        raw: &raw,
        g: G,
        theta0: model::PAPER_TABLE_1,
        basis: &basis,
        cancel: beetlecal::error::never_cancelled(),
    };
    let mut z = vec![0.0; basis.len()];
    let mut cache = MatrixCache::default();
    let made = allocations(|| {
        for k in 0..200 {
            // Each coordinate in turn: a K or S move needs a new M^-1, a b0 or K2 move reuses
            // the cached one.
            let c = k % z.len();
            z[c] += 1e-6;
            black_box(fit.cost_cached(&z, Loss::L1, &mut cache));
            black_box(Sensor::new(Params(fit.theta(&z))).is_ok());
        }
    });
    assert_eq!(made, 0);
}

#[test]
fn bsas_iterations_allocate_nothing_but_the_history_doublings() {
    // A run allocates its buffers and its result; an iteration allocates nothing. The history
    // (one best value per iteration, returned as `Minimum::history`) grows by doubling: a run
    // k times longer makes at most log2(k) + 1 more allocations, not k.
    let run = |max_iter: usize| {
        let mut settings = BsasSettings::default();
        settings.base.max_iter = max_iter;
        settings.base.min_step = 0.0;
        settings.base.min_antenna = 0.0;
        let bsas = Bsas::new(settings).expect("valid settings");
        let space = SearchSpace::new(&[1.0, 2.0, 3.0]).expect("finite start");
        let mut objective = FnObjective(|x: &[f64]| x.iter().map(|v| v * v).sum::<f64>());
        allocations(|| {
            let found = optim::minimize(&bsas, &space, &mut objective, &mut (), None, 3)
                .expect("minimizes");
            assert_eq!(found.nit, max_iter);
        })
    };
    let short = run(10);
    for longer in [1_000, 10_000] {
        let extra = run(longer) - short;
        let doublings = (longer as f64 / 10.0).log2().ceil() as usize + 1;
        assert!(
            extra <= doublings,
            "{longer} iterations: {extra} more allocations"
        );
    }
}

/// The gyroscope's closure residuals and their Jacobian (the integration with its forward-mode
/// derivatives) allocate nothing, for both models.
#[test]
fn closure_residuals_and_jacobian_allocate_nothing() {
    // 4 x 100 samples run on this thread; 4 x 1000 are spread over rayon's threads, whose own
    // (allocation-free) integration the per-thread counter does not see: it checks the dispatch.
    for per_motion in [100, 1000] {
        closure_allocations(per_motion);
    }
}

fn closure_allocations(per_motion: usize) {
    let n = 4 * per_motion;
    let t: Vec<f64> = (0..n)
        .map(|i| 0.01 * i as f64 + 1e-4 * (i % 3) as f64)
        .collect();
    let raw: Vec<f64> = (0..n)
        .flat_map(|i| {
            let s = (i as f64 * 0.02).sin();
            [0.8 * s, -0.5 * s, 0.3 + 0.1 * s]
        })
        .collect();
    let force: Vec<f64> = (0..n).flat_map(|_| [0.0, 0.0, 9.8]).collect();
    let motions: Vec<Motion> = (0..4)
        .map(|k| Motion {
            start: per_motion * k,
            stop: per_motion * (k + 1) - 1,
            from: [0.0, 0.0, 1.0],
            to: [0.0, 0.6, 0.8],
            weight: 1.0,
        })
        .collect();
    let mut theta = [0.0; N_GYRO];
    theta[K_AT..K_AT + 3].copy_from_slice(&[1.0, 1.01, 0.99]);
    for model in [12, 21] {
        let free = free_parameters(model, true).unwrap();
        let problem = Closure {
            series: Series {
                t: &t,
                raw: &raw,
                force: Some(&force),
            },
            motions: &motions,
            theta0: theta,
            free: &free,
            stride: 1,
        };
        let mut r = vec![0.0; 2 * motions.len()];
        let mut j = vec![0.0; 2 * motions.len() * free.len()];
        problem.evaluate(&theta, &mut r, Some(&mut j)); // rayon's pool starts here
        let before = ALLOCATIONS.with(Cell::get);
        problem.evaluate(&theta, &mut r, Some(&mut j));
        problem.evaluate(&theta, &mut r, None);
        assert_eq!(
            ALLOCATIONS.with(Cell::get) - before,
            0,
            "model {model}, {per_motion} samples per motion"
        );
        assert!(j.iter().any(|v| *v != 0.0));
    }
}

#[test]
fn the_magnetometer_sums_allocate_nothing() {
    use beetlecal::calib::LeastSquares;
    use beetlecal::mag::{
        Cached, Model, Pass, Problem, RobustLoss, N_PARAMS as MAG_PARAMS, PARALLEL_MIN,
    };
    // A serial-sized sample set (the parallel path's blocks are rayon's, not ours).
    let n = PARALLEL_MIN / 4;
    let mag: Vec<f64> = (0..n)
        .flat_map(|i| {
            let (a, b) = (i as f64 * 0.37, i as f64 * 0.011);
            [
                50.0 * a.cos() * b.sin() + 3.0,
                45.0 * a.sin() * b.sin(),
                52.0 * b.cos(),
            ]
        })
        .collect();
    let up: Vec<f64> = mag
        .chunks_exact(3)
        .flat_map(|m| [m[2] / 52.0, 0.0, 0.0])
        .collect();
    let mut theta = [0.0; MAG_PARAMS];
    theta[3] = 1.0;
    theta[7] = 1.0;
    theta[11] = 1.0;
    for (model, tied) in [(Model::Ellipsoid, false), (Model::Full, true)] {
        let basis = model.basis(true, tied);
        for loss in [RobustLoss::Squares, RobustLoss::Cauchy(1.0)] {
            let problem = Problem {
                mag: &mag,
                up: tied.then_some(&up[..]),
                field: 50.0,
                theta0: theta,
                basis: &basis,
                weights: None,
                loss,
                dip_scale: 50.0,
                cancel: None,
            };
            let made = allocations(|| {
                for pass in [Pass::Cost, Pass::Normal, Pass::Covariance] {
                    black_box(problem.sums(black_box(&theta), pass).cost);
                }
            });
            assert_eq!(made, 0, "{model:?} {loss:?}");
            // What Levenberg-Marquardt calls: a trial's cost (which keeps the normal sums), then
            // the normal equations at an accepted point and at a new one.
            let cached = Cached::new(problem);
            let p = basis.len();
            let (mut jtj, mut jtr) = (nalgebra::DMatrix::zeros(p, p), nalgebra::DVector::zeros(p));
            let (z, moved) = (vec![0.0; p], vec![1e-3; p]);
            let made = allocations(|| {
                black_box(cached.cost(black_box(&z)).unwrap());
                black_box(cached.normal_equations(&z, &mut jtj, &mut jtr).unwrap());
                black_box(cached.normal_equations(&moved, &mut jtj, &mut jtr).unwrap());
            });
            assert_eq!(made, 0, "{model:?} {loss:?}, cached");
        }
    }
}
