//! Real FFT with cached plans, and the DFT-even (periodic) windows of the spectral estimators.
//!
//! Plans are created once per length and shared by every thread (`Arc<dyn RealToComplex>`);
//! each worker keeps its own input, output and scratch buffers, so no transform allocates.

use std::collections::HashMap;
use std::f64::consts::PI;
use std::sync::{Arc, Mutex, OnceLock};

use realfft::num_complex::Complex;
use realfft::{RealFftPlanner, RealToComplex};

use crate::{Error, Result};

/// Largest transform length accepted (2^26 points, 512 MiB of f64 input per worker at most).
pub const MAX_FFT_LEN: usize = 1 << 26;

type Plan = Arc<dyn RealToComplex<f64>>;

/// The planner and the plans made so far, keyed by FFT length.
type PlanCache = Mutex<(RealFftPlanner<f64>, HashMap<usize, Plan>)>;

fn cache() -> &'static PlanCache {
    static CACHE: OnceLock<PlanCache> = OnceLock::new();
    CACHE.get_or_init(|| Mutex::new((RealFftPlanner::new(), HashMap::new())))
}

/// The forward real FFT plan of length `n`, planned once per process and then reused.
pub fn plan(n: usize) -> Result<Plan> {
    if n == 0 {
        return Err(Error::invalid("nfft", n, "must be >= 1"));
    }
    if n > MAX_FFT_LEN {
        return Err(Error::ResourceLimit { what: "FFT length".into(), requested: n, limit: MAX_FFT_LEN });
    }
    // A poisoned lock only means another thread panicked while planning; the map is still valid.
    let mut guard = match cache().lock() {
        Ok(g) => g,
        Err(p) => p.into_inner(),
    };
    let (planner, map) = &mut *guard;
    if let Some(p) = map.get(&n) {
        return Ok(Arc::clone(p));
    }
    let p = planner.plan_fft_forward(n);
    map.insert(n, Arc::clone(&p));
    Ok(p)
}

/// Per-worker buffers for one plan: a real input of length n, n/2+1 outputs and scratch.
pub struct Workspace {
    pub plan: Plan,
    pub input: Vec<f64>,
    pub output: Vec<Complex<f64>>,
    scratch: Vec<Complex<f64>>,
}

impl Workspace {
    pub fn new(plan: Plan) -> Self {
        let n = plan.len();
        let s = plan.get_scratch_len();
        Workspace { input: vec![0.0; n], output: vec![Complex::new(0.0, 0.0); n / 2 + 1], scratch: vec![Complex::new(0.0, 0.0); s], plan }
    }

    /// Transforms `self.input` (destroyed) into `self.output`:
    /// X_k = sum_{n=0}^{N-1} x_n exp(-2 pi i k n / N), k = 0..N/2 (units of x times samples).
    pub fn forward(&mut self) -> Result<()> {
        self.plan
            .process_with_scratch(&mut self.input, &mut self.output, &mut self.scratch)
            .map_err(|e| Error::shape("FFT buffers", self.plan.len(), e))
    }
}

/// Spectral windows. Named windows are DFT-even ("periodic"), as `scipy.signal.get_window`
/// returns them by default: the symmetric window of length M+1 with its last sample dropped.
#[derive(Debug, Clone, PartialEq)]
pub enum Window {
    /// w_n = 1.
    Boxcar,
    /// w_n = 0.5 - 0.5 cos(2 pi n / M).
    Hann,
    /// w_n = 0.54 - 0.46 cos(2 pi n / M).
    Hamming,
    /// w_n = 0.42 - 0.5 cos(2 pi n / M) + 0.08 cos(4 pi n / M).
    Blackman,
    /// Tapered cosine with taper fraction alpha in [0, 1] (alpha = 0 boxcar, 1 Hann).
    Tukey(f64),
    /// User-supplied values, used as given (its length fixes the segment length).
    Custom(Vec<f64>),
}

impl Window {
    /// Parses `hann`, `hamming`, `blackman`, `boxcar` (also `*_periodic`, `hanning`, `rect`,
    /// `rectangular`, `ones`) and `tukey` (taper 0.5 unless `param` is given).
    pub fn from_name(name: &str, param: Option<f64>) -> Result<Window> {
        let lower = name.to_ascii_lowercase();
        let base = lower.strip_suffix("_periodic").unwrap_or(&lower);
        Ok(match base {
            "hann" | "hanning" | "han" => Window::Hann,
            "hamming" | "hamm" | "ham" => Window::Hamming,
            "blackman" | "black" | "blk" => Window::Blackman,
            "boxcar" | "box" | "ones" | "rect" | "rectangular" => Window::Boxcar,
            "tukey" | "tuk" => {
                let a = param.unwrap_or(0.5);
                if !a.is_finite() {
                    return Err(Error::invalid("window alpha", a, "must be finite"));
                }
                Window::Tukey(a)
            }
            _ => {
                return Err(Error::invalid(
                    "window",
                    name,
                    "one of 'hann', 'hamming', 'blackman', 'boxcar', 'tukey' (or an array of values)",
                ))
            }
        })
    }

    /// The window's own length when it is custom.
    pub fn custom_len(&self) -> Option<usize> {
        match self {
            Window::Custom(v) => Some(v.len()),
            _ => None,
        }
    }

