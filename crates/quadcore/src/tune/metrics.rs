//! Response metrics of a closed-loop run.
//!
//! Integral criteria of an error signal `e(t)` sampled at `t_k = k ts` (seconds), integrated
//! with the trapezoid rule `int f dt ~ ts (sum f_k - (f_0 + f_(N-1)) / 2)`:
//!
//! - IAE  = int |e| dt            [e units x s]
//! - ISE  = int e^2 dt            [e units^2 x s]
//! - ITAE = int t |e| dt          [e units x s^2]  (THESIS §9: the GA fitness, summed over C1 and C2)
//! - ITSE = int t e^2 dt          [e units^2 x s^2]
//!
//! Step metrics of an output `y` following the first step of a reference `r` (overshoot in %,
//! rise time 10-90 % and settling time into a band, in seconds from the step) and the control
//! effort of the controller output `u` (`int u^2 dt`, peak |u|, total variation).

use crate::error::{check_finite, check_positive, Error, Result};

/// Integral criteria of one loop's error.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LoopMetrics {
    pub itae: f64,
    pub iae: f64,
    pub ise: f64,
    pub itse: f64,
}

impl LoopMetrics {
    /// Element-wise sum (the thesis' total ITAE = ITAE of C1 + ITAE of C2).
    pub fn add(&self, o: &LoopMetrics) -> LoopMetrics {
        LoopMetrics { itae: self.itae + o.itae, iae: self.iae + o.iae, ise: self.ise + o.ise, itse: self.itse + o.itse }
    }
}

/// The criterion a tuner minimises.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Cost {
    Itae,
    Iae,
    Ise,
    Itse,
}

impl Cost {
    /// Parses `"itae" | "iae" | "ise" | "itse"` (case-insensitive).
    pub fn parse(s: &str) -> Result<Cost> {
        match s.to_ascii_lowercase().as_str() {
            "itae" => Ok(Cost::Itae),
            "iae" => Ok(Cost::Iae),
            "ise" => Ok(Cost::Ise),
            "itse" => Ok(Cost::Itse),
            _ => Err(Error::invalid("cost", s, "must be one of itae, iae, ise, itse")),
        }
    }

    pub fn of(&self, m: &LoopMetrics) -> f64 {
        match self {
            Cost::Itae => m.itae,
            Cost::Iae => m.iae,
            Cost::Ise => m.ise,
            Cost::Itse => m.itse,
        }
    }
}

/// Streaming accumulator of the integral criteria (trapezoid rule), so an objective needs no
/// stored signal.
#[derive(Debug, Clone, Copy)]
pub struct IntegralAcc {
    ts: f64,
    k: usize,
    sum: LoopMetrics,
    first: LoopMetrics,
    last: LoopMetrics,
}

impl IntegralAcc {
    pub fn new(ts: f64) -> Self {
        IntegralAcc { ts, k: 0, sum: LoopMetrics::default(), first: LoopMetrics::default(), last: LoopMetrics::default() }
    }

    /// Adds sample `e_k` at `t_k = k ts`.
    #[inline]
    pub fn push(&mut self, e: f64) {
        let t = self.k as f64 * self.ts;
        let ae = e.abs();
        let se = e * e;
        let f = LoopMetrics { itae: t * ae, iae: ae, ise: se, itse: t * se };
        if self.k == 0 {
            self.first = f;
        }
        self.last = f;
        self.sum = self.sum.add(&f);
        self.k += 1;
    }

    /// The integrals over `[0, (N-1) ts]`.
    pub fn finish(&self) -> LoopMetrics {
        if self.k < 2 {
            return LoopMetrics::default();
        }
        let h = self.ts;
        let c = |s: f64, a: f64, b: f64| h * (s - 0.5 * (a + b));
        LoopMetrics {
            itae: c(self.sum.itae, self.first.itae, self.last.itae),
            iae: c(self.sum.iae, self.first.iae, self.last.iae),
            ise: c(self.sum.ise, self.first.ise, self.last.ise),
            itse: c(self.sum.itse, self.first.itse, self.last.itse),
        }
    }
}

/// Integral criteria of a sampled error signal.
pub fn loop_metrics(e: &[f64], ts: f64) -> Result<LoopMetrics> {
    check_finite("error", e)?;
    check_positive("ts", ts)?;
    let mut acc = IntegralAcc::new(ts);
    for &v in e {
        acc.push(v);
    }
    let m = acc.finish();
    check_criteria("error", &m)?;
    Ok(m)
}

