//! Gyroscope calibration from the recording that calibrates the accelerometer (static
//! orientations, hand rotations between them): Tedaldi, Pretto, Menegatti, ICRA 2014, and
//! imu_tk's `MultiPosCalibration_::calibrateAccGyro`, with exact derivatives, a scale found from
//! the data, observability checks and a covariance.
//!
//! Gauge: the gravity directions are measured in the calibrated accelerometer's frame, so the
//! gyroscope's six misalignment terms are all observable and express the gyroscope axes in that
//! frame (under the accelerometer's triangular gauge: the accelerometer's own axes). A turn about
//! gravity itself is not seen by one motion; many motions about varied axes see every term.
//! With the g-sensitivity G, its isotropic part is not seen (see [`G_HELD`]): G_zz is held at 0.

mod closure;
mod integrate;
mod params;
mod robust;
mod search;
mod units;

#[cfg(test)]
mod tests;

pub use closure::{Closure, Motion};
pub use integrate::{integrate, rotate_back, Quat, Series};
pub use params::{
    misalignment, scale_matrix, Sensitivity, Source, B_AT, EARTH_RATE, GYRO_MODELS, GYRO_NAMES,
    GYRO_UNITS, G_AT, K_AT, N_GYRO, T_CELLS,
};
pub use robust::HUBER_C;
pub use search::GlobalStage;
pub use units::{RATE_UNITS, RATE_UNIT_WORDS};

use crate::calib::{levenberg_marquardt_cancellable, Linearize, Polished};
use crate::error::{ensure_finite, Error, Result};
use nalgebra::DMatrix;
use std::sync::atomic::{AtomicBool, Ordering};

/// Gravity (m/s^2) that turns a g-sensitivity into its effect over a motion, for the
/// observability units.
const STANDARD_GRAVITY: f64 = 9.80665;

/// How a gyroscope calibration runs.
#[derive(Debug, Clone, PartialEq)]
pub struct GyroSettings {
    /// 12 (T_g, K_g, b_g) or 21 (and G).
    pub model: usize,
    /// Whether b_g is a free parameter (else held at `bias`).
    pub fit_bias: bool,
    /// Start values of T_g, K_g and G (its b_g is ignored); None: found from the data.
    pub preset: Option<[f64; N_GYRO]>,
    /// b_g held (or the start when fitted), raw units.
    pub bias: [f64; 3],
    /// Huber's loss on the motions' closure angles ([`robust`]) instead of least squares.
    pub robust: bool,
    /// How the scale is found without a preset.
    pub global: GlobalStage,
}

/// Per-motion variances from which the weights follow: the integrated-noise variance of the
/// raw rates (raw^2 s^2, scaled by K^2 once the scale is known) and that of the two gravity
/// directions (rad^2). Both zero: unit weights.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct MotionNoise {
    pub raw_angle_var: f64,
    pub direction_var: f64,
}

/// A gyroscope calibration.
#[derive(Debug, Clone)]
pub struct GyroFit {
    pub theta: [f64; N_GYRO],
    /// Where the polish started: the preset, or what the scale search found.
    pub start: [f64; N_GYRO],
    /// The scale of the coarse search (rad/s per raw unit), when it ran.
    pub searched_scale: Option<f64>,
    /// Closure-cost evaluations of the global stage (the scale search or BSAS).
    pub search_nfev: usize,
    /// Indices of the free parameters.
    pub free: Vec<usize>,
    /// Weighted residuals, 2 per motion, and the weights.
    pub residuals: Vec<f64>,
    pub weights: Vec<f64>,
    /// The closure angle of each motion at the start and at the estimate (rad).
    pub angles_start: Vec<f64>,
    pub angles: Vec<f64>,
    /// (J^T J)^+ expanded to 21 x 21, row-major (zero rows for held parameters): times the
    /// residual variance, the covariance.
    pub unit_covariance: Vec<f64>,
    pub cost: f64,
    pub nfev: usize,
    /// Accepted Levenberg-Marquardt steps, over all reweighting rounds.
    pub nit: usize,
    /// Huber's reweighting rounds after the first polish (0 for least squares).
    pub rounds: usize,
    /// scipy's meaning: false when the polish ended on its cap
    /// ([`crate::calib::MAX_LM_STEPS`]) rather than converging; `message` says which.
    pub success: bool,
    pub message: String,
}

