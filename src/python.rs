//! The Python bindings, `beetlecal._core`: each function converts its arguments, calls one core
//! function (with the GIL released around native work) and converts the answer back. The
//! friendly API (classes, defaults, docs) is the pure-Python package around it.

use crate::calib::{self, Calibration, Gauge, Procedure, StageObserver};
use crate::error::{check_cancel, never_cancelled, shorten, Error};
use crate::model::{self, Loss, Params, Sensor, SimulationSettings};
use crate::optim::{
    self, Algorithm, Bas, BasSettings, Bsas, BsasSettings, Control, Objective, Observer, Progress,
    SearchSpace, Termination,
};
use numpy::{
    PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2, PyReadonlyArray3,
    PyUntypedArrayMethods,
};
use pyo3::exceptions::{PyKeyboardInterrupt, PyStopIteration};
use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use pyo3::types::{PyDict, PyList, PyTuple, PyType};
use std::borrow::Cow;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::RecvTimeoutError;
use std::time::Duration;

/// A Python exception carried through the core untouched.
#[derive(Debug)]
struct PyFailure(PyErr);

impl std::fmt::Display for PyFailure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}", self.0)
    }
}

impl std::error::Error for PyFailure {}

pub(crate) fn carry(err: PyErr) -> Error {
    Error::Callback(Box::new(PyFailure(err)))
}

/// The exception classes of the package, made once per interpreter at import: several have
/// two bases (`InvalidArgumentError` is a `BeetlecalError` and a `ValueError`), which only
/// `type(name, bases, namespace)` can make.
struct Exceptions {
    base: Py<PyType>,
    invalid: Py<PyType>,
    not_converged: Py<PyType>,
    worker: Py<PyType>,
    memory: Py<PyType>,
}

static EXCEPTIONS: PyOnceLock<Exceptions> = PyOnceLock::new();

/// The docstring of `BeetlecalError` (numpydoc, its example a doctest: the API page shows it).
const BASE_DOC: &str = "The base of every error beetlecal raises for a reason of its own.\n\n\
    Each subclass is also the built-in exception of its kind (``ValueError``, ``RuntimeError``, \
    ``MemoryError``), so handlers written for those still catch it.\n\n\
    Attributes\n\
    ----------\n\
    field : str or None\n    \
        The argument at fault (an :class:`InvalidArgumentError`'s); None for the other kinds.\n\n\
    Examples\n\
    --------\n\
    >>> import beetlecal as bc\n\
    >>> try:\n\
    ...     bc.positions(7)\n\
    ... except bc.BeetlecalError as err:\n\
    ...     print(type(err).__name__, err.field)\n\
    InvalidArgumentError step_deg\n";

