//! Every size the core takes from its caller: position steps, samples, swarms (beetles x
//! coordinates), tables of noise samples (rows, columns and strides over a buffer), simulated
//! noise lengths. Whatever the numbers, the answer is a value or a named error, never a panic
//! and never an abort for memory: run with `-rss_limit_mb` (the default 2048) so that an
//! allocation the checks should have refused shows as a crash.
#![no_main]

use arbitrary::Arbitrary;
use beetlecal::error::never_cancelled;
use beetlecal::model::{self, Params, Sensor, SimulationSettings, PAPER_TABLE_1};
use beetlecal::noise::{self, NoiseSpec, Table, TauSpec};
use beetlecal::optim::{self, Algorithm, Bsas, BsasSettings, FnObjective, SearchSpace};
use beetlecal::Error;
use libfuzzer_sys::fuzz_target;

#[derive(Debug, Arbitrary)]
struct Sizes {
    step_deg: f64,
    directions: u8,
    samples: u32,
    beetles: u64,
    dim: u32,
    rows: usize,
    columns: usize,
    row_stride: usize,
    column_stride: usize,
    buffer: u16,
    taus: Vec<f64>,
    noise_n: u64,
    noise_columns: u64,
    rate_hz: f64,
}

/// A value or an error the binding turns into a named Python exception.
fn clean<T>(result: Result<T, Error>) -> Option<T> {
    match result {
        Ok(v) => Some(v),
        Err(Error::InvalidArgument { .. } | Error::OutOfMemory(_) | Error::NotConverged(_)) => None,
        Err(e) => panic!("unexpected error: {e:?}"),
    }
}

fn positions_and_simulation(s: &Sizes) {
    if let Some(rows) = clean(model::positions(s.step_deg)) {
        assert_eq!(rows.len() % 3, 0);
    }
    let sensor = Sensor::new(Params(PAPER_TABLE_1)).expect("Table 1 is valid");
    let directions: Vec<f64> = (0..3 * usize::from(s.directions))
        .map(|i| [1.0, -0.5, 0.25][i % 3])
        .collect();
    let settings = SimulationSettings {
        g: 9.80665,
        noise: 1e-5,
        // Samples are time, not memory: a few hundred keep a run short, and the cap beyond
        // MAX_SAMPLES is checked with the largest u32.
        samples: if s.samples > 1 << 31 { s.samples as usize * 8 } else { s.samples as usize % 300 },
        seed: 1,
    };
    if let Some(raw) = clean(model::simulate_static(&sensor, &directions, &settings)) {
        assert_eq!(raw.len(), directions.len());
    }
}

fn swarm(s: &Sizes) {
    let beetles = usize::try_from(s.beetles).unwrap_or(usize::MAX);
    let Some(bsas) = clean(Bsas::new(BsasSettings {
        beetles,
        base: optim::BasSettings { max_iter: 1, ..Default::default() },
        ..Default::default()
    })) else {
        return;
    };
    let dim = (s.dim as usize).min(1 << 20);
    if clean(optim::check_swarm_size(bsas.beetles(), dim)).is_none() {
        return;
    }
    if bsas.beetles().saturating_mul(dim) > 1 << 16 {
        return; // allowed, but too slow for a fuzzing run
    }
    let x0 = vec![0.5; dim.max(1)];
    let Some(space) = clean(SearchSpace::new(&x0)) else { return };
    let mut f = FnObjective(|x: &[f64]| x.iter().map(|v| v * v).sum::<f64>());
    let _ = clean(optim::minimize(&bsas, &space, &mut f, &mut (), None, 1));
}

fn table(s: &Sizes) {
    let buffer = vec![0.5f64; usize::from(s.buffer)];
    let Some(t) = clean(Table::new(&buffer, s.rows, s.columns, s.row_stride, s.column_stride)) else {
        return;
    };
    let settings = noise::Settings {
        rate_hz: 100.0,
        kind: noise::Kind::Overlapping,
        data: noise::DataType::Rate,
        alpha: 0,
        edf: noise::EdfMethod::Simple,
        ci: noise::ONE_SIGMA_CI,
    };
    let taus = TauSpec::Values(s.taus.iter().copied().take(8).collect());
    let _ = clean(noise::allan_deviation(&t, &taus, &settings, never_cancelled()));
}

fn simulated_noise(s: &Sizes) {
    let (n, columns) = (s.noise_n as usize, s.noise_columns as usize);
    if n.saturating_mul(columns) > 1 << 20 && n.checked_mul(columns).is_some_and(|v| v < 1 << 40) {
        return; // a size the caps allow: real work, too slow here
    }
    let spec = NoiseSpec { quantization: 0.0, white: 1.0, bias_instability: 0.0, random_walk: 0.0, ramp: 0.0 };
    let _ = clean(noise::simulate_noise(n, columns, s.rate_hz, &spec, 1));
}

fuzz_target!(|s: Sizes| {
    positions_and_simulation(&s);
    swarm(&s);
    table(&s);
    simulated_noise(&s);
});
