//! The accelerometer model of Sensors 2020, 20, 947, Sec. 3.1-3.3: the 15 parameters (Table 1),
//! the nonlinear model N = K (Ta A + b0) + K2 A^2 (Eq. 8-10) and its exact inverse, the residual
//! e_i = |A_i| - g and the cost (Eq. 12-13), the 24-position design (Sec. 3.3) and a simulator.

pub(crate) mod cost;
mod design;
mod lanes;
mod params;
mod sensor;
mod units;

pub(crate) use cost::check_rows;
pub use cost::{
    check_g, checked_cost, checked_cost_cancellable, cost, forward_rows, forward_rows_cancellable,
    inverse_rows, inverse_rows_cancellable, jacobian, jacobian_cancellable, residuals,
    residuals_cancellable, total_cost, Loss, MAX_GRAVITY, STANDARD_GRAVITY,
};
pub use design::{
    positions, simulate_static, simulate_static_cancellable, SimulationSettings, MAX_SAMPLES,
};
pub use params::{Params, NAMES, N_PARAMS, PAPER_TABLE_1};
pub use sensor::{MatrixCache, Sensor};
#[cfg(test)]
pub(crate) use units::assert_unit_words;
pub use units::{
    COUNT_WORDS, DATA_UNITS, DATA_UNIT_WORDS, DEFAULT_INPUT_UNIT, INPUT_UNITS, OUTPUT_UNIT,
    PARAMETER_UNITS,
};

#[cfg(test)]
mod tests;
