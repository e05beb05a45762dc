//! In-field calibration from static positions (Sensors 2020, 20, 947, Sec. 3.2-3.4): the paper's
//! staged procedure and a joint one, each searched by BAS or BSAS and then polished by a local
//! least-squares refinement, with the unobservable rotation of the frame held by a [`Gauge`].

mod basis;
mod blocks;
mod fit;
mod l1;
mod robust;

pub use basis::{fixed_mask, Basis, Column, Gauge, Group, SYMMETRIC_PAIRS, TRIANGULAR_HELD};
pub(crate) use fit::{bounded_svd, normal_pseudo_inverse, scaled_pseudo_inverse, through_basis};
pub use fit::{
    levenberg_marquardt, levenberg_marquardt_cancellable, levenberg_marquardt_robust,
    minimize_squares, CostObjective, Fit, LeastSquares, Linearize, Polished, MAX_LM_STEPS,
};
pub use l1::{minimize_l1, MAX_L1_STEPS};
pub use robust::{
    check_scale, robust_sigma, robust_sigma_polled, Robust, RobustLoss, CAUCHY_EFFICIENT,
    EFFICIENT_THRESHOLDS, HUBER_EFFICIENT, MAD_TO_SIGMA, ROBUST_LOSSES, SOFT_L1_EFFICIENT,
};

use crate::error::{check_cancel, never_cancelled, Error, Result, Shown};
use crate::model::{check_rows, Loss, Params, N_PARAMS};
use crate::optim::{
    minimize, Algorithm, Bsas, BsasSettings, Control, Observer, Progress, SearchSpace,
};
use rayon::prelude::*;
use std::sync::atomic::AtomicBool;

/// Which parameters are searched together.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Procedure {
    /// All free coordinates at once, scaled so that one step suits all of them.
    Joint,
    /// Sec. 3.4: scale factors, then biases, then installation angles, then K2, each searched
    /// alone in the paper's own units, repeated for a number of rounds.
    Staged,
}

impl Procedure {
    /// Every procedure, in the order their names are listed (`_core.PROCEDURES`).
    pub const ALL: [Procedure; 2] = [Procedure::Joint, Procedure::Staged];

    pub fn parse(name: &str) -> Result<Self> {
        crate::error::parse_choice("procedure", name, &Self::ALL, Self::name)
    }
}

/// Iterations of the default optimizer of the joint procedure (Table 2's BSAS otherwise): its
/// search only has to land in the optimum's basin, the polish does the rest.
pub const JOINT_SEARCH_ITERATIONS: usize = 100;

/// Most rounds of the staged procedure when no count is given.
pub const MAX_ROUNDS: usize = 20;
/// With no count given, the staged rounds stop once a round lowers the cost by less than this
/// fraction of it (each BSAS round always gains a little).
pub const ROUND_GAIN: f64 = 1e-3;

/// Everything [`calibrate`] needs besides the data.
#[derive(Clone, Copy)]
pub struct Settings<'a> {
    pub g: f64,
    /// Start parameters (the manufacturer's table); `None`: [`crude_preset`].
    pub preset: Option<Params>,
    pub loss: Loss,
    pub procedure: Procedure,
    pub gauge: Gauge,
    /// Parameters held at the preset.
    pub fixed: [bool; N_PARAMS],
    pub optimizer: &'a dyn Algorithm,
    /// Rounds of the staged procedure; `None`: until a round lowers the cost by less than
    /// [`ROUND_GAIN`] of it (at most [`MAX_ROUNDS`]).
    pub rounds: Option<usize>,
    pub polish: bool,
    /// A robust loss refining the L2 polish ([`robust_polish`]); None: none.
    pub robust: Option<Robust>,
    pub seed: u64,
}

/// The cost history of one optimizer run.
#[derive(Debug, Clone)]
pub struct Stage {
    /// "joint", or "scale", "bias", "misalignment", "nonlinear" with the round ("scale/1").
    pub name: String,
    pub history: Vec<f64>,
}

