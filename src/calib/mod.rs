//! In-field calibration from static positions (Sensors 2020, 20, 947, Sec. 3.2-3.4): the paper's
//! staged procedure and a joint one, each searched by BAS or BSAS and then polished by a local
//! least-squares refinement, with the unobservable rotation of the frame held by a [`Gauge`].

mod basis;
mod fit;
mod l1;

pub use basis::{fixed_mask, Basis, Column, Gauge, Group, SYMMETRIC_PAIRS, TRIANGULAR_HELD};
pub(crate) use fit::{bounded_svd, normal_pseudo_inverse, scaled_pseudo_inverse, through_basis};
pub use fit::{
    levenberg_marquardt, levenberg_marquardt_cancellable, minimize_squares, CostObjective, Fit,
    LeastSquares, Linearize, Polished,
};
pub use l1::minimize_l1;

use crate::error::{Error, Result, Shown};
use crate::model::{check_rows, Loss, Params, N_PARAMS};
use crate::optim::{
    minimize, Algorithm, Bsas, BsasSettings, Control, Observer, Progress, SearchSpace,
};
use rayon::prelude::*;
use std::sync::atomic::{AtomicBool, Ordering};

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

/// Ends a run once the flag is set (another thread's Ctrl-C, say).
impl StageObserver for &AtomicBool {
    fn observe(&mut self, _: &str, _: &Progress) -> Result<Control> {
        if self.load(Ordering::Relaxed) {
            return Err(Error::NotConverged("cancelled".into()));
        }
        Ok(Control::Continue)
    }
}

/// [`calibrate`] on each data set of a batch (`raw` holds them one after the other, `rows`
/// rows each), data set i with `seeds[i]`, in parallel on `workers` threads (`None`: every
/// core). Each result is what `calibrate` gives that data set alone; setting `cancel` ends all
/// of them. An error is only for the thread pool.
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
        // Never more threads than data sets; 0 lets rayon use every core.
        .num_threads(workers.map_or(0, |w| w.min(sets).max(1)))
        .build()
        .map_err(|e| Error::NotConverged(format!("could not start the worker threads: {e}")))?;
    Ok(pool.install(|| {
        raw.par_chunks(per_set)
            .zip(seeds.par_iter())
            .map(|(set, &seed)| calibrate(set, &Settings { seed, ..*settings }, &mut &*cancel))
            .collect()
    }))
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

/// Calibrates from static raw means `raw` (row-major n x 3, pulses).
pub fn calibrate(
    raw: &[f64],
    settings: &Settings,
    observer: &mut dyn StageObserver,
) -> Result<Calibration> {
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
    let fit = Fit {
        raw,
        g: settings.g,
        theta0: preset.0,
        basis: &basis,
    };
    // The coordinates the data can see: the gauge's own, or the preset gauge's for "free".
    let observable = Basis::new(settings.gauge.observable(), &settings.fixed);
    Fit {
        basis: &observable,
        ..fit.clone()
    }
    .check_observable(&vec![0.0; observable.len()])?;
    let mut z = vec![0.0; basis.len()];
    if !fit.cost(&z, settings.loss).is_finite() {
        // Names the first row the preset cannot invert.
        crate::model::residuals(&crate::model::Sensor::new(preset)?, raw, settings.g)?;
    }
    let mut run = Run {
        fit: &fit,
        settings,
        observer,
        stages: Vec::new(),
        nit: 0,
        nfev: 0,
        stopped: false,
    };
    match settings.procedure {
        Procedure::Joint => run.joint(&mut z)?,
        Procedure::Staged => run.staged(&mut z)?,
    }
    let mut message = format!("{} search done", settings.procedure.name());
    // The polish moves only what the data can see, from where the search ended: under the
    // free gauge the search's rotation is kept rather than left to drift along a valley that
    // only K2 (at the 1e-5 level) constrains.
    let refined = Fit {
        theta0: fit.theta(&z),
        basis: &observable,
        ..fit.clone()
    };
    let mut w = vec![0.0; observable.len()];
    if settings.polish && !run.stopped {
        run.nfev += polish(&refined, settings.loss, &mut w)?;
        message.push_str(", polished by least squares");
    }
    if run.stopped {
        message = "stopped by the callback (StopIteration)".to_string();
    }
    let theta = refined.theta(&w);
    // One Jacobian at the estimate for both the observability check and the error bars.
    let (_, jz) = refined.linearize(&w)?;
    refined.check_observable_with(&w, jz.clone())?;
    let unit_covariance = refined.unit_covariance(&jz);
    if settings.polish && !run.stopped {
        // A degenerate design shows as an absurd optimum; a search that was not polished
        // may simply have stopped far from it.
        check_plausible(&theta, settings.g)?;
    }
    let sensor = crate::model::Sensor::new(Params(theta))?;
    let residuals = crate::model::residuals(&sensor, raw, settings.g)?;
    Ok(Calibration {
        theta,
        preset: preset.0,
        // The cost's own sum of the residuals' terms (the model's tests hold the two equal).
        cost: crate::model::total_cost(&residuals, settings.loss),
        residuals,
        basis: observable,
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
fn polish(fit: &Fit, loss: Loss, z: &mut [f64]) -> Result<usize> {
    let mut nfev = 0;
    let start = z.to_vec();
    levenberg_marquardt(fit, z, &mut nfev)?;
    if loss == Loss::L1 {
        minimize_l1(fit, z, &mut nfev)?;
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
