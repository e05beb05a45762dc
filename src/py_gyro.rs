//! Bindings of the gyroscope calibration ([`crate::gyro`]): conversions and one core call each.

use crate::error::Error;
use crate::gyro::{self, GyroFit, GyroSettings, Motion, MotionNoise, Series, N_GYRO};
use crate::python::{interruptible, rows, to_py, to_py_within};
use numpy::{PyArray1, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

fn theta_of(theta: &[f64], field: &str) -> PyResult<[f64; N_GYRO]> {
    theta.try_into().map_err(|_| {
        PyValueError::new_err(format!(
            "{field}: got {} values, expected {N_GYRO}",
            theta.len()
        ))
    })
}

/// A gyroscope log and its motions, converted from numpy.
struct Inputs {
    t: Vec<f64>,
    raw: Vec<f64>,
    force: Option<Vec<f64>>,
    motions: Vec<Motion>,
    noise: Vec<MotionNoise>,
}

impl Inputs {
    fn series(&self) -> Series<'_> {
        Series {
            t: &self.t,
            raw: &self.raw,
            force: self.force.as_deref(),
        }
    }
}

/// The log (t, raw, force) and the motions of (m, 2) sample ranges, (m, 3) directions before and
/// after, and (m, 2) noise variances (zero when None).
fn inputs(
    (t, raw, force): (
        PyReadonlyArray1<f64>,
        PyReadonlyArray2<f64>,
        Option<PyReadonlyArray2<f64>>,
    ),
    ranges: PyReadonlyArray2<i64>,
    (from, to): (PyReadonlyArray2<f64>, PyReadonlyArray2<f64>),
    noise: Option<PyReadonlyArray2<f64>>,
) -> PyResult<Inputs> {
    let (from, to) = (rows(&from, "from_dirs")?, rows(&to, "to_dirs")?);
    let m = ranges.shape()[0];
    let noise_ok = noise.as_ref().is_none_or(|n| n.shape() == [m, 2]);
    if ranges.shape()[1] != 2 || !noise_ok || from.len() != 3 * m || to.len() != 3 * m {
        return Err(PyValueError::new_err(format!(
            "motions: got ranges of shape {:?}, {} and {} direction values, expected (m, 2) ranges, \
             (m, 3) directions and (m, 2) noise",
            ranges.shape(),
            from.len(),
            to.len()
        )));
    }
    let r = ranges.as_array();
    let mut motions = Vec::with_capacity(m);
    for k in 0..m {
        let (start, stop) = (r[(k, 0)], r[(k, 1)]);
        if start < 0 || stop < 0 {
            return Err(to_py(Error::invalid(
                format!("motions[{k}]"),
                format!("samples {start}..={stop}"),
                "indices >= 0",
            )));
        }
        let dir = |v: &[f64]| [v[3 * k], v[3 * k + 1], v[3 * k + 2]];
        motions.push(Motion {
            start: start as usize,
            stop: stop as usize,
            from: dir(&from),
            to: dir(&to),
            weight: 1.0,
        });
    }
    let noise = match noise {
        Some(n) => {
            let n = n.as_array();
            (0..m)
                .map(|k| MotionNoise {
                    raw_angle_var: n[(k, 0)],
                    direction_var: n[(k, 1)],
                })
                .collect()
        }
        None => vec![MotionNoise::default(); m],
    };
    Ok(Inputs {
        t: t.as_array().to_vec(),
        raw: rows(&raw, "gyro")?.into_owned(),
        force: force
            .map(|f| rows(&f, "acc").map(|c| c.into_owned()))
            .transpose()?,
        motions,
        noise,
    })
}

/// The arguments of a gyroscope calibration, as the Python layer passes them.
#[derive(FromPyObject)]
#[pyo3(from_item_all)]
struct GyroArgs {
    model: usize,
    fit_bias: bool,
    preset: Option<Vec<f64>>,
    bias: [f64; 3],
    robust: bool,
    /// "search" or "bsas", and BSAS's seed.
    global_stage: String,
    seed: u64,
}

