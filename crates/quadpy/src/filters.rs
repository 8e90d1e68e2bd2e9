//! Bindings of `quadcore::filters`: array calls and streaming classes that hold the core state.

use numpy::{PyArray1, PyArray2, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::prelude::*;
use quadcore::filters::{self, ComplementaryOptions, EkfOptions};
use quadcore::Error;

use crate::calib::rows3;
use crate::convert::{arr1, arr2, rows2, rows3_view, vec1};
use crate::errors::{guarded, to_pyerr};

fn quats<'py>(py: Python<'py>, q: &[[f64; 4]]) -> Bound<'py, PyArray2<f64>> {
    let flat: Vec<f64> = q.iter().flat_map(|r| r.iter().copied()).collect();
    match numpy::ndarray::Array2::from_shape_vec((q.len(), 4), flat) {
        Ok(a) => numpy::IntoPyArray::into_pyarray(a, py),
        Err(_) => arr2(py, (0, 4, vec![])),
    }
}

fn q0_of(py: Python<'_>, q0: Option<PyReadonlyArray1<'_, f64>>) -> PyResult<Option<[f64; 4]>> {
    match q0 {
        None => Ok(None),
        Some(a) => {
            let v = vec1(&a);
            if v.len() != 4 {
                return Err(to_pyerr(py, &Error::shape("q0", 4, v.len())));
            }
            Ok(Some([v[0], v[1], v[2], v[3]]))
        }
    }
}

#[pyfunction]
#[pyo3(name = "filters_complementary", signature = (gyro, acc, ts, beta, acc_lowpass=None, gyro_lowpass=None, gyro_highpass=None, dt=None, tau=None))]
#[allow(clippy::too_many_arguments)]
fn complementary<'py>(
    py: Python<'py>,
    gyro: PyReadonlyArray2<'py, f64>,
    acc: PyReadonlyArray2<'py, f64>,
    ts: f64,
    beta: f64,
    acc_lowpass: Option<f64>,
    gyro_lowpass: Option<f64>,
    gyro_highpass: Option<f64>,
    dt: Option<PyReadonlyArray1<'py, f64>>,
    tau: Option<f64>,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let g = rows3_view(py, &gyro, "gyro")?;
    let a = rows3_view(py, &acc, "acc")?;
    let opts = ComplementaryOptions { acc_lowpass, gyro_lowpass, gyro_highpass };
    if let Some(dt) = dt {
        // Per-sample intervals: the serial recursion with each sample's own dt.
        let dt = vec1(&dt);
        let out = guarded(py, || {
            let mut f = match tau {
                Some(tau) => filters::Complementary::with_tau(ts, tau, &opts)?,
                None => filters::Complementary::new(ts, beta, &opts)?,
            };
            filters::complementary_dt(&mut f, &g, &a, &dt)
        })?;
        let flat: Vec<f64> = out.iter().flat_map(|r| r.iter().copied()).collect();
        return Ok(arr2(py, (out.len(), 2, flat)));
    }
    let n = a.len();
    // The result buffer is handed to numpy without a copy.
    let mut flat = vec![0.0f64; 2 * n];
    guarded(py, || filters::complementary_into(&g, &a, ts, beta, &opts, flat.as_chunks_mut::<2>().0))?;
    let arr = numpy::ndarray::Array2::from_shape_vec((n, 2), flat).map_err(|e| pyo3::exceptions::PyRuntimeError::new_err(e.to_string()))?;
    Ok(numpy::IntoPyArray::into_pyarray(arr, py))
}

/// Streaming complementary filter.
#[pyclass(name = "_Complementary", module = "quadid._core")]
struct PyComplementary {
    inner: filters::Complementary,
}

#[pymethods]
impl PyComplementary {
    #[new]
    #[pyo3(signature = (ts, beta, acc_lowpass=None, gyro_lowpass=None, gyro_highpass=None, tau=None))]
    fn new(
        py: Python<'_>,
        ts: f64,
        beta: f64,
        acc_lowpass: Option<f64>,
        gyro_lowpass: Option<f64>,
        gyro_highpass: Option<f64>,
        tau: Option<f64>,
    ) -> PyResult<Self> {
        let opts = ComplementaryOptions { acc_lowpass, gyro_lowpass, gyro_highpass };
        let inner = match tau {
            Some(tau) => filters::Complementary::with_tau(ts, tau, &opts),
            None => filters::Complementary::new(ts, beta, &opts),
        }
        .map_err(|e| to_pyerr(py, &e))?;
        Ok(PyComplementary { inner })
    }

