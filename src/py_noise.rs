//! Bindings of the noise module (`crate::noise`): each function converts its arguments, calls
//! one core function with the GIL released, and converts the answer back.

use crate::noise::{self, DataType, EdfMethod, Kind, NoiseSpec, Sample, Settings, Table, TauSpec};
use crate::python::{interruptible, to_py};
use numpy::{
    Element, PyArray1, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2, PyUntypedArrayMethods,
};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

fn taus_of(taus: &Bound<'_, PyAny>) -> PyResult<TauSpec> {
    if let Ok(name) = taus.extract::<String>() {
        return TauSpec::parse(&name).map_err(to_py);
    }
    let values: Vec<f64> = taus.extract().map_err(|_| {
        PyValueError::new_err("taus: got an object that is neither a name nor numbers, expected \"octave\", \"decade\", \"all\" or an array of taus in seconds")
    })?;
    Ok(TauSpec::Values(values))
}

fn deviation_dict<'py>(py: Python<'py>, d: noise::Deviation) -> PyResult<Bound<'py, PyDict>> {
    let (k, c) = (d.taus.len(), d.columns);
    let out = PyDict::new(py);
    out.set_item(
        "factors",
        PyArray1::from_vec(py, d.factors.iter().map(|&m| m as u64).collect()),
    )?;
    out.set_item("taus", PyArray1::from_vec(py, d.taus))?;
    out.set_item("dev", PyArray1::from_vec(py, d.dev).reshape([k, c])?)?;
    out.set_item("ci_low", PyArray1::from_vec(py, d.ci_low).reshape([k, c])?)?;
    out.set_item(
        "ci_high",
        PyArray1::from_vec(py, d.ci_high).reshape([k, c])?,
    )?;
    out.set_item("edf", PyArray1::from_vec(py, d.edf))?;
    out.set_item(
        "terms",
        PyArray1::from_vec(py, d.terms.iter().map(|&n| n as u64).collect()),
    )?;
    out.set_item("phase_samples", d.phase_samples)?;
    Ok(out)
}

/// The (n, k) array `x` of element type T as a table, borrowed (C or Fortran order).
fn table_of<'a, T: Sample + Element>(x: &'a PyReadonlyArray2<'_, T>) -> PyResult<Table<'a, T>> {
    let (rows, cols) = (x.shape()[0], x.shape()[1]);
    let (row_stride, col_stride) = if x.is_c_contiguous() {
        (cols, 1)
    } else {
        (1, rows)
    };
    let data = x.as_slice().map_err(|_| {
        PyValueError::new_err(
            "x: got a non-contiguous array, expected a C- or Fortran-ordered array",
        )
    })?;
    Table::new(data, rows, cols, row_stride, col_stride).map_err(to_py)
}

/// The deviation of a (n, k) array of element type T, borrowed (C or Fortran order).
fn deviation_of<'py, T: Sample + Element>(
    py: Python<'py>,
    x: PyReadonlyArray2<'py, T>,
    taus: &TauSpec,
    settings: &Settings,
) -> PyResult<Bound<'py, PyDict>> {
    let table = table_of(&x)?;
    let result = interruptible(py, usize::MAX, |cancel| {
        noise::allan_deviation(&table, taus, settings, cancel)
    })?;
    deviation_dict(py, result)
}

/// Tries each element type a numpy array may have, borrowing the first that fits.
macro_rules! dispatch {
    ($py:expr, $x:expr, $taus:expr, $settings:expr, [$($t:ty),*]) => {{
        $(if let Ok(a) = $x.extract::<PyReadonlyArray2<$t>>() {
            return deviation_of::<$t>($py, a, $taus, $settings);
        })*
        Err(PyValueError::new_err(
            "x: got an array that is not 2-D of a real numeric type, expected a (n, k) array of floats or integers",
        ))
    }};
}

/// The settings of a deviation from their names.
fn settings_of(
    rate_hz: f64,
    kind: &str,
    data: &str,
    alpha: i32,
    edf: &str,
    ci: f64,
) -> PyResult<Settings> {
    Ok(Settings {
        rate_hz,
        kind: Kind::parse(kind).map_err(to_py)?,
        data: DataType::parse(data).map_err(to_py)?,
        alpha,
        edf: EdfMethod::parse(edf).map_err(to_py)?,
        ci,
    })
}

/// A recording fed in chunks of rows (`noise::Accumulator`): the phase of every column so far.
#[pyclass(module = "beetlecal._core")]
struct AllanAccumulator {
    inner: noise::Accumulator,
}

