//! 6-DOF quadrotor simulator built from the thesis' own model (THESIS §5, eq 4.4-4.10).
//!
//! Owns: the 6-DOF rigid-body model, rotors, sensors, flight software and the experiment recipes
//! (test benches, PRBS flights). Leaves to others: estimation on the data it produces
//! ([`crate::ident`], [`crate::calib`], [`crate::greybox`]), the PID element ([`crate::sim::Pid`]).
//!
//! Frames and signs (the same as `filters::quat`): world z up (x magnetic north), body x
//! forward, y left, z up along the thrust; unit quaternion `q` rotates body vectors into the world.
//! Rotor positions follow the rows of the X mixer eq 4.9, which fix the geometry:
//!
//! ```text
//!            front (+x)
//!      2 (CW)        3 (CCW)        rotor i at (x_i, y_i) = l/sqrt2 * (sx_i, sy_i)
//!             \    /                 1: (-, -)  rear right   spins CW  (seen from above)
//!              \  /                  2: (+, +)  front left   spins CW
//!               ><                   3: (+, -)  front right  spins CCW
//!              /  \                  4: (-, +)  rear left    spins CCW
//!      4 (CCW)       1 (CW)
//! ```
//!
//! so that, with `h = (sqrt 2 / 2) l kT` (eq 4.9),
//! `U1 = kT sum w_i^2` \[N\], `U2 = h (-w1^2 + w2^2 - w3^2 + w4^2)` (roll torque about +x, N m),
//! `U3 = h (w1^2 - w2^2 - w3^2 + w4^2)` (about +y), `U4 = ktau (w1^2 + w2^2 - w3^2 - w4^2)`
//! (about +z) and the rotor speed sum of eq 4.10 `Omega = w1 - w3 + w2 - w4` [rad/s].
//!
//! Rigid body (Newton-Euler, eq 4.4-4.8 in vector form):
//! - translation `m v' = R(q) [0, 0, U1] - m g e_z - D (v - v_wind) + F_ext` \[N\];
//! - rotation `I w' = tau - w x (I w) + tau_gyro - C w + tau_ext` [N m], with the eq 4.9 torques
//!   `tau = [U2, U3, U4 + Jr Omega']` (the yaw row gains the reaction of the rotors' angular
//!   acceleration) and the gyroscopic torque of the rotors `tau_gyro = -w x [0, 0, -Jr Omega]
//!   = [Jr Omega q, -Jr Omega p, 0]`. For small rates `w x (I w)` gives the
//!   `((Iy - Iz)/Ix) psi' theta'` terms of eq 4.8. The thesis prints the gyroscopic term with the
//!   same sign on roll and pitch; the vector form above (which conserves energy) has opposite
//!   signs, as in the usual derivation;
//! - attitude `q' = q (x) [0, w] / 2`.
//! - motors: first-order lag `w_i' = (w_cmd,i - w_i) / tau_m` [rad/s^2] with the command from an
//!   affine ESC map of the PWM pulse, saturated to `[0, w_max]` (see [`QuadParams::speed_command`]).
//!
//! Integration: classical RK4 with a fixed step (default `dt = 1 ms`, four steps per 250 Hz
//! control period); inputs (PWM, wind gust, disturbance) are held over each step.
//!
//! Defaults are the thesis aircraft (THESIS §5): m = 1.05 kg, l = 0.235 m, kT = 1.075e-5
//! N/(rad/s)^2, ktau = 9.7e-6 N m/(rad/s)^2, Ix, Iy, Iz = 0.0124, 0.0128, 0.0281 kg m^2. The
//! values the thesis does not give are chosen and justified on [`QuadParams::thesis`].

pub mod experiments;
pub mod fsw;
pub mod run;
pub mod sensors;

use crate::error::{Error, Result};
use crate::filters::quat::{self, Quat};