/// The outcome of [`calibrate`].
#[derive(Debug, Clone)]
pub struct Calibration {
    pub theta: [f64; N_PARAMS],
    /// The preset actually used (after the gauge's own settings).
    pub preset: [f64; N_PARAMS],
    pub cost: f64,
    pub residuals: Vec<f64>,
    pub basis: Basis,
    /// B (B^T J^T J B)^+ B^T at the estimate (15 x 15, row-major): the covariance of theta
    /// per unit residual variance ([`Fit::unit_covariance`]).
    pub unit_covariance: Vec<f64>,
    /// The loss of the final polish: [`RobustLoss::Squares`] unless a robust one refined it.
    pub robust: RobustLoss,
    /// The residuals' scatter under that loss ([`RobustLoss::scatter`]: sqrt(sum e^2 / (n - p))
    /// for squares), the sigma_e that `unit_covariance` is multiplied by.
    pub scatter: f64,
    pub stages: Vec<Stage>,
    pub nit: usize,
    pub nfev: usize,
    /// scipy's meaning: false when the estimate is not a converged optimum, `message` says why
    /// (see [`conclude`]'s rule).
    pub success: bool,
    pub message: String,
    pub stopped: bool,
}

/// Something told of every optimizer iteration, with the stage it belongs to.
pub trait StageObserver {
    fn observe(&mut self, stage: &str, progress: &Progress) -> Result<Control>;
}

impl StageObserver for () {
    fn observe(&mut self, _: &str, _: &Progress) -> Result<Control> {
        Ok(Control::Continue)
    }
}

/// Ends a run with [`Error::Cancelled`] once the flag is set (another thread's Ctrl-C, say).
impl StageObserver for &AtomicBool {
    fn observe(&mut self, _: &str, _: &Progress) -> Result<Control> {
        check_cancel(self)?;
        Ok(Control::Continue)
    }
}

/// The threads of a batch of `sets` data sets: `workers`, or by default `RAYON_NUM_THREADS` or
/// the number of cores, never more than the data sets (2000 threads for 2 sets take seconds to
/// start).
pub fn batch_threads(workers: Option<usize>, sets: usize) -> usize {
    let default = || {
        std::env::var("RAYON_NUM_THREADS")
            .ok()
            .and_then(|v| v.parse::<usize>().ok())
            .filter(|&n| n > 0)
            .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
    };
    workers.unwrap_or_else(default).min(sets).max(1)
}

/// [`calibrate`] on each data set of a batch (`raw` holds them one after the other, `rows`
/// rows each), data set i with `seeds[i]`, in parallel on [`batch_threads`] threads. Each result
/// is what `calibrate` gives that data set alone. Setting `cancel` ends all of them, and data
/// sets not yet started are skipped: the answer is then [`Error::Cancelled`]. Otherwise an error
/// is only for the arguments or the thread pool.
pub fn calibrate_many(
    raw: &[f64],
    rows: usize,
    settings: &Settings,
    seeds: &[u64],
    workers: Option<usize>,
    cancel: &AtomicBool,
) -> Result<Vec<Result<Calibration>>> {
    let per_set = 3 * rows.max(1);
    let sets = raw.len() / per_set;
    if seeds.len() != sets {
        return Err(Error::invalid(
            "seeds",
            format!("{} seeds", seeds.len()),
            format!("one per data set ({sets})"),
        ));
    }
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(batch_threads(workers, sets))
        .build()
        .map_err(|e| Error::ThreadPool(e.to_string()))?;
    let results: Vec<Result<Calibration>> = pool.install(|| {
        raw.par_chunks(per_set)
            .zip(seeds.par_iter())
            .map(|(set, &seed)| {
                // A cancelled batch skips the set-up of the data sets it has not started.
                check_cancel(cancel)?;
                let settings = Settings { seed, ..*settings };
                calibrate_cancellable(set, &settings, &mut &*cancel, cancel)
            })
            .collect()
    });
    check_cancel(cancel)?;
    Ok(results)
}

