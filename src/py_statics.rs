//! Bindings of the static-detection statistics (`crate::statics`): each function converts its
//! arguments, calls one core function with the GIL released (polling Ctrl-C on long logs), and
//! converts the answer back.

use crate::python::interruptible;
use crate::statics::{self, WindowStatistic};
use numpy::{PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

/// The rows of a C-contiguous (n, 3) float64 array, borrowed.
fn rows<'a>(x: &'a PyReadonlyArray2<'_, f64>, name: &str) -> PyResult<&'a [[f64; 3]]> {
    let shape = x.as_array().shape().to_vec();
    let flat = x.as_slice().ok().filter(|_| shape[1] == 3).ok_or_else(|| {
        PyValueError::new_err(format!(
            "{name}: got an array of shape {shape:?} (or not C-contiguous), expected a C-contiguous (n, 3) array"
        ))
    })?;
    let (chunks, _) = flat.as_chunks::<3>();
    Ok(chunks)
}

fn indices(a: &PyReadonlyArray1<'_, i64>, name: &str) -> PyResult<Vec<usize>> {
    a.as_array()
        .iter()
        .map(|&v| usize::try_from(v))
        .collect::<Result<_, _>>()
        .map_err(|_| {
            PyValueError::new_err(format!(
                "{name}: got a negative index, expected indices >= 0"
            ))
        })
}

/// The statistic (one of `WINDOW_STATISTICS`) of the centred window of `w` samples of every
/// sample of an (n, 3) array.
#[pyfunction]
fn moving_statistic<'py>(
    py: Python<'py>,
    x: PyReadonlyArray2<'py, f64>,
    w: usize,
    statistic: &str,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let stat = WindowStatistic::parse(statistic).map_err(crate::python::to_py)?;
    let data = rows(&x, "x")?;
    let out = interruptible(py, data.len(), |cancel| {
        statics::moving_statistic(data, w, stat, cancel)
    })?;
    Ok(PyArray1::from_vec(py, out))
}

/// (start, stop, dropped) of [`runs_below`].
type Runs<'py> = (Bound<'py, PyArray1<i64>>, Bound<'py, PyArray1<i64>>, usize);
/// (means, variances), each (k, 3), of [`interval_statistics`].
type MeansAndVariances<'py> = (Bound<'py, PyArray2<f64>>, Bound<'py, PyArray2<f64>>);

/// (start, stop, dropped): the runs of `statistic < threshold` of at least `min_len` samples.
#[pyfunction]
fn runs_below<'py>(
    py: Python<'py>,
    statistic: PyReadonlyArray1<'py, f64>,
    threshold: f64,
    min_len: usize,
) -> PyResult<Runs<'py>> {
    let s = statistic.as_slice().map_err(|_| {
        PyValueError::new_err(
            "statistic: got a non-contiguous array, expected a contiguous 1-D array",
        )
    })?;
    let (a, b, dropped) = interruptible(py, s.len(), |cancel| {
        statics::runs_below(s, threshold, min_len, cancel)
    })?;
    let as_i64 = |v: Vec<usize>| v.into_iter().map(|i| i as i64).collect::<Vec<i64>>();
    Ok((
        PyArray1::from_vec(py, as_i64(a)),
        PyArray1::from_vec(py, as_i64(b)),
        dropped,
    ))
}

/// (means, population variances), each (k, 3), of the intervals `x[start[j]:stop[j]]`.
#[pyfunction]
fn interval_statistics<'py>(
    py: Python<'py>,
    x: PyReadonlyArray2<'py, f64>,
    start: PyReadonlyArray1<'py, i64>,
    stop: PyReadonlyArray1<'py, i64>,
) -> PyResult<MeansAndVariances<'py>> {
    let data = rows(&x, "x")?;
    let (lo, hi) = (indices(&start, "start")?, indices(&stop, "stop")?);
    let size = hi.iter().zip(&lo).map(|(h, l)| h.saturating_sub(*l)).sum();
    let (means, vars) = interruptible(py, size, |cancel| {
        statics::interval_statistics(data, &lo, &hi, cancel)
    })?;
    let k = means.len();
    let flat = |v: Vec<[f64; 3]>| v.into_iter().flatten().collect::<Vec<f64>>();
    Ok((
        PyArray1::from_vec(py, flat(means)).reshape([k, 3])?,
        PyArray1::from_vec(py, flat(vars)).reshape([k, 3])?,
    ))
}

/// (k,) leader-clustering labels of the unit rows of a (k, 3) array (see
/// [`statics::cluster_directions`]).
#[pyfunction]
fn cluster_directions<'py>(
    py: Python<'py>,
    u: PyReadonlyArray2<'py, f64>,
    cos_tol: f64,
) -> PyResult<Bound<'py, PyArray1<i64>>> {
    let data = rows(&u, "u")?;
    let labels = interruptible(py, data.len() * data.len(), |cancel| {
        statics::cluster_directions(data, cos_tol, cancel)
    })?;
    Ok(PyArray1::from_vec(
        py,
        labels.into_iter().map(|l| l as i64).collect(),
    ))
}

pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(moving_statistic, m)?)?;
    m.add_function(wrap_pyfunction!(runs_below, m)?)?;
    m.add_function(wrap_pyfunction!(interval_statistics, m)?)?;
    m.add_function(wrap_pyfunction!(cluster_directions, m)?)?;
    m.add("WINDOW_STATISTICS", WindowStatistic::NAMES.to_vec())?;
    Ok(())
}
