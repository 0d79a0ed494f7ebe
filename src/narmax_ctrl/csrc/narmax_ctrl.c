/* narmax_ctrl.c: the online Case 3 step of narmax-ctrl, a transcription of online/case3.py (same order of
 * operations). Configured by the generated narmax_ctrl_config.h and narmax_ctrl_weights.h. */
#include <math.h>
#include "narmax_ctrl.h"
#include "narmax_ctrl_weights.h"  /* generated: U_LAGS, Y_LAGS, THETA_P0, THETA_C0, SET0 */
/* -- state layout helpers */
#define W1(t, j, i) ((t)[(j) * NC_NIN + (i)])
#define B1(t, j) ((t)[NC_NH * NC_NIN + (j)])
#define W2(t, j) ((t)[NC_NH * NC_NIN + NC_NH + (j)])
#define B2(t) ((t)[NC_NH * NC_NIN + 2 * NC_NH])
#define CC(t, i, j) ((t)[(i) * NC_DIM + (j)])
#define CEN(t, i, m) ((t)[NC_NR * NC_DIM + (i) * NC_NM + (m)])
#define WRAW(t, i, m) ((t)[NC_NR * NC_DIM + NC_NR * NC_NM + (i) * NC_NM + (m)])
#define HH(t, m) ((t)[NC_NR * NC_DIM + 2 * NC_NR * NC_NM + (m)])
#define GP(s, r) ((s)->sens[r])
#define HU(s, r) ((s)->sens[r] + NC_NP)
#define HF(s, r) ((s)->sens[r] + NC_NP + NC_NC)
#define HY(s, r) ((s)->sens[r] + NC_NP + 2 * NC_NC)
enum { U = 0, UF = 1, Y = 2, YH = 3, R = 4 };

static real sat(real u) { return u < NC_U_LO ? NC_U_LO : (u > NC_U_HI ? NC_U_HI : u); }
static real rmin(real a, real b) { return a < b ? a : b; }

#if NC_POLY
/* the polynomial NARMAX model (PolyNarx): yhat = sum_t theta_t prod_d x[TERMS[t][d]] / S_y, -1: no factor */
static real poly_phi(int t, const real *x, int skip) {
    real p = 1;
    for (int d = 0; d < NC_ND; d++)
        if (d != skip && TERMS[t][d] >= 0) p *= x[TERMS[t][d]];
    return p;
}

static real narx_forward(const real *t, const real *x, real *hd) {
    real acc = 0;
    (void)hd;
    for (int k = 0; k < NC_NP; k++) acc += t[k] * poly_phi(k, x, -1);
    return acc / NC_S_Y;
}

static real narx_grads(const real *t, const real *x, real *gx, real *gth) {
    real acc = 0, inv = (real)1 / NC_S_Y;
    for (int i = 0; i < NC_NIN; i++) gx[i] = 0;
    for (int k = 0; k < NC_NP; k++) {
        real phi = poly_phi(k, x, -1);
        gth[k] = phi * inv;
        acc += t[k] * phi;
        for (int d = 0; d < NC_ND; d++)
            if (TERMS[k][d] >= 0) gx[TERMS[k][d]] += t[k] * poly_phi(k, x, d) * inv;
    }
    return acc * inv;
}

static real narx_value_gain(const real *t, const real *x, int col, real *gain) {
    real acc = 0, g = 0;
    for (int k = 0; k < NC_NP; k++) {
        acc += t[k] * poly_phi(k, x, -1);
        for (int d = 0; d < NC_ND; d++)
            if (TERMS[k][d] == col) g += t[k] * poly_phi(k, x, d);
    }
    *gain = g / NC_S_Y;
    return acc / NC_S_Y;
}
#else
/* the network NarxPlant: yhat = (w2 . tanh(W1 x + b1) + b2) / S_y */
static real narx_forward(const real *t, const real *x, real *hd) {
    real acc = B2(t);
    for (int j = 0; j < NC_NH; j++) {
        real a = B1(t, j);
        for (int i = 0; i < NC_NIN; i++) a += W1(t, j, i) * x[i];
        hd[j] = NC_TANH(a);
        acc += W2(t, j) * hd[j];
    }
    return acc / NC_S_Y;
}

