//! Magnetometer calibration from the same principle as the accelerometer's: in a steady field a
//! calibrated triaxial sensor reads a constant magnitude, |h_i| = F with h = W (m - b) (hard iron
//! b, soft iron W). An algebraic quadric fit starts Levenberg-Marquardt on r_i = |h_i| - F over
//! all samples (or with coverage-balanced weights), with squares or a robust loss (IRLS); the
//! accelerometer's tie adds the dip residual up_i . h_i/|h_i| - cos_dip, which sees the frame's
//! rotation. Coverage, observability, refusals and error bars as for the accelerometer.

mod coverage;
mod model;
mod problem;
mod start;
mod units;

pub use coverage::{
    balance_weights, cells, coverage, Coverage, BANDS, CELLS, MIN_FRACTION, NARROW_MIN, PLANAR_MAX,
    SECTORS, SINGLE_ORIENTATION,
};
pub use model::{apply, sample_residuals, Model, B, COS_DIP, NAMES, N_PARAMS, W};
use problem::polled_blocks;
pub use problem::{
    parse_loss, Cached, Pass, Problem, RobustLoss, Sums, CAUCHY_K, HUBER_K, PARALLEL_MIN,
};
pub use units::{MAG_UNITS, MAG_UNIT_WORDS};

use crate::calib::{minimize_squares, scaled_pseudo_inverse, through_basis, Basis, MAX_LM_STEPS};
use crate::error::{check_cancel, never_cancelled, Error, Result, Shown};
use nalgebra::DMatrix;
use std::sync::atomic::AtomicBool;

/// Samples needed per free coordinate.
pub const SAMPLES_PER_PARAMETER: usize = 10;
/// Smallest singular value of the Jacobian (unit columns), relative to its largest, of a fit
/// whose coordinates are all observable; below it the model is reduced.
pub const OBSERVABLE_MIN: f64 = 1e-3;
/// Residuals beyond this many robust standard deviations (1.4826 MAD) are flagged.
pub const FLAG_SIGMAS: f64 = 5.0;
/// With the field known, the hard model's sphere radius must be within this factor of it.
pub const HARD_RADIUS_FACTOR: f64 = 2.0;
/// With the field known, W's scale (cube root of |det W|) must be within [1/x, x] of this.
pub const MAX_UNIT_RATIO: f64 = 1e6;

/// The accelerometer's tie: its 15 parameters (Table 1 order) and its raw samples, one per
/// magnetometer sample, taken while the motion is slow (specific force ~ -gravity).
#[derive(Debug, Clone, Copy)]
pub struct Tie<'a> {
    pub accel: [f64; crate::model::N_PARAMS],
    pub acc: &'a [f64],
}

/// Everything [`calibrate`] needs besides the samples.
#[derive(Debug, Clone, Copy)]
pub struct Settings<'a> {
    pub model: Model,
    /// F in the output's units; None: the unit sphere (h in units of the local field).
    pub field: Option<f64>,
    /// "l2", "huber" or "cauchy".
    pub loss: &'a str,
    /// Weights that give each occupied coverage cell the same total weight.
    pub balance: bool,
    /// Samples to leave out (known disturbances); None: none.
    pub exclude: Option<&'a [bool]>,
    pub tie: Option<Tie<'a>>,
    pub cancel: Option<&'a AtomicBool>,
}

