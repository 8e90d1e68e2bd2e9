//! Simulation, k-step prediction and the fit measure of polynomial models.
//!
//! `a = [a1..a_na]` (the leading 1 of A is implicit), `b[i]` the B polynomial of input `i`
//! with its delay zeros (`b[i][l]` multiplies `u_i(t - l)`).

use super::{validate_records, Record};
use crate::error::{check_finite, Error, Result};
use crate::linalg::max_root_radius;

/// Magnitude beyond which a simulated output counts as diverged.
const DIVERGENCE: f64 = 1e150;

fn check_model(a: &[f64], b: &[Vec<f64>], nu: usize) -> Result<()> {
    check_finite("a", a)?;
    if b.len() != nu {
        return Err(Error::shape("B polynomials", format!("{nu} (one per input)"), b.len()));
    }
    for (i, bi) in b.iter().enumerate() {
        check_finite(&format!("b[{i}]"), bi)?;
    }
    Ok(())
}

/// First sample that has a full set of past values: `max(na, len(b_i) - 1)`.
pub fn model_t0(a: &[f64], b: &[Vec<f64>]) -> usize {
    b.iter().map(|bi| bi.len().saturating_sub(1)).fold(a.len(), usize::max)
}

#[inline]
fn exogenous(b: &[Vec<f64>], u: &[&[f64]], t: usize) -> f64 {
    let mut v = 0.0;
    for (bi, ui) in b.iter().zip(u) {
        for (l, bl) in bi.iter().enumerate() {
            if *bl != 0.0 && t >= l {
                v += bl * ui[t - l];
            }
        }
    }
    v
}

fn diverged(a: &[f64]) -> Error {
    let r = max_root_radius(a);
    // A stable model grows past the guard only when the data itself is that large.
    let reason = if r < 1.0 {
        "the simulated output grew beyond 1e150 although the model is stable: the data or the gains are too large; rescale them"
    } else {
        "the simulated output grew beyond 1e150; the model is unstable"
    };
    Error::UnstableSimulation { reason: reason.into(), max_pole_radius: r }
}

/// Simulates `A(q) y = B(q) u` from the inputs. The first `init.len()` outputs are taken from
/// `init` (initial conditions); the rest are simulated, using only simulated past outputs.
/// Past values before time 0 are zero.
pub fn simulate(a: &[f64], b: &[Vec<f64>], u: &[&[f64]], init: &[f64]) -> Result<Vec<f64>> {
    check_model(a, b, u.len())?;
    let n = u.first().map(|x| x.len()).unwrap_or(init.len());
    for (i, ui) in u.iter().enumerate() {
        if ui.len() != n {
            return Err(Error::shape(&format!("length of u[{i}]"), n, ui.len()));
        }
        check_finite(&format!("u[{i}]"), ui)?;
    }
    check_finite("initial outputs", init)?;
    let mut y = vec![0.0; n];
    let k0 = init.len().min(n);
    y[..k0].copy_from_slice(&init[..k0]);
    for t in k0..n {
        let mut v = exogenous(b, u, t);
        for (i, ai) in a.iter().enumerate() {
            if t > i {
                v -= ai * y[t - i - 1];
            }
        }
        if !(v.abs() < DIVERGENCE) {
            return Err(diverged(a));
        }
        y[t] = v;
    }
    Ok(y)
}