/// Rotor positions as signs of (x, y) in units of `l / sqrt 2` (see the module diagram).
pub const ROTOR_XY: [[f64; 2]; 4] = [[-1.0, -1.0], [1.0, 1.0], [1.0, -1.0], [-1.0, 1.0]];
/// Spin direction of each rotor about body +z (+1 CCW seen from above): 1, 2 CW; 3, 4 CCW.
pub const ROTOR_SPIN: [f64; 4] = [-1.0, -1.0, 1.0, 1.0];
/// Signs of `w_i^2` in the rows U2, U3, U4 of eq 4.9 (also the flight software's mixer signs).
pub const MIX_ROLL: [f64; 4] = [-1.0, 1.0, -1.0, 1.0];
pub const MIX_PITCH: [f64; 4] = [1.0, -1.0, -1.0, 1.0];
pub const MIX_YAW: [f64; 4] = [1.0, 1.0, -1.0, -1.0];

/// Physical parameters of the aircraft and its propulsion.
#[derive(Debug, Clone, PartialEq)]
pub struct QuadParams {
    /// Mass m \[kg\].
    pub mass: f64,
    /// Arm length l, centre of gravity to rotor axis \[m\].
    pub arm: f64,
    /// Thrust coefficient kT [N/(rad/s)^2].
    pub kt: f64,
    /// Drag-torque coefficient ktau [N m/(rad/s)^2].
    pub ktau: f64,
    /// Principal moments of inertia (Ix, Iy, Iz) [kg m^2].
    pub inertia: [f64; 3],
    /// Rotor + propeller inertia Jr [kg m^2].
    pub rotor_inertia: f64,
    /// Motor first-order time constant tau_m \[s\].
    pub motor_tau: f64,
    /// Largest rotor speed (full throttle) [rad/s].
    pub w_max: f64,
    /// PWM pulse at which the ESC starts the motor (speed 0 below) \[us\].
    pub pwm_zero: f64,
    /// PWM pulse of full throttle (speed `w_max`) \[us\].
    pub pwm_full: f64,
    /// Gravity g [m/s^2].
    pub g: f64,
    /// Linear translational drag per axis (world frame) [N/(m/s)].
    pub drag: [f64; 3],
    /// Aerodynamic rotational damping per body axis [N m/(rad/s)] (0 in the thesis model).
    pub rot_damping: [f64; 3],
}

impl Default for QuadParams {
    fn default() -> Self {
        QuadParams::thesis()
    }
}

impl QuadParams {
    /// The thesis aircraft (THESIS §5; test-bed kT, ktau and bifilar-pendulum inertias).
    ///
    /// Values the thesis does not state, and where they come from:
    /// - `rotor_inertia = 6.0e-5 kg m^2`: a 10x4.7 in propeller of about 12 g as a slender rod
    ///   of length 0.254 m (`m L^2 / 12 = 6.5e-5`) plus a 22xx motor bell (about 2e-6), rounded;
    /// - `motor_tau = 0.065 s`: the electromechanical time constant `Jr / (2 cq w0 + Kt Ke / R)`
    ///   of a ~1000 KV motor (the sizing of THESIS ch. 5 found 1099 KV; `Kt = 9.5e-3 N m/A`),
    ///   winding resistance 0.1-0.15 ohm and this propeller at hover gives 0.055-0.08 s; 0.065 s
    ///   also puts the motor pole (-15.4 rad/s) at the fast pole of the thesis' second-order
    ///   roll-rate model `s^2 + 19.91 s + 75` (-15.3 rad/s);
    /// - `w_max = 1050 rad/s` (10 000 rpm): thrust-to-weight `4 kT w_max^2 / (m g) = 4.6`, near
    ///   the 5.0:1 the sizing tool predicted; hover then needs 489.5 rad/s (4 675 rpm), close to
    ///   the predicted 4 498 rpm at 46 % throttle;
    /// - ESC map: motor start at 1050 us, full speed at 2000 us (PWM 1-2 ms, THESIS §10);
    /// - translational drag 0.25 N/(m/s) per axis (not in eq 4.4-4.8; the order of the rotor
    ///   drag of this class of aircraft): without it wind would have no effect and the
    ///   accelerometer could not see a steady tilt in flight; no rotational damping.
    pub fn thesis() -> QuadParams {
        QuadParams {
            mass: 1.05,
            arm: 0.235,
            kt: 1.075e-5,
            ktau: 9.7e-6,
            inertia: [0.0124, 0.0128, 0.0281],
            rotor_inertia: 6.0e-5,
            motor_tau: 0.065,
            w_max: 1050.0,
            pwm_zero: 1050.0,
            pwm_full: 2000.0,
            g: 9.81,
            drag: [0.25; 3],
            rot_damping: [0.0; 3],
        }
    }

