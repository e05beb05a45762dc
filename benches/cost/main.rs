//! Native speed of the calibration cost (Eq. 12-13) against the machine's arithmetic limit, as a
//! criterion benchmark.
//!
//! ```text
//! cargo bench --bench cost                       # every benchmark (a few minutes)
//! cargo bench --bench cost -- --quick cost/      # a filter, criterion's short mode
//! cargo bench --bench cost --no-run              # build only (what CI does, through clippy)
//! cargo bench --bench cost -- --profile-time 10 calib/staged_bsas   # one workload, for a profiler
//! python benchmarks/bench.py --native --only native   # the ratios against the limit
//! ```
//!
//! What it measures, on the 24 positions of Sec. 3.3 simulated with the paper's Table 1 sensor
//! and 10 micro-g of noise:
//! - `cost/prepared`: `model::cost` with a prepared `Sensor` (the 24 exact inverses and the L1
//!   sum): one evaluation of Eq. (12)-(13), the row the performance target (2x the limit) is about;
//! - `cost/new_plus_cost`, `cost/new_only`: what a fresh parameter set costs, validation and
//!   M^-1 included, at the true parameters (the optimizers pay less: `calib::Fit::cost_cached`
//!   skips the validation and reuses M^-1 where K and S did not move);
//! - `replay/*`: `Sensor::new + cost` on the parameter sets that the paper's staged BSAS really
//!   evaluates (recorded from a run, [`record`]), all of them and stage by stage;
//! - `calib/staged_bsas`: the whole staged BSAS run (`calib::calibrate`, L1, rounds 1, no
//!   polish), and `calib/bsas_overhead`: BSAS on a trivial objective, per evaluation;
//! - `machine/*`: peak scalar, packed and AVX2 add+mul throughput, dependent-add latency, sqrt
//!   and div throughput ([`machine`]).
//!
//! Criterion reports time per iteration and, with each benchmark's throughput, units per second.
//! Before timing, the benchmark counts the work of one evaluation with a replica of the code
//! ([`replica`], flops and square roots) and prints it with one `WORK {...}` JSON line that
//! benchmarks/bench.py reads next to criterion's estimates to turn the times into ratios against
//! the arithmetic limit measured in the same run.

mod clock;
mod fixtures;
mod machine;
mod record;
mod replica;

use beetlecal::calib;
use beetlecal::model::{self, Loss, Params, Sensor, N_PARAMS};
use beetlecal::optim::{self, FnObjective, SearchSpace};
use criterion::measurement::Measurement;
use criterion::{BenchmarkGroup, Criterion, Throughput};
use fixtures::{library_cost, manufacturer_preset, paper_bsas, staged_settings, G, TRUE_THETA};
use replica::{flops, replica_cost, sqrts, Work};
use std::hint::black_box;
use std::time::Duration;

/// Loop trips per iteration of a machine benchmark (some 10-100 microseconds).
const TRIPS: u64 = 10_000;
/// `Sensor::new`: 70 mul + 32 add + 1 div; `Fit::theta`: 15 mul + 15 add (see [`replica`]).
const NEW_FLOPS: f64 = 102.0;
const NEW_DIVS: f64 = 1.0;
const THETA_FLOPS: f64 = 30.0;
/// The stages of the paper's procedure, in the order [`record::record_staged`] records them.
const STAGES: [calib::Group; 4] = calib::Group::STAGES;

/// The parameter sets of one staged run, split by stage.
struct Replay {
    thetas: Vec<[f64; N_PARAMS]>,
    starts: Vec<usize>,
}

impl Replay {
    fn stage(&self, k: usize) -> &[[f64; N_PARAMS]] {
        let end = self.starts.get(k + 1).copied().unwrap_or(self.thetas.len());
        &self.thetas[self.starts[k]..end]
    }
}

/// The work of the replay, summed: per stage, mismatches against the library, refusals.
#[derive(Default)]
struct ReplayWork {
    total: Work,
    per_stage: [Work; 4],
    mismatches: usize,
    invalid: usize,
    failed: usize,
    newton_evals: usize,
}

fn replay_work(raw: &[f64], replay: &Replay) -> ReplayWork {
    let mut out = ReplayWork::default();
    for (i, theta) in replay.thetas.iter().enumerate() {
        let (c, w) = replica_cost(theta, raw);
        out.mismatches += (c.to_bits() != library_cost(theta, raw).to_bits()) as usize;
        out.invalid += w.invalid as usize;
        out.failed += w.failed as usize;
        out.newton_evals += (w.newton_positions > 0) as usize;
        out.total.add(&w);
        out.per_stage[replay.starts.iter().rposition(|&s| s <= i).unwrap_or(0)].add(&w);
    }
    out
}

