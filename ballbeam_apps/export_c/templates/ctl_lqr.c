/* lqr_fast in C: the estimator (controllers/state_feedback/estimator.py, prediction form,
 * sensor observation, each reading at its own age by the update clocks) and the control law
 * with its reference model, command generator, backlash and dead-band compensators
 * (controllers/state_feedback/bench_controller.py). Same operations in the same order as the
 * Python; the numbers are in ctl_params.h, written by ballbeam export-c. */
#include "ctl_params.h"
#if CTL_HAS_LQR
#include <math.h>
#include <string.h>

#include "ctl_clock.h"
#include "ctl_lqr.h"

#define X_ 0
#define V_ 1
#define TH_S_ 2
#define DELTA_ 3
#define TH_C_ 3
#define OM_C_ 4

static struct {
    uint8_t have_w;
    ctl_real w[LQR_NW];
    ctl_real theta_c, omega_c;
    uint8_t have_zref;
    ctl_real z_ref[5];
    uint8_t have_setpoint;
    ctl_real setpoint_us;
#if LQR_CLOCK
    unsigned long frame;
    uint8_t have_ranges;
    ctl_real ranges_mm[2];
#endif
} s;

#if LQR_CLOCK
static clk_clock clocks[2];
#endif

void lqr_reset(void) {
    memset(&s, 0, sizeof s);
#if LQR_CLOCK
    clk_reset(&clocks[0]);
    clk_reset(&clocks[1]);
#endif
}

static ctl_real clampr(ctl_real v, ctl_real lo, ctl_real hi) {
    /* Python's min(max(v, lo), hi) */
    if (lo > v) v = lo;
    if (hi < v) v = hi;
    return v;
}

#if LQR_CLOCK
/* The fused reading's age at the state time (estimator.py _clocked_age); 0 if unknown. */
static int clocked_age(const float *obs, ctl_real *age) {
    ctl_real ranges[2], ages[2];
    uint8_t known[2], i;
    unsigned long n = s.frame;
    ranges[0] = (ctl_real)obs[0] * (ctl_real)1e3;
    ranges[1] = (ctl_real)obs[1] * (ctl_real)1e3;
    s.frame++;
    for (i = 0; i < 2; i++) {
        ctl_real b = (ctl_real)n * LQR_T + (i ? CLK_WIN1 : CLK_WIN0), u = 0, p = 0;
        if (s.have_ranges && ranges[i] != s.ranges_mm[i]) clk_add_change(&clocks[i], b - LQR_T, b);
        known[i] = (uint8_t)clk_last_update(&clocks[i], b, &u, &p);
        if (known[i]) {
            ctl_real content = u - p + CLK_BURST * p;
            ages[i] = (ctl_real)(n + 1) * LQR_T - content;
        }
    }
    s.have_ranges = 1;
    s.ranges_mm[0] = ranges[0];
    s.ranges_mm[1] = ranges[1];
    if (ranges[0] > SET_RANGE_MM && ranges[1] > SET_RANGE_MM) {
        ctl_real wl = (MAX_RANGE_MM - ranges[0]) / (2 * MAX_RANGE_MM - ranges[0] - ranges[1]);
        if (!known[0] || !known[1]) return 0;
        /* sum(weight * age) starts from the int 0 */
        *age = ((ctl_real)0 + wl * ages[0]) + ((ctl_real)1 - wl) * ages[1];
        return 1;
    }
    i = (ranges[0] < ranges[1]) ? 0 : 1;
    if (!known[i]) return 0;
    *age = (ctl_real)0 + (ctl_real)1 * ages[i];
    return 1;
}
#endif

/* w <- Phi_a w + Gamma_a theta (+ L (y - C_a w_old) when corrected) */
static void predict_state(ctl_real theta, int correct, ctl_real y) {
    ctl_real nw[LQR_NW], innov = 0;
    uint8_t i, j;
    if (correct) {
        ctl_real cw = 0;
        for (j = 0; j < LQR_NW; j++) cw += CTL_RDF(LQR_C_A[j]) * s.w[j];
        innov = y - cw;
    }
    for (i = 0; i < LQR_NW; i++) {
        ctl_real acc = 0;
        for (j = 0; j < LQR_NW; j++) acc += CTL_RDF(LQR_PHI_A[i][j]) * s.w[j];
        nw[i] = acc + CTL_RDF(LQR_GAMMA_A[i]) * theta;
        if (correct) nw[i] = nw[i] + CTL_RDF(LQR_L[i]) * innov;
    }
    memcpy(s.w, nw, sizeof nw);
}

/* estimator.update(obs, theta): returns 0 while no valid reading has arrived. */
static int observe(const float *obs, ctl_real theta) {
    int valid = !(obs[3] < 0.5f);
    ctl_real y = valid ? (ctl_real)obs[2] : 0;
#if LQR_CLOCK
    ctl_real age;
    int age_known = clocked_age(obs, &age);
    if (valid && s.have_w && age_known) {
        ctl_real vel = s.w[V_] + LQR_KAPPA * (theta - s.w[TH_S_]) / LQR_TAU;
        y = y + vel * (age - LQR_D * LQR_T);
    }
#endif
    if (!s.have_w) {
        uint8_t i;
        if (!valid) return 0;
        memset(s.w, 0, sizeof s.w);
        s.w[X_] = y;
        s.w[TH_S_] = theta;
        for (i = 4; i < LQR_NW; i++) s.w[i] = y;
        s.have_w = 1;
        predict_state(theta, 0, 0);
        return 1;
    }
    predict_state(theta, valid, y);
    return 1;
}

