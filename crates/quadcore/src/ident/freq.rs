//! Frequency domain of identified models and non-parametric frequency-response estimates.
//!
//! Conventions: frequencies are normalised, `w` in rad/sample (`w = omega Ts`, omega in rad/s),
//! `0 <= w <= pi`; the shift operator becomes `x = q^-1 = exp(-i w)` on the unit circle.
//!
//! - [`poly_response`]: `G_i(e^{iw}) = B_i(x) / (A(x) F_i(x))` for every input of a polynomial
//!   model, and with a parameter covariance `P` its first-order uncertainty: the Jacobian
//!   `dG/da_k = -G x^k / A`, `dG/db_l = x^l / (A F)`, `dG/df_k = -G x^k / F` (analytic, no
//!   numerical differentiation), propagated to the covariance of (Re G, Im G) as `J P J^T`, then
//!   to `|G|` and `arg G` by linearisation. [`poly_response_mc`] draws parameter vectors from
//!   `N(theta, P)` (seeded) to check the linearisation.
//! - [`spa`]: Blackman-Tukey spectral analysis. Sample covariances
//!   `R_xz(tau) = (1/N) sum_t x(t + tau) z(t)` of the mean-removed signals, a lag window
//!   `W(tau)` of width `gamma`, spectra `Phi(w) = sum_{|tau| < gamma} W(tau) R(tau) e^{-i w tau}`,
//!   `G = Phi_yu Phi_uu^-1`, noise spectrum `Phi_v = Phi_y - G Phi_uu G^H`, and the asymptotic
//!   variance `E|G_i - G_i0|^2 = (C_W / N) Phi_v [Phi_uu^-1]_ii`, `C_W = sum_tau W(tau)^2`.
//! - [`etfe`]: empirical transfer-function estimate `Y_k / U_k` on the DFT bins
//!   `w_k = 2 pi k / N`, smoothed as a weighted least-squares fit over the `2M + 1` neighbouring
//!   bins with Hann weights; the noise level comes from the weighted residual with its exact
//!   degrees of freedom.
//! - [`reference_frf`]: Welch cross-spectral estimate `G = P_ry / P_ru` with an instrument `r`
//!   uncorrelated with the noise: `r = u` is the H1 estimator of open-loop data, `r` the known
//!   reference or excitation of a closed-loop experiment is the indirect estimator. Built on the
//!   segmentation, windows, detrending and FFT plans of [`crate::vibration`].
//!
//! Spectra of a pair of channels are computed on data scaled by powers of two (exact), so finite
//! inputs up to the float64 limit do not overflow; a result that still leaves the float64 range
//! is refused. Frequencies where the input carries no power (relative `1e-12` of its largest
//! value) give NaN estimates, documented as such (`valid` is false there).

use nalgebra::DMatrix;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use rayon::prelude::*;
pub use realfft::num_complex::Complex64;

use crate::error::{check_finite, check_positive};
use crate::vibration::fft::{max_abs, plan, pow2, scale_exponent, Workspace, MAX_FFT_LEN};
use crate::vibration::spectral::{detrend_in_place, resolve, SegmentOptions};
use crate::{Error, Result};

/// Largest number of frequencies of one evaluation.
pub const MAX_FREQS: usize = 1_000_000;

/// Largest work of an uncertainty evaluation, frequencies x parameters^2 (about 10 s).
pub const MAX_WORK: usize = 4_000_000_000;

/// Largest number of Monte Carlo draws.
pub const MAX_DRAWS: usize = 100_000;

/// Relative level below which an input spectrum counts as zero (no excitation).
pub const NO_POWER: f64 = 1e-12;

fn check_grid(w: &[f64]) -> Result<()> {
    if w.is_empty() {
        return Err(Error::shape("w", "at least one frequency", 0));
    }
    if w.len() > MAX_FREQS {
        return Err(Error::ResourceLimit { what: "frequencies".into(), requested: w.len(), limit: MAX_FREQS });
    }
    check_finite("w", w)?;
    for &v in w {
        // a hair of tolerance so that pi / ts * ts rounding above pi is still the Nyquist point
        if !(0.0..=std::f64::consts::PI * (1.0 + 1e-12)).contains(&v) {
            return Err(Error::invalid("w", v, "normalised frequencies must lie in [0, pi] rad/sample (0 to the Nyquist frequency)"));
        }
    }
    Ok(())
}

/// The polynomials of a model `A(q) y = sum_i B_i(q) / F_i(q) u_i + ...` and where their
/// coefficients sit in the parameter vector (for the Jacobian).
#[derive(Debug, Clone)]
pub struct PolyParts<'a> {
    /// `[1, a1, ..., a_na]`; parameters `a1..a_na` are `theta[0..na]`.
    pub a: &'a [f64],
    /// Per input: `nk` zeros then `b_nk .. b_(nk+nb-1)` (trailing zeros allowed).
    pub b: Vec<&'a [f64]>,
    pub nb: Vec<usize>,
    pub nk: Vec<usize>,
    /// Per input: `[1, f1, ..., f_nf]` (`[1]` when the structure has no F).
    pub f: Vec<&'a [f64]>,
    /// Index of `b_nk` of input i in the parameter vector.
    pub b_offset: Vec<usize>,
    /// Index of `f1` of input i in the parameter vector.
    pub f_offset: Vec<usize>,
    /// Length d of the parameter vector (covariance is d x d).
    pub n_params: usize,
}

impl PolyParts<'_> {
    fn validate(&self) -> Result<()> {
        let nu = self.b.len();
        if nu == 0 {
            return Err(Error::shape("b", "at least one input", 0));
        }
        for (what, n) in [
            ("nb", self.nb.len()),
            ("nk", self.nk.len()),
            ("f", self.f.len()),
            ("b_offset", self.b_offset.len()),
            ("f_offset", self.f_offset.len()),
        ] {
            if n != nu {
                return Err(Error::shape(what, format!("one entry per input ({nu})"), n));
            }
        }
        if self.a.first() != Some(&1.0) {
            return Err(Error::invalid("a", "a[0]", "must be monic: [1, a1, ..., a_na]"));
        }
        check_finite("a", self.a)?;
        let na = self.a.len() - 1;
        if na > self.n_params {
            return Err(Error::shape("a", format!("at most n_params = {} coefficients", self.n_params), na));
        }
        for i in 0..nu {
            check_finite(&format!("b[{i}]"), self.b[i])?;
            check_finite(&format!("f[{i}]"), self.f[i])?;
            if self.b[i].len() < self.nk[i] + self.nb[i] {
                return Err(Error::shape(&format!("b[{i}]"), format!(">= nk + nb = {}", self.nk[i] + self.nb[i]), self.b[i].len()));
            }
            if self.f[i].first() != Some(&1.0) {
                return Err(Error::invalid(&format!("f[{i}]"), "f[0]", "must be monic: [1, f1, ..., f_nf]"));
            }
            if self.b_offset[i] + self.nb[i] > self.n_params || self.f_offset[i] + self.f[i].len() - 1 > self.n_params {
                return Err(Error::shape(&format!("offsets of input {i}"), format!("inside the {} parameters", self.n_params), "beyond"));
            }
        }
        Ok(())
    }
}

