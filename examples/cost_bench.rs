//! Native speed of the calibration cost (Eq. 12-13) against the machine's arithmetic limit.
//!
//! ```text
//! cargo run --release --example cost_bench              # full run, human-readable
//! cargo run --release --example cost_bench -- --quick   # a short run (CI)
//! cargo run --release --example cost_bench -- --json    # adds one `JSON {...}` line (bench.py)
//! cargo run --release --example cost_bench -- --profile calib 20   # one workload only, for
//!     valgrind --tool=callgrind (also: `cost`, `new`, `replay`)
//! ```
//!
//! What it measures, on the 24 positions of Sec. 3.3 simulated with the paper's Table 1 sensor
//! and 10 micro-g of noise:
//! - `cost only`: `model::cost` with a prepared `Sensor` (the 24 exact inverses and the L1 sum):
//!   one evaluation of Eq. (12)-(13), the row the performance issue's 2x target is about;
//! - `Sensor::new + cost`: what a fresh parameter set costs, validation and M^-1 included, at
//!   the true parameters (the optimizers pay less: `calib::Fit::cost_cached` skips the
//!   validation and reuses M^-1 where K and S did not move);
//! - `replay`: `Sensor::new + cost` on the 36 004 parameter sets that the paper's staged BSAS
//!   really evaluates (recorded from a run), so the mix of easy and hard inverses is the real
//!   one;
//! - the whole staged BSAS run (`calib::calibrate`, L1, rounds 1, no polish) per evaluation;
//! - the optimizer's own overhead per evaluation (BSAS on a trivial objective);
//! - the machine: peak scalar add+mul throughput, dependent-add latency, sqrt and div throughput.
//!
//! # Floating-point operations per evaluation, counted from the code
//!
//! Useful arithmetic only (a sum of three products is 3 mul + 2 add; loads, shuffles, compares,
//! `abs` and `is_finite` are not counted). `model::cost` takes the rows in groups of four
//! through `Sensor::norms_of_groups` (six groups at a time, then one) and the last n mod 4
//! rows through the per-row `Sensor::inverse`. The work per row does not depend on how many
//! groups go together; the replica below counts it group by group.
//!
//! `norms_of_groups`, per group of four rows:
//!
//! | step                                                      | mul | add/sub | sqrt |
//! |-----------------------------------------------------------|-----|---------|------|
//! | `linear = raw - kb` (4 lanes)                             |     |   12    |      |
//! | `a = m_inv * linear` (4 lanes)                            | 36  |   24    |      |
//! | per lane-sweep: `q = linear - k2 a a`                     |  6  |    3    |      |
//! | per lane-sweep: `next = m_inv q`                          |  9  |    6    |      |
//! | per lane-sweep: `change = sum (next - a)^2`               |  3  |    5    |      |
//! | per test, from the third sweep on, 4 lanes: `|a|^2`, `TOL^2 |a|^2`, `4 c`, `4 c c`, `tol p` | 28 | 8 | |
//! | per lane: `sqrt`, `norm - g`, its partial sum            |     |    2    |  1   |
//! | per lane of a group swept past the third sweep: `sqrt` again |  |      |  1   |
//! | per evaluation: the four partial sums added               |     |    3    |      |
//!
//! With K2 = 0 (every stage before K2 is searched, from a preset without K2) there is no
//! sweep: 72 + 4 (5 + 2) flops and 4 sqrt per group, 25 flops per row. Otherwise three
//! lane-sweeps and the test of all four lanes; if a lane has not stopped, more sweeps of all
//! four lanes (at most 8 in all), each followed by the test of all four, and the four square
//! roots of the |A|^2 kept where each lane stopped; a lane that does not stop goes to Newton. At Table 1 every lane stops after three
//! sweeps: 80 + 36 + 3 * 4 * 32 = 500 flops per group, 3003 flops and 24 sqrt per evaluation
//! of 24 positions.
//!
//! `Sensor::inverse`, per row, with `s` sweeps: `linear = n - kb` 3, `a = m_inv linear` 15;
//! per sweep `a .* a`, `k2 .* _`, `linear - _` 9, `m_inv _` 15, `next - a` 3, `|next-a|^2` and
//! `|a|^2` 10, `TOL^2 |a|^2` and `4 c` 2 = 39 (+ 2 where the ratio test passes); `|a| - g` and
//! the sum 7, 1 sqrt: 25 + 39 s flops (25 with K2 = 0). Newton (after 8 sweeps): about 85
//! flops per iteration.
//!
//! The example counts the work of every evaluation with a replica of this code (compared bit
//! for bit with `model::cost`: a mismatch is printed as a WARNING and means src/model changed,
//! so the replica and this count must follow it).
//!
//! `Sensor::new` (src/model/sensor.rs, src/model/params.rs): `validate` (15 finiteness checks,
//! 3 zero tests, the 3x3 determinant of Ta: 9 mul + 5 add), `diag(K) Ta` (9 mul), M^-1 by
//! cofactors (18 mul + 9 sub), the determinant (3 mul + 2 add), one division and 9 mul, the
//! condition test on squared Frobenius norms (19 mul + 16 add) and `kb` (3 mul): 70 mul, 32 add,
//! 1 div. `Fit::theta` adds one mul + add per basis entry (15 for the staged basis), not counted
//! in the `Sensor::new + cost` row, counted in the replay row. (The staged calibration itself
//! builds its sensors through `Sensor::prepare_cached`, which skips validation, and the inverse
//! in the stages that move neither K nor S; the replay row does not.)
//!
//! The arithmetic limit printed is what the counted operations cost if the FP units were kept
//! busy every cycle, at the rates of the code that runs them: the cost's flops and square roots
//! at the AVX2 peak (`vmulpd`/`vaddpd` and `vsqrtpd` chains of four lanes) where the processor
//! has AVX2, since `model::cost` then runs its AVX2 build; `Sensor::new`'s and `Fit::theta`'s
//! scalar code at the scalar peak (`mulsd`/`addsd`, `divsd` chains). No FMA: Rust never fuses
//! a multiply and an add on its own. The scalar and packed-SSE2 limits are printed as context.

use beetlecal::calib::{self, CostObjective, Fit, Gauge, Group, Procedure, Settings};
use beetlecal::model::{self, Loss, Params, Sensor, SimulationSettings, N_PARAMS};
use beetlecal::optim::{self, Bsas, BsasSettings, FnObjective, Objective, SearchSpace};
use nalgebra::{Matrix3, Vector3};
use std::cell::Cell;
use std::hint::black_box;
use std::time::Instant;