/// Appends the chunk `x` of element type T.
fn add_chunk<T: Sample + Element>(
    py: Python<'_>,
    acc: &mut noise::Accumulator,
    x: PyReadonlyArray2<'_, T>,
) -> PyResult<()> {
    let table = table_of(&x)?;
    py.detach(|| acc.add(&table)).map_err(to_py)
}

#[pymethods]
impl AllanAccumulator {
    #[new]
    fn new(rate_hz: f64, data: &str, columns: usize) -> PyResult<Self> {
        let data = DataType::parse(data).map_err(to_py)?;
        let inner = noise::Accumulator::new(rate_hz, data, columns).map_err(to_py)?;
        Ok(AllanAccumulator { inner })
    }

    /// Appends a (rows, columns) chunk of any real numeric dtype (read in place).
    fn add(&mut self, py: Python<'_>, x: &Bound<'_, PyAny>) -> PyResult<()> {
        macro_rules! try_types {
            ($($t:ty),*) => {{
                $(if let Ok(a) = x.extract::<PyReadonlyArray2<$t>>() {
                    return add_chunk::<$t>(py, &mut self.inner, a);
                })*
            }};
        }
        try_types!(f64, f32, i64, i32, i16, i8, u64, u32, u16, u8);
        Err(PyValueError::new_err(
            "x: got an array that is not 2-D of a real numeric type, expected a (n, k) array of floats or integers",
        ))
    }

    #[getter]
    fn rows(&self) -> usize {
        self.inner.rows()
    }

    /// The deviation of the rows so far, as `allan_deviation` returns it.
    #[pyo3(signature = (taus, kind, alpha, edf, ci))]
    fn deviation<'py>(
        &self,
        py: Python<'py>,
        taus: &Bound<'py, PyAny>,
        kind: &str,
        alpha: i32,
        edf: &str,
        ci: f64,
    ) -> PyResult<Bound<'py, PyDict>> {
        // rate_hz and data are the accumulator's; these two only fill the settings.
        let settings = settings_of(1.0, kind, "rate", alpha, edf, ci)?;
        let taus = taus_of(taus)?;
        let inner = &self.inner;
        let result = interruptible(py, usize::MAX, |cancel| {
            inner.deviation(&taus, &settings, cancel)
        })?;
        deviation_dict(py, result)
    }
}

/// The deviations of the columns of a 2-D array `x` (any real numeric dtype; C or Fortran order
/// read in place).
#[pyfunction]
#[pyo3(signature = (x, rate_hz, taus, kind, data, alpha, edf, ci))]
#[allow(clippy::too_many_arguments)]
fn allan_deviation<'py>(
    py: Python<'py>,
    x: &Bound<'py, PyAny>,
    rate_hz: f64,
    taus: &Bound<'py, PyAny>,
    kind: &str,
    data: &str,
    alpha: i32,
    edf: &str,
    ci: f64,
) -> PyResult<Bound<'py, PyDict>> {
    let settings = settings_of(rate_hz, kind, data, alpha, edf, ci)?;
    let taus = taus_of(taus)?;
    dispatch!(
        py,
        x,
        &taus,
        &settings,
        [f64, f32, i64, i32, i16, i8, u64, u32, u16, u8]
    )
}

/// The weighted NNLS fit of the IEEE 952 terms to each column of `avar` (n_taus, k).
#[pyfunction]
fn fit_noise<'py>(
    py: Python<'py>,
    taus: PyReadonlyArray1<'py, f64>,
    factors: Vec<usize>,
    avar: PyReadonlyArray2<'py, f64>,
    phase_samples: usize,
) -> PyResult<Bound<'py, PyDict>> {
    let taus = taus.as_array().to_vec();
    let avar = avar.as_array();
    let columns: Vec<Vec<f64>> = avar.columns().into_iter().map(|c| c.to_vec()).collect();
    let fits = py
        .detach(|| {
            columns
                .iter()
                .map(|col| noise::fit_noise(&taus, &factors, col, phase_samples))
                .collect::<crate::Result<Vec<_>>>()
        })
        .map_err(to_py)?;
    let out = PyDict::new(py);
    let k = fits.len();
    let flat =
        |f: &dyn Fn(&noise::NoiseFit) -> [f64; 5]| fits.iter().flat_map(f).collect::<Vec<f64>>();
    out.set_item(
        "value",
        PyArray1::from_vec(py, flat(&|f| f.value)).reshape([k, 5])?,
    )?;
    out.set_item(
        "std",
        PyArray1::from_vec(py, flat(&|f| f.std)).reshape([k, 5])?,
    )?;
    out.set_item(
        "chi2",
        PyArray1::from_vec(py, fits.iter().map(|f| f.chi2).collect()),
    )?;
    out.set_item(
        "dof",
        PyArray1::from_vec(py, fits.iter().map(|f| f.dof as u64).collect()),
    )?;
    // The same taus are kept for every column (the thinning depends on the taus alone).
    let used = fits
        .first()
        .map_or(Vec::new(), |f| f.used.iter().map(|&i| i as u64).collect());
    out.set_item("used", PyArray1::from_vec(py, used))?;
    Ok(out)
}

