//! Beetle Antennae Search (BAS) and Beetle Swarm Antenna Search (BSAS), as described in Sec. 2
//! and Algorithms 1-2 of Sensors 2020, 20, 947, after Jiang & Li (BAS, arXiv:1710.10724, 2017)
//! and Wang & Chen (BSAS, arXiv:1807.10470, 2018).
//!
//! A solver is a small state machine: [`Algorithm::iterate`] advances a [`State`] by one
//! iteration; [`minimize`] drives it, records the history, consults the [`Observer`] and decides
//! the [`Termination`].

mod bas;
mod bsas;
mod space;

pub use bas::{Bas, BasSettings};
pub use bsas::{Bsas, BsasSettings, MAX_BEETLES};
pub use space::SearchSpace;

use crate::error::{try_grow, Error, Result};
use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};
use rand_xoshiro::Xoshiro256PlusPlus;

/// The generator of every random draw of the optimizers: portable and seeded from a `u64`.
pub type Rng = Xoshiro256PlusPlus;

/// A function to minimise, evaluated on a batch of points at a time.
pub trait Objective {
    /// Writes f(p) into `values[i]` for each point p = `points[i*dim..(i+1)*dim]`.
    fn evaluate(&mut self, points: &[f64], dim: usize, values: &mut [f64]) -> Result<()>;
}

/// Any `FnMut(&[f64]) -> f64` is an objective evaluated one point at a time.
pub struct FnObjective<F>(pub F);

impl<F: FnMut(&[f64]) -> f64> Objective for FnObjective<F> {
    fn evaluate(&mut self, points: &[f64], dim: usize, values: &mut [f64]) -> Result<()> {
        for (p, v) in points.chunks_exact(dim).zip(values.iter_mut()) {
            *v = (self.0)(p);
        }
        Ok(())
    }
}

/// What an [`Observer`] sees after each iteration.
#[derive(Debug, Clone, Copy)]
pub struct Progress<'a> {
    /// Iterations done (k).
    pub nit: usize,
    /// Best position so far (x_best).
    pub x: &'a [f64],
    /// Best cost so far (f_best).
    pub fun: f64,
    /// Objective evaluations so far.
    pub nfev: usize,
    /// Current step size (s^k).
    pub step: f64,
    /// Current antenna length (d^k).
    pub antenna: f64,
}

/// An observer's verdict after an iteration.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Control {
    Continue,
    /// End the run cleanly, as a success.
    Stop,
}

/// Watches a run after each iteration; may stop it ([`Control::Stop`]) or abort it with an error
/// (a Python exception, a Ctrl-C).
pub trait Observer {
    fn observe(&mut self, progress: &Progress) -> Result<Control>;
}

/// The silent observer.
impl Observer for () {
    fn observe(&mut self, _: &Progress) -> Result<Control> {
        Ok(Control::Continue)
    }
}

/// Why a run ended, with scipy's convention (`differential_evolution`, `minimize`): a run that
/// only used up its budget is not a success; a target reached, step and antenna at their
/// resolution, or the observer's stop are. BAS and BSAS have no evaluation budget of their own:
/// their evaluations are fixed by k_max (1 + 3m per iteration), so k_max is the only cap.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Termination {
    /// k_max iterations were done without another reason to stop: not a success.
    MaxIterations,
    /// The best cost reached the requested target.
    TargetReached,
    /// Step and antenna shrank to their resolutions s_0/(1-c_s), d_0/(1-c_d): no move can change x.
    StepConverged,
    /// The observer asked to stop (in Python: the callback raised `StopIteration`).
    Stopped,
}

impl Termination {
    /// Every termination, in the order of their status codes.
    pub const ALL: [Termination; 4] = [
        Termination::MaxIterations,
        Termination::TargetReached,
        Termination::StepConverged,
        Termination::Stopped,
    ];

    /// The status code of `OptimizeResult.status`.
    pub fn status(self) -> i32 {
        match self {
            Termination::MaxIterations => 1,
            Termination::TargetReached => 2,
            Termination::StepConverged => 3,
            Termination::Stopped => 4,
        }
    }

    /// `OptimizeResult.success`: false only when the iteration budget ended the run.
    pub fn success(self) -> bool {
        self != Termination::MaxIterations
    }

    /// The name of the status (`beetlecal.Status` members).
    pub fn name(self) -> &'static str {
        match self {
            Termination::MaxIterations => "MAX_ITERATIONS",
            Termination::TargetReached => "TARGET_REACHED",
            Termination::StepConverged => "STEP_CONVERGED",
            Termination::Stopped => "STOPPED",
        }
    }

    /// A sentence for `OptimizeResult.message`.
    pub fn message(self) -> &'static str {
        match self {
            Termination::MaxIterations => {
                "maximum number of iterations reached (max_iter) before any other stop"
            }
            Termination::TargetReached => "target cost reached",
            Termination::StepConverged => "step and antenna reached their minimum resolution",
            Termination::Stopped => "stopped by the callback (StopIteration)",
        }
    }
}

