/* A learned policy's network in fixed point (ctl_mlp.c). */
#ifndef CTL_MLP_H
#define CTL_MLP_H

#include "ctl_real.h"

void mlp_reset(void);
/* One frame: push the observation (and the base action) into the history, normalise,
 * evaluate the network; the action sent (base + scale * network, or the network's). */
float mlp_step(const float *obs, float base_action);

#endif
