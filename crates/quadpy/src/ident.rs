//! Bindings of `quadcore::ident`.

use std::borrow::Cow;

use numpy::{PyReadonlyArray1, PyReadonlyArray2};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use quadcore::ident::arx::ArxOptions;
use quadcore::ident::resid::ResidSegment;
use quadcore::ident::{self, Criterion, Record, Structure, SweepGrid};
use quadcore::linalg::row_major;

use crate::convert::{arr1, arr2, arr2_rows, flat2, rows2, slice1, vec1};
use crate::errors::guarded;

/// One record's output and input channels, borrowed from C-ordered buffers or copied
/// (see `crate::convert`).
type Owned<'a> = (Cow<'a, [f64]>, Vec<Cow<'a, [f64]>>);

fn owned<'a>(ys: &'a [PyReadonlyArray1<'_, f64>], us: &'a [PyReadonlyArray2<'_, f64>]) -> PyResult<Vec<Owned<'a>>> {
    if ys.len() != us.len() {
        return Err(pyo3::exceptions::PyValueError::new_err("one input array per output array"));
    }
    let mut out = Vec::with_capacity(ys.len());
    for (y, u) in ys.iter().zip(us) {
        let (flat, nu, n) = flat2(u);
        let uv: Vec<Cow<'a, [f64]>> = match flat {
            Cow::Borrowed(s) => (0..nu).map(|i| Cow::Borrowed(&s[i * n..(i + 1) * n])).collect(),
            Cow::Owned(v) => (0..nu).map(|i| Cow::Owned(v[i * n..(i + 1) * n].to_vec())).collect(),
        };
        out.push((slice1(y), uv));
    }
    Ok(out)
}

fn records<'a>(d: &'a [Owned<'_>]) -> Vec<Record<'a>> {
    d.iter().map(|(y, u)| Record::new(y, u.iter().map(|c| c.as_ref()).collect())).collect()
}

fn fit_dict<'py>(py: Python<'py>, f: &ident::ArxFit) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("params", arr1(py, f.params.clone()))?;
    d.set_item("cov", arr2(py, row_major(&f.cov)))?;
    d.set_item("rss", f.rss)?;
    d.set_item("n_obs", f.n_obs)?;
    d.set_item("t0", f.t0)?;
    d.set_item("noise_variance", f.noise_variance())?;
    d.set_item("sigma2", f.sigma2())?;
    d.set_item("aic", f.aic())?;
    d.set_item("fpe", f.fpe())?;
    d.set_item("solver", f.solver.as_str())?;
    d.set_item("cond", f.cond)?;
    d.set_item("excitation", f.excitation.clone())?;
    Ok(d)
}

/// ARX least squares over records `ys[r]` (N_r,) and `us[r]` (nu, N_r).
#[pyfunction]
#[pyo3(signature = (ys, us, na, nb, nk, check_excitation=true, force_qr=false))]
#[allow(clippy::too_many_arguments)]
fn arx_fit<'py>(
    py: Python<'py>,
    ys: Vec<PyReadonlyArray1<'py, f64>>,
    us: Vec<PyReadonlyArray2<'py, f64>>,
    na: usize,
    nb: Vec<usize>,
    nk: Vec<usize>,
    check_excitation: bool,
    force_qr: bool,
) -> PyResult<Bound<'py, PyDict>> {
    let data = owned(&ys, &us)?;
    let s = Structure { na, nb, nk };
    let opts = ArxOptions { check_excitation, force_qr };
    let fit = guarded(py, || ident::arx(&records(&data), &s, &opts))?;
    fit_dict(py, &fit)
}

/// Instrumental variables with ARX-simulated instruments.
#[pyfunction]
#[pyo3(signature = (ys, us, na, nb, nk, iterations=1))]
fn iv_fit<'py>(
    py: Python<'py>,
    ys: Vec<PyReadonlyArray1<'py, f64>>,
    us: Vec<PyReadonlyArray2<'py, f64>>,
    na: usize,
    nb: Vec<usize>,
    nk: Vec<usize>,
    iterations: usize,
) -> PyResult<Bound<'py, PyDict>> {
    let data = owned(&ys, &us)?;
    let s = Structure { na, nb, nk };
    let fit = guarded(py, || ident::iv(&records(&data), &s, iterations))?;
    fit_dict(py, &fit)
}