/// Table 1 of the paper (the simulation's true sensor), in Table 1 order.
const TRUE_THETA: [f64; N_PARAMS] = beetlecal::model::PAPER_TABLE_1;

const G: f64 = 9.80665;

/// The "manufacturer's table" that the field calibration starts from (Sec. 4.1 presets the
/// parameters with the turntable calibration): Table 1 with the scale factors off by 5e-4 of
/// themselves, the biases by 5e-3 m/s^2, the misalignment halved and no K2. benchmarks/bench.py
/// uses the same preset (`manufacturer_preset`).
fn manufacturer_preset() -> [f64; N_PARAMS] {
    let mut p = TRUE_THETA;
    let signs = [1.0, -1.0, 1.0];
    for j in 0..3 {
        p[j] *= 1.0 + 5e-4 * signs[j];
        p[3 + j] += 5e-3 * signs[j];
        p[12 + j] = 0.0;
    }
    for s in &mut p[6..12] {
        *s *= 0.5;
    }
    p
}

// ---------------------------------------------------------------------------------------------
// The machine's arithmetic rates.

/// Workloads timed round-robin: each round runs every workload once, and each keeps its best
/// time, so a change of load on the machine (another process, a throttled virtual CPU) hits
/// the machine's peak and the code measured against it alike.
struct Timer<'a> {
    entries: Vec<Entry<'a>>,
}

struct Entry<'a> {
    /// Units of work per run (flops, evaluations, ...): the result is ns per unit.
    units: f64,
    body: Box<dyn FnMut() + 'a>,
    best_ns: f64,
}

impl<'a> Timer<'a> {
    fn new() -> Self {
        Timer {
            entries: Vec::new(),
        }
    }

    /// Registers a workload; returns its index.
    fn add(&mut self, units: f64, body: impl FnMut() + 'a) -> usize {
        self.entries.push(Entry {
            units,
            body: Box::new(body),
            best_ns: f64::INFINITY,
        });
        self.entries.len() - 1
    }

    fn run(&mut self, rounds: usize) {
        for _ in 0..rounds {
            for entry in &mut self.entries {
                let start = Instant::now();
                (entry.body)();
                let ns = start.elapsed().as_nanos() as f64;
                entry.best_ns = entry.best_ns.min(ns);
            }
        }
    }

    /// Best ns per unit of workload `i`.
    fn ns(&self, i: usize) -> f64 {
        self.entries[i].best_ns / self.entries[i].units
    }
}

/// 6 independent `mulsd` chains and 6 independent `addsd` chains: 12 flops per loop trip, enough
/// chains to cover a 3-4 cycle latency on 2 multiply and 2 add pipes.
#[cfg(target_arch = "x86_64")]
fn peak_mul_add(iters: u64) -> f64 {
    use std::arch::asm;
    let (m, c) = (black_box(1.0 - 1e-12), black_box(1e-9));
    let (mut m0, mut m1, mut m2, mut m3, mut m4, mut m5) = (1.0f64, 1.1, 1.2, 1.3, 1.4, 1.5);
    let (mut a0, mut a1, mut a2, mut a3, mut a4, mut a5) = (1.0f64, 1.1, 1.2, 1.3, 1.4, 1.5);
    // SAFETY: register-only arithmetic, no memory or stack access.
    unsafe {
        asm!(
            "2:",
            "mulsd {m0}, {m}",
            "addsd {a0}, {c}",
            "mulsd {m1}, {m}",
            "addsd {a1}, {c}",
            "mulsd {m2}, {m}",
            "addsd {a2}, {c}",
            "mulsd {m3}, {m}",
            "addsd {a3}, {c}",
            "mulsd {m4}, {m}",
            "addsd {a4}, {c}",
            "mulsd {m5}, {m}",
            "addsd {a5}, {c}",
            "dec {n}",
            "jnz 2b",
            n = inout(reg) iters => _,
            m = in(xmm_reg) m,
            c = in(xmm_reg) c,
            m0 = inout(xmm_reg) m0, m1 = inout(xmm_reg) m1, m2 = inout(xmm_reg) m2,
            m3 = inout(xmm_reg) m3, m4 = inout(xmm_reg) m4, m5 = inout(xmm_reg) m5,
            a0 = inout(xmm_reg) a0, a1 = inout(xmm_reg) a1, a2 = inout(xmm_reg) a2,
            a3 = inout(xmm_reg) a3, a4 = inout(xmm_reg) a4, a5 = inout(xmm_reg) a5,
            options(nomem, nostack),
        );
    }
    m0 + m1 + m2 + m3 + m4 + m5 + a0 + a1 + a2 + a3 + a4 + a5
}

/// The same with packed SSE2 `mulpd`/`addpd` (2 flops each): what the compiler gets where it
/// pairs the x and y components of nalgebra's 3-vectors (it does, in places).
#[cfg(target_arch = "x86_64")]
fn peak_packed(iters: u64) -> f64 {
    use std::arch::asm;
    let (mut m0, mut m1, mut m2, mut m3, mut m4, mut m5) = (1.0f64, 1.1, 1.2, 1.3, 1.4, 1.5);
    let (mut a0, mut a1, mut a2, mut a3, mut a4, mut a5) = (1.0f64, 1.1, 1.2, 1.3, 1.4, 1.5);
    let (m, c) = (black_box(1.0 - 1e-12), black_box(1e-9));
    // SAFETY: register-only arithmetic, no memory or stack access.
    unsafe {
        asm!(
            "unpcklpd {m}, {m}",
            "unpcklpd {c}, {c}",
            "2:",
            "mulpd {m0}, {m}",
            "addpd {a0}, {c}",
            "mulpd {m1}, {m}",
            "addpd {a1}, {c}",
            "mulpd {m2}, {m}",
            "addpd {a2}, {c}",
            "mulpd {m3}, {m}",
            "addpd {a3}, {c}",
            "mulpd {m4}, {m}",
            "addpd {a4}, {c}",
            "mulpd {m5}, {m}",
            "addpd {a5}, {c}",
            "dec {n}",
            "jnz 2b",
            n = inout(reg) iters => _,
            m = inout(xmm_reg) m => _,
            c = inout(xmm_reg) c => _,
            m0 = inout(xmm_reg) m0, m1 = inout(xmm_reg) m1, m2 = inout(xmm_reg) m2,
            m3 = inout(xmm_reg) m3, m4 = inout(xmm_reg) m4, m5 = inout(xmm_reg) m5,
            a0 = inout(xmm_reg) a0, a1 = inout(xmm_reg) a1, a2 = inout(xmm_reg) a2,
            a3 = inout(xmm_reg) a3, a4 = inout(xmm_reg) a4, a5 = inout(xmm_reg) a5,
            options(nomem, nostack),
        );
    }
    m0 + m1 + m2 + m3 + m4 + m5 + a0 + a1 + a2 + a3 + a4 + a5
}

