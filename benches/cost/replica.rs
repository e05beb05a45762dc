//! A replica of `Sensor::inverse` and `Sensor::norms_of_groups` that counts its work: the same
//! operations in the same order, so the same bits (checked against `model::cost`; a mismatch
//! means src/model changed and the replica and the flop count must follow it).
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

use crate::fixtures::G;
use beetlecal::model::{Params, Sensor, N_PARAMS};
use nalgebra::{Matrix3, Vector3};

/// What one evaluation did.
#[derive(Debug, Clone, Copy, Default)]
pub struct Work {
    /// Rows (positions) evaluated.
    pub rows: usize,
    /// Rows that went through the per-row `Sensor::inverse`, and its sweeps.
    pub positions: usize,
    pub sweeps: usize,
    pub newton_iterations: usize,
    /// Sweeps whose ratio test 4 c_k <= c_(k-1) passed (two more flops for the error test).
    pub ratio_tests: usize,
    /// Groups of four rows through `norms_of_groups`, their lane-sweeps, their tests from the
    /// third sweep on (in lanes, all four at once), the lanes swept past the third sweep, and
    /// the lanes' square roots.
    pub groups: usize,
    pub lane_sweeps: usize,
    pub group_tests: usize,
    pub continued_lanes: usize,
    pub lane_sqrts: usize,
    /// Lanes of a linear sensor: |a|^2 and no test.
    pub linear_norms: usize,
    /// Positions where the fixed point did not converge in 8 sweeps (Newton was used).
    pub newton_positions: usize,
    /// Sensor::new refused the parameters (cost +inf without any inverse).
    pub invalid: bool,
    /// A position could not be inverted (cost +inf).
    pub failed: bool,
}

impl Work {
    /// Fixed-point sweeps per row, in lanes and per row.
    pub fn sweeps_per_row(&self) -> f64 {
        (self.lane_sweeps + self.sweeps) as f64 / self.rows.max(1) as f64
    }

    /// Share of the rows swept more than three times in lanes.
    pub fn continued_share(&self) -> f64 {
        self.continued_lanes as f64 / self.rows.max(1) as f64
    }

    pub fn add(&mut self, other: &Work) {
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
pub fn replica_cost(theta: &[f64; N_PARAMS], raw: &[f64]) -> (f64, Work) {
    let mut work = Work::default();
    match Replica::new(theta) {
        Some(r) => (r.cost(raw, &mut work), work),
        None => {
            work.invalid = true;
            (f64::INFINITY, work)
        }
    }
}

/// Flops of one evaluation counted from the code (see the module docs).
pub fn flops(work: &Work) -> f64 {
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

pub fn sqrts(work: &Work) -> f64 {
    (work.positions + work.lane_sqrts + 3 * work.newton_iterations) as f64
}