/// (name, Python bases, doc) of each class of [`Exceptions`] after the base, in field order.
/// Each doc is numpydoc with an example that runs as a doctest.
const EXCEPTION_CLASSES: [(&str, &str, &str); 4] = [
    (
        "InvalidArgumentError",
        "ValueError",
        "An argument out of its domain; ``field`` names it (the message reads \
         ``field: got X, expected Y``).\n\n\
         Also a ``ValueError``: ``except ValueError`` catches it.\n\n\
         Examples\n\
         --------\n\
         >>> import beetlecal as bc\n\
         >>> try:\n\
         ...     bc.positions(7)\n\
         ... except ValueError as err:\n\
         ...     print(type(err).__name__, err.field, str(err).startswith(\"step_deg: got 7, expected\"))\n\
         InvalidArgumentError step_deg True\n",
    ),
    (
        "NotConvergedError",
        "RuntimeError",
        "An iteration of the core (a search's set-up, a refinement) did not converge.\n\n\
         Also a ``RuntimeError``. The data gave the iteration nothing to work with (no singular \
         vectors at the preset, a Fisher information that cannot be decomposed): try another \
         preset, more orientations or a smaller model (:func:`calibrate_from_log` steps down to \
         a smaller model itself when a fit raises it).\n\n\
         Examples\n\
         --------\n\
         >>> import beetlecal as bc\n\
         >>> try:\n\
         ...     raise bc.NotConvergedError(\"no singular vectors at the preset\")\n\
         ... except RuntimeError as err:\n\
         ...     print(type(err).__name__, isinstance(err, bc.BeetlecalError), err.field)\n\
         NotConvergedError True None\n",
    ),
    (
        "WorkerError",
        "RuntimeError",
        "The worker threads of a native run could not be started, or one of them failed.\n\n\
         Also a ``RuntimeError``; the message says which. A batch (:func:`calibrate_many`, a \
         Monte Carlo) can be rerun with fewer ``workers``.\n\n\
         Examples\n\
         --------\n\
         >>> import beetlecal as bc\n\
         >>> try:\n\
         ...     raise bc.WorkerError(\"could not start the worker threads\")\n\
         ... except RuntimeError as err:\n\
         ...     print(type(err).__name__, isinstance(err, bc.BeetlecalError), err.field)\n\
         WorkerError True None\n",
    ),
    (
        "OutOfMemoryError",
        "MemoryError",
        "A buffer of the size the arguments ask for could not be allocated.\n\n\
         Also a ``MemoryError``; the message names the buffer. \
         Ask for fewer samples, positions or beetles at once.\n\n\
         Examples\n\
         --------\n\
         >>> import beetlecal as bc\n\
         >>> try:\n\
         ...     raise bc.OutOfMemoryError(\"positions: could not allocate 108000 rows\")\n\
         ... except MemoryError as err:\n\
         ...     print(type(err).__name__, isinstance(err, bc.BeetlecalError), err.field)\n\
         OutOfMemoryError True None\n",
    ),
];

fn make_class<'py>(
    py: Python<'py>,
    name: &str,
    bases: Bound<'py, PyTuple>,
    doc: &str,
) -> PyResult<Py<PyType>> {
    let namespace = PyDict::new(py);
    namespace.set_item("__module__", "beetlecal")?;
    namespace.set_item("__doc__", doc)?;
    namespace.set_item("field", py.None())?;
    let class = py.get_type::<PyType>().call1((name, bases, namespace))?;
    Ok(class.cast_into::<PyType>()?.unbind())
}

fn exceptions(py: Python<'_>) -> PyResult<&Exceptions> {
    EXCEPTIONS.get_or_try_init(py, || {
        let builtins = py.import("builtins")?;
        let base_bases = PyTuple::new(py, [builtins.getattr("Exception")?])?;
        let base = make_class(py, "BeetlecalError", base_bases, BASE_DOC)?;
        let mut made = Vec::new();
        for (name, other, doc) in EXCEPTION_CLASSES {
            let bases = PyTuple::new(
                py,
                [base.bind(py).clone().into_any(), builtins.getattr(other)?],
            )?;
            made.push(make_class(py, name, bases, doc)?);
        }
        let [invalid, not_converged, worker, memory]: [Py<PyType>; 4] =
            made.try_into().unwrap_or_else(|_| unreachable!());
        Ok(Exceptions {
            base,
            invalid,
            not_converged,
            worker,
            memory,
        })
    })
}

/// An instance of `class` with `message`, its `field` set when given.
fn raise(py: Python<'_>, class: &Py<PyType>, message: String, field: Option<&str>) -> PyErr {
    let made = class.bind(py).call1((message,)).and_then(|e| {
        if let Some(field) = field {
            e.setattr("field", field)?;
        }
        Ok(e)
    });
    match made {
        Ok(e) => PyErr::from_value(e),
        Err(e) => e,
    }
}

/// The one map from the core's errors to Python exceptions, used by every binding.
pub(crate) fn to_py(err: Error) -> PyErr {
    to_py_within(err, "")
}

/// [`to_py`] with `context` (say "data set 3: ") in front of the message.
pub(crate) fn to_py_within(err: Error, context: &str) -> PyErr {
    Python::attach(|py| {
        let classes = match exceptions(py) {
            Ok(classes) => classes,
            Err(e) => return e,
        };
        let message = format!("{context}{err}");
        match err {
            Error::InvalidArgument { ref field, .. } => {
                raise(py, &classes.invalid, message, Some(field))
            }
            Error::NotConverged(_) => raise(py, &classes.not_converged, message, None),
            Error::ThreadPool(_) => raise(py, &classes.worker, message, None),
            Error::OutOfMemory(_) => raise(py, &classes.memory, message, None),
            Error::Cancelled => PyKeyboardInterrupt::new_err(message),
            Error::Callback(inner) => match inner.downcast::<PyFailure>() {
                Ok(failure) => failure.0,
                Err(other) => raise(py, &classes.base, format!("{context}{other}"), None),
            },
        }
    })
}

