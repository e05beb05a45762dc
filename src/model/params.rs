//! The 15 calibration parameters, in the order of the paper's Table 1.

use crate::error::{ensure_finite, Error, Result};
use nalgebra::Matrix3;

/// Number of parameters of the full model.
pub const N_PARAMS: usize = 15;

/// Parameter names in Table 1 order: scale factors K_a (pulses/(m/s^2)), biases b_0 (m/s^2),
/// the six installation (misalignment) terms S of Ta (Eq. 9, dimensionless), and the
/// second-order scale factors K_2a (pulses/(m/s^2)^2).
pub const NAMES: [&str; N_PARAMS] = [
    "K_ax", "K_ay", "K_az", "b_x0", "b_y0", "b_z0", "S_axz", "S_axy", "S_ayz", "S_ayx", "S_azy",
    "S_azx", "K2_ax", "K2_ay", "K2_az",
];

/// The true parameters of the paper's simulations (Table 1 of Sensors 2020, 20, 947).
pub const PAPER_TABLE_1: [f64; N_PARAMS] = [
    -734.949141,
    -738.738914,
    -714.409875,
    0.00654668,
    -0.04285332,
    0.01471738,
    0.00050230,
    0.00068317,
    -0.00048500,
    -0.00035363,
    0.00023193,
    -0.00003365,
    0.003654,
    0.000644,
    -0.002654,
];

/// A parameter vector theta in Table 1 order.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Params(pub [f64; N_PARAMS]);

impl Params {
    /// Parameters from a slice of 15 finite values with non-zero scale factors and a regular Ta.
    pub fn from_slice(theta: &[f64]) -> Result<Self> {
        let array: [f64; N_PARAMS] = theta.try_into().map_err(|_| {
            Error::invalid(
                "params",
                format!("{} values", theta.len()),
                "15 values in Table 1 order",
            )
        })?;
        let params = Params(array);
        params.validate()?;
        Ok(params)
    }

    /// Checks finiteness, non-zero scale factors and an invertible Ta.
    pub fn validate(&self) -> Result<()> {
        ensure_finite("params", &self.0)?;
        if let Some(j) = (0..3).find(|&j| self.0[j] == 0.0) {
            return Err(Error::invalid(NAMES[j], 0.0, "a non-zero scale factor"));
        }
        let det = self.misalignment().determinant();
        if det.abs() < 1e-9 {
            return Err(Error::invalid(
                "misalignment",
                format!("a matrix Ta with determinant {det:e}"),
                "an invertible Ta (|det| >= 1e-9)",
            ));
        }
        Ok(())
    }

    /// K_a = (K_ax, K_ay, K_az).
    pub fn scale(&self) -> [f64; 3] {
        [self.0[0], self.0[1], self.0[2]]
    }

    /// b_0 = (b_x0, b_y0, b_z0).
    pub fn bias(&self) -> [f64; 3] {
        [self.0[3], self.0[4], self.0[5]]
    }

    /// K_2a = (K2_ax, K2_ay, K2_az).
    pub fn nonlinear(&self) -> [f64; 3] {
        [self.0[12], self.0[13], self.0[14]]
    }

    /// Ta of Eq. (9): [[1, S_axz, S_axy], [S_ayz, 1, S_ayx], [S_azy, S_azx, 1]].
    pub fn misalignment(&self) -> Matrix3<f64> {
        let s = &self.0[6..12];
        Matrix3::new(1.0, s[0], s[1], s[2], 1.0, s[3], s[4], s[5], 1.0)
    }
}

/// Where each S term sits in Ta: (row, column) for S_axz, S_axy, S_ayz, S_ayx, S_azy, S_azx.
pub(crate) const MISALIGNMENT_CELLS: [(usize, usize); 6] =
    [(0, 1), (0, 2), (1, 0), (1, 2), (2, 0), (2, 1)];
