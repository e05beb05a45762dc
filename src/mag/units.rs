//! The units a magnetometer log can be in, and the words its column names use for them.

/// The units a log's magnetometer data can be in, and microtesla per unit of each: `None` for
/// counts, whose scale (and offset) is the device's.
pub const MAG_UNITS: [(&str, Option<f64>); 5] = [
    ("uT", Some(1.0)),
    ("nT", Some(1e-3)),
    ("mG", Some(0.1)),
    ("gauss", Some(100.0)),
    ("counts", None),
];

/// Words a magnetometer column's name may use for its physical unit (lower case, as in `mag_x (uT)` or
/// `Magnetic field x (µT)`), and the unit they mean. "mg" is milligauss here (a milli-g only in
/// an accelerometer's column), "g" gauss. Counts: `model::COUNT_WORDS`.
pub const MAG_UNIT_WORDS: [(&str, &str); 13] = [
    ("ut", "uT"),
    ("µt", "uT"),
    ("μt", "uT"),
    ("microtesla", "uT"),
    ("nt", "nT"),
    ("nanotesla", "nT"),
    ("mg", "mG"),
    ("mgauss", "mG"),
    ("milligauss", "mG"),
    ("g", "gauss"),
    ("gs", "gauss"),
    ("gauss", "gauss"),
    ("mgs", "mG"),
];

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_word_means_a_unit_and_words_are_lower_case_and_distinct() {
        crate::model::assert_unit_words(&MAG_UNITS, &MAG_UNIT_WORDS);
    }
}