/// `sum_k c_k x^k` by Horner's rule.
fn horner(c: &[f64], x: Complex64) -> Complex64 {
    c.iter().rev().fold(Complex64::new(0.0, 0.0), |acc, &v| acc * x + v)
}

/// Response of a model and its uncertainty on a grid, one row per input.
#[derive(Debug, Clone)]
pub struct PolyResponse {
    pub g: Vec<Vec<Complex64>>,
    /// Var(Re G), Var(Im G), Cov(Re G, Im G) when a covariance was given.
    pub var_re: Vec<Vec<f64>>,
    pub var_im: Vec<Vec<f64>>,
    pub cov_reim: Vec<Vec<f64>>,
    /// First-order standard deviations of |G| (units of G) and of arg G (rad).
    pub sd_mag: Vec<Vec<f64>>,
    pub sd_phase: Vec<Vec<f64>>,
}

/// Response and gradient at one frequency for input i: returns G and dG/dtheta (dense, length d).
fn response_at(p: &PolyParts<'_>, i: usize, w: f64, grad: Option<&mut [Complex64]>) -> Result<Complex64> {
    let x = Complex64::from_polar(1.0, -w);
    let a = horner(p.a, x);
    let f = horner(p.f[i], x);
    let b = horner(p.b[i], x);
    let den = a * f;
    // A pole on the unit circle at this frequency: the response is infinite there.
    let scale = p.a.iter().map(|v| v.abs()).sum::<f64>() * p.f[i].iter().map(|v| v.abs()).sum::<f64>();
    if !(den.norm() > 1e-14 * scale) {
        return Err(Error::invalid(
            "w",
            w,
            "the model has a pole on the unit circle at this frequency (A F = 0), its response is infinite there",
        ));
    }
    let g = b / den;
    if !(g.re.is_finite() && g.im.is_finite()) {
        return Err(Error::invalid("model", "coefficients", "the response exceeds the float64 range"));
    }
    if let Some(jac) = grad {
        jac.iter_mut().for_each(|v| *v = Complex64::new(0.0, 0.0));
        let na = p.a.len() - 1;
        // dG/da_k = -G x^k / A
        let ga = -g / a;
        let mut xk = Complex64::new(1.0, 0.0);
        for jk in jac.iter_mut().take(na) {
            xk *= x;
            *jk = ga * xk;
        }
        // dG/db_l = x^l / (A F), l = nk..nk+nb-1
        let inv = Complex64::new(1.0, 0.0) / den;
        let mut xl = x.powu(p.nk[i] as u32);
        for l in 0..p.nb[i] {
            jac[p.b_offset[i] + l] = inv * xl;
            xl *= x;
        }
        // dG/df_k = -G x^k / F
        let gf = -g / f;
        let mut xk = Complex64::new(1.0, 0.0);
        for k in 0..p.f[i].len() - 1 {
            xk *= x;
            jac[p.f_offset[i] + k] = gf * xk;
        }
        if jac.iter().any(|v| !(v.re.is_finite() && v.im.is_finite())) {
            return Err(Error::invalid("model", "coefficients", "the response gradient exceeds the float64 range"));
        }
    }
    Ok(g)
}

/// Response `G_i(e^{iw})` of every input on the grid `w` (rad/sample); with `cov` (d x d,
/// row-major) also the first-order covariance of (Re G, Im G) and the standard deviations of
/// |G| and arg G: `var|G| = (Re^2 var_re + 2 Re Im cov + Im^2 var_im) / |G|^2`,
/// `var arg G = (Im^2 var_re - 2 Re Im cov + Re^2 var_im) / |G|^4`.
pub fn poly_response(p: &PolyParts<'_>, w: &[f64], cov: Option<&[f64]>) -> Result<PolyResponse> {
    p.validate()?;
    check_grid(w)?;
    let d = p.n_params;
    let nu = p.b.len();
    let pm = match cov {
        None => None,
        Some(c) => {
            if c.len() != d * d {
                return Err(Error::shape("cov", format!("{d} x {d} values"), c.len()));
            }
            check_finite("cov", c)?;
            let work = w.len().saturating_mul(d).saturating_mul(d).saturating_mul(nu);
            if work > MAX_WORK {
                return Err(Error::ResourceLimit {
                    what: "uncertainty work (frequencies x inputs x parameters^2)".into(),
                    requested: work,
                    limit: MAX_WORK,
                });
            }
            // Scaled so that large covariances (up to 1e300 entries) stay finite in J P J^T.
            let s = max_abs(c);
            let e = scale_exponent(s);
            Some((DMatrix::from_row_slice(d, d, c).map(|v| v * pow2(-e)), e))
        }
    };
    let mut out = PolyResponse { g: vec![], var_re: vec![], var_im: vec![], cov_reim: vec![], sd_mag: vec![], sd_phase: vec![] };
    for i in 0..nu {
        let rows: Vec<(Complex64, [f64; 5])> = w
            .par_iter()
            .map_init(
                || vec![Complex64::new(0.0, 0.0); d],
                |jac, &wk| -> Result<(Complex64, [f64; 5])> {
                    match &pm {
                        None => Ok((response_at(p, i, wk, None)?, [f64::NAN; 5])),
                        Some((pmat, e)) => {
                            let g = response_at(p, i, wk, Some(jac))?;
                            let (mut vr, mut vi, mut cri) = (0.0, 0.0, 0.0);
                            for r in 0..d {
                                let (jr, ji) = (jac[r].re, jac[r].im);
                                if jr == 0.0 && ji == 0.0 {
                                    continue;
                                }
                                let (mut sr, mut si) = (0.0, 0.0);
                                for c in 0..d {
                                    let pv = pmat[(r, c)];
                                    sr += pv * jac[c].re;
                                    si += pv * jac[c].im;
                                }
                                vr += jr * sr;
                                vi += ji * si;
                                cri += jr * si;
                            }
                            let sc = pow2(*e);
                            let (vr, vi, cri) = (vr.max(0.0) * sc, vi.max(0.0) * sc, cri * sc);
                            let m2 = g.norm_sqr();
                            let (sm, sp) = if m2 > 0.0 {
                                let vm = (g.re * g.re * vr + 2.0 * g.re * g.im * cri + g.im * g.im * vi) / m2;
                                let vp = (g.im * g.im * vr - 2.0 * g.re * g.im * cri + g.re * g.re * vi) / (m2 * m2);
                                (vm.max(0.0).sqrt(), vp.max(0.0).sqrt())
                            } else {
                                // |G| = 0: the phase is undefined; |G| moves by the complex spread
                                ((vr + vi).sqrt(), f64::NAN)
                            };
                            Ok((g, [vr, vi, cri, sm, sp]))
                        }
                    }
                },
            )
            .collect::<Result<_>>()?;
        out.g.push(rows.iter().map(|r| r.0).collect());
        if pm.is_some() {
            let col = |j: usize| rows.iter().map(|r| r.1[j]).collect::<Vec<f64>>();
            let (vr, vi, cr, sm, sp) = (col(0), col(1), col(2), col(3), col(4));
            if vr.iter().chain(&vi).chain(&cr).chain(&sm).any(|v| !v.is_finite()) {
                return Err(Error::invalid("cov", "entries", "the response variance exceeds the float64 range"));
            }
            out.var_re.push(vr);
            out.var_im.push(vi);
            out.cov_reim.push(cr);
            out.sd_mag.push(sm);
            out.sd_phase.push(sp);
        }
    }
    Ok(out)
}

