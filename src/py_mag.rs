//! The magnetometer's bindings: argument conversion around [`crate::mag`], one core call each.

use crate::mag::{self, Calibration, Model, Settings, Tie};
use crate::python::{interruptible, rows, to_py, to_rows};
use numpy::{PyArray1, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

fn theta(values: PyReadonlyArray1<f64>) -> PyResult<[f64; mag::N_PARAMS]> {
    let v = values.as_array().to_vec();
    v.as_slice().try_into().map_err(|_| {
        PyValueError::new_err(format!(
            "theta: got {} values, expected {}",
            v.len(),
            mag::N_PARAMS
        ))
    })
}

fn coverage_dict<'py>(py: Python<'py>, c: &mag::Coverage) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    let counts: Vec<f64> = c.counts.iter().map(|&k| k as f64).collect();
    d.set_item(
        "counts",
        PyArray1::from_vec(py, counts).reshape([mag::BANDS, mag::SECTORS])?,
    )?;
    d.set_item("fraction", c.fraction)?;
    d.set_item("scatter", c.scatter.to_vec())?;
    d.set_item("thinnest", c.thinnest.to_vec())?;
    d.set_item("widest", c.widest.to_vec())?;
    Ok(d)
}

fn calibration_dict<'py>(py: Python<'py>, c: Calibration) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    let n = mag::N_PARAMS;
    d.set_item("theta", PyArray1::from_slice(py, &c.theta))?;
    d.set_item("model", c.model.name())?;
    d.set_item("free", c.free.to_vec())?;
    d.set_item("field", c.field)?;
    d.set_item("gauge", c.gauge)?;
    d.set_item(
        "unit_covariance",
        PyArray1::from_vec(py, c.unit_covariance).reshape([n, n])?,
    )?;
    d.set_item("sigma", c.sigma)?;
    d.set_item("residuals", PyArray1::from_vec(py, c.residuals))?;
    d.set_item("dip_residuals", PyArray1::from_vec(py, c.dip_residuals))?;
    d.set_item("flagged", PyArray1::from_vec(py, c.flagged))?;
    d.set_item("coverage", coverage_dict(py, &c.coverage)?)?;
    d.set_item("singular_values", PyArray1::from_vec(py, c.singular_values))?;
    d.set_item("warnings", c.warnings)?;
    d.set_item("weights", PyArray1::from_vec(py, c.weights))?;
    d.set_item("cost", c.cost)?;
    d.set_item("nfev", c.nfev)?;
    d.set_item("success", c.success)?;
    d.set_item("message", c.message)?;
    Ok(d)
}

/// One magnetometer calibration, the GIL released, Ctrl-C polled.
#[pyfunction]
#[pyo3(signature = (mag, model, field, loss, balance, exclude, accel, acc))]
#[allow(clippy::too_many_arguments)]
fn calibrate_magnetometer<'py>(
    py: Python<'py>,
    mag: PyReadonlyArray2<f64>,
    model: &str,
    field: Option<f64>,
    loss: &str,
    balance: bool,
    exclude: Option<Vec<bool>>,
    accel: Option<Vec<f64>>,
    acc: Option<PyReadonlyArray2<f64>>,
) -> PyResult<Bound<'py, PyDict>> {
    // A C-contiguous (n, 3) array is read in place (10^6 samples: 24 MB not copied).
    let copied;
    let samples: &[f64] = match mag.as_slice() {
        Ok(flat) if mag.is_c_contiguous() && mag.shape()[1] == 3 => flat,
        _ => {
            copied = rows(&mag, "mag")?;
            &copied
        }
    };
    let model = Model::parse(model).map_err(to_py)?;
    let acc = acc
        .map(|a| rows(&a, "acc").map(|c| c.into_owned()))
        .transpose()?;
    let accel = match accel {
        Some(a) => Some(
            <[f64; crate::model::N_PARAMS]>::try_from(a.as_slice()).map_err(|_| {
                PyValueError::new_err(format!("accel: got {} parameters, expected 15", a.len()))
            })?,
        ),
        None => None,
    };
    let tie = match (accel, acc.as_deref()) {
        (Some(accel), Some(acc)) => Some(Tie { accel, acc }),
        (None, None) => None,
        _ => {
            return Err(PyValueError::new_err(
                "accel: got only one of accel and acc, expected both or neither",
            ))
        }
    };
    let loss = loss.to_string();
    let exclude = exclude.as_deref();
    let result = interruptible(py, usize::MAX, |cancel| {
        let settings = Settings {
            model,
            field,
            loss: &loss,
            balance,
            exclude,
            tie,
            cancel: Some(cancel),
        };
        mag::calibrate(samples, &settings)
    })?;
    calibration_dict(py, result)
}

/// h = W (m - b) for each row of `mag`.
#[pyfunction]
fn mag_apply<'py>(
    py: Python<'py>,
    theta_values: PyReadonlyArray1<f64>,
    mag: PyReadonlyArray2<f64>,
) -> PyResult<Bound<'py, numpy::PyArray2<f64>>> {
    let t = theta(theta_values)?;
    let samples = rows(&mag, "mag")?;
    to_rows(py, py.detach(|| mag::apply(&t, &samples)))
}

/// The Cramer-Rao bound on theta (13 x 13) for isotropic raw noise; with `up` and `up_noise`,
/// the tied bound (the dip residuals' information included).
#[pyfunction]
#[pyo3(signature = (mag, theta_values, model, field, noise, up=None, up_noise=None))]
#[allow(clippy::too_many_arguments)]
fn mag_cramer_rao<'py>(
    py: Python<'py>,
    mag: PyReadonlyArray2<f64>,
    theta_values: PyReadonlyArray1<f64>,
    model: &str,
    field: Option<f64>,
    noise: f64,
    up: Option<PyReadonlyArray2<f64>>,
    up_noise: Option<f64>,
) -> PyResult<Bound<'py, numpy::PyArray2<f64>>> {
    let t = theta(theta_values)?;
    let samples = rows(&mag, "mag")?;
    let model = Model::parse(model).map_err(to_py)?;
    let up = up
        .map(|u| rows(&u, "up").map(|c| c.into_owned()))
        .transpose()?;
    let tie = match (up.as_deref(), up_noise) {
        (Some(up), Some(noise)) => Some(mag::UpNoise { up, noise }),
        (None, None) => None,
        _ => {
            return Err(PyValueError::new_err(
                "up: got only one of up and up_noise, expected both or neither",
            ))
        }
    };
    let bound = py
        .detach(|| mag::cramer_rao(&samples, &t, model, field, noise, tie))
        .map_err(to_py)?;
    PyArray1::from_vec(py, bound).reshape([mag::N_PARAMS, mag::N_PARAMS])
}

pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(calibrate_magnetometer, m)?)?;
    m.add_function(wrap_pyfunction!(mag_apply, m)?)?;
    m.add_function(wrap_pyfunction!(mag_cramer_rao, m)?)?;
    m.add("MAG_NAMES", mag::NAMES.to_vec())?;
    m.add("MAG_MODELS", Model::ALL.map(Model::name).to_vec())?;
    m.add("MAG_COVERAGE_GRID", (mag::BANDS, mag::SECTORS))?;
    m.add("MAG_FLAG_SIGMAS", mag::FLAG_SIGMAS)?;
    m.add("MAG_UNITS", mag::MAG_UNITS.to_vec())?;
    m.add("MAG_UNIT_WORDS", mag::MAG_UNIT_WORDS.to_vec())?;
    Ok(())
}
