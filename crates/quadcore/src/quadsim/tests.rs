use super::experiments::{rate_tf, zoh2};
use super::run::{simulate, Drive, SimConfig};
use super::sensors::{SensorSuite, Triad};
use super::*;
use crate::error::Error;

fn run_const(p: &QuadParams, mount: Mount, x0: State, w_cmd: [f64; 4], dt: f64, t_end: f64) -> State {
    let u = StepInput { w_cmd, ..Default::default() };
    let mut x = x0.pack();
    let n = (t_end / dt).round() as usize;
    for _ in 0..n {
        x = rk4_step(p, &mount, &x, &u, dt);
    }
    State::unpack(&x)
}

#[test]
fn hover_thrust_equals_weight_and_is_an_equilibrium() {
    let p = QuadParams::thesis();
    let w0 = p.hover_speed();
    let u = p.mixer(&[w0; 4]);
    assert!((u[0] - p.mass * p.g).abs() < 1e-12 * p.mass * p.g);
    assert!(u[1].abs() < 1e-15 && u[2].abs() < 1e-15 && u[3].abs() < 1e-15);
    let s = run_const(&p, Mount::Free, State { w: [w0; 4], ..State::default() }, [w0; 4], 0.001, 5.0);
    for k in 0..3 {
        assert!(s.vel[k].abs() < 1e-9 && s.pos[k].abs() < 1e-9, "{:?}", s);
        assert!(s.omega[k].abs() < 1e-12);
    }
    // Hover PWM maps back to the hover speed.
    assert!((p.speed_command(p.hover_pwm()) - w0).abs() < 1e-9);
}

#[test]
fn free_rotation_conserves_momentum_and_energy() {
    let mut p = QuadParams::thesis();
    p.drag = [0.0; 3];
    let x0 = State { omega: [2.0, -1.0, 3.0], ..State::default() };
    let h0 = x0.angular_momentum_world(&p);
    let e0 = x0.rot_energy(&p);
    let s = run_const(&p, Mount::Free, x0, [0.0; 4], 0.001, 10.0);
    let h1 = s.angular_momentum_world(&p);
    let hn = h0.iter().map(|v| v * v).sum::<f64>().sqrt();
    for k in 0..3 {
        assert!((h1[k] - h0[k]).abs() < 1e-8 * hn, "{h0:?} {h1:?}");
    }
    assert!((s.rot_energy(&p) - e0).abs() < 1e-8 * e0);
    // Falls freely: z = -g t^2 / 2.
    assert!((s.pos[2] + 0.5 * p.g * 100.0).abs() < 1e-6);
}

#[test]
fn spinning_rotors_conserve_total_momentum_without_aero_torque() {
    // ktau = 0 and w1 = w2 != w3 = w4: zero net torque from eq 4.9, Omega = 2 (a - b) != 0,
    // so only the gyroscopic coupling acts; body + rotor momentum and body energy are conserved.
    let mut p = QuadParams::thesis();
    p.ktau = 0.0;
    let w = [600.0, 600.0, 400.0, 400.0];
    let u = p.mixer(&w);
    assert!(u[1].abs() < 1e-12 && u[2].abs() < 1e-12 && u[3] == 0.0);
    let x0 = State { omega: [1.5, -0.7, 0.4], w, ..State::default() };
    let h0 = x0.angular_momentum_world(&p);
    let e0 = x0.rot_energy(&p);
    let s = run_const(&p, Mount::Free, x0, w, 0.0005, 5.0);
    let h1 = s.angular_momentum_world(&p);
    let hn = h0.iter().map(|v| v * v).sum::<f64>().sqrt();
    for k in 0..3 {
        assert!((h1[k] - h0[k]).abs() < 1e-8 * hn, "{h0:?} {h1:?}");
    }
    assert!((s.rot_energy(&p) - e0).abs() < 1e-8 * e0);
    // The gyroscopic term really acts: the body rates changed.
    assert!((s.omega[0] - 1.5).abs() > 1e-3);
}

