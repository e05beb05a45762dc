//! Beetle Swarm Antenna Search: Algorithm 2 of Sensors 2020, 20, 947 (after Wang & Chen,
//! arXiv:1807.10470, 2018).

use super::{swarm_moves, Algorithm, BasSettings, Objective, Rng, SearchSpace, State};
use crate::error::{Error, Result};
use rand::RngExt;

/// The largest swarm accepted: its antennae are held in memory at once.
pub const MAX_BEETLES: usize = 1_000_000;

/// Settings of [`Bsas`]; the defaults are the paper's Table 2 and Sec. 4.1.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BsasSettings {
    /// Number of beetles m (>= 1).
    pub beetles: usize,
    /// Position-update probability p_pos: chance of taking the best improving beetle rather than
    /// a random improving one.
    pub p_pos: f64,
    /// Step-update probability p_st: chance that a failed search shrinks step and antenna.
    pub p_st: f64,
    /// Maximum number of failed searches n_st in a row before the shrink is forced.
    pub n_st: usize,
    /// Step, antenna, their decays and resolutions, and k_max, as for BAS.
    pub base: BasSettings,
}

impl Default for BsasSettings {
    fn default() -> Self {
        BsasSettings {
            beetles: 10,
            p_pos: 0.8,
            p_st: 0.8,
            n_st: 2,
            base: BasSettings::default(),
        }
    }
}

impl BsasSettings {
    /// Checks every field, naming the first one out of its domain.
    pub fn validate(&self) -> Result<()> {
        if self.beetles == 0 || self.beetles > MAX_BEETLES {
            return Err(Error::invalid(
                "beetles",
                self.beetles,
                format!("an integer in [1, {MAX_BEETLES}]"),
            ));
        }
        probability("p_pos", self.p_pos)?;
        probability("p_st", self.p_st)?;
        self.base.validate()
    }
}

fn probability(field: &str, p: f64) -> Result<()> {
    if (0.0..=1.0).contains(&p) {
        Ok(())
    } else {
        Err(Error::invalid(field, p, "a probability in [0, 1]"))
    }
}

/// Beetle Swarm Antenna Search (Algorithm 2).
///
/// Choices where the paper is ambiguous, each tested:
/// - every beetle starts each iteration from the current chosen position, which is always the
///   best found so far (a choice is only ever made among beetles that improved on it);
/// - if M >= 1 beetles improve on f_best, with probability p_pos the best of them is taken,
///   otherwise one of the M uniformly at random; step and antenna are kept;
/// - if none improves, the search failed: step and antenna shrink (Eq. 4, 6) with probability
///   p_st, or for certain when this is the (n_st+1)-th failure in a row without a shrink; the
///   counter restarts after every shrink and every success;
/// - 3m evaluations per iteration: 2m antennae in one batch, then the m new positions.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bsas {
    settings: BsasSettings,
}

impl Bsas {
    /// A validated BSAS.
    pub fn new(settings: BsasSettings) -> Result<Self> {
        settings.validate()?;
        Ok(Bsas { settings })
    }

    pub fn settings(&self) -> &BsasSettings {
        &self.settings
    }

    fn choose(&self, values: &[f64], best_f: f64, rng: &mut Rng) -> Option<usize> {
        let improving = || (0..values.len()).filter(move |&i| values[i] < best_f);
        let count = improving().count();
        if count == 0 {
            return None;
        }
        if rng.random::<f64>() < self.settings.p_pos {
            improving().min_by(|&a, &b| values[a].total_cmp(&values[b]))
        } else {
            improving().nth(rng.random_range(0..count))
        }
    }
}

impl Algorithm for Bsas {
    fn base(&self) -> &BasSettings {
        &self.settings.base
    }

    fn beetles(&self) -> usize {
        self.settings.beetles
    }

    fn iterate(
        &self,
        state: &mut State,
        space: &SearchSpace,
        objective: &mut dyn Objective,
        rng: &mut Rng,
    ) -> Result<()> {
        let n = state.x.len();
        let from = std::mem::take(&mut state.best_x);
        swarm_moves(&from, self.settings.beetles, state, space, objective, rng)?;
        state.best_x = from;
        let moves = &state.moves;
        match self.choose(&moves.values, state.best_f, rng) {
            Some(i) => {
                state
                    .best_x
                    .copy_from_slice(&moves.positions[i * n..(i + 1) * n]);
                state.best_f = moves.values[i];
                state.failures = 0;
            }
            None => {
                state.failures += 1;
                let draw: f64 = rng.random();
                if draw < self.settings.p_st || state.failures > self.settings.n_st {
                    self.settings.base.shrink(state);
                    state.failures = 0;
                }
            }
        }
        Ok(())
    }
}