/// Prints the work per evaluation at Table 1 and in the replay, and the `WORK` line.
fn report_work(raw: &[f64], replay: &Replay, units: &[(String, f64)]) {
    let (replica, at_truth) = replica_cost(&TRUE_THETA, raw);
    if replica.to_bits() != library_cost(&TRUE_THETA, raw).to_bits() {
        println!("WARNING: the replica's cost differs from model::cost: src/model changed, update the replica");
    }
    let mix = replay_work(raw, replay);
    let evals = replay.thetas.len() as f64;
    println!(
        "work at Table 1: {} rows, {:.2} sweeps/row, {} by the per-row inverse, {} by Newton: {} flops + {} sqrt",
        at_truth.rows,
        at_truth.sweeps_per_row(),
        at_truth.positions,
        at_truth.newton_positions,
        flops(&at_truth),
        sqrts(&at_truth)
    );
    println!(
        "replay of one staged BSAS run: {evals} evaluations, replica mismatches {}, {} refused by Sensor::new, \
         {} not invertible, {} needed Newton",
        mix.mismatches, mix.invalid, mix.failed, mix.newton_evals
    );
    for (group, w) in STAGES.iter().zip(&mix.per_stage) {
        let name = group.name();
        println!(
            "  stage {name:13} sweeps/row {:.2}, rows swept past 3 {:.2} %, Newton {} iterations",
            w.sweeps_per_row(),
            100.0 * w.continued_share(),
            w.newton_iterations
        );
    }
    let avx2 = cfg!(target_arch = "x86_64") && avx2_detected();
    let mut fields = vec![
        ("cores".to_string(), num_cores() as f64),
        ("avx2".to_string(), avx2 as u8 as f64),
        ("flops_per_eval".to_string(), flops(&at_truth)),
        ("sqrt_per_eval".to_string(), sqrts(&at_truth)),
        ("sweeps_per_position".to_string(), at_truth.sweeps_per_row()),
        (
            "replay_flops_per_eval".to_string(),
            flops(&mix.total) / evals,
        ),
        (
            "replay_sqrt_per_eval".to_string(),
            sqrts(&mix.total) / evals,
        ),
        ("replay_newton_evals".to_string(), mix.newton_evals as f64),
        ("replay_evals".to_string(), evals),
        ("replica_mismatches".to_string(), mix.mismatches as f64),
        ("new_flops".to_string(), NEW_FLOPS),
        ("new_divs".to_string(), NEW_DIVS),
        ("theta_flops".to_string(), THETA_FLOPS),
    ];
    fields.extend(units.iter().map(|(id, n)| (format!("units:{id}"), *n)));
    let body: Vec<String> = fields
        .iter()
        .map(|(k, v)| format!("\"{k}\": {v}"))
        .collect();
    println!("WORK {{{}}}", body.join(", "));
}

#[cfg(target_arch = "x86_64")]
fn avx2_detected() -> bool {
    std::arch::is_x86_feature_detected!("avx2")
}

#[cfg(not(target_arch = "x86_64"))]
fn avx2_detected() -> bool {
    false
}

/// One benchmark of `units` units of work per iteration, its units recorded for the report.
fn timed<M: Measurement>(
    group: &mut BenchmarkGroup<'_, M>,
    units: &mut Vec<(String, f64)>,
    (group_name, id): (&str, &str),
    per_iteration: u64,
    mut body: impl FnMut(),
) {
    units.push((format!("{group_name}/{id}"), per_iteration as f64));
    group.throughput(Throughput::Elements(per_iteration));
    group.bench_function(id, |b| b.iter(&mut body));
}

/// The machine's peaks: the yardstick, measured in the same run as the cost.
fn bench_machine<M: Measurement>(c: &mut Criterion<M>, units: &mut Vec<(String, f64)>) {
    let mut g = c.benchmark_group("machine");
    timed(
        &mut g,
        units,
        ("machine", "scalar_mul_add"),
        12 * TRIPS,
        || {
            black_box(machine::peak_mul_add(black_box(TRIPS)));
        },
    );
    timed(
        &mut g,
        units,
        ("machine", "packed_mul_add"),
        24 * TRIPS,
        || {
            black_box(machine::peak_packed(black_box(TRIPS)));
        },
    );
    timed(&mut g, units, ("machine", "add_latency"), TRIPS, || {
        black_box(machine::dependent_add(black_box(TRIPS)));
    });
    timed(&mut g, units, ("machine", "scalar_sqrt"), 8 * TRIPS, || {
        black_box(machine::peak_sqrt(black_box(TRIPS)));
    });
    timed(&mut g, units, ("machine", "scalar_div"), 8 * TRIPS, || {
        black_box(machine::peak_div(black_box(TRIPS)));
    });
    #[cfg(target_arch = "x86_64")]
    if avx2_detected() {
        // SAFETY (both): AVX2 was just detected.
        timed(
            &mut g,
            units,
            ("machine", "avx2_mul_add"),
            48 * TRIPS,
            || {
                black_box(unsafe { machine::avx2::peak_mul_add(black_box(TRIPS)) });
            },
        );
        timed(&mut g, units, ("machine", "avx2_sqrt"), 32 * TRIPS, || {
            black_box(unsafe { machine::avx2::peak_sqrt(black_box(TRIPS)) });
        });
    }
    g.finish();
}

