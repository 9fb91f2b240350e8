/* The exported controller: one call per 20 ms frame (ballbeam export-c).
 *
 * obs: the environment's sensor observation, CTL_OBS_DIM floats (obs_mode="sensor"): left and
 * right distance (m), the fused position (m, 0 if invalid), validity (1/0), the reference
 * (m) and the previous action. x_ref: the reference the action is for (m). Returns the
 * action in [-1, 1]: the commanded beam angle as a fraction of CTL_COMMAND_LIMIT rad.
 */
#ifndef CONTROLLER_H
#define CONTROLLER_H

#include "ctl_real.h"

#ifdef __cplusplus
extern "C" {
#endif

void ctl_reset(void);
float ctl_step(const float *obs, ctl_real x_ref);
/* Diagnostics: [0] clock restarts, [1] clock hypotheses dropped for lack of room,
 * [2] clock polygons dropped for lack of vertices. */
long ctl_diag(int which);
int ctl_obs_dim(void);
int ctl_real_size(void);

#ifdef __cplusplus
}
#endif
#endif
