//! Bindings of `quadcore::batch`: ARX fits and structure sweeps over many record sets, run with
//! the interpreter detached (the GIL released) on a pool of `workers` threads.
//!
//! Each set's outcome is returned in place: a dict like `arx_fit`'s / `arx_sweep`'s, or the typed
//! exception instance of that set's error, so one bad set never hides the others.

use std::borrow::Cow;

use numpy::{PyReadonlyArray1, PyReadonlyArray2};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use quadcore::ident::arx::ArxOptions;
use quadcore::ident::{self, Criterion, Record, Structure, SweepGrid};
use quadcore::linalg::row_major;

use crate::convert::{arr1, arr2, flat2, slice1};
use crate::errors::{guarded, guarded_attached, to_pyerr};

type Channels<'a> = (Cow<'a, [f64]>, Vec<Cow<'a, [f64]>>);

/// Every set's records: `ys[s][r]` (N,) and `us[s][r]` (nu, N).
fn sets<'a>(ys: &'a [Vec<PyReadonlyArray1<'_, f64>>], us: &'a [Vec<PyReadonlyArray2<'_, f64>>]) -> PyResult<Vec<Vec<Channels<'a>>>> {
    if ys.len() != us.len() {
        return Err(pyo3::exceptions::PyValueError::new_err("one list of input arrays per list of output arrays"));
    }
    let mut out = Vec::with_capacity(ys.len());
    for (yset, uset) in ys.iter().zip(us) {
        if yset.len() != uset.len() {
            return Err(pyo3::exceptions::PyValueError::new_err("one input array per output array"));
        }
        let mut recs = Vec::with_capacity(yset.len());
        for (y, u) in yset.iter().zip(uset) {
            let (flat, nu, n) = flat2(u);
            let uv: Vec<Cow<'a, [f64]>> = match flat {
                Cow::Borrowed(s) => (0..nu).map(|i| Cow::Borrowed(&s[i * n..(i + 1) * n])).collect(),
                Cow::Owned(v) => (0..nu).map(|i| Cow::Owned(v[i * n..(i + 1) * n].to_vec())).collect(),
            };
            recs.push((slice1(y), uv));
        }
        out.push(recs);
    }
    Ok(out)
}

fn records<'a>(d: &'a [Vec<Channels<'_>>]) -> Vec<Vec<Record<'a>>> {
    d.iter().map(|set| set.iter().map(|(y, u)| Record::new(y, u.iter().map(|c| c.as_ref()).collect())).collect()).collect()
}

fn fit_dict<'py>(py: Python<'py>, f: &ident::ArxFit) -> PyResult<Bound<'py, PyAny>> {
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
    Ok(d.into_any())
}

fn sweep_dict<'py>(py: Python<'py>, out: &ident::SweepOutput) -> PyResult<Bound<'py, PyAny>> {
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
    Ok(d.into_any())
}

/// A set's outcome: its dict, or its typed exception instance.
fn outcome<'py, T>(
    py: Python<'py>,
    r: &quadcore::Result<T>,
    dict: impl Fn(Python<'py>, &T) -> PyResult<Bound<'py, PyAny>>,
) -> PyResult<Bound<'py, PyAny>> {
    match r {
        Ok(v) => dict(py, v),
        Err(e) => Ok(to_pyerr(py, e).into_value(py).into_bound(py).into_any()),
    }
}

/// ARX fit of one structure on every set; `workers` threads (0 = every core).
#[pyfunction]
#[pyo3(signature = (ys, us, na, nb, nk, check_excitation=true, force_qr=false, workers=0))]
#[allow(clippy::too_many_arguments)]
fn batch_arx<'py>(
    py: Python<'py>,
    ys: Vec<Vec<PyReadonlyArray1<'py, f64>>>,
    us: Vec<Vec<PyReadonlyArray2<'py, f64>>>,
    na: usize,
    nb: Vec<usize>,
    nk: Vec<usize>,
    check_excitation: bool,
    force_qr: bool,
    workers: usize,
) -> PyResult<Bound<'py, PyList>> {
    let data = sets(&ys, &us)?;
    let s = Structure { na, nb, nk };
    let opts = ArxOptions { check_excitation, force_qr };
    let fits = guarded(py, || quadcore::batch::arx_many(&records(&data), &s, &opts, workers))?;
    let out = PyList::empty(py);
    for f in &fits {
        out.append(outcome(py, f, fit_dict)?)?;
    }
    Ok(out)
}