/// Monte Carlo spread of the response: `n_draws` parameter vectors `theta + L z`, `z` standard
/// normal from a `ChaCha8Rng` seeded with `seed`, `L L^T = P` (symmetric eigen-decomposition,
/// negative eigenvalues of a numerically indefinite P set to zero).
#[derive(Debug, Clone)]
pub struct McResponse {
    /// Sample standard deviation of |G| and of arg(G_draw / G) (rad), per input and frequency.
    pub sd_mag: Vec<Vec<f64>>,
    pub sd_phase: Vec<Vec<f64>>,
    pub n_draws: usize,
    pub seed: u64,
}

/// See [`McResponse`]. `theta` is the parameter vector the `PolyParts` were built from.
pub fn poly_response_mc(p: &PolyParts<'_>, theta: &[f64], w: &[f64], cov: &[f64], n_draws: usize, seed: u64) -> Result<McResponse> {
    p.validate()?;
    check_grid(w)?;
    let d = p.n_params;
    if theta.len() != d {
        return Err(Error::shape("theta", d, theta.len()));
    }
    check_finite("theta", theta)?;
    if cov.len() != d * d {
        return Err(Error::shape("cov", format!("{d} x {d} values"), cov.len()));
    }
    check_finite("cov", cov)?;
    if n_draws < 2 {
        return Err(Error::invalid("n_draws", n_draws, "at least 2 draws are needed for a spread"));
    }
    if n_draws > MAX_DRAWS {
        return Err(Error::ResourceLimit { what: "Monte Carlo draws".into(), requested: n_draws, limit: MAX_DRAWS });
    }
    let nu = p.b.len();
    let work = n_draws.saturating_mul(w.len()).saturating_mul(nu).saturating_mul(p.a.len() + 8);
    if work > MAX_WORK {
        return Err(Error::ResourceLimit {
            what: "Monte Carlo work (draws x frequencies x inputs)".into(),
            requested: work,
            limit: MAX_WORK,
        });
    }
    let s = max_abs(cov);
    let e = scale_exponent(s);
    let pm = DMatrix::from_row_slice(d, d, cov).map(|v| v * pow2(-e));
    let eig = nalgebra::SymmetricEigen::try_new(pm, 1e-15, 10_000)
        .ok_or_else(|| Error::NoConvergence { what: "eigen-decomposition of cov".into(), reason: "no convergence".into() })?;
    let sq = pow2(e).sqrt();
    let l = DMatrix::from_fn(d, d, |r, c| eig.eigenvectors[(r, c)] * eig.eigenvalues[c].max(0.0).sqrt() * sq);
    let nominal = poly_response(p, w, None)?;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let draws: Vec<Vec<f64>> = (0..n_draws)
        .map(|_| {
            let z: Vec<f64> = (0..d).map(|_| StandardNormal.sample(&mut rng)).collect();
            (0..d).map(|r| theta[r] + (0..d).map(|c| l[(r, c)] * z[c]).sum::<f64>()).collect()
        })
        .collect();
    // Polynomials of each draw, rebuilt from the parameter layout.
    let na = p.a.len() - 1;
    let mut sum_m = vec![vec![0.0; w.len()]; nu];
    let mut sum_m2 = vec![vec![0.0; w.len()]; nu];
    let mut sum_p2 = vec![vec![0.0; w.len()]; nu];
    for th in &draws {
        let mut a = p.a.to_vec();
        a[1..=na].copy_from_slice(&th[..na]);
        for i in 0..nu {
            let mut b = p.b[i].to_vec();
            b[p.nk[i]..p.nk[i] + p.nb[i]].copy_from_slice(&th[p.b_offset[i]..p.b_offset[i] + p.nb[i]]);
            let mut f = p.f[i].to_vec();
            let nf = f.len() - 1;
            f[1..].copy_from_slice(&th[p.f_offset[i]..p.f_offset[i] + nf]);
            for (k, &wk) in w.iter().enumerate() {
                let x = Complex64::from_polar(1.0, -wk);
                let g = horner(&b, x) / (horner(&a, x) * horner(&f, x));
                let g0 = nominal.g[i][k];
                let m = g.norm();
                let ph = if g0.norm() > 0.0 { (g / g0).arg() } else { 0.0 };
                sum_m[i][k] += m;
                sum_m2[i][k] += m * m;
                sum_p2[i][k] += ph * ph;
            }
        }
    }
    let n = n_draws as f64;
    let sd = |s: &[f64], s2: &[f64]| -> Vec<f64> { s.iter().zip(s2).map(|(a, b)| ((b - a * a / n) / (n - 1.0)).max(0.0).sqrt()).collect() };
    let sd_mag: Vec<Vec<f64>> = (0..nu).map(|i| sd(&sum_m[i], &sum_m2[i])).collect();
    // the phase deviation is measured from the nominal response, so its spread is about 0
    let sd_phase: Vec<Vec<f64>> = (0..nu).map(|i| sum_p2[i].iter().map(|v| (v / (n - 1.0)).sqrt()).collect()).collect();
    if sd_mag.iter().chain(&sd_phase).flatten().any(|v| !v.is_finite()) {
        return Err(Error::invalid("cov", "entries", "a drawn model has an infinite response on the grid (a pole on the unit circle)"));
    }
    Ok(McResponse { sd_mag, sd_phase, n_draws, seed })
}

