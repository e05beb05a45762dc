//! The Python bindings, `beetlecal._core`: each function converts its arguments, calls one core
//! function (with the GIL released around native work) and converts the answer back. The
//! friendly API (classes, defaults, docs) is the pure-Python package around it.

use crate::calib::{self, Calibration, Gauge, Procedure, StageObserver};
use crate::error::Error;
use crate::model::{self, Loss, Params, Sensor, SimulationSettings};
use crate::optim::{
    self, Algorithm, Bas, BasSettings, Bsas, BsasSettings, Control, Objective, Observer, Progress,
    SearchSpace,
};
use numpy::{
    PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2, PyReadonlyArray3,
    PyUntypedArrayMethods,
};
use pyo3::exceptions::{PyRuntimeError, PyStopIteration, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::RecvTimeoutError;
use std::time::{Duration, Instant};

/// A Python exception carried through the core untouched.
#[derive(Debug)]
struct PyFailure(PyErr);

impl std::fmt::Display for PyFailure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}", self.0)
    }
}

impl std::error::Error for PyFailure {}

fn carry(err: PyErr) -> Error {
    Error::Callback(Box::new(PyFailure(err)))
}

pub(crate) fn to_py(err: Error) -> PyErr {
    match err {
        Error::Callback(inner) => match inner.downcast::<PyFailure>() {
            Ok(failure) => failure.0,
            Err(other) => PyRuntimeError::new_err(other.to_string()),
        },
        other => PyValueError::new_err(other.to_string()),
    }
}

/// How often a native run looks for Ctrl-C.
const SIGNAL_POLL: Duration = Duration::from_millis(20);

fn rows(array: &PyReadonlyArray2<f64>, field: &str) -> PyResult<Vec<f64>> {
    let shape = array.shape();
    if shape[1] != 3 {
        return Err(PyValueError::new_err(format!(
            "{field}: got an array of shape ({}, {}), expected shape (n, 3)",
            shape[0], shape[1]
        )));
    }
    Ok(array.as_array().iter().copied().collect())
}

fn params(theta: PyReadonlyArray1<f64>) -> PyResult<Sensor> {
    let theta: Vec<f64> = theta.as_array().iter().copied().collect();
    Params::from_slice(&theta)
        .and_then(Sensor::new)
        .map_err(to_py)
}

fn to_rows<'py>(py: Python<'py>, flat: Vec<f64>) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let n = flat.len() / 3;
    PyArray1::from_vec(py, flat).reshape([n, 3])
}

#[pyfunction]
fn forward<'py>(
    py: Python<'py>,
    theta: PyReadonlyArray1<f64>,
    specific_force: PyReadonlyArray2<f64>,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let sensor = params(theta)?;
    let a = rows(&specific_force, "A")?;
    let out = py
        .detach(|| model::forward_rows(&sensor, &a))
        .map_err(to_py)?;
    to_rows(py, out)
}

#[pyfunction]
fn inverse<'py>(
    py: Python<'py>,
    theta: PyReadonlyArray1<f64>,
    raw: PyReadonlyArray2<f64>,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let sensor = params(theta)?;
    let n = rows(&raw, "N")?;
    let out = py
        .detach(|| model::inverse_rows(&sensor, &n))
        .map_err(to_py)?;
    to_rows(py, out)
}

#[pyfunction]
fn residuals<'py>(
    py: Python<'py>,
    theta: PyReadonlyArray1<f64>,
    raw: PyReadonlyArray2<f64>,
    g: f64,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let sensor = params(theta)?;
    let raw = rows(&raw, "N")?;
    let out = py
        .detach(|| model::residuals(&sensor, &raw, g))
        .map_err(to_py)?;
    Ok(PyArray1::from_vec(py, out))
}