/// (value, std), each (k, 5): IEEE 952's slope-line estimates per column.
type SlopeLine<'py> = (Bound<'py, PyArray1<f64>>, Bound<'py, PyArray1<f64>>);

#[pyfunction]
fn slope_line<'py>(
    py: Python<'py>,
    taus: PyReadonlyArray1<'py, f64>,
    adev: PyReadonlyArray2<'py, f64>,
    ci_low: PyReadonlyArray2<'py, f64>,
    ci_high: PyReadonlyArray2<'py, f64>,
) -> PyResult<SlopeLine<'py>> {
    let taus = taus.as_array().to_vec();
    let cols = |a: &PyReadonlyArray2<f64>| -> Vec<Vec<f64>> {
        a.as_array()
            .columns()
            .into_iter()
            .map(|c| c.to_vec())
            .collect()
    };
    let (d, lo, hi) = (cols(&adev), cols(&ci_low), cols(&ci_high));
    let (mut value, mut std) = (Vec::new(), Vec::new());
    for c in 0..d.len() {
        let (v, s) = noise::slope_line(&taus, &d[c], &lo[c], &hi[c]);
        value.extend(v);
        std.extend(s);
    }
    Ok((PyArray1::from_vec(py, value), PyArray1::from_vec(py, std)))
}

/// The Allan variance of each IEEE 952 term per unit squared coefficient, (n_taus, 5).
#[pyfunction]
fn noise_term_basis<'py>(
    py: Python<'py>,
    taus: PyReadonlyArray1<'py, f64>,
) -> PyResult<Bound<'py, numpy::PyArray2<f64>>> {
    let flat: Vec<f64> = taus
        .as_array()
        .iter()
        .flat_map(|&t| noise::term_basis(t))
        .collect();
    let n = flat.len() / 5;
    PyArray1::from_vec(py, flat).reshape([n, 5])
}

/// `n` simulated rate samples of `columns` columns, (n, columns).
#[pyfunction]
#[pyo3(signature = (n, columns, rate_hz, quantization, white, bias_instability, random_walk, ramp, seed))]
#[allow(clippy::too_many_arguments)]
fn simulate_noise<'py>(
    py: Python<'py>,
    n: usize,
    columns: usize,
    rate_hz: f64,
    quantization: f64,
    white: f64,
    bias_instability: f64,
    random_walk: f64,
    ramp: f64,
    seed: u64,
) -> PyResult<Bound<'py, numpy::PyArray2<f64>>> {
    let spec = NoiseSpec {
        quantization,
        white,
        bias_instability,
        random_walk,
        ramp,
    };
    let out = interruptible(py, usize::MAX, |_| {
        noise::simulate_noise(n, columns, rate_hz, &spec, seed)
    })?;
    PyArray1::from_vec(py, out).reshape([n, columns])
}

/// scipy.stats.chi2.ppf(p, dof).
#[pyfunction]
fn chi2_ppf(p: f64, dof: f64) -> PyResult<f64> {
    noise::chi2_ppf(p, dof).map_err(to_py)
}

pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(allan_deviation, m)?)?;
    m.add_class::<AllanAccumulator>()?;
    m.add("PHASE_OFFSET_ROWS", noise::OFFSET_ROWS)?;
    m.add("FIT_TAU_RATIO", noise::FIT_TAU_RATIO)?;
    m.add_function(wrap_pyfunction!(fit_noise, m)?)?;
    m.add_function(wrap_pyfunction!(slope_line, m)?)?;
    m.add_function(wrap_pyfunction!(noise_term_basis, m)?)?;
    m.add_function(wrap_pyfunction!(simulate_noise, m)?)?;
    m.add_function(wrap_pyfunction!(chi2_ppf, m)?)?;
    m.add("ONE_SIGMA_CI", noise::ONE_SIGMA_CI)?;
    m.add("DEVIATION_KINDS", Kind::NAMES.to_vec())?;
    let terms: Vec<(&str, &str, f64)> = noise::TERMS
        .iter()
        .map(|t| (t.name, t.symbol, t.slope))
        .collect();
    m.add("NOISE_TERMS", terms)?;
    Ok(())
}