struct Tagged<'a> {
    stage: &'a str,
    inner: &'a mut dyn StageObserver,
    stopped: bool,
}

impl Observer for Tagged<'_> {
    fn observe(&mut self, progress: &Progress) -> Result<Control> {
        let control = self.inner.observe(self.stage, progress)?;
        self.stopped |= control == Control::Stop;
        Ok(control)
    }
}

/// The default optimizer: BSAS with the paper's Table 2 settings.
pub fn default_optimizer() -> Bsas {
    // Table 2's settings are valid by construction.
    Bsas::new(BsasSettings::default()).unwrap_or_else(|_| unreachable!())
}

/// A crude preset from the data alone: an axis-aligned ellipsoid, K_j = (max N_j - min N_j)/(2g)
/// and b_j = (max N_j + min N_j)/(2 K_j), no misalignment or K2. K_j comes out positive: the
/// sign of a scale factor cannot be seen from |A| (flipping K_j, b_j and the S terms of row and
/// column j leaves every norm unchanged), so a sensor with negative K is found as its mirror.
pub fn crude_preset(raw: &[f64], g: f64) -> Result<Params> {
    let n = check_rows("raw", raw)?;
    let mut theta = [0.0; N_PARAMS];
    for j in 0..3 {
        let column = (0..n).map(|i| raw[3 * i + j]);
        let (lo, hi) = column.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
            (lo.min(v), hi.max(v))
        });
        let k = (hi - lo) / (2.0 * g);
        if k.is_nan() || k <= 0.0 {
            return Err(Error::invalid(
                "raw",
                format!("axis {j} constant over all positions"),
                "positions that turn every axis both up and down (or a preset)",
            ));
        }
        theta[j] = k;
        theta[3 + j] = (hi + lo) / (2.0 * k);
    }
    let preset = Params::from_slice(&theta)?;
    crate::model::Sensor::new(preset).map_err(|_| {
        Error::invalid(
            "raw",
            format!(
                "raw outputs whose ranges no plausible sensor gives under g = {}",
                g.shown()
            ),
            "raw outputs and g in consistent units (or a preset)",
        )
    })?;
    Ok(preset)
}

/// Calibrates from static raw means `raw` (row-major n x 3, pulses): the preset and the
/// checks of the problem ([`prepare`]), the beetle search, the polish, then the estimate's
/// error bars and residuals ([`conclude`]).
pub fn calibrate(
    raw: &[f64],
    settings: &Settings,
    observer: &mut dyn StageObserver,
) -> Result<Calibration> {
    calibrate_cancellable(raw, settings, observer, never_cancelled())
}

/// [`calibrate`], ending with [`Error::Cancelled`] soon after `cancel` is set: it is looked at
/// before every evaluation of the cost and every step of the polish (the observer is told only
/// once per iteration, and on large data an iteration takes long).
pub fn calibrate_cancellable(
    raw: &[f64],
    settings: &Settings,
    observer: &mut dyn StageObserver,
    cancel: &AtomicBool,
) -> Result<Calibration> {
    let (preset, basis, observable) = prepare(raw, settings, cancel)?;
    let fit = Fit {
        raw,
        g: settings.g,
        theta0: preset.0,
        basis: &basis,
        cancel,
    };
    let mut z = vec![0.0; basis.len()];
    let mut run = Run {
        fit: &fit,
        settings,
        observer,
        cancel,
        stages: Vec::new(),
        nit: 0,
        nfev: 0,
        stopped: false,
        capped: None,
    };
    match settings.procedure {
        Procedure::Joint => run.joint(&mut z)?,
        Procedure::Staged => run.staged(&mut z)?,
    }
    // The polish moves only what the data can see, from where the search ended: under the
    // free gauge the search's rotation is kept rather than left to drift along a valley that
    // only K2 (at the 1e-5 level) constrains.
    let refined = Fit {
        theta0: fit.theta(&z),
        basis: &observable,
        ..fit.clone()
    };
    let mut w = vec![0.0; observable.len()];
    let polished = settings.polish && !run.stopped;
    let (mut robust, mut polish_converged) = (RobustLoss::Squares, true);
    if polished {
        let (nfev, converged) = polish(&refined, settings.loss, &mut w, cancel)?;
        run.nfev += nfev;
        polish_converged = converged;
        if let Some(asked) = settings.robust {
            (robust, polish_converged) =
                robust_polish(&refined, asked, &mut w, &mut run.nfev, cancel)?;
        }
    }
    let ending = Ending {
        polished,
        polish_converged,
        robust,
    };
    conclude(&refined, &w, preset, settings, ending, run)
}