/// Structure sweep; returns the table as column lists plus the best index.
#[pyfunction]
#[pyo3(signature = (ys, us, na, nb, nk, val_ys=None, val_us=None, criterion="aic", require_stable=true))]
#[allow(clippy::too_many_arguments)]
fn arx_sweep<'py>(
    py: Python<'py>,
    ys: Vec<PyReadonlyArray1<'py, f64>>,
    us: Vec<PyReadonlyArray2<'py, f64>>,
    na: Vec<usize>,
    nb: Vec<usize>,
    nk: Vec<usize>,
    val_ys: Option<Vec<PyReadonlyArray1<'py, f64>>>,
    val_us: Option<Vec<PyReadonlyArray2<'py, f64>>>,
    criterion: &str,
    require_stable: bool,
) -> PyResult<Bound<'py, PyDict>> {
    let est = owned(&ys, &us)?;
    let val = match (&val_ys, &val_us) {
        (Some(y), Some(u)) => Some(owned(y, u)?),
        (None, None) => None,
        _ => return Err(pyo3::exceptions::PyValueError::new_err("val_ys and val_us go together")),
    };
    let crit = match criterion {
        "aic" => Criterion::Aic,
        "fpe" => Criterion::Fpe,
        "val_fit" => Criterion::ValFit,
        other => {
            return Err(crate::errors::to_pyerr(py, &quadcore::Error::invalid("criterion", other, "one of 'aic', 'fpe', 'val_fit'")));
        }
    };
    let grid = SweepGrid { na, nb, nk };
    let out = guarded(py, || {
        let e = records(&est);
        let v = val.as_ref().map(|v| records(v));
        ident::sweep(&e, &grid, v.as_deref(), crit, require_stable)
    })?;
    let d = PyDict::new(py);
    let col = |f: &dyn Fn(&ident::SweepRow) -> f64| out.rows.iter().map(f).collect::<Vec<f64>>();
    d.set_item("na", out.rows.iter().map(|r| r.na).collect::<Vec<_>>())?;
    d.set_item("nb", out.rows.iter().map(|r| r.nb).collect::<Vec<_>>())?;
    d.set_item("nk", out.rows.iter().map(|r| r.nk).collect::<Vec<_>>())?;
    d.set_item("n_params", out.rows.iter().map(|r| r.n_params).collect::<Vec<_>>())?;
    d.set_item("loss", col(&|r| r.loss))?;
    d.set_item("aic", col(&|r| r.aic))?;
    d.set_item("fpe", col(&|r| r.fpe))?;
    d.set_item("val_fit", out.rows.iter().map(|r| r.val_fit).collect::<Vec<_>>())?;
    d.set_item("max_pole_radius", col(&|r| r.max_pole_radius))?;
    d.set_item("status", out.rows.iter().map(|r| r.status.as_str()).collect::<Vec<_>>())?;
    d.set_item("solver", out.rows.iter().map(|r| r.solver.map(|s| s.as_str())).collect::<Vec<_>>())?;
    d.set_item("cond", col(&|r| r.cond))?;
    let params = PyList::empty(py);
    for r in &out.rows {
        params.append(arr1(py, r.params.clone()))?;
    }
    d.set_item("params", params)?;
    d.set_item("best", out.best)?;
    d.set_item("n_obs", out.n_obs)?;
    d.set_item("t0", out.t0)?;
    Ok(d)
}

/// Simulation of A y = B u with initial outputs `init`; `u` is (nu, N).
#[pyfunction]
fn simulate<'py>(
    py: Python<'py>,
    a: PyReadonlyArray1<'py, f64>,
    b: Vec<PyReadonlyArray1<'py, f64>>,
    u: PyReadonlyArray2<'py, f64>,
    init: PyReadonlyArray1<'py, f64>,
) -> PyResult<Bound<'py, numpy::PyArray1<f64>>> {
    let a = vec1(&a);
    let b: Vec<Vec<f64>> = b.iter().map(vec1).collect();
    let u = rows2(&u);
    let init = vec1(&init);
    let y = guarded(py, || {
        let us: Vec<&[f64]> = u.iter().map(|c| c.as_slice()).collect();
        ident::simulate(&a, &b, &us, &init)
    })?;
    Ok(arr1(py, y))
}

