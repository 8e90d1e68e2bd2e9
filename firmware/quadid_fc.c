#include "quadid_fc.h"

#include <math.h>

#define QD_PI 3.14159265358979323846

void qd_pid_init(qd_pid *p, qd_real kp, qd_real ki, qd_real kd, qd_real ts, qd_real d_cutoff_hz, qd_real u_limit) {
    p->kp = kp;
    p->kid = ki * ts;
    p->kdd = kd / ts;
    p->d_alpha = d_cutoff_hz > 0 ? ts / (ts + (qd_real)1 / ((qd_real)(2 * QD_PI) * d_cutoff_hz)) : 0;
    p->u_limit = u_limit > 0 ? u_limit : 0;
    qd_pid_reset(p);
}

void qd_pid_reset(qd_pid *p) {
    p->integral = 0;
    p->e_prev = 0;
    p->d_state = 0;
    p->first = 1;
}

qd_real qd_pid_step(qd_pid *p, qd_real e) {
    qd_real de = p->first ? 0 : e - p->e_prev;
    qd_real d, integral_next, u;
    p->first = 0;
    if (p->d_alpha > 0) {
        p->d_state += p->d_alpha * (de - p->d_state);
        d = p->d_state;
    } else {
        d = de;
    }
    integral_next = p->integral + e;
    u = p->kp * e + p->kid * integral_next + p->kdd * d;
    if (p->u_limit > 0 && (u > p->u_limit || u < -p->u_limit)) {
        u = u > 0 ? p->u_limit : -p->u_limit;
        /* Clamping anti-windup: integrate only while the error pulls the output back. */
        if ((e > 0) != (u > 0)) {
            p->integral = integral_next;
        }
    } else {
        p->integral = integral_next;
    }
    p->e_prev = e;
    return u;
}

void qd_comp_init(qd_comp *c, qd_real beta) {
    c->beta = beta;
    c->roll = 0;
    c->pitch = 0;
    c->started = 0;
}

void qd_acc_angles(const qd_real acc[3], qd_real *roll, qd_real *pitch) {
    qd_real ax = acc[0], ay = acc[1], az = acc[2];
    *roll = (qd_real)atan((double)ay / sqrt((double)ax * ax + (double)az * az));
    *pitch = (qd_real)atan(-(double)ax / sqrt((double)ay * ay + (double)az * az));
}

void qd_comp_step(qd_comp *c, const qd_real gyro[3], const qd_real acc[3], qd_real ts) {
    qd_real ar, ap;
    qd_acc_angles(acc, &ar, &ap);
    if (!c->started) {
        c->roll = ar;
        c->pitch = ap;
        c->started = 1;
        return;
    }
    c->roll = c->beta * (c->roll + gyro[0] * ts) + (1 - c->beta) * ar;
    c->pitch = c->beta * (c->pitch + gyro[1] * ts) + (1 - c->beta) * ap;
}

void qd_mixer_x(qd_real kt, qd_real ktau, qd_real arm, const qd_real u[4], qd_real w2[4]) {
    /* Eq 4.9 rows: U1 = kT sum w^2, U2 = h(-w1 + w2 - w3 + w4), U3 = h(w1 - w2 - w3 + w4),
     * U4 = ktau(w1 + w2 - w3 - w4). Its inverse, column by column. */
    qd_real h = (qd_real)(0.70710678118654752440) * arm * kt;
    qd_real a = u[0] / (4 * kt), r = u[1] / (4 * h), q = u[2] / (4 * h), y = u[3] / (4 * ktau);
    int i;
    w2[0] = a - r + q + y;
    w2[1] = a + r - q + y;
    w2[2] = a - r - q - y;
    w2[3] = a + r + q - y;
    for (i = 0; i < 4; i++) {
        if (w2[i] < 0) {
            w2[i] = 0;
        }
    }
}

void qd_apply_affine(const qd_real m[9], const qd_real b[3], const qd_real raw[3], qd_real out[3]) {
    qd_real d0 = raw[0] - b[0], d1 = raw[1] - b[1], d2 = raw[2] - b[2];
    int i;
    for (i = 0; i < 3; i++) {
        out[i] = m[3 * i] * d0 + m[3 * i + 1] * d1 + m[3 * i + 2] * d2;
    }
}