/// The preset the search starts from (the gauge's held terms set), the searched basis and the
/// observable one, after checking that the data can determine them.
fn prepare(
    raw: &[f64],
    settings: &Settings,
    cancel: &AtomicBool,
) -> Result<(Params, Basis, Basis)> {
    crate::model::check_g(settings.g)?;
    let n = check_rows("raw", raw)?;
    check_robust(settings)?;
    let mut preset = match settings.preset {
        Some(p) => p,
        None => crude_preset(raw, settings.g)?,
    };
    preset.validate()?;
    if settings.gauge == Gauge::Triangular {
        TRIANGULAR_HELD.iter().for_each(|&i| preset.0[i] = 0.0);
    }
    let basis = Basis::new(settings.gauge, &settings.fixed);
    if basis.is_empty() {
        return Err(Error::invalid(
            "fix",
            "every parameter held",
            "at least one free parameter",
        ));
    }
    if n < basis.len() {
        return Err(Error::invalid(
            "raw",
            format!("{n} positions"),
            format!(
                "at least {} positions for this model ({} free parameters)",
                basis.len(),
                basis.len()
            ),
        ));
    }
    check_l1_size(n, settings)?;
    // The coordinates the data can see: the gauge's own, or the preset gauge's for "free".
    let observable = Basis::new(settings.gauge.observable(), &settings.fixed);
    let fit = Fit {
        raw,
        g: settings.g,
        theta0: preset.0,
        basis: &observable,
        cancel,
    };
    fit.check_observable(&vec![0.0; observable.len()])?;
    if !fit
        .cost(&vec![0.0; observable.len()], settings.loss)
        .is_finite()
    {
        // Names the first row the preset cannot invert.
        crate::model::residuals(&crate::model::Sensor::new(preset)?, raw, settings.g)?;
    }
    Ok((preset, basis, observable))
}

/// Whether the polish ran, and whether it converged (true when it did not run).
struct Ending {
    polished: bool,
    polish_converged: bool,
    /// The loss of the last polish ([`RobustLoss::Squares`] unless a robust one was asked for).
    robust: RobustLoss,
}

/// `Calibration.success` and `message`, scipy's meaning: false when the callback stopped the
/// run (no polish), when the polish ended on its cap ([`MAX_LM_STEPS`], [`MAX_L1_STEPS`]),
/// when an unpolished search ended on its `max_iter`, or when an unpolished estimate fails
/// [`check_plausible`] (a polished one that fails it is refused outright); true otherwise.
fn verdict(
    settings: &Settings,
    ending: &Ending,
    run: &Run,
    theta: &[f64; N_PARAMS],
) -> (bool, String) {
    let search = settings.procedure.name();
    if run.stopped {
        let why =
            "stopped by the callback (StopIteration): the search ended early and was not polished";
        return (false, why.to_string());
    }
    if ending.polished {
        if ending.polish_converged {
            let mut message = format!("{search} search done, polished by least squares");
            if ending.robust != RobustLoss::Squares {
                message.push_str(&format!(", then under the {} loss", ending.robust.name()));
            }
            return (true, message);
        }
        let why = format!(
            "{search} search done; the least-squares polish ended on its cap ({MAX_LM_STEPS} \
             Levenberg-Marquardt steps or {MAX_L1_STEPS} L1 linear programs) before converging",
        );
        return (false, why);
    }
    if let Err(implausible) = check_plausible(theta, settings.g) {
        return (
            false,
            format!("{search} search done, not polished, implausible: {implausible}"),
        );
    }
    match &run.capped {
        Some(stage) => {
            let why = format!(
                "{search} search ended on max_iter (stage {stage}) and was not polished: not a converged optimum"
            );
            (false, why)
        }
        None => (
            true,
            format!("{search} search done (converged), not polished"),
        ),
    }
}