/// k-step prediction of one record (horizon None = simulation).
#[pyfunction]
#[pyo3(signature = (a, b, y, u, horizon=None))]
fn predict<'py>(
    py: Python<'py>,
    a: PyReadonlyArray1<'py, f64>,
    b: Vec<PyReadonlyArray1<'py, f64>>,
    y: PyReadonlyArray1<'py, f64>,
    u: PyReadonlyArray2<'py, f64>,
    horizon: Option<usize>,
) -> PyResult<Bound<'py, numpy::PyArray1<f64>>> {
    let a = vec1(&a);
    let b: Vec<Vec<f64>> = b.iter().map(vec1).collect();
    let y = vec1(&y);
    let u = rows2(&u);
    let out = guarded(py, || {
        let rec = Record::new(&y, u.iter().map(|c| c.as_slice()).collect());
        ident::predict(&a, &b, &rec, horizon)
    })?;
    Ok(arr1(py, out))
}

/// Residual analysis over segments `es[r]` (N_r,) and `us[r]` (nu, N_r).
#[pyfunction]
fn resid<'py>(
    py: Python<'py>,
    es: Vec<PyReadonlyArray1<'py, f64>>,
    us: Vec<PyReadonlyArray2<'py, f64>>,
    max_lag: usize,
    confidence: f64,
) -> PyResult<Bound<'py, PyDict>> {
    let data = owned(&es, &us)?;
    let r = guarded(py, || {
        let segs: Vec<ResidSegment<'_>> = data.iter().map(|(e, u)| ResidSegment { e, u: u.iter().map(|c| c.as_ref()).collect() }).collect();
        ident::resid(&segs, max_lag, confidence)
    })?;
    let d = PyDict::new(py);
    d.set_item("max_lag", r.max_lag)?;
    d.set_item("n", r.n)?;
    d.set_item("autocorr", arr1(py, r.autocorr))?;
    d.set_item("crosscorr", arr2_rows(py, &r.crosscorr))?;
    d.set_item("bound", r.bound)?;
    d.set_item("confidence", r.confidence)?;
    d.set_item("q_white", r.q_white)?;
    d.set_item("p_white", r.p_white)?;
    d.set_item("q_indep", r.q_indep)?;
    d.set_item("p_indep", r.p_indep)?;
    d.set_item("n_outside_auto", r.n_outside_auto)?;
    d.set_item("n_outside_cross", r.n_outside_cross)?;
    d.set_item("white", r.white)?;
    d.set_item("independent", r.independent)?;
    Ok(d)
}

#[pyfunction]
fn prbs<'py>(
    py: Python<'py>,
    nbits: u32,
    clock: usize,
    amplitude: f64,
    n_samples: usize,
    state: u32,
) -> PyResult<Bound<'py, numpy::PyArray1<f64>>> {
    let v = guarded(py, || ident::prbs(nbits, clock, amplitude, n_samples, state))?;
    Ok(arr1(py, v))
}

#[pyfunction]
fn prbs_design<'py>(py: Python<'py>, tau_min: f64, tau_max: f64, ts: f64, ratio: f64) -> PyResult<Bound<'py, PyDict>> {
    let p = guarded(py, || ident::prbs_design(tau_min, tau_max, ts, ratio))?;
    let d = PyDict::new(py);
    d.set_item("nbits", p.nbits)?;
    d.set_item("length", p.length)?;
    d.set_item("clock", p.clock)?;
    d.set_item("dt", p.dt)?;
    d.set_item("dt_exact", p.dt_exact)?;
    d.set_item("period", p.period)?;
    d.set_item("period_ratio", p.period_ratio)?;
    Ok(d)
}

#[pyfunction]
#[pyo3(signature = (u, max_order=None))]
fn excitation_order(py: Python<'_>, u: PyReadonlyArray1<'_, f64>, max_order: Option<usize>) -> PyResult<usize> {
    let u = vec1(&u);
    guarded(py, || ident::excitation_order(&u, max_order))
}

