/* controllers/sensor_clock.py's UpdateClock (see ctl_clock.h). */
#include "ctl_params.h"
#if CTL_HAS_LQR && LQR_CLOCK
#include <math.h>
#include <string.h>

#include "ctl_clock.h"

long clk_restarts, clk_dropped_hyp, clk_dropped_poly;

/* The polygons a change leaves: room for CLK_MAX_KEPT; beyond it the narrowest in P stay.
 * The narrowest CLK_MAX_HYP of them are kept. One scratch area serves both clocks. */
static clk_poly clk_kept[CLK_MAX_KEPT];
static clk_poly clk_tmp, clk_tmp2;
static ctl_real clk_key[CLK_MAX_KEPT];

void clk_reset(clk_clock *c) { c->count = 0; }

/* Append a vertex; with CLK_DEDUP one within (CLK_DEDUP_U, CLK_DEDUP_P) of the previous is
 * left out (Sutherland-Hodgman leaves near-duplicates that would fill the AVR's room). */
static int clk_emit(clk_poly *out, uint8_t *m, ctl_real u, ctl_real p) {
#if CLK_DEDUP
    if (*m > 0 && fabs(u - out->v[*m - 1][0]) < CLK_DEDUP_U &&
        fabs(p - out->v[*m - 1][1]) < CLK_DEDUP_P)
        return 1;
#endif
    if (*m >= CLK_MAX_VERT) return 0;
    out->v[*m][0] = u;
    out->v[*m][1] = p;
    (*m)++;
    return 1;
}

/* Clip `in` to u0 + k P >= bound (above) or <= bound; 0 if fewer than 3 vertices remain or
 * the result needs more than CLK_MAX_VERT. */
static int clk_clip(const clk_poly *in, clk_poly *out, ctl_real k, ctl_real bound, int above) {
    ctl_real side[CLK_MAX_VERT];
    uint8_t n = in->n, m = 0, i;
    uint8_t inside = 0;
    for (i = 0; i < n; i++) {
        ctl_real s = in->v[i][0] + k * in->v[i][1] - bound;
        side[i] = above ? s : -s;
        if (side[i] >= 0) inside++;
    }
    if (inside == 0) return 0; /* wholly outside */
    if (inside == n) {         /* wholly inside: Sutherland-Hodgman gives it back as it is */
        if (out != in) *out = *in;
        return n >= 3;
    }
    for (i = 0; i < n; i++) {
        uint8_t j = (uint8_t)((i + 1) % n);
        ctl_real sp = side[i], sq = side[j];
        if (sp >= 0) {
            if (!clk_emit(out, &m, in->v[i][0], in->v[i][1])) goto full;
        }
        if ((sp >= 0) != (sq >= 0)) {
            ctl_real f = sp / (sp - sq);
            if (!clk_emit(out, &m, in->v[i][0] + f * (in->v[j][0] - in->v[i][0]),
                          in->v[i][1] + f * (in->v[j][1] - in->v[i][1])))
                goto full;
        }
    }
#if CLK_DEDUP
    if (m > 1 && fabs(out->v[0][0] - out->v[m - 1][0]) < CLK_DEDUP_U &&
        fabs(out->v[0][1] - out->v[m - 1][1]) < CLK_DEDUP_P)
        m--;
#endif
    out->n = m;
    return m >= 3;
full:
    clk_dropped_poly++;
    return 0;
}

static ctl_real clk_period_spread(const clk_poly *p) {
    ctl_real lo = p->v[0][1], hi = p->v[0][1];
    uint8_t i;
    for (i = 1; i < p->n; i++) {
        if (p->v[i][1] < lo) lo = p->v[i][1];
        if (p->v[i][1] > hi) hi = p->v[i][1];
    }
    return hi - lo;
}

static void clk_start(clk_clock *c, ctl_real a, ctl_real b) {
    clk_poly *p = &c->p[0];
    p->n = 4;
    p->v[0][0] = a; p->v[0][1] = CLK_PMIN;
    p->v[1][0] = b; p->v[1][1] = CLK_PMIN;
    p->v[2][0] = b; p->v[2][1] = CLK_PMAX;
    p->v[3][0] = a; p->v[3][1] = CLK_PMAX;
    c->count = 1;
}