/// Lag windows of the Blackman-Tukey estimate, `W(tau)` for `|tau| < gamma`, 0 beyond.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LagWindow {
    /// `0.5 (1 + cos(pi tau / gamma))`.
    Hann,
    /// `1 - |tau| / gamma`.
    Bartlett,
    /// Parzen: `1 - 6 r^2 + 6 |r|^3` for `|r| <= 1/2`, `2 (1 - |r|)^3` beyond, `r = tau / gamma`.
    Parzen,
}

impl LagWindow {
    pub fn from_name(s: &str) -> Result<LagWindow> {
        match s {
            "hann" => Ok(LagWindow::Hann),
            "bartlett" => Ok(LagWindow::Bartlett),
            "parzen" => Ok(LagWindow::Parzen),
            _ => Err(Error::invalid("window", s, "one of 'hann', 'bartlett', 'parzen'")),
        }
    }

    /// W(tau) for tau = 0..gamma-1.
    pub fn values(&self, gamma: usize) -> Vec<f64> {
        let g = gamma as f64;
        (0..gamma)
            .map(|t| {
                let r = t as f64 / g;
                match self {
                    LagWindow::Hann => 0.5 * (1.0 + (std::f64::consts::PI * r).cos()),
                    LagWindow::Bartlett => 1.0 - r,
                    LagWindow::Parzen => {
                        if r <= 0.5 {
                            1.0 - 6.0 * r * r + 6.0 * r * r * r
                        } else {
                            2.0 * (1.0 - r).powi(3)
                        }
                    }
                }
            })
            .collect()
    }
}

/// Result of [`spa`], per input: estimate and its standard deviation `sqrt(E|G - G0|^2)`.
#[derive(Debug, Clone)]
pub struct SpaOut {
    pub g: Vec<Vec<Complex64>>,
    pub sd: Vec<Vec<f64>>,
    /// Noise spectrum `Phi_v(w)` (units of y^2 per rad/sample; white noise of variance s2 reads s2).
    pub phi_v: Vec<f64>,
    /// Multiple coherence `G Phi_uu G^H / Phi_y` in [0, 1].
    pub coherence: Vec<f64>,
    pub gamma: usize,
    /// `C_W = sum_{|tau| < gamma} W(tau)^2`.
    pub c_w: f64,
}

/// Mean-removed copy of a channel scaled by 2^-e (exact), and e.
fn centred(x: &[f64]) -> (Vec<f64>, i32) {
    let e = scale_exponent(max_abs(x));
    let g = pow2(-e);
    let v: Vec<f64> = x.iter().map(|v| v * g).collect();
    let m = v.iter().sum::<f64>() / v.len() as f64;
    (v.iter().map(|x| x - m).collect(), e)
}

/// `(1/N) sum_t x(t + tau) z(t)` for tau = 0..gamma-1.
fn xcov(x: &[f64], z: &[f64], gamma: usize) -> Vec<f64> {
    let n = x.len();
    (0..gamma).map(|tau| x[tau..].iter().zip(&z[..n - tau]).map(|(a, b)| a * b).sum::<f64>() / n as f64).collect()
}

/// Hermitian positive-definite solve by complex Cholesky (small n). Returns `None` when a pivot
/// falls below `tol` (the input spectrum matrix is singular there).
fn chol_solve(m: &[Vec<Complex64>], rhs: &[Complex64], tol: f64) -> Option<(Vec<Complex64>, Vec<f64>)> {
    let n = rhs.len();
    let mut l = vec![vec![Complex64::new(0.0, 0.0); n]; n];
    for j in 0..n {
        let mut d = m[j][j].re;
        for k in 0..j {
            d -= l[j][k].norm_sqr();
        }
        if !(d > tol) {
            return None;
        }
        let dj = d.sqrt();
        l[j][j] = Complex64::new(dj, 0.0);
        for i in j + 1..n {
            let mut s = m[i][j];
            for k in 0..j {
                s -= l[i][k] * l[j][k].conj();
            }
            l[i][j] = s / dj;
        }
    }
    let fwd = |b: &[Complex64]| -> Vec<Complex64> {
        let mut y = vec![Complex64::new(0.0, 0.0); n];
        for i in 0..n {
            let mut s = b[i];
            for k in 0..i {
                s -= l[i][k] * y[k];
            }
            y[i] = s / l[i][i];
        }
        y
    };
    let back = |y: &[Complex64]| -> Vec<Complex64> {
        let mut x = vec![Complex64::new(0.0, 0.0); n];
        for i in (0..n).rev() {
            let mut s = y[i];
            for k in i + 1..n {
                s -= l[k][i].conj() * x[k];
            }
            x[i] = s / l[i][i];
        }
        x
    };
    let x = back(&fwd(rhs));
    // diagonal of M^-1: column i of the inverse, entry i
    let inv_diag = (0..n)
        .map(|i| {
            let mut e = vec![Complex64::new(0.0, 0.0); n];
            e[i] = Complex64::new(1.0, 0.0);
            back(&fwd(&e))[i].re
        })
        .collect();
    Some((x, inv_diag))
}

/// Largest lag-window width.
pub const MAX_GAMMA: usize = 100_000;