/// Fit % of `yhat` against `y` over samples `t0..N-1`.
#[pyfunction]
fn fit_percent(py: Python<'_>, y: PyReadonlyArray1<'_, f64>, yhat: PyReadonlyArray1<'_, f64>, t0: usize) -> PyResult<f64> {
    let (y, yhat) = (slice1(&y), slice1(&yhat));
    guarded(py, || ident::fit_percent(&y, &yhat, t0))
}

#[pyfunction]
fn chi2_sf(x: f64, dof: f64) -> f64 {
    quadcore::stats::chi2_sf(x, dof)
}

#[pyfunction]
fn norm_ppf(p: f64) -> f64 {
    quadcore::stats::norm_ppf(p)
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(arx_fit, m)?)?;
    m.add_function(wrap_pyfunction!(iv_fit, m)?)?;
    m.add_function(wrap_pyfunction!(arx_sweep, m)?)?;
    m.add_function(wrap_pyfunction!(simulate, m)?)?;
    m.add_function(wrap_pyfunction!(predict, m)?)?;
    m.add_function(wrap_pyfunction!(resid, m)?)?;
    m.add_function(wrap_pyfunction!(prbs, m)?)?;
    m.add_function(wrap_pyfunction!(prbs_design, m)?)?;
    m.add_function(wrap_pyfunction!(excitation_order, m)?)?;
    m.add_function(wrap_pyfunction!(fit_percent, m)?)?;
    m.add_function(wrap_pyfunction!(chi2_sf, m)?)?;
    m.add_function(wrap_pyfunction!(norm_ppf, m)?)?;
    m.add_function(wrap_pyfunction!(step_response, m)?)?;
    register_freq(m)?;
    register_pem(m)?;
    Ok(())
}

// -- frequency domain --

use quadcore::ident::freq::{self, Complex64, LagWindow, PolyParts};
use quadcore::vibration::{Detrend, SegmentOptions, Window};

fn cplx_dict<'py>(py: Python<'py>, d: &Bound<'py, PyDict>, key: &str, rows: &[Vec<Complex64>]) -> PyResult<()> {
    let re: Vec<Vec<f64>> = rows.iter().map(|r| r.iter().map(|c| c.re).collect()).collect();
    let im: Vec<Vec<f64>> = rows.iter().map(|r| r.iter().map(|c| c.im).collect()).collect();
    d.set_item(format!("{key}_re"), arr2_rows(py, &re))?;
    d.set_item(format!("{key}_im"), arr2_rows(py, &im))?;
    Ok(())
}

/// Polynomial-model pieces copied from numpy (coefficient rows are short).
struct PolyOwned {
    a: Vec<f64>,
    b: Vec<Vec<f64>>,
    f: Vec<Vec<f64>>,
}

impl PolyOwned {
    fn parts(&self, nb: Vec<usize>, nk: Vec<usize>, b_offset: Vec<usize>, f_offset: Vec<usize>, n_params: usize) -> PolyParts<'_> {
        PolyParts {
            a: &self.a,
            b: self.b.iter().map(|r| r.as_slice()).collect(),
            nb,
            nk,
            f: self.f.iter().map(|r| r.as_slice()).collect(),
            b_offset,
            f_offset,
            n_params,
        }
    }
}

/// Response of a polynomial model on `w` (rad/sample), with first-order bands when `cov` is given.
#[pyfunction]
#[pyo3(signature = (a, b, nb, nk, f, b_offset, f_offset, n_params, w, cov=None))]
#[allow(clippy::too_many_arguments)]
fn freq_poly_response<'py>(
    py: Python<'py>,
    a: PyReadonlyArray1<'py, f64>,
    b: Vec<PyReadonlyArray1<'py, f64>>,
    nb: Vec<usize>,
    nk: Vec<usize>,
    f: Vec<PyReadonlyArray1<'py, f64>>,
    b_offset: Vec<usize>,
    f_offset: Vec<usize>,
    n_params: usize,
    w: PyReadonlyArray1<'py, f64>,
    cov: Option<PyReadonlyArray2<'py, f64>>,
) -> PyResult<Bound<'py, PyDict>> {
    let po = PolyOwned { a: vec1(&a), b: b.iter().map(vec1).collect(), f: f.iter().map(vec1).collect() };
    let w = vec1(&w);
    let cov = cov.map(|c| flat2(&c).0.into_owned());
    let r = guarded(py, || {
        let p = po.parts(nb, nk, b_offset, f_offset, n_params);
        freq::poly_response(&p, &w, cov.as_deref())
    })?;
    let d = PyDict::new(py);
    cplx_dict(py, &d, "g", &r.g)?;
    if !r.var_re.is_empty() {
        d.set_item("var_re", arr2_rows(py, &r.var_re))?;
        d.set_item("var_im", arr2_rows(py, &r.var_im))?;
        d.set_item("cov_reim", arr2_rows(py, &r.cov_reim))?;
        d.set_item("sd_mag", arr2_rows(py, &r.sd_mag))?;
        d.set_item("sd_phase", arr2_rows(py, &r.sd_phase))?;
    }
    Ok(d)
}