/// The AVX2 peaks, what `model::cost` runs on such a processor: 6 `vmulpd` and 6 `vaddpd`
/// chains of 4 lanes (48 flops per trip), and 8 `vsqrtpd` chains (32 square roots per trip).
/// Intrinsics rather than asm: the compiler cannot merge the chains (no reassociation of
/// floating point) and keeps them in registers.
#[cfg(target_arch = "x86_64")]
mod avx2 {
    use std::arch::x86_64::*;
    use std::hint::black_box;

    fn lanes_sum(v: &[__m256d]) -> f64 {
        let mut out = [0.0; 4];
        let mut total = 0.0;
        for x in v {
            // SAFETY: `out` holds four f64.
            unsafe { _mm256_storeu_pd(out.as_mut_ptr(), *x) };
            total += out.iter().sum::<f64>();
        }
        total
    }

    /// # Safety
    /// The processor must support AVX2.
    #[target_feature(enable = "avx2")]
    pub unsafe fn peak_mul_add(iters: u64) -> f64 {
        let m = _mm256_set1_pd(black_box(1.0 - 1e-12));
        let c = _mm256_set1_pd(black_box(1e-9));
        let mut x = [_mm256_set1_pd(1.0); 6];
        let mut y = [_mm256_set1_pd(1.0); 6];
        for _ in 0..iters {
            for k in 0..6 {
                x[k] = _mm256_mul_pd(x[k], m);
                y[k] = _mm256_add_pd(y[k], c);
            }
        }
        lanes_sum(&x) + lanes_sum(&y)
    }

    /// # Safety
    /// The processor must support AVX2.
    #[target_feature(enable = "avx2")]
    pub unsafe fn peak_sqrt(iters: u64) -> f64 {
        let mut x: [__m256d; 8] = std::array::from_fn(|k| _mm256_set1_pd(2.0 + k as f64));
        for _ in 0..iters {
            for v in &mut x {
                *v = _mm256_sqrt_pd(*v);
            }
        }
        lanes_sum(&x)
    }
}

/// One dependent `addsd` chain: the add latency.
#[cfg(target_arch = "x86_64")]
fn dependent_add(iters: u64) -> f64 {
    use std::arch::asm;
    let c = black_box(1e-9);
    let mut a = 1.0f64;
    // SAFETY: register-only arithmetic.
    unsafe {
        asm!(
            "2:",
            "addsd {a}, {c}",
            "dec {n}",
            "jnz 2b",
            n = inout(reg) iters => _,
            c = in(xmm_reg) c,
            a = inout(xmm_reg) a,
            options(nomem, nostack),
        );
    }
    a
}

/// 8 independent `sqrtsd` chains (8 square roots per trip).
#[cfg(target_arch = "x86_64")]
fn peak_sqrt(iters: u64) -> f64 {
    use std::arch::asm;
    let (mut x0, mut x1, mut x2, mut x3) = (2.0f64, 3.0, 4.0, 5.0);
    let (mut x4, mut x5, mut x6, mut x7) = (6.0f64, 7.0, 8.0, 9.0);
    // SAFETY: register-only arithmetic.
    unsafe {
        asm!(
            "2:",
            "sqrtsd {x0}, {x0}",
            "sqrtsd {x1}, {x1}",
            "sqrtsd {x2}, {x2}",
            "sqrtsd {x3}, {x3}",
            "sqrtsd {x4}, {x4}",
            "sqrtsd {x5}, {x5}",
            "sqrtsd {x6}, {x6}",
            "sqrtsd {x7}, {x7}",
            "dec {n}",
            "jnz 2b",
            n = inout(reg) iters => _,
            x0 = inout(xmm_reg) x0, x1 = inout(xmm_reg) x1, x2 = inout(xmm_reg) x2,
            x3 = inout(xmm_reg) x3, x4 = inout(xmm_reg) x4, x5 = inout(xmm_reg) x5,
            x6 = inout(xmm_reg) x6, x7 = inout(xmm_reg) x7,
            options(nomem, nostack),
        );
    }
    x0 + x1 + x2 + x3 + x4 + x5 + x6 + x7
}

/// 8 independent `divsd` chains (8 divisions per trip).
#[cfg(target_arch = "x86_64")]
fn peak_div(iters: u64) -> f64 {
    use std::arch::asm;
    let d = black_box(1.0 + 1e-12);
    let (mut x0, mut x1, mut x2, mut x3) = (2.0f64, 3.0, 4.0, 5.0);
    let (mut x4, mut x5, mut x6, mut x7) = (6.0f64, 7.0, 8.0, 9.0);
    // SAFETY: register-only arithmetic.
    unsafe {
        asm!(
            "2:",
            "divsd {x0}, {d}",
            "divsd {x1}, {d}",
            "divsd {x2}, {d}",
            "divsd {x3}, {d}",
            "divsd {x4}, {d}",
            "divsd {x5}, {d}",
            "divsd {x6}, {d}",
            "divsd {x7}, {d}",
            "dec {n}",
            "jnz 2b",
            n = inout(reg) iters => _,
            d = in(xmm_reg) d,
            x0 = inout(xmm_reg) x0, x1 = inout(xmm_reg) x1, x2 = inout(xmm_reg) x2,
            x3 = inout(xmm_reg) x3, x4 = inout(xmm_reg) x4, x5 = inout(xmm_reg) x5,
            x6 = inout(xmm_reg) x6, x7 = inout(xmm_reg) x7,
            options(nomem, nostack),
        );
    }
    x0 + x1 + x2 + x3 + x4 + x5 + x6 + x7
}