/// An `InvalidArgumentError` naming `field` whose whole message is `message` (for the bindings'
/// own checks whose wording is not "got X, expected Y").
fn invalid_argument(field: &str, message: String) -> PyErr {
    Python::attach(|py| match exceptions(py) {
        Ok(classes) => raise(py, &classes.invalid, message, Some(field)),
        Err(e) => e,
    })
}

/// How often the calling thread looks for Ctrl-C while native work runs.
const SIGNAL_POLL: Duration = Duration::from_millis(5);

/// Work smaller than this (rows, say) runs on the calling thread: a worker thread costs more
/// than the work, which ends long before anyone could press Ctrl-C.
const INLINE_WORK: usize = 100_000;

/// Runs native `work` with the GIL released on a worker thread while the calling thread looks
/// for Ctrl-C every [`SIGNAL_POLL`]: on a signal it sets the cancel flag handed to `work` (every
/// long loop of the core polls it), waits for the worker to stop and raises the signal's
/// exception (KeyboardInterrupt). A worker's panic becomes a `WorkerError`: no panic reaches
/// Python. `size` is the work's size in rows: below [`INLINE_WORK`] it runs on the calling
/// thread, the GIL released, uncancelled.
pub(crate) fn interruptible<T: Send>(
    py: Python<'_>,
    size: usize,
    work: impl FnOnce(&AtomicBool) -> crate::Result<T> + Send,
) -> PyResult<T> {
    if size < INLINE_WORK {
        return py.detach(|| work(never_cancelled())).map_err(to_py);
    }
    let cancel = AtomicBool::new(false);
    let (outcome, interrupt) = py.detach(|| {
        std::thread::scope(|scope| {
            let (done, finished) = std::sync::mpsc::channel::<()>();
            let cancel = &cancel;
            let worker = scope.spawn(move || {
                let outcome = work(cancel);
                let _ = done.send(());
                outcome
            });
            // Wakes the moment the worker is done (or panicked: the channel closes).
            let mut interrupt = None;
            while let Err(RecvTimeoutError::Timeout) = finished.recv_timeout(SIGNAL_POLL) {
                if interrupt.is_none() {
                    if let Err(e) = Python::attach(|py| py.check_signals()) {
                        cancel.store(true, Ordering::Relaxed);
                        interrupt = Some(e);
                    }
                }
            }
            (worker.join(), interrupt)
        })
    });
    if let Some(e) = interrupt {
        return Err(e);
    }
    match outcome {
        Ok(result) => result.map_err(to_py),
        Err(_) => Err(to_py(Error::ThreadPool(
            "a worker thread failed unexpectedly".into(),
        ))),
    }
}

/// The values of a numpy array in C (row-major) order: borrowed when the array is C-contiguous,
/// copied otherwise (a Fortran-ordered array is contiguous too, in the other order).
fn values<'a, D: numpy::ndarray::Dimension>(
    array: &'a numpy::PyReadonlyArray<'_, f64, D>,
) -> Cow<'a, [f64]> {
    match array.as_slice() {
        Ok(slice) if array.is_c_contiguous() => Cow::Borrowed(slice),
        _ => Cow::Owned(array.as_array().iter().copied().collect()),
    }
}

/// The rows of an (n, 3) array, borrowed when contiguous.
pub(crate) fn rows<'a>(
    array: &'a PyReadonlyArray2<'_, f64>,
    field: &str,
) -> PyResult<Cow<'a, [f64]>> {
    let shape = array.shape();
    if shape[1] != 3 {
        return Err(to_py(Error::invalid(
            field,
            format!("an array of shape ({}, {})", shape[0], shape[1]),
            "shape (n, 3)",
        )));
    }
    Ok(values(array))
}