#[pyfunction]
fn cost(
    py: Python<'_>,
    theta: PyReadonlyArray1<f64>,
    raw: PyReadonlyArray2<f64>,
    g: f64,
    loss: &str,
) -> PyResult<f64> {
    let sensor = params(theta)?;
    let raw = rows(&raw, "N")?;
    let loss = Loss::parse(loss).map_err(to_py)?;
    py.detach(|| model::checked_cost(&sensor, &raw, g, loss))
        .map_err(to_py)
}

/// (d e / d theta, e) as numpy arrays.
type JacobianAndResiduals<'py> = (Bound<'py, PyArray2<f64>>, Bound<'py, PyArray1<f64>>);

#[pyfunction]
fn jacobian<'py>(
    py: Python<'py>,
    theta: PyReadonlyArray1<f64>,
    raw: PyReadonlyArray2<f64>,
    g: f64,
) -> PyResult<JacobianAndResiduals<'py>> {
    let sensor = params(theta)?;
    let raw = rows(&raw, "N")?;
    let (jac, res) = py
        .detach(|| model::jacobian(&sensor, &raw, g))
        .map_err(to_py)?;
    let n = res.len();
    Ok((
        PyArray1::from_vec(py, jac).reshape([n, model::N_PARAMS])?,
        PyArray1::from_vec(py, res),
    ))
}

#[pyfunction]
fn positions<'py>(py: Python<'py>, step_deg: f64) -> PyResult<Bound<'py, PyArray2<f64>>> {
    to_rows(py, model::positions(step_deg).map_err(to_py)?)
}

#[pyfunction]
fn simulate_static<'py>(
    py: Python<'py>,
    theta: PyReadonlyArray1<f64>,
    directions: PyReadonlyArray2<f64>,
    g: f64,
    noise: f64,
    samples: usize,
    seed: u64,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let sensor = params(theta)?;
    let dirs = rows(&directions, "directions")?;
    let settings = SimulationSettings {
        g,
        noise,
        samples,
        seed,
    };
    let raw = py
        .detach(|| model::simulate_static(&sensor, &dirs, &settings))
        .map_err(to_py)?;
    to_rows(py, raw)
}

/// B, the 15 x p map from free coordinates to parameters, of a gauge with parameters held.
#[pyfunction]
fn gauge_basis<'py>(
    py: Python<'py>,
    gauge: &str,
    fix: Vec<String>,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let gauge = Gauge::parse(gauge).map_err(to_py)?;
    let basis = calib::Basis::new(gauge, &calib::fixed_mask(&fix).map_err(to_py)?);
    let p = basis.len();
    PyArray1::from_vec(py, basis.dense()).reshape([model::N_PARAMS, p])
}

/// The optimizer named by `method` with the keyword settings of its Python class.
enum Optimizer {
    Bas(Bas),
    Bsas(Bsas),
}

impl Optimizer {
    fn as_algorithm(&self) -> &dyn Algorithm {
        match self {
            Optimizer::Bas(b) => b,
            Optimizer::Bsas(b) => b,
        }
    }
}

fn optimizer(method: &str, settings: &Bound<'_, PyDict>) -> PyResult<Optimizer> {
    fn get<'py, T: FromPyObjectOwned<'py>>(d: &Bound<'py, PyDict>, key: &str) -> PyResult<T> {
        let value = d
            .get_item(key)?
            .ok_or_else(|| PyValueError::new_err(format!("settings: missing {key}")))?;
        value.extract::<T>().map_err(|_| {
            PyValueError::new_err(format!(
                "{key}: got {value}, expected a number of the right kind"
            ))
        })
    }
    let base = BasSettings {
        step: get(settings, "step")?,
        step_decay: get(settings, "step_decay")?,
        antenna: get(settings, "antenna")?,
        antenna_decay: get(settings, "antenna_decay")?,
        min_step: get(settings, "min_step")?,
        min_antenna: get(settings, "min_antenna")?,
        max_iter: get(settings, "max_iter")?,
    };
    match method {
        "bas" => Bas::new(base).map(Optimizer::Bas).map_err(to_py),
        "bsas" => Bsas::new(BsasSettings {
            beetles: get(settings, "beetles")?,
            p_pos: get(settings, "p_pos")?,
            p_st: get(settings, "p_st")?,
            n_st: get(settings, "n_st")?,
            base,
        })
        .map(Optimizer::Bsas)
        .map_err(to_py),
        other => Err(PyValueError::new_err(format!(
            "method: got {other:?}, expected \"bas\" or \"bsas\""
        ))),
    }
}

