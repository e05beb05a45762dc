//! The averaging factors m (tau = m tau0) of a request, exactly as allantools' `tau_generator`
//! makes them from `n` phase samples: "octave" 1, 2, 4, ... 2^floor(log2 n); "decade" 1, 2, 4,
//! 10, 20, 40, ... up to 4 10^floor(log10 n); "all" 1 .. n - 1; or given taus rounded to the
//! nearest m (half to even, as numpy), sorted and made unique. Factors outside 0 < m < n are
//! dropped, and so are those that leave a kind fewer than two terms (allantools
//! `remove_small_ns`).

use super::Kind;
use crate::error::{Error, Result, Shown};

/// What taus are asked for.
#[derive(Debug, Clone, PartialEq)]
pub enum TauSpec {
    Octave,
    Decade,
    All,
    /// Taus in seconds.
    Values(Vec<f64>),
}

impl TauSpec {
    pub fn parse(name: &str) -> Result<Self> {
        match name {
            "octave" => Ok(TauSpec::Octave),
            "decade" => Ok(TauSpec::Decade),
            "all" => Ok(TauSpec::All),
            other => Err(Error::invalid(
                "taus",
                format!("{other:?}"),
                "\"octave\", \"decade\", \"all\" or an array of taus in seconds",
            )),
        }
    }
}

/// The taus of the request in seconds, before rounding to factors (allantools' formulas).
fn requested_taus(spec: &TauSpec, n: usize, rate_hz: f64) -> Vec<f64> {
    let tau0 = 1.0 / rate_hz;
    match spec {
        TauSpec::Octave => {
            let max_k = (n as f64).log2().floor() as i32;
            (0..=max_k).map(|k| tau0 * 2f64.powi(k)).collect()
        }
        TauSpec::Decade => {
            let max_k = (n as f64).log10().floor() as i32;
            (0..=max_k)
                .flat_map(|k| [1.0, 2.0, 4.0].map(|f| f * tau0 * 10f64.powi(k)))
                .collect()
        }
        TauSpec::All => (1..=n).map(|m| tau0 * m as f64).collect(),
        TauSpec::Values(taus) => taus.clone(),
    }
}

/// The number of terms of `kind`'s sum at factor m from n phase samples (allantools' `ns`).
pub fn term_count(kind: Kind, n: usize, m: usize) -> usize {
    match kind {
        Kind::Overlapping => n.saturating_sub(2 * m),
        Kind::Hadamard => n.saturating_sub(3 * m),
        Kind::Modified => n.checked_sub(3 * m).map_or(0, |e| e + 1),
        Kind::Total => n.saturating_sub(2),
    }
}

/// The averaging factors of `spec` for `kind` from `n` phase samples at `rate_hz`. Given taus
/// must all be usable (a tau the data cannot reach is an error, not dropped silently).
pub fn averaging_factors(spec: &TauSpec, kind: Kind, n: usize, rate_hz: f64) -> Result<Vec<usize>> {
    let usable = |m: f64| m > 0.0 && m < n as f64 && term_count(kind, n, m as usize) > 1;
    let mut factors = Vec::new();
    for tau in requested_taus(spec, n, rate_hz) {
        let m = (tau * rate_hz).round_ties_even();
        if usable(m) {
            factors.push(m as usize);
        } else if matches!(spec, TauSpec::Values(_)) {
            return Err(too_long(tau, kind, n, rate_hz));
        }
    }
    factors.sort_unstable();
    factors.dedup();
    if factors.is_empty() {
        return Err(Error::invalid(
            "x",
            format!("{n} phase samples"),
            "enough samples for at least one tau",
        ));
    }
    Ok(factors)
}

fn too_long(tau: f64, kind: Kind, n: usize, rate_hz: f64) -> Error {
    let largest = (1..n)
        .rev()
        .find(|&m| term_count(kind, n, m) > 1)
        .unwrap_or(0);
    Error::invalid(
        "taus",
        format!("tau {} s", tau.shown()),
        format!(
            "taus between {} s and {} s (the {} deviation of {n} phase samples at {} Hz)",
            (1.0 / rate_hz).shown(),
            (largest as f64 / rate_hz).shown(),
            kind.name(),
            rate_hz.shown()
        ),
    )
}