/// Refuses an L1 polish of more positions than its linear program can hold
/// ([`l1::MAX_L1_ROWS`]), before any search is spent on it.
fn check_l1_size(n: usize, settings: &Settings) -> Result<()> {
    if settings.loss == Loss::L1 && settings.polish && n > l1::MAX_L1_ROWS {
        return Err(Error::invalid(
            "raw",
            format!("{n} positions with loss \"l1\""),
            format!(
                "at most {} positions for the L1 polish (its linear program holds 2 n^2 values): \
                 loss=\"l2\", polish=False, or the means of the static intervals",
                l1::MAX_L1_ROWS
            ),
        ));
    }
    Ok(())
}

/// The calibration at `refined.theta(w)`: its error bars (one Jacobian for the observability
/// check and the covariance), the plausibility check of a polished fit, the residuals and cost.
fn conclude(
    refined: &Fit,
    w: &[f64],
    preset: Params,
    settings: &Settings,
    ending: Ending,
    run: Run,
) -> Result<Calibration> {
    let robust = ending.robust;
    let theta = refined.theta(w);
    let (mut r, mut jz) = refined.linearize(w)?;
    if robust != RobustLoss::Squares {
        // The design's observability, before the loss rescales the rows; then (J^T W J)^+ with
        // W = psi' (scipy's rescaled Jacobian), which times [`RobustLoss::scatter`]^2 is the
        // M-estimator's sandwich.
        refined.check_observable_with(w, jz.clone())?;
        robust.scale_rows(&mut r, &mut jz);
    }
    // The covariance first: the check then takes the Jacobian (no copy of n x p values).
    let unit_covariance = refined.unit_covariance(&jz)?;
    if robust == RobustLoss::Squares {
        refined.check_observable_with(w, jz)?;
    }
    if ending.polished {
        // A degenerate design shows as an absurd optimum; a search that was not polished
        // may simply have stopped far from it (it is then only not a success).
        check_plausible(&theta, settings.g)?;
    }
    let (success, message) = verdict(settings, &ending, &run, &theta);
    let sensor = crate::model::Sensor::new(Params(theta))?;
    let residuals =
        crate::model::residuals_cancellable(&sensor, refined.raw, settings.g, refined.cancel)?;
    let cost = match robust {
        // The cost's own sum of the residuals' terms (the model's tests hold the two equal).
        RobustLoss::Squares => crate::model::total_cost(&residuals, settings.loss),
        // scipy's cost: 1/2 sum C^2 rho, as 1/2 sum e^2 for L2.
        loss => 0.5 * residuals.iter().map(|&e| loss.rho(e)).sum::<f64>(),
    };
    Ok(Calibration {
        theta,
        preset: preset.0,
        cost,
        scatter: robust.scatter(&residuals, refined.basis.len()),
        robust,
        residuals,
        basis: refined.basis.clone(),
        unit_covariance,
        stages: run.stages,
        nit: run.nit,
        nfev: run.nfev,
        success,
        message,
        stopped: run.stopped,
    })
}

/// The local refinement: Levenberg-Marquardt for L2; for L1, L2 first and then successive
/// linear programs, keeping whichever point has the lowest L1 cost (the start included).
/// Returns the evaluations spent and whether the last refinement converged (not on its cap).
fn polish(fit: &Fit, loss: Loss, z: &mut [f64], cancel: &AtomicBool) -> Result<(usize, bool)> {
    let mut nfev = 0;
    let start = z.to_vec();
    let mut converged = levenberg_marquardt(fit, z, &mut nfev, cancel)?;
    if loss == Loss::L1 {
        converged = minimize_l1(fit, z, &mut nfev, cancel)?;
        if fit.cost(&start, Loss::L1) < fit.cost(z, Loss::L1) {
            z.copy_from_slice(&start);
        }
    }
    Ok((nfev, converged))
}