/// Blackman-Tukey estimate on the grid `w` (rad/sample), see the module documentation. `u` holds
/// one channel per input; `gamma` (>= 2, < N) is the lag-window width.
pub fn spa(y: &[f64], u: &[&[f64]], w: &[f64], gamma: usize, window: LagWindow) -> Result<SpaOut> {
    let n = y.len();
    let nu = u.len();
    if nu == 0 {
        return Err(Error::shape("u", "at least one input channel", 0));
    }
    check_grid(w)?;
    check_finite("y", y)?;
    for (i, c) in u.iter().enumerate() {
        if c.len() != n {
            return Err(Error::shape(&format!("u[{i}] length"), n, c.len()));
        }
        check_finite(&format!("u[{i}]"), c)?;
    }
    if gamma < 2 {
        return Err(Error::invalid("gamma", gamma, "the lag window needs a width of at least 2"));
    }
    if gamma > MAX_GAMMA {
        return Err(Error::ResourceLimit { what: "lag window width".into(), requested: gamma, limit: MAX_GAMMA });
    }
    if n < 2 * gamma {
        return Err(Error::TooShort {
            needed: 2 * gamma,
            got: n,
            reason: format!("spa with a lag window of width {gamma} needs N >= 2 gamma"),
        });
    }
    let work = w.len().saturating_mul(gamma).saturating_mul((nu + 1) * (nu + 1));
    if work > MAX_WORK {
        return Err(Error::ResourceLimit {
            what: "spectral evaluation work (frequencies x gamma x channels^2)".into(),
            requested: work,
            limit: MAX_WORK,
        });
    }
    // channel 0 = y, 1.. = inputs, each mean-removed and scaled by 2^-e_c
    let mut ch = vec![centred(y)];
    ch.extend(u.iter().map(|c| centred(c)));
    let nc = nu + 1;
    let win = window.values(gamma);
    let c_w = win[0] * win[0] + 2.0 * win[1..].iter().map(|v| v * v).sum::<f64>();
    // R_jk(tau) = (1/N) sum x_j(t + tau) x_k(t), for tau >= 0; R_jk(-tau) = R_kj(tau)
    let pairs: Vec<(usize, usize)> = (0..nc).flat_map(|j| (0..nc).map(move |k| (j, k))).collect();
    let r: Vec<Vec<f64>> = pairs.par_iter().map(|&(j, k)| xcov(&ch[j].0, &ch[k].0, gamma)).collect();
    let rr = |j: usize, k: usize| &r[j * nc + k];
    // Phi_jk(w) = sum_tau W R_jk(tau) e^{-i w tau}
    let phi = |j: usize, k: usize, x: f64| -> Complex64 {
        let (rjk, rkj) = (rr(j, k), rr(k, j));
        let mut s = Complex64::new(win[0] * rjk[0], 0.0);
        for tau in 1..gamma {
            let e = Complex64::from_polar(1.0, -x * tau as f64);
            s += win[tau] * (rjk[tau] * e + rkj[tau] * e.conj());
        }
        s
    };
    let peak_u: Vec<f64> = (1..nc).map(|k| rr(k, k)[0]).collect();
    let per_w: Vec<(Vec<Complex64>, Vec<f64>, f64, f64)> = w
        .par_iter()
        .map(|&x| {
            let m: Vec<Vec<Complex64>> = (1..nc).map(|j| (1..nc).map(|k| phi(j, k, x)).collect()).collect();
            // Phi_yu row: G Phi_uu = Phi_yu  <=>  Phi_uu^T G^T = Phi_yu^T; Phi_uu^T = conj(Phi_uu)
            let mt: Vec<Vec<Complex64>> = (0..nu).map(|j| (0..nu).map(|k| m[k][j]).collect()).collect();
            let rhs: Vec<Complex64> = (1..nc).map(|k| phi(0, k, x)).collect();
            let phi_y = phi(0, 0, x).re;
            let tol = NO_POWER * peak_u.iter().cloned().fold(0.0, f64::max) * c_w.max(1.0);
            match chol_solve(&mt, &rhs, tol) {
                None => (vec![Complex64::new(f64::NAN, f64::NAN); nu], vec![f64::NAN; nu], f64::NAN, f64::NAN),
                Some((g, inv_diag)) => {
                    // G Phi_uu G^H = G . conj(rhs)  (real, since Phi_uu is Hermitian)
                    let explained: f64 = g.iter().zip(&rhs).map(|(gi, ri)| (gi * ri.conj()).re).sum();
                    let phi_v = (phi_y - explained).max(0.0);
                    let coh = if phi_y > 0.0 { (explained / phi_y).clamp(0.0, 1.0) } else { 0.0 };
                    // inv_diag belongs to Phi_uu^T = conj(Phi_uu): its diagonal is the same
                    let var: Vec<f64> = inv_diag.iter().map(|d| (c_w / n as f64) * phi_v * d.max(0.0)).collect();
                    (g, var, phi_v, coh)
                }
            }
        })
        .collect();
    let ey = ch[0].1;
    let mut out = SpaOut {
        g: vec![Vec::with_capacity(w.len()); nu],
        sd: vec![Vec::with_capacity(w.len()); nu],
        phi_v: vec![],
        coherence: vec![],
        gamma,
        c_w,
    };
    for (g, var, pv, coh) in per_w {
        for i in 0..nu {
            // unscale: G_i = G'_i 2^(e_y - e_ui); Var scales by the square
            let s = pow2(ey) * pow2(-ch[i + 1].1);
            out.g[i].push(g[i] * s);
            out.sd[i].push(var[i].sqrt() * s);
        }
        out.phi_v.push(pv * pow2(ey) * pow2(ey));
        out.coherence.push(coh);
    }
    let finite = |v: f64| v.is_finite() || v.is_nan();
    if !out.g.iter().flatten().all(|c| finite(c.re) && finite(c.im)) || !out.sd.iter().flatten().chain(&out.phi_v).all(|v| finite(*v)) {
        return Err(Error::invalid("y", format!("max |y| = {:e}", max_abs(y)), "the estimate exceeds the float64 range; rescale the data"));
    }
    Ok(out)
}

/// Result of [`etfe`]: estimate on the DFT bins `w_k = 2 pi k / N`, k = 1..N/2.
#[derive(Debug, Clone)]
pub struct EtfeOut {
    pub w: Vec<f64>,
    pub g: Vec<Complex64>,
    /// `sqrt(E|G - G0|^2)` from the weighted residual (NaN without degrees of freedom).
    pub sd: Vec<f64>,
    /// Noise spectrum estimate (units of y^2 per rad/sample).
    pub phi_v: Vec<f64>,
}

