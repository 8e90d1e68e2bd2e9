//! Bindings of `quadcore::quadsim`: the 6-DOF simulator and its experiment recipes.
//!
//! Options travel as dicts of float lists (`{"mass": [1.05], "inertia": [..3..]}`), built by
//! `python/quadid/quadsim.py`; empty lists mean "off" (a low-pass cut-off, for instance).

use std::collections::HashMap;

use numpy::PyReadonlyArray2;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use quadcore::quadsim::experiments::{self as ex, Experiment, HoverOptions, PrbsOptions};
use quadcore::quadsim::fsw::{thesis_flown_gains, AltitudeHold, FswConfig};
use quadcore::quadsim::run::{self, Drive, Named, SimConfig, Throttle, Wind};
use quadcore::quadsim::sensors::{SensorSuite, Triad, Vibration};
use quadcore::quadsim::{Mount, QuadParams, State};
use quadcore::sim::CascadeGains;
use quadcore::Error;

use crate::convert::{arr1, arr2, rows2};
use crate::errors::{guarded, to_pyerr};

type Opts = HashMap<String, Vec<f64>>;

fn take(o: &Opts, k: &str, n: usize) -> quadcore::Result<Option<Vec<f64>>> {
    match o.get(k) {
        None => Ok(None),
        Some(v) if v.len() == n => Ok(Some(v.clone())),
        Some(v) => Err(Error::shape(k, n, v.len())),
    }
}

fn take1(o: &Opts, k: &str) -> quadcore::Result<Option<f64>> {
    Ok(take(o, k, 1)?.map(|v| v[0]))
}

fn take3(o: &Opts, k: &str) -> quadcore::Result<Option<[f64; 3]>> {
    Ok(take(o, k, 3)?.map(|v| [v[0], v[1], v[2]]))
}

fn known(o: &Opts, keys: &[&str], what: &str) -> quadcore::Result<()> {
    for k in o.keys() {
        if !keys.contains(&k.as_str()) {
            return Err(Error::invalid(what, k, &format!("unknown key; expected one of {keys:?}")));
        }
    }
    Ok(())
}

const PARAM_KEYS: [&str; 13] =
    ["mass", "arm", "kt", "ktau", "inertia", "rotor_inertia", "motor_tau", "w_max", "pwm_zero", "pwm_full", "g", "drag", "rot_damping"];

fn params(o: &Opts) -> quadcore::Result<QuadParams> {
    known(o, &PARAM_KEYS, "params")?;
    let mut p = QuadParams::thesis();
    macro_rules! s {
        ($k:literal, $f:ident) => {
            if let Some(v) = take1(o, $k)? {
                p.$f = v;
            }
        };
    }
    s!("mass", mass);
    s!("arm", arm);
    s!("kt", kt);
    s!("ktau", ktau);
    s!("rotor_inertia", rotor_inertia);
    s!("motor_tau", motor_tau);
    s!("w_max", w_max);
    s!("pwm_zero", pwm_zero);
    s!("pwm_full", pwm_full);
    s!("g", g);
    if let Some(v) = take3(o, "inertia")? {
        p.inertia = v;
    }
    if let Some(v) = take3(o, "drag")? {
        p.drag = v;
    }
    if let Some(v) = take3(o, "rot_damping")? {
        p.rot_damping = v;
    }
    p.validate()?;
    Ok(p)
}

fn lowpass(o: &Opts, k: &str) -> Option<Option<f64>> {
    o.get(k).map(|v| v.first().copied())
}

const SENSOR_KEYS: [&str; 27] = [
    "ideal",
    "fs",
    "acc_b",
    "acc_s",
    "acc_t",
    "gyro_bias",
    "gyro_scale",
    "gyro_nonorth",
    "gyro_misalign",
    "mag_a",
    "mag_b",
    "no_mag",
    "field",
    "noise_scale",
    "gyro_noise",
    "acc_noise",
    "mag_noise",
    "gyro_lowpass_hz",
    "acc_lowpass_hz",
    "vibration",
    "vibration_w_ref",
    "harmonics",
    "axial",
    "quantise",
    "gyro_bias_walk",
    "vibration_phase",
    "saturate",
];

