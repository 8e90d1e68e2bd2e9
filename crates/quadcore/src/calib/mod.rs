//! Sensor calibration (THESIS ch. 3.2): static-interval detection, the accelerometer error model
//! (eq 3.1-3.5), gyro bias/scale/misalignment (eq 3.2), the magnetometer ellipsoid fit
//! (eq 3.6-3.14) and the barometric altitude (eq 3.15-3.16).
//!
//! Owns: the sensor error models and their fits, with quality figures. Leaves to others: attitude
//! estimation from calibrated samples ([`crate::filters`]), simulated sensors ([`crate::quadsim`]).
//!
//! Samples are rows `[x, y, z]`; every routine checks finiteness and shapes first and reports
//! failures as [`crate::Error`] values. Iterative fits use the bounded Levenberg-Marquardt of
//! [`lm`].

pub mod accel;
pub mod gyro;
pub mod lm;
pub mod mag;
mod mag_sums;

pub use accel::{accelerometer, AccelCalibration, AccelModel, AccelOptions, ACCEL_PARAM_NAMES};
pub use gyro::{gyro, GyroCalibration};
pub use lm::{levenberg_marquardt, LmOptions, LmReport, Termination};
pub use mag::{magnetometer, sphere_coverage, MagCalibration, MagOptions};

use crate::error::{check_finite, check_positive, Error, Result};

/// One static interval `[start, stop)` (sample indices) with per-axis statistics.
#[derive(Debug, Clone)]
pub struct StaticInterval {
    pub start: usize,
    pub stop: usize,
    pub mean: [f64; 3],
    pub std: [f64; 3],
    pub gyro_mean: Option<[f64; 3]>,
    pub gyro_std: Option<[f64; 3]>,
}

/// Options of [`static_intervals`].
#[derive(Debug, Clone, Copy)]
pub struct StaticOptions {
    /// Centred window length in samples (>= 2).
    pub window: usize,
    /// Threshold on the window statistic of the accelerometer (acc units); `None`: automatic.
    pub threshold: Option<f64>,
    /// Threshold on the gyro window statistic; `None`: automatic (only used with a gyro).
    pub gyro_threshold: Option<f64>,
    /// Automatic thresholds are `factor` times the reference level of the statistic.
    pub factor: f64,
    /// Reference level: the median statistic over the first `init` samples when given (a
    /// recording that starts at rest, as in Tedaldi's protocol), else its 20 % quantile.
    pub init: Option<usize>,
    /// Shortest accepted interval, samples.
    pub min_len: usize,
}

impl Default for StaticOptions {
    fn default() -> Self {
        StaticOptions { window: 100, threshold: None, gyro_threshold: None, factor: 3.0, init: None, min_len: 100 }
    }
}

/// Detected intervals and the thresholds used.
#[derive(Debug, Clone)]
pub struct StaticDetection {
    pub intervals: Vec<StaticInterval>,
    pub threshold: f64,
    pub gyro_threshold: Option<f64>,
}

/// Window statistic `s_k = sqrt(sum_axes var(x[k - w/2 .. k + w/2]))` (units of `x`), from
/// prefix sums of the mean-removed samples.
pub fn window_statistic(x: &[[f64; 3]], window: usize) -> Vec<f64> {
    let n = x.len();
    let mut out = vec![0.0; n];
    if n == 0 {
        return out;
    }
    let mut mean = [0.0; 3];
    for v in x {
        for j in 0..3 {
            mean[j] += v[j] / n as f64;
        }
    }
    let mut s1 = vec![[0.0f64; 3]; n + 1];
    let mut s2 = vec![[0.0f64; 3]; n + 1];
    for (i, v) in x.iter().enumerate() {
        for j in 0..3 {
            let d = v[j] - mean[j];
            s1[i + 1][j] = s1[i][j] + d;
            s2[i + 1][j] = s2[i][j] + d * d;
        }
    }
    let h = window / 2;
    for (k, o) in out.iter_mut().enumerate() {
        let lo = k.saturating_sub(h);
        let hi = (k + window - h).min(n);
        let m = (hi - lo) as f64;
        let mut var = 0.0;
        for j in 0..3 {
            let a = s1[hi][j] - s1[lo][j];
            let b = s2[hi][j] - s2[lo][j];
            var += (b / m - (a / m) * (a / m)).max(0.0);
        }
        *o = var.sqrt();
    }
    out
}