/// The outcome of [`calibrate`].
#[derive(Debug, Clone)]
pub struct Calibration {
    pub theta: [f64; N_PARAMS],
    /// The model fitted: the one requested, or the one it was reduced to (see `warnings`).
    pub model: Model,
    pub free: [bool; N_PARAMS],
    /// F used: the given field, or 1.
    pub field: f64,
    pub gauge: &'static str,
    /// Covariance of theta per unit residual variance (13 x 13, row-major), through B: for
    /// squares (A^+ M A^+) with A = sum beta j j^T, M = sum beta^2 j j^T (A^+ for unit
    /// weights), sigma^2 times it the covariance; for a robust loss the M-estimator's sandwich
    /// A^+ M A^+ with A = sum beta psi'(e) j j^T, M = sum beta^2 psi(e)^2 j j^T (Huber 1981,
    /// the scale k held fixed), divided by sigma^2 so that sigma^2 times it is that sandwich.
    pub unit_covariance: Vec<f64>,
    /// sigma_r = sqrt(sum r^2 / (n - p)) over the samples used (not excluded; for a robust loss
    /// not flagged).
    pub sigma: f64,
    pub residuals: Vec<f64>,
    /// The dip residuals (empty without the tie), unscaled.
    pub dip_residuals: Vec<f64>,
    /// |r_i| above [`FLAG_SIGMAS`] robust standard deviations, or excluded.
    pub flagged: Vec<bool>,
    /// Coverage about the start's centre.
    pub coverage: Coverage,
    /// Singular values of the Jacobian with unit columns, descending (squares sum to p).
    pub singular_values: Vec<f64>,
    pub warnings: Vec<String>,
    /// Weights used (empty: all 1).
    pub weights: Vec<f64>,
    pub cost: f64,
    pub nfev: usize,
    /// scipy's meaning: false when a Levenberg-Marquardt run of the fitted model ended on its cap
    /// ([`crate::calib::MAX_LM_STEPS`]) rather than converging; `message` says which.
    pub success: bool,
    pub message: String,
}

/// Checks F: finite and positive.
fn check_field(field: Option<f64>) -> Result<f64> {
    match field {
        None => Ok(1.0),
        Some(f) if f.is_finite() && f > 0.0 => Ok(f),
        Some(f) => Err(Error::invalid(
            "field",
            f,
            "None or a finite field magnitude > 0",
        )),
    }
}