/// Validates optimizer settings (the Python classes call this in their constructors).
#[pyfunction]
fn check_optimizer(method: &str, settings: &Bound<'_, PyDict>) -> PyResult<()> {
    optimizer(method, settings).map(|_| ())
}

/// A Python callable as an objective: one call per point, or one call per batch.
struct PyObjective<'py> {
    fun: Bound<'py, PyAny>,
    vectorized: bool,
}

impl PyObjective<'_> {
    fn value(v: &Bound<'_, PyAny>) -> PyResult<f64> {
        v.extract::<f64>().map_err(|_| {
            PyValueError::new_err(format!(
                "fun: returned {}, expected a real number",
                short_repr(v)
            ))
        })
    }
}

fn short_repr(v: &Bound<'_, PyAny>) -> String {
    let text = v
        .repr()
        .map(|r| r.to_string())
        .unwrap_or_else(|_| "an unprintable object".into());
    if text.len() > 80 {
        format!("{}...", &text[..77])
    } else {
        text
    }
}

impl Objective for PyObjective<'_> {
    fn evaluate(
        &mut self,
        points: &[f64],
        dim: usize,
        values: &mut [f64],
    ) -> crate::error::Result<()> {
        let py = self.fun.py();
        if self.vectorized {
            let batch = PyArray1::from_slice(py, points)
                .reshape([values.len(), dim])
                .map_err(carry)?;
            let out = self.fun.call1((batch,)).map_err(carry)?;
            let out: Vec<f64> =
                numpy::PyArrayLike1::<f64, numpy::AllowTypeChange>::extract(out.as_borrowed())
                    .map(|a| a.as_array().to_vec())
                    .map_err(|_| {
                        carry(PyValueError::new_err(format!(
                    "fun: with vectorized=True it returned {}, expected an array of {} values",
                    short_repr(&out),
                    values.len()
                )))
                    })?;
            if out.len() != values.len() {
                return Err(carry(PyValueError::new_err(format!(
                    "fun: with vectorized=True it returned {} values for {} points, expected shape ({},)",
                    out.len(), values.len(), values.len()
                ))));
            }
            values.copy_from_slice(&out);
        } else {
            for (p, v) in points.chunks_exact(dim).zip(values.iter_mut()) {
                let x = PyArray1::from_slice(py, p);
                *v = Self::value(&self.fun.call1((x,)).map_err(carry)?).map_err(carry)?;
            }
        }
        Ok(())
    }
}

fn progress_dict<'py>(
    py: Python<'py>,
    stage: Option<&str>,
    p: &Progress,
) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("x", PyArray1::from_slice(py, p.x))?;
    d.set_item("fun", p.fun)?;
    d.set_item("nit", p.nit)?;
    d.set_item("nfev", p.nfev)?;
    d.set_item("step", p.step)?;
    d.set_item("antenna", p.antenna)?;
    if let Some(stage) = stage {
        d.set_item("stage", stage)?;
    }
    Ok(d)
}

/// Calls the Python callback after each iteration (StopIteration ends the run) and looks for
/// Ctrl-C; with the GIL held.
struct PyObserver<'py> {
    py: Python<'py>,
    callback: Option<Bound<'py, PyAny>>,
}