/// The g-sensitivity term held at zero: G's isotropic part c I is a rate c a along the specific
/// force, which at rest turns gravity about itself and in a hand turn (a ~ g) nearly so: the
/// closures see it only through the turns' small accelerations (on simulated turns its standard
/// error is a thousand times the other terms'). Holding G_zz expresses G up to that part: the
/// differences G_xx - G_zz, G_yy - G_zz and the off-diagonal terms are what is estimated.
pub const G_HELD: usize = N_GYRO - 1;

/// Indices of the free parameters of a model.
pub fn free_parameters(model: usize, fit_bias: bool) -> Result<Vec<usize>> {
    if !GYRO_MODELS.contains(&model) {
        return Err(Error::invalid("model", model, "12 or 21"));
    }
    let mut free: Vec<usize> = (0..B_AT).collect();
    if fit_bias {
        free.extend(B_AT..G_AT);
    }
    if model == 21 {
        free.extend((G_AT..N_GYRO).filter(|&k| k != G_HELD));
    }
    Ok(free)
}

fn check_series(series: &Series) -> Result<()> {
    let n = series.len();
    if series.raw.len() != 3 * n {
        return Err(Error::invalid(
            "gyro",
            format!("{} values for {n} time stamps", series.raw.len()),
            "3 per time stamp",
        ));
    }
    ensure_finite("t", series.t)?;
    ensure_finite("gyro", series.raw)?;
    if let Some(i) = series.t.windows(2).position(|w| w[1] <= w[0]) {
        return Err(Error::invalid(
            format!("t[{}]", i + 1),
            series.t[i + 1],
            format!("time stamps increasing (after {})", series.t[i]),
        ));
    }
    if let Some(f) = series.force {
        if f.len() != 3 * n {
            return Err(Error::invalid(
                "acc",
                format!("{} values", f.len()),
                format!("{} (3 per gyro sample)", 3 * n),
            ));
        }
        ensure_finite("acc", f)?;
    }
    Ok(())
}

fn check_motions(motions: &[Motion], n: usize, needed: usize) -> Result<()> {
    for (k, mo) in motions.iter().enumerate() {
        if !(mo.start < mo.stop && mo.stop < n) {
            return Err(Error::invalid(
                format!("motions[{k}]"),
                format!("samples {}..={}", mo.start, mo.stop),
                format!("start < stop < {n}"),
            ));
        }
        let ok = |v: &[f64; 3]| v.iter().all(|x| x.is_finite()) && closure::dot(v, v) > 0.0;
        if !(ok(&mo.from) && ok(&mo.to) && mo.weight.is_finite() && mo.weight > 0.0) {
            return Err(Error::invalid(
                format!("motions[{k}]"),
                "a zero or non-finite gravity direction or weight",
                "finite non-zero directions and a weight > 0",
            ));
        }
    }
    if motions.len() < needed {
        return Err(Error::invalid(
            "motions",
            motions.len(),
            format!("at least {needed} motions between static intervals for this model"),
        ));
    }
    Ok(())
}

/// The motions with unit gravity directions.
fn normalized(motions: &[Motion]) -> Vec<Motion> {
    motions
        .iter()
        .map(|mo| Motion {
            from: closure::normalize(mo.from),
            to: closure::normalize(mo.to),
            ..*mo
        })
        .collect()
}

/// Calibrates the gyroscope: the scale search (without a preset), then Levenberg-Marquardt on
/// the weighted closure residuals, the observability check and the covariance. `cancel` is
/// polled before every evaluation.
pub fn calibrate_gyro(
    series: &Series,
    motions: &[Motion],
    noise: &[MotionNoise],
    settings: &GyroSettings,
    cancel: &AtomicBool,
) -> Result<GyroFit> {
    let free = free_parameters(settings.model, settings.fit_bias)?;
    if settings.model == 21 && series.force.is_none() {
        return Err(Error::invalid(
            "acc",
            "None",
            "the specific force at the gyro samples for model 21",
        ));
    }
    check_series(series)?;
    // Two residuals per motion; a margin of two motions so the residual variance is estimable.
    check_motions(motions, series.len(), free.len().div_ceil(2) + 2)?;
    if noise.len() != motions.len() {
        return Err(Error::invalid(
            "noise",
            noise.len(),
            format!("{} (one per motion)", motions.len()),
        ));
    }
    let mut motions = normalized(motions);
    let (mut start, searched_scale, search_nfev) =
        starting_point(series, &motions, settings, cancel)?;
    start[B_AT..G_AT].copy_from_slice(&settings.bias);
    if settings.model == 12 {
        start[G_AT..].fill(0.0);
    }
    set_weights(&mut motions, noise, &start);
    let mut z = vec![0.0; free.len()];
    let mut nfev = 0;
    let angles_start = closure(series, &motions, start, &free).angles(&start);
    let (polished, nit, rounds) = polish(
        series,
        &mut motions,
        (start, &free),
        settings.robust,
        (&mut z, &mut nfev),
        cancel,
    )?;
    if cancel.load(Ordering::Relaxed) {
        return Err(Error::Cancelled);
    }
    let problem = closure(series, &motions, start, &free);
    let (r, j) = (polished.residuals, polished.jacobian);
    let theta = problem.theta(&z);
    check_observable(&problem, &theta, &j)?;
    let unit_covariance = expand(&crate::calib::normal_pseudo_inverse(&j), &free);
    Ok(GyroFit {
        theta,
        start,
        searched_scale,
        search_nfev,
        angles: problem.angles_from(&r, &theta),
        angles_start,
        weights: motions.iter().map(|m| m.weight).collect(),
        cost: r.norm_squared(),
        residuals: r.iter().copied().collect(),
        unit_covariance,
        free,
        nfev,
        nit,
        rounds,
        success: polished.converged,
        message: polish_message(nit, rounds, polished.converged),
    })
}