/// One evaluation of the cost: prepared sensor, fresh sensor, the sensor alone.
fn bench_cost<M: Measurement>(c: &mut Criterion<M>, units: &mut Vec<(String, f64)>, raw: &[f64]) {
    let sensor = Sensor::new(Params(TRUE_THETA)).expect("Table 1 is a valid sensor");
    let mut g = c.benchmark_group("cost");
    timed(&mut g, units, ("cost", "prepared"), 1, || {
        black_box(model::cost(black_box(&sensor), black_box(raw), G, Loss::L1));
    });
    timed(&mut g, units, ("cost", "new_plus_cost"), 1, || {
        black_box(library_cost(black_box(&TRUE_THETA), black_box(raw)));
    });
    timed(&mut g, units, ("cost", "new_only"), 1, || {
        black_box(Sensor::new(Params(*black_box(&TRUE_THETA))).is_ok());
    });
    g.finish();
}

/// `Sensor::new + cost` over the recorded parameter sets, all and stage by stage.
fn bench_replay<M: Measurement>(
    c: &mut Criterion<M>,
    units: &mut Vec<(String, f64)>,
    raw: &[f64],
    replay: &Replay,
) {
    let cost_all = |thetas: &[[f64; N_PARAMS]]| {
        let sum: f64 = thetas
            .iter()
            .map(|t| library_cost(black_box(t), raw).min(1e300))
            .sum();
        black_box(sum);
    };
    let mut g = c.benchmark_group("replay");
    g.sample_size(10);
    timed(
        &mut g,
        units,
        ("replay", "all"),
        replay.thetas.len() as u64,
        || cost_all(&replay.thetas),
    );
    for (k, group) in STAGES.iter().enumerate() {
        let chunk = replay.stage(k);
        timed(
            &mut g,
            units,
            ("replay", group.name()),
            chunk.len() as u64,
            || cost_all(chunk),
        );
    }
    g.finish();
}

/// The whole staged calibration, and BSAS's own overhead on a trivial 3-D objective.
fn bench_calibration<M: Measurement>(
    c: &mut Criterion<M>,
    units: &mut Vec<(String, f64)>,
    raw: &[f64],
) {
    let (bsas, preset) = (paper_bsas(), manufacturer_preset());
    let settings = staged_settings(&bsas, &preset, 1);
    let calibrate = || calib::calibrate(raw, &settings, &mut ()).expect("calibrates");
    let overhead = || {
        let space = SearchSpace::new(&[1.0, 2.0, 3.0]).expect("finite");
        let mut objective = FnObjective(|x: &[f64]| x.iter().map(|v| v * v).sum::<f64>());
        optim::minimize(&bsas, &space, &mut objective, &mut (), None, 3).expect("minimizes")
    };
    let (nfev, overhead_nfev) = (calibrate().nfev as u64, overhead().nfev as u64);
    let mut g = c.benchmark_group("calib");
    g.sample_size(10);
    timed(&mut g, units, ("calib", "staged_bsas"), nfev, || {
        black_box(calibrate().cost);
    });
    timed(
        &mut g,
        units,
        ("calib", "bsas_overhead"),
        overhead_nfev,
        || {
            black_box(overhead().fun);
        },
    );
    g.finish();
}

fn num_cores() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

/// Every benchmark with the measurement of `c`, then the work report.
fn run<M: Measurement>(mut c: Criterion<M>, raw: &[f64], replay: &Replay, clock: &str) {
    let mut units = Vec::new();
    bench_machine(&mut c, &mut units);
    bench_cost(&mut c, &mut units, raw);
    bench_replay(&mut c, &mut units, raw, replay);
    bench_calibration(&mut c, &mut units, raw);
    println!("clock: {clock}");
    report_work(raw, replay, &units);
    c.final_summary();
}

fn main() {
    let raw = fixtures::simulated_raw();
    let (thetas, starts) = record::record_staged(&raw, &manufacturer_preset(), 1);
    let replay = Replay { thetas, starts };
    let c = Criterion::default()
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(3));
    // The wall clock by default; BENCH_CLOCK=cpu the thread's CPU time (see `clock`).
    if std::env::var("BENCH_CLOCK").as_deref() == Ok("cpu") {
        let c = c.with_measurement(clock::CpuTime::new());
        run(c.configure_from_args(), &raw, &replay, "thread CPU time");
    } else {
        run(c.configure_from_args(), &raw, &replay, "wall");
    }
}