#[test]
fn pure_roll_torque_gives_phi_ddot_u2_over_ix() {
    let p = QuadParams::thesis();
    let u2 = 0.01;
    let w = p.inverse_mixer(&[p.mass * p.g, u2, 0.0, 0.0]).unwrap();
    assert!(QuadParams::omega_bar(&w).abs() < 1e-9);
    let back = p.mixer(&w);
    assert!((back[1] - u2).abs() < 1e-12);
    let t = 0.5;
    let s = run_const(&p, Mount::Free, State { w, ..State::default() }, w, 0.001, t);
    let alpha = u2 / p.inertia[0];
    assert!((s.omega[0] - alpha * t).abs() < 1e-10, "{} vs {}", s.omega[0], alpha * t);
    assert!(s.omega[1].abs() < 1e-12 && s.omega[2].abs() < 1e-12);
    let e = s.euler();
    assert!((e[0] - 0.5 * alpha * t * t).abs() < 1e-10);
    // Same on the single-axis rig without damping.
    let s = run_const(&p, Mount::SingleAxis { axis: 0, damping: 0.0 }, State { w, ..State::default() }, w, 0.001, t);
    assert!((s.omega[0] - alpha * t).abs() < 1e-10);
}

#[test]
fn rk4_is_fourth_order() {
    let p = QuadParams::thesis();
    let x0 = State { omega: [2.0, -1.0, 3.0], w: [300.0, 500.0, 450.0, 350.0], ..State::default() };
    let cmd = [700.0, 400.0, 500.0, 600.0];
    let r = run_const(&p, Mount::Free, x0, cmd, 1e-4, 1.0);
    let e = |dt: f64| {
        let s = run_const(&p, Mount::Free, x0, cmd, dt, 1.0);
        (0..3).map(|k| (s.omega[k] - r.omega[k]).abs()).fold(0.0, f64::max)
    };
    let (e1, e2) = (e(0.004), e(0.002));
    let order = (e1 / e2).log2();
    assert!(order > 3.5 && order < 4.5, "order {order} ({e1:e}, {e2:e})");
}

#[test]
fn rig_step_reaches_the_linearised_steady_state_gain() {
    let p = QuadParams::thesis();
    let c = Mount::rig_damping(&p)[0];
    let dpwm = 5.0;
    let w0 = p.hover_speed();
    let pwm = p.hover_pwm();
    let row: [f64; 4] = std::array::from_fn(|i| pwm + MIX_ROLL[i] * dpwm);
    let mut cfg = SimConfig::thesis(Mount::SingleAxis { axis: 0, damping: c }, 1);
    cfg.sensors = SensorSuite::ideal();
    cfg.init.w = [w0; 4];
    let rec = simulate(&cfg, &Drive::OpenLoop { pwm: vec![row; 1500] }).unwrap();
    let om = rec.get("omega").unwrap().col(0);
    let (_, _, poles, dc) = rate_tf(&p, 0, c);
    let last = om.last().unwrap().to_degrees();
    // Nonlinear (w^2) thrust: the linear gain holds to O(dw / w0) ~ 1 %.
    assert!((last / (dc * dpwm) - 1.0).abs() < 0.01, "{last} vs {}", dc * dpwm);
    assert!((poles[0] + 4.6).abs() < 1e-12 && (poles[1] + 1.0 / p.motor_tau).abs() < 1e-12);
    // ZOH model's steady-state gain equals the continuous one.
    let (num, _, _, _) = rate_tf(&p, 0, c);
    let (a, b) = zoh2(num[0], -poles[0], -poles[1], 0.004);
    let g = (b[1] + b[2]) / (1.0 + a[0] + a[1]);
    assert!((g / dc - 1.0).abs() < 1e-9);
}