/// One gyroscope calibration of a batch ([`calibrate_gyro_many`]).
#[derive(Debug, Clone)]
pub struct GyroJob<'a> {
    pub series: Series<'a>,
    pub motions: &'a [Motion],
    pub noise: &'a [MotionNoise],
    pub settings: GyroSettings,
}

/// [`calibrate_gyro`] on each job of a batch (an IMU's sessions, a fleet's sensors), in parallel
/// on [`crate::calib::batch_threads`] threads; each result is what the job gives alone. Setting
/// `cancel` ends all of them (jobs not yet started are skipped): the answer is then
/// [`Error::Cancelled`]. Otherwise an error is only for the thread pool.
pub fn calibrate_gyro_many(
    jobs: &[GyroJob],
    workers: Option<usize>,
    cancel: &AtomicBool,
) -> Result<Vec<Result<GyroFit>>> {
    use rayon::prelude::*;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(crate::calib::batch_threads(workers, jobs.len()))
        .build()
        .map_err(|e| Error::ThreadPool(e.to_string()))?;
    let results: Vec<Result<GyroFit>> = pool.install(|| {
        jobs.par_iter()
            .map(|job| {
                crate::error::check_cancel(cancel)?;
                calibrate_gyro(&job.series, job.motions, job.noise, &job.settings, cancel)
            })
            .collect()
    });
    crate::error::check_cancel(cancel)?;
    Ok(results)
}

/// The closure problem of the motions, integrating every sample.
fn closure<'a>(
    series: &Series<'a>,
    motions: &'a [Motion],
    theta0: [f64; N_GYRO],
    free: &'a [usize],
) -> Closure<'a> {
    Closure {
        series: *series,
        motions,
        theta0,
        free,
        stride: 1,
    }
}

/// Levenberg-Marquardt from z; with `robust`, then Huber's reweighting of the motions (their
/// noise weights times [`robust::huber_multipliers`] at the estimate) and a new polish, until
/// the weights settle: the estimate is the weighted least-squares one at the weights the motions
/// hold on return. Each round starts where the last stopped and stops loosely
/// ([`robust::LOOSE_GAIN`]) until the weights settle (or the rounds run out), the rounds after the
/// first on the first's last Jacobian (`stale`: residuals only; from the start itself the chord
/// steps converge too slowly); the polish is then run with fresh Jacobians to the closure's own
/// tolerance at those weights and the weights checked again. Gives the
/// last polish, the accepted steps in all and the reweighting rounds.
fn polish(
    series: &Series,
    motions: &mut [Motion],
    (theta0, free): ([f64; N_GYRO], &[usize]),
    robust: bool,
    (z, nfev): (&mut [f64], &mut usize),
    cancel: &AtomicBool,
) -> Result<(Polished, usize, usize)> {
    let base: Vec<f64> = motions.iter().map(|mo| mo.weight).collect();
    let last = std::cell::RefCell::new(None);
    let (mut nit, mut rounds, mut tight) = (0, 0, !robust);
    loop {
        let closure = closure(series, motions, theta0, free);
        let gain = if tight {
            closure.converged_gain()
        } else {
            robust::LOOSE_GAIN
        };
        let problem = robust::Reweighted {
            closure,
            gain,
            last: &last,
            stale: rounds > 0 && !tight,
        };
        let polished = levenberg_marquardt_cancellable(&problem, z, nfev, cancel)?;
        nit += polished.accepted;
        if !robust {
            return Ok((polished, nit, rounds));
        }
        let angles = problem
            .closure
            .angles_from(&polished.residuals, &problem.closure.theta(z));
        let weights: Vec<f64> = base
            .iter()
            .zip(robust::huber_multipliers(&angles, &base))
            .map(|(b, m)| b * m)
            .collect();
        let held: Vec<f64> = motions.iter().map(|mo| mo.weight).collect();
        if rounds == robust::ROUNDS || robust::settled(&held, &weights) {
            if tight {
                return Ok((polished, nit, rounds));
            }
            tight = true;
            continue;
        }
        for (mo, w) in motions.iter_mut().zip(weights) {
            mo.weight = w;
        }
        rounds += 1;
    }
}