fn params(theta: PyReadonlyArray1<f64>) -> PyResult<Sensor> {
    Params::from_slice(&values(&theta))
        .and_then(Sensor::new)
        .map_err(to_py)
}

pub(crate) fn to_rows<'py>(py: Python<'py>, flat: Vec<f64>) -> PyResult<Bound<'py, PyArray2<f64>>> {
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
    let out = interruptible(py, a.len() / 3, |cancel| {
        model::forward_rows_cancellable(&sensor, &a, cancel)
    })?;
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
    let out = interruptible(py, n.len() / 3, |cancel| {
        model::inverse_rows_cancellable(&sensor, &n, cancel)
    })?;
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
    let out = interruptible(py, raw.len() / 3, |cancel| {
        model::residuals_cancellable(&sensor, &raw, g, cancel)
    })?;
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
    interruptible(py, raw.len() / 3, |cancel| {
        model::checked_cost_cancellable(&sensor, &raw, g, loss, cancel)
    })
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
    let (jac, res) = interruptible(py, raw.len() / 3, |cancel| {
        model::jacobian_cancellable(&sensor, &raw, g, cancel)
    })?;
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
    let work = (dirs.len() / 3).saturating_mul(samples);
    let raw = interruptible(py, work, |cancel| {
        model::simulate_static_cancellable(&sensor, &dirs, &settings, cancel)
    })?;
    to_rows(py, raw)
}