/// Seeded Monte Carlo spread of a polynomial model's response.
#[pyfunction]
#[allow(clippy::too_many_arguments)]
fn freq_poly_response_mc<'py>(
    py: Python<'py>,
    a: PyReadonlyArray1<'py, f64>,
    b: Vec<PyReadonlyArray1<'py, f64>>,
    nb: Vec<usize>,
    nk: Vec<usize>,
    f: Vec<PyReadonlyArray1<'py, f64>>,
    b_offset: Vec<usize>,
    f_offset: Vec<usize>,
    theta: PyReadonlyArray1<'py, f64>,
    w: PyReadonlyArray1<'py, f64>,
    cov: PyReadonlyArray2<'py, f64>,
    n_draws: usize,
    seed: u64,
) -> PyResult<Bound<'py, PyDict>> {
    let po = PolyOwned { a: vec1(&a), b: b.iter().map(vec1).collect(), f: f.iter().map(vec1).collect() };
    let (w, theta) = (vec1(&w), vec1(&theta));
    let cov = flat2(&cov).0.into_owned();
    let n_params = theta.len();
    let r = guarded(py, || {
        let p = po.parts(nb, nk, b_offset, f_offset, n_params);
        freq::poly_response_mc(&p, &theta, &w, &cov, n_draws, seed)
    })?;
    let d = PyDict::new(py);
    d.set_item("sd_mag", arr2_rows(py, &r.sd_mag))?;
    d.set_item("sd_phase", arr2_rows(py, &r.sd_phase))?;
    d.set_item("n_draws", r.n_draws)?;
    d.set_item("seed", r.seed)?;
    Ok(d)
}

/// Blackman-Tukey spectral analysis; `u` is (nu, N).
#[pyfunction]
fn freq_spa<'py>(
    py: Python<'py>,
    y: PyReadonlyArray1<'py, f64>,
    u: PyReadonlyArray2<'py, f64>,
    w: PyReadonlyArray1<'py, f64>,
    gamma: usize,
    window: &str,
) -> PyResult<Bound<'py, PyDict>> {
    let (y, w) = (slice1(&y), vec1(&w));
    let (flat, nu, n) = flat2(&u);
    let win = LagWindow::from_name(window).map_err(|e| crate::errors::to_pyerr(py, &e))?;
    let r = guarded(py, || {
        let us: Vec<&[f64]> = (0..nu).map(|i| &flat[i * n..(i + 1) * n]).collect();
        freq::spa(&y, &us, &w, gamma, win)
    })?;
    let d = PyDict::new(py);
    cplx_dict(py, &d, "g", &r.g)?;
    d.set_item("sd", arr2_rows(py, &r.sd))?;
    d.set_item("phi_v", arr1(py, r.phi_v))?;
    d.set_item("coherence", arr1(py, r.coherence))?;
    d.set_item("gamma", r.gamma)?;
    d.set_item("c_w", r.c_w)?;
    Ok(d)
}

/// Smoothed empirical transfer-function estimate of a single-input record.
#[pyfunction]
fn freq_etfe<'py>(
    py: Python<'py>,
    y: PyReadonlyArray1<'py, f64>,
    u: PyReadonlyArray1<'py, f64>,
    smoothing: usize,
) -> PyResult<Bound<'py, PyDict>> {
    let (y, u) = (slice1(&y), slice1(&u));
    let r = guarded(py, || freq::etfe(&y, &u, smoothing))?;
    let d = PyDict::new(py);
    d.set_item("w", arr1(py, r.w))?;
    cplx_dict(py, &d, "g", &[r.g])?;
    d.set_item("sd", arr1(py, r.sd))?;
    d.set_item("phi_v", arr1(py, r.phi_v))?;
    Ok(d)
}