/// Rounds of the robust refinement at most, when its threshold follows the residuals.
pub const ROBUST_ROUNDS: usize = 20;
/// The rounds end once the threshold moves by less than this fraction of itself.
pub const ROBUST_SETTLED: f64 = 1e-3;

/// The robust refinement after the L2 polish: Levenberg-Marquardt on the rows rescaled by the
/// loss, with the threshold asked for, or else with the efficient C ([`RobustLoss::efficient`])
/// for sigma = [`robust_sigma`] sqrt(n / (n - p)) of the residuals (the MAD's scatter over
/// n - p, as the L2 scatter), re-estimated at each robust fit
/// until it settles ([`ROBUST_SETTLED`], at most [`ROBUST_ROUNDS`]): from the L2 fit that the
/// outliers drag, the first threshold is too wide to reject them. Returns the loss of the last run
/// and whether that run converged (false: it ended on [`MAX_LM_STEPS`]).
fn robust_polish(
    fit: &Fit,
    asked: Robust,
    z: &mut [f64],
    nfev: &mut usize,
    cancel: &AtomicBool,
) -> Result<(RobustLoss, bool)> {
    // A noise-free fit has residuals at rounding level: a threshold of 1e-12 g keeps C^2 finite.
    let floor = 1e-12 * fit.g;
    let threshold = |z: &[f64]| -> Result<f64> {
        let (r, _) = fit.linearize(z)?;
        let n = r.len() as f64;
        let dof = (r.len().saturating_sub(z.len())).max(1) as f64;
        Ok(robust_sigma(r.as_slice()) * (n / dof).sqrt())
    };
    let mut loss = asked.loss(threshold(z)?, floor);
    let mut converged = true;
    for round in 1..=ROBUST_ROUNDS {
        check_cancel(cancel)?;
        converged = levenberg_marquardt_robust(fit, loss, z, nfev, cancel)?.1;
        if asked.scale.is_some() || round == ROBUST_ROUNDS {
            break;
        }
        let next = asked.loss(threshold(z)?, floor);
        let (was, now) = (loss.scale().unwrap_or(1.0), next.scale().unwrap_or(1.0));
        if (now - was).abs() <= ROBUST_SETTLED * was {
            break;
        }
        loss = next;
    }
    // The loss of the last fit, so that its cost and errors are of the estimate's own loss.
    Ok((loss, converged))
}

/// A robust loss refines the L2 polish: refused with the L1 cost or without the polish.
fn check_robust(settings: &Settings) -> Result<()> {
    match settings.robust {
        Some(r) if settings.loss != Loss::L2 || !settings.polish => Err(Error::invalid(
            "robust",
            format!("{:?} with loss=\"l1\" or polish=False", r.name),
            "None, or a robust loss with loss=\"l2\" and polish=True (it refines the L2 polish)",
        )),
        _ => Ok(()),
    }
}

/// Largest |K2_j| g / |K_j|: the second-order term's share of the output at 1 g.
pub const MAX_NONLINEARITY: f64 = 1e-2;

/// Refuses a fit whose second-order terms make more than 1 % of the output at 1 g: what a
/// degenerate design (all positions in one plane, say) produces from a crude preset, by
/// explaining the unseen axis with a tiny gain and a huge K2.
fn check_plausible(theta: &[f64; N_PARAMS], g: f64) -> Result<()> {
    for j in 0..3 {
        let share = theta[12 + j].abs() * g / theta[j].abs();
        if share > MAX_NONLINEARITY {
            return Err(Error::invalid(
                "raw",
                format!(
                    "data whose fit needs {} = {:.3e} ({:.1} % of the output at 1 g)",
                    crate::model::NAMES[12 + j],
                    theta[12 + j],
                    100.0 * share
                ),
                "positions spread over the sphere (with all positions in one plane an axis is \
                 unobservable); or fix the K2 terms",
            ));
        }
    }
    Ok(())
}