fn reference_level(stat: &[f64], init: Option<usize>) -> f64 {
    let mut v: Vec<f64> = match init {
        Some(k) => stat[..k.min(stat.len())].to_vec(),
        None => stat.to_vec(),
    };
    v.sort_by(f64::total_cmp);
    let q = if init.is_some() { 0.5 } else { 0.2 };
    v[((v.len() - 1) as f64 * q) as usize]
}

fn stats(x: &[[f64; 3]]) -> ([f64; 3], [f64; 3]) {
    let n = x.len() as f64;
    let mut m = [0.0; 3];
    for v in x {
        for j in 0..3 {
            m[j] += v[j] / n;
        }
    }
    let mut s = [0.0; 3];
    for v in x {
        for j in 0..3 {
            s[j] += (v[j] - m[j]).powi(2) / n;
        }
    }
    (m, [s[0].sqrt(), s[1].sqrt(), s[2].sqrt()])
}

/// Finds the intervals where the accelerometer (and, if given, the gyro) window statistic stays
/// at or below its threshold for at least `min_len` samples.
pub fn static_intervals(acc: &[[f64; 3]], gyro: Option<&[[f64; 3]]>, opts: &StaticOptions) -> Result<StaticDetection> {
    if opts.window < 2 {
        return Err(Error::invalid("window", opts.window, "must be at least 2 samples"));
    }
    if opts.min_len < 1 {
        return Err(Error::invalid("min_len", opts.min_len, "must be at least 1 sample"));
    }
    check_positive("factor", opts.factor)?;
    if let Some(t) = opts.threshold {
        check_positive("threshold", t)?;
    }
    if let Some(t) = opts.gyro_threshold {
        check_positive("gyro_threshold", t)?;
    }
    let n = acc.len();
    if n < opts.window.max(opts.min_len) {
        return Err(Error::TooShort {
            needed: opts.window.max(opts.min_len),
            got: n,
            reason: "static detection needs at least one window and one minimum interval".into(),
        });
    }
    if let Some(k) = opts.init {
        if k < opts.window || k > n {
            return Err(Error::invalid("init", k, "must cover at least one window and lie inside the recording"));
        }
    }
    let flat: Vec<f64> = acc.iter().flat_map(|a| a.iter().copied()).collect();
    check_finite("acc", &flat)?;
    if let Some(g) = gyro {
        if g.len() != n {
            return Err(Error::shape("gyro samples", n, g.len()));
        }
        let f: Vec<f64> = g.iter().flat_map(|a| a.iter().copied()).collect();
        check_finite("gyro", &f)?;
    }
    let sa = window_statistic(acc, opts.window);
    // A noise-free level (exactly constant data) still gets a usable threshold.
    let floor = |lvl: f64, x: &[[f64; 3]]| {
        let scale = x.iter().map(|v| v[0].abs().max(v[1].abs()).max(v[2].abs())).fold(0.0, f64::max);
        lvl.max(1e-12 * scale.max(1e-300))
    };
    let thr = match opts.threshold {
        Some(t) => t,
        None => opts.factor * floor(reference_level(&sa, opts.init), acc),
    };
    let mut flag: Vec<bool> = sa.iter().map(|s| *s <= thr).collect();
    let mut gthr = None;
    if let Some(g) = gyro {
        let sg = window_statistic(g, opts.window);
        let t = match opts.gyro_threshold {
            Some(t) => t,
            None => opts.factor * floor(reference_level(&sg, opts.init), g),
        };
        gthr = Some(t);
        for (f, s) in flag.iter_mut().zip(&sg) {
            *f = *f && *s <= t;
        }
    }
    let mut intervals = vec![];
    let mut k = 0;
    while k < n {
        if !flag[k] {
            k += 1;
            continue;
        }
        let start = k;
        while k < n && flag[k] {
            k += 1;
        }
        if k - start >= opts.min_len {
            let (mean, std) = stats(&acc[start..k]);
            let (gm, gs) = match gyro {
                Some(g) => {
                    let (a, b) = stats(&g[start..k]);
                    (Some(a), Some(b))
                }
                None => (None, None),
            };
            intervals.push(StaticInterval { start, stop: k, mean, std, gyro_mean: gm, gyro_std: gs });
        }
    }
    Ok(StaticDetection { intervals, threshold: thr, gyro_threshold: gthr })
}