/// Looks for Ctrl-C, then calls `callback` (if any) with the progress: `StopIteration` stops
/// the run, any other exception ends it and is re-raised unchanged.
fn notify(
    py: Python<'_>,
    callback: Option<&Bound<'_, PyAny>>,
    stage: Option<&str>,
    progress: &Progress,
) -> crate::error::Result<Control> {
    py.check_signals().map_err(carry)?;
    let Some(callback) = callback else {
        return Ok(Control::Continue);
    };
    let arg = progress_dict(py, stage, progress).map_err(carry)?;
    match callback.call1((arg,)) {
        Ok(_) => Ok(Control::Continue),
        Err(e) if e.is_instance_of::<PyStopIteration>(py) => Ok(Control::Stop),
        Err(e) => Err(carry(e)),
    }
}

impl Observer for PyObserver<'_> {
    fn observe(&mut self, progress: &Progress) -> crate::error::Result<Control> {
        notify(self.py, self.callback.as_ref(), None, progress)
    }
}

/// A calibration's callback, for a run with the GIL released: re-attached for each call only.
struct DetachedCallback {
    callback: Py<PyAny>,
}

impl StageObserver for DetachedCallback {
    fn observe(&mut self, stage: &str, progress: &Progress) -> crate::error::Result<Control> {
        Python::attach(|py| notify(py, Some(self.callback.bind(py)), Some(stage), progress))
    }
}

/// Without the GIL: every [`SIGNAL_POLL`] re-attaches to look for Ctrl-C.
struct DetachedObserver {
    last: Instant,
}

impl StageObserver for DetachedObserver {
    fn observe(&mut self, _: &str, _: &Progress) -> crate::error::Result<Control> {
        if self.last.elapsed() >= SIGNAL_POLL {
            self.last = Instant::now();
            Python::attach(|py| py.check_signals()).map_err(carry)?;
        }
        Ok(Control::Continue)
    }
}

#[pyfunction]
#[pyo3(signature = (method, settings, fun, x0, lower, upper, scale, vectorized, callback, target, seed))]
#[allow(clippy::too_many_arguments)]
fn minimize<'py>(
    py: Python<'py>,
    method: &str,
    settings: &Bound<'py, PyDict>,
    fun: Bound<'py, PyAny>,
    x0: Vec<f64>,
    lower: Option<Vec<f64>>,
    upper: Option<Vec<f64>>,
    scale: Option<Vec<f64>>,
    vectorized: bool,
    callback: Option<Bound<'py, PyAny>>,
    target: Option<f64>,
    seed: u64,
) -> PyResult<Bound<'py, PyDict>> {
    let algorithm = optimizer(method, settings)?;
    let mut space = SearchSpace::new(&x0).map_err(to_py)?;
    if let Some(scale) = scale {
        space = space.with_scale(&scale).map_err(to_py)?;
    }
    if let (Some(lo), Some(hi)) = (lower, upper) {
        space = space.with_bounds(&lo, &hi).map_err(to_py)?;
    }
    let mut objective = PyObjective { fun, vectorized };
    let mut observer = PyObserver { py, callback };
    let found = optim::minimize(
        algorithm.as_algorithm(),
        &space,
        &mut objective,
        &mut observer,
        target,
        seed,
    )
    .map_err(to_py)?;
    let d = PyDict::new(py);
    d.set_item("x", PyArray1::from_vec(py, found.x))?;
    d.set_item("fun", found.fun)?;
    d.set_item("nit", found.nit)?;
    d.set_item("nfev", found.nfev)?;
    d.set_item("success", true)?;
    d.set_item("status", found.termination.status())?;
    d.set_item("message", found.termination.message())?;
    d.set_item("history", PyArray1::from_vec(py, found.history))?;
    Ok(d)
}

/// The arguments of a calibration, as the Python layer passes them.
#[derive(FromPyObject)]
#[pyo3(from_item_all)]
struct CalibrateArgs {
    g: f64,
    preset: Option<Vec<f64>>,
    loss: String,
    procedure: String,
    gauge: String,
    fix: Vec<String>,
    method: String,
    rounds: Option<usize>,
    polish: bool,
}