    /// Fails with [`Error::InvalidParameter`] on any non-finite or out-of-domain parameter.
    pub fn validate(&self) -> Result<()> {
        let pos = crate::error::check_positive;
        let nonneg = |n: &str, v: f64| -> Result<()> {
            if v.is_finite() && v >= 0.0 {
                Ok(())
            } else {
                Err(Error::invalid(n, v, "must be finite and >= 0"))
            }
        };
        pos("mass", self.mass)?;
        pos("arm", self.arm)?;
        pos("kt", self.kt)?;
        nonneg("ktau", self.ktau)?;
        for (n, v) in ["ix", "iy", "iz"].iter().zip(self.inertia) {
            pos(n, v)?;
        }
        nonneg("rotor_inertia", self.rotor_inertia)?;
        pos("motor_tau", self.motor_tau)?;
        pos("w_max", self.w_max)?;
        pos("g", self.g)?;
        if !(self.pwm_zero.is_finite() && self.pwm_full.is_finite() && self.pwm_zero < self.pwm_full) {
            return Err(Error::invalid("pwm_zero", self.pwm_zero, &format!("must be finite and below pwm_full = {}", self.pwm_full)));
        }
        for k in 0..3 {
            nonneg("drag", self.drag[k])?;
            nonneg("rot_damping", self.rot_damping[k])?;
        }
        // Each parameter may be valid alone while the hover state they imply overflows
        // (1e300 kg on a tiny kT): the derived figures must be finite too.
        let derived = [self.hover_speed(), self.hover_pwm(), self.k_pwm(), self.h(), self.torque_per_us(0), self.torque_per_us(2)];
        if let Some(v) = derived.iter().find(|v| !v.is_finite()) {
            return Err(Error::invalid(
                "params",
                *v,
                "imply a non-finite hover speed, PWM or torque gain (mass, g, kt, arm, w_max, pwm range)",
            ));
        }
        Ok(())
    }

    /// `h = (sqrt 2 / 2) l kT` of eq 4.9 [N m/(rad/s)^2].
    pub fn h(&self) -> f64 {
        std::f64::consts::FRAC_1_SQRT_2 * self.arm * self.kt
    }

    /// ESC gain `k_pwm = w_max / (pwm_full - pwm_zero)` [rad/s per us].
    pub fn k_pwm(&self) -> f64 {
        self.w_max / (self.pwm_full - self.pwm_zero)
    }

    /// Commanded rotor speed for a PWM pulse: `w_cmd = clamp(k_pwm (pwm - pwm_zero), 0, w_max)`.
    #[inline]
    pub fn speed_command(&self, pwm: f64) -> f64 {
        (self.k_pwm() * (pwm - self.pwm_zero)).clamp(0.0, self.w_max)
    }

    /// Hover rotor speed `w0 = sqrt(m g / (4 kT))` [rad/s] (hover thrust = m g).
    pub fn hover_speed(&self) -> f64 {
        (self.mass * self.g / (4.0 * self.kt)).sqrt()
    }

    /// PWM pulse that commands the hover speed \[us\].
    pub fn hover_pwm(&self) -> f64 {
        self.pwm_zero + self.hover_speed() / self.k_pwm()
    }

    /// Mixer eq 4.9: `[U1, U2, U3, U4]` from the four rotor speeds.
    pub fn mixer(&self, w: &[f64; 4]) -> [f64; 4] {
        let w2 = [w[0] * w[0], w[1] * w[1], w[2] * w[2], w[3] * w[3]];
        let h = self.h();
        let s = |m: &[f64; 4]| m[0] * w2[0] + m[1] * w2[1] + m[2] * w2[2] + m[3] * w2[3];
        [self.kt * (w2[0] + w2[1] + w2[2] + w2[3]), h * s(&MIX_ROLL), h * s(&MIX_PITCH), self.ktau * s(&MIX_YAW)]
    }