/// Structure sweep on every set (`val_ys`/`val_us`: one validation set per set, or None).
#[pyfunction]
#[pyo3(signature = (ys, us, na, nb, nk, val_ys=None, val_us=None, criterion="aic", require_stable=true, workers=0))]
#[allow(clippy::too_many_arguments)]
fn batch_sweep<'py>(
    py: Python<'py>,
    ys: Vec<Vec<PyReadonlyArray1<'py, f64>>>,
    us: Vec<Vec<PyReadonlyArray2<'py, f64>>>,
    na: Vec<usize>,
    nb: Vec<usize>,
    nk: Vec<usize>,
    val_ys: Option<Vec<Vec<PyReadonlyArray1<'py, f64>>>>,
    val_us: Option<Vec<Vec<PyReadonlyArray2<'py, f64>>>>,
    criterion: &str,
    require_stable: bool,
    workers: usize,
) -> PyResult<Bound<'py, PyList>> {
    let est = sets(&ys, &us)?;
    let val = match (&val_ys, &val_us) {
        (Some(y), Some(u)) => Some(sets(y, u)?),
        (None, None) => None,
        _ => return Err(pyo3::exceptions::PyValueError::new_err("val_ys and val_us go together")),
    };
    let crit = match criterion {
        "aic" => Criterion::Aic,
        "fpe" => Criterion::Fpe,
        "val_fit" => Criterion::ValFit,
        other => return Err(to_pyerr(py, &quadcore::Error::invalid("criterion", other, "one of 'aic', 'fpe', 'val_fit'"))),
    };
    let grid = SweepGrid { na, nb, nk };
    let outs = guarded(py, || {
        let e = records(&est);
        let v = val.as_ref().map(|v| records(v));
        quadcore::batch::sweep_many(&e, v.as_deref(), &grid, crit, require_stable, workers)
    })?;
    let out = PyList::empty(py);
    for o in &outs {
        out.append(outcome(py, o, sweep_dict)?)?;
    }
    Ok(out)
}

/// The number of workers a batch with `requested` workers (0 = every core) and `n_sets` sets uses.
#[pyfunction]
fn batch_worker_count(py: Python<'_>, requested: usize, n_sets: usize) -> PyResult<usize> {
    guarded(py, || quadcore::batch::worker_count(requested, n_sets))
}

/// Hex BLAKE3 digest of a file's bytes (`quadcore::batch::hash_file`), read with the
/// interpreter detached; an unreadable file raises the `OSError` subclass of its cause.
#[pyfunction]
fn batch_hash_file(py: Python<'_>, path: std::path::PathBuf) -> PyResult<String> {
    let digest = py.detach(|| quadcore::batch::hash_file(&path)).map_err(|e| {
        let msg = format!("{}: {e}", path.display());
        match e.kind() {
            std::io::ErrorKind::NotFound => pyo3::exceptions::PyFileNotFoundError::new_err(msg),
            std::io::ErrorKind::PermissionDenied => pyo3::exceptions::PyPermissionError::new_err(msg),
            std::io::ErrorKind::IsADirectory => pyo3::exceptions::PyIsADirectoryError::new_err(msg),
            _ => pyo3::exceptions::PyOSError::new_err(msg),
        }
    })?;
    Ok(digest.iter().map(|b| format!("{b:02x}")).collect())
}

/// JSON text of a float64 array (`quadcore::batch::json_array`): nested lists, NaN/inf as null.
#[pyfunction]
fn batch_json_array(py: Python<'_>, a: numpy::PyReadonlyArrayDyn<'_, f64>) -> PyResult<String> {
    let view = a.as_array();
    let shape = view.shape().to_vec();
    let data: Vec<f64> = view.iter().copied().collect();
    guarded_attached(py, || quadcore::batch::json_array(&data, &shape))
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(batch_json_array, m)?)?;
    m.add_function(wrap_pyfunction!(batch_hash_file, m)?)?;
    m.add_function(wrap_pyfunction!(batch_arx, m)?)?;
    m.add_function(wrap_pyfunction!(batch_sweep, m)?)?;
    m.add_function(wrap_pyfunction!(batch_worker_count, m)?)?;
    Ok(())
}
