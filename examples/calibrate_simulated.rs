//! Calibrate a simulated accelerometer with the core API: the paper's 24 positions (Sec. 3.3)
//! simulated from its Table 1 sensor with 10 micro-g of noise, then the default calibration
//! (a joint BSAS search and a least-squares polish, the rotation of the frame held at the preset).
//!
//! ```text
//! cargo run --release --example calibrate_simulated
//! ```

use beetlecal::calib::{
    self, Gauge, Procedure, Settings, JOINT_SEARCH_ITERATIONS, SYMMETRIC_PAIRS,
};
use beetlecal::model::{self, Loss, Params, Sensor, SimulationSettings, NAMES, N_PARAMS};
use beetlecal::model::{PAPER_TABLE_1, STANDARD_GRAVITY};
use beetlecal::optim::{BasSettings, Bsas, BsasSettings};

fn main() -> beetlecal::Result<()> {
    let truth = Sensor::new(Params(PAPER_TABLE_1))?;
    let directions = model::positions(45.0)?;
    let simulation = SimulationSettings {
        g: STANDARD_GRAVITY,
        noise: 10e-6,
        samples: 1,
        seed: 7,
    };
    let raw = model::simulate_static(&truth, &directions, &simulation)?;

    // Table 2's BSAS with the joint procedure's shorter budget: the polish finishes the search.
    let base = BasSettings {
        max_iter: JOINT_SEARCH_ITERATIONS,
        ..BasSettings::default()
    };
    let bsas = Bsas::new(BsasSettings {
        base,
        ..BsasSettings::default()
    })?;
    // The start: a manufacturer's table a little off (without one, `preset: None` starts from an
    // axis-aligned ellipsoid with positive K, and finds a sensor with negative K as its mirror).
    let mut table = PAPER_TABLE_1;
    table[..3].iter_mut().for_each(|k| *k *= 1.001);
    let settings = Settings {
        g: STANDARD_GRAVITY,
        preset: Some(Params(table)),
        loss: Loss::L2,
        procedure: Procedure::Joint,
        gauge: Gauge::Preset,
        fixed: [false; N_PARAMS],
        optimizer: &bsas,
        rounds: None,
        polish: true,
        robust: None, // or calib::Robust::parse(Some("huber"), None)?: a robust polish
        seed: 1,
    };
    let cal = calib::calibrate(&raw, &settings, &mut ())?;
    println!(
        "{} (success {}, {} evaluations)",
        cal.message, cal.success, cal.nfev
    );
    for i in (0..6).chain(12..N_PARAMS) {
        println!(
            "{:6} truth {:>14.8e}  estimate {:>14.8e}",
            NAMES[i], PAPER_TABLE_1[i], cal.theta[i]
        );
    }
    // A single misalignment term depends on the gauge; the sums of the pairs are observable.
    for (i, j) in SYMMETRIC_PAIRS {
        let (truth, estimate) = (
            PAPER_TABLE_1[i] + PAPER_TABLE_1[j],
            cal.theta[i] + cal.theta[j],
        );
        println!(
            "{}+{} truth {truth:>14.8e}  estimate {estimate:>14.8e}",
            NAMES[i], NAMES[j]
        );
    }
    Ok(())
}
