//! The hot path allocates nothing: the cost (Eq. 12-13) on any sensor and row count, the
//! optimizer's per-point preparation, and BSAS's iterations (beyond the doublings of the
//! returned history of best values). Counted by a global allocator, per thread, so that the
//! test harness's own threads do not count.

use beetlecal::calib::{Basis, Fit, Gauge};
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