/* One frame of the command generator (bench_controller.py _generator). */
static void generator(ctl_real theta, ctl_real omega, ctl_real u, ctl_real angle_max,
                      ctl_real *theta_new, ctl_real *omega_new, ctl_real *u_out) {
    ctl_real om, th;
    u = clampr(u, -LQR_ACCEL_MAX, LQR_ACCEL_MAX);
    om = clampr(omega + LQR_T * u, -LQR_RATE_MAX, LQR_RATE_MAX);
    th = theta + (ctl_real)0.5 * LQR_T * (omega + om);
    if (fabs(th) > angle_max) {
        th = (th < 0 || (th == 0 && signbit(th))) ? -angle_max : angle_max;
        om = 0;
    }
    *theta_new = th;
    *omega_new = om;
    *u_out = u;
}

#if LQR_HAS_KREF
/* The reference model's step (bench_controller.py _reference_step); returns u_applied. */
static ctl_real reference_step(ctl_real r, ctl_real theta_ss) {
    ctl_real z_ss[5], u = 0, th, om, ud, p[3];
    uint8_t i, j;
    z_ss[0] = r; z_ss[1] = 0; z_ss[2] = theta_ss; z_ss[3] = theta_ss; z_ss[4] = 0;
    for (j = 0; j < 5; j++) u += CTL_RDF(LQR_KREF[j]) * (s.z_ref[j] - z_ss[j]);
    u = -u;
    generator(s.z_ref[TH_C_], s.z_ref[OM_C_], u, LQR_REF_ANGLE, &th, &om, &ud);
    ud = (om - s.z_ref[OM_C_]) / LQR_T;
    for (i = 0; i < 3; i++) {
        ctl_real acc = 0;
        for (j = 0; j < 3; j++) acc += CTL_RDF(LQR_PHI_P[i][j]) * (s.z_ref[j] - z_ss[j]);
        p[i] = acc + CTL_RDF(LQR_GAMMA_P[i]) * (th - theta_ss) + z_ss[i];
    }
    s.z_ref[0] = p[0]; s.z_ref[1] = p[1]; s.z_ref[2] = p[2];
    s.z_ref[3] = th; s.z_ref[4] = om;
    return ud;
}
#endif

#if LQR_DEADBAND
static ctl_real pulse_us(ctl_real theta) {
    ctl_real offset = SERVO_US_PER_DEG * (theta * LQR_RAD_TO_DEG);
#if SERVO_PULSE_RES
    ctl_real ticks = offset / SERVO_TICK_US;
    offset = trunc(ticks + copysign((ctl_real)1e-3, ticks)) * SERVO_TICK_US;
#endif
    return SERVO_LEVEL_US + offset;
}

static ctl_real deadband_compensate(ctl_real theta) {
    ctl_real held = s.have_setpoint ? s.setpoint_us : SERVO_LEVEL_US;
    ctl_real pulse = pulse_us(theta), half = (ctl_real)0.5 * SERVO_DEADBAND_US;
    ctl_real change = pulse - held;
    if (fabs(change) > half) {
        s.setpoint_us = pulse;
        s.have_setpoint = 1;
    } else if (fabs(change) >= LQR_PUSH * half) {
#if SERVO_PULSE_RES
        ctl_real step = half + SERVO_TICK_US;
#else
        ctl_real step = half + (ctl_real)1e-3 * half;
#endif
        s.setpoint_us = held + copysign(step, change);
        s.have_setpoint = 1;
        theta = ((s.setpoint_us - SERVO_LEVEL_US) / SERVO_US_PER_DEG) * LQR_DEG_TO_RAD;
    }
    return theta;
}
#endif

float lqr_step(const float *obs, ctl_real r) {
    ctl_real theta_ss, z_hat[5], z_target[5], u_ff = 0, u = 0, theta, omega, x_lead, comp = 0;
    ctl_real sent;
    uint8_t j;
    if (!observe(obs, s.theta_c)) return 0.0f; /* nothing known yet: hold the beam level */
    theta_ss = -s.w[DELTA_] - LQR_DROOP * r;
    z_hat[0] = s.w[X_]; z_hat[1] = s.w[V_]; z_hat[2] = s.w[TH_S_];
    z_hat[3] = s.theta_c; z_hat[4] = s.omega_c;
#if LQR_HAS_KREF
    if (!s.have_zref) {
        memcpy(s.z_ref, z_hat, sizeof z_hat);
        s.have_zref = 1;
    }
    memcpy(z_target, s.z_ref, sizeof z_target);
    u_ff = reference_step(r, theta_ss);
#else
    z_target[0] = r; z_target[1] = 0; z_target[2] = theta_ss; z_target[3] = theta_ss;
    z_target[4] = 0;
#endif
    for (j = 0; j < 5; j++) u += CTL_RDF(LQR_K[j]) * (z_hat[j] - z_target[j]);
    u = u_ff - u;
    generator(s.theta_c, s.omega_c, u, LQR_THETA_MAX, &theta, &omega, &u);
#if LQR_BACKLASH_ON
    x_lead = s.w[X_] + LQR_TAU * s.w[V_] - u / LQR_BALL_TORQUE_GAIN;
    comp = -LQR_BACKLASH * clampr(x_lead / LQR_BACKLASH_BAND, -1, 1);
#else
    (void)x_lead;
#endif
    sent = clampr(theta + comp, -LQR_COMMAND_LIMIT, LQR_COMMAND_LIMIT);
#if LQR_DEADBAND
    sent = deadband_compensate(sent);
#endif
    s.theta_c = theta;
    s.omega_c = omega;
    return (float)(sent / LQR_COMMAND_LIMIT);
}
#endif
