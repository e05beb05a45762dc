//! The units of the accelerometer's data and parameters: one table each, exported to Python
//! (`beetlecal._core`), so that reading a log, simulating one, saving a calibration and printing
//! it name the same units the same way.

use super::cost::STANDARD_GRAVITY;
use super::params::N_PARAMS;

/// The unit the calibrated specific force A is given in (Eq. 10's A, the residual's g).
pub const OUTPUT_UNIT: &str = "m/s^2";

/// The raw unit the paper writes (Table 1's "pulses"), the input unit of a calibration from
/// static means whose unit was not given.
pub const DEFAULT_INPUT_UNIT: &str = "pulses";

/// Table 1's parameter units with raw data in [`DEFAULT_INPUT_UNIT`]: K_a, b_0, the six S
/// (dimensionless), K_2a.
pub const PARAMETER_UNITS: [&str; N_PARAMS] = [
    "pulses/(m/s^2)",
    "pulses/(m/s^2)",
    "pulses/(m/s^2)",
    "m/s^2",
    "m/s^2",
    "m/s^2",
    "",
    "",
    "",
    "",
    "",
    "",
    "pulses/(m/s^2)^2",
    "pulses/(m/s^2)^2",
    "pulses/(m/s^2)^2",
];

/// The units a log's accelerometer data can be in, and |a| at rest (1 g) in each: `None` for
/// counts, whose scale is the device's.
pub const DATA_UNITS: [(&str, Option<f64>); 4] = [
    ("m/s^2", Some(STANDARD_GRAVITY)),
    ("g", Some(1.0)),
    ("mg", Some(1000.0)),
    ("counts", None),
];

/// The input units a saved calibration may name: the paper's pulses and the data units.
pub const INPUT_UNITS: [&str; 5] = [DEFAULT_INPUT_UNIT, "counts", "m/s^2", "g", "mg"];

/// Words any sensor's column header may use for raw counts (lower case): every unit-word table
/// below and in `mag` and `gyro` means "counts" by them, and holds none of them itself.
pub const COUNT_WORDS: [&str; 7] = ["counts", "count", "lsb", "raw", "pulses", "adc", "digits"];

/// Words a log's column header may use for a physical data unit (lower case), and the unit they
/// mean (with [`COUNT_WORDS`] for counts).
pub const DATA_UNIT_WORDS: [(&str, &str); 8] = [
    ("m/s^2", "m/s^2"),
    ("m/s2", "m/s^2"),
    ("m/s²", "m/s^2"),
    ("ms^-2", "m/s^2"),
    ("m s^-2", "m/s^2"),
    ("mps2", "m/s^2"),
    ("g", "g"),
    ("mg", "mg"),
];

/// Checks a table of unit words against its units (`(name, scale)` pairs): every word means one
/// of them, the words are lower case and distinct (a header is matched in lower case), and none
/// is a count word (those mean "counts", one of the units, for every sensor).
#[cfg(test)]
pub(crate) fn assert_unit_words<T>(units: &[(&str, T)], words: &[(&str, &str)]) {
    let names: Vec<&str> = units.iter().map(|(name, _)| *name).collect();
    assert!(names.contains(&"counts"));
    assert!(words.iter().all(|(w, _)| !COUNT_WORDS.contains(w)));
    assert!(words.iter().all(|(_, unit)| names.contains(unit)));
    assert!(words.iter().all(|(w, _)| w.to_lowercase() == *w));
    let mut distinct: Vec<&str> = words.iter().map(|(w, _)| *w).collect();
    distinct.sort_unstable();
    distinct.dedup();
    assert_eq!(distinct.len(), words.len());
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_word_means_a_data_unit_and_every_data_unit_is_an_input_unit() {
        assert_unit_words(&DATA_UNITS, &DATA_UNIT_WORDS);
        let names: Vec<&str> = DATA_UNITS.iter().map(|(name, _)| *name).collect();
        assert!(names.iter().all(|name| INPUT_UNITS.contains(name)));
        assert!(PARAMETER_UNITS
            .iter()
            .all(|u| u.is_empty() || u.contains(OUTPUT_UNIT)));
    }
}