    #[pyo3(signature = (gyro, acc, dt=None))]
    fn step(&mut self, py: Python<'_>, gyro: [f64; 3], acc: [f64; 3], dt: Option<f64>) -> PyResult<(f64, f64)> {
        let r = match dt {
            Some(dt) => self.inner.step_dt(&gyro, &acc, dt),
            None => self.inner.step(&gyro, &acc),
        }
        .map_err(|e| to_pyerr(py, &e))?;
        Ok((r[0], r[1]))
    }
}

fn ekf_opts(gyro_noise: f64, bias_noise: f64, acc_noise: f64, mag_noise: f64, p0_q: f64, p0_bias: f64, estimate_bias: bool) -> EkfOptions {
    EkfOptions { gyro_noise, bias_noise, acc_noise, mag_noise, p0_q, p0_bias, estimate_bias }
}

/// Quaternions (N, 4) and the final gyro bias estimate (3,).
type QuatsAndBias<'py> = (Bound<'py, PyArray2<f64>>, Bound<'py, PyArray1<f64>>);

#[pyfunction]
#[pyo3(name = "filters_ekf", signature = (gyro, acc, ts, mag=None, q0=None, gyro_noise=0.005, bias_noise=1e-5, acc_noise=0.05, mag_noise=0.1, p0_q=0.1, p0_bias=0.01, estimate_bias=true, dt=None))]
#[allow(clippy::too_many_arguments)]
fn ekf<'py>(
    py: Python<'py>,
    gyro: PyReadonlyArray2<'py, f64>,
    acc: PyReadonlyArray2<'py, f64>,
    ts: f64,
    mag: Option<PyReadonlyArray2<'py, f64>>,
    q0: Option<PyReadonlyArray1<'py, f64>>,
    gyro_noise: f64,
    bias_noise: f64,
    acc_noise: f64,
    mag_noise: f64,
    p0_q: f64,
    p0_bias: f64,
    estimate_bias: bool,
    dt: Option<PyReadonlyArray1<'py, f64>>,
) -> PyResult<QuatsAndBias<'py>> {
    let g = rows3(py, &gyro, "gyro")?;
    let a = rows3(py, &acc, "acc")?;
    let m = mag.as_ref().map(|m| rows3(py, m, "mag")).transpose()?;
    let q0 = q0_of(py, q0)?;
    let dt = dt.map(|d| vec1(&d));
    let opts = ekf_opts(gyro_noise, bias_noise, acc_noise, mag_noise, p0_q, p0_bias, estimate_bias);
    let (q, b) = guarded(py, || {
        let mut f = filters::Ekf::new(ts, q0, opts)?;
        let q = filters::run_dt(&mut f, &g, &a, m.as_deref(), dt.as_deref())?;
        Ok((q, f.bias()))
    })?;
    Ok((quats(py, &q), arr1(py, b.to_vec())))
}

#[pyclass(name = "_Ekf", module = "quadid._core")]
struct PyEkf {
    inner: filters::Ekf,
}

#[pymethods]
impl PyEkf {
    #[new]
    #[pyo3(signature = (ts, q0=None, gyro_noise=0.005, bias_noise=1e-5, acc_noise=0.05, mag_noise=0.1, p0_q=0.1, p0_bias=0.01, estimate_bias=true))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        ts: f64,
        q0: Option<PyReadonlyArray1<'_, f64>>,
        gyro_noise: f64,
        bias_noise: f64,
        acc_noise: f64,
        mag_noise: f64,
        p0_q: f64,
        p0_bias: f64,
        estimate_bias: bool,
    ) -> PyResult<Self> {
        let q0 = q0_of(py, q0)?;
        let opts = ekf_opts(gyro_noise, bias_noise, acc_noise, mag_noise, p0_q, p0_bias, estimate_bias);
        let inner = filters::Ekf::new(ts, q0, opts).map_err(|e| to_pyerr(py, &e))?;
        Ok(PyEkf { inner })
    }

    #[pyo3(signature = (gyro, acc, mag=None, dt=None))]
    fn step(
        &mut self,
        py: Python<'_>,
        gyro: [f64; 3],
        acc: [f64; 3],
        mag: Option<[f64; 3]>,
        dt: Option<f64>,
    ) -> PyResult<(f64, f64, f64, f64)> {
        let dt = dt.unwrap_or(self.inner.ts);
        let q = self.inner.step_dt(&gyro, &acc, mag.as_ref(), dt).map_err(|e| to_pyerr(py, &e))?;
        Ok((q[0], q[1], q[2], q[3]))
    }

    #[getter]
    fn bias(&self) -> (f64, f64, f64) {
        let b = self.inner.bias();
        (b[0], b[1], b[2])
    }
}

