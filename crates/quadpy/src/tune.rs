//! Bindings of `quadcore::tune`: the cascade simulation, its metrics, GA tuning and the GA itself.

use std::sync::Mutex;

use numpy::{PyArray1, PyReadonlyArray1};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use quadcore::tune::cascade::{self, Chromosome, ClosedLoopObjective, Controller, LoopOptions, PidGains, Plant, ReferenceShape};
use quadcore::tune::ga::{self, Bounds, Crossover, GaOptions, GaResult, Mutation};
use quadcore::tune::metrics::{self, Cost, LoopMetrics, StepMetrics};
use quadcore::Error;

use crate::convert::{arr1, vec1};
use crate::errors::{guarded, to_pyerr};

fn controller(kind: &str, g: &[f64]) -> quadcore::Result<Controller> {
    match kind {
        "cascade" => {
            if g.len() != 6 {
                return Err(Error::shape("cascade gains (c1 kp, ki, kd, c2 kp, ki, kd)", 6, g.len()));
            }
            Ok(Controller::Cascade { c1: PidGains::new(g[0], g[1], g[2]), c2: PidGains::new(g[3], g[4], g[5]) })
        }
        "state_feedback" => {
            if g.len() != 2 {
                return Err(Error::shape("state-feedback gains (k1, k2)", 2, g.len()));
            }
            Ok(Controller::StateFeedback { k1: g[0], k2: g[1] })
        }
        _ => Err(Error::invalid("controller", kind, "must be 'cascade' or 'state_feedback'")),
    }
}

fn chromosome(kind: &str) -> quadcore::Result<Chromosome> {
    match kind {
        "cascade" => Ok(Chromosome::Cascade),
        "state_feedback" => Ok(Chromosome::StateFeedback),
        _ => Err(Error::invalid("chromosome", kind, "must be 'cascade' or 'state_feedback'")),
    }
}

fn loop_dict<'py>(py: Python<'py>, m: &LoopMetrics) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("itae", m.itae)?;
    d.set_item("iae", m.iae)?;
    d.set_item("ise", m.ise)?;
    d.set_item("itse", m.itse)?;
    Ok(d)
}

fn step_dict<'py>(py: Python<'py>, s: &StepMetrics) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("t_step", s.t_step)?;
    d.set_item("amplitude", s.amplitude)?;
    d.set_item("overshoot", s.overshoot_pct)?;
    d.set_item("peak", s.peak)?;
    d.set_item("peak_time", s.peak_time)?;
    d.set_item("rise_time", s.rise_time)?;
    d.set_item("settling_time", s.settling_time)?;
    d.set_item("steady_state_error", s.steady_state_error)?;
    d.set_item("segment", s.segment)?;
    Ok(d)
}

fn plant(
    a: &PyReadonlyArray1<'_, f64>,
    b: &PyReadonlyArray1<'_, f64>,
    ts: f64,
    sign: Option<f64>,
) -> (Vec<f64>, Vec<f64>, f64, Option<f64>) {
    (vec1(a), vec1(b), ts, sign)
}

/// Simulates the loop; returns the signals, the metrics and the pole radius.
#[pyfunction]
#[pyo3(signature = (a, b, ts, controller_kind, gains, reference, disturbance=None, sign=None, d_cutoff_hz=None, u_limit=None))]
#[allow(clippy::too_many_arguments)]
fn cascade_simulate<'py>(
    py: Python<'py>,
    a: PyReadonlyArray1<'py, f64>,
    b: PyReadonlyArray1<'py, f64>,
    ts: f64,
    controller_kind: &str,
    gains: Vec<f64>,
    reference: PyReadonlyArray1<'py, f64>,
    disturbance: Option<PyReadonlyArray1<'py, f64>>,
    sign: Option<f64>,
    d_cutoff_hz: Option<f64>,
    u_limit: Option<f64>,
) -> PyResult<Bound<'py, PyDict>> {
    let (a, b, ts, sign) = plant(&a, &b, ts, sign);
    let reference = vec1(&reference);
    let disturbance = disturbance.map(|d| vec1(&d));
    let kind = controller_kind.to_string();
    let opts = LoopOptions { d_cutoff_hz, u_limit };
    let r = guarded(py, move || {
        let p = Plant::new(&a, &b, ts, sign)?;
        let c = controller(&kind, &gains)?;
        cascade::simulate(&p, &c, &opts, &reference, disturbance.as_deref())
    })?;
    let d = PyDict::new(py);
    let m = r.metrics;
    d.set_item("reference", arr1(py, r.reference))?;
    d.set_item("angle", arr1(py, r.angle))?;
    d.set_item("rate", arr1(py, r.rate))?;
    d.set_item("rate_ref", arr1(py, r.rate_ref))?;
    d.set_item("e1", arr1(py, r.e1))?;
    d.set_item("e2", arr1(py, r.e2))?;
    d.set_item("controller", arr1(py, r.controller))?;
    d.set_item("u", arr1(py, r.u))?;
    d.set_item("sign", r.sign)?;
    d.set_item("max_pole_radius", r.max_pole_radius)?;
    d.set_item("stable", r.stable)?;
    d.set_item("loop1", loop_dict(py, &m.loop1)?)?;
    d.set_item("loop2", loop_dict(py, &m.loop2)?)?;
    d.set_item("total", loop_dict(py, &m.total)?)?;
    match &m.angle_step {
        Some(s) => d.set_item("step", step_dict(py, s)?)?,
        None => d.set_item("step", py.None())?,
    }
    let e = PyDict::new(py);
    e.set_item("energy", m.effort.energy)?;
    e.set_item("peak", m.effort.peak)?;
    e.set_item("total_variation", m.effort.total_variation)?;
    d.set_item("effort", e)?;
    Ok(d)
}