fn fit_dict<'py>(py: Python<'py>, fit: GyroFit) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("theta", PyArray1::from_slice(py, &fit.theta))?;
    d.set_item("start", PyArray1::from_slice(py, &fit.start))?;
    d.set_item("searched_scale", fit.searched_scale)?;
    d.set_item("search_nfev", fit.search_nfev)?;
    d.set_item("free", fit.free)?;
    d.set_item("residuals", PyArray1::from_vec(py, fit.residuals))?;
    d.set_item("weights", PyArray1::from_vec(py, fit.weights))?;
    d.set_item("angles_start", PyArray1::from_vec(py, fit.angles_start))?;
    d.set_item("angles", PyArray1::from_vec(py, fit.angles))?;
    d.set_item(
        "unit_covariance",
        PyArray1::from_vec(py, fit.unit_covariance).reshape([N_GYRO, N_GYRO])?,
    )?;
    d.set_item("cost", fit.cost)?;
    d.set_item("nfev", fit.nfev)?;
    d.set_item("nit", fit.nit)?;
    d.set_item("rounds", fit.rounds)?;
    d.set_item("success", fit.success)?;
    d.set_item("message", fit.message)?;
    Ok(d)
}

/// The core's settings of the Python layer's arguments.
fn settings_of(args: &GyroArgs) -> PyResult<GyroSettings> {
    let preset = args
        .preset
        .as_deref()
        .map(|p| theta_of(p, "preset"))
        .transpose()?;
    let global = match args.global_stage.as_str() {
        "search" => gyro::GlobalStage::Search,
        "bsas" => gyro::GlobalStage::Bsas { seed: args.seed },
        other => {
            return Err(to_py(Error::invalid(
                "global_stage",
                format!("{other:?}"),
                "\"search\" or \"bsas\"",
            )))
        }
    };
    Ok(GyroSettings {
        model: args.model,
        fit_bias: args.fit_bias,
        preset,
        bias: args.bias,
        robust: args.robust,
        global,
    })
}

/// The arguments of one [`gyro_calibrate`], as a tuple, for a batch.
type JobArgs<'py> = (
    PyReadonlyArray1<'py, f64>,
    PyReadonlyArray2<'py, f64>,
    Option<PyReadonlyArray2<'py, f64>>,
    PyReadonlyArray2<'py, i64>,
    PyReadonlyArray2<'py, f64>,
    PyReadonlyArray2<'py, f64>,
    PyReadonlyArray2<'py, f64>,
    GyroArgs,
);

/// Calibrates each gyroscope of a batch in parallel ([`gyro::calibrate_gyro_many`], GIL released,
/// Ctrl-C polled). A job that fails raises its error naming it, or with `keep_going` takes its
/// exception's place in the list, the others kept.
#[pyfunction]
#[pyo3(signature = (jobs, workers, keep_going))]
fn gyro_calibrate_many<'py>(
    py: Python<'py>,
    jobs: Vec<JobArgs<'py>>,
    workers: Option<usize>,
    keep_going: bool,
) -> PyResult<Bound<'py, PyList>> {
    let mut data = Vec::with_capacity(jobs.len());
    for (t, raw, force, ranges, from, to, noise, args) in jobs {
        let settings = settings_of(&args)?;
        data.push((
            inputs((t, raw, force), ranges, (from, to), Some(noise))?,
            settings,
        ));
    }
    let batch: Vec<gyro::GyroJob> = data
        .iter()
        .map(|(d, settings)| gyro::GyroJob {
            series: d.series(),
            motions: &d.motions,
            noise: &d.noise,
            settings: settings.clone(),
        })
        .collect();
    let results = interruptible(py, usize::MAX, |cancel| {
        gyro::calibrate_gyro_many(&batch, workers, cancel)
    })?;
    let list = PyList::empty(py);
    for (i, r) in results.into_iter().enumerate() {
        match r {
            Ok(fit) => list.append(fit_dict(py, fit)?)?,
            Err(e @ Error::Cancelled) => return Err(to_py(e)),
            Err(other) => {
                let error = to_py_within(other, &format!("log {i}: "));
                if !keep_going {
                    return Err(error);
                }
                list.append(error.into_value(py))?;
            }
        }
    }
    Ok(list)
}

