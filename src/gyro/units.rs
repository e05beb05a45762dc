//! The units a gyroscope log can be in, and the words its column names use for them.

/// The units a log's gyroscope data can be in, and rad/s per unit of each: `None` for counts,
/// whose scale is the device's.
pub const RATE_UNITS: [(&str, Option<f64>); 3] = [
    ("rad/s", Some(1.0)),
    ("deg/s", Some(std::f64::consts::PI / 180.0)),
    ("counts", None),
];

/// Words a gyroscope column's name may use for its physical unit (lower case, as in `gx (deg/s)`,
/// `gyr_x[rad/s]` or `gyro_x_dps`), and the unit they mean. Counts: `model::COUNT_WORDS`.
pub const RATE_UNIT_WORDS: [(&str, &str); 11] = [
    ("rad/s", "rad/s"),
    ("rad/sec", "rad/s"),
    ("rad s^-1", "rad/s"),
    ("rads", "rad/s"),
    ("radps", "rad/s"),
    ("deg/s", "deg/s"),
    ("deg/sec", "deg/s"),
    ("°/s", "deg/s"),
    ("dps", "deg/s"),
    ("degs", "deg/s"),
    ("degps", "deg/s"),
];

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_word_means_a_unit_and_words_are_lower_case_and_distinct() {
        crate::model::assert_unit_words(&RATE_UNITS, &RATE_UNIT_WORDS);
    }
}