/// What the polish's end says of the estimate.
fn polish_message(steps: usize, rounds: usize, converged: bool) -> String {
    let reweighted = if rounds > 0 {
        format!(", {rounds} Huber reweighting rounds")
    } else {
        String::new()
    };
    if converged {
        format!("converged in {steps} Levenberg-Marquardt steps{reweighted}")
    } else {
        format!("not converged: the polish ended on its cap of {steps} Levenberg-Marquardt steps{reweighted}")
    }
}

/// Where the polish starts, and the scale the search found: the preset, unless the search (run
/// whenever some motion turns enough) finds a mean scale more than 1.5 times away from the
/// preset's, in which case T_g and G are the preset's and K_g = k I, the found one (a preset in
/// rad/s for rates in deg/s, say: the caller compares the two).
fn starting_point(
    series: &Series,
    motions: &[Motion],
    settings: &GyroSettings,
    cancel: &AtomicBool,
) -> Result<([f64; N_GYRO], Option<f64>, usize)> {
    let unit = Closure {
        series: *series,
        motions,
        theta0: [0.0; N_GYRO],
        free: &[],
        stride: search::STRIDE,
    };
    let Some(preset) = settings.preset else {
        let mut start = [0.0; N_GYRO];
        let (k, evaluations) = match settings.global {
            GlobalStage::Search => {
                let (k, evaluations) = search::scale(&unit, settings.bias, cancel)?;
                start[K_AT..B_AT].fill(k);
                (k, evaluations)
            }
            GlobalStage::Bsas { seed } => {
                let (ks, evaluations) = search::scale_bsas(&unit, settings.bias, seed, cancel)?;
                start[K_AT..B_AT].copy_from_slice(&ks);
                (ks.iter().sum::<f64>() / 3.0, evaluations)
            }
        };
        return Ok((start, Some(k), evaluations));
    };
    ensure_finite("preset", &preset)?;
    let (k, evaluations) = match search::scale(&unit, settings.bias, cancel) {
        Ok(found) => found,
        Err(Error::NotConverged(m)) => return Err(Error::NotConverged(m)),
        Err(_) => return Ok((preset, None, 0)),
    };
    let preset_k = preset[K_AT..B_AT].iter().map(|v| v.abs()).sum::<f64>() / 3.0;
    let mut start = preset;
    if (k / preset_k).ln().abs() >= 1.5f64.ln() {
        for i in K_AT..B_AT {
            start[i] = k * preset[i].signum();
        }
    }
    Ok((start, Some(k), evaluations))
}

/// Weight of each motion: 1 / sqrt(K^2 raw_angle_var + direction_var) with K the mean |K_g| of
/// `theta` (unit weights where both variances are zero).
fn set_weights(motions: &mut [Motion], noise: &[MotionNoise], theta: &[f64; N_GYRO]) {
    let k = theta[K_AT..B_AT].iter().map(|v| v * v).sum::<f64>() / 3.0;
    for (mo, nz) in motions.iter_mut().zip(noise) {
        let var = k * nz.raw_angle_var + nz.direction_var;
        mo.weight = if var > 0.0 && var.is_finite() {
            1.0 / var.sqrt()
        } else {
            1.0
        };
    }
}

/// (J^T J)^+ of the free coordinates as the 21 x 21 matrix of all parameters (NaN when it could
/// not be computed).
fn expand(inverse: &Option<DMatrix<f64>>, free: &[usize]) -> Vec<f64> {
    let mut out = vec![0.0; N_GYRO * N_GYRO];
    match inverse {
        Some(inv) => {
            for (a, &i) in free.iter().enumerate() {
                for (b, &k) in free.iter().enumerate() {
                    out[i * N_GYRO + k] = inv[(a, b)];
                }
            }
        }
        None => out.fill(f64::NAN),
    }
    out
}

