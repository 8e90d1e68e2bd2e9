//! Bindings of `quadcore::anfis`.
//!
//! Owns: the conversion of networks (MF kind, per-input MF parameter arrays, rule index lists,
//! consequent matrix) and training results between numpy and quadcore. Leaves to others: every
//! numerical step (`quadcore::anfis`) and the validation and result objects (`quadid.anfis`).

use numpy::{PyReadonlyArray1, PyReadonlyArray2};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use quadcore::anfis::{self, Anfis, Inputs, MfKind, Order, RuleBase, SelectMethod, SelectOptions, TrainOptions};
use quadcore::Error;

use crate::convert::{arr1, arr2, flat2, slice1, vec1};
use crate::errors::{guarded, to_pyerr};

fn mfs_from(py: Python<'_>, kind: MfKind, mfs: &[PyReadonlyArray2<'_, f64>]) -> PyResult<Vec<Vec<[f64; 4]>>> {
    let np = kind.n_params();
    let mut out = Vec::with_capacity(mfs.len());
    for (i, a) in mfs.iter().enumerate() {
        let (flat, r, c) = flat2(a);
        if c != np {
            return Err(to_pyerr(
                py,
                &Error::shape(&format!("mfs[{i}]"), format!("(n_mfs, {np}) for {} MFs", kind.as_str()), format!("({r}, {c})")),
            ));
        }
        out.push(
            (0..r)
                .map(|j| {
                    let mut p = [0.0; 4];
                    p[..np].copy_from_slice(&flat[j * np..(j + 1) * np]);
                    p
                })
                .collect(),
        );
    }
    Ok(out)
}

fn mfs_to<'py>(py: Python<'py>, m: &[Vec<[f64; 4]>], kind: MfKind) -> PyResult<Bound<'py, PyList>> {
    let np = kind.n_params();
    let l = PyList::empty(py);
    for mf in m {
        let data: Vec<f64> = mf.iter().flat_map(|p| p[..np].iter().copied()).collect();
        l.append(arr2(py, (mf.len(), np, data)))?;
    }
    Ok(l)
}

fn kind_of(py: Python<'_>, s: &str) -> PyResult<MfKind> {
    MfKind::parse(s).map_err(|e| to_pyerr(py, &e))
}

fn order_of(py: Python<'_>, o: usize) -> PyResult<Order> {
    Order::parse(o).map_err(|e| to_pyerr(py, &e))
}

#[allow(clippy::too_many_arguments)]
fn network(
    py: Python<'_>,
    kind: &str,
    mfs: &[PyReadonlyArray2<'_, f64>],
    rules: Vec<Vec<usize>>,
    order: usize,
    consequents: &PyReadonlyArray2<'_, f64>,
) -> PyResult<Anfis> {
    let k = kind_of(py, kind)?;
    let o = order_of(py, order)?;
    let m = mfs_from(py, k, mfs)?;
    let (c, _, _) = flat2(consequents);
    Anfis::new(k, m, rules, o, c.into_owned()).map_err(|e| to_pyerr(py, &e))
}

fn inputs<'a>(py: Python<'_>, flat: &'a [f64], n: usize, what: &str) -> PyResult<Inputs<'a>> {
    Inputs::new(flat, n, what).map_err(|e| to_pyerr(py, &e))
}

/// Initial rule base: `init` is "grid" (`mfs` per input), "subtractive" (`radius`) or "fcm"
/// (`clusters`, `exponent`, `max_iter`, `tol`, `seed`).
#[pyfunction]
#[pyo3(signature = (x, y, init, kind, mfs, order, radius, clusters, exponent, max_iter, tol, seed))]
#[allow(clippy::too_many_arguments)]
fn anfis_init<'py>(
    py: Python<'py>,
    x: PyReadonlyArray2<'py, f64>,
    y: PyReadonlyArray1<'py, f64>,
    init: &str,
    kind: &str,
    mfs: Vec<usize>,
    order: usize,
    radius: f64,
    clusters: usize,
    exponent: f64,
    max_iter: usize,
    tol: f64,
    seed: u64,
) -> PyResult<Bound<'py, PyDict>> {
    let k = kind_of(py, kind)?;
    let o = order_of(py, order)?;
    let (flat, _, n) = flat2(&x);
    let xi = inputs(py, &flat, n, "X")?;
    let y = slice1(&y);
    let d = PyDict::new(py);
    let rb: RuleBase = match init {
        "grid" => guarded(py, || anfis::grid(&xi, &mfs, k, o))?,
        "subtractive" | "fcm" if k != MfKind::Gaussian => {
            return Err(to_pyerr(py, &Error::invalid("mf", kind, "clustering initialisations ('subtractive', 'fcm') give Gaussian MFs")));
        }
        "subtractive" => guarded(py, || anfis::subtractive(&xi, &y, radius, o))?,
        "fcm" => {
            let f = guarded(py, || anfis::fcm(&xi, &y, clusters, exponent, max_iter, tol, seed, o))?;
            d.set_item("iterations", f.iterations)?;
            d.set_item("objective", f.objective)?;
            d.set_item("converged", f.converged)?;
            d.set_item("seed", f.seed)?;
            f.base
        }
        other => return Err(to_pyerr(py, &Error::invalid("init", other, "one of 'grid', 'subtractive', 'fcm'"))),
    };
    d.set_item("kind", rb.kind.as_str())?;
    d.set_item("mfs", mfs_to(py, &rb.mfs, rb.kind)?)?;
    d.set_item("rules", rb.rules.clone())?;
    Ok(d)
}