/// The most values (beetles x coordinates) one iteration's swarm may hold: its 2m antennae of
/// n coordinates are in memory at once (2 x 8 x 10^8 bytes = 1.6 GB at the limit).
pub const MAX_SWARM_VALUES: usize = 100_000_000;

/// The state an [`Algorithm`] advances, one iteration at a time.
#[derive(Debug, Clone)]
pub struct State {
    /// BAS's beetle x^k (BSAS moves from x_best: its x stays the start).
    pub x: Vec<f64>,
    /// x_best.
    pub best_x: Vec<f64>,
    /// f_best.
    pub best_f: f64,
    /// Step size s^k (Eq. 6), in units of the search space's scale.
    pub step: f64,
    /// Antenna length d^k (Eq. 4), in units of the search space's scale.
    pub antenna: f64,
    /// Failed searches in a row since the step last shrank (BSAS's counter against n_st).
    pub failures: usize,
    /// Objective evaluations so far.
    pub nfev: usize,
    /// The last iteration's moves, whose buffers the next iteration reuses.
    pub(crate) moves: Moves,
}

/// One of the two beetle algorithms.
pub trait Algorithm: Sync {
    /// The settings both share: k_max, s, d, their decays and resolutions (Table 2).
    fn base(&self) -> &BasSettings;
    /// Beetles per iteration (m; 1 for BAS).
    fn beetles(&self) -> usize;
    /// One iteration: moves `state`, updates its best, step and antenna.
    fn iterate(
        &self,
        state: &mut State,
        space: &SearchSpace,
        objective: &mut dyn Objective,
        rng: &mut Rng,
    ) -> Result<()>;
}

/// The outcome of [`minimize`].
#[derive(Debug, Clone)]
pub struct Minimum {
    /// x_best.
    pub x: Vec<f64>,
    /// f_best.
    pub fun: f64,
    /// Iterations done.
    pub nit: usize,
    /// Objective evaluations, antennae included.
    pub nfev: usize,
    pub termination: Termination,
    /// f_best after each iteration, f(x0) first: `nit + 1` values.
    pub history: Vec<f64>,
}

/// Minimises `objective` over `space` with `algorithm`, from `space.x0`, seeded by `seed`.
///
/// A non-finite f(x0) is an [`Error::InvalidArgument`]; a non-finite value anywhere else counts
/// as worse than every finite one.
pub fn minimize(
    algorithm: &dyn Algorithm,
    space: &SearchSpace,
    objective: &mut dyn Objective,
    observer: &mut dyn Observer,
    target: Option<f64>,
    seed: u64,
) -> Result<Minimum> {
    check_swarm_size(algorithm.beetles(), space.x0().len())?;
    let mut rng = Rng::seed_from_u64(seed);
    let mut state = initial_state(algorithm, space, objective)?;
    let mut history = vec![state.best_f];
    let reached = |f: f64| target.is_some_and(|t| f <= t);
    let (step_floor, antenna_floor) = algorithm.base().resolutions();
    let mut termination = Termination::MaxIterations;
    if reached(state.best_f) {
        termination = Termination::TargetReached;
    }
    while termination == Termination::MaxIterations && history.len() <= algorithm.base().max_iter {
        algorithm.iterate(&mut state, space, objective, &mut rng)?;
        history.push(state.best_f);
        let progress = Progress {
            nit: history.len() - 1,
            x: &state.best_x,
            fun: state.best_f,
            nfev: state.nfev,
            step: state.step,
            antenna: state.antenna,
        };
        if observer.observe(&progress)? == Control::Stop {
            termination = Termination::Stopped;
        } else if reached(state.best_f) {
            termination = Termination::TargetReached;
        } else if state.step <= 2.0 * step_floor && state.antenna <= 2.0 * antenna_floor {
            termination = Termination::StepConverged;
        }
    }
    Ok(Minimum {
        x: state.best_x,
        fun: state.best_f,
        nit: history.len() - 1,
        nfev: state.nfev,
        termination,
        history,
    })
}

/// Refuses a swarm whose buffers (beetles x coordinates values, twice for the antennae) exceed
/// [`MAX_SWARM_VALUES`], before anything is allocated.
pub fn check_swarm_size(beetles: usize, dim: usize) -> Result<()> {
    match beetles.checked_mul(dim) {
        Some(values) if values <= MAX_SWARM_VALUES => Ok(()),
        _ => Err(Error::invalid(
            "beetles",
            format!("{beetles} beetles x {dim} coordinates of x0"),
            format!("beetles * len(x0) <= {MAX_SWARM_VALUES} (the swarm's antennae are held in memory at once)"),
        )),
    }
}