/// `horizon`-step-ahead prediction `yhat(t | t - horizon)` of one record: measured outputs up
/// to `t - horizon`, predicted ones after. Samples `t < t0` (`t0` from [`model_t0`]) are the
/// measured outputs (initial conditions). `horizon = None` is pure simulation from `t0` on;
/// `horizon = 1` gives the one-step predictor whose errors are the ARX equation errors.
pub fn predict(a: &[f64], b: &[Vec<f64>], rec: &Record<'_>, horizon: Option<usize>) -> Result<Vec<f64>> {
    validate_records(std::slice::from_ref(rec))?;
    check_model(a, b, rec.u.len())?;
    let n = rec.len();
    let t0 = model_t0(a, b).min(n);
    let y = rec.y;
    let k = match horizon {
        None => return simulate(a, b, &rec.u, &y[..t0]),
        Some(0) => return Err(Error::invalid("horizon", 0, "must be >= 1 (or None for simulation)")),
        Some(k) if k >= n => return simulate(a, b, &rec.u, &y[..t0]),
        Some(k) => k,
    };
    let mut out = y.to_vec();
    if k == 1 {
        for (t, o) in out.iter_mut().enumerate().skip(t0) {
            let mut v = exogenous(b, &rec.u, t);
            for (i, ai) in a.iter().enumerate() {
                v -= ai * y[t - i - 1];
            }
            *o = v;
        }
        return Ok(out);
    }
    // Window of k predicted values, restarted from the measurements at every t.
    let mut w = vec![0.0; n];
    for t in t0..n {
        let start = (t + 1).saturating_sub(k).max(t0);
        for s in start..=t {
            let mut v = exogenous(b, &rec.u, s);
            for (i, ai) in a.iter().enumerate() {
                let j = s - i - 1;
                let past = if j >= start { w[j] } else { y[j] };
                v -= ai * past;
            }
            if !(v.abs() < DIVERGENCE) {
                return Err(diverged(a));
            }
            w[s] = v;
        }
        out[t] = w[t];
    }
    Ok(out)
}

/// Fit in percent, `100 (1 - |y - yhat| / |y - mean(y)|)` over samples `t0..N-1`.
pub fn fit_percent(y: &[f64], yhat: &[f64], t0: usize) -> Result<f64> {
    if y.len() != yhat.len() {
        return Err(Error::shape("prediction", y.len(), yhat.len()));
    }
    if y.len() <= t0 + 1 {
        return Err(Error::TooShort {
            needed: t0 + 2,
            got: y.len(),
            reason: "fit needs at least two samples after the initial conditions".into(),
        });
    }
    check_finite("y", y)?;
    check_finite("yhat", yhat)?;
    let ys = &y[t0..];
    let hs = &yhat[t0..];
    let mean = ys.iter().sum::<f64>() / ys.len() as f64;
    let num: f64 = ys.iter().zip(hs).map(|(a, b)| (a - b) * (a - b)).sum::<f64>().sqrt();
    let den: f64 = ys.iter().map(|a| (a - mean) * (a - mean)).sum::<f64>().sqrt();
    if !(den > 0.0) {
        return Err(Error::NotExcited { channel: "y (constant over the fit range)".into(), needed: 1, achieved: 0 });
    }
    Ok(100.0 * (1.0 - num / den))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn first_order_step_response() {
        // y(t) = 0.5 y(t-1) + u(t-1): step response 2 (1 - 0.5^t).
        let u = vec![1.0; 20];
        let y = simulate(&[-0.5], &[vec![0.0, 1.0]], &[&u], &[0.0]).unwrap();
        for (t, v) in y.iter().enumerate() {
            assert!((v - 2.0 * (1.0 - 0.5f64.powi(t as i32))).abs() < 1e-14);
        }
    }

    #[test]
    fn unstable_model_raises() {
        let u = vec![1.0; 5000];
        match simulate(&[-1.5], &[vec![0.0, 1.0]], &[&u], &[0.0]) {
            Err(Error::UnstableSimulation { max_pole_radius, .. }) => assert!((max_pole_radius - 1.5).abs() < 1e-12),
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn long_horizon_prediction_is_simulation_and_one_step_is_exact_on_clean_data() {
        let u: Vec<f64> = (0..200).map(|i| ((i * 7) % 11) as f64 - 5.0).collect();
        let a = [-0.9, 0.2];
        let b = vec![vec![0.0, 0.0, 1.0, 0.5]];
        let y = simulate(&a, &b, &[&u], &[]).unwrap();
        let rec = Record::new(&y, vec![&u]);
        let p1 = predict(&a, &b, &rec, Some(1)).unwrap();
        let p5 = predict(&a, &b, &rec, Some(5)).unwrap();
        for t in 0..200 {
            assert!((p1[t] - y[t]).abs() < 1e-10);
            assert!((p5[t] - y[t]).abs() < 1e-10);
        }
        assert!((fit_percent(&y, &p5, 3).unwrap() - 100.0).abs() < 1e-9);
    }
}
