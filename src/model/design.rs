//! The multi-position design of Sec. 3.3 (Fig. 1) and a simulator of static recordings.

use super::cost::{check_rows, row};
use super::sensor::Sensor;
use crate::error::{check_cancel, never_cancelled, try_with_capacity, Error, Result};
use crate::optim::Rng;
use nalgebra::Vector3;
use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};
use std::sync::atomic::AtomicBool;

/// Unit directions of the specific force (gravity reaction, "up") in the sensor frame for the
/// paper's scheme: three groups, each turning the sensor about one of its axes held horizontal,
/// in steps of `step_deg` from 0 to below 360 degrees. Row order: the group about x with rows
/// (0, cos t, sin t), then about y with (sin t, 0, cos t), then about z with (cos t, sin t, 0),
/// t = 0, step, 2 step, ... 24 rows for 45 degrees, 36 for 30 (Sec. 5.1). Row-major n x 3.
pub fn positions(step_deg: f64) -> Result<Vec<f64>> {
    let per_group = (360.0 / step_deg).round();
    if !(step_deg.is_finite() && (0.01..=180.0).contains(&step_deg))
        || (per_group * step_deg - 360.0).abs() > 1e-9
    {
        return Err(Error::invalid(
            "step_deg",
            step_deg,
            "a step in [0.01, 180] degrees that divides 360 (45 gives 24 positions, 30 gives 36)",
        ));
    }
    let mut rows = Vec::new();
    rows.try_reserve_exact(9 * per_group as usize)
        .map_err(|_| {
            Error::OutOfMemory(format!(
                "positions: could not allocate {} rows",
                3.0 * per_group
            ))
        })?;
    for axis in 0..3 {
        for k in 0..per_group as usize {
            let t = (k as f64 * step_deg).to_radians();
            let (c, s) = (clean(t.cos()), clean(t.sin()));
            let row = match axis {
                0 => [0.0, c, s],
                1 => [s, 0.0, c],
                _ => [c, s, 0.0],
            };
            rows.extend_from_slice(&row);
        }
    }
    Ok(rows)
}

fn clean(v: f64) -> f64 {
    if v.abs() < 1e-15 {
        0.0
    } else {
        v
    }
}

/// How [`simulate_static`] draws its data.
#[derive(Debug, Clone, Copy)]
pub struct SimulationSettings {
    /// Local gravity magnitude (m/s^2).
    pub g: f64,
    /// White noise of each axis, in units of g, added to the specific force of every sample
    /// (the paper's 10 micro-g).
    pub noise: f64,
    /// Noisy samples averaged per position (>= 1), as a static interval of a recording is.
    pub samples: usize,
    pub seed: u64,
}

/// The most samples per position [`simulate_static`] averages (it draws 3 normals per sample).
pub const MAX_SAMPLES: usize = 10_000_000;

/// Samples drawn between two looks at the cancel flag: about 0.1 ms of work.
const SAMPLES_PER_POLL: usize = 1024;

/// Raw outputs N (pulses, row-major n x 3) at the static positions `directions` (unit vectors,
/// any length is normalised away): each sample is forward(g u + noise g xi) with xi standard
/// normal per axis, and each row is the mean of `samples` samples.
pub fn simulate_static(
    sensor: &Sensor,
    directions: &[f64],
    settings: &SimulationSettings,
) -> Result<Vec<f64>> {
    simulate_static_cancellable(sensor, directions, settings, never_cancelled())
}

/// [`simulate_static`], ending with [`Error::Cancelled`] within [`SAMPLES_PER_POLL`] samples of
/// `cancel` being set.
pub fn simulate_static_cancellable(
    sensor: &Sensor,
    directions: &[f64],
    settings: &SimulationSettings,
    cancel: &AtomicBool,
) -> Result<Vec<f64>> {
    super::cost::check_g(settings.g)?;
    let n = check_rows("directions", directions)?;
    if !(settings.noise.is_finite() && settings.noise >= 0.0) {
        return Err(Error::invalid(
            "noise",
            settings.noise,
            "a finite noise >= 0 (units of g)",
        ));
    }
    if settings.samples == 0 || settings.samples > MAX_SAMPLES {
        return Err(Error::invalid(
            "samples",
            settings.samples,
            format!("an integer in [1, {MAX_SAMPLES}]"),
        ));
    }
    let mut rng = Rng::seed_from_u64(settings.seed);
    let sigma = settings.noise * settings.g;
    let mut raw = try_with_capacity(3 * n, "simulate_static's output")?;
    for i in 0..n {
        check_cancel(cancel)?;
        let u = row(directions, i);
        let norm = u.norm();
        if norm == 0.0 {
            return Err(Error::invalid(
                format!("directions[{i}]"),
                "a zero vector",
                "a direction",
            ));
        }
        let a = u * (settings.g / norm);
        let mut sum = Vector3::zeros();
        for k in 0..settings.samples {
            if k % SAMPLES_PER_POLL == SAMPLES_PER_POLL - 1 {
                check_cancel(cancel)?;
            }
            let xi = Vector3::from_fn(|_, _| StandardNormal.sample(&mut rng));
            sum += sensor.forward(&(a + xi * sigma));
        }
        let mean = sum / settings.samples as f64;
        if !mean.iter().all(|v| v.is_finite()) {
            return Err(Error::invalid(
                "g",
                settings.g,
                format!("a gravity and noise whose raw output is finite (row {i} overflowed)"),
            ));
        }
        raw.extend(mean.iter());
    }
    Ok(raw)
}
