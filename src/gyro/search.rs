//! The sensitivity of a gyroscope without a datasheet: a common scale k (rad/s per raw unit,
//! T_g = I, K_g = k I) found from the data. A hand turn between two orientations is about as
//! long as the angle between their gravity directions, so the median of angle / integral of
//! |raw - b| places k within a decade or so whatever the unit (counts, deg/s, rad/s); a coarse
//! grid over two decades either side on the closure cost then picks the basin, and a golden
//! section search polishes it, all integrating every STRIDE-th sample only.

use super::closure::{cross, dot, Closure};
use super::params::{B_AT, G_AT, K_AT, N_GYRO};
use crate::error::{Error, Result};
use std::sync::atomic::{AtomicBool, Ordering};

/// Grid points per decade of the coarse search, and its half-width in decades.
pub const GRID_PER_DECADE: i32 = 6;
pub const GRID_DECADES: i32 = 2;
/// Samples per integration step of the search (the polish integrates every sample): the
/// closure cost only has to tell the basin.
pub const STRIDE: usize = 4;
/// Golden-section iterations: the bracket of two grid steps shrinks to 1.3 % of them (k within
/// 0.5 %), plenty for the polish (more only add evaluations: its steps stay the same).
const GOLDEN_ITERATIONS: usize = 9;
/// Motions turning less than this (rad) say little about the scale from their path length.
const MIN_TURN: f64 = 0.3;

/// k of a common scale, by the path-length estimate, the coarse grid and a golden section, and
/// the closure-cost evaluations it took.
pub fn scale(unit: &Closure, bias: [f64; 3], cancel: &AtomicBool) -> Result<(f64, usize)> {
    let guess = path_length_scale(unit, &bias)?;
    let mut scratch = vec![0.0; 2 * unit.motions.len()];
    let mut evaluations = 0;
    let mut cost = |log_k: f64| -> Result<f64> {
        if cancel.load(Ordering::Relaxed) {
            return Err(Error::Cancelled);
        }
        evaluations += 1;
        Ok(unit.cost_at(&common(log_k.exp(), &bias), &mut scratch))
    };
    let step = std::f64::consts::LN_10 / GRID_PER_DECADE as f64;
    let (mut best, mut best_cost) = (guess.ln(), f64::INFINITY);
    for j in -GRID_PER_DECADE * GRID_DECADES..=GRID_PER_DECADE * GRID_DECADES {
        let x = guess.ln() + j as f64 * step;
        let c = cost(x)?;
        if c < best_cost {
            (best, best_cost) = (x, c);
        }
    }
    // Golden section on the bracket of the best grid point.
    let ratio = (5f64.sqrt() - 1.0) / 2.0;
    let (mut a, mut b) = (best - step, best + step);
    let (mut x1, mut x2) = (b - ratio * (b - a), a + ratio * (b - a));
    let (mut c1, mut c2) = (cost(x1)?, cost(x2)?);
    for _ in 0..GOLDEN_ITERATIONS {
        if c1 < c2 {
            (b, x2, c2) = (x2, x1, c1);
            x1 = b - ratio * (b - a);
            c1 = cost(x1)?;
        } else {
            (a, x1, c1) = (x1, x2, c2);
            x2 = a + ratio * (b - a);
            c2 = cost(x2)?;
        }
    }
    Ok((((a + b) / 2.0).exp(), evaluations))
}

/// T_g = I, K_g = k I, b_g = bias, G = 0.
fn common(k: f64, bias: &[f64; 3]) -> [f64; N_GYRO] {
    let mut theta = [0.0; N_GYRO];
    theta[K_AT..B_AT].fill(k);
    theta[B_AT..G_AT].copy_from_slice(bias);
    theta
}

/// The median over motions that turn more than [`MIN_TURN`] of the angle between their gravity
/// directions over the integral of |raw - b| dt.
fn path_length_scale(unit: &Closure, bias: &[f64; 3]) -> Result<f64> {
    let s = &unit.series;
    let mut ratios: Vec<f64> = unit
        .motions
        .iter()
        .filter_map(|mo| {
            let angle = dot(&cross(&mo.from, &mo.to), &cross(&mo.from, &mo.to))
                .sqrt()
                .atan2(dot(&mo.from, &mo.to));
            let magnitude = |i: usize| {
                (0..3)
                    .map(|c| (s.raw[3 * i + c] - bias[c]).powi(2))
                    .sum::<f64>()
                    .sqrt()
            };
            let path: f64 = (mo.start..mo.stop)
                .map(|i| 0.5 * (magnitude(i) + magnitude(i + 1)) * (s.t[i + 1] - s.t[i]))
                .sum();
            (angle > MIN_TURN && path > 0.0).then_some(angle / path)
        })
        .collect();
    if ratios.is_empty() {
        return Err(Error::invalid(
            "motions",
            "no motion turning the gravity direction by more than 17 degrees",
            "turns between clearly different orientations, or a preset",
        ));
    }
    ratios.sort_by(f64::total_cmp);
    Ok(ratios[ratios.len() / 2])
}

/// The global stage that finds the starting scale.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum GlobalStage {
    /// The path-length estimate, a coarse grid of a common scale and a golden section.
    #[default]
    Search,
    /// BSAS (Table 2's settings) over the three log K_g (T_g = I), from the path-length
    /// estimate, a decade its unit step, two decades either way its bounds; seeded.
    Bsas { seed: u64 },
}

/// K_g = diag(exp(x)) found by BSAS on the strided closure cost, T_g = I, b_g = bias, and the
/// closure-cost evaluations it took.
pub fn scale_bsas(
    unit: &Closure,
    bias: [f64; 3],
    seed: u64,
    cancel: &AtomicBool,
) -> Result<([f64; 3], usize)> {
    use crate::calib::default_optimizer;
    use crate::optim::{minimize, FnObjective, SearchSpace};
    let guess = path_length_scale(unit, &bias)?.ln();
    let width = GRID_DECADES as f64 * std::f64::consts::LN_10;
    let space = SearchSpace::new(&[guess; 3])?
        .with_scale(&[std::f64::consts::LN_10; 3])?
        .with_bounds(&[guess - width; 3], &[guess + width; 3])?;
    let mut scratch = vec![0.0; 2 * unit.motions.len()];
    let mut objective = FnObjective(|x: &[f64]| {
        let mut theta = common(1.0, &bias);
        for (k, v) in theta[K_AT..B_AT].iter_mut().zip(x) {
            *k = v.exp();
        }
        unit.cost_at(&theta, &mut scratch)
    });
    let mut observer = CancelObserver(cancel);
    let found = minimize(
        &default_optimizer(),
        &space,
        &mut objective,
        &mut observer,
        None,
        seed,
    )?;
    Ok(([0, 1, 2].map(|i| found.x[i].exp()), found.nfev))
}

/// Ends a BSAS run with [`Error::Cancelled`] once the flag is set.
struct CancelObserver<'a>(&'a AtomicBool);

impl crate::optim::Observer for CancelObserver<'_> {
    fn observe(&mut self, _: &crate::optim::Progress) -> Result<crate::optim::Control> {
        crate::error::check_cancel(self.0)?;
        Ok(crate::optim::Control::Continue)
    }
}