/// The size of a unit change of parameter k in closure terms, so that each column of the
/// Jacobian of a good design is about sqrt(m) radians long: a relative change of 1 for T_g and
/// K_g; for b_g and G, the change that turns the attitude by 1 rad over the mean motion.
fn physical_unit(theta: &[f64; N_GYRO], k: usize, duration: f64) -> f64 {
    match k {
        0..=5 => 1.0,
        6..=8 => theta[k].abs(),
        9..=11 => 1.0 / (theta[k - 3].abs() * duration),
        _ => 1.0 / (STANDARD_GRAVITY * duration),
    }
}

/// Refuses motions that leave a combination of the free parameters unobservable: the Jacobian
/// in physical units (unit weights) must have its smallest singular value above 1e-4 sqrt(m);
/// the message names the parameters of the direction.
fn check_observable(problem: &Closure, theta: &[f64; N_GYRO], j: &DMatrix<f64>) -> Result<()> {
    let m = problem.motions.len();
    let duration = problem
        .motions
        .iter()
        .map(|mo| problem.series.t[mo.stop] - problem.series.t[mo.start])
        .sum::<f64>()
        / m as f64;
    let mut scaled = j.clone();
    for (row, mut line) in scaled.row_iter_mut().enumerate() {
        line /= problem.motions[row / 2].weight;
    }
    for (c, mut col) in scaled.column_iter_mut().enumerate() {
        col *= physical_unit(theta, problem.free[c], duration);
    }
    let floor = 1e-4 * (m as f64).sqrt();
    let svd = crate::calib::bounded_svd(scaled, crate::error::never_cancelled())?;
    let (_, smin) = svd.singular_values.argmin();
    if smin > floor {
        return Ok(());
    }
    // Every direction below the floor (flat turns leave three: K_gz and the two terms it scales).
    let weak: Vec<usize> = (0..svd.singular_values.len())
        .filter(|&i| svd.singular_values[i] <= floor)
        .collect();
    let names: Vec<&str> = match svd.v_t.as_ref() {
        Some(v_t) => (0..problem.free.len())
            .filter(|&c| weak.iter().any(|&i| v_t[(i, c)].abs() > 0.2))
            .map(|c| GYRO_NAMES[problem.free[c]])
            .collect(),
        None => vec!["a combination of the parameters"],
    };
    Err(Error::invalid(
        "motions",
        format!(
            "motions that leave {} unobservable (smallest singular value {:.1e} sqrt(m), \
             expected above 1e-4)",
            names.join(", "),
            smin / floor * 1e-4
        ),
        "rotations about all three axes between the static intervals, or fewer free parameters",
    ))
}

/// The closure angle (rad) of each motion under theta, for a calibration judged on motions it
/// was not fitted to.
pub fn closure_angles(
    series: &Series,
    motions: &[Motion],
    theta: &[f64; N_GYRO],
) -> Result<Vec<f64>> {
    check_series(series)?;
    check_motions(motions, series.len(), 1)?;
    ensure_finite("theta", theta)?;
    let motions = normalized(motions);
    let problem = Closure {
        series: *series,
        motions: &motions,
        theta0: *theta,
        free: &[],
        stride: 1,
    };
    Ok(problem.angles(theta))
}

/// Calibrated rates omega = T_g K_g (raw - b_g) - G a (rad/s) of raw samples (n x 3), with the
/// specific force `force` (n x 3) when G is used.
pub fn rates(theta: &[f64; N_GYRO], raw: &[f64], force: Option<&[f64]>) -> Result<Vec<f64>> {
    ensure_finite("theta", theta)?;
    if let Some(f) = force {
        if f.len() != raw.len() {
            return Err(Error::invalid(
                "acc",
                format!("{} values", f.len()),
                format!("{} (as gyro)", raw.len()),
            ));
        }
    }
    let m = scale_matrix(theta);
    let mut out = Vec::with_capacity(raw.len());
    for (i, row) in raw.chunks_exact(3).enumerate() {
        let u = params::unbiased(theta, row);
        let a = force.map_or([0.0; 3], |f| [f[3 * i], f[3 * i + 1], f[3 * i + 2]]);
        out.extend(params::rate(&m, theta, &u, &a));
    }
    Ok(out)
}
