/* Test driver for firmware/quadid_fc.c: reads a command and its numbers on stdin, prints the
 * kernel outputs with 17 significant digits. Built by tests/test_firmware.py. */
#include <stdio.h>
#include <string.h>

#include "quadid_fc.h"
#include "quadid_params.h"

int main(void) {
    char cmd[16];
    if (scanf("%15s", cmd) != 1) return 2;
    if (strcmp(cmd, "pid") == 0) {
        qd_pid p;
        int n, i;
        double e;
        qd_pid_init(&p, QUADID_ROLL_C2_KP, QUADID_ROLL_C2_KI, QUADID_ROLL_C2_KD, QUADID_TS, QUADID_ROLL_C2_D_CUTOFF_HZ, QUADID_ROLL_C2_U_LIMIT);
        if (scanf("%d", &n) != 1) return 2;
        for (i = 0; i < n; i++) {
            if (scanf("%lf", &e) != 1) return 2;
            printf("%.17g\n", (double)qd_pid_step(&p, (qd_real)e));
        }
    } else if (strcmp(cmd, "comp") == 0) {
        qd_comp c;
        int n, i, k;
        qd_comp_init(&c, QUADID_COMP_BETA);
        if (scanf("%d", &n) != 1) return 2;
        for (i = 0; i < n; i++) {
            double v[6];
            qd_real g[3], a[3];
            for (k = 0; k < 6; k++) if (scanf("%lf", &v[k]) != 1) return 2;
            for (k = 0; k < 3; k++) { g[k] = (qd_real)v[k]; a[k] = (qd_real)v[3 + k]; }
            qd_comp_step(&c, g, a, QUADID_TS);
            printf("%.17g %.17g\n", (double)c.roll, (double)c.pitch);
        }
    } else if (strcmp(cmd, "mix") == 0) {
        double v[4];
        qd_real u[4], w2[4];
        int k;
        for (k = 0; k < 4; k++) { if (scanf("%lf", &v[k]) != 1) return 2; u[k] = (qd_real)v[k]; }
        qd_mixer_x(QUADID_KT, QUADID_KTAU, QUADID_ARM, u, w2);
        printf("%.17g %.17g %.17g %.17g\n", (double)w2[0], (double)w2[1], (double)w2[2], (double)w2[3]);
#ifdef QUADID_ACC_M
    } else if (strcmp(cmd, "acc") == 0) {
        static const qd_real m[9] = QUADID_ACC_M;
        static const qd_real b[3] = QUADID_ACC_B;
        int n, i, k;
        if (scanf("%d", &n) != 1) return 2;
        for (i = 0; i < n; i++) {
            double v[3];
            qd_real r[3], o[3];
            for (k = 0; k < 3; k++) { if (scanf("%lf", &v[k]) != 1) return 2; r[k] = (qd_real)v[k]; }
            qd_apply_affine(m, b, r, o);
            printf("%.17g %.17g %.17g\n", (double)o[0], (double)o[1], (double)o[2]);
        }
#endif
    } else {
        return 2;
    }
    return 0;
}