/// Checks g against the core's one range (the Python layer calls it before using g itself).
#[pyfunction]
fn check_g(g: f64) -> PyResult<()> {
    model::check_g(g).map_err(to_py)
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
        let value = d.get_item(key)?.ok_or_else(|| {
            to_py(Error::invalid(
                "settings",
                format!("no {key}"),
                "every setting of the optimizer",
            ))
        })?;
        value.extract::<T>().map_err(|_| {
            to_py(Error::invalid(
                key,
                short_repr(&value),
                "a number of the right kind",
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
        other => Err(to_py(Error::invalid(
            "method",
            format!("{other:?}"),
            "\"bas\" or \"bsas\"",
        ))),
    }
}

/// Validates optimizer settings (the Python classes call this in their constructors).
#[pyfunction]
fn check_optimizer(method: &str, settings: &Bound<'_, PyDict>) -> PyResult<()> {
    optimizer(method, settings).map(|_| ())
}

/// A Python callable as an objective: one call per point, or one call per batch. Called from
/// the worker thread of [`interruptible`], attached to the interpreter for each call.
struct PyObjective {
    fun: Py<PyAny>,
    vectorized: bool,
}

impl PyObjective {
    fn value(v: &Bound<'_, PyAny>) -> PyResult<f64> {
        v.extract::<f64>().map_err(|_| {
            invalid_argument(
                "fun",
                format!("fun: returned {}, expected a real number", short_repr(v)),
            )
        })
    }

    fn batch(
        fun: &Bound<'_, PyAny>,
        points: &[f64],
        dim: usize,
        values: &mut [f64],
    ) -> PyResult<()> {
        let py = fun.py();
        let batch = PyArray1::from_slice(py, points).reshape([values.len(), dim])?;
        let out = fun.call1((batch,))?;
        let got = numpy::PyArrayLike1::<f64, numpy::AllowTypeChange>::extract(out.as_borrowed())
            .map(|a| a.as_array().to_vec())
            .map_err(|_| {
                invalid_argument(
                    "fun",
                    format!(
                        "fun: with vectorized=True it returned {}, expected an array of {} values",
                        short_repr(&out),
                        values.len()
                    ),
                )
            })?;
        if got.len() != values.len() {
            let n = values.len();
            return Err(invalid_argument(
                "fun",
                format!(
                    "fun: with vectorized=True it returned {} values for {n} points, expected shape ({n},)",
                    got.len()
                ),
            ));
        }
        values.copy_from_slice(&got);
        Ok(())
    }
}

/// `repr(v)`, at most 80 characters (cut on a character boundary: a repr is any unicode).
pub(crate) fn short_repr(v: &Bound<'_, PyAny>) -> String {
    let text = v
        .repr()
        .map(|r| r.to_string())
        .unwrap_or_else(|_| "an unprintable object".into());
    shorten(&text, 80)
}

impl Objective for PyObjective {
    fn evaluate(
        &mut self,
        points: &[f64],
        dim: usize,
        values: &mut [f64],
    ) -> crate::error::Result<()> {
        Python::attach(|py| {
            let fun = self.fun.bind(py);
            if self.vectorized {
                return Self::batch(fun, points, dim, values);
            }
            for (p, v) in points.chunks_exact(dim).zip(values.iter_mut()) {
                let x = PyArray1::from_slice(py, p);
                *v = Self::value(&fun.call1((x,))?)?;
            }
            Ok(())
        })
        .map_err(carry)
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

/// After each iteration: stops on the cancel flag ([`interruptible`]'s Ctrl-C), then calls the
/// Python callback, if any, with the progress; `StopIteration` stops the run, any other
/// exception ends it and is re-raised unchanged. Runs on the worker thread.
struct PyObserver<'a> {
    callback: Option<Py<PyAny>>,
    cancel: &'a AtomicBool,
}

impl PyObserver<'_> {
    fn notify(&self, stage: Option<&str>, progress: &Progress) -> crate::error::Result<Control> {
        check_cancel(self.cancel)?;
        let Some(callback) = &self.callback else {
            return Ok(Control::Continue);
        };
        Python::attach(|py| {
            let arg = progress_dict(py, stage, progress).map_err(carry)?;
            match callback.bind(py).call1((arg,)) {
                Ok(_) => Ok(Control::Continue),
                Err(e) if e.is_instance_of::<PyStopIteration>(py) => Ok(Control::Stop),
                Err(e) => Err(carry(e)),
            }
        })
    }
}

impl Observer for PyObserver<'_> {
    fn observe(&mut self, progress: &Progress) -> crate::error::Result<Control> {
        self.notify(None, progress)
    }
}

impl StageObserver for PyObserver<'_> {
    fn observe(&mut self, stage: &str, progress: &Progress) -> crate::error::Result<Control> {
        self.notify(Some(stage), progress)
    }
}

/// The search space of [`minimize`]'s arguments.
fn search_space(
    x0: &[f64],
    lower: Option<Vec<f64>>,
    upper: Option<Vec<f64>>,
    scale: Option<Vec<f64>>,
) -> crate::Result<SearchSpace> {
    let mut space = SearchSpace::new(x0)?;
    if let Some(scale) = scale {
        space = space.with_scale(&scale)?;
    }
    if let (Some(lo), Some(hi)) = (lower, upper) {
        space = space.with_bounds(&lo, &hi)?;
    }
    Ok(space)
}

#[pyfunction]
#[pyo3(signature = (method, settings, fun, x0, lower, upper, scale, vectorized, callback, target, seed))]
#[allow(clippy::too_many_arguments)]
fn minimize<'py>(
    py: Python<'py>,
    method: &str,
    settings: &Bound<'py, PyDict>,
    fun: Py<PyAny>,
    x0: Vec<f64>,
    lower: Option<Vec<f64>>,
    upper: Option<Vec<f64>>,
    scale: Option<Vec<f64>>,
    vectorized: bool,
    callback: Option<Py<PyAny>>,
    target: Option<f64>,
    seed: u64,
) -> PyResult<Bound<'py, PyDict>> {
    let algorithm = optimizer(method, settings)?;
    let space = search_space(&x0, lower, upper, scale).map_err(to_py)?;
    let algorithm = algorithm.as_algorithm();
    // Python runs on the worker thread (each call attached): always a worker, never inline.
    let found = interruptible(py, usize::MAX, |cancel| {
        let mut objective = PyObjective { fun, vectorized };
        let mut observer = PyObserver { callback, cancel };
        optim::minimize(
            algorithm,
            &space,
            &mut objective,
            &mut observer,
            target,
            seed,
        )
    })?;
    let d = PyDict::new(py);
    d.set_item("x", PyArray1::from_vec(py, found.x))?;
    d.set_item("fun", found.fun)?;
    d.set_item("nit", found.nit)?;
    d.set_item("nfev", found.nfev)?;
    d.set_item("success", found.termination.success())?;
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
    /// Optional keys: a caller that asks for no robust loss need not name one.
    #[pyo3(default)]
    robust: Option<String>,
    #[pyo3(default)]
    robust_scale: Option<f64>,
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
    robust: Option<calib::Robust>,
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
            robust: calib::Robust::parse(args.robust.as_deref(), args.robust_scale)
                .map_err(to_py)?,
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
            robust: self.robust,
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
    d.set_item(
        "robust",
        (c.robust != calib::RobustLoss::Squares).then(|| c.robust.name()),
    )?;
    d.set_item("robust_scale", c.robust.scale())?;
    d.set_item("scatter", c.scatter)?;
    d.set_item("stages", stages)?;
    d.set_item("nit", c.nit)?;
    d.set_item("nfev", c.nfev)?;
    d.set_item("success", c.success)?;
    d.set_item("message", c.message)?;
    d.set_item("stopped", c.stopped)?;
    Ok(d)
}