/// Closed-loop characteristic polynomial `[1, c1..cn]` (in q^-1) and the largest pole radius.
#[pyfunction]
#[pyo3(signature = (a, b, ts, controller_kind, gains, sign=None, d_cutoff_hz=None))]
#[allow(clippy::too_many_arguments)]
fn cascade_poles<'py>(
    py: Python<'py>,
    a: PyReadonlyArray1<'py, f64>,
    b: PyReadonlyArray1<'py, f64>,
    ts: f64,
    controller_kind: &str,
    gains: Vec<f64>,
    sign: Option<f64>,
    d_cutoff_hz: Option<f64>,
) -> PyResult<(Bound<'py, PyArray1<f64>>, f64)> {
    let (a, b, ts, sign) = plant(&a, &b, ts, sign);
    let kind = controller_kind.to_string();
    let opts = LoopOptions { d_cutoff_hz, u_limit: None };
    let (p, r) = guarded(py, move || {
        let p = Plant::new(&a, &b, ts, sign)?;
        let c = controller(&kind, &gains)?;
        let r = cascade::closed_loop_radius(&p, &c, &opts)?;
        Ok((cascade::closed_loop_poly(&p, &c, &opts), r))
    })?;
    Ok((arr1(py, p), r))
}

/// A built-in reference: kind "step" | "square" | "prbs".
#[pyfunction]
#[pyo3(signature = (kind, n, ts, amplitude=1.0, period=5.0, t_step=0.0, nbits=7, clock=1, state=1))]
#[allow(clippy::too_many_arguments)]
fn cascade_reference<'py>(
    py: Python<'py>,
    kind: &str,
    n: usize,
    ts: f64,
    amplitude: f64,
    period: f64,
    t_step: f64,
    nbits: u32,
    clock: usize,
    state: u32,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let shape = match kind {
        "step" => ReferenceShape::Step { amplitude, t_step },
        "square" => ReferenceShape::Square { amplitude, period },
        "prbs" => ReferenceShape::Prbs { amplitude, nbits, clock, state },
        _ => return Err(to_pyerr(py, &Error::invalid("reference", kind, "must be 'step', 'square', 'prbs' or an array"))),
    };
    let r = guarded(py, move || cascade::reference(shape, n, ts))?;
    Ok(arr1(py, r))
}

/// Integral criteria of an error signal.
#[pyfunction]
fn loop_metrics<'py>(py: Python<'py>, e: PyReadonlyArray1<'py, f64>, ts: f64) -> PyResult<Bound<'py, PyDict>> {
    let e = vec1(&e);
    let m = guarded(py, move || metrics::loop_metrics(&e, ts))?;
    loop_dict(py, &m)
}

/// Step metrics of `y` on the first step of `r` (None if `r` never steps).
#[pyfunction]
#[pyo3(signature = (r, y, ts, band=0.02))]
fn step_metrics<'py>(
    py: Python<'py>,
    r: PyReadonlyArray1<'py, f64>,
    y: PyReadonlyArray1<'py, f64>,
    ts: f64,
    band: f64,
) -> PyResult<Option<Bound<'py, PyDict>>> {
    let r = vec1(&r);
    let y = vec1(&y);
    let s = guarded(py, move || metrics::step_metrics(&r, &y, ts, band))?;
    s.map(|s| step_dict(py, &s)).transpose()
}