fn sensors(o: &Opts, p: &QuadParams) -> quadcore::Result<SensorSuite> {
    known(o, &SENSOR_KEYS, "sensors")?;
    let mut s = if take1(o, "ideal")?.unwrap_or(0.0) != 0.0 { SensorSuite::ideal() } else { SensorSuite::thesis(p.hover_speed()) };
    if let Some(v) = take1(o, "fs")? {
        s.fs = v;
    }
    let keep = |t: &Triad, new: Triad| Triad { matrix: new.matrix, offset: new.offset, ..t.clone() };
    if let (Some(b), Some(sc), Some(t)) = (take3(o, "acc_b")?, take3(o, "acc_s")?, take3(o, "acc_t")?) {
        s.acc = keep(&s.acc, Triad::accel_eq31(b, sc, t)?);
    }
    if let (Some(b), Some(sc), Some(t), Some(m)) =
        (take3(o, "gyro_bias")?, take3(o, "gyro_scale")?, take3(o, "gyro_nonorth")?, take3(o, "gyro_misalign")?)
    {
        s.gyro = keep(&s.gyro, Triad::gyro_eq32(b, sc, t, m));
    }
    if let (Some(a), Some(b)) = (take(o, "mag_a", 9)?, take3(o, "mag_b")?) {
        let m = [[a[0], a[1], a[2]], [a[3], a[4], a[5]], [a[6], a[7], a[8]]];
        let base = s.mag.clone().unwrap_or_else(Triad::ideal);
        s.mag = Some(keep(&base, Triad::mag_eq36(m, b)));
    }
    if take1(o, "no_mag")?.unwrap_or(0.0) != 0.0 {
        s.mag = None;
    }
    if let Some(f) = take3(o, "field")? {
        s.field = f;
    }
    if let Some(k) = take1(o, "noise_scale")? {
        if !(k.is_finite() && k >= 0.0) {
            return Err(Error::invalid("noise_scale", k, "must be finite and >= 0"));
        }
        for t in [&mut s.gyro, &mut s.acc].into_iter().chain(s.mag.as_mut()) {
            for v in t.noise.iter_mut() {
                *v *= k;
            }
        }
    }
    if let Some(v) = take3(o, "gyro_noise")? {
        s.gyro.noise = v;
    }
    if let Some(v) = take3(o, "acc_noise")? {
        s.acc.noise = v;
    }
    if let Some(v) = take3(o, "mag_noise")? {
        if let Some(m) = s.mag.as_mut() {
            m.noise = v;
        }
    }
    if let Some(v) = take1(o, "gyro_bias_walk")? {
        s.gyro.bias_walk = v;
    }
    if let Some(v) = lowpass(o, "gyro_lowpass_hz") {
        s.gyro.lowpass_hz = v;
    }
    if let Some(v) = lowpass(o, "acc_lowpass_hz") {
        s.acc.lowpass_hz = v;
    }
    if take1(o, "quantise")?.map(|v| v == 0.0).unwrap_or(false) {
        for t in [&mut s.gyro, &mut s.acc].into_iter().chain(s.mag.as_mut()) {
            t.lsb = 0.0;
        }
    }
    if take1(o, "saturate")?.map(|v| v == 0.0).unwrap_or(false) {
        for t in [&mut s.gyro, &mut s.acc].into_iter().chain(s.mag.as_mut()) {
            t.range = f64::INFINITY;
        }
    }
    if let Some(a) = take(o, "vibration", 4)? {
        let w_ref = if s.vibration.w_ref > 1.0 { s.vibration.w_ref } else { p.hover_speed() };
        s.vibration = Vibration::with_amplitudes([a[0], a[1], a[2], a[3]], w_ref);
    }
    if let Some(v) = take1(o, "vibration_w_ref")? {
        s.vibration.w_ref = v;
    }
    if let Some(h) = o.get("harmonics") {
        s.vibration.harmonics = h.clone();
    }
    if let Some(v) = take1(o, "axial")? {
        s.vibration.axial = v;
    }
    if let Some(v) = take(o, "vibration_phase", 4)? {
        s.vibration.phase = [v[0], v[1], v[2], v[3]];
    }
    s.validate()?;
    Ok(s)
}

fn wind(o: &Opts) -> quadcore::Result<Wind> {
    known(o, &["mean", "gust_std", "gust_tau", "force", "torque"], "wind")?;
    let w = Wind {
        mean: take3(o, "mean")?.unwrap_or([0.0; 3]),
        gust_std: take3(o, "gust_std")?.unwrap_or([0.0; 3]),
        gust_tau: take1(o, "gust_tau")?.unwrap_or(1.0),
        force: take3(o, "force")?.unwrap_or([0.0; 3]),
        torque: take3(o, "torque")?.unwrap_or([0.0; 3]),
    };
    w.validate()?;
    Ok(w)
}

