/* lqr_fast (controllers/state_feedback: BenchStateFeedback with tuning="fast"), in C. */
#ifndef CTL_LQR_H
#define CTL_LQR_H

#include "ctl_real.h"

void lqr_reset(void);
/* One frame: the action in [-1, 1] (float32, as the Python controller returns it). */
float lqr_step(const float *obs, ctl_real x_ref);

#endif