/// Calibrates a gyroscope from its samples and the motions between static intervals.
#[pyfunction]
#[pyo3(signature = (t, raw, force, ranges, from_dirs, to_dirs, noise, args))]
#[allow(clippy::too_many_arguments)]
fn gyro_calibrate<'py>(
    py: Python<'py>,
    t: PyReadonlyArray1<f64>,
    raw: PyReadonlyArray2<f64>,
    force: Option<PyReadonlyArray2<f64>>,
    ranges: PyReadonlyArray2<i64>,
    from_dirs: PyReadonlyArray2<f64>,
    to_dirs: PyReadonlyArray2<f64>,
    noise: PyReadonlyArray2<f64>,
    args: GyroArgs,
) -> PyResult<Bound<'py, PyDict>> {
    let data = inputs((t, raw, force), ranges, (from_dirs, to_dirs), Some(noise))?;
    let settings = settings_of(&args)?;
    let fit = interruptible(py, usize::MAX, |cancel| {
        gyro::calibrate_gyro(
            &data.series(),
            &data.motions,
            &data.noise,
            &settings,
            cancel,
        )
    })?;
    fit_dict(py, fit)
}

/// The closure angle (rad) of each motion under the parameters theta.
#[pyfunction]
#[pyo3(signature = (t, raw, force, ranges, from_dirs, to_dirs, theta))]
#[allow(clippy::too_many_arguments)]
fn gyro_closure<'py>(
    py: Python<'py>,
    t: PyReadonlyArray1<f64>,
    raw: PyReadonlyArray2<f64>,
    force: Option<PyReadonlyArray2<f64>>,
    ranges: PyReadonlyArray2<i64>,
    from_dirs: PyReadonlyArray2<f64>,
    to_dirs: PyReadonlyArray2<f64>,
    theta: Vec<f64>,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let data = inputs((t, raw, force), ranges, (from_dirs, to_dirs), None)?;
    let theta = theta_of(&theta, "theta")?;
    let angles = py
        .detach(|| gyro::closure_angles(&data.series(), &data.motions, &theta))
        .map_err(to_py)?;
    Ok(PyArray1::from_vec(py, angles))
}

/// Calibrated rates omega = T K (raw - b) - G a (rad/s), (n, 3).
#[pyfunction]
#[pyo3(signature = (theta, raw, force))]
fn gyro_rates<'py>(
    py: Python<'py>,
    theta: Vec<f64>,
    raw: PyReadonlyArray2<f64>,
    force: Option<PyReadonlyArray2<f64>>,
) -> PyResult<Bound<'py, numpy::PyArray2<f64>>> {
    let theta = theta_of(&theta, "theta")?;
    let raw = rows(&raw, "gyro")?;
    let force = force
        .map(|f| rows(&f, "acc").map(|c| c.into_owned()))
        .transpose()?;
    let out = gyro::rates(&theta, &raw, force.as_deref()).map_err(to_py)?;
    let n = out.len() / 3;
    PyArray1::from_vec(py, out).reshape([n, 3])
}

pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(gyro_calibrate, m)?)?;
    m.add_function(wrap_pyfunction!(gyro_calibrate_many, m)?)?;
    m.add_function(wrap_pyfunction!(gyro_closure, m)?)?;
    m.add_function(wrap_pyfunction!(gyro_rates, m)?)?;
    m.add("GYRO_NAMES", gyro::GYRO_NAMES.to_vec())?;
    m.add("GYRO_UNITS", gyro::GYRO_UNITS.to_vec())?;
    m.add("RATE_UNITS", gyro::RATE_UNITS.to_vec())?;
    m.add("RATE_UNIT_WORDS", gyro::RATE_UNIT_WORDS.to_vec())?;
    m.add("GYRO_MODELS", gyro::GYRO_MODELS.to_vec())?;
    m.add("GYRO_T_CELLS", gyro::T_CELLS.to_vec())?;
    m.add("GYRO_HUBER_C", gyro::HUBER_C)?;
    m.add("EARTH_RATE", gyro::EARTH_RATE)?;
    Ok(())
}