fn gains(g: Option<Vec<Vec<f64>>>) -> quadcore::Result<Option<[CascadeGains; 3]>> {
    let Some(g) = g else { return Ok(None) };
    if g.len() != 3 || g.iter().any(|r| r.len() != 4) {
        return Err(Error::shape("gains (3 axes x [c1_kp, c2_kp, c2_ki, c2_kd])", "3 x 4", format!("{} rows", g.len())));
    }
    let mk = |r: &Vec<f64>| CascadeGains { c1_kp: r[0], c2_kp: r[1], c2_ki: r[2], c2_kd: r[3] };
    Ok(Some([mk(&g[0]), mk(&g[1]), mk(&g[2])]))
}

fn mount(kind: &str, axis: usize, damping: Option<Vec<f64>>, p: &QuadParams) -> quadcore::Result<Mount> {
    let rig = Mount::rig_damping(p);
    let m = match kind {
        "free" => Mount::Free,
        "fixed" => Mount::Fixed,
        "single_axis" => {
            if axis > 2 {
                return Err(Error::invalid("axis", axis, "must be 0, 1 or 2"));
            }
            let c = match damping {
                Some(d) if d.len() == 1 => d[0],
                Some(d) => return Err(Error::shape("damping", 1, d.len())),
                None => rig[axis],
            };
            Mount::SingleAxis { axis, damping: c }
        }
        "ball_joint" => {
            let c = match damping {
                Some(d) if d.len() == 3 => [d[0], d[1], d[2]],
                Some(d) => return Err(Error::shape("damping", 3, d.len())),
                None => rig,
            };
            Mount::BallJoint { damping: c }
        }
        other => return Err(Error::invalid("mount", other, "one of 'free', 'single_axis', 'ball_joint', 'fixed'")),
    };
    m.validate()?;
    Ok(m)
}

fn named<'py>(py: Python<'py>, n: &Named) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    for (k, t) in &n.tables {
        if t.cols == 1 {
            d.set_item(k, arr1(py, t.data.clone()))?;
        } else {
            d.set_item(k, arr2(py, (t.rows(), t.cols, t.data.clone())))?;
        }
    }
    for (k, v) in &n.scalars {
        d.set_item(k, *v)?;
    }
    for (k, v) in &n.texts {
        d.set_item(k, v)?;
    }
    Ok(d)
}

fn experiment<'py>(py: Python<'py>, e: &Experiment) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("kind", e.kind)?;
    d.set_item("data", named(py, &e.data)?)?;
    d.set_item("truth", named(py, &e.truth)?)?;
    d.set_item("seed", e.seed)?;
    Ok(d)
}

fn err(py: Python<'_>, e: Error) -> PyErr {
    to_pyerr(py, &e)
}

/// The thesis aircraft's parameters and derived quantities.
#[pyfunction]
#[pyo3(signature = (params=None))]
fn quadsim_params<'py>(py: Python<'py>, params: Option<Opts>) -> PyResult<Bound<'py, PyDict>> {
    let p = self::params(&params.unwrap_or_default()).map_err(|e| err(py, e))?;
    let d = PyDict::new(py);
    d.set_item("mass", p.mass)?;
    d.set_item("arm", p.arm)?;
    d.set_item("kt", p.kt)?;
    d.set_item("ktau", p.ktau)?;
    d.set_item("inertia", p.inertia.to_vec())?;
    d.set_item("rotor_inertia", p.rotor_inertia)?;
    d.set_item("motor_tau", p.motor_tau)?;
    d.set_item("w_max", p.w_max)?;
    d.set_item("pwm_zero", p.pwm_zero)?;
    d.set_item("pwm_full", p.pwm_full)?;
    d.set_item("g", p.g)?;
    d.set_item("drag", p.drag.to_vec())?;
    d.set_item("rot_damping", p.rot_damping.to_vec())?;
    let der = PyDict::new(py);
    der.set_item("hover_speed", p.hover_speed())?;
    der.set_item("hover_pwm", p.hover_pwm())?;
    der.set_item("k_pwm", p.k_pwm())?;
    der.set_item("h", p.h())?;
    der.set_item("torque_per_us", (0..3).map(|k| p.torque_per_us(k)).collect::<Vec<_>>())?;
    der.set_item("rig_damping", Mount::rig_damping(&p).to_vec())?;
    d.set_item("derived", der)?;
    Ok(d)
}