/// The accelerometer's unit "up" at each sample: its calibrated specific force, normalised.
fn up_directions(tie: &Tie, n: usize, settings: &Settings) -> Result<Vec<f64>> {
    let rows = crate::model::check_rows("acc", tie.acc)?;
    if rows != n {
        return Err(Error::invalid(
            "acc",
            format!("{rows} samples"),
            format!("one per magnetometer sample ({n})"),
        ));
    }
    let sensor = crate::model::Sensor::new(crate::model::Params::from_slice(&tie.accel)?)?;
    let cancel = settings.cancel.unwrap_or(never_cancelled());
    let mut up = crate::model::inverse_rows_cancellable(&sensor, tie.acc, cancel)?;
    for (i, a) in up.chunks_exact_mut(3).enumerate() {
        let norm = (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt();
        if norm.is_nan() || norm == 0.0 {
            return Err(Error::invalid(
                format!("acc[{i}]"),
                "zero specific force",
                "slow motion under gravity",
            ));
        }
        a.iter_mut().for_each(|v| *v /= norm);
    }
    Ok(up)
}

/// The refusals that need no fit and see every sample: sample count, saturation. Returns the
/// per-axis midrange (a centre for the first coverage check).
fn check_samples(mag: &[f64], settings: &Settings, tied: bool) -> Result<[f64; 3]> {
    let n = crate::model::check_rows("mag", mag)?;
    if settings.model == Model::Full && !tied {
        return Err(Error::invalid(
            "model",
            "\"full\" without the accelerometer",
            "\"full\" with accel= and acc= (only the dip angle sees the frame rotation), or \"ellipsoid\"",
        ));
    }
    let p = settings.model.basis(settings.field.is_some(), tied).len();
    if n < SAMPLES_PER_PARAMETER * p {
        return Err(Error::invalid(
            "mag",
            format!("{n} samples"),
            format!(
                "at least {} ({SAMPLES_PER_PARAMETER} per free parameter of {:?})",
                SAMPLES_PER_PARAMETER * p,
                settings.model.name()
            ),
        ));
    }
    if let Some(ex) = settings.exclude {
        if ex.len() != n {
            return Err(Error::invalid(
                "exclude",
                format!("{} flags", ex.len()),
                format!("one per sample ({n})"),
            ));
        }
    }
    coverage::check_saturation(mag, settings.cancel)
}

/// Samples the refusals before the fit and the algebraic start look at (a strided subset):
/// the start's error is then a few standard errors of the full fit, which Levenberg-Marquardt
/// removes in the same steps as the algebraic bias it removes anyway.
pub const START_SAMPLES: usize = 100_000;

/// The algebraic start for `model` (`quadric` fitted to `mag`), with the field's plausibility checked.
fn start_theta(
    mag: &[f64],
    weights: Option<&[f64]>,
    quadric: &start::Quadric,
    model: Model,
    field: Option<f64>,
) -> Result<[f64; N_PARAMS]> {
    let f = field.unwrap_or(1.0);
    let mut theta = if model == Model::Hard {
        let (centre, radius) = start::sphere(mag, weights)?;
        if let Some(f) = field {
            if !(radius / HARD_RADIUS_FACTOR..=radius * HARD_RADIUS_FACTOR).contains(&f) {
                return Err(Error::invalid(
                    "field",
                    f,
                    format!("the field in the units of mag for model \"hard\" (the samples' radius is {})", radius.shown()),
                ));
            }
        }
        let mut theta = [0.0; N_PARAMS];
        theta[B..B + 3].copy_from_slice(&centre);
        [W, W + 4, W + 8]
            .iter()
            .for_each(|&i| theta[i] = f / radius);
        theta
    } else {
        start::ellipsoid(quadric, f)?
    };
    let det = nalgebra::Matrix3::from_row_slice(&theta[W..W + 9])
        .determinant()
        .abs()
        .cbrt();
    if field.is_some() && !(1.0 / MAX_UNIT_RATIO..=MAX_UNIT_RATIO).contains(&det) {
        return Err(Error::invalid(
            "field",
            f,
            format!(
                "a magnitude within {MAX_UNIT_RATIO:e} of the samples' radius ({})",
                (f / det).shown()
            ),
        ));
    }
    model.project(&mut theta, field.is_some());
    Ok(theta)
}

/// Calibrates a magnetometer from raw samples `mag` (n x 3, row-major).
pub fn calibrate(mag: &[f64], settings: &Settings) -> Result<Calibration> {
    let field = check_field(settings.field)?;
    parse_loss(settings.loss, 1.0)?;
    let n = crate::model::check_rows("mag", mag)?;
    let up = settings
        .tie
        .as_ref()
        .map(|t| up_directions(t, n, settings))
        .transpose()?;
    // Between the passes over all samples, Ctrl-C is looked for (the fit's passes look within).
    let poll = || settings.cancel.map_or(Ok(()), check_cancel);
    let midrange = check_samples(mag, settings, up.is_some())?;
    poll()?;
    let stride = (n / START_SAMPLES).max(1);
    let thinned = every(mag, 3, stride);
    let kept: Option<Vec<f64>> = settings
        .exclude
        .map(|ex| ex.iter().map(|&e| if e { 0.0 } else { 1.0 }).collect());
    let thinned_kept = kept.as_ref().map(|k| every(k, 1, stride));
    // One quadric fit on the subset: the single-orientation check's surface and every start's.
    let quadric = start::quadric(&thinned, thinned_kept.as_deref());
    let thickness = start::thickness(&thinned, thinned_kept.as_deref(), &quadric);
    coverage::check_spread(thickness)?;
    coverage::check(&coverage::coverage(&thinned, &midrange, None))?;
    let start = |model| {
        start_theta(
            &thinned,
            thinned_kept.as_deref(),
            &quadric,
            model,
            settings.field,
        )
    };
    let mut theta0 = start(settings.model)?;
    let centre = [theta0[B], theta0[B + 1], theta0[B + 2]];
    let cover = coverage::coverage(mag, &centre, settings.cancel);
    poll()?;
    coverage::check(&cover)?;
    let mut weights = if settings.balance {
        balance_weights(mag, &centre, settings.cancel)
    } else {
        Vec::new()
    };
    poll()?;
    if let Some(kept) = &kept {
        weights.resize(n, 1.0);
        weights.iter_mut().zip(kept).for_each(|(w, k)| *w *= k);
    }
    if let Some(up) = &up {
        theta0[COS_DIP] = mean_cos_dip(mag, up, &theta0, settings.cancel);
        poll()?;
    }
    let mut fit = Fitting {
        mag,
        up: up.as_deref(),
        field,
        field_known: settings.field.is_some(),
        weights: (!weights.is_empty()).then_some(&weights[..]),
        loss: settings.loss,
        cancel: settings.cancel,
        nfev: 0,
        capped: false,
    };
    let mut model = settings.model;
    let mut warnings = Vec::new();
    loop {
        let outcome = fit.run(model, theta0)?;
        if outcome.observable {
            // A reduced model whose residuals follow the direction held something the data
            // need: refused rather than reported with error bars that ignore it.
            if !warnings.is_empty() {
                let misfit = fit.misfit(&outcome)?;
                poll()?;
                if misfit > MAX_MISFIT {
                    return Err(misfit_after_reduction(model, misfit, &warnings));
                }
            }
            let calibration = fit.finish(model, outcome, cover, warnings, weights.clone())?;
            poll()?; // the residuals of `finish` are cut short by Ctrl-C
            return Ok(calibration);
        }
        let Some(simpler) = model.reduced() else {
            return Err(unobservable(model, &outcome.singular_values));
        };
        warnings.push(format!(
            "model {:?} reduced to {:?}: the motion leaves {} unobservable (smallest singular value {:.1e} of \
             the largest); record motion that turns every axis through the field, in all three planes",
            model.name(),
            simpler.name(),
            model.held_by_reduction(),
            relative_smallest(&outcome.singular_values)
        ));
        // The richer model's start and estimate wander along what it could not see: start afresh.
        theta0 = start(simpler)?;
        if let Some(up) = &up {
            theta0[COS_DIP] = mean_cos_dip(mag, up, &theta0, settings.cancel);
            poll()?;
        }
        model = simpler;
    }
}

/// Every `stride`-th row of `width` values.
fn every(values: &[f64], width: usize, stride: usize) -> Vec<f64> {
    let mut out = Vec::with_capacity(values.len() / stride + width);
    for row in values.chunks_exact(width).step_by(stride) {
        out.extend_from_slice(row);
    }
    out
}

/// Largest [`Fitting::misfit`] of a reduced model: about 1 when the model fits.
pub const MAX_MISFIT: f64 = 3.0;

fn misfit_after_reduction(model: Model, misfit: f64, warnings: &[String]) -> Error {
    Error::invalid(
        "mag",
        format!(
            "motion too narrow for the sensor: {}; and model {:?} leaves residuals that follow the direction \
             ({misfit:.1} times the noise's share per cell), so what it held matters",
            warnings.join("; "),
            model.name(),
        ),
        "motion that turns every axis through the field, in all three planes (or a simpler model= if the sensor has no soft iron)",
    )
}

fn relative_smallest(s: &[f64]) -> f64 {
    s.last().copied().unwrap_or(0.0) / s.first().copied().unwrap_or(1.0).max(f64::MIN_POSITIVE)
}

fn unobservable(model: Model, s: &[f64]) -> Error {
    Error::invalid(
        "mag",
        format!(
            "motion that leaves model {:?} unobservable (smallest singular value {:.1e} of the largest)",
            model.name(),
            relative_smallest(s)
        ),
        "motion that turns every axis through the field",
    )
}

/// Mean of up . h/|h| at theta: the start of cos_dip.
fn mean_cos_dip(
    mag: &[f64],
    up: &[f64],
    theta: &[f64; N_PARAMS],
    cancel: Option<&AtomicBool>,
) -> f64 {
    let n = mag.len() / 3;
    polled_blocks(n, cancel)
        .flatten()
        .map(|i| {
            let (m, u) = (&mag[3 * i..3 * i + 3], &up[3 * i..3 * i + 3]);
            let (_, h, norm) = model::field_of(theta, m);
            (h[0] * u[0] + h[1] * u[1] + h[2] * u[2]) / norm
        })
        .sum::<f64>()
        / n as f64
}

pub use crate::calib::{robust_sigma, robust_sigma_polled};

/// The state shared by the fits of one calibration (model by model).
#[derive(Clone, Copy)]
struct Fitting<'a> {
    mag: &'a [f64],
    up: Option<&'a [f64]>,
    field: f64,
    field_known: bool,
    weights: Option<&'a [f64]>,
    loss: &'a str,
    cancel: Option<&'a AtomicBool>,
    nfev: usize,
    /// Whether a Levenberg-Marquardt run of the current model ended on its step cap.
    capped: bool,
}