/// Welch cross-spectral estimate G = P_ry / P_ru (H1 with r = u, indirect with a reference r).
#[pyfunction]
#[pyo3(signature = (r, u, y, fs, window="hann", nperseg=None, noverlap=None, nfft=None, detrend="constant"))]
#[allow(clippy::too_many_arguments)]
fn freq_reference<'py>(
    py: Python<'py>,
    r: PyReadonlyArray1<'py, f64>,
    u: PyReadonlyArray1<'py, f64>,
    y: PyReadonlyArray1<'py, f64>,
    fs: f64,
    window: &str,
    nperseg: Option<usize>,
    noverlap: Option<usize>,
    nfft: Option<usize>,
    detrend: &str,
) -> PyResult<Bound<'py, PyDict>> {
    let (r, u, y) = (slice1(&r), slice1(&u), slice1(&y));
    let to = |e: quadcore::Error| crate::errors::to_pyerr(py, &e);
    let opts = SegmentOptions {
        window: Window::from_name(window, None).map_err(to)?,
        nperseg,
        noverlap,
        nfft,
        detrend: Detrend::from_name(detrend).map_err(to)?,
        ..Default::default()
    };
    let o = guarded(py, || freq::reference_frf(&r, &u, &y, fs, &opts))?;
    let d = PyDict::new(py);
    d.set_item("freqs", arr1(py, o.freqs))?;
    cplx_dict(py, &d, "g", &[o.g])?;
    d.set_item("sd", arr1(py, o.sd))?;
    d.set_item("coh_ry", arr1(py, o.coh_ry))?;
    d.set_item("coh_ru", arr1(py, o.coh_ru))?;
    d.set_item("n_segments", o.n_segments)?;
    d.set_item("n_eff", o.n_eff)?;
    d.set_item("nperseg", o.nperseg)?;
    Ok(d)
}

fn register_freq(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(freq_poly_response, m)?)?;
    m.add_function(wrap_pyfunction!(freq_poly_response_mc, m)?)?;
    m.add_function(wrap_pyfunction!(freq_spa, m)?)?;
    m.add_function(wrap_pyfunction!(freq_etfe, m)?)?;
    m.add_function(wrap_pyfunction!(freq_reference, m)?)?;
    Ok(())
}

// ---- prediction-error models (ARMAX, OE, BJ, PEM, IV4) ----------------------------------

use quadcore::ident::{PemOptions, PolyStructure, Polys};

fn pem_dict<'py>(py: Python<'py>, f: &ident::PemFit) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("params", arr1(py, f.params.clone()))?;
    d.set_item("cov", arr2(py, row_major(&f.cov)))?;
    d.set_item("rss", f.rss)?;
    d.set_item("n_obs", f.n_obs)?;
    d.set_item("t0", f.t0)?;
    d.set_item("noise_variance", f.noise_variance())?;
    d.set_item("sigma2", f.sigma2())?;
    d.set_item("aic", f.aic())?;
    d.set_item("fpe", f.fpe())?;
    d.set_item("cond", f.cond)?;
    d.set_item("termination", f.termination.as_str())?;
    d.set_item("converged", f.termination.converged())?;
    d.set_item("iterations", f.iterations)?;
    d.set_item("init", arr1(py, f.init.clone()))?;
    d.set_item("init_reflected", f.init_reflected)?;
    let h = PyDict::new(py);
    h.set_item("loss", f.history.iter().map(|r| r.loss).collect::<Vec<_>>())?;
    h.set_item("lambda", f.history.iter().map(|r| r.lambda).collect::<Vec<_>>())?;
    h.set_item("step", f.history.iter().map(|r| r.step).collect::<Vec<_>>())?;
    h.set_item("expected", f.history.iter().map(|r| r.expected).collect::<Vec<_>>())?;
    h.set_item("reflected", f.history.iter().map(|r| r.reflected).collect::<Vec<_>>())?;
    d.set_item("history", h)?;
    Ok(d)
}