/// One calibration on a worker thread, the GIL released ([`interruptible`]); a callback is
/// called attached, from that thread.
#[pyfunction]
#[pyo3(signature = (raw, args, settings, seed, callback))]
fn calibrate<'py>(
    py: Python<'py>,
    raw: PyReadonlyArray2<f64>,
    args: CalibrateArgs,
    settings: &Bound<'py, PyDict>,
    seed: u64,
    callback: Option<Py<PyAny>>,
) -> PyResult<Bound<'py, PyDict>> {
    let raw = rows(&raw, "raw")?;
    let prepared = Prepared::new(&args, settings)?;
    let settings = prepared.settings(seed);
    // Even 24 rows can take long (a huge max_iter): always on a worker that can be cancelled.
    let calibration = interruptible(py, usize::MAX, |cancel| {
        let mut observer = PyObserver { callback, cancel };
        calib::calibrate_cancellable(&raw, &settings, &mut observer, cancel)
    })?;
    calibration_dict(py, calibration)
}

/// Calibrates each (n, 3) data set of a (b, n, 3) batch in parallel ([`interruptible`]). A data
/// set that cannot be calibrated raises its error naming it, or with `keep_going` takes its
/// exception's place in the list, the others kept.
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
        return Err(to_py(Error::invalid(
            "raw_batch",
            format!("shape {shape:?}"),
            "(b, n, 3)",
        )));
    }
    let flat = values(&raw_batch);
    let prepared = Prepared::new(&args, settings)?;
    let settings = prepared.settings(0);
    let results = interruptible(py, usize::MAX, |cancel| {
        calib::calibrate_many(&flat, shape[1], &settings, &seeds, workers, cancel)
    })?;
    let list = PyList::empty(py);
    for (i, r) in results.into_iter().enumerate() {
        match r {
            Ok(c) => list.append(calibration_dict(py, c)?)?,
            Err(e @ (Error::Callback(_) | Error::Cancelled)) => return Err(to_py(e)),
            Err(other) => {
                let error = to_py_within(other, &format!("data set {i}: "));
                if !keep_going {
                    return Err(error);
                }
                list.append(error.into_value(py))?;
            }
        }
    }
    Ok(list)
}

/// Table 2's settings of BAS (`bsas`: false) or BSAS as the keywords of the Python classes.
fn settings_dict<'py>(py: Python<'py>, bsas: bool) -> PyResult<Bound<'py, PyDict>> {
    let BsasSettings {
        beetles,
        p_pos,
        p_st,
        n_st,
        base,
    } = BsasSettings::default();
    let d = PyDict::new(py);
    if bsas {
        d.set_item("beetles", beetles)?;
        d.set_item("p_pos", p_pos)?;
        d.set_item("p_st", p_st)?;
        d.set_item("n_st", n_st)?;
    }
    d.set_item("step", base.step)?;
    d.set_item("step_decay", base.step_decay)?;
    d.set_item("antenna", base.antenna)?;
    d.set_item("antenna_decay", base.antenna_decay)?;
    d.set_item("min_step", base.min_step)?;
    d.set_item("min_antenna", base.min_antenna)?;
    d.set_item("max_iter", base.max_iter)?;
    Ok(d)
}