/// One model's fit.
struct Outcome {
    theta: [f64; N_PARAMS],
    basis: Basis,
    loss: RobustLoss,
    dip_scale: f64,
    cost: f64,
    /// The sandwich's bread and middle ([`Sums`]) at the estimate.
    bread: DMatrix<f64>,
    middle: DMatrix<f64>,
    singular_values: Vec<f64>,
    observable: bool,
}

impl Fitting<'_> {
    fn problem<'b>(
        &'b self,
        basis: &'b Basis,
        theta0: [f64; N_PARAMS],
        loss: RobustLoss,
        dip_scale: f64,
    ) -> Problem<'b> {
        Problem {
            mag: self.mag,
            up: self.up,
            field: self.field,
            theta0,
            basis,
            weights: self.weights,
            loss,
            dip_scale,
            cancel: self.cancel,
        }
    }

    /// Levenberg-Marquardt from theta under `loss`; returns the estimate, J^T W J and the cost
    /// there (the last pass's, kept: no further pass).
    fn solve(
        &mut self,
        basis: &Basis,
        theta: [f64; N_PARAMS],
        loss: RobustLoss,
        dip_scale: f64,
    ) -> Result<([f64; N_PARAMS], DMatrix<f64>, f64)> {
        let problem = Cached::new(self.problem(basis, theta, loss, dip_scale));
        let (mut z, mut nfev) = (vec![0.0; basis.len()], 0);
        let (normal, converged) = minimize_squares(&problem, &mut z, &mut nfev)?;
        let theta = problem.problem.theta(&z);
        let cost = problem.sums_at(&theta)?.cost;
        self.capped |= !converged;
        self.nfev += nfev;
        Ok((theta, normal, cost))
    }

    /// For n >= 2 [`START_SAMPLES`], squares on every (n / START_SAMPLES)-th sample first: the
    /// algebraic start's bias, which does not shrink with n, is removed there, and the full fit
    /// starts a few of its standard errors away, one Gauss-Newton step from converged (two
    /// passes over all the samples instead of three).
    fn prefit(
        &mut self,
        basis: &Basis,
        theta0: [f64; N_PARAMS],
        dip_scale: f64,
    ) -> Result<[f64; N_PARAMS]> {
        let stride = self.mag.len() / 3 / START_SAMPLES;
        if stride < 2 {
            return Ok(theta0);
        }
        let mag = every(self.mag, 3, stride);
        let up = self.up.map(|u| every(u, 3, stride));
        let weights = self.weights.map(|w| every(w, 1, stride));
        let mut subset = Fitting {
            mag: &mag,
            up: up.as_deref(),
            weights: weights.as_deref(),
            nfev: 0,
            ..*self
        };
        let (theta, _, _) = subset.solve(basis, theta0, RobustLoss::Squares, dip_scale)?;
        self.nfev += subset.nfev;
        Ok(theta)
    }

    /// Squares first; for the tie, the dip residual rescaled to the field residual's noise
    /// and solved again; for a robust loss, two IRLS rounds with the scale of the residuals.
    fn run(&mut self, model: Model, theta0: [f64; N_PARAMS]) -> Result<Outcome> {
        // Only the fitted model's own runs say whether its estimate converged.
        self.capped = false;
        let basis = model.basis(self.field_known, self.up.is_some());
        let mut dip_scale = self.field;
        let theta0 = self.prefit(&basis, theta0, dip_scale)?;
        let (mut theta, mut normal, mut cost) =
            self.solve(&basis, theta0, RobustLoss::Squares, dip_scale)?;
        if self.up.is_some() {
            let (r, s) = self
                .problem(&basis, theta, RobustLoss::Squares, 1.0)
                .residuals(&theta);
            self.cancel.map_or(Ok(()), check_cancel)?;
            let ratio = robust_sigma_polled(&r, self.cancel)?
                / robust_sigma_polled(&s, self.cancel)?.max(f64::MIN_POSITIVE);
            dip_scale = if ratio.is_finite() && ratio > 0.0 {
                ratio
            } else {
                self.field
            };
            (theta, normal, cost) = self.solve(&basis, theta, RobustLoss::Squares, dip_scale)?;
        }
        let mut loss = RobustLoss::Squares;
        for _ in 0..2 {
            if self.loss == "l2" {
                break;
            }
            let (r, _) = self
                .problem(&basis, theta, loss, dip_scale)
                .residuals(&theta);
            self.cancel.map_or(Ok(()), check_cancel)?;
            // A scale under EPSILON^2 F is no noise (exact samples): floored there, so that the
            // loss's (r / C)^2 stays finite for any residual.
            let floor = f64::EPSILON * f64::EPSILON * self.field;
            loss = parse_loss(self.loss, robust_sigma_polled(&r, self.cancel)?.max(floor))?;
            (theta, normal, cost) = self.solve(&basis, theta, loss, dip_scale)?;
        }
        let problem = self.problem(&basis, theta, loss, dip_scale);
        // With unit weights J^T W^2 J is J^T J, which the last step formed: no further pass.
        let (cost, bread, middle) = if self.weights.is_none() && loss == RobustLoss::Squares {
            (cost, normal.clone(), normal.clone())
        } else {
            let sums = problem.sums(&theta, Pass::Covariance);
            self.cancel.map_or(Ok(()), check_cancel)?;
            normal = problem.normal_matrix(&sums.jtj);
            let (bread, middle) = (
                problem.normal_matrix(&sums.bread),
                problem.normal_matrix(&sums.middle),
            );
            (sums.cost, bread, middle)
        };
        let singular_values = unit_singular_values(&normal);
        let observable = relative_smallest(&singular_values) > OBSERVABLE_MIN;
        Ok(Outcome {
            theta,
            basis,
            loss,
            dip_scale,
            cost,
            bread,
            middle,
            singular_values,
            observable,
        })
    }

    /// sum_c n_c mean_c(r)^2 / (sigma^2 cells) over the occupied coverage cells about the
    /// estimate's centre: about 1 when the residuals are noise, large when they follow the
    /// direction (a model that misses soft iron).
    fn misfit(&self, o: &Outcome) -> Result<f64> {
        let (r, _) = self
            .problem(&o.basis, o.theta, o.loss, o.dip_scale)
            .residuals(&o.theta);
        let cells = cells(
            self.mag,
            &[o.theta[B], o.theta[B + 1], o.theta[B + 2]],
            self.cancel,
        );
        let (mut sums, mut counts) = (vec![0.0; CELLS + 1], vec![0usize; CELLS + 1]);
        for (i, (&c, &e)) in cells.iter().zip(&r).enumerate() {
            if self.weights.is_none_or(|w| w[i] > 0.0) {
                sums[c] += e;
                counts[c] += 1;
            }
        }
        let sigma = robust_sigma_polled(&r, self.cancel)?.max(f64::MIN_POSITIVE);
        let occupied = counts.iter().filter(|&&k| k > 0).count().max(1) as f64;
        let between: f64 = sums
            .iter()
            .zip(&counts)
            .filter(|(_, &k)| k > 0)
            .map(|(s, &k)| s * s / k as f64)
            .sum();
        Ok(between / (sigma * sigma * occupied))
    }

    fn finish(
        &self,
        model: Model,
        o: Outcome,
        coverage: Coverage,
        warnings: Vec<String>,
        weights: Vec<f64>,
    ) -> Result<Calibration> {
        let problem = self.problem(&o.basis, o.theta, o.loss, o.dip_scale);
        let (residuals, dip) = problem.residuals(&o.theta);
        // The median over every sample: polled, so Ctrl-C does not wait for it (tens of ms at 10^6).
        let scale = robust_sigma_polled(&residuals, self.cancel)?;
        let excluded = |i: usize| self.weights.is_some_and(|w| w[i] == 0.0);
        let flagged: Vec<bool> = (0..residuals.len())
            .map(|i| excluded(i) || residuals[i].abs() > FLAG_SIGMAS * scale)
            .collect();
        let used = |i: usize| !excluded(i) && (o.loss == RobustLoss::Squares || !flagged[i]);
        let rows_per_sample = if self.up.is_some() { 2 } else { 1 };
        let (sum, count) =
            (0..residuals.len())
                .filter(|&i| used(i))
                .fold((0.0, 0usize), |(s, c), i| {
                    (
                        s + residuals[i].powi(2) + dip[i].powi(2),
                        c + rows_per_sample,
                    )
                });
        let p = o.basis.len();
        let sigma = (sum / count.saturating_sub(p).max(1) as f64).sqrt();
        let mut unit_covariance = sandwich(&o.basis, &o.bread, &o.middle);
        if o.loss != RobustLoss::Squares {
            let variance = (sigma * sigma).max(f64::MIN_POSITIVE);
            unit_covariance.iter_mut().for_each(|c| *c /= variance);
        }
        let free = std::array::from_fn(|i| o.basis.entries().iter().any(|&(k, _, _)| k == i));
        Ok(Calibration {
            theta: o.theta,
            model,
            free,
            field: self.field,
            gauge: model.gauge(self.up.is_some()),
            unit_covariance,
            sigma,
            residuals,
            dip_residuals: dip.iter().map(|s| s / o.dip_scale).collect(),
            flagged,
            coverage,
            singular_values: o.singular_values,
            warnings,
            weights,
            cost: o.cost,
            nfev: self.nfev,
            success: !self.capped,
            message: if self.capped {
                format!("not converged: a Levenberg-Marquardt run ended on its cap of {MAX_LM_STEPS} steps")
            } else {
                "converged".to_string()
            },
        })
    }
}

