/*
 * quadid flight-side kernels (C99, no allocation, no libc beyond <math.h>).
 *
 * The same arithmetic as quadid's simulator and filters, so gains tuned on an identified model
 * and calibrations fitted from logs behave on the aircraft as they did in quadid:
 *   - qd_pid:   discrete PID of THESIS eq 4.25, u = Kp e + Ki Ts sum(e) + (Kd / Ts) (e - e_prev),
 *               optional first-order derivative low-pass, clamping anti-windup, output limit;
 *   - qd_comp:  complementary filter as flown (THESIS eq 5.2),
 *               angle = beta (angle + rate Ts) + (1 - beta) acc_angle;
 *   - qd_mixer_x: inverse of the X mixer of THESIS eq 4.9, squared rotor speeds from U1..U4;
 *   - qd_apply_affine: calibration corrected = M (raw - b) (accelerometer T S, magnetometer A^-1).
 * Constants come from the header written by quadid.firmware.export_header().
 *
 * qd_real is float by default (Cortex-M3/M4 targets); build with -DQUADID_REAL=double to
 * compare bit-for-bit with quadid on a PC.
 */
#ifndef QUADID_FC_H
#define QUADID_FC_H

#ifndef QUADID_REAL
#define QUADID_REAL float
#endif
typedef QUADID_REAL qd_real;

typedef struct {
    qd_real kp;      /* Kpd = Kp */
    qd_real kid;     /* Kid = Ki * Ts */
    qd_real kdd;     /* Kdd = Kd / Ts */
    qd_real d_alpha; /* derivative low-pass factor Ts / (Ts + 1 / (2 pi fc)); 0: unfiltered */
    qd_real u_limit; /* symmetric output limit; 0: none */
    qd_real integral;
    qd_real e_prev;
    qd_real d_state;
    int first;
} qd_pid;

/* Continuous parallel gains Kp, Ki [1/s], Kd [s]; ts [s]; d_cutoff_hz <= 0: no derivative
 * filter; u_limit <= 0: no limit. */
void qd_pid_init(qd_pid *p, qd_real kp, qd_real ki, qd_real kd, qd_real ts, qd_real d_cutoff_hz, qd_real u_limit);
void qd_pid_reset(qd_pid *p);
qd_real qd_pid_step(qd_pid *p, qd_real e);

typedef struct {
    qd_real beta;
    qd_real roll;  /* rad */
    qd_real pitch; /* rad */
    int started;
} qd_comp;

void qd_comp_init(qd_comp *c, qd_real beta);
/* Accelerometer roll and pitch (rad): roll = atan(ay / sqrt(ax^2 + az^2)),
 * pitch = atan(-ax / sqrt(ay^2 + az^2)). */
void qd_acc_angles(const qd_real acc[3], qd_real *roll, qd_real *pitch);
/* gyro in rad/s (x: roll rate, y: pitch rate), acc in any unit, ts in s. */
void qd_comp_step(qd_comp *c, const qd_real gyro[3], const qd_real acc[3], qd_real ts);

/* Squared rotor speeds w^2 [(rad/s)^2] for U = (thrust [N], roll, pitch, yaw torques [N m]),
 * X configuration, h = (sqrt(2) / 2) arm kT; negative results are clipped to 0. */
void qd_mixer_x(qd_real kt, qd_real ktau, qd_real arm, const qd_real u[4], qd_real w2[4]);

/* out = M (raw - b), M row-major 3 x 3. */
void qd_apply_affine(const qd_real m[9], const qd_real b[3], const qd_real raw[3], qd_real out[3]);

#endif
