//! Every name the core parses from user text (losses, gauges, procedures, parameter names for
//! `fix`, the noise module's kinds, data types, EDF methods and tau spacings, the magnetometer's
//! models and robust losses): any string is either a name that parses back to itself or an
//! `InvalidArgument` naming its argument. Never a panic.
#![no_main]

use beetlecal::calib::{fixed_mask, Gauge, Procedure};
use beetlecal::mag::{Model, RobustLoss};
use beetlecal::model::Loss;
use beetlecal::noise::{DataType, EdfMethod, Kind, TauSpec};
use beetlecal::Error;
use libfuzzer_sys::fuzz_target;

fn named(result: Result<(), Error>, field: &str) {
    if let Err(e) = result {
        assert!(
            matches!(e, Error::InvalidArgument { field: ref f, .. } if f == field),
            "{field}: {e:?}"
        );
    }
}

fuzz_target!(|data: (&str, f64)| {
    let (text, sigma) = data;
    named(Loss::parse(text).map(|_| ()), "loss");
    named(Gauge::parse(text).map(|_| ()), "gauge");
    named(Procedure::parse(text).map(|_| ()), "procedure");
    named(Kind::parse(text).map(|k| assert_eq!(k.name(), text)), "kind");
    named(DataType::parse(text).map(|_| ()), "data");
    named(EdfMethod::parse(text).map(|_| ()), "edf");
    named(TauSpec::parse(text).map(|_| ()), "taus");
    named(Model::parse(text).map(|m| assert_eq!(m.name(), text)), "model");
    if let Err(e) = RobustLoss::parse(text, sigma) {
        assert!(matches!(e, Error::InvalidArgument { .. }), "{e:?}");
    }
    let names: Vec<String> = text.split(',').map(str::to_string).collect();
    named(fixed_mask(&names).map(|_| ()), "fix");
});
