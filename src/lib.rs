//! beetlecal: in-field calibration of triaxial accelerometers from static orientations and the
//! magnitude of gravity, after Sensors 2020, 20, 947 ("In-Field Recalibration of Triaxial
//! Accelerometer Based on Beetle Swarm Antenna Search Algorithm").
//!
//! - [`optim`]: the BAS and BSAS optimizers (Sec. 2, Algorithms 1-2);
//! - [`model`]: the 15-parameter sensor model, its cost and the position design (Sec. 3.1-3.3);
//! - [`calib`]: the calibration, the paper's staged procedure (Sec. 3.4) and our joint one;
//! - [`gyro`]: the gyroscope's calibration from the same recording (Tedaldi et al., ICRA 2014).
//! - [`mag`]: magnetometer calibration (hard and soft iron) on the same |field| = constant principle.
//! - [`noise`]: Allan-type deviations, their confidence intervals and the IEEE 952 noise terms.
//! - [`statics`]: the sliding-window statistics of static-interval detection in a log.
//!
//! The Python bindings (`beetlecal._core`) live in the `python` module behind the `python`
//! feature; the core does not depend on pyo3.

pub mod calib;
pub mod error;
pub mod gyro;
pub mod mag;
pub mod model;
pub mod noise;
pub mod optim;
pub mod statics;

pub use error::{Error, Result};

#[cfg(feature = "python")]
mod py_gyro;
#[cfg(feature = "python")]
mod py_mag;
#[cfg(feature = "python")]
mod py_noise;
#[cfg(feature = "python")]
mod py_statics;
#[cfg(feature = "python")]
mod python;

#[cfg(test)]
mod test_support;