    /// Rotor speeds that produce `[U1, U2, U3, U4]` (inverse of eq 4.9); `Degenerate` when a
    /// squared speed would be negative.
    pub fn inverse_mixer(&self, u: &[f64; 4]) -> Result<[f64; 4]> {
        let h = self.h();
        let mut w = [0.0; 4];
        for i in 0..4 {
            // The rows of eq 4.9 are orthogonal with squared norms 4 kT^2, 4 h^2, 4 h^2, 4 ktau^2.
            let mut w2 = u[0] / (4.0 * self.kt) + MIX_ROLL[i] * u[1] / (4.0 * h) + MIX_PITCH[i] * u[2] / (4.0 * h);
            if self.ktau > 0.0 {
                w2 += MIX_YAW[i] * u[3] / (4.0 * self.ktau);
            } else if u[3] != 0.0 {
                return Err(Error::invalid("U4", u[3], "needs ktau > 0"));
            }
            if !(w2 >= 0.0) {
                return Err(Error::Degenerate {
                    reason: format!("rotor {} would need a negative squared speed {w2:.3e}", i + 1),
                    coverage: 0.0,
                });
            }
            w[i] = w2.sqrt();
        }
        Ok(w)
    }

    /// `Omega = w1 - w3 + w2 - w4` (eq 4.10).
    #[inline]
    pub fn omega_bar(w: &[f64; 4]) -> f64 {
        w[0] - w[2] + w[1] - w[3]
    }

    /// Linearised roll/pitch/yaw input gain at hover: torque per microsecond of the mixer's
    /// differential PWM on `axis` (0 roll, 1 pitch, 2 yaw) [N m/us]:
    /// `dU2/dpwm = 8 h w0 k_pwm` (four rotors, each `d(w^2) = 2 w0 k_pwm dpwm`), `8 ktau w0 k_pwm` for yaw.
    pub fn torque_per_us(&self, axis: usize) -> f64 {
        let c = if axis == 2 { self.ktau } else { self.h() };
        8.0 * c * self.hover_speed() * self.k_pwm()
    }
}

/// How the airframe is held.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Mount {
    /// Free flight, all six degrees of freedom.
    Free,
    /// Single-axis rig (THESIS §5.7.2): rotation about one body axis (0 x, 1 y, 2 z) through
    /// the centre of gravity only, with viscous bearing damping [N m/(rad/s)].
    SingleAxis { axis: usize, damping: f64 },
    /// 3-D ball joint at the centre of gravity (THESIS §5.8.3): free rotation, no translation,
    /// viscous damping per body axis [N m/(rad/s)].
    BallJoint { damping: [f64; 3] },
    /// Clamped to a bench (thrust stand, balancing): nothing moves, the rotors turn.
    Fixed,
}

impl Mount {
    /// Default rig damping: `c_i = 4.6 I_i` [N m s/rad], so that the rig's slow rate pole
    /// `-c/I = -4.6 rad/s` sits at the slow pole of the thesis' second-order roll-rate model
    /// (`s^2 + 19.91 s + 75`: poles -4.6 and -15.3 rad/s); with the thesis aircraft this also
    /// gives a roll-rate steady-state gain of 7.6 (deg/s)/us, close to |-8.5| of ARX10105.
    pub fn rig_damping(p: &QuadParams) -> [f64; 3] {
        [4.6 * p.inertia[0], 4.6 * p.inertia[1], 4.6 * p.inertia[2]]
    }

    pub fn validate(&self) -> Result<()> {
        match *self {
            Mount::SingleAxis { axis, damping } => {
                if axis > 2 {
                    return Err(Error::invalid("axis", axis, "must be 0 (roll), 1 (pitch) or 2 (yaw)"));
                }
                if !(damping.is_finite() && damping >= 0.0) {
                    return Err(Error::invalid("damping", damping, "must be finite and >= 0"));
                }
            }
            Mount::BallJoint { damping } => {
                for d in damping {
                    if !(d.is_finite() && d >= 0.0) {
                        return Err(Error::invalid("damping", d, "must be finite and >= 0"));
                    }
                }
            }
            _ => {}
        }
        Ok(())
    }