/// Linearised rate transfer function of one axis (see `experiments::rate_tf`).
#[pyfunction]
#[pyo3(signature = (axis, damping, params=None, ts=0.004))]
fn quadsim_rate_tf<'py>(py: Python<'py>, axis: usize, damping: f64, params: Option<Opts>, ts: f64) -> PyResult<Bound<'py, PyDict>> {
    let p = self::params(&params.unwrap_or_default()).map_err(|e| err(py, e))?;
    if axis > 2 {
        return Err(err(py, Error::invalid("axis", axis, "must be 0, 1 or 2")));
    }
    if !(damping.is_finite() && damping >= 0.0) {
        return Err(err(py, Error::invalid("damping", damping, "must be finite and >= 0")));
    }
    quadcore::error::check_positive("ts", ts).map_err(|e| err(py, e))?;
    let (num, den, poles, dc) = ex::rate_tf(&p, axis, damping);
    let (a, b) = ex::zoh2(num[0], -poles[0], -poles[1], ts);
    let d = PyDict::new(py);
    d.set_item("num", num)?;
    d.set_item("den", den)?;
    d.set_item("poles", poles.to_vec())?;
    d.set_item("dc_gain", dc)?;
    d.set_item("a_zoh", vec![1.0, a[0], a[1]])?;
    d.set_item("b_zoh", b.to_vec())?;
    Ok(d)
}

/// General run: open loop when `pwm` is given, else the flight software with `reference`.
#[pyfunction]
#[pyo3(signature = (ticks, mount="free", axis=0, damping=None, params=None, sensors=None, wind=None, init=None, pwm=None,
                    reference=None, excitation=None, throttle=None, altitude=None, gains=None, fsw=None, dt=0.001, seed=0))]