static real narx_grads(const real *t, const real *x, real *gx, real *gth) {
    real hd[NC_NH];
    real y = narx_forward(t, x, hd), inv = (real)1 / NC_S_Y;
    for (int i = 0; i < NC_NIN; i++) gx[i] = 0;
    for (int j = 0; j < NC_NH; j++) {
        real delta = W2(t, j) * ((real)1 - hd[j] * hd[j]) * inv;
        for (int i = 0; i < NC_NIN; i++) {
            gth[j * NC_NIN + i] = delta * x[i];
            gx[i] += delta * W1(t, j, i);
        }
        gth[NC_NH * NC_NIN + j] = delta;
        gth[NC_NH * NC_NIN + NC_NH + j] = hd[j] * inv;
    }
    gth[NC_NH * NC_NIN + 2 * NC_NH] = inv;
    return y;
}

static real narx_value_gain(const real *t, const real *x, int col, real *gain) {
    real hd[NC_NH];
    real y = narx_forward(t, x, hd), g = 0;
    for (int j = 0; j < NC_NH; j++) g += W2(t, j) * ((real)1 - hd[j] * hd[j]) * W1(t, j, col);
    *gain = g / NC_S_Y;
    return y;
}
#endif

static void fuzzy_refresh(narmax_ctrl_state *s) {
    for (int i = 0; i < NC_NR; i++)
        for (int m = 0; m < NC_NM; m++) {
            real r = WRAW(s->theta_c, i, m);
            real sp = r > 0 ? r + NC_LOG1P(NC_EXP(-r)) : NC_LOG1P(NC_EXP(r));
            s->inv_sig[i * NC_NM + m] = (real)1 / (NC_FLOOR + sp);
            s->sigmoid[i * NC_NM + m] = (real)1 / ((real)1 + NC_EXP(-r));
        }
}

static void fuzzy_project(narmax_ctrl_state *s) {
    for (int m = 0; m < NC_NM; m++) {
        real lo = NC_U_LO * NC_C_SU, hi = NC_U_HI * NC_C_SU, h = HH(s->theta_c, m);
        HH(s->theta_c, m) = h < lo ? lo : (h > hi ? hi : h);
    }
    fuzzy_refresh(s);
}

static void fuzzy_firing(const narmax_ctrl_state *s, const real *d, real diff[NC_NR][NC_NM], real *phi) {
    real z[NC_NR], smin = (real)1e30, tot = 0;
    for (int i = 0; i < NC_NR; i++) {
        real a = 0;
        for (int j = 0; j < NC_DIM; j++) a += CC(s->theta_c, i, j) * d[j];
        z[i] = a;
    }
    for (int m = 0; m < NC_NM; m++) {
        real sum = 0;
        for (int i = 0; i < NC_NR; i++) {
            real v = (z[i] - CEN(s->theta_c, i, m)) * s->inv_sig[i * NC_NM + m];
            diff[i][m] = v;
            sum += v * v;
        }
        phi[m] = sum;
        smin = rmin(smin, sum);
    }
    for (int m = 0; m < NC_NM; m++) { phi[m] = NC_EXP(smin - phi[m]); tot += phi[m]; }
    for (int m = 0; m < NC_NM; m++) phi[m] /= tot;
}

static real fuzzy_value(const narmax_ctrl_state *s, const real *d) {
    real diff[NC_NR][NC_NM], phi[NC_NM], u = 0;
    fuzzy_firing(s, d, diff, phi);
    for (int m = 0; m < NC_NM; m++) u += phi[m] * HH(s->theta_c, m);
    return u / NC_C_SU;
}