/// The constants of the core, so that Python retypes none of them: the parameters (Table 1),
/// the optimizers' defaults (Table 2), the limits of the arguments, the status codes.
fn add_constants(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("SYMMETRIC_PAIRS", calib::SYMMETRIC_PAIRS.to_vec())?;
    m.add("PARAMETER_NAMES", PyTuple::new(py, model::NAMES)?)?;
    m.add("PAPER_TABLE_1", model::PAPER_TABLE_1.to_vec())?;
    m.add("BAS_DEFAULTS", settings_dict(py, false)?)?;
    m.add("BSAS_DEFAULTS", settings_dict(py, true)?)?;
    m.add("MAX_BEETLES", optim::MAX_BEETLES)?;
    m.add("MAX_SWARM_VALUES", optim::MAX_SWARM_VALUES)?;
    m.add("MAX_SAMPLES", model::MAX_SAMPLES)?;
    m.add("MAX_GRAVITY", model::MAX_GRAVITY)?;
    m.add("STANDARD_GRAVITY", model::STANDARD_GRAVITY)?;
    m.add("MAX_ROUNDS", calib::MAX_ROUNDS)?;
    m.add("ROBUST_LOSSES", PyTuple::new(py, calib::ROBUST_LOSSES)?)?;
    m.add("MAD_TO_SIGMA", calib::MAD_TO_SIGMA)?;
    let thresholds = PyDict::new(py);
    for (name, k) in calib::EFFICIENT_THRESHOLDS {
        thresholds.set_item(name, k)?;
    }
    m.add("EFFICIENT_THRESHOLDS", thresholds)?;
    m.add("JOINT_SEARCH_ITERATIONS", calib::JOINT_SEARCH_ITERATIONS)?;
    // The names of each choice, from the core's own lists (what `parse` accepts).
    let choices = [
        ("LOSSES", model::Loss::ALL.map(model::Loss::name).to_vec()),
        (
            "PROCEDURES",
            calib::Procedure::ALL.map(calib::Procedure::name).to_vec(),
        ),
        ("GAUGES", calib::Gauge::ALL.map(calib::Gauge::name).to_vec()),
        (
            "STAGES",
            calib::Group::STAGES.map(calib::Group::name).to_vec(),
        ),
    ];
    for (name, names) in choices {
        m.add(name, PyTuple::new(py, names)?)?;
    }
    m.add("MAX_LM_STEPS", calib::MAX_LM_STEPS)?;
    m.add("MAX_L1_STEPS", calib::MAX_L1_STEPS)?;
    m.add("OUTPUT_UNIT", model::OUTPUT_UNIT)?;
    m.add("DEFAULT_INPUT_UNIT", model::DEFAULT_INPUT_UNIT)?;
    m.add("PARAMETER_UNITS", PyTuple::new(py, model::PARAMETER_UNITS)?)?;
    m.add("INPUT_UNITS", PyTuple::new(py, model::INPUT_UNITS)?)?;
    m.add("DATA_UNITS", model::DATA_UNITS.to_vec())?;
    m.add("DATA_UNIT_WORDS", model::DATA_UNIT_WORDS.to_vec())?;
    m.add("COUNT_WORDS", model::COUNT_WORDS.to_vec())?;
    let statuses: Vec<(&str, i32, bool, &str)> = Termination::ALL
        .iter()
        .map(|t| (t.name(), t.status(), t.success(), t.message()))
        .collect();
    m.add("STATUSES", statuses)?;
    let classes = exceptions(py)?;
    m.add("BeetlecalError", classes.base.bind(py))?;
    m.add("InvalidArgumentError", classes.invalid.bind(py))?;
    m.add("NotConvergedError", classes.not_converged.bind(py))?;
    m.add("WorkerError", classes.worker.bind(py))?;
    m.add("OutOfMemoryError", classes.memory.bind(py))?;
    Ok(())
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
    m.add_function(wrap_pyfunction!(check_g, m)?)?;
    add_constants(m)?;
    crate::py_gyro::register(m)?;
    crate::py_mag::register(m)?;
    crate::py_noise::register(m)?;
    crate::py_statics::register(m)?;
    Ok(())
}