/// Scale height of the thesis' short form, eq 3.16: `h = 8453.669 ln(P0 / P)` (m).
pub const THESIS_SCALE_HEIGHT: f64 = 8453.669;

/// Barometric altitude (m), eq 3.15 solved for h: `h = h0 + (R T / (g M)) ln(P0 / P)` with
/// R = 8.314462618 J/(mol K), M = 0.0289644 kg/mol, g = 9.80665 m/s^2 and T in kelvin; without
/// a temperature the thesis' constant of eq 3.16 replaces `R T / (g M)`. Pressures in any one
/// unit.
pub fn barometric_altitude(p: &[f64], p0: f64, temperature: Option<f64>, h0: f64) -> Result<Vec<f64>> {
    check_positive("p0", p0)?;
    if !h0.is_finite() {
        return Err(Error::invalid("h0", h0, "must be finite"));
    }
    let scale = match temperature {
        Some(t) => {
            check_positive("temperature (K)", t)?;
            8.314462618 * t / (9.80665 * 0.0289644)
        }
        None => THESIS_SCALE_HEIGHT,
    };
    check_finite("pressure", p)?;
    if let Some(i) = p.iter().position(|v| !(*v > 0.0)) {
        return Err(Error::invalid("pressure", format!("{} at index {i}", p[i]), "must be > 0"));
    }
    // ln(p0 / p) as ln p0 - ln p: the ratio overflows for extreme pressures, the logarithms do not.
    let ln_p0 = p0.ln();
    Ok(p.iter().map(|v| h0 + scale * (ln_p0 - v.ln())).collect())
}

/// Affine correction `M (raw_i - offset)` of every row (`matrix` row-major 3x3): the `apply`
/// of every calibration result (accelerometer `T S`, gyro `K`, magnetometer `M`).
pub fn apply_affine(raw: &[[f64; 3]], offset: &[f64; 3], matrix: &[[f64; 3]; 3]) -> Result<Vec<[f64; 3]>> {
    let flat: Vec<f64> = raw.iter().flat_map(|a| a.iter().copied()).collect();
    check_finite("raw", &flat)?;
    check_finite("offset", offset)?;
    check_finite("matrix", &matrix.concat())?;
    let m = matrix;
    Ok(raw
        .iter()
        .map(|v| {
            let u = [v[0] - offset[0], v[1] - offset[1], v[2] - offset[2]];
            [
                m[0][0] * u[0] + m[0][1] * u[1] + m[0][2] * u[2],
                m[1][0] * u[0] + m[1][1] * u[1] + m[1][2] * u[2],
                m[2][0] * u[0] + m[2][1] * u[1] + m[2][2] * u[2],
            ]
        })
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finds_two_static_blocks() {
        let mut acc = vec![];
        for k in 0..1000 {
            let t = k as f64;
            let moving = (300..500).contains(&k);
            let wob = if moving { (t * 0.3).sin() * 0.5 } else { 0.0 };
            acc.push([wob + 1e-3 * ((t * 1.7).sin()), 1e-3 * (t * 2.3).cos(), 1.0]);
        }
        let det = static_intervals(&acc, None, &StaticOptions { window: 20, min_len: 50, ..Default::default() }).unwrap();
        assert_eq!(det.intervals.len(), 2, "{:?}", det.intervals);
        assert_eq!(det.intervals[0].start, 0);
        assert!(det.intervals[0].stop <= 300 && det.intervals[0].stop >= 285);
        assert!(det.intervals[1].start >= 500 && det.intervals[1].start <= 515);
        assert_eq!(det.intervals[1].stop, 1000);
    }

    #[test]
    fn altitude_inverts_eq_3_15() {
        let h = barometric_altitude(&[101325.0 * (-100.0f64 / THESIS_SCALE_HEIGHT).exp()], 101325.0, None, 0.0).unwrap();
        assert!((h[0] - 100.0).abs() < 1e-9);
        let h = barometric_altitude(&[90000.0], 101325.0, Some(288.15), 10.0).unwrap();
        let expect = 10.0 + 8.314462618 * 288.15 / (9.80665 * 0.0289644) * (101325.0f64 / 90000.0).ln();
        assert!((h[0] - expect).abs() < 1e-9);
        assert!(barometric_altitude(&[0.0], 1.0, None, 0.0).is_err());
    }
}
