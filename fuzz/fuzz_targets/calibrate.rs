//! The accelerometer calibration on arbitrary static means and settings: an Ok answer with
//! finite parameters no worse than its preset, or an `InvalidArgument` / `NotConverged`. Never
//! a panic. Half the inputs are Table 1's sensor at fuzzed directions (so the search, the polish
//! and the error bars run), half are the fuzzer's own values.
#![no_main]

use arbitrary::Arbitrary;
use beetlecal::calib::{self, Gauge, Procedure, Settings};
use beetlecal::model::{self, Loss, Params, Sensor, SimulationSettings, N_PARAMS, PAPER_TABLE_1};
use beetlecal::optim::{Algorithm, Bas, BasSettings, Bsas, BsasSettings};
use beetlecal::Error;
use libfuzzer_sys::fuzz_target;

#[derive(Debug, Arbitrary)]
struct Input {
    values: Vec<f64>,
    simulated: bool,
    g: Option<f64>,
    preset: Option<[f64; N_PARAMS]>,
    l1: bool,
    staged: bool,
    gauge: u8,
    fixed: u16,
    swarm: bool,
    max_iter: u8,
    polish: bool,
    seed: u64,
}

fn raw(input: &Input) -> Vec<f64> {
    let values: Vec<f64> = input.values.iter().copied().take(3 * 64).collect();
    let values = &values[..values.len() / 3 * 3];
    if !input.simulated {
        return values.to_vec();
    }
    let sensor = Sensor::new(Params(PAPER_TABLE_1)).expect("Table 1 is valid");
    let settings = SimulationSettings { g: 9.80665, noise: 1e-5, samples: 1, seed: input.seed };
    model::simulate_static(&sensor, values, &settings).unwrap_or_default()
}

fuzz_target!(|input: Input| {
    let raw = raw(&input);
    let base = BasSettings { max_iter: usize::from(input.max_iter % 8), ..BasSettings::default() };
    let bas = Bas::new(base).expect("valid settings");
    let bsas = Bsas::new(BsasSettings { beetles: 3, base, ..BsasSettings::default() }).expect("valid settings");
    let optimizer: &dyn Algorithm = if input.swarm { &bsas } else { &bas };
    let mut fixed = [false; N_PARAMS];
    (0..N_PARAMS).for_each(|i| fixed[i] = input.fixed & (1 << i) != 0 && input.fixed & 0x8000 != 0);
    let settings = Settings {
        g: input.g.unwrap_or(9.80665),
        preset: input.preset.map(Params),
        loss: if input.l1 { Loss::L1 } else { Loss::L2 },
        procedure: if input.staged { Procedure::Staged } else { Procedure::Joint },
        gauge: [Gauge::Preset, Gauge::Triangular, Gauge::Free][usize::from(input.gauge % 3)],
        fixed,
        optimizer,
        rounds: Some(1),
        polish: input.polish,
        seed: input.seed,
    };
    match calib::calibrate(&raw, &settings, &mut ()) {
        Ok(c) => {
            assert!(c.theta.iter().all(|v| v.is_finite()), "theta {:?}", c.theta);
            assert!(c.cost.is_finite(), "cost {}", c.cost);
            let start = Sensor::new(Params(c.preset)).expect("the preset used is valid");
            let start_cost = model::cost(&start, &raw, settings.g, settings.loss);
            assert!(c.cost <= start_cost, "cost {} above the preset's {}", c.cost, start_cost);
        }
        Err(Error::InvalidArgument { .. } | Error::NotConverged(_)) => {}
        Err(e) => panic!("calibrate: {e:?}"),
    }
});