#[test]
fn bad_parameters_are_typed_errors() {
    let bad = |f: &dyn Fn(&mut QuadParams)| {
        let mut p = QuadParams::thesis();
        f(&mut p);
        matches!(p.validate(), Err(Error::InvalidParameter { .. }))
    };
    assert!(bad(&|p| p.mass = -1.0));
    assert!(bad(&|p| p.inertia[1] = 0.0));
    assert!(bad(&|p| p.kt = f64::NAN));
    assert!(bad(&|p| p.motor_tau = 0.0));
    assert!(bad(&|p| p.pwm_zero = 2500.0));
    assert!(QuadParams::thesis().validate().is_ok());
    let mut cfg = SimConfig::thesis(Mount::Free, 0);
    cfg.params.mass = -1.0;
    assert!(matches!(simulate(&cfg, &Drive::OpenLoop { pwm: vec![[1500.0; 4]; 3] }), Err(Error::InvalidParameter { .. })));
    let mut cfg = SimConfig::thesis(Mount::Free, 0);
    cfg.dt = 0.0015;
    assert!(matches!(simulate(&cfg, &Drive::OpenLoop { pwm: vec![[1500.0; 4]; 3] }), Err(Error::InvalidParameter { .. })));
}

#[test]
fn accelerometer_model_inverts_eq_3_1() {
    let (b, s, t) = ([0.0009, -0.0052, 0.0136], [1.0064, 0.9969, 0.9937], [-0.0156, 0.0531, 0.0034]);
    let tr = Triad::accel_eq31(b, s, t).unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    use rand::SeedableRng;
    for a in [[0.0, 0.0, 1.0], [0.6, -0.8, 0.0], [0.3, 0.4, -0.866]] {
        let raw = tr.read(&a, &[0.0; 3], &mut rng);
        let back = crate::calib::accel::apply_model(&b, &s, &t, &raw);
        for j in 0..3 {
            assert!((back[j] - a[j]).abs() < 1e-12);
        }
    }
}

#[test]
fn closed_loop_hover_holds_level_and_altitude() {
    use super::experiments::{hover_hold, HoverOptions};
    let ex = hover_hold(&HoverOptions { duration: 5.0, seed: 3, ..Default::default() }).unwrap();
    let pos = ex.data.get("pos").unwrap();
    let eul = ex.data.get("euler").unwrap();
    let n = pos.rows();
    for k in n / 2..n {
        assert!((pos.data[3 * k + 2] - 1.0).abs() < 0.1, "z {}", pos.data[3 * k + 2]);
        // The accelerometer sees a steady tilt only through rotor drag, and the imbalance
        // vibration leaks into the estimate: a few degrees of wander, as flown.
        assert!(eul.data[3 * k].abs().to_degrees() < 3.0 && eul.data[3 * k + 1].abs().to_degrees() < 3.0);
    }
}

/// Every recipe and the driver fed extreme values: a typed error (or a finite result), never a
/// panic (index out of bounds, capacity overflow, arithmetic overflow in debug builds) and never
/// an allocation attempted before its size was checked.
mod extreme_inputs {
    use super::super::experiments::{self as ex, HoverOptions, PrbsOptions};
    use super::super::fsw::{thesis_flown_gains, FswConfig};
    use super::super::run::{simulate, Drive, Named, SimConfig, Throttle, MAX_TICKS};
    use super::super::sensors::Vibration;
    use super::super::{Mount, QuadParams};
    use proptest::prelude::*;

    fn x() -> impl Strategy<Value = f64> {
        prop::sample::select(vec![1e300, -1e300, f64::NAN, f64::INFINITY, f64::NEG_INFINITY, 0.0, -1.0, 1e12, 1e-300])
    }

    fn n() -> impl Strategy<Value = usize> {
        prop::sample::select(vec![0usize, usize::MAX, usize::MAX / 2, 1 << 40, 10_000_001, 1 << 31])
    }

    fn finite(nm: &Named) -> bool {
        nm.tables.values().all(|t| t.data.iter().all(|v| v.is_finite())) && nm.scalars.values().all(|v| v.is_finite())
    }