#[allow(clippy::too_many_arguments)]
fn ga_options(
    population: usize,
    generations: usize,
    elitism: usize,
    tournament: usize,
    crossover: &str,
    crossover_param: Option<f64>,
    crossover_rate: f64,
    mutation: &str,
    mutation_param: Option<f64>,
    mutation_rate: Option<f64>,
    seed: u64,
    target: Option<f64>,
    stall_generations: Option<usize>,
    initial: Vec<Vec<f64>>,
) -> quadcore::Result<GaOptions> {
    let crossover = match crossover {
        "sbx" => Crossover::Sbx { eta: crossover_param.unwrap_or(15.0) },
        "blend" => Crossover::Blend { alpha: crossover_param.unwrap_or(0.5) },
        _ => return Err(Error::invalid("crossover", crossover, "must be 'sbx' or 'blend'")),
    };
    let mutation = match mutation {
        "polynomial" => Mutation::Polynomial { eta: mutation_param.unwrap_or(20.0) },
        "gaussian" => Mutation::Gaussian { sigma: mutation_param.unwrap_or(0.1) },
        _ => return Err(Error::invalid("mutation", mutation, "must be 'polynomial' or 'gaussian'")),
    };
    Ok(GaOptions {
        population,
        generations,
        elitism,
        tournament,
        crossover,
        crossover_rate,
        mutation,
        mutation_rate,
        seed,
        target,
        stall_generations,
        initial,
    })
}

fn ga_dict<'py>(py: Python<'py>, r: &GaResult) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("best", arr1(py, r.best.clone()))?;
    d.set_item("cost", r.best_cost)?;
    d.set_item("termination", r.termination.as_str())?;
    d.set_item("evaluations", r.evaluations)?;
    d.set_item("seed", r.seed)?;
    let h = PyList::empty(py);
    for g in &r.history {
        let row = PyDict::new(py);
        row.set_item("generation", g.generation)?;
        row.set_item("best", g.best)?;
        row.set_item("mean", g.mean)?;
        row.set_item("diversity", g.diversity)?;
        row.set_item("feasible", g.feasible)?;
        h.append(row)?;
    }
    d.set_item("history", h)?;
    Ok(d)
}

/// GA on the built-in closed-loop objective (fitness in parallel, GIL released).
#[pyfunction]
#[pyo3(signature = (a, b, ts, chromosome_kind, lower, upper, reference, disturbance=None, sign=None, d_cutoff_hz=None, u_limit=None, cost="itae", population=25, generations=20, elitism=2, tournament=3, crossover="sbx", crossover_param=None, crossover_rate=0.9, mutation="polynomial", mutation_param=None, mutation_rate=None, seed=0, target=None, stall_generations=None, initial=Vec::new()))]
#[allow(clippy::too_many_arguments)]
fn cascade_tune<'py>(
    py: Python<'py>,
    a: PyReadonlyArray1<'py, f64>,
    b: PyReadonlyArray1<'py, f64>,
    ts: f64,
    chromosome_kind: &str,
    lower: Vec<f64>,
    upper: Vec<f64>,
    reference: PyReadonlyArray1<'py, f64>,
    disturbance: Option<PyReadonlyArray1<'py, f64>>,
    sign: Option<f64>,
    d_cutoff_hz: Option<f64>,
    u_limit: Option<f64>,
    cost: &str,
    population: usize,
    generations: usize,
    elitism: usize,
    tournament: usize,
    crossover: &str,
    crossover_param: Option<f64>,
    crossover_rate: f64,
    mutation: &str,
    mutation_param: Option<f64>,
    mutation_rate: Option<f64>,
    seed: u64,
    target: Option<f64>,
    stall_generations: Option<usize>,
    initial: Vec<Vec<f64>>,
) -> PyResult<Bound<'py, PyDict>> {
    let (a, b, ts, sign) = plant(&a, &b, ts, sign);
    let reference = vec1(&reference);
    let disturbance = disturbance.map(|d| vec1(&d));
    let kind = chromosome_kind.to_string();
    let cost = cost.to_string();
    let o = ga_options(
        population,
        generations,
        elitism,
        tournament,
        crossover,
        crossover_param,
        crossover_rate,
        mutation,
        mutation_param,
        mutation_rate,
        seed,
        target,
        stall_generations,
        initial,
    );
    let t = guarded(py, move || {
        let o = o?;
        let p = Plant::new(&a, &b, ts, sign)?;
        let obj = ClosedLoopObjective::new(
            p,
            LoopOptions { d_cutoff_hz, u_limit },
            reference,
            disturbance,
            Cost::parse(&cost)?,
            chromosome(&kind)?,
        )?;
        let bounds = Bounds::new(lower, upper)?;
        quadcore::tune::tune(&obj, &bounds, &o)
    })?;
    let d = ga_dict(py, &t.ga)?;
    d.set_item("max_pole_radius", t.max_pole_radius)?;
    Ok(d)
}