// Portable stand-ins (the compiler may vectorise them: they are an upper bound of the time).
#[cfg(not(target_arch = "x86_64"))]
fn peak_mul_add(iters: u64) -> f64 {
    let (m, c) = (black_box(1.0 - 1e-12), black_box(1e-9));
    let mut x = [1.0f64, 1.1, 1.2, 1.3, 1.4, 1.5];
    let mut y = x;
    for _ in 0..iters {
        for k in 0..6 {
            x[k] *= m;
            y[k] += c;
        }
        x = black_box(x);
    }
    x.iter().chain(&y).sum()
}
#[cfg(not(target_arch = "x86_64"))]
fn peak_packed(iters: u64) -> f64 {
    peak_mul_add(iters)
}
#[cfg(not(target_arch = "x86_64"))]
fn dependent_add(iters: u64) -> f64 {
    let c = black_box(1e-9);
    let mut a = 1.0;
    for _ in 0..iters {
        a = black_box(a + c);
    }
    a
}
#[cfg(not(target_arch = "x86_64"))]
fn peak_sqrt(iters: u64) -> f64 {
    let mut x = [2.0f64, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0];
    for _ in 0..iters {
        x.iter_mut().for_each(|v| *v = v.sqrt());
        x = black_box(x);
    }
    x.iter().sum()
}
#[cfg(not(target_arch = "x86_64"))]
fn peak_div(iters: u64) -> f64 {
    let d = black_box(1.0 + 1e-12);
    let mut x = [2.0f64, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0];
    for _ in 0..iters {
        x.iter_mut().for_each(|v| *v /= d);
        x = black_box(x);
    }
    x.iter().sum()
}

// ---------------------------------------------------------------------------------------------
// A replica of Sensor::inverse that counts its work (same operations in the same order, so the
// same bits; checked against model::cost).

/// What one evaluation did.
#[derive(Debug, Clone, Copy, Default)]
struct Work {
    /// Rows (positions) evaluated.
    rows: usize,
    /// Rows that went through the per-row `Sensor::inverse`, and its sweeps.
    positions: usize,
    sweeps: usize,
    newton_iterations: usize,
    /// Sweeps whose ratio test 4 c_k <= c_(k-1) passed (two more flops for the error test).
    ratio_tests: usize,
    /// Groups of four rows through `norms_of_groups`, their lane-sweeps, their tests from the
    /// third sweep on (in lanes, all four at once), the lanes swept past the third sweep, and
    /// the lanes' square roots.
    groups: usize,
    lane_sweeps: usize,
    group_tests: usize,
    continued_lanes: usize,
    lane_sqrts: usize,
    /// Lanes of a linear sensor: |a|^2 and no test.
    linear_norms: usize,
    /// Positions where the fixed point did not converge in 8 sweeps (Newton was used).
    newton_positions: usize,
    /// Sensor::new refused the parameters (cost +inf without any inverse).
    invalid: bool,
    /// A position could not be inverted (cost +inf).
    failed: bool,
}

impl Work {
    /// Fixed-point sweeps per row, in lanes and per row.
    fn sweeps_per_row(&self) -> f64 {
        (self.lane_sweeps + self.sweeps) as f64 / self.rows.max(1) as f64
    }

    /// Share of the rows swept more than three times in lanes.
    fn continued_share(&self) -> f64 {
        self.continued_lanes as f64 / self.rows.max(1) as f64
    }

    fn add(&mut self, other: &Work) {
        self.rows += other.rows;
        self.positions += other.positions;
        self.sweeps += other.sweeps;
        self.ratio_tests += other.ratio_tests;
        self.groups += other.groups;
        self.lane_sweeps += other.lane_sweeps;
        self.group_tests += other.group_tests;
        self.linear_norms += other.linear_norms;
        self.continued_lanes += other.continued_lanes;
        self.lane_sqrts += other.lane_sqrts;
        self.newton_iterations += other.newton_iterations;
        self.newton_positions += other.newton_positions;
    }
}

/// The first sweep after which `Sensor::inverse` tests for convergence (its `FIRST_TEST`).
const FIRST_TEST: usize = 3;
/// Sweeps before Newton (its `FIXED_POINT_SWEEPS`).
const SWEEPS: usize = 8;
/// The relative tolerance of the inverse (its `INVERSE_TOLERANCE`).
const TOL: f64 = 1e-14;

struct Replica {
    kb: Vector3<f64>,
    k2: Vector3<f64>,
    m: Matrix3<f64>,
    m_inv: Matrix3<f64>,
    linear: bool,
}

/// The inverse's stopping test: predicted error c q / (1 - q) below TOL |A|, q^2 = c / p <= 1/4.
fn stops(change: f64, previous: f64, squared: f64, work: &mut Work) -> bool {
    if change != 0.0 && 4.0 * change <= previous {
        work.ratio_tests += 1;
    }
    change == 0.0
        || (4.0 * change <= previous && 4.0 * change * change <= TOL * TOL * squared * previous)
}

impl Replica {
    /// The library's own M and M^-1 (and its refusals: no work is counted for a point
    /// Sensor::new refuses); only the inverse is replicated.
    fn new(theta: &[f64; N_PARAMS]) -> Option<Self> {
        let sensor = Sensor::new(Params(*theta)).ok()?;
        let (&m, &m_inv) = sensor.matrices();
        let params = sensor.params();
        let k2 = Vector3::from(params.nonlinear());
        Some(Replica {
            kb: Vector3::from(params.scale()).component_mul(&Vector3::from(params.bias())),
            k2,
            m,
            m_inv,
            linear: k2 == Vector3::zeros(),
        })
    }

    fn forward(&self, a: &Vector3<f64>) -> Vector3<f64> {
        self.m * a + self.kb + self.k2.component_mul(&a.component_mul(a))
    }

    fn inverse(&self, n: &Vector3<f64>, work: &mut Work) -> Option<Vector3<f64>> {
        let linear = n - self.kb;
        let mut a = self.m_inv * linear;
        if self.linear && a.norm_squared().is_finite() {
            return Some(a);
        }
        let mut previous = 0.0;
        for sweep in 1..=SWEEPS {
            if self.linear {
                break;
            }
            work.sweeps += 1;
            let next = self.m_inv * (linear - self.k2.component_mul(&a.component_mul(&a)));
            let change = (next - a).norm_squared();
            let fixed = change == 0.0 && next == a;
            a = next;
            if fixed || (sweep >= FIRST_TEST && stops(change, previous, a.norm_squared(), work)) {
                return Some(a);
            }
            if !change.is_finite() {
                return self.newton(n, self.m_inv * linear, work);
            }
            previous = change;
        }
        // After slow sweeps Newton goes on from the last; after an overflow from the start.
        let start = if self.linear { self.m_inv * linear } else { a };
        self.newton(n, start, work)
    }

    fn newton(
        &self,
        n: &Vector3<f64>,
        mut a: Vector3<f64>,
        work: &mut Work,
    ) -> Option<Vector3<f64>> {
        work.newton_positions += 1;
        for _ in 0..20 {
            work.newton_iterations += 1;
            let f = self.forward(&a) - n;
            let jac = self.m + Matrix3::from_diagonal(&(2.0 * self.k2.component_mul(&a)));
            let delta = jac.lu().solve(&f)?;
            a -= delta;
            if !a.iter().all(|v| v.is_finite()) {
                return None;
            }
            if delta.norm() <= TOL * a.norm() || delta.norm() == 0.0 {
                return Some(a);
            }
        }
        None
    }