fn initial_state(
    algorithm: &dyn Algorithm,
    space: &SearchSpace,
    objective: &mut dyn Objective,
) -> Result<State> {
    let x0 = space.x0().to_vec();
    let mut f0 = [0.0];
    objective.evaluate(&x0, x0.len(), &mut f0)?;
    if !f0[0].is_finite() {
        return Err(Error::invalid(
            "fun(x0)",
            f0[0],
            "a finite value at the start point x0",
        ));
    }
    let base = algorithm.base();
    let (step, antenna) = (base.step, base.antenna);
    Ok(State {
        x: x0.clone(),
        best_x: x0,
        best_f: f0[0],
        step,
        antenna,
        failures: 0,
        nfev: 1,
        moves: Moves::default(),
    })
}

/// Where a swarm of beetles that started from one position went in one iteration, and the
/// buffers that got them there (kept in [`State`] so that no iteration allocates).
#[derive(Debug, Clone, Default)]
pub(crate) struct Moves {
    /// Row-major unit directions, one row per beetle.
    directions: Vec<f64>,
    /// Row-major antenna positions x - d dir, x + d dir, two rows per beetle.
    antennae: Vec<f64>,
    /// f at the antennae, non-finite values replaced by +inf.
    smells: Vec<f64>,
    /// Row-major new positions x_i^k, one row per beetle.
    pub positions: Vec<f64>,
    /// f(x_i^k), non-finite values replaced by +inf.
    pub values: Vec<f64>,
}

/// Eq. (1)-(3), (5) and (7): each of `beetles` beetles draws a direction uniform on the sphere,
/// smells at x +- d*dir, and steps s*dir towards the lower of the two (no move when they are
/// equal), x being `from`. The antennae of all beetles are evaluated in one batch, the new
/// positions in a second; both land in `state.moves`.
fn swarm_moves(
    from: &[f64],
    beetles: usize,
    state: &mut State,
    space: &SearchSpace,
    objective: &mut dyn Objective,
    rng: &mut Rng,
) -> Result<()> {
    let n = from.len();
    let moves = &mut state.moves;
    random_directions_into(&mut moves.directions, beetles, n, rng)?;
    try_grow(
        &mut moves.antennae,
        2 * beetles * n,
        0.0,
        "the swarm's antennae",
    )?;
    for (b, dir) in moves.directions.chunks_exact(n).enumerate() {
        let (left, right) = moves.antennae[2 * b * n..2 * (b + 1) * n].split_at_mut(n);
        space.offset_into(from, dir, -state.antenna, left);
        space.offset_into(from, dir, state.antenna, right);
    }
    evaluate_sanitized(
        objective,
        &moves.antennae,
        n,
        &mut moves.smells,
        &mut state.nfev,
    )?;
    try_grow(
        &mut moves.positions,
        beetles * n,
        0.0,
        "the swarm's positions",
    )?;
    for (b, dir) in moves.directions.chunks_exact(n).enumerate() {
        let (f_left, f_right) = (moves.smells[2 * b], moves.smells[2 * b + 1]);
        let sign = if f_right < f_left {
            1.0
        } else if f_left < f_right {
            -1.0
        } else {
            0.0
        };
        space.offset_into(
            from,
            dir,
            sign * state.step,
            &mut moves.positions[b * n..(b + 1) * n],
        );
    }
    evaluate_sanitized(
        objective,
        &moves.positions,
        n,
        &mut moves.values,
        &mut state.nfev,
    )
}

/// f at each row of `points` into `values` (resized), non-finite values replaced by +inf.
fn evaluate_sanitized(
    objective: &mut dyn Objective,
    points: &[f64],
    dim: usize,
    values: &mut Vec<f64>,
    nfev: &mut usize,
) -> Result<()> {
    try_grow(values, points.len() / dim, 0.0, "the swarm's values")?;
    objective.evaluate(points, dim, values)?;
    *nfev += values.len();
    for v in values.iter_mut().filter(|v| !v.is_finite()) {
        *v = f64::INFINITY;
    }
    Ok(())
}

/// Eq. (1): `count` directions rnd(n,1)/||rnd(n,1)|| with Gaussian rnd, hence uniform on the sphere.
#[cfg(test)]
fn random_directions(count: usize, n: usize, rng: &mut Rng) -> Vec<f64> {
    let mut dirs = Vec::new();
    random_directions_into(&mut dirs, count, n, rng).unwrap();
    dirs
}

/// Eq. (1) into `dirs` (resized to count x n, row-major).
fn random_directions_into(
    dirs: &mut Vec<f64>,
    count: usize,
    n: usize,
    rng: &mut Rng,
) -> Result<()> {
    try_grow(dirs, count * n, 0.0, "the swarm's directions")?;
    for dir in dirs.chunks_exact_mut(n) {
        loop {
            dir.iter_mut().for_each(|d| *d = StandardNormal.sample(rng));
            let norm = dir.iter().map(|d| d * d).sum::<f64>().sqrt();
            if norm > 0.0 {
                dir.iter_mut().for_each(|d| *d /= norm);
                break;
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests;
