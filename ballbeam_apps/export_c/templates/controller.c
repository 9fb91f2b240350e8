/* The exported controller's entry points (controller.h): the base controller and, for a
 * learned policy, its network (ctl_mlp.c). Which parts are in is set by ctl_params.h. */
#include "controller.h"

#include "ctl_clock.h"
#include "ctl_params.h"
#if CTL_HAS_LQR
#include "ctl_lqr.h"
#endif
#if CTL_HAS_MLP
#include "ctl_mlp.h"
#endif

void ctl_reset(void) {
#if CTL_HAS_LQR
    lqr_reset();
#endif
#if CTL_HAS_MLP
    mlp_reset();
#endif
}

float ctl_step(const float *obs, ctl_real x_ref) {
#if CTL_HAS_LQR && CTL_HAS_MLP
    return mlp_step(obs, lqr_step(obs, x_ref));
#elif CTL_HAS_LQR
    return lqr_step(obs, x_ref);
#else
    (void)x_ref;
    return mlp_step(obs, 0.0f);
#endif
}

long ctl_diag(int which) {
#if CTL_HAS_LQR && LQR_CLOCK
    if (which == 0) return clk_restarts;
    if (which == 1) return clk_dropped_hyp;
    if (which == 2) return clk_dropped_poly;
#endif
    (void)which;
    return 0;
}

int ctl_obs_dim(void) { return CTL_OBS_DIM; }

int ctl_real_size(void) { return (int)sizeof(ctl_real); }
