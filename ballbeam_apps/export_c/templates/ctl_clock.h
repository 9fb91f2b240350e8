/* Each Sharp unit's update clock (controllers/sensor_clock.py's UpdateClock), in C.
 *
 * The feasible clocks (u0, P) are convex polygons, one per numbering of the changes, clipped
 * by the strip of each change (Sutherland-Hodgman). Capacities are fixed: CLK_MAX_HYP
 * polygons (the narrowest in P kept, as UpdateClock keeps max_hypotheses) of at most
 * CLK_MAX_VERT vertices; a polygon that would need more is dropped and counted.
 */
#ifndef CTL_CLOCK_H
#define CTL_CLOCK_H

#include "ctl_params.h"
#include "ctl_real.h"

typedef struct {
    uint8_t n;
    ctl_real v[CLK_MAX_VERT][2];
} clk_poly;

typedef struct {
    uint8_t count;
    clk_poly p[CLK_MAX_HYP];
} clk_clock;

extern long clk_restarts, clk_dropped_hyp, clk_dropped_poly;

void clk_reset(clk_clock *c);
void clk_add_change(clk_clock *c, ctl_real a, ctl_real b);
/* The latest update at or before t and the period; returns 0 while not known. */
int clk_last_update(const clk_clock *c, ctl_real t, ctl_real *update, ctl_real *period);

#endif