/// Singular values of J with unit columns (weighted as the fit weighs), descending, from
/// J^T W J: their squares sum to p; a value near 0 is a combination the data do not see.
fn unit_singular_values(normal: &DMatrix<f64>) -> Vec<f64> {
    let norms: Vec<f64> = (0..normal.ncols())
        .map(|k| normal[(k, k)].sqrt().max(f64::MIN_POSITIVE))
        .collect();
    let scaled = DMatrix::from_fn(normal.nrows(), normal.ncols(), |a, b| {
        normal[(a, b)] / (norms[a] * norms[b])
    });
    let Some(eigen) = nalgebra::SymmetricEigen::try_new(scaled, f64::EPSILON, 1000) else {
        return vec![0.0; normal.ncols()];
    };
    let mut s: Vec<f64> = eigen
        .eigenvalues
        .iter()
        .map(|&v| v.max(0.0).sqrt())
        .collect();
    s.sort_by(|a, b| b.total_cmp(a));
    s
}

/// A^+ M A^+ through B (A the bread, M the middle of [`Sums`]): the covariance of theta.
fn sandwich(basis: &Basis, normal: &DMatrix<f64>, middle: &DMatrix<f64>) -> Vec<f64> {
    match pseudo_inverse(normal) {
        Some(inverse) => through_basis(basis, &(&inverse * middle * &inverse)),
        None => vec![f64::NAN; N_PARAMS * N_PARAMS],
    }
}

