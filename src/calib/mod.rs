//! In-field calibration from static positions (Sensors 2020, 20, 947, Sec. 3.2-3.4): the paper's
//! staged procedure and a joint one, each searched by BAS or BSAS and then polished by a local
//! least-squares refinement, with the unobservable rotation of the frame held by a [`Gauge`].

mod basis;
mod blocks;
mod fit;
mod l1;

pub use basis::{fixed_mask, Basis, Column, Gauge, Group, SYMMETRIC_PAIRS, TRIANGULAR_HELD};
pub(crate) use fit::{bounded_svd, normal_pseudo_inverse, scaled_pseudo_inverse, through_basis};
pub use fit::{
    levenberg_marquardt, levenberg_marquardt_cancellable, minimize_squares, CostObjective, Fit,
    LeastSquares, Linearize, Polished,
};
pub use l1::minimize_l1;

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
    pub fn parse(name: &str) -> Result<Self> {
        match name {
            "joint" => Ok(Procedure::Joint),
            "staged" => Ok(Procedure::Staged),
            other => Err(Error::invalid(
                "procedure",
                format!("{other:?}"),
                "\"joint\" or \"staged\"",
            )),
        }
    }
}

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
    pub stages: Vec<Stage>,
    pub nit: usize,
    pub nfev: usize,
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
    if polished {
        run.nfev += polish(&refined, settings.loss, &mut w, cancel)?;
    }
    conclude(&refined, &w, preset, settings, polished, run)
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
    polished: bool,
    run: Run,
) -> Result<Calibration> {
    let mut message = format!("{} search done", settings.procedure.name());
    if polished {
        message.push_str(", polished by least squares");
    }
    if run.stopped {
        message = "stopped by the callback (StopIteration)".to_string();
    }
    let theta = refined.theta(w);
    let (_, jz) = refined.linearize(w)?;
    // The covariance first: the check then takes the Jacobian (no copy of n x p values).
    let unit_covariance = refined.unit_covariance(&jz)?;
    refined.check_observable_with(w, jz)?;
    if polished {
        // A degenerate design shows as an absurd optimum; a search that was not polished
        // may simply have stopped far from it.
        check_plausible(&theta, settings.g)?;
    }
    let sensor = crate::model::Sensor::new(Params(theta))?;
    let residuals =
        crate::model::residuals_cancellable(&sensor, refined.raw, settings.g, refined.cancel)?;
    Ok(Calibration {
        theta,
        preset: preset.0,
        // The cost's own sum of the residuals' terms (the model's tests hold the two equal).
        cost: crate::model::total_cost(&residuals, settings.loss),
        residuals,
        basis: refined.basis.clone(),
        unit_covariance,
        stages: run.stages,
        nit: run.nit,
        nfev: run.nfev,
        message,
        stopped: run.stopped,
    })
}

/// The local refinement: Levenberg-Marquardt for L2; for L1, L2 first and then successive
/// linear programs, keeping whichever point has the lowest L1 cost (the start included).
/// Returns the evaluations spent.
fn polish(fit: &Fit, loss: Loss, z: &mut [f64], cancel: &AtomicBool) -> Result<usize> {
    let mut nfev = 0;
    let start = z.to_vec();
    levenberg_marquardt(fit, z, &mut nfev, cancel)?;
    if loss == Loss::L1 {
        minimize_l1(fit, z, &mut nfev, cancel)?;
        if fit.cost(&start, Loss::L1) < fit.cost(z, Loss::L1) {
            z.copy_from_slice(&start);
        }
    }
    Ok(nfev)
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
    fn name(self) -> &'static str {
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