static real fuzzy_grads(const narmax_ctrl_state *s, const real *d, real *gd, real *gth) {
    real diff[NC_NR][NC_NM], phi[NC_NM], dz[NC_NR], ubar = 0;
    const int kc = NC_NR * NC_DIM, kw = NC_NR * NC_DIM + NC_NR * NC_NM, kh = NC_NR * NC_DIM + 2 * NC_NR * NC_NM;
    fuzzy_firing(s, d, diff, phi);
    for (int m = 0; m < NC_NM; m++) ubar += phi[m] * HH(s->theta_c, m);
    for (int i = 0; i < NC_NR; i++) {
        dz[i] = 0;
        for (int m = 0; m < NC_NM; m++) {
            real a = phi[m] * (ubar - HH(s->theta_c, m)) * ((real)2 / NC_C_SU) * diff[i][m] * s->inv_sig[i * NC_NM + m];
            dz[i] += a;
            gth[kc + i * NC_NM + m] = -a;
            gth[kw + i * NC_NM + m] = -a * diff[i][m] * s->sigmoid[i * NC_NM + m];
        }
    }
    for (int j = 0; j < NC_DIM; j++) gd[j] = 0;
    for (int i = 0; i < NC_NR; i++)
        for (int j = 0; j < NC_DIM; j++) {
            gth[i * NC_DIM + j] = dz[i] * d[j];
            gd[j] += dz[i] * CC(s->theta_c, i, j);
        }
    for (int m = 0; m < NC_NM; m++) gth[kh + m] = phi[m] / NC_C_SU;
    return ubar / NC_C_SU;
}

static real dot(const real *a, const real *b, int n) {
    real acc = 0;
    for (int i = 0; i < n; i++) acc += a[i] * b[i];
    return acc;
}

static void regressor(const narmax_ctrl_state *s, real u_k, int measured, real *x) {
    for (int j = 0; j < NC_NU; j++) x[j] = s->hist[U_LAGS[j]][U] * NC_S_U;
    x[NC_IU0] = u_k * NC_S_U;
    for (int j = 0; j < NC_NY; j++) x[NC_NU + j] = s->hist[Y_LAGS[j]][measured ? Y : YH] * NC_S_Y;
}

size_t narmax_ctrl_state_size(void) { return sizeof(narmax_ctrl_state); }
void narmax_ctrl_set(narmax_ctrl_state *s, int index, real value) {
    if (index >= 0 && index < NC_NSET) s->set[index] = value;
}
real *narmax_ctrl_signals(narmax_ctrl_state *s) { return s->sig; }
long *narmax_ctrl_counts(narmax_ctrl_state *s) { return s->counts; }

#if NC_ECHO
/* the echo zeta y(t - tau(t)) the model carries (narmax_ctrl/echo.py, online/echo.py): the loop runs on the
 * undelayed output w = y - zeta y(t - tau(t)), the output between samples interpolated linearly */
static void echo_taps(real t, int *j, real *f) {
    real a = (NC_TAU0 + NC_TAU1 * NC_SIN(NC_OMEGA * t + NC_PHI)) / NC_TS;
    if (a < 0) a = 0;  /* tau0 >= |tau1|: only rounding */
    *j = (int)a;
    *f = a - (real)*j;
}

static real echo_observe(narmax_ctrl_state *s, real t, real y) {  /* w of the output measured at t = t_k */
    int j;
    real f, *h = s->echo_h;
    for (int i = NC_ECHO_N - 1; i >= 1; i--) h[i] = h[i - 1];
    h[0] = y;
    echo_taps(t, &j, &f);
    return y - NC_ZETA * ((1 - f) * h[j] + f * h[j + 1]);
}

static real echo_target(const narmax_ctrl_state *s, real t, real r) {  /* w* that gives r at t = t_{k+1} */
    int j;
    real f;
    const real *h = s->echo_h;
    echo_taps(t, &j, &f);
    if (j == 0) return r - NC_ZETA * ((1 - f) * r + f * h[0]);
    return r - NC_ZETA * ((1 - f) * h[j - 1] + f * h[j]);
}

static real echo_output(const narmax_ctrl_state *s, real t, real w) {  /* the output at t = t_{k+1} of w */
    int j;
    real f;
    const real *h = s->echo_h;
    echo_taps(t, &j, &f);
    if (j == 0) return (w + NC_ZETA * f * h[0]) / (1 - NC_ZETA * (1 - f));
    return w + NC_ZETA * ((1 - f) * h[j - 1] + f * h[j]);
}
#endif