/// A^+ of a normal matrix, by the accelerometer's rule ([`scaled_pseudo_inverse`] on A with
/// unit diagonal; a zero diagonal entry's norm taken as 1).
fn pseudo_inverse(a: &DMatrix<f64>) -> Option<DMatrix<f64>> {
    let norms: Vec<f64> = (0..a.ncols())
        .map(|k| match a[(k, k)].sqrt() {
            0.0 => 1.0,
            v => v,
        })
        .collect();
    let scaled = DMatrix::from_fn(a.nrows(), a.ncols(), |i, j| {
        a[(i, j)] / (norms[i] * norms[j])
    });
    scaled_pseudo_inverse(&scaled, &norms)
}

/// The accelerometer's side of the tied Cramer-Rao bound: the true unit "up" of each sample
/// (n x 3) and the noise of its direction, radians per axis (the specific force's noise per
/// axis over |f|, about g).
#[derive(Debug, Clone, Copy)]
pub struct UpNoise<'a> {
    pub up: &'a [f64],
    pub noise: f64,
}

/// The Cramer-Rao bound on theta (13 x 13, row-major) for samples `mag` of a sensor with
/// parameters `theta` (the truth, or the estimate), isotropic raw noise `noise` per axis and
/// the free coordinates of `model`: (sum_i J_i^T C_i^-1 J_i)^+ through B. Without the tie J_i
/// is d r_i / d theta and C_i = noise^2 |W^T u_i|^2, the variance of r_i. With it (`tie`) J_i
/// has the rows of r_i and of the dip residual s_i = up_i . h_i/|h_i| - cos_dip, and C_i is
/// their 2 x 2 covariance to first order: both see the magnetometer's noise (through W^T u_i
/// and W^T v_i, v_i = (up_i - q_i u_i)/|h_i|, so they correlate), s_i also the direction of
/// up, variance tie.noise^2 (1 - q_i^2). The orientation of each sample is a nuisance these
/// two residuals have eliminated; the accelerometer's calibration is taken as known.
pub fn cramer_rao(
    mag: &[f64],
    theta: &[f64; N_PARAMS],
    model: Model,
    field: Option<f64>,
    noise: f64,
    tie: Option<UpNoise>,
) -> Result<Vec<f64>> {
    let f = check_field(field)?;
    let n = crate::model::check_rows("mag", mag)?;
    if !(noise.is_finite() && noise > 0.0) {
        return Err(Error::invalid(
            "noise",
            noise,
            "a finite noise > 0 (units of mag)",
        ));
    }
    if let Some(t) = &tie {
        let rows = crate::model::check_rows("up", t.up)?;
        if rows != n {
            return Err(Error::invalid(
                "up",
                format!("{rows} rows"),
                format!("one per sample ({n})"),
            ));
        }
        if !(t.noise.is_finite() && t.noise >= 0.0) {
            return Err(Error::invalid(
                "up_noise",
                t.noise,
                "a finite noise >= 0 (radians)",
            ));
        }
    }
    let basis = model.basis(field.is_some(), tie.is_some());
    let mut information = Sums::ZERO;
    let (mut g, mut gd) = ([0.0; N_PARAMS], [0.0; N_PARAMS]);
    for (i, m) in mag.chunks_exact(3).enumerate() {
        let up = tie.as_ref().map(|t| &t.up[3 * i..3 * i + 3]);
        let (_, s, _) = sample_residuals(theta, f, m, up, &mut g, &mut gd);
        // d r / d m = W^T u = -(d r / d b); d s / d m = W^T v = -(d s / d b).
        let (a_r, a_s) = ([-g[0], -g[1], -g[2]], [-gd[0], -gd[1], -gd[2]]);
        let dot = |x: &[f64; 3], y: &[f64; 3]| x[0] * y[0] + x[1] * y[1] + x[2] * y[2];
        let c_rr = noise * noise * dot(&a_r, &a_r);
        let Some(t) = &tie else {
            add_information(&mut information, &g, &g, 1.0 / c_rr);
            continue;
        };
        let q = s + theta[COS_DIP];
        let c_rs = noise * noise * dot(&a_r, &a_s);
        let c_ss = noise * noise * dot(&a_s, &a_s) + t.noise * t.noise * (1.0 - q * q);
        let det = c_rr * c_ss - c_rs * c_rs;
        add_information(&mut information, &g, &g, c_ss / det);
        add_information(&mut information, &g, &gd, -c_rs / det);
        add_information(&mut information, &gd, &g, -c_rs / det);
        add_information(&mut information, &gd, &gd, c_rr / det);
    }
    let problem = Problem {
        mag,
        up: tie.map(|t| t.up),
        field: f,
        theta0: *theta,
        basis: &basis,
        weights: None,
        loss: RobustLoss::Squares,
        dip_scale: 1.0,
        cancel: None,
    };
    let reduced = problem.reduce(&information);
    pseudo_inverse(&problem.normal_matrix(&reduced.jtj))
        .map(|inverse| through_basis(&basis, &inverse))
        .ok_or_else(|| Error::NotConverged("the Fisher information could not be decomposed".into()))
}

/// information += c x y^T (its upper triangle, stride N_PARAMS).
fn add_information(information: &mut Sums, x: &[f64; N_PARAMS], y: &[f64; N_PARAMS], c: f64) {
    for (a, row) in information.jtj.chunks_exact_mut(N_PARAMS).enumerate() {
        for (entry, &yb) in row[a..].iter_mut().zip(&y[a..]) {
            *entry += c * x[a] * yb;
        }
    }
}

#[cfg(test)]
mod tests;