    /// The M periodic window values.
    pub fn values(&self, m: usize) -> Result<Vec<f64>> {
        if m == 0 {
            return Err(Error::invalid("nperseg", m, "must be >= 1"));
        }
        if let Window::Custom(v) = self {
            if v.len() != m {
                return Err(Error::shape("window", m, v.len()));
            }
            crate::error::check_finite("window", v)?;
            return Ok(v.clone());
        }
        if m == 1 {
            return Ok(vec![1.0]);
        }
        let cosine = |a: &[f64]| -> Vec<f64> {
            // general cosine window, periodic: phase_n = -pi + 2 pi n / M, w_n = sum_k a_k cos(k phase_n)
            // (same construction as a symmetric window of M + 1 points with the last one dropped).
            (0..m)
                .map(|n| {
                    let ph = -PI + 2.0 * PI * n as f64 / m as f64;
                    a.iter().enumerate().map(|(k, ak)| ak * (k as f64 * ph).cos()).sum()
                })
                .collect()
        };
        Ok(match self {
            Window::Boxcar => vec![1.0; m],
            Window::Hann => cosine(&[0.5, 0.5]),
            Window::Hamming => cosine(&[0.54, 0.46]),
            Window::Blackman => cosine(&[0.42, 0.50, 0.08]),
            Window::Tukey(alpha) => tukey(m + 1, *alpha)[..m].to_vec(),
            Window::Custom(_) => unreachable!("handled above"),
        })
    }
}

/// Symmetric Tukey window of `m` points: cosine tapers over alpha (M-1)/2 samples at each end.
fn tukey(m: usize, alpha: f64) -> Vec<f64> {
    if alpha <= 0.0 || m < 2 {
        return vec![1.0; m];
    }
    if alpha >= 1.0 {
        // symmetric Hann: 0.5 - 0.5 cos(2 pi n / (M - 1))
        return (0..m).map(|n| 0.5 - 0.5 * (2.0 * PI * n as f64 / (m - 1) as f64).cos()).collect();
    }
    let mm1 = (m - 1) as f64;
    let width = (alpha * mm1 / 2.0).floor() as usize;
    (0..m)
        .map(|n| {
            let nf = n as f64;
            if n <= width {
                0.5 * (1.0 + (PI * (-1.0 + 2.0 * nf / alpha / mm1)).cos())
            } else if n + width + 1 < m {
                1.0
            } else {
                0.5 * (1.0 + (PI * (-2.0 / alpha + 1.0 + 2.0 * nf / alpha / mm1)).cos())
            }
        })
        .collect()
}

/// Frequencies of a one-sided spectrum of an `nfft`-point transform: f_k = k fs / nfft \[Hz\].
/// 2^e exactly, for e in [-1022, 1023] (built from the exponent bits, no rounding).
pub fn pow2(e: i32) -> f64 {
    let e = e.clamp(-1022, 1023);
    f64::from_bits(((e + 1023) as u64) << 52)
}

/// Exponent e with 2^e <= `max_abs` < 2^(e+1), clamped to [-1000, 1000] (0 for 0 or a
/// non-finite value). Data are multiplied by 2^-e before squares and sums are formed, so that
/// finite inputs up to the float64 limit (|x| < 1.8e308) cannot overflow in intermediate
/// results; multiplying by a power of two is exact, so results are bit-for-bit those of the
/// unscaled computation wherever that one does not overflow.
pub fn scale_exponent(max_abs: f64) -> i32 {
    if !(max_abs > 0.0 && max_abs.is_finite()) {
        return 0;
    }
    (max_abs.log2().floor() as i32).clamp(-1000, 1000)
}

/// Largest |v| of a slice (0 for an empty one; NaN is ignored).
pub fn max_abs(v: &[f64]) -> f64 {
    v.iter().fold(0.0f64, |m, x| m.max(x.abs()))
}

pub fn rfft_freqs(nfft: usize, fs: f64) -> Vec<f64> {
    (0..nfft / 2 + 1).map(|k| k as f64 * fs / nfft as f64).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plan_is_cached_and_transform_matches_direct_dft() {
        let a = plan(12).unwrap();
        let b = plan(12).unwrap();
        assert!(Arc::ptr_eq(&a, &b));
        let mut ws = Workspace::new(a);
        let x: Vec<f64> = (0..12).map(|i| ((i * 7) % 5) as f64 - 1.3).collect();
        ws.input.copy_from_slice(&x);
        ws.forward().unwrap();
        for k in 0..7 {
            let (mut re, mut im) = (0.0, 0.0);
            for (n, v) in x.iter().enumerate() {
                let ph = -2.0 * PI * (k * n) as f64 / 12.0;
                re += v * ph.cos();
                im += v * ph.sin();
            }
            assert!((ws.output[k].re - re).abs() < 1e-12 && (ws.output[k].im - im).abs() < 1e-12);
        }
    }

    #[test]
    fn periodic_hann_values() {
        let w = Window::Hann.values(4).unwrap();
        let want = [0.0, 0.5, 1.0, 0.5];
        for (a, b) in w.iter().zip(want) {
            assert!((a - b).abs() < 1e-15);
        }
        assert!(Window::from_name("kaiser", None).is_err());
        assert!(plan(0).is_err());
    }
}