    pub fn name(&self) -> &'static str {
        match self {
            Mount::Free => "free",
            Mount::SingleAxis { .. } => "single_axis",
            Mount::BallJoint { .. } => "ball_joint",
            Mount::Fixed => "fixed",
        }
    }
}

/// Number of scalars in the packed state.
pub const NX: usize = 17;

/// The simulator state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct State {
    /// Position (world) \[m\].
    pub pos: [f64; 3],
    /// Velocity (world) [m/s].
    pub vel: [f64; 3],
    /// Attitude, body to world.
    pub q: Quat,
    /// Body angular rate (p, q, r) [rad/s].
    pub omega: [f64; 3],
    /// Rotor speeds [rad/s].
    pub w: [f64; 4],
}

impl Default for State {
    fn default() -> Self {
        State { pos: [0.0; 3], vel: [0.0; 3], q: [1.0, 0.0, 0.0, 0.0], omega: [0.0; 3], w: [0.0; 4] }
    }
}

impl State {
    pub fn pack(&self) -> [f64; NX] {
        let mut x = [0.0; NX];
        x[0..3].copy_from_slice(&self.pos);
        x[3..6].copy_from_slice(&self.vel);
        x[6..10].copy_from_slice(&self.q);
        x[10..13].copy_from_slice(&self.omega);
        x[13..17].copy_from_slice(&self.w);
        x
    }

    pub fn unpack(x: &[f64; NX]) -> State {
        State {
            pos: [x[0], x[1], x[2]],
            vel: [x[3], x[4], x[5]],
            q: [x[6], x[7], x[8], x[9]],
            omega: [x[10], x[11], x[12]],
            w: [x[13], x[14], x[15], x[16]],
        }
    }

    /// ZYX Euler angles `[roll, pitch, yaw]` \[rad\].
    pub fn euler(&self) -> [f64; 3] {
        quat::to_euler(&self.q)
    }

    /// Rotational kinetic energy `0.5 w^T I w` \[J\].
    pub fn rot_energy(&self, p: &QuadParams) -> f64 {
        0.5 * (0..3).map(|k| p.inertia[k] * self.omega[k] * self.omega[k]).sum::<f64>()
    }

    /// Angular momentum of body and rotors in the world frame `R (I w + [0, 0, -Jr Omega])`.
    pub fn angular_momentum_world(&self, p: &QuadParams) -> [f64; 3] {
        let hb = [
            p.inertia[0] * self.omega[0],
            p.inertia[1] * self.omega[1],
            p.inertia[2] * self.omega[2] - p.rotor_inertia * QuadParams::omega_bar(&self.w),
        ];
        quat::rotate(&self.q, &hb)
    }
}

/// Inputs held over one integration step.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct StepInput {
    /// Commanded rotor speeds (already through the ESC map) [rad/s].
    pub w_cmd: [f64; 4],
    /// Wind velocity (world) [m/s].
    pub wind: [f64; 3],
    /// External force (world) \[N\].
    pub force: [f64; 3],
    /// External torque (body) [N m].
    pub torque: [f64; 3],
}

#[inline]
fn cross(a: &[f64; 3], b: &[f64; 3]) -> [f64; 3] {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}