#[pyfunction]
#[pyo3(name = "filters_mahony", signature = (gyro, acc, ts, mag=None, q0=None, kp=1.0, ki=0.3, dt=None))]
#[allow(clippy::too_many_arguments)]
fn mahony<'py>(
    py: Python<'py>,
    gyro: PyReadonlyArray2<'py, f64>,
    acc: PyReadonlyArray2<'py, f64>,
    ts: f64,
    mag: Option<PyReadonlyArray2<'py, f64>>,
    q0: Option<PyReadonlyArray1<'py, f64>>,
    kp: f64,
    ki: f64,
    dt: Option<PyReadonlyArray1<'py, f64>>,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let g = rows3(py, &gyro, "gyro")?;
    let a = rows3(py, &acc, "acc")?;
    let m = mag.as_ref().map(|m| rows3(py, m, "mag")).transpose()?;
    let q0 = q0_of(py, q0)?;
    let dt = dt.map(|d| vec1(&d));
    let q = guarded(py, || {
        let mut f = filters::Mahony::new(ts, kp, ki, q0)?;
        filters::run_dt(&mut f, &g, &a, m.as_deref(), dt.as_deref())
    })?;
    Ok(quats(py, &q))
}

#[pyclass(name = "_Mahony", module = "quadid._core")]
struct PyMahony {
    inner: filters::Mahony,
}

#[pymethods]
impl PyMahony {
    #[new]
    #[pyo3(signature = (ts, q0=None, kp=1.0, ki=0.3))]
    fn new(py: Python<'_>, ts: f64, q0: Option<PyReadonlyArray1<'_, f64>>, kp: f64, ki: f64) -> PyResult<Self> {
        let q0 = q0_of(py, q0)?;
        let inner = filters::Mahony::new(ts, kp, ki, q0).map_err(|e| to_pyerr(py, &e))?;
        Ok(PyMahony { inner })
    }

    #[pyo3(signature = (gyro, acc, mag=None, dt=None))]
    fn step(
        &mut self,
        py: Python<'_>,
        gyro: [f64; 3],
        acc: [f64; 3],
        mag: Option<[f64; 3]>,
        dt: Option<f64>,
    ) -> PyResult<(f64, f64, f64, f64)> {
        let dt = dt.unwrap_or(self.inner.ts);
        let q = self.inner.step_dt(&gyro, &acc, mag.as_ref(), dt).map_err(|e| to_pyerr(py, &e))?;
        Ok((q[0], q[1], q[2], q[3]))
    }
}

#[pyfunction]
#[pyo3(name = "filters_madgwick", signature = (gyro, acc, ts, mag=None, q0=None, beta=0.1, dt=None))]
#[allow(clippy::too_many_arguments)]
fn madgwick<'py>(
    py: Python<'py>,
    gyro: PyReadonlyArray2<'py, f64>,
    acc: PyReadonlyArray2<'py, f64>,
    ts: f64,
    mag: Option<PyReadonlyArray2<'py, f64>>,
    q0: Option<PyReadonlyArray1<'py, f64>>,
    beta: f64,
    dt: Option<PyReadonlyArray1<'py, f64>>,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let g = rows3(py, &gyro, "gyro")?;
    let a = rows3(py, &acc, "acc")?;
    let m = mag.as_ref().map(|m| rows3(py, m, "mag")).transpose()?;
    let q0 = q0_of(py, q0)?;
    let dt = dt.map(|d| vec1(&d));
    let q = guarded(py, || {
        let mut f = filters::Madgwick::new(ts, beta, q0)?;
        filters::run_dt(&mut f, &g, &a, m.as_deref(), dt.as_deref())
    })?;
    Ok(quats(py, &q))
}