/// One evaluation of the built-in objective (None: the candidate is rejected).
#[pyfunction]
#[pyo3(signature = (a, b, ts, chromosome_kind, genes, reference, disturbance=None, sign=None, d_cutoff_hz=None, u_limit=None, cost="itae"))]
#[allow(clippy::too_many_arguments)]
fn cascade_objective<'py>(
    py: Python<'py>,
    a: PyReadonlyArray1<'py, f64>,
    b: PyReadonlyArray1<'py, f64>,
    ts: f64,
    chromosome_kind: &str,
    genes: Vec<f64>,
    reference: PyReadonlyArray1<'py, f64>,
    disturbance: Option<PyReadonlyArray1<'py, f64>>,
    sign: Option<f64>,
    d_cutoff_hz: Option<f64>,
    u_limit: Option<f64>,
    cost: &str,
) -> PyResult<Option<f64>> {
    let (a, b, ts, sign) = plant(&a, &b, ts, sign);
    let reference = vec1(&reference);
    let disturbance = disturbance.map(|d| vec1(&d));
    let kind = chromosome_kind.to_string();
    let cost = cost.to_string();
    guarded(py, move || {
        let p = Plant::new(&a, &b, ts, sign)?;
        let ch = chromosome(&kind)?;
        if genes.len() != ch.n_genes() {
            return Err(Error::shape("genes", ch.n_genes(), genes.len()));
        }
        let obj = ClosedLoopObjective::new(p, LoopOptions { d_cutoff_hz, u_limit }, reference, disturbance, Cost::parse(&cost)?, ch)?;
        Ok(obj.evaluate(&genes))
    })
}

/// GA on a Python callable `f(x: ndarray) -> float | None` (None or a non-finite value:
/// rejected). Runs detached; the GIL is taken for each evaluation, Ctrl-C is checked before each
/// one, and an exception raised by `f` stops the run and propagates.
#[pyfunction]
#[pyo3(signature = (f, lower, upper, population=25, generations=20, elitism=2, tournament=3, crossover="sbx", crossover_param=None, crossover_rate=0.9, mutation="polynomial", mutation_param=None, mutation_rate=None, seed=0, target=None, stall_generations=None, initial=Vec::new()))]
#[allow(clippy::too_many_arguments)]
fn ga_minimize<'py>(
    py: Python<'py>,
    f: Py<PyAny>,
    lower: Vec<f64>,
    upper: Vec<f64>,
    population: usize,
    generations: usize,
    elitism: usize,
    tournament: usize,
    crossover: &str,
    crossover_param: Option<f64>,
    crossover_rate: f64,
    mutation: &str,
    mutation_param: Option<f64>,
    mutation_rate: Option<f64>,
    seed: u64,
    target: Option<f64>,
    stall_generations: Option<usize>,
    initial: Vec<Vec<f64>>,
) -> PyResult<Bound<'py, PyDict>> {
    let o = ga_options(
        population,
        generations,
        elitism,
        tournament,
        crossover,
        crossover_param,
        crossover_rate,
        mutation,
        mutation_param,
        mutation_rate,
        seed,
        target,
        stall_generations,
        initial,
    );
    let failure: Mutex<Option<PyErr>> = Mutex::new(None);
    let fail = &failure;
    let f = &f;
    let r = guarded(py, move || {
        let o = o?;
        let bounds = Bounds::new(lower, upper)?;
        ga::minimize_with(
            |pop: &[Vec<f64>]| {
                let mut out = Vec::with_capacity(pop.len());
                for x in pop {
                    let v = Python::attach(|py| -> PyResult<Option<f64>> {
                        py.check_signals()?;
                        let arr = PyArray1::from_vec(py, x.clone());
                        let v = f.call1(py, (arr,))?;
                        if v.is_none(py) {
                            return Ok(None);
                        }
                        Ok(Some(v.extract::<f64>(py)?))
                    });
                    match v {
                        Ok(v) => out.push(v),
                        Err(e) => {
                            if let Ok(mut g) = fail.lock() {
                                *g = Some(e);
                            }
                            return Ok(None);
                        }
                    }
                }
                Ok(Some(out))
            },
            &bounds,
            &o,
        )
    });
    if let Some(e) = failure.lock().ok().and_then(|mut g| g.take()) {
        return Err(e);
    }
    ga_dict(py, &r?)
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(cascade_simulate, m)?)?;
    m.add_function(wrap_pyfunction!(cascade_poles, m)?)?;
    m.add_function(wrap_pyfunction!(cascade_reference, m)?)?;
    m.add_function(wrap_pyfunction!(cascade_tune, m)?)?;
    m.add_function(wrap_pyfunction!(cascade_objective, m)?)?;
    m.add_function(wrap_pyfunction!(loop_metrics, m)?)?;
    m.add_function(wrap_pyfunction!(step_metrics, m)?)?;
    m.add_function(wrap_pyfunction!(ga_minimize, m)?)?;
    Ok(())
}
