/* A learned policy in fixed point (filled in when ctl_params.h sets CTL_HAS_MLP). */
#include "ctl_params.h"
#if CTL_HAS_MLP
#include "ctl_mlp.h"
#endif