/// Finite input can still give criteria beyond the float range (`ISE = int e^2 dt` of a signal
/// of 1e200, or `ITAE = int t |e| dt` with a huge `ts`): that is refused, never returned as inf.
pub fn check_criteria(what: &str, m: &LoopMetrics) -> Result<()> {
    for (n, v) in [("ITAE", m.itae), ("IAE", m.iae), ("ISE", m.ise), ("ITSE", m.itse)] {
        if !v.is_finite() {
            return Err(Error::invalid(
                what,
                format!("{n} = {v}"),
                "the integral criteria overflow the float range; rescale the signal or the sample time",
            ));
        }
    }
    Ok(())
}

/// Step-response characteristics of `y` after the first step of `r`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepMetrics {
    /// Time of the step \[s\] and its size (target - previous level).
    pub t_step: f64,
    pub amplitude: f64,
    /// Largest excursion beyond the target in the step's direction, % of |amplitude| (>= 0).
    pub overshoot_pct: f64,
    /// Peak value and its time after the step \[s\].
    pub peak: f64,
    pub peak_time: f64,
    /// 10 % to 90 % rise time \[s\]; None if 90 % is never reached within the segment.
    pub rise_time: Option<f64>,
    /// Time after the step \[s\] from which |y - target| stays within `band` |amplitude|; None if
    /// the output is still outside the band at the end of the segment.
    pub settling_time: Option<f64>,
    /// target - y at the end of the segment.
    pub steady_state_error: f64,
    /// Length of the constant-reference segment analysed \[s\].
    pub segment: f64,
}

/// Metrics of the first step of the reference: the first sample where `r` differs from its
/// previous level (the loop starts at rest at 0, so `r[0] != 0` is a step at t = 0). The segment
/// runs to the next change of `r` or to the end. Returns None when `r` never steps.
pub fn step_metrics(r: &[f64], y: &[f64], ts: f64, band: f64) -> Result<Option<StepMetrics>> {
    check_finite("reference", r)?;
    check_finite("output", y)?;
    check_positive("ts", ts)?;
    if !(band > 0.0 && band < 1.0) {
        return Err(Error::invalid("band", band, "must be in (0, 1)"));
    }
    if r.len() != y.len() {
        return Err(Error::shape("output", r.len(), y.len()));
    }
    let n = r.len();
    let mut prev = 0.0;
    let mut k0 = None;
    for (k, &v) in r.iter().enumerate() {
        if v != prev {
            k0 = Some(k);
            break;
        }
        prev = v;
    }
    let Some(k0) = k0 else { return Ok(None) };
    let target = r[k0];
    let mut k1 = n;
    for (k, &v) in r.iter().enumerate().skip(k0 + 1) {
        if v != target {
            k1 = k;
            break;
        }
    }
    let amp = target - prev;
    let dir = amp.signum();
    let seg = &y[k0..k1];
    // Progress towards the target in the step's direction, 0 at the old level, 1 at the target.
    let frac = |v: f64| (v - prev) / amp;
    let (mut peak, mut kp) = (seg[0], 0usize);
    for (i, &v) in seg.iter().enumerate() {
        if (v - peak) * dir > 0.0 {
            peak = v;
            kp = i;
        }
    }
    let overshoot_pct = (((peak - target) * dir).max(0.0) / amp.abs()) * 100.0;
    // Rise time: linear interpolation of the first crossings of 10 % and 90 %.
    let crossing = |level: f64| -> Option<f64> {
        let mut last = frac(if k0 > 0 { y[k0 - 1] } else { 0.0 });
        let mut last_t = -1.0;
        for (i, &v) in seg.iter().enumerate() {
            let f = frac(v);
            if f >= level {
                let ti = i as f64;
                if f == last {
                    return Some(ti * ts);
                }
                let x = last_t + (level - last) / (f - last) * (ti - last_t);
                return Some(x.max(0.0) * ts);
            }
            last = f;
            last_t = i as f64;
        }
        None
    };
    let rise_time = match (crossing(0.1), crossing(0.9)) {
        (Some(a), Some(b)) => Some(b - a),
        _ => None,
    };
    let tol = band * amp.abs();
    let settling_time = match seg.iter().rposition(|&v| (v - target).abs() > tol) {
        None => Some(0.0),
        Some(i) if i + 1 < seg.len() => Some((i + 1) as f64 * ts),
        Some(_) => None,
    };
    let out = StepMetrics {
        t_step: k0 as f64 * ts,
        amplitude: amp,
        overshoot_pct,
        peak,
        peak_time: kp as f64 * ts,
        rise_time,
        settling_time,
        steady_state_error: target - seg[seg.len() - 1],
        segment: seg.len() as f64 * ts,
    };
    // Differences of finite values near the float range overflow (y - target, % of the step):
    // refused rather than returned as inf.
    let vals = [out.t_step, out.amplitude, out.overshoot_pct, out.peak, out.peak_time, out.steady_state_error, out.segment];
    if vals.iter().chain(out.rise_time.iter()).chain(out.settling_time.iter()).any(|v| !v.is_finite()) {
        return Err(Error::invalid(
            "reference and output",
            "values near the float range",
            "the step figures overflow; rescale the signals or the sample time",
        ));
    }
    Ok(Some(out))
}