/// Hybrid learning from the given premises and rules.
#[pyfunction]
#[pyo3(signature = (x, y, x_check, y_check, kind, mfs, rules, order, epochs, goal, step, grow, shrink))]
#[allow(clippy::too_many_arguments)]
fn anfis_train<'py>(
    py: Python<'py>,
    x: PyReadonlyArray2<'py, f64>,
    y: PyReadonlyArray1<'py, f64>,
    x_check: Option<PyReadonlyArray2<'py, f64>>,
    y_check: Option<PyReadonlyArray1<'py, f64>>,
    kind: &str,
    mfs: Vec<PyReadonlyArray2<'py, f64>>,
    rules: Vec<Vec<usize>>,
    order: usize,
    epochs: usize,
    goal: f64,
    step: f64,
    grow: f64,
    shrink: f64,
) -> PyResult<Bound<'py, PyDict>> {
    let k = kind_of(py, kind)?;
    let o = order_of(py, order)?;
    let rb = RuleBase { kind: k, mfs: mfs_from(py, k, &mfs)?, rules };
    let (flat, _, n) = flat2(&x);
    let xi = inputs(py, &flat, n, "X")?;
    let y = slice1(&y);
    let chk = match (&x_check, &y_check) {
        (Some(a), Some(b)) => Some((flat2(a), slice1(b))),
        (None, None) => None,
        _ => return Err(pyo3::exceptions::PyValueError::new_err("x_check and y_check go together")),
    };
    let xc = match &chk {
        Some(((f, _, c), _)) => Some(inputs(py, f, *c, "check X")?),
        None => None,
    };
    let opts = TrainOptions { epochs, goal, step, grow, shrink, order: o };
    let r = guarded(py, || {
        let c = match (&xc, &chk) {
            (Some(xc), Some((_, yc))) => Some((xc, yc.as_ref())),
            _ => None,
        };
        anfis::train(&xi, &y, c, &rb, &opts)
    })?;
    let d = PyDict::new(py);
    let m = &r.model;
    let w = m.width();
    d.set_item("kind", m.kind.as_str())?;
    d.set_item("mfs", mfs_to(py, &m.mfs, m.kind)?)?;
    d.set_item("rules", m.rules.clone())?;
    d.set_item("order", m.order.as_usize())?;
    d.set_item("consequents", arr2(py, (m.n_rules(), w, m.consequents.clone())))?;
    d.set_item("first_consequents", arr2(py, (m.n_rules(), w, r.first_consequents.clone())))?;
    d.set_item("best_epoch", r.best_epoch)?;
    d.set_item("rmse_train", r.rmse_train)?;
    d.set_item("rmse_check", r.rmse_check)?;
    d.set_item("history_train", arr1(py, r.history.iter().map(|h| h.rmse_train).collect()))?;
    d.set_item("history_check", arr1(py, r.history.iter().map(|h| h.rmse_check).collect()))?;
    d.set_item("history_step", arr1(py, r.history.iter().map(|h| h.step).collect()))?;
    d.set_item("termination", r.termination.as_str())?;
    d.set_item("rank", r.rank)?;
    d.set_item("n_consequents", r.n_consequents)?;
    d.set_item("cond", r.cond)?;
    Ok(d)
}

/// Batch evaluation of a network on the rows of `x`.
#[pyfunction]
#[allow(clippy::too_many_arguments)]
fn anfis_eval<'py>(
    py: Python<'py>,
    kind: &str,
    mfs: Vec<PyReadonlyArray2<'py, f64>>,
    rules: Vec<Vec<usize>>,
    order: usize,
    consequents: PyReadonlyArray2<'py, f64>,
    x: PyReadonlyArray2<'py, f64>,
) -> PyResult<Bound<'py, numpy::PyArray1<f64>>> {
    let m = network(py, kind, &mfs, rules, order, &consequents)?;
    let (flat, _, n) = flat2(&x);
    let xi = inputs(py, &flat, n, "X")?;
    let y = guarded(py, || m.evaluate(&xi))?;
    Ok(arr1(py, y))
}