/// Smoothed ETFE of a single-input record. `smoothing = M >= 1` fits G over bins `k-M..k+M`
/// with weights `W_j = 0.5 (1 + cos(pi j / (M + 1)))`, truncated at the ends of the band:
/// `G = sum W Y conj(U) / sum W |U|^2`; with `S = sum W |Y - G U|^2` and
/// `nu = sum W - sum W^2 |U|^2 / sum W |U|^2` the noise level is `N Phi_v = S / nu` and
/// `E|G - G0|^2 = (S / nu) sum W^2 |U|^2 / (sum W |U|^2)^2`.
pub fn etfe(y: &[f64], u: &[f64], smoothing: usize) -> Result<EtfeOut> {
    let n = y.len();
    if u.len() != n {
        return Err(Error::shape("u length", n, u.len()));
    }
    check_finite("y", y)?;
    check_finite("u", u)?;
    if n < 4 {
        return Err(Error::TooShort { needed: 4, got: n, reason: "etfe needs at least 4 samples".into() });
    }
    if n > MAX_FFT_LEN {
        return Err(Error::ResourceLimit { what: "record length (FFT)".into(), requested: n, limit: MAX_FFT_LEN });
    }
    let nbins = n / 2;
    if smoothing == 0 || smoothing >= nbins {
        return Err(Error::invalid("smoothing", smoothing, &format!("the half width must be in 1..{} (N/2 - 1)", nbins.saturating_sub(1))));
    }
    let fft = plan(n)?;
    let dft = |x: &[f64]| -> Result<(Vec<Complex64>, i32)> {
        let (v, e) = centred(x);
        let mut ws = Workspace::new(fft.clone());
        ws.input.copy_from_slice(&v);
        ws.forward()?;
        Ok((ws.output[1..=nbins].to_vec(), e))
    };
    let (yk, ey) = dft(y)?;
    let (uk, eu) = dft(u)?;
    let m = smoothing;
    let wts: Vec<f64> = (0..=m).map(|j| 0.5 * (1.0 + (std::f64::consts::PI * j as f64 / (m + 1) as f64).cos())).collect();
    let peak = uk.iter().map(|c| c.norm_sqr()).fold(0.0, f64::max);
    let rows: Vec<(Complex64, f64, f64)> = (0..nbins)
        .into_par_iter()
        .map(|k| {
            let lo = k.saturating_sub(m);
            let hi = (k + m).min(nbins - 1);
            let (mut num, mut den, mut sw, mut sw2u) = (Complex64::new(0.0, 0.0), 0.0, 0.0, 0.0);
            for j in lo..=hi {
                let wj = wts[j.abs_diff(k)];
                num += wj * yk[j] * uk[j].conj();
                let u2 = uk[j].norm_sqr();
                den += wj * u2;
                sw += wj;
                sw2u += wj * wj * u2;
            }
            if !(den > NO_POWER * peak) {
                return (Complex64::new(f64::NAN, f64::NAN), f64::NAN, f64::NAN);
            }
            let g = num / den;
            let s: f64 = (lo..=hi).map(|j| wts[j.abs_diff(k)] * (yk[j] - g * uk[j]).norm_sqr()).sum();
            let dof = sw - sw2u / den;
            if !(dof > 1e-9 * sw) {
                return (g, f64::NAN, f64::NAN);
            }
            let noise = s / dof;
            (g, (noise * sw2u / (den * den)).sqrt(), noise / n as f64)
        })
        .collect();
    let sg = pow2(ey) * pow2(-eu);
    let out = EtfeOut {
        w: (1..=nbins).map(|k| 2.0 * std::f64::consts::PI * k as f64 / n as f64).collect(),
        g: rows.iter().map(|r| r.0 * sg).collect(),
        sd: rows.iter().map(|r| r.1 * sg).collect(),
        phi_v: rows.iter().map(|r| r.2 * pow2(ey) * pow2(ey)).collect(),
    };
    let bad = |v: f64| v.is_infinite();
    if out.g.iter().any(|c| bad(c.re) || bad(c.im)) || out.sd.iter().chain(&out.phi_v).any(|v| bad(*v)) {
        return Err(Error::invalid("y", format!("max |y| = {:e}", max_abs(y)), "the estimate exceeds the float64 range; rescale the data"));
    }
    Ok(out)
}

/// Result of [`reference_frf`], on the one-sided Welch frequencies (Hz).
#[derive(Debug, Clone)]
pub struct RefFrf {
    pub freqs: Vec<f64>,
    pub g: Vec<Complex64>,
    /// `sqrt(E|G - G0|^2) = sqrt(P_rr P_vv / (n_eff |P_ru|^2))`.
    pub sd: Vec<f64>,
    /// `|P_ry|^2 / (P_rr P_yy)` and `|P_ru|^2 / (P_rr P_uu)`.
    pub coh_ry: Vec<f64>,
    pub coh_ru: Vec<f64>,
    pub n_segments: usize,
    /// Equivalent number of independent averages of the overlapping segments.
    pub n_eff: f64,
    pub nperseg: usize,
}