    /// `Sensor::norms_of_groups` for one group of four rows, lane by lane with the same
    /// arithmetic: the first guesses and their four square roots, or three sweeps of all four
    /// lanes, the test of all four, and more sweeps of all four while one lane is open, each
    /// lane's |A| taken where it stops; NaN where the model cannot be inverted.
    fn norms_of_four(&self, raw: &[f64], work: &mut Work) -> [f64; 4] {
        work.groups += 1;
        let row = |l: usize| Vector3::new(raw[3 * l], raw[3 * l + 1], raw[3 * l + 2]);
        let linear: [Vector3<f64>; 4] = std::array::from_fn(|l| row(l) - self.kb);
        let mut a: [Vector3<f64>; 4] = std::array::from_fn(|l| self.m_inv * linear[l]);
        let mut norms = [f64::NAN; 4];
        let newton_norm = |l: usize, start: Vector3<f64>, work: &mut Work| {
            self.newton(&row(l), start, work)
                .map_or(f64::NAN, |a| a.norm())
        };
        // Every lane's square root is taken once, where the lanes stop or are tested.
        work.lane_sqrts += 4;
        if self.linear {
            for l in 0..4 {
                work.linear_norms += 1;
                let squared = a[l].norm_squared();
                norms[l] = if squared.is_finite() {
                    squared.sqrt()
                } else {
                    newton_norm(l, a[l], work)
                };
            }
            return norms;
        }
        let mut change = [0.0; 4];
        let mut broke = [false; 4];
        let mut open = [true; 4];
        for sweep in 1..=SWEEPS {
            if sweep == FIRST_TEST + 1 {
                work.continued_lanes += open.iter().filter(|&&o| o).count();
            }
            let previous = change;
            for l in 0..4 {
                work.lane_sweeps += 1;
                let next =
                    self.m_inv * (linear[l] - self.k2.component_mul(&a[l].component_mul(&a[l])));
                change[l] = (next - a[l]).norm_squared();
                a[l] = next;
                broke[l] |= !change[l].is_finite();
            }
            if sweep >= FIRST_TEST {
                // In lanes, without branches: the whole test for all four.
                work.group_tests += 1;
                for l in 0..4 {
                    if !open[l] {
                        continue;
                    }
                    if broke[l] {
                        open[l] = false;
                        norms[l] = newton_norm(l, self.m_inv * linear[l], work);
                    } else if stops(
                        change[l],
                        previous[l],
                        a[l].norm_squared(),
                        &mut Work::default(),
                    ) {
                        open[l] = false;
                        norms[l] = a[l].norm();
                    }
                }
                if open == [false; 4] {
                    // A group swept past the third sweep takes its four square roots again.
                    if sweep > FIRST_TEST {
                        work.lane_sqrts += 4;
                    }
                    return norms;
                }
            }
        }
        work.lane_sqrts += 4;
        for l in (0..4).filter(|&l| open[l]) {
            norms[l] = newton_norm(l, a[l], work);
        }
        norms
    }

    /// `model::cost`: rows four at a time, their terms in four partial sums, the last n mod 4
    /// through the per-row inverse and summed in turn (`model::total_cost`'s order).
    fn cost(&self, raw: &[f64], work: &mut Work) -> f64 {
        let n = raw.len() / 3;
        work.rows += n;
        let mut sums = [0.0; 4];
        for start in (0..n - n % 4).step_by(4) {
            let norms = self.norms_of_four(&raw[3 * start..3 * start + 12], work);
            for (sum, norm) in sums.iter_mut().zip(norms) {
                if norm.is_nan() {
                    work.failed = true;
                    return f64::INFINITY;
                }
                *sum += (norm - G).abs();
            }
        }
        let mut tail = 0.0;
        for i in n - n % 4..n {
            work.positions += 1;
            let r = &raw[3 * i..3 * i + 3];
            match self.inverse(&Vector3::new(r[0], r[1], r[2]), work) {
                Some(a) => tail += (a.norm() - G).abs(),
                None => {
                    work.failed = true;
                    return f64::INFINITY;
                }
            }
        }
        (sums[0] + sums[2]) + (sums[1] + sums[3]) + tail
    }
}

/// The replica's L1 cost at theta and what it did.
fn replica_cost(theta: &[f64; N_PARAMS], raw: &[f64]) -> (f64, Work) {
    let mut work = Work::default();
    match Replica::new(theta) {
        Some(r) => (r.cost(raw, &mut work), work),
        None => {
            work.invalid = true;
            (f64::INFINITY, work)
        }
    }
}

/// The library's L1 cost at theta, as `calib::Fit::cost` computes it.
fn library_cost(theta: &[f64; N_PARAMS], raw: &[f64]) -> f64 {
    Sensor::new(Params(*theta)).map_or(f64::INFINITY, |s| model::cost(&s, raw, G, Loss::L1))
}

/// Flops of one evaluation counted from the code (see the module docs).
fn flops(work: &Work) -> f64 {
    // Rows through the per-row inverse, and groups through norms_of_groups (module docs).
    let inverse = 25.0 * work.positions as f64
        + 39.0 * work.sweeps as f64
        + 2.0 * work.ratio_tests as f64
        + 80.0 * work.groups as f64
        + 32.0 * work.lane_sweeps as f64
        + 36.0 * work.group_tests as f64
        + 5.0 * work.linear_norms as f64
        + if work.groups > 0 { 3.0 } else { 0.0 };
    // A Newton iteration: forward (21), - n (3), the Jacobian (3 mul + 9 add), a 3x3 LU with
    // partial pivoting and its solve (~ 14 mul/add + 3 div + 15), a -= delta (3), three norms
    // (15) and a mul: about 85; the 8 failed sweeps before it are already in `sweeps`.
    inverse + 85.0 * work.newton_iterations as f64
}

fn sqrts(work: &Work) -> f64 {
    (work.positions + work.lane_sqrts + 3 * work.newton_iterations) as f64
}

// ---------------------------------------------------------------------------------------------
// Recording the parameter sets that the staged BSAS evaluates.

struct Recording<'a, 'b> {
    inner: CostObjective<'a>,
    thetas: &'b mut Vec<[f64; N_PARAMS]>,
}