void narmax_ctrl_init(narmax_ctrl_state *s) {
    unsigned char *p = (unsigned char *)s;
    for (size_t i = 0; i < sizeof(*s); i++) p[i] = 0;
    for (int i = 0; i < NC_NP; i++) s->theta_p[i] = THETA_P0[i];
    for (int i = 0; i < NC_NC; i++) s->theta_c[i] = THETA_C0[i];
    for (int i = 0; i < NC_NSET; i++) s->set[i] = SET0[i];
    fuzzy_refresh(s);
}

/* leakage toward the offline weights, the trust region around them, the consequents' box */
static void protect(narmax_ctrl_state *s) {
    if (NC_LEAK > 0)
        for (int i = 0; i < NC_NC; i++) s->theta_c[i] -= NC_LEAK * (s->theta_c[i] - THETA_C0[i]);
    if (NC_TRUST > 0) {
        real n0 = 0, n = 0;
        for (int i = 0; i < NC_NC; i++) {
            real d = s->theta_c[i] - THETA_C0[i];
            n0 += THETA_C0[i] * THETA_C0[i];
            n += d * d;
        }
        real radius = NC_TRUST * NC_SQRT(n0);
        n = NC_SQRT(n);
        if (n > radius) {
            for (int i = 0; i < NC_NC; i++) s->theta_c[i] = THETA_C0[i] + (s->theta_c[i] - THETA_C0[i]) * (radius / n);
            s->counts[NC_COUNT_TRUST_PROJECTIONS]++;
        }
    }
    fuzzy_project(s);
}

static void update_switch(narmax_ctrl_state *s, real err) {
    if (!s->switched && err > NC_SWITCH_K * NC_RMSE) {
        s->switched = 1;
        s->good_steps = 0;
        for (int r = 1; r <= NC_L; r++) {
            for (int i = 0; i < NC_NP; i++) GP(s, r)[i] = 0;
            for (int i = 0; i < NC_NC; i++) HY(s, r)[i] = 0;
            s->hist[r][YH] = s->hist[r][Y];
        }
        s->counts[NC_COUNT_SWITCHES]++;
    } else if (s->switched) {
        s->good_steps = err < NC_RMSE ? s->good_steps + 1 : 0;
        if (s->good_steps >= NC_SWITCH_BACK) s->switched = 0;
    }
}

