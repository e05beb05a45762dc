//! Unit tests of the calib module.
