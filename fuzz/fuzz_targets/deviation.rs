//! Allan-type deviations of arbitrary samples at arbitrary taus, of every kind, data type and
//! EDF method: finite deviations with ordered confidence intervals, or a named error. Never a
//! panic (NaN, infinities, constant columns, taus outside the record).
#![no_main]

use arbitrary::Arbitrary;
use beetlecal::error::never_cancelled;
use beetlecal::noise::{self, DataType, EdfMethod, Kind, Table, TauSpec};
use beetlecal::Error;
use libfuzzer_sys::fuzz_target;

#[derive(Debug, Arbitrary)]
struct Input {
    samples: Vec<f64>,
    columns: u8,
    integers: bool,
    kind: u8,
    phase: bool,
    greenhall: bool,
    alpha: i8,
    ci: f64,
    rate_hz: f64,
    spacing: u8,
    taus: Vec<f64>,
}

fuzz_target!(|input: Input| {
    let columns = usize::from(input.columns % 4) + 1;
    let samples: Vec<f64> = input.samples.iter().copied().take(4096).collect();
    let settings = noise::Settings {
        rate_hz: input.rate_hz,
        kind: [Kind::Overlapping, Kind::Modified, Kind::Hadamard, Kind::Total][usize::from(input.kind % 4)],
        data: if input.phase { DataType::Phase } else { DataType::Rate },
        alpha: i32::from(input.alpha % 3),
        edf: if input.greenhall { EdfMethod::Greenhall } else { EdfMethod::Simple },
        ci: input.ci,
    };
    let taus = match input.spacing % 4 {
        0 => TauSpec::Octave,
        1 => TauSpec::Decade,
        2 => TauSpec::All,
        _ => TauSpec::Values(input.taus.iter().copied().take(16).collect()),
    };
    let rounded: Vec<i32> = samples.iter().map(|v| *v as i32).collect();
    let result = if input.integers {
        Table::row_major(&rounded, columns).and_then(|t| noise::allan_deviation(&t, &taus, &settings, never_cancelled()))
    } else {
        Table::row_major(&samples, columns).and_then(|t| noise::allan_deviation(&t, &taus, &settings, never_cancelled()))
    };
    match result {
        Ok(d) => {
            assert_eq!(d.dev.len(), d.taus.len() * d.columns);
            for (k, dev) in d.dev.iter().enumerate() {
                assert!(dev.is_finite() && *dev >= 0.0, "dev[{k}] = {dev}");
                assert!(d.ci_low[k] <= *dev + 1e-12 * dev.abs() || d.ci_low[k].is_nan(), "ci_low above dev");
            }
        }
        Err(Error::InvalidArgument { .. } | Error::NotConverged(_)) => {}
        Err(e) => panic!("allan_deviation: {e:?}"),
    }
});
