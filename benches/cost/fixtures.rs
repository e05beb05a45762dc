//! What every benchmark shares: the simulated data, the true sensor and the preset, the
//! library's cost and the paper's staged settings.

use beetlecal::calib::{Gauge, Procedure, Settings};
use beetlecal::model::{self, Loss, Params, Sensor, SimulationSettings, N_PARAMS};
use beetlecal::optim::{Bsas, BsasSettings};

/// Table 1 of the paper (the simulation's true sensor), in Table 1 order.
pub const TRUE_THETA: [f64; N_PARAMS] = beetlecal::model::PAPER_TABLE_1;

/// The simulation's gravity: standard gravity (the core's).
pub const G: f64 = model::STANDARD_GRAVITY;

/// The "manufacturer's table" that the field calibration starts from (Sec. 4.1 presets the
/// parameters with the turntable calibration): Table 1 with the scale factors off by 5e-4 of
/// themselves, the biases by 5e-3 m/s^2, the misalignment halved and no K2. benchmarks/bench.py
/// uses the same preset (`manufacturer_preset`).
pub fn manufacturer_preset() -> [f64; N_PARAMS] {
    let mut p = TRUE_THETA;
    let signs = [1.0, -1.0, 1.0];
    for j in 0..3 {
        p[j] *= 1.0 + 5e-4 * signs[j];
        p[3 + j] += 5e-3 * signs[j];
        p[12 + j] = 0.0;
    }
    for s in &mut p[6..12] {
        *s *= 0.5;
    }
    p
}

/// The 24 positions of Sec. 3.3 (45 degrees) simulated with Table 1 and 10 micro-g of noise.
pub fn simulated_raw() -> Vec<f64> {
    let sensor = Sensor::new(Params(TRUE_THETA)).expect("Table 1 is a valid sensor");
    let directions = model::positions(45.0).expect("45 degrees gives 24 positions");
    let settings = SimulationSettings {
        g: G,
        noise: 10e-6,
        samples: 1,
        seed: 7,
    };
    model::simulate_static(&sensor, &directions, &settings).expect("valid simulation")
}

/// The library's L1 cost at theta, as `calib::Fit::cost` computes it.
pub fn library_cost(theta: &[f64; N_PARAMS], raw: &[f64]) -> f64 {
    Sensor::new(Params(*theta)).map_or(f64::INFINITY, |s| model::cost(&s, raw, G, Loss::L1))
}

/// Table 2's BSAS.
pub fn paper_bsas() -> Bsas {
    Bsas::new(BsasSettings::default()).expect("Table 2 settings are valid")
}

/// The paper's staged procedure: L1, rounds 1, no polish, preset gauge.
pub fn staged_settings<'a>(bsas: &'a Bsas, preset: &[f64; N_PARAMS], seed: u64) -> Settings<'a> {
    Settings {
        g: G,
        preset: Some(Params(*preset)),
        loss: Loss::L1,
        procedure: Procedure::Staged,
        gauge: Gauge::Preset,
        fixed: [false; N_PARAMS],
        optimizer: bsas,
        rounds: Some(1),
        polish: false,
        robust: None,
        seed,
    }
}
