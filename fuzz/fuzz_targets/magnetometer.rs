//! The magnetometer calibration on arbitrary samples, models, losses and exclusions: finite
//! parameters or a named error, never a panic. Half the inputs lie on a distorted sphere (so
//! the fit runs to the end), half are the fuzzer's own values.
#![no_main]

use arbitrary::Arbitrary;
use beetlecal::mag::{self, Model, Settings};
use beetlecal::Error;
use libfuzzer_sys::fuzz_target;

#[derive(Debug, Arbitrary)]
struct Input {
    values: Vec<f64>,
    on_sphere: bool,
    model: u8,
    field: Option<f64>,
    loss: u8,
    balance: bool,
    exclude: Vec<bool>,
}

fn samples(input: &Input) -> Vec<f64> {
    let values: Vec<f64> = input.values.iter().copied().take(3 * 400).collect();
    let values = &values[..values.len() / 3 * 3];
    if !input.on_sphere {
        return values.to_vec();
    }
    values
        .chunks_exact(3)
        .flat_map(|v| {
            let norm = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
            let u = if norm.is_finite() && norm > 1e-9 { [v[0] / norm, v[1] / norm, v[2] / norm] } else { [1.0, 0.0, 0.0] };
            [50.0 * 1.1 * u[0] + 12.0, 50.0 * 0.9 * u[1] - 30.0, 50.0 * u[2] + 7.5]
        })
        .collect()
}

fuzz_target!(|input: Input| {
    let mag = samples(&input);
    let n = mag.len() / 3;
    let exclude: Vec<bool> = input.exclude.iter().copied().cycle().take(if input.exclude.is_empty() { 0 } else { n }).collect();
    let models = [Model::Hard, Model::Diagonal, Model::Ellipsoid];
    let settings = Settings {
        model: models[usize::from(input.model % 3)],
        field: input.field,
        loss: ["l2", "huber", "cauchy", "bogus"][usize::from(input.loss % 4)],
        balance: input.balance,
        exclude: if exclude.len() == n && n > 0 { Some(&exclude) } else { None },
        tie: None,
        cancel: None,
    };
    match mag::calibrate(&mag, &settings) {
        Ok(c) => assert!(c.theta.iter().all(|v| v.is_finite()), "theta {:?}", c.theta),
        Err(Error::InvalidArgument { .. } | Error::NotConverged(_)) => {}
        Err(e) => panic!("calibrate_magnetometer: {e:?}"),
    }
});