impl Procedure {
    /// The procedure's name: "joint" or "staged".
    pub fn name(self) -> &'static str {
        match self {
            Procedure::Joint => "joint",
            Procedure::Staged => "staged",
        }
    }
}

struct Run<'a, 'b> {
    fit: &'a Fit<'a>,
    settings: &'a Settings<'b>,
    observer: &'a mut dyn StageObserver,
    cancel: &'a AtomicBool,
    stages: Vec<Stage>,
    nit: usize,
    nfev: usize,
    stopped: bool,
    /// The first search that ended on its `max_iter` (scipy: not a success on its own).
    capped: Option<String>,
}

impl Run<'_, '_> {
    /// One optimizer run over the coordinates `active`, the others held at `z`.
    fn search(
        &mut self,
        name: String,
        z: &mut [f64],
        active: Vec<usize>,
        scale: Option<&[f64]>,
    ) -> Result<()> {
        let x0: Vec<f64> = active.iter().map(|&c| z[c]).collect();
        let mut space = SearchSpace::new(&x0)?;
        if let Some(scale) = scale {
            space = space.with_scale(scale)?;
        }
        let mut objective = CostObjective {
            fit: self.fit.clone(),
            loss: self.settings.loss,
            active: active.clone(),
            z: z.to_vec(),
            cache: Default::default(),
            cancel: self.cancel,
        };
        let seed = stage_seed(self.settings.seed, self.stages.len() as u64);
        let mut tagged = Tagged {
            stage: &name,
            inner: &mut *self.observer,
            stopped: false,
        };
        let found = minimize(
            self.settings.optimizer,
            &space,
            &mut objective,
            &mut tagged,
            None,
            seed,
        )?;
        self.stopped |= tagged.stopped;
        if !found.termination.success() && self.capped.is_none() {
            self.capped = Some(name.clone());
        }
        for (&c, &x) in active.iter().zip(&found.x) {
            z[c] = x;
        }
        self.nit += found.nit;
        self.nfev += found.nfev;
        self.stages.push(Stage {
            name,
            history: found.history,
        });
        Ok(())
    }

    /// All coordinates at once, in units of how far the preset is from the data
    /// ([`Fit::search_scale`]: the Cramer-Rao-like scale at the preset times its RMS residual).
    fn joint(&mut self, z: &mut [f64]) -> Result<()> {
        let scale = self.fit.search_scale(z)?;
        let all = (0..z.len()).collect();
        self.search("joint".to_string(), z, all, Some(&scale))
    }

    /// Sec. 3.4: the four classes in turn, in the paper's own units, for the given rounds or
    /// until a round no longer lowers the cost.
    fn staged(&mut self, z: &mut [f64]) -> Result<()> {
        let rounds = self.settings.rounds.unwrap_or(MAX_ROUNDS);
        let mut last = self.fit.cost(z, self.settings.loss);
        for round in 1..=rounds {
            for group in Group::STAGES {
                let active = self.fit.basis.group_columns(group);
                if !active.is_empty() && !self.stopped {
                    self.search(format!("{}/{round}", group.name()), z, active, None)?;
                }
            }
            let now = self.fit.cost(z, self.settings.loss);
            let settled = now >= last * (1.0 - ROUND_GAIN);
            if self.stopped || (self.settings.rounds.is_none() && settled) {
                break;
            }
            last = now;
        }
        Ok(())
    }
}

/// A seed per optimizer run, derived from the calibration's seed (SplitMix64's finaliser).
fn stage_seed(seed: u64, index: u64) -> u64 {
    let mut x = seed.wrapping_add(index.wrapping_mul(0x9E37_79B9_7F4A_7C15));
    x = (x ^ (x >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    x = (x ^ (x >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    x ^ (x >> 31)
}

#[cfg(test)]
mod tests;
