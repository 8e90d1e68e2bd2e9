//! Accelerometer clipping: samples stuck at the sensor's range.
//!
//! With a known `limit` (full-scale range, e.g. 16 g) a sample is clipped when
//! |x| >= limit (1 - rel_tol). Without it, the channel's own extremes are taken as the range and
//! a sample counts when it lies within rel_tol (max - min) of max or min and belongs to a run
//! of at least `min_run` consecutive such samples on the same side: a real vibration signal
//! rarely repeats its extreme value, a saturated one stays there.

use crate::{Error, Result};

/// Clipping of one channel.
#[derive(Debug, Clone, PartialEq)]
pub struct ClipReport {
    pub channel: usize,
    /// Upper and lower levels used [units of x].
    pub hi: f64,
    pub lo: f64,
    /// Clipped samples.
    pub n_clipped: usize,
    pub fraction: f64,
    /// (first index, length) of each clipped run.
    pub runs: Vec<(usize, usize)>,
    pub clipped: bool,
}

pub fn detect_clipping(x: &[&[f64]], limit: Option<f64>, rel_tol: f64, min_run: usize) -> Result<Vec<ClipReport>> {
    let n = super::spectral::check_channels(x)?;
    if let Some(l) = limit {
        crate::error::check_positive("limit", l)?;
    }
    if !(0.0..1.0).contains(&rel_tol) {
        return Err(Error::invalid("rel_tol", rel_tol, "must be in [0, 1)"));
    }
    if min_run == 0 {
        return Err(Error::invalid("min_run", 0, "must be >= 1"));
    }
    Ok(x.iter()
        .enumerate()
        .map(|(c, ch)| {
            let (hi, lo, need) = match limit {
                Some(l) => (l * (1.0 - rel_tol), -l * (1.0 - rel_tol), 1),
                None => {
                    let mx = ch.iter().copied().fold(f64::NEG_INFINITY, f64::max);
                    let mn = ch.iter().copied().fold(f64::INFINITY, f64::min);
                    // rel_tol mx - rel_tol mn rather than rel_tol (mx - mn): no overflow for |x| near 1e308
                    let t = rel_tol * mx - rel_tol * mn;
                    (mx - t, mn + t, min_run)
                }
            };
            // a constant channel has no range to clip against
            let constant = limit.is_none() && ch.iter().all(|v| *v == ch[0]);
            let side = |v: f64| -> i8 {
                if constant {
                    0
                } else if v >= hi {
                    1
                } else if v <= lo {
                    -1
                } else {
                    0
                }
            };
            let mut runs = Vec::new();
            let mut i = 0;
            while i < n {
                let s = side(ch[i]);
                if s == 0 {
                    i += 1;
                    continue;
                }
                let start = i;
                while i < n && side(ch[i]) == s {
                    i += 1;
                }
                if i - start >= need {
                    runs.push((start, i - start));
                }
            }
            let n_clipped: usize = runs.iter().map(|r| r.1).sum();
            ClipReport { channel: c, hi, lo, n_clipped, fraction: n_clipped as f64 / n as f64, runs, clipped: n_clipped > 0 }
        })
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn saturated_sine_is_found() {
        let x: Vec<f64> = (0..1000).map(|i| (3.0 * (i as f64 * 0.05).sin()).clamp(-2.0, 2.0)).collect();
        let r = detect_clipping(&[&x], None, 1e-9, 3).unwrap();
        assert!(r[0].clipped && r[0].n_clipped > 100);
        let r2 = detect_clipping(&[&x], Some(2.0), 1e-9, 3).unwrap();
        assert_eq!(r2[0].n_clipped, x.iter().filter(|v| v.abs() >= 2.0 * (1.0 - 1e-9)).count());
        let clean: Vec<f64> = (0..1000).map(|i| (i as f64 * 0.05).sin()).collect();
        assert!(!detect_clipping(&[&clean], None, 1e-9, 3).unwrap()[0].clipped);
    }
}