/// Time derivative of the packed state (eq 4.4-4.10, see the module documentation).
pub fn derivative(p: &QuadParams, mount: &Mount, x: &[f64; NX], u: &StepInput) -> [f64; NX] {
    let mut dx = [0.0; NX];
    let w = [x[13], x[14], x[15], x[16]];
    // Motors: w_i' = (w_cmd,i - w_i) / tau_m [rad/s^2].
    let mut dw = [0.0; 4];
    for i in 0..4 {
        dw[i] = (u.w_cmd[i] - w[i]) / p.motor_tau;
        dx[13 + i] = dw[i];
    }
    if let Mount::Fixed = mount {
        return dx;
    }
    let q: Quat = [x[6], x[7], x[8], x[9]];
    let om = [x[10], x[11], x[12]];
    let uu = p.mixer(&w);
    // Rotor speed sum (eq 4.10) and its derivative.
    let ob = QuadParams::omega_bar(&w);
    let dob = dw[0] - dw[2] + dw[1] - dw[3];
    let jr = p.rotor_inertia;
    // Body torques [N m]: eq 4.9 + rotor acceleration reaction + gyroscopic term.
    let mut tau = [uu[1] + jr * ob * om[1], uu[2] - jr * ob * om[0], uu[3] + jr * dob];
    for k in 0..3 {
        tau[k] += u.torque[k] - p.rot_damping[k] * om[k];
    }
    let i = p.inertia;
    let mut dom = [0.0; 3];
    match *mount {
        Mount::SingleAxis { axis, damping } => {
            // Only the rig axis turns; the bearing takes the other torques.
            dom[axis] = (tau[axis] - damping * om[axis]) / i[axis];
        }
        _ => {
            let damping = if let Mount::BallJoint { damping } = mount { *damping } else { [0.0; 3] };
            let iw = [i[0] * om[0], i[1] * om[1], i[2] * om[2]];
            let c = cross(&om, &iw);
            // Euler: I w' = tau - w x (I w) - C w [N m].
            for k in 0..3 {
                dom[k] = (tau[k] - c[k] - damping[k] * om[k]) / i[k];
            }
        }
    }
    dx[10..13].copy_from_slice(&dom);
    // q' = q (x) [0, w] / 2.
    let dq = quat::mul(&q, &[0.0, om[0], om[1], om[2]]);
    for k in 0..4 {
        dx[6 + k] = 0.5 * dq[k];
    }
    if let Mount::Free = mount {
        // m v' = R [0, 0, U1] - m g e_z - D (v - v_wind) + F_ext [N].
        let f = quat::rotate(&q, &[0.0, 0.0, uu[0]]);
        for k in 0..3 {
            let grav = if k == 2 { -p.mass * p.g } else { 0.0 };
            let drag = -p.drag[k] * (x[3 + k] - u.wind[k]);
            dx[k] = x[3 + k];
            dx[3 + k] = (f[k] + grav + drag + u.force[k]) / p.mass;
        }
    }
    dx
}

/// One classical RK4 step of length `dt` \[s\]; the quaternion is renormalised afterwards.
pub fn rk4_step(p: &QuadParams, mount: &Mount, x: &[f64; NX], u: &StepInput, dt: f64) -> [f64; NX] {
    let add = |a: &[f64; NX], b: &[f64; NX], h: f64| {
        let mut o = *a;
        for k in 0..NX {
            o[k] += h * b[k];
        }
        o
    };
    let k1 = derivative(p, mount, x, u);
    let k2 = derivative(p, mount, &add(x, &k1, 0.5 * dt), u);
    let k3 = derivative(p, mount, &add(x, &k2, 0.5 * dt), u);
    let k4 = derivative(p, mount, &add(x, &k3, dt), u);
    let mut o = *x;
    for k in 0..NX {
        o[k] += dt / 6.0 * (k1[k] + 2.0 * k2[k] + 2.0 * k3[k] + k4[k]);
    }
    let qn = quat::normalize(&[o[6], o[7], o[8], o[9]]);
    o[6..10].copy_from_slice(&qn);
    o
}

/// Specific force (body) in units of the local g: `f = R^T (a - g_world) / g`, `g_world = [0, 0, -g]`;
/// `a` is the world acceleration from the derivative (zero on mounts that do not translate), so a
/// static accelerometer reads exactly 1 (the reference norm of the calibration, eq 3.3-3.5).
pub fn specific_force_g(p: &QuadParams, x: &[f64; NX], dx: &[f64; NX]) -> [f64; 3] {
    let q: Quat = [x[6], x[7], x[8], x[9]];
    let a = [dx[3], dx[4], dx[5] + p.g];
    let f = quat::rotate_inv(&q, &a);
    [f[0] / p.g, f[1] / p.g, f[2] / p.g]
}

#[cfg(test)]
mod tests;