/// Prediction-error fit of the general structure; `init` = starting parameters (a, b, c, d, f)
/// or None for the built-in initial estimate.
#[pyfunction]
#[pyo3(signature = (ys, us, na, nb, nc, nd, nf, nk, init=None, max_iter=100, tol=1e-18, tol_step=1e-10))]
#[allow(clippy::too_many_arguments)]
fn pem_fit<'py>(
    py: Python<'py>,
    ys: Vec<PyReadonlyArray1<'py, f64>>,
    us: Vec<PyReadonlyArray2<'py, f64>>,
    na: usize,
    nb: Vec<usize>,
    nc: usize,
    nd: usize,
    nf: Vec<usize>,
    nk: Vec<usize>,
    init: Option<PyReadonlyArray1<'py, f64>>,
    max_iter: usize,
    tol: f64,
    tol_step: f64,
) -> PyResult<Bound<'py, PyDict>> {
    let data = owned(&ys, &us)?;
    let s = PolyStructure { na, nb, nc, nd, nf, nk };
    let init = init.as_ref().map(vec1);
    let opts = PemOptions { max_iter, tol, tol_step };
    let fit = guarded(py, || ident::pem(&records(&data), &s, init.as_deref(), &opts))?;
    pem_dict(py, &fit)
}

/// Four-stage IV of an ARX structure.
#[pyfunction]
fn iv4_fit<'py>(
    py: Python<'py>,
    ys: Vec<PyReadonlyArray1<'py, f64>>,
    us: Vec<PyReadonlyArray2<'py, f64>>,
    na: usize,
    nb: Vec<usize>,
    nk: Vec<usize>,
) -> PyResult<Bound<'py, PyDict>> {
    let data = owned(&ys, &us)?;
    let s = Structure { na, nb, nk };
    let fit = guarded(py, || ident::iv4(&records(&data), &s))?;
    fit_dict(py, &fit)
}

/// k-step prediction (horizon None = simulation) of the general model; `a`, `c`, `d`, `f[i]`
/// without their leading 1, `b[i]` with its delay zeros.
#[pyfunction]
#[pyo3(signature = (a, b, c, d, f, y, u, horizon=None))]
#[allow(clippy::too_many_arguments)]
fn poly_predict<'py>(
    py: Python<'py>,
    a: PyReadonlyArray1<'py, f64>,
    b: Vec<PyReadonlyArray1<'py, f64>>,
    c: PyReadonlyArray1<'py, f64>,
    d: PyReadonlyArray1<'py, f64>,
    f: Vec<PyReadonlyArray1<'py, f64>>,
    y: PyReadonlyArray1<'py, f64>,
    u: PyReadonlyArray2<'py, f64>,
    horizon: Option<usize>,
) -> PyResult<Bound<'py, numpy::PyArray1<f64>>> {
    let p = Polys { a: vec1(&a), b: b.iter().map(vec1).collect(), c: vec1(&c), d: vec1(&d), f: f.iter().map(vec1).collect() };
    let y = vec1(&y);
    let u = rows2(&u);
    let out = guarded(py, || {
        let rec = Record::new(&y, u.iter().map(|c| c.as_slice()).collect());
        ident::poly_predict(&p, &rec, horizon)
    })?;
    Ok(arr1(py, out))
}