void clk_add_change(clk_clock *c, ctl_real a, ctl_real b) {
    uint8_t h, nk = 0;
    if (c->count == 0) {
        clk_start(c, a, b);
        return;
    }
    for (h = 0; h < c->count; h++) {
        const clk_poly *poly = &c->p[h];
        ctl_real lo = 0, hi = 0;
        long k, k0, k1;
        uint8_t i;
        for (i = 0; i < poly->n; i++) {
            ctl_real ra = (a - poly->v[i][0]) / poly->v[i][1];
            ctl_real rb = (b - poly->v[i][0]) / poly->v[i][1];
            if (i == 0 || ra < lo) lo = ra;
            if (i == 0 || rb > hi) hi = rb;
        }
        k0 = (long)floor(lo);
        k1 = (long)floor(hi) + 2;
        for (k = k0; k < k1; k++) {
            if (!clk_clip(poly, &clk_tmp, (ctl_real)k, a + CLK_EDGE, 1)) continue;
            if (!clk_clip(&clk_tmp, &clk_tmp2, (ctl_real)k, b - CLK_EDGE, 0)) continue;
            if (nk < CLK_MAX_KEPT) {
                clk_key[nk] = clk_period_spread(&clk_tmp2);
                clk_kept[nk++] = clk_tmp2;
            } else { /* full: the new one replaces the widest in P if it is narrower */
                uint8_t w = 0, q;
                ctl_real key = clk_period_spread(&clk_tmp2);
                for (q = 1; q < nk; q++)
                    if (clk_key[q] >= clk_key[w]) w = q;
                clk_dropped_hyp++;
                if (key < clk_key[w]) {
                    for (q = w; q + 1 < nk; q++) {
                        clk_kept[q] = clk_kept[q + 1];
                        clk_key[q] = clk_key[q + 1];
                    }
                    clk_kept[nk - 1] = clk_tmp2;
                    clk_key[nk - 1] = key;
                }
            }
        }
    }
    if (nk == 0) { /* no clock explains this change: start again from it */
        clk_restarts++;
        clk_start(c, a, b);
        return;
    }
    if (nk > CLK_MAX_HYP) {
        /* keep the CLK_MAX_HYP narrowest in P, in their order (a stable sort, as Python's) */
        const ctl_real *key = clk_key;
        uint8_t order[CLK_MAX_KEPT], i, j;
        for (i = 0; i < nk; i++) order[i] = i;
        for (i = 1; i < nk; i++) { /* insertion sort: stable */
            uint8_t o = order[i];
            j = i;
            while (j > 0 && key[order[j - 1]] > key[o]) {
                order[j] = order[j - 1];
                j--;
            }
            order[j] = o;
        }
        for (i = 0; i < CLK_MAX_HYP; i++) c->p[i] = clk_kept[order[i]];
        c->count = CLK_MAX_HYP;
        return;
    }
    for (h = 0; h < nk; h++) c->p[h] = clk_kept[h];
    c->count = nk;
}

int clk_last_update(const clk_clock *c, ctl_real t, ctl_real *update, ctl_real *period) {
    ctl_real ulo = 0, uhi = 0, plo = 0, phi = 0, usum = 0, psum = 0;
    int first = 1;
    unsigned total = 0;
    uint8_t h, i;
    if (c->count == 0) return 0;
    for (h = 0; h < c->count; h++) {
        const clk_poly *p = &c->p[h];
        ctl_real mu = 0, mp = 0, k;
        for (i = 0; i < p->n; i++) {
            mu += p->v[i][0];
            mp += p->v[i][1];
        }
        mu /= p->n;
        mp /= p->n;
        k = floor((t - mu) / mp);
        for (i = 0; i < p->n; i++) {
            ctl_real u = p->v[i][0] + k * p->v[i][1], q = p->v[i][1];
            if (first || u < ulo) ulo = u;
            if (first || u > uhi) uhi = u;
            if (first || q < plo) plo = q;
            if (first || q > phi) phi = q;
            first = 0;
            usum += u;
            psum += q;
            total++;
        }
    }
    if (uhi - ulo > CLK_SPREAD || phi - plo > CLK_PSPREAD) return 0;
    *update = usum / total;
    *period = psum / total;
    return 1;
}
#endif