impl Objective for Recording<'_, '_> {
    fn evaluate(
        &mut self,
        points: &[f64],
        dim: usize,
        values: &mut [f64],
    ) -> beetlecal::Result<()> {
        let mut z = self.inner.z.clone();
        for p in points.chunks_exact(dim) {
            for (&c, &x) in self.inner.active.iter().zip(p) {
                z[c] = x;
            }
            self.thetas.push(self.inner.fit.theta(&z));
        }
        self.inner.evaluate(points, dim, values)
    }
}

/// The seed of optimizer run `index` of a calibration seeded by `seed`: a copy of the private
/// `stage_seed` of src/calib/mod.rs (SplitMix64's finaliser), so that the recorded run is the
/// very run that `calib::calibrate` does (checked: the recorded final cost equals its cost).
fn stage_seed(seed: u64, index: u64) -> u64 {
    let mut x = seed.wrapping_add(index.wrapping_mul(0x9E37_79B9_7F4A_7C15));
    x = (x ^ (x >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    x = (x ^ (x >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    x ^ (x >> 31)
}

/// The paper's staged procedure (rounds 1, L1, Table 2 BSAS, preset gauge), as
/// `calib::calibrate` runs it, recording every parameter set evaluated.
/// The parameter sets one staged run evaluates, in order, and where each stage's begin.
fn record_staged(
    raw: &[f64],
    preset: &[f64; N_PARAMS],
    seed: u64,
) -> (Vec<[f64; N_PARAMS]>, Vec<usize>) {
    let basis = calib::Basis::new(Gauge::Preset, &[false; N_PARAMS]);
    let fit = Fit {
        raw,
        g: G,
        theta0: *preset,
        basis: &basis,
        cancel: beetlecal::error::never_cancelled(),
    };
    let bsas = paper_bsas();
    let mut z = vec![0.0; basis.len()];
    let mut thetas = Vec::new();
    let mut starts = Vec::new();
    for (stage, group) in Group::STAGES.iter().enumerate() {
        starts.push(thetas.len());
        let active = basis.group_columns(*group);
        let x0: Vec<f64> = active.iter().map(|&c| z[c]).collect();
        let space = SearchSpace::new(&x0).expect("finite start");
        let mut objective = Recording {
            inner: CostObjective {
                fit: fit.clone(),
                loss: Loss::L1,
                active: active.clone(),
                z: z.clone(),
                cache: Default::default(),
                cancel: beetlecal::error::never_cancelled(),
            },
            thetas: &mut thetas,
        };
        let found = optim::minimize(
            &bsas,
            &space,
            &mut objective,
            &mut (),
            None,
            stage_seed(seed, stage as u64),
        )
        .expect("the staged search runs");
        for (&c, &x) in active.iter().zip(&found.x) {
            z[c] = x;
        }
    }
    let ours = library_cost(&fit.theta(&z), raw);
    let settings = staged_settings(&bsas, preset, seed);
    let theirs = calib::calibrate(raw, &settings, &mut ()).map_or(f64::NAN, |c| c.cost);
    if ours.to_bits() != theirs.to_bits() {
        println!(
            "WARNING: the recorded run ends at cost {ours:e}, calib::calibrate at {theirs:e}: \
             src/calib changed, update record_staged"
        );
    }
    (thetas, starts)
}

fn paper_bsas() -> Bsas {
    Bsas::new(BsasSettings::default()).expect("Table 2 settings are valid")
}

fn staged_settings<'a>(bsas: &'a Bsas, preset: &[f64; N_PARAMS], seed: u64) -> Settings<'a> {
    Settings {
        g: G,
        preset: Some(Params(*preset)),
        loss: Loss::L1,
        procedure: Procedure::Staged,
        gauge: Gauge::Preset,
        fixed: [false; N_PARAMS],
        optimizer: bsas,
        rounds: Some(1),
        polish: false,
        robust: None,
        seed,
    }
}

// ---------------------------------------------------------------------------------------------

struct Options {
    quick: bool,
    json: bool,
    profile: Option<(String, usize)>,
}

fn parse_options() -> Options {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let mut options = Options {
        quick: false,
        json: false,
        profile: None,
    };
    let mut i = 0;
    while i < args.len() {
        match args[i].as_str() {
            "--quick" => options.quick = true,
            "--json" => options.json = true,
            "--profile" => {
                let what = args.get(i + 1).cloned().unwrap_or_else(|| "calib".into());
                let count = args.get(i + 2).and_then(|c| c.parse().ok()).unwrap_or(10);
                options.profile = Some((what, count));
                i += 2;
            }
            "-h" | "--help" => {
                println!("cost_bench [--quick] [--json] [--profile calib|cost|new|replay COUNT]");
                std::process::exit(0);
            }
            other => {
                eprintln!("cost_bench: unknown argument {other:?} (see --help)");
                std::process::exit(2);
            }
        }
        i += 1;
    }
    options
}

fn simulated_raw() -> Vec<f64> {
    let sensor = Sensor::new(Params(TRUE_THETA)).expect("Table 1 is a valid sensor");
    let directions = model::positions(45.0).expect("45 degrees gives 24 positions");
    let settings = SimulationSettings {
        g: G,
        noise: 10e-6,
        samples: 1,
        seed: 7,
    };
    model::simulate_static(&sensor, &directions, &settings).expect("valid simulation")
}

/// Runs one workload `count` times and nothing else, for a profiler.
fn profile(what: &str, count: usize, raw: &[f64]) {
    let preset = manufacturer_preset();
    let bsas = paper_bsas();
    let mut sink = 0.0;
    match what {
        "calib" => {
            for k in 0..count {
                let settings = staged_settings(&bsas, &preset, k as u64);
                let found = calib::calibrate(raw, &settings, &mut ()).expect("calibrates");
                sink += found.cost;
            }
        }
        "cost" => {
            let sensor = Sensor::new(Params(TRUE_THETA)).expect("valid");
            for _ in 0..count * 36_004 {
                sink += model::cost(black_box(&sensor), black_box(raw), G, Loss::L1);
            }
        }
        "new" => {
            for _ in 0..count * 36_004 {
                sink += library_cost(black_box(&TRUE_THETA), black_box(raw));
            }
        }
        "replay" => {
            let (thetas, _) = record_staged(raw, &preset, 1);
            for _ in 0..count {
                for theta in &thetas {
                    sink += library_cost(black_box(theta), raw).min(1e300);
                }
            }
        }
        other => {
            eprintln!("cost_bench: unknown profile workload {other:?}");
            std::process::exit(2);
        }
    }
    println!("profile {what} x{count} done ({sink:e})");
}

fn main() {
    let options = parse_options();
    let raw = simulated_raw();
    if let Some((what, count)) = &options.profile {
        profile(what, *count, &raw);
        return;
    }
    let quick = options.quick;
    let rounds = if quick { 3 } else { 15 };
    // About 2-20 ms per workload and round.
    let chains: u64 = if quick { 500_000 } else { 2_000_000 };
    let evals: u64 = if quick { 5_000 } else { 20_000 };

    // The work per evaluation at the true sensor, and the check that the replica is the code.
    let (replica, work_true) = replica_cost(&TRUE_THETA, &raw);
    let library = library_cost(&TRUE_THETA, &raw);
    if replica.to_bits() != library.to_bits() {
        println!(
            "WARNING: the replica's cost {replica:e} differs from model::cost {library:e}: \
             src/model changed, update the replica and the flop count"
        );
    }
    let flops_true = flops(&work_true);
    let sqrt_true = sqrts(&work_true);
    // Sensor::new: 70 mul + 32 add + 1 div; Fit::theta: 15 mul + 15 add (module docs).
    let (new_flops, new_divs, theta_flops) = (102.0, 1.0, 30.0);

    // The real mix: the parameter sets of one staged run.
    let preset = manufacturer_preset();
    let (thetas, starts) = record_staged(&raw, &preset, 1);
    let stages: Vec<&[[f64; N_PARAMS]]> = (0..starts.len())
        .map(|k| &thetas[starts[k]..starts.get(k + 1).copied().unwrap_or(thetas.len())])
        .collect();
    let mut total = Work::default();
    let (mut invalid, mut failed, mut mismatches) = (0usize, 0usize, 0usize);
    let mut newton_evals = 0usize;
    let mut per_stage = [Work::default(); 4];
    for (i, theta) in thetas.iter().enumerate() {
        let (c, w) = replica_cost(theta, &raw);
        if c.to_bits() != library_cost(theta, &raw).to_bits() {
            mismatches += 1;
        }
        invalid += w.invalid as usize;
        failed += w.failed as usize;
        newton_evals += (w.newton_positions > 0) as usize;
        total.add(&w);
        per_stage[starts.iter().rposition(|&s| s <= i).unwrap_or(0)].add(&w);
    }
    let replay_flops = flops(&total) / thetas.len() as f64;
    let replay_sqrt = sqrts(&total) / thetas.len() as f64;

    let sensor = Sensor::new(Params(TRUE_THETA)).expect("valid");
    let bsas = paper_bsas();
    // Written by the timed closures, read after the timing.
    let nfev = Cell::new(0usize);
    let overhead_nfev = Cell::new(0usize);
    let mut timer = Timer::new();
    let t_peak = timer.add(12.0 * chains as f64, || {
        black_box(peak_mul_add(chains));
    });
    let t_packed = timer.add(24.0 * chains as f64, || {
        black_box(peak_packed(chains));
    });
    let t_latency = timer.add(chains as f64, || {
        black_box(dependent_add(chains));
    });
    let t_sqrt = timer.add(8.0 * (chains / 8) as f64, || {
        black_box(peak_sqrt(chains / 8));
    });
    let t_div = timer.add(8.0 * (chains / 8) as f64, || {
        black_box(peak_div(chains / 8));
    });
    // The vector peaks of the code `model::cost` dispatches to (AVX2), where there is one.
    #[cfg(target_arch = "x86_64")]
    let vector = std::arch::is_x86_feature_detected!("avx2").then(|| {
        let flops = timer.add(48.0 * (chains / 4) as f64, || {
            // SAFETY: AVX2 was just detected.
            black_box(unsafe { avx2::peak_mul_add(chains / 4) });
        });
        let sqrt = timer.add(32.0 * (chains / 32) as f64, || {
            // SAFETY: AVX2 was just detected.
            black_box(unsafe { avx2::peak_sqrt(chains / 32) });
        });
        (flops, sqrt)
    });
    #[cfg(not(target_arch = "x86_64"))]
    let vector: Option<(usize, usize)> = None;
    let t_cost = timer.add(evals as f64, || {
        let mut s = 0.0;
        for _ in 0..evals {
            s += model::cost(black_box(&sensor), black_box(&raw), G, Loss::L1);
        }
        black_box(s);
    });
    let t_new_cost = timer.add(evals as f64, || {
        let mut s = 0.0;
        for _ in 0..evals {
            s += library_cost(black_box(&TRUE_THETA), black_box(&raw));
        }
        black_box(s);
    });
    let t_new = timer.add(evals as f64, || {
        let mut s = 0.0;
        for _ in 0..evals {
            if let Ok(sensor) = Sensor::new(Params(*black_box(&TRUE_THETA))) {
                s += sensor.params().0[0];
            }
        }
        black_box(s);
    });
    let t_replay = timer.add(thetas.len() as f64, || {
        let mut s = 0.0;
        for theta in &thetas {
            s += library_cost(black_box(theta), &raw).min(1e300);
        }
        black_box(s);
    });
    // The same, stage by stage.
    let raw_ref = &raw;
    let t_stages: Vec<usize> = stages
        .iter()
        .map(|&chunk| {
            timer.add(chunk.len() as f64, move || {
                let mut s = 0.0;
                for theta in chunk {
                    s += library_cost(black_box(theta), raw_ref).min(1e300);
                }
                black_box(s);
            })
        })
        .collect();
    // The whole staged calibration, as calibrate_accelerometer(procedure="staged", loss="l1",
    // rounds=1, polish=False) runs it (one run: 36 004 evaluations).
    let t_calib = timer.add(1.0, || {
        let found = calib::calibrate(&raw, &staged_settings(&bsas, &preset, 1), &mut ())
            .expect("calibrates");
        nfev.set(found.nfev);
        black_box(found.cost);
    });
    // The optimizer's own overhead: BSAS (Table 2) on a 3-D objective that costs ~nothing.
    let t_overhead = timer.add(1.0, || {
        let space = SearchSpace::new(&[1.0, 2.0, 3.0]).expect("finite");
        let mut objective = FnObjective(|x: &[f64]| x.iter().map(|v| v * v).sum::<f64>());
        let found =
            optim::minimize(&bsas, &space, &mut objective, &mut (), None, 3).expect("minimizes");
        overhead_nfev.set(found.nfev);
        black_box(found.fun);
    });
    timer.run(rounds);
    let (nfev, overhead_nfev) = (nfev.get(), overhead_nfev.get());

    let flops_per_ns = 1.0 / timer.ns(t_peak);
    let packed_flops_per_ns = 1.0 / timer.ns(t_packed);
    let add_latency_ns = timer.ns(t_latency);
    let sqrt_per_ns = 1.0 / timer.ns(t_sqrt);
    let div_per_ns = 1.0 / timer.ns(t_div);
    // The cost's own arithmetic at the rates of the code it runs: AVX2 lanes where the
    // processor has them (four rows per instruction), else scalar. Sensor::new and Fit::theta
    // are scalar code: scalar rates.
    let (cost_flops_per_ns, cost_sqrt_per_ns, cost_code) = match vector {
        Some((f, q)) => (1.0 / timer.ns(f), 1.0 / timer.ns(q), "AVX2"),
        None => (flops_per_ns, sqrt_per_ns, "scalar"),
    };
    let limit_cost = flops_true / cost_flops_per_ns + sqrt_true / cost_sqrt_per_ns;
    // Context: the same work at the scalar and packed-SSE2 rates.
    let limit_cost_scalar = flops_true / flops_per_ns + sqrt_true / sqrt_per_ns;
    let limit_cost_packed = flops_true / packed_flops_per_ns + sqrt_true / sqrt_per_ns;
    let scalar_new = new_flops / flops_per_ns + new_divs / div_per_ns;
    let limit_new = limit_cost + scalar_new;
    let replay_limit = replay_flops / cost_flops_per_ns
        + replay_sqrt / cost_sqrt_per_ns
        + theta_flops / flops_per_ns
        + scalar_new;
    let (cost_ns, new_cost_ns, new_only_ns) =
        (timer.ns(t_cost), timer.ns(t_new_cost), timer.ns(t_new));
    let replay_ns = timer.ns(t_replay);
    let calib_ns = timer.ns(t_calib);
    let overhead_ns = timer.ns(t_overhead) / overhead_nfev as f64;

    println!(
        "machine: {} logical cores; best of {rounds} rounds, round-robin",
        num_cores()
    );
    println!(
        "  peak scalar mul+add {flops_per_ns:.2} Gflop/s (12 independent mulsd/addsd chains; packed SSE2 \
         {packed_flops_per_ns:.2}), dependent add {add_latency_ns:.3} ns (~{:.2} GHz at 3 cycles), \
         sqrt {sqrt_per_ns:.3} G/s, div {div_per_ns:.3} G/s; the cost's code: {cost_code}, \
         {cost_flops_per_ns:.2} Gflop/s and sqrt {cost_sqrt_per_ns:.3} G/s",
        3.0 / add_latency_ns,
    );
    println!(
        "work at Table 1: {} rows, {:.2} sweeps/row, {} rows through the per-row inverse (n mod 4), {} by Newton: \
         {flops_true} flops + {sqrt_true} sqrt per evaluation",
        work_true.rows,
        work_true.sweeps_per_row(),
        work_true.positions,
        work_true.newton_positions
    );
    println!(
        "  cost only (prepared sensor):  {cost_ns:8.1} ns/eval   limit {limit_cost:7.1} ns   ratio {:.2}x   \
         ({:.2} Gflop/s achieved; at scalar rates the limit is {limit_cost_scalar:.1} ns, at packed \
         SSE2 rates {limit_cost_packed:.1} ns)",
        cost_ns / limit_cost,
        flops_true / cost_ns,
    );
    println!(
        "  Sensor::new + cost:           {new_cost_ns:8.1} ns/eval   limit {limit_new:7.1} ns   ratio {:.2}x",
        new_cost_ns / limit_new
    );
    println!("  Sensor::new alone:            {new_only_ns:8.1} ns");
    println!(
        "replay of one staged BSAS run ({} evaluations; replica mismatches {mismatches}): \
         {invalid} refused by Sensor::new, {failed} not invertible, {newton_evals} needed Newton",
        thetas.len()
    );
    let names = ["scale", "bias", "misalignment", "nonlinear"];
    for ((name, w), &t) in names.iter().zip(&per_stage).zip(&t_stages) {
        println!(
            "  stage {name:13} {:6.1} ns/eval, sweeps/row {:.2}, rows swept past 3 {:.2}%, Newton {:.2}% ({} Newton iterations)",
            timer.ns(t),
            w.sweeps_per_row(),
            100.0 * w.continued_share(),
            100.0 * w.newton_positions as f64 / w.rows.max(1) as f64,
            w.newton_iterations
        );
    }
    println!(
        "  Sensor::new + cost, replayed: {replay_ns:8.1} ns/eval   limit {replay_limit:7.1} ns   ratio {:.2}x   \
         ({replay_flops:.0} flops + {replay_sqrt:.0} sqrt per eval in the cost)",
        replay_ns / replay_limit
    );
    println!(
        "staged BSAS calibration (L1, rounds 1, no polish): {:.2} ms, {nfev} evaluations, {:.1} ns/eval",
        calib_ns / 1e6,
        calib_ns / nfev as f64
    );
    println!("BSAS's own overhead (3-D trivial objective): {overhead_ns:.1} ns per evaluation");

    if options.json {
        let fields = [
            ("cores", num_cores() as f64),
            ("flops_per_ns", flops_per_ns),
            ("packed_flops_per_ns", packed_flops_per_ns),
            ("add_latency_ns", add_latency_ns),
            ("sqrt_per_ns", sqrt_per_ns),
            ("div_per_ns", div_per_ns),
            ("flops_per_eval", flops_true),
            ("sqrt_per_eval", sqrt_true),
            ("sweeps_per_position", work_true.sweeps_per_row()),
            ("cost_ns", cost_ns),
            ("cost_limit_ns", limit_cost),
            ("cost_limit_scalar_ns", limit_cost_scalar),
            ("cost_flops_per_ns", cost_flops_per_ns),
            ("cost_sqrt_per_ns", cost_sqrt_per_ns),
            ("cost_limit_packed_ns", limit_cost_packed),
            ("new_cost_ns", new_cost_ns),
            ("new_cost_limit_ns", limit_new),
            ("new_only_ns", new_only_ns),
            ("replay_ns", replay_ns),
            ("replay_limit_ns", replay_limit),
            ("replay_flops_per_eval", replay_flops),
            ("replay_newton_evals", newton_evals as f64),
            ("replay_evals", thetas.len() as f64),
            ("replica_mismatches", mismatches as f64),
            ("calib_ms", calib_ns / 1e6),
            ("calib_nfev", nfev as f64),
            ("bsas_overhead_ns", overhead_ns),
        ];
        let body: Vec<String> = fields
            .iter()
            .map(|(k, v)| format!("\"{k}\": {v}"))
            .collect();
        println!("JSON {{{}}}", body.join(", "));
    }
}

fn num_cores() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}