/// Structure sweep of prediction-error models, fitted in parallel. `structures` lists
/// `(na, nb, nc, nd, nf, nk)` with nb, nf, nk shared by every input.
#[pyfunction]
#[pyo3(signature = (ys, us, structures, val_ys=None, val_us=None, max_iter=100))]
#[allow(clippy::too_many_arguments)]
fn pem_sweep<'py>(
    py: Python<'py>,
    ys: Vec<PyReadonlyArray1<'py, f64>>,
    us: Vec<PyReadonlyArray2<'py, f64>>,
    structures: Vec<(usize, usize, usize, usize, usize, usize)>,
    val_ys: Option<Vec<PyReadonlyArray1<'py, f64>>>,
    val_us: Option<Vec<PyReadonlyArray2<'py, f64>>>,
    max_iter: usize,
) -> PyResult<Bound<'py, PyDict>> {
    let est = owned(&ys, &us)?;
    let val = match (&val_ys, &val_us) {
        (Some(y), Some(u)) => Some(owned(y, u)?),
        (None, None) => None,
        _ => return Err(pyo3::exceptions::PyValueError::new_err("val_ys and val_us go together")),
    };
    let opts = PemOptions { max_iter, ..Default::default() };
    let rows = guarded(py, || {
        let e = records(&est);
        let v = val.as_ref().map(|v| records(v));
        ident::pem::pem_sweep(&e, &structures, v.as_deref(), &opts)
    })?;
    let d = PyDict::new(py);
    let col = |f: &dyn Fn(&ident::pem::PemSweepRow) -> f64| rows.iter().map(f).collect::<Vec<f64>>();
    d.set_item("loss", col(&|r| r.loss))?;
    d.set_item("aic", col(&|r| r.aic))?;
    d.set_item("fpe", col(&|r| r.fpe))?;
    d.set_item("n_obs", rows.iter().map(|r| r.n_obs).collect::<Vec<_>>())?;
    d.set_item("val_fit", rows.iter().map(|r| r.val_fit).collect::<Vec<_>>())?;
    d.set_item("status", rows.iter().map(|r| r.status.clone()).collect::<Vec<_>>())?;
    d.set_item("termination", rows.iter().map(|r| r.termination.map(|t| t.as_str())).collect::<Vec<_>>())?;
    d.set_item("gap", col(&|r| r.gap))?;
    let params = PyList::empty(py);
    for r in &rows {
        params.append(arr1(py, r.params.clone()))?;
    }
    d.set_item("params", params)?;
    Ok(d)
}

pub fn register_pem(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(pem_fit, m)?)?;
    m.add_function(wrap_pyfunction!(iv4_fit, m)?)?;
    m.add_function(wrap_pyfunction!(poly_predict, m)?)?;
    m.add_function(wrap_pyfunction!(pem_sweep, m)?)?;
    Ok(())
}

// -- step responses (quadcore::ident::steps) --------------------------------------------

/// Closed-loop step response setpoint -> output over overlapping windows of the records
/// `setpoints[r]`, `outputs[r]` (see `quadcore::ident::steps`).
#[pyfunction]
#[pyo3(signature = (setpoints, outputs, ts, window, overlap, taper, response, reg, min_activity, settle_band))]
#[allow(clippy::too_many_arguments)]
fn step_response<'py>(
    py: Python<'py>,
    setpoints: Vec<PyReadonlyArray1<'py, f64>>,
    outputs: Vec<PyReadonlyArray1<'py, f64>>,
    ts: f64,
    window: usize,
    overlap: f64,
    taper: f64,
    response: usize,
    reg: f64,
    min_activity: f64,
    settle_band: f64,
) -> PyResult<Bound<'py, PyDict>> {
    use quadcore::ident::steps::{step_response as run, StepOptions};
    let sps: Vec<Cow<'_, [f64]>> = setpoints.iter().map(slice1).collect();
    let outs: Vec<Cow<'_, [f64]>> = outputs.iter().map(slice1).collect();
    let opts = StepOptions { window, overlap, taper, response, reg, min_activity, settle_band };
    let res = {
        let sp: Vec<&[f64]> = sps.iter().map(|c| c.as_ref()).collect();
        let ou: Vec<&[f64]> = outs.iter().map(|c| c.as_ref()).collect();
        guarded(py, || run(&sp, &ou, ts, &opts))?
    };
    let d = PyDict::new(py);
    d.set_item("ts", res.ts)?;
    d.set_item("mean", arr1(py, res.mean.clone()))?;
    d.set_item("spread", arr1(py, res.spread.clone()))?;
    d.set_item("responses", arr2_rows(py, &res.responses))?;
    d.set_item("weights", arr1(py, res.weights.clone()))?;
    let wl = PyList::empty(py);
    for w in &res.windows {
        wl.append((w.record, w.start, w.activity, w.used))?;
    }
    d.set_item("windows", wl)?;
    d.set_item("final_value", res.final_value)?;
    d.set_item("peak", res.peak)?;
    d.set_item("peak_time", res.peak_time)?;
    d.set_item("rise_time", res.rise_time)?;
    d.set_item("overshoot", res.overshoot)?;
    d.set_item("settling_time", res.settling_time)?;
    d.set_item("hop", res.options.hop())?;
    Ok(d)
}
