/* A learned policy's MLP in fixed point (ballbeam_apps/export_c/params_mlp.py describes the
 * number formats): the observation history, the normalisation, int8 weights in flash. */
#include "ctl_params.h"
#if CTL_HAS_MLP
#include <math.h>
#include <string.h>

#include "ctl_mlp.h"

typedef struct {
    const int8_t *w; /* n_out rows of n_in, flash */
    const float *s;  /* per row: weight scale times the input step, flash */
    const float *b;  /* bias, flash */
    uint8_t n_in, n_out;
} mlp_layer;

static const mlp_layer layers[MLP_N_LAYERS + 1] = MLP_LAYER_TABLE;

static int16_t hist[MLP_N_STACK][MLP_FRAME_DIM];
static uint8_t empty = 1;
static int16_t x[MLP_INPUTS];
static int8_t h[2][MLP_MAX_WIDTH];

void mlp_reset(void) { empty = 1; }

static int16_t sat16(int32_t v) { return v > 32767 ? 32767 : (v < -32767 ? -32767 : (int16_t)v); }

static int16_t frame_q(float v, uint8_t j) {
    float q = (v - CTL_RDF(MLP_FRAME_CENTRE[j])) * CTL_RDF(MLP_FRAME_INV_STEP[j]);
    if (q > 32767.0f) q = 32767.0f;
    if (q < -32767.0f) q = -32767.0f;
    return (int16_t)lroundf(q);
}

static int8_t activate(float pre) {
#if MLP_RELU
    float q = pre / MLP_RELU_STEP;
    if (q <= 0) return 0;
    return q >= 127.0f ? 127 : (int8_t)lroundf(q);
#else
    float t = pre * MLP_TANH_STEPS_PER_UNIT + 128.0f;
    int16_t i = t <= 0 ? 0 : (t >= 255.0f ? 255 : (int16_t)t);
    return CTL_RDB(MLP_TANH[i]);
#endif
}

/* The network's output before clipping. */
static float forward(void) {
    uint8_t l, r, i, cur = 0;
    const mlp_layer *L = &layers[0];
    const int8_t *w = L->w;
    for (r = 0; r < L->n_out; r++) { /* first layer: int16 inputs */
        int32_t acc = 0;
        for (i = 0; i < L->n_in; i++) acc += (int32_t)x[i] * CTL_RDB(*w++);
        h[0][r] = activate((float)acc * CTL_RDF(L->s[r]) + CTL_RDF(L->b[r]));
    }
    for (l = 1; l <= MLP_N_LAYERS; l++) { /* then int8 activations; the last is the head */
        const int8_t *in = h[cur];
        L = &layers[l];
        w = L->w;
        for (r = 0; r < L->n_out; r++) {
            int32_t acc = 0;
            float pre;
            for (i = 0; i < L->n_in; i++) acc += (int16_t)(in[i] * CTL_RDB(*w++));
            pre = (float)acc * CTL_RDF(L->s[r]) + CTL_RDF(L->b[r]);
            if (l == MLP_N_LAYERS) return pre;
            h[cur ^ 1][r] = activate(pre);
        }
        cur ^= 1;
    }
    return 0; /* not reached */
}

float mlp_step(const float *obs, float base_action) {
    uint8_t j, f;
    uint16_t i;
    float a;
    if (!empty) memmove(hist[0], hist[1], sizeof hist - sizeof hist[0]);
    for (j = 0; j < MLP_FRAME_DIM; j++) {
        float v = j < CTL_OBS_DIM ? obs[j] : base_action;
        hist[MLP_N_STACK - 1][j] = frame_q(v, j);
    }
    if (empty) {
        for (f = 0; f + 1 < MLP_N_STACK; f++) memcpy(hist[f], hist[MLP_N_STACK - 1], sizeof hist[0]);
        empty = 0;
    }
    for (i = 0; i < MLP_INPUTS; i++) {
        int32_t v = ((int32_t)(&hist[0][0])[i] * CTL_RDL(MLP_NORM_GAIN[i]) +
                     CTL_RDL(MLP_NORM_OFFSET[i])) >> MLP_NORM_SHIFT;
        x[i] = sat16(v);
    }
    a = forward();
    a = a < MLP_LOW ? MLP_LOW : (a > MLP_HIGH ? MLP_HIGH : a);
#if MLP_RESIDUAL
    a = a < -1.0f ? -1.0f : (a > 1.0f ? 1.0f : a);
    a = base_action + MLP_RESIDUAL_SCALE * a;
    a = a < -1.0f ? -1.0f : (a > 1.0f ? 1.0f : a);
#else
    (void)base_action;
#endif
    return a;
}
#endif