#[pyclass(name = "_Madgwick", module = "quadid._core")]
struct PyMadgwick {
    inner: filters::Madgwick,
}

#[pymethods]
impl PyMadgwick {
    #[new]
    #[pyo3(signature = (ts, q0=None, beta=0.1))]
    fn new(py: Python<'_>, ts: f64, q0: Option<PyReadonlyArray1<'_, f64>>, beta: f64) -> PyResult<Self> {
        let q0 = q0_of(py, q0)?;
        let inner = filters::Madgwick::new(ts, beta, q0).map_err(|e| to_pyerr(py, &e))?;
        Ok(PyMadgwick { inner })
    }

    #[pyo3(signature = (gyro, acc, mag=None, dt=None))]
    fn step(
        &mut self,
        py: Python<'_>,
        gyro: [f64; 3],
        acc: [f64; 3],
        mag: Option<[f64; 3]>,
        dt: Option<f64>,
    ) -> PyResult<(f64, f64, f64, f64)> {
        let dt = dt.unwrap_or(self.inner.ts);
        let q = self.inner.step_dt(&gyro, &acc, mag.as_ref(), dt).map_err(|e| to_pyerr(py, &e))?;
        Ok((q[0], q[1], q[2], q[3]))
    }
}

/// Linear Kalman filter (eq 3.17-3.19).
#[pyclass(name = "_KalmanFilter", module = "quadid._core")]
struct PyKalman {
    inner: filters::KalmanFilter,
}

#[pymethods]
impl PyKalman {
    #[new]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        a: PyReadonlyArray2<'_, f64>,
        b: PyReadonlyArray2<'_, f64>,
        c: PyReadonlyArray2<'_, f64>,
        q: PyReadonlyArray2<'_, f64>,
        r: PyReadonlyArray2<'_, f64>,
        x0: PyReadonlyArray1<'_, f64>,
        p0: PyReadonlyArray2<'_, f64>,
    ) -> PyResult<Self> {
        let bm: Vec<Vec<f64>> = {
            let v = b.as_array();
            (0..v.nrows()).map(|i| (0..v.ncols()).map(|j| v[(i, j)]).collect()).collect()
        };
        let inner = filters::KalmanFilter::from_rows(&rows2(&a), &bm, &rows2(&c), &rows2(&q), &rows2(&r), &vec1(&x0), &rows2(&p0))
            .map_err(|e| to_pyerr(py, &e))?;
        Ok(PyKalman { inner })
    }

    fn step<'py>(
        &mut self,
        py: Python<'py>,
        y: PyReadonlyArray1<'py, f64>,
        u: PyReadonlyArray1<'py, f64>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let (y, u) = (vec1(&y), vec1(&u));
        let x = self.inner.step(&y, &u).map_err(|e| to_pyerr(py, &e))?;
        Ok(arr1(py, x.iter().copied().collect()))
    }

    #[pyo3(signature = (y, u=None))]
    fn filter<'py>(
        &mut self,
        py: Python<'py>,
        y: PyReadonlyArray2<'py, f64>,
        u: Option<PyReadonlyArray2<'py, f64>>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let y = rows2(&y);
        let u = u.map(|u| rows2(&u));
        let inner = &mut self.inner;
        let out = guarded(py, || inner.filter(&y, u.as_deref()))?;
        Ok(crate::convert::arr2_rows(py, &out))
    }

    #[getter]
    fn x<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        arr1(py, self.inner.x.iter().copied().collect())
    }

    #[getter(P)]
    fn p<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        arr2(py, quadcore::linalg::row_major(&self.inner.p))
    }
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(complementary, m)?)?;
    m.add_function(wrap_pyfunction!(ekf, m)?)?;
    m.add_function(wrap_pyfunction!(mahony, m)?)?;
    m.add_function(wrap_pyfunction!(madgwick, m)?)?;
    m.add_class::<PyComplementary>()?;
    m.add_class::<PyEkf>()?;
    m.add_class::<PyMahony>()?;
    m.add_class::<PyMadgwick>()?;
    m.add_class::<PyKalman>()?;
    Ok(())
}