/// Control effort of the controller output.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Effort {
    /// int u^2 dt (trapezoid) [u^2 s].
    pub energy: f64,
    /// max |u|.
    pub peak: f64,
    /// sum |u_k - u_(k-1)|: how much the actuator moves.
    pub total_variation: f64,
}

pub fn effort(u: &[f64], ts: f64) -> Result<Effort> {
    check_finite("u", u)?;
    check_positive("ts", ts)?;
    let m = loop_metrics(u, ts)?;
    let peak = u.iter().fold(0.0f64, |a, v| a.max(v.abs()));
    let total_variation: f64 = u.windows(2).map(|w| (w[1] - w[0]).abs()).sum();
    if !total_variation.is_finite() {
        return Err(Error::invalid("u", "values near the float range", "the total variation overflows; rescale the signal"));
    }
    Ok(Effort { energy: m.ise, peak, total_variation })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn itae_of_exponential_matches_the_closed_form() {
        // e(t) = exp(-t): ITAE over [0, T] = 1 - (1 + T) exp(-T); IAE = 1 - exp(-T);
        // ISE = (1 - exp(-2T)) / 2; ITSE = 1/4 - (2T + 1) exp(-2T) / 4.
        let ts = 0.001;
        let n = 5001;
        let tt = (n - 1) as f64 * ts;
        let e: Vec<f64> = (0..n).map(|k| (-(k as f64) * ts).exp()).collect();
        let m = loop_metrics(&e, ts).unwrap();
        assert!((m.itae - (1.0 - (1.0 + tt) * (-tt).exp())).abs() < 1e-6);
        assert!((m.iae - (1.0 - (-tt).exp())).abs() < 1e-6);
        assert!((m.ise - 0.5 * (1.0 - (-2.0 * tt).exp())).abs() < 1e-6);
        assert!((m.itse - (0.25 - (2.0 * tt + 1.0) * (-2.0 * tt).exp() / 4.0)).abs() < 1e-6);
    }

    #[test]
    fn step_metrics_of_first_order_lag() {
        // y = 1 - exp(-t / tau): rise 10-90 % = tau ln 9, settling (2 %) = tau ln 50, no overshoot.
        let ts = 0.001;
        let tau = 0.5;
        let n = 6000;
        let r = vec![1.0; n];
        let y: Vec<f64> = (0..n).map(|k| 1.0 - (-(k as f64) * ts / tau).exp()).collect();
        let s = step_metrics(&r, &y, ts, 0.02).unwrap().unwrap();
        assert!((s.rise_time.unwrap() - tau * 9f64.ln()).abs() < 2e-3);
        assert!((s.settling_time.unwrap() - tau * 50f64.ln()).abs() < 2e-3);
        assert_eq!(s.overshoot_pct, 0.0);
        assert!(s.steady_state_error.abs() < 1e-5);
    }

    #[test]
    fn step_metrics_of_underdamped_second_order() {
        // zeta = 0.3, wn = 5: overshoot = 100 exp(-pi zeta / sqrt(1 - zeta^2)) = 37.23 %.
        let (z, wn, ts) = (0.3f64, 5.0f64, 1e-4);
        let wd = wn * (1.0 - z * z).sqrt();
        let n = 100_000;
        let r = vec![2.0; n];
        let y: Vec<f64> = (0..n)
            .map(|k| {
                let t = k as f64 * ts;
                2.0 * (1.0 - (-z * wn * t).exp() * ((wd * t).cos() + z / (1.0 - z * z).sqrt() * (wd * t).sin()))
            })
            .collect();
        let s = step_metrics(&r, &y, ts, 0.02).unwrap().unwrap();
        let os = 100.0 * (-std::f64::consts::PI * z / (1.0 - z * z).sqrt()).exp();
        assert!((s.overshoot_pct - os).abs() < 1e-3, "{}", s.overshoot_pct);
        assert!((s.peak_time - std::f64::consts::PI / wd).abs() < 2e-4);
    }

    #[test]
    fn no_step_and_bad_inputs() {
        assert!(step_metrics(&[0.0; 5], &[0.0; 5], 0.1, 0.02).unwrap().is_none());
        assert!(matches!(step_metrics(&[1.0; 5], &[0.0; 4], 0.1, 0.02), Err(Error::Shape { .. })));
        assert!(matches!(loop_metrics(&[f64::NAN], 0.1), Err(Error::NonFinite { .. })));
        assert!(Cost::parse("foo").is_err());
        assert_eq!(Cost::parse("ITAE").unwrap(), Cost::Itae);
    }
}