/// Free-run NARX simulation of one experiment; `u` is (nu, N).
#[pyfunction]
#[allow(clippy::too_many_arguments)]
fn anfis_narx_simulate<'py>(
    py: Python<'py>,
    kind: &str,
    mfs: Vec<PyReadonlyArray2<'py, f64>>,
    rules: Vec<Vec<usize>>,
    order: usize,
    consequents: PyReadonlyArray2<'py, f64>,
    y_lags: Vec<usize>,
    u_lags: Vec<Vec<usize>>,
    y: PyReadonlyArray1<'py, f64>,
    u: PyReadonlyArray2<'py, f64>,
    t0: usize,
) -> PyResult<Bound<'py, numpy::PyArray1<f64>>> {
    let m = network(py, kind, &mfs, rules, order, &consequents)?;
    let y = vec1(&y);
    let (flat, nu, n) = flat2(&u);
    let out = guarded(py, || {
        let us: Vec<&[f64]> = (0..nu).map(|i| &flat[i * n..(i + 1) * n]).collect();
        anfis::narx_simulate(&m, &y_lags, &u_lags, &y, &us, t0)
    })?;
    Ok(arr1(py, out))
}

/// Input selection over candidate columns.
#[pyfunction]
#[allow(clippy::too_many_arguments)]
fn anfis_select<'py>(
    py: Python<'py>,
    x: PyReadonlyArray2<'py, f64>,
    y: PyReadonlyArray1<'py, f64>,
    x_check: PyReadonlyArray2<'py, f64>,
    y_check: PyReadonlyArray1<'py, f64>,
    method: &str,
    max_inputs: usize,
    mfs: usize,
    kind: &str,
    order: usize,
    epochs: usize,
    step: f64,
) -> PyResult<Bound<'py, PyDict>> {
    let k = kind_of(py, kind)?;
    let o = order_of(py, order)?;
    let meth = SelectMethod::parse(method).map_err(|e| to_pyerr(py, &e))?;
    let (fa, _, na) = flat2(&x);
    let (fb, _, nb) = flat2(&x_check);
    let xa = inputs(py, &fa, na, "X")?;
    let xb = inputs(py, &fb, nb, "check X")?;
    let (y, yc) = (slice1(&y), slice1(&y_check));
    let opts =
        SelectOptions { method: meth, max_inputs, mfs, kind: k, train: TrainOptions { epochs, step, order: o, ..Default::default() } };
    let s = guarded(py, || anfis::select_inputs(&xa, &y, &xb, &yc, &opts))?;
    let d = PyDict::new(py);
    d.set_item("selected", s.selected.clone())?;
    d.set_item("stage", s.trials.iter().map(|t| t.stage).collect::<Vec<_>>())?;
    d.set_item("inputs", s.trials.iter().map(|t| t.inputs.clone()).collect::<Vec<_>>())?;
    d.set_item("rmse_train", s.trials.iter().map(|t| t.rmse_train).collect::<Vec<_>>())?;
    d.set_item("rmse_check", s.trials.iter().map(|t| t.rmse_check).collect::<Vec<_>>())?;
    Ok(d)
}

/// Streaming single-sample evaluation of a network (owns a copy of it).
#[pyclass(name = "_AnfisStream", module = "quadid._core")]
pub struct AnfisStream {
    inner: anfis::Stream<'static>,
}

#[pymethods]
impl AnfisStream {
    #[new]
    fn new(
        py: Python<'_>,
        kind: &str,
        mfs: Vec<PyReadonlyArray2<'_, f64>>,
        rules: Vec<Vec<usize>>,
        order: usize,
        consequents: PyReadonlyArray2<'_, f64>,
    ) -> PyResult<Self> {
        let m = network(py, kind, &mfs, rules, order, &consequents)?;
        Ok(AnfisStream { inner: anfis::Stream::owned(m) })
    }

    /// Output for one sample `x` (one value per input).
    fn step(&mut self, py: Python<'_>, x: PyReadonlyArray1<'_, f64>) -> PyResult<f64> {
        let x = vec1(&x);
        self.inner.step(&x).map_err(|e| to_pyerr(py, &e))
    }
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(anfis_init, m)?)?;
    m.add_function(wrap_pyfunction!(anfis_train, m)?)?;
    m.add_function(wrap_pyfunction!(anfis_eval, m)?)?;
    m.add_function(wrap_pyfunction!(anfis_narx_simulate, m)?)?;
    m.add_function(wrap_pyfunction!(anfis_select, m)?)?;
    m.add_class::<AnfisStream>()?;
    Ok(())
}