/// Welch cross-spectral estimate `G = P_ry / P_ru` (see the module documentation). Segments,
/// window and detrending as [`crate::vibration::welch`] (`opts`); at least two segments.
/// `P_vv = P_yy - 2 Re(conj(G) P_uy) + |G|^2 P_uu` is the spectrum of `y - G u`, corrected by
/// `n_eff / (n_eff - 1)` for the fitted G; `n_eff = K / (1 + 2 sum_j (1 - j/K) rho_j^2)` with
/// `rho_j` the overlap correlation of windows `j` hops apart.
pub fn reference_frf(r: &[f64], u: &[f64], y: &[f64], fs: f64, opts: &SegmentOptions) -> Result<RefFrf> {
    let n = y.len();
    for (name, c) in [("r", r), ("u", u)] {
        if c.len() != n {
            return Err(Error::shape(&format!("{name} length"), n, c.len()));
        }
    }
    check_finite("r", r)?;
    check_finite("u", u)?;
    check_finite("y", y)?;
    check_positive("fs", fs)?;
    let p = resolve(opts, n, fs, 2)?;
    if p.n_segments < 2 {
        return Err(Error::TooShort {
            needed: p.nperseg + p.hop,
            got: n,
            reason: "the cross-spectral estimate needs at least two segments".into(),
        });
    }
    let nf = p.n_freqs();
    let fft = plan(p.nfft)?;
    let chans = [r, u, y];
    let ex: Vec<i32> = chans.iter().map(|c| scale_exponent(max_abs(c))).collect();
    // per segment: X_r, X_u, X_y; sums of the six products (r r, u u, y y, r u, r y, u y)
    let sums = (0..p.n_segments)
        .into_par_iter()
        .map_init(
            || Workspace::new(fft.clone()),
            |ws, k| -> Result<Vec<[Complex64; 6]>> {
                let mut xs: Vec<Vec<Complex64>> = Vec::with_capacity(3);
                for (c, x) in chans.iter().enumerate() {
                    let start = k * p.hop;
                    let g = pow2(-ex[c]);
                    let (head, tail) = ws.input.split_at_mut(p.nperseg);
                    head.iter_mut().zip(&x[start..start + p.nperseg]).for_each(|(h, v)| *h = v * g);
                    detrend_in_place(head, p.detrend);
                    head.iter_mut().zip(&p.win).for_each(|(v, wv)| *v *= wv);
                    tail.iter_mut().for_each(|v| *v = 0.0);
                    ws.forward()?;
                    xs.push(ws.output.clone());
                }
                Ok((0..nf)
                    .map(|f| {
                        let (xr, xu, xy) = (xs[0][f], xs[1][f], xs[2][f]);
                        [
                            Complex64::new(xr.norm_sqr(), 0.0),
                            Complex64::new(xu.norm_sqr(), 0.0),
                            Complex64::new(xy.norm_sqr(), 0.0),
                            xr.conj() * xu,
                            xr.conj() * xy,
                            xu.conj() * xy,
                        ]
                    })
                    .collect())
            },
        )
        .try_reduce(
            || vec![[Complex64::new(0.0, 0.0); 6]; nf],
            |mut a, b| {
                a.iter_mut().zip(&b).for_each(|(x, y)| x.iter_mut().zip(y).for_each(|(p, q)| *p += q));
                Ok(a)
            },
        )?;
    // equivalent number of averages of overlapping windowed segments
    let s2: f64 = p.win.iter().map(|v| v * v).sum();
    let kf = p.n_segments as f64;
    let mut acc = 0.0;
    for j in 1..p.n_segments {
        let shift = j * p.hop;
        if shift >= p.nperseg {
            break;
        }
        let rho: f64 = (0..p.nperseg - shift).map(|t| p.win[t] * p.win[t + shift]).sum::<f64>() / s2;
        acc += (1.0 - j as f64 / kf) * rho * rho;
    }
    let n_eff = kf / (1.0 + 2.0 * acc);
    let corr = n_eff / (n_eff - 1.0).max(f64::MIN_POSITIVE);
    let peak_ru = sums.iter().map(|s| s[3].norm()).fold(0.0, f64::max);
    let sg = pow2(ex[2]) * pow2(-ex[1]);
    let mut out = RefFrf {
        freqs: crate::vibration::fft::rfft_freqs(p.nfft, fs),
        g: vec![],
        sd: vec![],
        coh_ry: vec![],
        coh_ru: vec![],
        n_segments: p.n_segments,
        n_eff,
        nperseg: p.nperseg,
    };
    for s in &sums {
        let (prr, puu, pyy) = (s[0].re, s[1].re, s[2].re);
        let (pru, pry, puy) = (s[3], s[4], s[5]);
        let coh = |a: Complex64, b: f64, c: f64| if b > 0.0 && c > 0.0 { (a.norm_sqr() / (b * c)).clamp(0.0, 1.0) } else { 0.0 };
        out.coh_ry.push(coh(pry, prr, pyy));
        out.coh_ru.push(coh(pru, prr, puu));
        if !(pru.norm() > NO_POWER * peak_ru) {
            out.g.push(Complex64::new(f64::NAN, f64::NAN));
            out.sd.push(f64::NAN);
            continue;
        }
        let g = pry / pru;
        let pvv = (pyy - 2.0 * (g.conj() * puy).re + g.norm_sqr() * puu).max(0.0) * corr;
        let var = prr * pvv / (n_eff * pru.norm_sqr());
        out.g.push(g * sg);
        out.sd.push(var.sqrt() * sg);
    }
    if out.g.iter().any(|c| c.re.is_infinite() || c.im.is_infinite()) || out.sd.iter().any(|v| v.is_infinite()) {
        return Err(Error::invalid("y", format!("max |y| = {:e}", max_abs(y)), "the estimate exceeds the float64 range; rescale the data"));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn first_order() -> (Vec<f64>, Vec<f64>) {
        // y(t) = 0.8 y(t-1) + 0.5 u(t-1): A = 1 - 0.8 q^-1, B = 0.5 q^-1
        (vec![1.0, -0.8], vec![0.0, 0.5])
    }

    fn parts<'a>(a: &'a [f64], b: &'a [f64], f: &'a [f64], nf: usize) -> PolyParts<'a> {
        PolyParts { a, b: vec![b], nb: vec![1], nk: vec![1], f: vec![f], b_offset: vec![1], f_offset: vec![2], n_params: 2 + nf }
    }

    #[test]
    fn response_matches_closed_form() {
        let (a, b) = first_order();
        let one = [1.0];
        let p = parts(&a, &b, &one, 0);
        let w = [0.0, 0.3, std::f64::consts::PI];
        let r = poly_response(&p, &w, None).unwrap();
        for (k, &wk) in w.iter().enumerate() {
            let x = Complex64::from_polar(1.0, -wk);
            let g = 0.5 * x / (1.0 - 0.8 * x);
            assert!((r.g[0][k] - g).norm() < 1e-14);
        }
        assert!((r.g[0][0].re - 2.5).abs() < 1e-13);
    }

    #[test]
    fn jacobian_matches_central_differences() {
        let a = [1.0, -0.7, 0.1];
        let b = [0.0, 0.4, 0.2];
        let f = [1.0, -0.3];
        let p = PolyParts { a: &a, b: vec![&b], nb: vec![2], nk: vec![1], f: vec![&f], b_offset: vec![2], f_offset: vec![4], n_params: 5 };
        let theta = [-0.7, 0.1, 0.4, 0.2, -0.3];
        let eval = |th: &[f64]| {
            let a2 = [1.0, th[0], th[1]];
            let b2 = [0.0, th[2], th[3]];
            let f2 = [1.0, th[4]];
            let q = PolyParts {
                a: &a2,
                b: vec![&b2],
                nb: vec![2],
                nk: vec![1],
                f: vec![&f2],
                b_offset: vec![2],
                f_offset: vec![4],
                n_params: 5,
            };
            response_at(&q, 0, 0.9, None).unwrap()
        };
        let mut jac = vec![Complex64::new(0.0, 0.0); 5];
        response_at(&p, 0, 0.9, Some(&mut jac)).unwrap();
        for k in 0..5 {
            let h = 1e-6;
            let (mut tp, mut tm) = (theta, theta);
            tp[k] += h;
            tm[k] -= h;
            let fd = (eval(&tp) - eval(&tm)) / (2.0 * h);
            assert!((fd - jac[k]).norm() < 1e-8, "parameter {k}: {fd} vs {}", jac[k]);
        }
    }

    #[test]
    fn pole_on_the_unit_circle_is_refused() {
        let a = [1.0, -1.0];
        let b = [0.0, 1.0];
        let one = [1.0];
        let p = parts(&a, &b, &one, 0);
        assert!(matches!(poly_response(&p, &[0.0], None), Err(Error::InvalidParameter { .. })));
        assert!(poly_response(&p, &[0.5], None).is_ok());
    }

    #[test]
    fn grid_outside_nyquist_is_refused() {
        let (a, b) = first_order();
        let one = [1.0];
        let p = parts(&a, &b, &one, 0);
        assert!(poly_response(&p, &[4.0], None).is_err());
        assert!(poly_response(&p, &[], None).is_err());
    }

    #[test]
    fn monte_carlo_is_seeded_and_near_first_order() {
        let (a, b) = first_order();
        let one = [1.0];
        let p = parts(&a, &b, &one, 0);
        let cov = [1e-6, 0.0, 0.0, 1e-6];
        let w = [0.2, 1.0];
        let lin = poly_response(&p, &w, Some(&cov)).unwrap();
        let mc = poly_response_mc(&p, &[-0.8, 0.5], &w, &cov, 4000, 5).unwrap();
        let mc2 = poly_response_mc(&p, &[-0.8, 0.5], &w, &cov, 4000, 5).unwrap();
        assert_eq!(mc.sd_mag, mc2.sd_mag);
        assert_eq!(mc.seed, 5);
        for k in 0..2 {
            let rel = (mc.sd_mag[0][k] / lin.sd_mag[0][k] - 1.0).abs();
            assert!(rel < 0.08, "mag sd {} vs {}", mc.sd_mag[0][k], lin.sd_mag[0][k]);
            let rel = (mc.sd_phase[0][k] / lin.sd_phase[0][k] - 1.0).abs();
            assert!(rel < 0.08, "phase sd {} vs {}", mc.sd_phase[0][k], lin.sd_phase[0][k]);
        }
    }

    fn noise(n: usize, seed: u64) -> Vec<f64> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        (0..n).map(|_| StandardNormal.sample(&mut rng)).collect()
    }

    fn filter_first_order(u: &[f64], v: &[f64]) -> Vec<f64> {
        let mut y = vec![0.0; u.len()];
        for t in 1..u.len() {
            y[t] = 0.8 * y[t - 1] + 0.5 * u[t - 1];
        }
        y.iter().zip(v).map(|(a, b)| a + b).collect()
    }

    #[test]
    fn spa_and_etfe_find_a_first_order_response() {
        let n = 20_000;
        let u = noise(n, 1);
        let v: Vec<f64> = noise(n, 2).iter().map(|x| 0.1 * x).collect();
        let y = filter_first_order(&u, &v);
        let w: Vec<f64> = (1..20).map(|k| k as f64 * 0.15).collect();
        // gamma wide enough that the lag window's bias is small next to the pole (0.22 rad/sample)
        let s = spa(&y, &[&u], &w, 200, LagWindow::Hann).unwrap();
        for (k, &wk) in w.iter().enumerate() {
            let x = Complex64::from_polar(1.0, -wk);
            let g0 = 0.5 * x / (1.0 - 0.8 * x);
            assert!((s.g[0][k] - g0).norm() < 0.05 * g0.norm() + 4.0 * s.sd[0][k], "w {wk}");
            if wk > 0.4 {
                assert!((s.phi_v[k] - 0.01).abs() < 0.004, "noise spectrum {} at {wk}", s.phi_v[k]);
            }
        }
        let e = etfe(&y, &u, 20).unwrap();
        let k = e.w.iter().position(|&x| x > 1.0).unwrap();
        let x = Complex64::from_polar(1.0, -e.w[k]);
        let g0 = 0.5 * x / (1.0 - 0.8 * x);
        assert!((e.g[k] - g0).norm() < 4.0 * e.sd[k]);
        assert!((e.phi_v[k] - 0.01).abs() < 0.004);
    }

    #[test]
    fn h1_agrees_with_the_true_response() {
        let n = 40_000;
        let u = noise(n, 3);
        let v: Vec<f64> = noise(n, 4).iter().map(|x| 0.2 * x).collect();
        let y = filter_first_order(&u, &v);
        let opts = SegmentOptions { nperseg: Some(256), ..Default::default() };
        let r = reference_frf(&u, &u, &y, 1.0, &opts).unwrap();
        assert!(r.n_eff > 0.9 * r.n_segments as f64 && r.n_eff < 2.0 * r.n_segments as f64);
        for k in [5, 20, 60, 120] {
            let wk = 2.0 * std::f64::consts::PI * r.freqs[k];
            let x = Complex64::from_polar(1.0, -wk);
            let g0 = 0.5 * x / (1.0 - 0.8 * x);
            assert!((r.g[k] - g0).norm() < 4.0 * r.sd[k] + 0.02 * g0.norm(), "bin {k}");
            assert!(r.coh_ry[k] > 0.5);
        }
    }

    #[test]
    fn unexcited_input_gives_nan_not_inf() {
        let n = 512;
        let u = vec![1.0; n];
        let y: Vec<f64> = (0..n).map(|t| (t as f64 * 0.1).sin()).collect();
        let s = spa(&y, &[&u], &[0.5, 1.0], 10, LagWindow::Hann).unwrap();
        assert!(s.g[0].iter().all(|c| c.re.is_nan()));
        let e = etfe(&y, &u, 3).unwrap();
        assert!(e.g.iter().all(|c| c.re.is_nan()));
    }
}
