//! A generator of rate samples with the IEEE 952 noise terms (see `model`), for tests:
//!
//! y(k) = (e(k+1) - e(k)) / tau0 + N sqrt(rate) w(k) + f(k) + b(k) + R k tau0
//!
//! - quantization Q: e white with standard deviation Q (Allan variance 3 Q^2 / tau^2 exactly);
//! - white noise N: w standard normal (N^2 / tau exactly);
//! - bias instability B: f, flicker noise of two-sided spectrum B^2 / (2 pi f) (IEEE 952's
//!   convention: its spectra are two-sided, so N^2 / tau is white noise of two-sided density
//!   N^2), i.e. one-sided B^2 / (pi f), approximated by a sum of first-order Gauss-Markov
//!   processes with correlation times 3 per decade from tau0 to ten times the record, each of
//!   variance s^2 = B^2 ln(r) / pi (r their ratio): the one-sided sum Sum 4 s^2 T / (1 + (2 pi f
//!   T)^2) ~ (4 s^2 / ln r) Int dT / (1 + (2 pi f T)^2) = s^2 / (f ln r) = B^2 / (pi f) between
//!   the corners;
//! - rate random walk K: b(k+1) = b(k) + K sqrt(tau0) w'(k) (K^2 tau / 3 for m >> 1);
//! - ramp R: R t.
//!
//! Every column draws from its own stream of Xoshiro256PlusPlus (seeded from `seed`, then
//! jumped 2^128 steps per column), so a column does not depend on how many there are.

use crate::error::{try_filled, try_with_capacity, Error, Result};
use crate::optim::Rng;
use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};
use rayon::prelude::*;

/// Correlation times of the flicker approximation per decade.
const FLICKER_POLES_PER_DECADE: f64 = 3.0;

/// The noise terms to simulate (units as in `model`); zero leaves a term out.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct NoiseSpec {
    pub quantization: f64,
    pub white: f64,
    pub bias_instability: f64,
    pub random_walk: f64,
    pub ramp: f64,
}

impl NoiseSpec {
    fn check(&self) -> Result<()> {
        let named = [
            ("quantization", self.quantization),
            ("white", self.white),
            ("bias_instability", self.bias_instability),
            ("random_walk", self.random_walk),
            ("ramp", self.ramp),
        ];
        for (name, v) in named {
            if !(v.is_finite() && v >= 0.0) {
                return Err(Error::invalid(name, v, "a finite coefficient >= 0"));
            }
        }
        Ok(())
    }
}

/// Flicker as a bank of Gauss-Markov processes g <- phi g + sqrt(1 - phi^2) s w.
struct Flicker {
    state: Vec<f64>,
    phi: Vec<f64>,
    drive: Vec<f64>,
}

impl Flicker {
    fn new(b: f64, tau0: f64, record: f64, rng: &mut Rng) -> Self {
        let ratio = 10f64.powf(1.0 / FLICKER_POLES_PER_DECADE);
        let decades = (10.0 * record / tau0).log10().max(1.0);
        let poles = (decades * FLICKER_POLES_PER_DECADE).ceil() as usize + 1;
        let s = b * (ratio.ln() / std::f64::consts::PI).sqrt();
        let times = (0..poles).map(|k| tau0 * ratio.powi(k as i32));
        let phi: Vec<f64> = if b > 0.0 {
            times.map(|t| (-tau0 / t).exp()).collect()
        } else {
            Vec::new()
        };
        let drive = phi.iter().map(|p| s * (1.0 - p * p).sqrt()).collect();
        let state = phi.iter().map(|_| s * normal(rng)).collect();
        Flicker { state, phi, drive }
    }

    fn next(&mut self, rng: &mut Rng) -> f64 {
        let mut total = 0.0;
        for ((g, phi), drive) in self.state.iter_mut().zip(&self.phi).zip(&self.drive) {
            *g = phi * *g + drive * normal(rng);
            total += *g;
        }
        total
    }
}

fn normal(rng: &mut Rng) -> f64 {
    StandardNormal.sample(rng)
}

fn column(n: usize, rate_hz: f64, spec: &NoiseSpec, mut rng: Rng) -> Vec<f64> {
    let tau0 = 1.0 / rate_hz;
    let mut flicker = Flicker::new(spec.bias_instability, tau0, n as f64 * tau0, &mut rng);
    let (white, walk_step) = (spec.white * rate_hz.sqrt(), spec.random_walk * tau0.sqrt());
    let (mut walk, mut e_prev) = (0.0, spec.quantization * normal(&mut rng));
    (0..n)
        .map(|k| {
            let e = spec.quantization * normal(&mut rng);
            let y = (e - e_prev) * rate_hz
                + white * normal(&mut rng)
                + flicker.next(&mut rng)
                + walk
                + spec.ramp * k as f64 * tau0;
            e_prev = e;
            walk += walk_step * normal(&mut rng);
            y
        })
        .collect()
}

/// `n` rate samples at `rate_hz` of `columns` independent columns with the noise of `spec`,
/// row-major (n, columns).
pub fn simulate_noise(
    n: usize,
    columns: usize,
    rate_hz: f64,
    spec: &NoiseSpec,
    seed: u64,
) -> Result<Vec<f64>> {
    spec.check()?;
    if !(rate_hz > 0.0 && rate_hz.is_finite()) {
        return Err(Error::invalid(
            "rate_hz",
            rate_hz,
            "a finite sample rate > 0 (Hz)",
        ));
    }
    if n == 0 || columns == 0 {
        return Err(Error::invalid(
            "n",
            n as u64,
            "at least one sample of at least one column",
        ));
    }
    // Sizes checked and the output allocated fallibly before any work: columns of 10^15 asked
    // for an impossible vector of generators (an abort, found by the `sizes` fuzz target).
    let total = n.checked_mul(columns).ok_or_else(|| {
        Error::invalid(
            "n",
            format!("{n} samples x {columns} columns"),
            "samples x columns that fit in memory",
        )
    })?;
    let mut out = try_filled(total, 0.0, "the simulated noise")?;
    let mut rngs = try_with_capacity(columns, "the simulated noise")?;
    let mut rng = Rng::seed_from_u64(seed);
    for _ in 0..columns {
        rngs.push(rng.clone());
        rng.jump();
    }
    let cols: Vec<Vec<f64>> = rngs
        .into_par_iter()
        .map(|r| column(n, rate_hz, spec, r))
        .collect();
    for (c, col) in cols.iter().enumerate() {
        for (r, v) in col.iter().enumerate() {
            out[r * columns + c] = *v;
        }
    }
    Ok(out)
}
