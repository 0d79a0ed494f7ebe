/* The buck converter of plants/buck.py in C (same arithmetic), and the batched closed loop of run-batch. */
#include <math.h>
#include "narmax_ctrl.h"
#include "batch_buck_config.h"  /* generated: the plant's parameters and history geometry */

typedef struct {
    long k, i;
    double x1, x2, w;
    double hw[BK_HIST], hdl[BK_HIST], hdr[BK_HIST];
} buck_state;

static double load(double t) {
    double R = t < BK_LOAD_T ? BK_R_NOM : BK_LOAD_R;
    if (!BK_UNCERTAINTY) return R;
    return R + BK_DELTA_AMP * sin(2.0 * BK_PI * t / BK_DELTA_PERIOD);
}

static double tau(double t) { return BK_TAU0 * (1.0 + sin(BK_TAU_OMEGA * t)); }

static void expm2(double m11, double m12, double m21, double m22, double *e) {
    double s = 0.5 * (m11 + m22), n11 = m11 - s, q = n11 * n11 + m12 * m21, ch, sh, r;
    if (q < 0.0) { r = sqrt(-q); ch = cos(r); sh = sin(r) / r; }
    else if (q > 0.0) { r = sqrt(q); ch = cosh(r); sh = sinh(r) / r; }
    else { ch = 1.0; sh = 1.0; }
    double es = exp(s);
    e[0] = es * (ch + sh * n11); e[1] = es * sh * m12; e[2] = es * sh * m21; e[3] = es * (ch - sh * n11);
}

static double w_at(const buck_state *p, double s) {
    double q = s / BK_H;
    long i = (long)q;
    if (i >= p->i) i = p->i - 1;
    double th = q - i, th2 = th * th, th3 = th2 * th;
    long a = i % BK_HIST, b = (i + 1) % BK_HIST;
    return (2.0 * th3 - 3.0 * th2 + 1.0) * p->hw[a] + (th3 - 2.0 * th2 + th) * BK_H * p->hdr[a]
         + (3.0 * th2 - 2.0 * th3) * p->hw[b] + (th3 - th2) * BK_H * p->hdl[b];
}

static double output(const buck_state *p, double t, double w_t) {
    double v = w_t, s = t, c = 1.0;
    if (BK_N_TERMS == 0 || p->i == 0) return v;
    for (int j = 0; j < BK_N_TERMS; j++) {
        s -= tau(s);
        if (s < 0.0) break;
        c *= BK_ZETA;
        v += c * w_at(p, s);
    }
    return v;
}

static double buck_reset(buck_state *p) {
    p->k = 0; p->i = 0; p->x1 = BK_X0_1; p->x2 = BK_X0_2;
    double R = load(0.0), den = R + BK_R_C;
    p->w = (R * BK_R_C / den) * p->x1 + (R / den) * p->x2;
    p->hw[0] = p->w; p->hdl[0] = 0.0; p->hdr[0] = 0.0;
    return p->w;
}

static double buck_step(buck_state *p, double u) {
    double t_mid = (p->k + 0.5) * BK_TS, R = load(t_mid);
    double V_in = BK_HAS_VIN_STEP ? (t_mid < BK_VIN_T ? BK_V_IN : BK_VIN_V) : BK_V_IN;
    double den = R + BK_R_C;
    double a11 = -(BK_R_L + R * BK_R_C / den + BK_R_M * u) / BK_L, a12 = -R / (BK_L * den);
    double a21 = R / (BK_C * den), a22 = -1.0 / (BK_C * den);
    double b1 = ((V_in + BK_V_D) * u - BK_V_D) / BK_L, det = a11 * a22 - a12 * a21;
    double xs1 = -a22 * b1 / det, xs2 = a21 * b1 / det, e[4];
    expm2(a11 * BK_H, a12 * BK_H, a21 * BK_H, a22 * BK_H, e);
    double c1 = R * BK_R_C / den, c2 = R / den, g1 = c1 * a11 + c2 * a21, g2 = c1 * a12 + c2 * a22;
    double d1 = p->x1 - xs1, d2 = p->x2 - xs2, w = p->w;
    p->hdr[p->i % BK_HIST] = g1 * d1 + g2 * d2;
    for (int n = 0; n < BK_N_SUB; n++) {
        double n1 = e[0] * d1 + e[1] * d2, n2 = e[2] * d1 + e[3] * d2;
        d1 = n1; d2 = n2;
        w = c1 * (xs1 + d1) + c2 * (xs2 + d2);
        p->i++;
        long j = p->i % BK_HIST;
        p->hw[j] = w; p->hdl[j] = p->hdr[j] = g1 * d1 + g2 * d2;
    }
    p->x1 = xs1 + d1; p->x2 = xs2 + d2; p->w = w;
    p->k++;
    return BK_ZETA != 0.0 ? output(p, p->k * BK_TS, w) : w;
}

void narmax_batch_run(int B, long N, void *ctrl_states, const double *set, const double *r, const double *noise,
                      double *u_out, double *y_out, double u_lo, double u_hi) {
    static buck_state plant;
    narmax_ctrl_state *ctrls = (narmax_ctrl_state *)ctrl_states;
    for (int b = 0; b < B; b++) {
        narmax_ctrl_state *s = &ctrls[b];
        narmax_ctrl_init(s);
        for (int i = 0; i < NC_NSET; i++) narmax_ctrl_set(s, i, set[b * NC_NSET + i]);
        double y = buck_reset(&plant) + noise[b * (N + 1)];
        for (long k = 0; k < N; k++) {
            double u = narmax_ctrl_step(s, r[b * N + k], y);
            u = u < u_lo ? u_lo : (u > u_hi ? u_hi : u);
            y = buck_step(&plant, u) + noise[b * (N + 1) + k + 1];
            u_out[b * N + k] = u;
            y_out[b * N + k] = y;
        }
    }
}