    fn ok_or_err(r: crate::error::Result<ex::Experiment>) {
        if let Ok(e) = r {
            assert!(finite(&e.data), "non-finite data from {}", e.kind);
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]

        #[test]
        fn prbs(settle in x(), amplitude in x(), clock in n(), periods in n(), nbits in prop::sample::select(vec![0u32, 1, 21, 64, u32::MAX]), mass in x()) {
            ok_or_err(ex::prbs_identification(&PrbsOptions { settle, ..Default::default() }));
            ok_or_err(ex::prbs_identification(&PrbsOptions { amplitude, clock, periods, nbits, ..Default::default() }));
            ok_or_err(ex::prbs_identification(&PrbsOptions { clock, periods, ..Default::default() }));
            let params = QuadParams { mass, ..QuadParams::thesis() };
            ok_or_err(ex::prbs_identification(&PrbsOptions { params, settle, ..Default::default() }));
        }

        #[test]
        fn accel_session(n_orient in n(), hold in x(), transition in x()) {
            ok_or_err(ex::accel_session(24, hold, 1.0, None, 0));
            ok_or_err(ex::accel_session(24, 0.1, transition, None, 0));
            ok_or_err(ex::accel_session(n_orient, 0.1, 0.1, None, 0));
            ok_or_err(ex::accel_session(n_orient, hold, transition, None, 0));
        }

        #[test]
        fn mag_session(duration in x(), fs in x()) {
            ok_or_err(ex::mag_session(duration, 50.0, None, 0));
            ok_or_err(ex::mag_session(1.0, fs, None, 0));
        }

        #[test]
        fn balancing(duration in x(), fs in x(), pwm in x(), amp in x()) {
            ok_or_err(ex::balancing(None, duration, 1000.0, Vibration::BEFORE, Vibration::AFTER, 0));
            ok_or_err(ex::balancing(None, 0.01, fs, Vibration::BEFORE, Vibration::AFTER, 0));
            ok_or_err(ex::balancing(Some(pwm), duration, fs, [amp; 4], Vibration::AFTER, 0));
        }

        #[test]
        fn hover(duration in x(), z_ref in x(), mass in x()) {
            ok_or_err(ex::hover_hold(&HoverOptions { duration, ..Default::default() }));
            ok_or_err(ex::hover_hold(&HoverOptions { duration: 0.02, z_ref, ..Default::default() }));
            let params = QuadParams { mass, ..QuadParams::thesis() };
            ok_or_err(ex::hover_hold(&HoverOptions { duration: 0.02, params, ..Default::default() }));
        }

        #[test]
        fn thrust_stand(level in x(), settle in x(), hold in x(), motor in n(), nlev in prop::sample::select(vec![0usize, 1, 100_001])) {
            ok_or_err(ex::thrust_stand(&[1500.0], settle, 0.01, 0, [0.0; 3], None, 0));
            ok_or_err(ex::thrust_stand(&[1500.0], 0.0, hold, 0, [0.0; 3], None, 0));
            ok_or_err(ex::thrust_stand(&[level], 0.0, 0.01, motor, [level; 3], None, 0));
            ok_or_err(ex::thrust_stand(&vec![1500.0; nlev], 1e6, 1e6, 0, [0.0; 3], None, 0));
        }

        #[test]
        fn motor_step(pwm in x(), t_step in x(), duration in x(), noise in x()) {
            ok_or_err(ex::motor_step(1300.0, 1700.0, 0.01, duration, 0.0, None, 0));
            ok_or_err(ex::motor_step(1300.0, 1700.0, t_step, 0.02, 0.0, None, 0));
            ok_or_err(ex::motor_step(pwm, 1700.0, 0.01, 0.02, noise, None, 0));
        }

        #[test]
        fn pendulums(v in x(), mass in x()) {
            ok_or_err(ex::pendulum(v, 0.1, 0.003, 1.0, 100.0, [0.0; 2], 9.81, 0));
            ok_or_err(ex::pendulum(0.6, 0.1, 0.003, v, 100.0, [0.0; 2], 9.81, 0));
            ok_or_err(ex::pendulum(0.6, 0.1, 0.003, 1.0, v, [0.0; 2], 9.81, 0));
            ok_or_err(ex::pendulum(0.6, 0.1, 0.003, 1.0, 100.0, [0.0; 2], v, 0));
            let params = Some(QuadParams { mass, ..QuadParams::thesis() });
            ok_or_err(ex::bifilar(0, 0.15, 0.6, 0.1, 0.003, 1.0, 100.0, [0.0; 2], params, 0));
            ok_or_err(ex::bifilar(0, v, 0.6, 0.1, 0.003, 1.0, 100.0, [0.0; 2], None, 0));
            ok_or_err(ex::bifilar(0, 0.15, 0.6, 0.1, 0.003, v, v, [0.0; 2], None, 0));
        }

        #[test]
        fn driver(dt in x(), fs in x(), mass in x(), ticks in prop::sample::select(vec![0usize, MAX_TICKS + 1, 1 << 30])) {
            let mut cfg = SimConfig::thesis(Mount::Free, 0);
            cfg.dt = dt;
            let short = Drive::OpenLoop { pwm: vec![[1500.0; 4]; 5] };
            if let Ok(r) = simulate(&cfg, &short) { prop_assert!(finite(&r)); }
            let mut cfg = SimConfig::thesis(Mount::Free, 0);
            cfg.sensors.fs = fs;
            if let Ok(r) = simulate(&cfg, &short) { prop_assert!(finite(&r)); }
            let mut cfg = SimConfig::thesis(Mount::Free, 0);
            cfg.params.mass = mass;
            if let Ok(r) = simulate(&cfg, &short) { prop_assert!(finite(&r)); }
            // A drive longer than the tick limit is refused before the run (the caller's
            // vectors exist already; simulate allocates nothing for them).
            if ticks > MAX_TICKS && ticks < (1 << 24) {
                let cfg = SimConfig::thesis(Mount::Free, 0);
                let fsw = FswConfig::thesis(thesis_flown_gains(), QuadParams::thesis().hover_pwm());
                let d = Drive::Closed { fsw, reference: vec![[0.0; 3]; ticks], excitation: vec![[0.0; 3]; ticks], throttle: Throttle::Constant(1400.0) };
                let refused = matches!(simulate(&cfg, &d), Err(crate::error::Error::ResourceLimit { .. }));
                prop_assert!(refused);
            }
        }
    }

    #[test]
    fn reported_sizes_are_resource_limits() {
        use crate::error::Error;
        let rl = |r: crate::error::Result<ex::Experiment>| matches!(r, Err(Error::ResourceLimit { .. }));
        assert!(rl(ex::balancing(None, 1e12, 1000.0, Vibration::BEFORE, Vibration::AFTER, 0)));
        assert!(rl(ex::balancing(None, 1e300, 1000.0, Vibration::BEFORE, Vibration::AFTER, 0)));
        assert!(rl(ex::thrust_stand(&[1500.0], 1.0, 1e12, 0, [0.0; 3], None, 0)));
        assert!(rl(ex::motor_step(1300.0, 1700.0, 0.5, 1e12, 0.0, None, 0)));
        assert!(rl(ex::motor_step(1300.0, 1700.0, 0.5, 1e300, 0.0, None, 0)));
        assert!(rl(ex::prbs_identification(&PrbsOptions { settle: 1e300, ..Default::default() })));
        assert!(rl(ex::accel_session(24, 1e300, 1.0, None, 0)));
        assert!(rl(ex::accel_session(10_001, 0.1, 0.1, None, 0)));
        assert!(rl(ex::hover_hold(&HoverOptions { duration: 1e12, ..Default::default() })));
    }
}