struct Prepared {
    g: f64,
    preset: Option<Params>,
    loss: Loss,
    procedure: Procedure,
    gauge: Gauge,
    fixed: [bool; model::N_PARAMS],
    optimizer: Optimizer,
    rounds: Option<usize>,
    polish: bool,
}

impl Prepared {
    fn new(args: &CalibrateArgs, settings: &Bound<'_, PyDict>) -> PyResult<Self> {
        let preset = match &args.preset {
            Some(p) => Some(Params::from_slice(p).map_err(to_py)?),
            None => None,
        };
        Ok(Prepared {
            g: args.g,
            preset,
            loss: Loss::parse(&args.loss).map_err(to_py)?,
            procedure: Procedure::parse(&args.procedure).map_err(to_py)?,
            gauge: Gauge::parse(&args.gauge).map_err(to_py)?,
            fixed: calib::fixed_mask(&args.fix).map_err(to_py)?,
            optimizer: optimizer(&args.method, settings)?,
            rounds: args.rounds,
            polish: args.polish,
        })
    }

    fn settings(&self, seed: u64) -> calib::Settings<'_> {
        calib::Settings {
            g: self.g,
            preset: self.preset,
            loss: self.loss,
            procedure: self.procedure,
            gauge: self.gauge,
            fixed: self.fixed,
            optimizer: self.optimizer.as_algorithm(),
            rounds: self.rounds,
            polish: self.polish,
            seed,
        }
    }
}

fn calibration_dict<'py>(py: Python<'py>, c: Calibration) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("theta", PyArray1::from_slice(py, &c.theta))?;
    d.set_item("preset", PyArray1::from_slice(py, &c.preset))?;
    d.set_item("cost", c.cost)?;
    d.set_item("residuals", PyArray1::from_vec(py, c.residuals))?;
    let p = c.basis.len();
    d.set_item(
        "basis",
        PyArray1::from_vec(py, c.basis.dense()).reshape([model::N_PARAMS, p])?,
    )?;
    d.set_item(
        "unit_covariance",
        PyArray1::from_vec(py, c.unit_covariance).reshape([model::N_PARAMS, model::N_PARAMS])?,
    )?;
    let stages = PyList::empty(py);
    for stage in c.stages {
        stages.append((stage.name, PyArray1::from_vec(py, stage.history)))?;
    }
    d.set_item("stages", stages)?;
    d.set_item("nit", c.nit)?;
    d.set_item("nfev", c.nfev)?;
    d.set_item("message", c.message)?;
    d.set_item("stopped", c.stopped)?;
    Ok(d)
}

#[pyfunction]
#[pyo3(signature = (raw, args, settings, seed, callback))]
fn calibrate<'py>(
    py: Python<'py>,
    raw: PyReadonlyArray2<f64>,
    args: CalibrateArgs,
    settings: &Bound<'py, PyDict>,
    seed: u64,
    callback: Option<Bound<'py, PyAny>>,
) -> PyResult<Bound<'py, PyDict>> {
    let raw = rows(&raw, "raw")?;
    let prepared = Prepared::new(&args, settings)?;
    let settings = prepared.settings(seed);
    let result = match callback {
        Some(callback) => {
            let mut observer = DetachedCallback {
                callback: callback.unbind(),
            };
            py.detach(|| calib::calibrate(&raw, &settings, &mut observer))
        }
        None => py.detach(|| {
            let mut observer = DetachedObserver {
                last: Instant::now(),
            };
            calib::calibrate(&raw, &settings, &mut observer)
        }),
    };
    calibration_dict(py, result.map_err(to_py)?)
}