real narmax_ctrl_step(narmax_ctrl_state *s, real r_k, real y1) {
    real *sig = s->sig;
    for (int i = 0; i < NC_NSIG; i++) sig[i] = 0;
    for (int r = NC_L; r >= 1; r--) {
        for (int c = 0; c < 5; c++) s->hist[r][c] = s->hist[r - 1][c];
        for (int i = 0; i < NC_NP + 3 * NC_NC; i++) s->sens[r][i] = s->sens[r - 1][i];
    }
    /* a reference jump (a one-period change beyond jump_k x the offline one-step RMSE, unlike the previous period's
     * change; the start from rest is one) holds learning for jump_hold s and, with a soft start, is
     * approached exponentially */
    real jump = r_k - s->r_raw, bend = jump - s->dr_raw;
    s->r_raw = r_k;
    s->dr_raw = jump;
    if (NC_FABS(jump) > NC_JUMP_K * NC_RMSE && NC_FABS(bend) > NC_JUMP_K * NC_RMSE) {
        s->counts[NC_COUNT_REFERENCE_JUMPS]++;
        s->hold = (long)(NC_JUMP_HOLD / NC_TS + (real)0.5);
        s->shift += jump;
    }
    s->shift *= NC_SOFT_START > 0 ? NC_EXP(-NC_TS / NC_SOFT_START) : (real)0;
    r_k -= s->shift;
#if NC_ECHO
    real t_k = (real)s->k * NC_TS;
    s->k++;
    y1 = echo_observe(s, t_k, y1);
    r_k = echo_target(s, t_k + NC_TS, r_k);
#endif
    s->hist[1][Y] = y1;
    s->hist[0][R] = r_k;
    real yh1 = s->hist[1][YH];
    int started = s->started;
    real e1 = s->hist[1][R] - y1;
    /* learning pauses while the error is beyond what the offline model's accuracy can explain; the noise estimate
     * gathers the periods whose error, and the one before, lie within that band */
    int in_band = !(NC_LEARN_BAND > 0 && NC_FABS(e1) > NC_LEARN_BAND * NC_RMSE);
    if (started && in_band && s->in_band_prev) {
        real de = e1 - s->e_last;
        s->noise_ms += ((real)0.5 * de * de - s->noise_ms) / NC_NOISE_TAU;
        s->e_ms += (e1 * e1 - s->e_ms) / NC_NOISE_TAU;
        s->gathered++;
    }
    s->in_band_prev = in_band;
    s->e_last = e1;
    s->e_f += (s->e_last - s->e_f) / NC_NOISE_TAU;
    int learn = NC_ADAPT;
    real noise = NC_SQRT(s->noise_ms);
    /* dead zone: Theorem 4's rate scaled by the share of the low-passed error beyond the noise's band, none */
    /* within; the band in proportion to how white the error is (the noise estimate's square over the error's */
    /* mean square) */
    real white = s->e_ms > 0 ? rmin(s->noise_ms / s->e_ms, (real)1) : (real)0;
    real nf = NC_DEAD_ZONE * noise / NC_SQRT((real)2 * NC_NOISE_TAU);
    real nf2 = nf * nf * NC_POW(white, NC_DZ_WHITENESS), ef2 = s->e_f * s->e_f;
    real zone = nf2 > 0 ? (ef2 > nf2 ? (real)1 - NC_SQRT(nf2 / ef2) : (real)0) : (real)1;
    /* with the dead zone learning waits for the noise estimate's first noise_tau periods */
    int quiet = !in_band || s->hold > 0 || (NC_DEAD_ZONE > 0 && s->gathered < NC_NOISE_TAU);
    if (s->hold > 0) s->hold--;

    /* 1. model update (Theorem 2) and the model switch */
    real e_p = yh1 - y1, yh1_post = yh1;
    if (started && NC_MODEL_SWITCH) update_switch(s, NC_FABS(e_p));
    if (started && learn && NC_ADAPT_MODEL) {
        real *g = GP(s, 1), old[NC_NP], b0;
        real bound = (real)2 / (dot(g, g, NC_NP) + NC_EPS);
        real eta = rmin(NC_ETA_BAR_P, NC_ALPHA_P * bound);
        for (int i = 0; i < NC_NP; i++) { old[i] = s->theta_p[i]; s->theta_p[i] -= eta * e_p * g[i]; }
        real y_post = narx_value_gain(s->theta_p, s->x_prev, NC_IU0, &b0);
        if (NC_B0_GUARD && !(NC_B0_LO * NC_B0_OFF <= b0 * NC_S_U && b0 * NC_S_U <= NC_B0_HI * NC_B0_OFF)) {
            for (int i = 0; i < NC_NP; i++) s->theta_p[i] = old[i];
            s->counts[NC_COUNT_B0_REJECTED]++;
            sig[NC_SIG_B0_REJECTED] = 1;
        } else {
            yh1_post = y_post;
            s->counts[NC_COUNT_MODEL_UPDATES]++;
            if (NC_FABS(y_post - y1) >= NC_FABS(e_p)) { s->counts[NC_COUNT_POST_FAIL_P]++; sig[NC_SIG_POST_FAIL_P] = 1; }
        }
        sig[NC_SIG_ETA_P] = eta;
        sig[NC_SIG_BOUND_P] = bound;
    }

    /* 2. controller update (Theorem 3) */
    real r1 = s->hist[1][R];
    int check_c = started && learn && NC_ADAPT_CONTROLLER && !quiet;
    if (check_c) {
        real e_c = (NC_ERROR_PLANT ? y1 : yh1) - r1, *g = HY(s, 1);
        real bound = (real)2 / (dot(g, g, NC_NC) + NC_EPS);
        real eta = rmin(NC_ETA_BAR_C, NC_ALPHA_C * bound);
        for (int i = 0; i < NC_NC; i++) s->theta_c[i] -= eta * e_c * g[i];
        fuzzy_project(s);
        s->counts[NC_COUNT_CONTROLLER_UPDATES]++;
        sig[NC_SIG_ETA_C] = eta;
        sig[NC_SIG_BOUND_C] = bound;
    }

    /* 3. u_F from the feed-forward and recursive inputs (31) */
    real d[NC_DIM], gd[NC_DIM], gth[NC_NC];
    for (int j = 0; j <= NC_CP; j++) d[j] = s->hist[j][R] * NC_C_SY;
    for (int i = 1; i <= NC_CQ; i++) d[NC_CP + i] = s->hist[i][NC_HIST_APPLIED ? U : UF] * NC_C_SU;
    real u_f = fuzzy_grads(s, d, gd, gth);
    real u_prev_new = check_c ? fuzzy_value(s, s->d_prev) : 0;

    /* 4. predictive term and the switch s */
    real u_x = NC_PREDICTIVE_PI ? NC_KP_X * e1 + s->integral_x + NC_KI_X * NC_TS * e1 : NC_K1 * e1;
    real u_1 = sat(u_f + u_x), u_2 = sat(u_f);
    if (check_c) {
        real x[NC_NIN], before = NC_FABS(yh1_post - r1), hd[NC_NH];
        for (int i = 0; i < NC_NIN; i++) x[i] = s->x_prev[i];
        x[NC_IU0] = sat(u_prev_new + s->sx_prev) * NC_S_U;
        if (NC_FABS(narx_forward(s->theta_p, x, hd) - r1) >= before && before > 0) { s->counts[NC_COUNT_POST_FAIL_C]++; sig[NC_SIG_POST_FAIL_C] = 1; }
    }
    int sw = 1;
    if (NC_SWITCH_S) {
        real xs[NC_NIN], hd[NC_NH];
        regressor(s, u_1, 1, xs);
        real yh_1 = narx_forward(s->theta_p, xs, hd);
        xs[NC_IU0] = u_2 * NC_S_U;
        real yh_2 = narx_forward(s->theta_p, xs, hd);
        sw = NC_FABS(r_k - yh_1) < NC_FABS(r_k - yh_2) ? 1 : 0;
        s->secant_valid = NC_FABS(u_1 - u_2) > (real)1e-9;
        if (s->secant_valid) s->secant = (yh_1 - yh_2) / (u_1 - u_2);
    }
    int winding_up = (u_f + u_x > NC_U_HI && e1 > 0) || (u_f + u_x < NC_U_LO && e1 < 0);
    if (NC_PREDICTIVE_PI && sw && !winding_up) s->integral_x += NC_KI_X * NC_TS * e1;

    /* 5. saturation */
    real u_raw = u_f + sw * u_x, u = sat(u_raw);
    int saturated = u != u_raw;

    /* 6. Theorem 4 */
    real du_dw[NC_NC];
    for (int i = 0; i < NC_NC; i++) {
        real acc = gth[i];
        for (int q = 1; q <= NC_CQ; q++) acc += gd[NC_CP + q] * NC_C_SU * (NC_HIST_APPLIED ? HU(s, q) : HF(s, q))[i];
        du_dw[i] = acc;
    }
    if (NC_THEOREM4 && sw && started && learn) {
        if (quiet) {
            s->counts[NC_COUNT_PAUSED]++;
            s->teaching = 0;
        } else {
            /* keep_backlog: what the integral holds as teaching (re)starts stays with it */
            if (NC_KEEP_BACKLOG && !s->teaching) s->backlog = s->integral_x;
            s->teaching = 1;
            /* through the integral the teaching signal is itself integrated: the bound is 1 / |g|^2, not 2 */
            real teach = NC_TEACH_INTEGRAL ? s->integral_x - s->backlog : u_x;
            real bound = (NC_TEACH_INTEGRAL ? (real)1 : (real)2) / (dot(du_dw, du_dw, NC_NC) + NC_EPS);
            real eta = rmin(NC_ETA_BAR_X, NC_ALPHA_X * zone * bound);
            for (int i = 0; i < NC_NC; i++) s->theta_c[i] += eta * teach * du_dw[i];
            s->counts[NC_COUNT_THEOREM4_UPDATES]++;
        }
    }
    if (started && NC_ADAPT && (NC_THEOREM4 || NC_LEAK > 0 || NC_TRUST > 0)) protect(s);

    /* 7. predict yhat_k (30) and advance the sensitivities */
    s->hist[0][U] = u;
    s->hist[0][UF] = u_f;
    for (int i = 0; i < NC_NC; i++) { HU(s, 0)[i] = saturated ? 0 : du_dw[i]; HF(s, 0)[i] = du_dw[i]; }
    real x[NC_NIN], gx[NC_NIN];
    regressor(s, u, s->switched, x);
    real yh = narx_grads(s->theta_p, x, gx, GP(s, 0));
    real gu[NC_NU];
    for (int j = 0; j < NC_NU; j++) gu[j] = gx[j] * NC_S_U;
    if (NC_JAC_DIFFERENCE && s->secant_valid) gu[NC_IU0] = s->secant;
    for (int i = 0; i < NC_NC; i++) {
        real acc = 0;
        for (int j = 0; j < NC_NU; j++) acc += gu[j] * HU(s, U_LAGS[j])[i];
        HY(s, 0)[i] = acc;
    }
    if (!s->switched) {
        real gy[NC_NY];
        for (int j = 0; j < NC_NY; j++) gy[j] = gx[NC_NU + j] * NC_S_Y;
        for (int i = 0; i < NC_NP; i++) {
            real acc = 0;
            for (int j = 0; j < NC_NY; j++) acc += gy[j] * GP(s, Y_LAGS[j])[i];
            GP(s, 0)[i] += acc;
        }
        for (int i = 0; i < NC_NC; i++) {
            real acc = 0;
            for (int j = 0; j < NC_NY; j++) acc += gy[j] * HY(s, Y_LAGS[j])[i];
            HY(s, 0)[i] += acc;
        }
    }
    s->hist[0][YH] = yh;
    for (int i = 0; i < NC_NIN; i++) s->x_prev[i] = x[i];
    for (int j = 0; j < NC_DIM; j++) s->d_prev[j] = d[j];
    s->sx_prev = sw * u_x;
    s->started = 1;
    s->counts[NC_COUNT_STEPS]++;
    s->counts[NC_COUNT_S_ON] += sw;
    s->counts[NC_COUNT_S_TOGGLES] += sw != s->s_prev;
    s->counts[NC_COUNT_SATURATED] += saturated;
    s->s_prev = sw;
#if NC_ECHO
    yh = echo_output(s, t_k + NC_TS, yh);
#endif
    sig[NC_SIG_U_F] = u_f; sig[NC_SIG_U_X] = u_x; sig[NC_SIG_S] = sw; sig[NC_SIG_YHAT] = yh; sig[NC_SIG_E_MOD] = started ? e_p : 0;
    sig[NC_SIG_B0] = gx[NC_IU0] * NC_S_U;
    sig[NC_SIG_SWITCHED] = s->switched;
    {
        real a = 0, b = 0;
        for (int i = 0; i < NC_NP; i++) a += s->theta_p[i];
        for (int i = 0; i < NC_NC; i++) b += s->theta_c[i];
        sig[NC_SIG_W_P_SUM] = a; sig[NC_SIG_W_C_SUM] = b;
        a = 0;
        for (int i = 0; i < NC_NC; i++) a += (s->theta_c[i] - THETA_C0[i]) * (s->theta_c[i] - THETA_C0[i]);
        sig[NC_SIG_DIST_C] = NC_SQRT(a);
    }
    sig[NC_SIG_NOISE] = noise;
    sig[NC_SIG_LEARNING] = learn && !quiet;
    return u;
}
