use super::*;

#[test]
fn origin_fit_matches_closed_form() {
    let x = [1.0, 2.0, 3.0, 4.0];
    let y = [2.1, 3.9, 6.2, 7.8];
    let f = through_origin(&x, &y).unwrap();
    let k = (2.1 + 7.8 + 18.6 + 31.2) / 30.0;
    assert!((f.coef - k).abs() < 1e-14);
    let rss: f64 = x.iter().zip(&y).map(|(a, b)| (b - k * a).powi(2)).sum();
    assert!((f.std - (rss / 3.0 / 30.0).sqrt()).abs() < 1e-14);
    assert!(matches!(through_origin(&[0.0, 0.0], &[1.0, 2.0]), Err(Error::NotExcited { .. })));
    assert!(matches!(through_origin(&[1.0, f64::NAN], &[1.0, 2.0]), Err(Error::NonFinite { .. })));
}

#[test]
fn affine_fit_and_zero_crossing() {
    let x: Vec<f64> = (0..20).map(|k| 1100.0 + 40.0 * k as f64).collect();
    let y: Vec<f64> = x.iter().map(|v| 1.1 * (v - 1050.0)).collect();
    let f = affine(&x, &y).unwrap();
    assert!((f.slope - 1.1).abs() < 1e-12 && (f.x_zero - 1050.0).abs() < 1e-9);
}

#[test]
fn step_fit_recovers_tau_and_delay() {
    let ts = 0.001;
    let t: Vec<f64> = (0..2000).map(|k| k as f64 * ts).collect();
    let y: Vec<f64> = t.iter().map(|&tk| if tk < 0.5 { 300.0 } else { 700.0 - 400.0 * (-(tk - 0.5) / 0.065).exp() }).collect();
    let f = step_time_constant(&t, &y, Some(0.5), 0.2).unwrap();
    assert!((f.tau - 0.065).abs() < 1e-6, "{}", f.tau);
    assert!(f.delay.abs() < 1e-4);
}

#[test]
fn period_of_a_noisy_damped_sine() {
    use rand::SeedableRng;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(4);
    let fs = 100.0;
    let (tn, zeta) = (1.2, 0.01);
    let wn = std::f64::consts::TAU / tn;
    let wd = wn * (1.0f64 - zeta * zeta).sqrt();
    let x: Vec<f64> = (0..4000)
        .map(|k| {
            let t = k as f64 / fs;
            0.1 * (-zeta * wn * t).exp() * (wd * t).cos() + 0.002 * crate::quadsim::sensors::randn(&mut rng) + 0.01
        })
        .collect();
    let p = estimate_period(&x, fs).unwrap();
    let td = std::f64::consts::TAU / wd;
    assert!((p.period - td).abs() < 4.0 * p.period_std + 1e-5, "{} vs {td} +- {}", p.period, p.period_std);
    assert!((p.period_undamped - tn).abs() < 1e-3);
    assert!((p.damping_ratio - zeta).abs() < 2e-3, "{}", p.damping_ratio);
}

#[test]
fn bifilar_and_g_formulas() {
    let (m, b, l, g) = (1.05, 0.15, 0.6, 9.81);
    let i: f64 = 0.0124;
    let t = std::f64::consts::TAU * (i * l / (m * g * b * b)).sqrt();
    let r = bifilar_inertia(m, b, l, &[t, t], g, &RigSigmas { b: 0.001, ..Default::default() }).unwrap();
    assert!((r.inertia - i).abs() < 1e-15);
    assert!((r.std / r.inertia - 2.0 * 0.001 / b).abs() < 1e-12);
    let gc = pendulum_g(0.6, &[std::f64::consts::TAU * (0.6f64 / 9.81).sqrt()], &RigSigmas::default()).unwrap();
    assert!((gc.g - 9.81).abs() < 1e-12);
    assert!(matches!(bifilar_inertia(m, b, l, &[0.0], g, &RigSigmas::default()), Err(Error::InvalidParameter { .. })));
    assert!(matches!(bifilar_inertia(-1.0, b, l, &[1.0], g, &RigSigmas::default()), Err(Error::InvalidParameter { .. })));
    assert!(matches!(pendulum_g(0.6, &[-1.0], &RigSigmas::default()), Err(Error::InvalidParameter { .. })));
}

#[test]
fn hover_model_layout() {
    let (a, b, _) = hover_state_space(1.05, [0.0124, 0.0128, 0.0281], 9.81, 0.0, [0.0; 3]).unwrap();
    assert_eq!(a[1], 1.0);
    assert_eq!(b[4 + 1], 1.0 / 0.0124);
    assert_eq!(a[7 * 12 + 2], 9.81);
    assert!(matches!(hover_state_space(1.05, [0.0, 0.1, 0.1], 9.81, 0.0, [0.0; 3]), Err(Error::InvalidParameter { .. })));
}