#[allow(clippy::too_many_arguments)]
fn quadsim_simulate<'py>(
    py: Python<'py>,
    ticks: usize,
    mount: &str,
    axis: usize,
    damping: Option<Vec<f64>>,
    params: Option<Opts>,
    sensors: Option<Opts>,
    wind: Option<Opts>,
    init: Option<Opts>,
    pwm: Option<PyReadonlyArray2<'py, f64>>,
    reference: Option<PyReadonlyArray2<'py, f64>>,
    excitation: Option<PyReadonlyArray2<'py, f64>>,
    throttle: Option<Vec<f64>>,
    altitude: Option<f64>,
    gains: Option<Vec<Vec<f64>>>,
    fsw: Option<Opts>,
    dt: f64,
    seed: u64,
) -> PyResult<Bound<'py, PyDict>> {
    let rows4 = |a: &PyReadonlyArray2<'py, f64>, name: &str, c: usize| -> quadcore::Result<Vec<Vec<f64>>> {
        let v = a.as_array();
        if v.ncols() != c || v.nrows() != ticks {
            return Err(Error::shape(name, format!("({ticks}, {c})"), format!("{:?}", v.shape())));
        }
        Ok(v.rows().into_iter().map(|r| r.iter().copied().collect()).collect())
    };
    let build = || -> quadcore::Result<(SimConfig, Drive)> {
        // The per-tick inputs below are allocated from `ticks`: refuse it before they are.
        run::check_count("control ticks (duration x 250 Hz)", ticks, run::MAX_TICKS)?;
        let p = self::params(&params.unwrap_or_default())?;
        let m = self::mount(mount, axis, damping, &p)?;
        let mut cfg = SimConfig::thesis(m, seed);
        cfg.sensors = self::sensors(&sensors.unwrap_or_default(), &p)?;
        cfg.wind = self::wind(&wind.unwrap_or_default())?;
        cfg.dt = dt;
        let io = init.unwrap_or_default();
        known(&io, &["pos", "vel", "euler", "omega", "w"], "init")?;
        let e = take3(&io, "euler")?.unwrap_or([0.0; 3]);
        cfg.init = State {
            pos: take3(&io, "pos")?.unwrap_or([0.0; 3]),
            vel: take3(&io, "vel")?.unwrap_or([0.0; 3]),
            q: quadcore::filters::quat::from_euler(e[0], e[1], e[2]),
            omega: take3(&io, "omega")?.unwrap_or([0.0; 3]),
            w: take(&io, "w", 4)?.map(|v| [v[0], v[1], v[2], v[3]]).unwrap_or([p.hover_speed(); 4]),
        };
        cfg.params = p.clone();
        let drive = if let Some(pw) = &pwm {
            let r = rows4(pw, "pwm", 4)?;
            Drive::OpenLoop { pwm: r.iter().map(|v| [v[0], v[1], v[2], v[3]]).collect() }
        } else {
            let refs = match &reference {
                Some(r) => rows4(r, "reference", 3)?.iter().map(|v| [v[0], v[1], v[2]]).collect(),
                None => vec![[0.0; 3]; ticks],
            };
            let exc = match &excitation {
                Some(r) => rows4(r, "excitation", 3)?.iter().map(|v| [v[0], v[1], v[2]]).collect(),
                None => vec![[0.0; 3]; ticks],
            };
            let fo = fsw.unwrap_or_default();
            known(
                &fo,
                &[
                    "beta",
                    "acc_lowpass",
                    "gyro_lowpass",
                    "d_cutoff_hz",
                    "rate_limit",
                    "u_limit",
                    "pwm_min",
                    "pwm_max",
                    "hover_pwm",
                    "calibrated",
                    "altitude_gains",
                ],
                "fsw",
            )?;
            let mut f = FswConfig::thesis(self::gains(gains)?.unwrap_or_else(thesis_flown_gains), p.hover_pwm());
            f.ts = cfg.control_ts;
            if let Some(v) = take1(&fo, "beta")? {
                f.beta = v;
            }
            if let Some(v) = lowpass(&fo, "acc_lowpass") {
                f.acc_lowpass = v;
            }
            if let Some(v) = lowpass(&fo, "gyro_lowpass") {
                f.gyro_lowpass = v;
            }
            if let Some(v) = lowpass(&fo, "d_cutoff_hz") {
                f.d_cutoff_hz = v;
            }
            for (k, slot) in [
                ("rate_limit", &mut f.rate_limit),
                ("u_limit", &mut f.u_limit),
                ("pwm_min", &mut f.pwm_min),
                ("pwm_max", &mut f.pwm_max),
                ("hover_pwm", &mut f.hover_pwm),
            ] {
                if let Some(v) = take1(&fo, k)? {
                    *slot = v;
                }
            }
            if take1(&fo, "calibrated")?.unwrap_or(1.0) != 0.0 {
                ex::exact_corrections(&cfg.sensors, &mut f)?;
            }
            let thr = match (altitude, &throttle) {
                (Some(z), None) => {
                    let g = take(&fo, "altitude_gains", 4)?;
                    f.altitude = Some(g.map(|g| AltitudeHold { kp: g[0], ki: g[1], kd: g[2], observer_omega: g[3] }).unwrap_or_default());
                    Throttle::Altitude(z)
                }
                (None, Some(t)) if t.len() == 1 => Throttle::Constant(t[0]),
                (None, Some(t)) => Throttle::Series(t.clone()),
                (None, None) => Throttle::Constant(p.hover_pwm()),
                (Some(_), Some(_)) => return Err(Error::invalid("throttle", "both", "give throttle or altitude, not both")),
            };
            Drive::Closed { fsw: f, reference: refs, excitation: exc, throttle: thr }
        };
        Ok((cfg, drive))
    };
    let (cfg, drive) = build().map_err(|e| err(py, e))?;
    let out = guarded(py, || run::simulate(&cfg, &drive))?;
    named(py, &out)
}

#[pyfunction]
#[pyo3(signature = (axis=0, mount="single_axis", damping=None, gains=None, nbits=9, clock=8, amplitude=40.0, periods=2, settle=1.0,
                    params=None, sensors=None, calibrated=true, seed=0))]
#[allow(clippy::too_many_arguments)]
fn quadsim_prbs<'py>(
    py: Python<'py>,
    axis: usize,
    mount: &str,
    damping: Option<f64>,
    gains: Option<Vec<Vec<f64>>>,
    nbits: u32,
    clock: usize,
    amplitude: f64,
    periods: usize,
    settle: f64,
    params: Option<Opts>,
    sensors: Option<Opts>,
    calibrated: bool,
    seed: u64,
) -> PyResult<Bound<'py, PyDict>> {
    let o = (|| -> quadcore::Result<PrbsOptions> {
        let p = self::params(&params.unwrap_or_default())?;
        let s = match sensors {
            Some(s) => Some(self::sensors(&s, &p)?),
            None => None,
        };
        Ok(PrbsOptions {
            axis,
            mount: mount.to_string(),
            damping,
            gains: self::gains(gains)?,
            nbits,
            clock,
            amplitude,
            periods,
            settle,
            params: p,
            sensors: s,
            calibrated,
            seed,
        })
    })()
    .map_err(|e| err(py, e))?;
    let e = guarded(py, || ex::prbs_identification(&o))?;
    experiment(py, &e)
}

