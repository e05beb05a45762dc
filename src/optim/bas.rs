//! Beetle Antennae Search: Algorithm 1 of Sensors 2020, 20, 947 (after Jiang & Li,
//! arXiv:1710.10724, 2017).

use super::{swarm_moves, Algorithm, Objective, Rng, SearchSpace, State};
use crate::error::{Error, Result};

/// Settings of [`Bas`]; the defaults are the paper's Table 2 and Sec. 4.1.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BasSettings {
    /// Initial search step s (Eq. 5-6).
    pub step: f64,
    /// Step attenuation c_s in (0, 1) (Eq. 6).
    pub step_decay: f64,
    /// Initial antenna length (search distance) d (Eq. 2-4).
    pub antenna: f64,
    /// Antenna attenuation c_d in (0, 1) (Eq. 4).
    pub antenna_decay: f64,
    /// Step resolution s_0 of Eq. (6), added at every shrink.
    pub min_step: f64,
    /// Antenna resolution d_0 of Eq. (4), added at every shrink.
    pub min_antenna: f64,
    /// Iteration budget k_max.
    pub max_iter: usize,
}

impl Default for BasSettings {
    fn default() -> Self {
        BasSettings {
            step: 0.98,
            step_decay: 0.9,
            antenna: 2.0,
            antenna_decay: 0.9,
            min_step: 2.22e-16,
            min_antenna: 2.22e-16,
            max_iter: 300,
        }
    }
}

impl BasSettings {
    /// Checks every field, naming the first one out of its domain.
    pub fn validate(&self) -> Result<()> {
        positive("step", self.step)?;
        positive("antenna", self.antenna)?;
        decay("step_decay", self.step_decay)?;
        decay("antenna_decay", self.antenna_decay)?;
        non_negative("min_step", self.min_step)?;
        non_negative("min_antenna", self.min_antenna)
    }

    /// Eq. (4) and (6): d = c_d d + d_0, s = c_s s + s_0.
    pub(crate) fn shrink(&self, state: &mut State) {
        state.step = self.step_decay * state.step + self.min_step;
        state.antenna = self.antenna_decay * state.antenna + self.min_antenna;
    }

    /// The fixed points s_0/(1-c_s) and d_0/(1-c_d) of Eq. (6) and (4).
    pub fn resolutions(&self) -> (f64, f64) {
        (
            self.min_step / (1.0 - self.step_decay),
            self.min_antenna / (1.0 - self.antenna_decay),
        )
    }
}

fn positive(field: &str, v: f64) -> Result<()> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(Error::invalid(field, v, "a finite number > 0"))
    }
}

fn non_negative(field: &str, v: f64) -> Result<()> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(Error::invalid(field, v, "a finite number >= 0"))
    }
}

fn decay(field: &str, v: f64) -> Result<()> {
    if v > 0.0 && v < 1.0 {
        Ok(())
    } else {
        Err(Error::invalid(
            field,
            v,
            "a number in the open interval (0, 1)",
        ))
    }
}

/// Beetle Antennae Search (Algorithm 1): one beetle; every iteration it moves by Eq. (5),
/// whether or not the move improves, the best position seen is tracked, and step and antenna
/// shrink by Eq. (4) and (6). Three evaluations per iteration (two antennae, one position).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bas {
    settings: BasSettings,
}

impl Bas {
    /// A validated BAS.
    pub fn new(settings: BasSettings) -> Result<Self> {
        settings.validate()?;
        Ok(Bas { settings })
    }

    pub fn settings(&self) -> &BasSettings {
        &self.settings
    }
}

impl Algorithm for Bas {
    fn base(&self) -> &BasSettings {
        &self.settings
    }

    fn beetles(&self) -> usize {
        1
    }

    fn iterate(
        &self,
        state: &mut State,
        space: &SearchSpace,
        objective: &mut dyn Objective,
        rng: &mut Rng,
    ) -> Result<()> {
        let from = std::mem::take(&mut state.x);
        swarm_moves(&from, 1, state, space, objective, rng)?;
        state.x = from;
        state.x.copy_from_slice(&state.moves.positions);
        let fx = state.moves.values[0];
        if fx < state.best_f {
            state.best_f = fx;
            state.best_x.clone_from(&state.x);
        }
        self.settings.shrink(state);
        Ok(())
    }
}
