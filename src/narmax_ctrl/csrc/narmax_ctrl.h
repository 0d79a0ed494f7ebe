/* narmax_ctrl: the adaptive Case 3 controller (two-stage neural-fuzzy predictive control), exported by
 * narmax-ctrl. C99, no dynamic memory, nothing from libc beyond math.h.
 *
 *   narmax_ctrl_state s;            all state: put it in static memory
 *   narmax_ctrl_init(&s);           once, before the first period
 *   u = narmax_ctrl_step(&s, r, y); every period Ts: r = target of the next output sample,
 *                                   y = the output measured now; returns the input to hold until the next call
 */
#ifndef NARMAX_CTRL_H
#define NARMAX_CTRL_H
#include <stddef.h>

#include "narmax_ctrl_config.h"  /* generated: sizes, options, settings, signal slots */

/* event counters in narmax_ctrl_state.counts */
enum {
    NC_COUNT_STEPS,
    NC_COUNT_MODEL_UPDATES,
    NC_COUNT_POST_FAIL_P,
    NC_COUNT_CONTROLLER_UPDATES,
    NC_COUNT_POST_FAIL_C,
    NC_COUNT_B0_REJECTED,
    NC_COUNT_SWITCHES,
    NC_COUNT_S_ON,
    NC_COUNT_S_TOGGLES,
    NC_COUNT_SATURATED,
    NC_COUNT_PAUSED,
    NC_COUNT_TRUST_PROJECTIONS,
    NC_COUNT_REFERENCE_JUMPS,
    NC_COUNT_THEOREM4_UPDATES,
    NC_NCOUNTS
};

typedef struct {
    real theta_p[NC_NP];                 /* plant model weights (adapted online) */
    real theta_c[NC_NC];                 /* fuzzy controller weights (adapted online) */
    real inv_sig[NC_NR * NC_NM], sigmoid[NC_NR * NC_NM];
    real hist[NC_L + 1][5];              /* lag i: applied u, u_F, measured y, predicted y, reference */
    real sens[NC_L + 1][NC_NP + 3 * NC_NC];  /* d yhat/dW_P, d u/dW_C, d u_F/dW_C, d yhat/dW_C per lag */
    real x_prev[NC_NIN], d_prev[NC_DIM];
    real secant, integral_x, sx_prev;
    real backlog;                        /* the integral's part Theorem 4 does not teach (keep_backlog) */
    int teaching;                        /* Theorem 4 taught in its last period (not paused) */
    int started, secant_valid, switched, good_steps;
    long counts[NC_NCOUNTS];             /* event counters, named by the enum above */
    real noise_ms, e_last, e_f;          /* the noise estimate and the low-passed error */
    real e_ms;                           /* the error's mean square over the noise estimate's periods */
    long gathered;                       /* the periods the noise estimate has gathered */
    int in_band_prev;                    /* the last period's error was within the learning band */
    real r_raw, dr_raw, shift;           /* the last reference given, its last change, what the soft start holds back */
    long hold;                           /* periods of the learning hold after a reference jump still to go */
    int s_prev;
    real sig[NC_NSIG];                       /* the signals of the last step, as in the Python loop */
    real set[NC_NSET];                   /* the numeric online settings (see the defines above) */
#if NC_ECHO
    real echo_h[NC_ECHO_N];              /* the plant's echo (model.echo): the outputs measured at t_k - i Ts */
    long k;                              /* periods since init: t_k = k Ts, the delay schedule's time */
#endif
} narmax_ctrl_state;

void narmax_ctrl_init(narmax_ctrl_state *s);
real narmax_ctrl_step(narmax_ctrl_state *s, real r_k, real y_km1);
size_t narmax_ctrl_state_size(void);
real *narmax_ctrl_signals(narmax_ctrl_state *s);
long *narmax_ctrl_counts(narmax_ctrl_state *s);  /* the event counters (the enum above) */
void narmax_ctrl_set(narmax_ctrl_state *s, int index, real value);  /* after init, before the first step */

#endif