#[pyfunction]
#[pyo3(signature = (n_orient=24, hold=2.0, transition=1.0, sensors=None, seed=0))]
fn quadsim_accel_session<'py>(
    py: Python<'py>,
    n_orient: usize,
    hold: f64,
    transition: f64,
    sensors: Option<Opts>,
    seed: u64,
) -> PyResult<Bound<'py, PyDict>> {
    let s = match sensors {
        Some(s) => Some(self::sensors(&s, &QuadParams::thesis()).map_err(|e| err(py, e))?),
        None => None,
    };
    let e = guarded(py, || ex::accel_session(n_orient, hold, transition, s, seed))?;
    experiment(py, &e)
}

#[pyfunction]
#[pyo3(signature = (duration=60.0, fs=50.0, sensors=None, seed=0))]
fn quadsim_mag_session<'py>(py: Python<'py>, duration: f64, fs: f64, sensors: Option<Opts>, seed: u64) -> PyResult<Bound<'py, PyDict>> {
    let s = match sensors {
        Some(s) => Some(self::sensors(&s, &QuadParams::thesis()).map_err(|e| err(py, e))?),
        None => None,
    };
    let e = guarded(py, || ex::mag_session(duration, fs, s, seed))?;
    experiment(py, &e)
}

#[pyfunction]
#[pyo3(signature = (pwm=None, duration=10.0, fs=1000.0, before=None, after=None, seed=0))]
fn quadsim_balancing<'py>(
    py: Python<'py>,
    pwm: Option<f64>,
    duration: f64,
    fs: f64,
    before: Option<[f64; 4]>,
    after: Option<[f64; 4]>,
    seed: u64,
) -> PyResult<Bound<'py, PyDict>> {
    let e = guarded(py, || ex::balancing(pwm, duration, fs, before.unwrap_or(Vibration::BEFORE), after.unwrap_or(Vibration::AFTER), seed))?;
    experiment(py, &e)
}

#[pyfunction]
#[pyo3(signature = (duration=30.0, z_ref=1.0, wind=None, gains=None, params=None, sensors=None, calibrated=true, reference=None, seed=0))]
#[allow(clippy::too_many_arguments)]
fn quadsim_hover<'py>(
    py: Python<'py>,
    duration: f64,
    z_ref: f64,
    wind: Option<Opts>,
    gains: Option<Vec<Vec<f64>>>,
    params: Option<Opts>,
    sensors: Option<Opts>,
    calibrated: bool,
    reference: Option<PyReadonlyArray2<'py, f64>>,
    seed: u64,
) -> PyResult<Bound<'py, PyDict>> {
    let reference = reference.map(|r| rows2(&r));
    let o = (|| -> quadcore::Result<HoverOptions> {
        let p = self::params(&params.unwrap_or_default())?;
        let s = match sensors {
            Some(s) => Some(self::sensors(&s, &p)?),
            None => None,
        };
        let reference = match reference {
            Some(r) => {
                if r.iter().any(|row| row.len() != 3) {
                    return Err(Error::shape("reference columns", 3, "other"));
                }
                Some(r.iter().map(|v| [v[0], v[1], v[2]]).collect())
            }
            None => None,
        };
        Ok(HoverOptions {
            duration,
            z_ref,
            wind: self::wind(&wind.unwrap_or_default())?,
            gains: self::gains(gains)?,
            params: p,
            sensors: s,
            calibrated,
            reference,
            seed,
        })
    })()
    .map_err(|e| err(py, e))?;
    let e = guarded(py, || ex::hover_hold(&o))?;
    experiment(py, &e)
}