/// Calibrates each (n, 3) data set of a (b, n, 3) batch in parallel, the GIL released; the
/// calling thread keeps looking for Ctrl-C and cancels the workers when it comes. A data set
/// that cannot be calibrated raises ValueError naming it, or with `keep_going` takes its
/// ValueError's place in the list, the others kept.
#[pyfunction]
#[pyo3(signature = (raw_batch, args, settings, seeds, workers, keep_going))]
#[allow(clippy::too_many_arguments)]
fn calibrate_many<'py>(
    py: Python<'py>,
    raw_batch: PyReadonlyArray3<f64>,
    args: CalibrateArgs,
    settings: &Bound<'py, PyDict>,
    seeds: Vec<u64>,
    workers: Option<usize>,
    keep_going: bool,
) -> PyResult<Bound<'py, PyList>> {
    let shape = raw_batch.shape().to_vec();
    if shape[2] != 3 {
        return Err(PyValueError::new_err(format!(
            "raw_batch: got shape {shape:?}, expected (b, n, 3)"
        )));
    }
    let flat: Vec<f64> = raw_batch.as_array().iter().copied().collect();
    let prepared = Prepared::new(&args, settings)?;
    let settings = prepared.settings(0);
    let cancel = AtomicBool::new(false);
    let (results, interrupt) = py.detach(|| {
        std::thread::scope(|scope| {
            let (done, finished) = std::sync::mpsc::channel::<()>();
            let (flat, rows, settings, seeds, cancel) =
                (&flat, shape[1], &settings, &seeds, &cancel);
            let work = scope.spawn(move || {
                let results = calib::calibrate_many(flat, rows, settings, seeds, workers, cancel);
                let _ = done.send(());
                results
            });
            // This thread looks for Ctrl-C while the workers run, and cancels them; it wakes
            // the moment they are done (or fail: the channel closes).
            let mut interrupt = None;
            while let Err(RecvTimeoutError::Timeout) =
                finished.recv_timeout(Duration::from_millis(5))
            {
                if interrupt.is_none() {
                    if let Err(e) = Python::attach(|py| py.check_signals()) {
                        cancel.store(true, Ordering::Relaxed);
                        interrupt = Some(e);
                    }
                }
            }
            (work.join(), interrupt)
        })
    });
    if let Some(e) = interrupt {
        return Err(e);
    }
    let results = results
        .map_err(|_| PyRuntimeError::new_err("a calibration worker failed unexpectedly"))?
        .map_err(|e| match e {
            Error::InvalidArgument { .. } => to_py(e),
            other => PyRuntimeError::new_err(other.to_string()),
        })?;
    let list = PyList::empty(py);
    for (i, r) in results.into_iter().enumerate() {
        match r {
            Ok(c) => list.append(calibration_dict(py, c)?)?,
            Err(e @ Error::Callback(_)) => return Err(to_py(e)),
            Err(other) => {
                let error = PyValueError::new_err(format!("data set {i}: {other}"));
                if !keep_going {
                    return Err(error);
                }
                list.append(error.into_value(py))?;
            }
        }
    }
    Ok(list)
}

/// The native module `beetlecal._core`.
#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(forward, m)?)?;
    m.add_function(wrap_pyfunction!(inverse, m)?)?;
    m.add_function(wrap_pyfunction!(residuals, m)?)?;
    m.add_function(wrap_pyfunction!(cost, m)?)?;
    m.add_function(wrap_pyfunction!(jacobian, m)?)?;
    m.add_function(wrap_pyfunction!(positions, m)?)?;
    m.add_function(wrap_pyfunction!(simulate_static, m)?)?;
    m.add_function(wrap_pyfunction!(check_optimizer, m)?)?;
    m.add_function(wrap_pyfunction!(minimize, m)?)?;
    m.add_function(wrap_pyfunction!(calibrate, m)?)?;
    m.add_function(wrap_pyfunction!(calibrate_many, m)?)?;
    m.add_function(wrap_pyfunction!(gauge_basis, m)?)?;
    m.add("SYMMETRIC_PAIRS", calib::SYMMETRIC_PAIRS.to_vec())?;
    crate::py_noise::register(m)?;
    Ok(())
}