#[pyfunction]
#[pyo3(signature = (levels, settle=1.0, hold=2.0, motor=0, noise=[2.0, 0.02, 0.002], params=None, seed=0))]
#[allow(clippy::too_many_arguments)]
fn quadsim_thrust_stand<'py>(
    py: Python<'py>,
    levels: Vec<f64>,
    settle: f64,
    hold: f64,
    motor: usize,
    noise: [f64; 3],
    params: Option<Opts>,
    seed: u64,
) -> PyResult<Bound<'py, PyDict>> {
    let p = self::params(&params.unwrap_or_default()).map_err(|e| err(py, e))?;
    let e = guarded(py, || ex::thrust_stand(&levels, settle, hold, motor, noise, Some(p), seed))?;
    experiment(py, &e)
}

#[pyfunction]
#[pyo3(signature = (pwm0=1300.0, pwm1=1700.0, t_step=0.5, duration=2.0, noise=2.0, params=None, seed=0))]
#[allow(clippy::too_many_arguments)]
fn quadsim_motor_step<'py>(
    py: Python<'py>,
    pwm0: f64,
    pwm1: f64,
    t_step: f64,
    duration: f64,
    noise: f64,
    params: Option<Opts>,
    seed: u64,
) -> PyResult<Bound<'py, PyDict>> {
    let p = self::params(&params.unwrap_or_default()).map_err(|e| err(py, e))?;
    let e = guarded(py, || ex::motor_step(pwm0, pwm1, t_step, duration, noise, Some(p), seed))?;
    experiment(py, &e)
}

#[pyfunction]
#[pyo3(signature = (axis=0, b=0.15, length=0.6, theta0=0.0873, zeta=0.003, duration=40.0, fs=100.0, noise=[0.001, 0.005], params=None, seed=0))]
#[allow(clippy::too_many_arguments)]
fn quadsim_bifilar<'py>(
    py: Python<'py>,
    axis: usize,
    b: f64,
    length: f64,
    theta0: f64,
    zeta: f64,
    duration: f64,
    fs: f64,
    noise: [f64; 2],
    params: Option<Opts>,
    seed: u64,
) -> PyResult<Bound<'py, PyDict>> {
    let p = self::params(&params.unwrap_or_default()).map_err(|e| err(py, e))?;
    let e = guarded(py, || ex::bifilar(axis, b, length, theta0, zeta, duration, fs, noise, Some(p), seed))?;
    experiment(py, &e)
}

#[pyfunction]
#[pyo3(signature = (length=0.6, theta0=0.0873, zeta=0.003, duration=40.0, fs=100.0, noise=[0.001, 0.005], g=9.81, seed=0))]
#[allow(clippy::too_many_arguments)]
fn quadsim_pendulum<'py>(
    py: Python<'py>,
    length: f64,
    theta0: f64,
    zeta: f64,
    duration: f64,
    fs: f64,
    noise: [f64; 2],
    g: f64,
    seed: u64,
) -> PyResult<Bound<'py, PyDict>> {
    let e = guarded(py, || ex::pendulum(length, theta0, zeta, duration, fs, noise, g, seed))?;
    experiment(py, &e)
}

/// The simulator's size limits (see `quadcore::quadsim::run`).
#[pyfunction]
fn quadsim_limits<'py>(py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("max_ticks", run::MAX_TICKS)?;
    d.set_item("max_steps", run::MAX_STEPS)?;
    d.set_item("max_rows", run::MAX_ROWS)?;
    d.set_item("max_orientations", run::MAX_ORIENTATIONS)?;
    d.set_item("max_levels", run::MAX_LEVELS)?;
    Ok(d)
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(quadsim_limits, m)?)?;
    m.add_function(wrap_pyfunction!(quadsim_params, m)?)?;
    m.add_function(wrap_pyfunction!(quadsim_rate_tf, m)?)?;
    m.add_function(wrap_pyfunction!(quadsim_simulate, m)?)?;
    m.add_function(wrap_pyfunction!(quadsim_prbs, m)?)?;
    m.add_function(wrap_pyfunction!(quadsim_accel_session, m)?)?;
    m.add_function(wrap_pyfunction!(quadsim_mag_session, m)?)?;
    m.add_function(wrap_pyfunction!(quadsim_balancing, m)?)?;
    m.add_function(wrap_pyfunction!(quadsim_hover, m)?)?;
    m.add_function(wrap_pyfunction!(quadsim_thrust_stand, m)?)?;
    m.add_function(wrap_pyfunction!(quadsim_motor_step, m)?)?;
    m.add_function(wrap_pyfunction!(quadsim_bifilar, m)?)?;
    m.add_function(wrap_pyfunction!(quadsim_pendulum, m)?)?;
    Ok(())
}
