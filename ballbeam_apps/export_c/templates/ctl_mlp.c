/* A learned policy's MLP in fixed point (ballbeam_apps/export_c/params_mlp.py describes the
 * number formats): the observation history, the normalisation, int8 weights in flash. */
#include "ctl_params.h"
#if CTL_HAS_MLP
#include <math.h>
#include <string.h>

#include "ctl_mlp.h"

typedef struct {
    const int8_t *w; /* n_out rows of n_in, flash */
    const float *s;  /* per row: weight scale x input step, in the activation's units */
    const float *b;  /* per row: bias in the activation's units (the head's: plain) */
    uint8_t n_in, n_out;
} mlp_layer;

static const mlp_layer layers[MLP_N_LAYERS + 1] = MLP_LAYER_TABLE;

static int16_t hist[MLP_N_STACK][MLP_FRAME_DIM];
static uint8_t empty = 1;
#if MLP_INPUT_BITS == 16
static int16_t x[MLP_INPUTS]; /* the normalised inputs (little-endian: low byte first) */
#else
static int8_t x[MLP_INPUTS];
#endif
static int8_t h[2][MLP_MAX_WIDTH];

void mlp_reset(void) { empty = 1; }

static int16_t sat16(int32_t v) { return v > 32767 ? 32767 : (v < -32767 ? -32767 : (int16_t)v); }

static int16_t frame_q(float v, uint8_t j) {
    float q = (v - CTL_RDF(MLP_FRAME_CENTRE[j])) * CTL_RDF(MLP_FRAME_INV_STEP[j]);
    if (q > 32767.0f) q = 32767.0f;
    if (q < -32767.0f) q = -32767.0f;
    return (int16_t)lroundf(q);
}

/* A neuron's output from its sum: the scale and bias are folded offline into the
 * activation's own units (tanh: table steps, offset to the table's middle; ReLU: Q steps). */
static int8_t activate(int32_t acc, float s, float b) {
    float t = (float)acc * s + b;
#if MLP_RELU
    int32_t i = (int32_t)(t + 0.5f); /* rounded (t > -0.5); clamped in integers */
    return i <= 0 ? 0 : (i >= 127 ? 127 : (int8_t)i);
#else
    int32_t i = (int32_t)t; /* the table's step (toward zero: t < 1 gives the first) */
    return CTL_RDB(MLP_TANH[i <= 0 ? 0 : (i >= MLP_TANH_STEPS - 1 ? MLP_TANH_STEPS - 1 : i)]);
#endif
}

/* Dot products of n int8 weights read from flash (advancing *w) with RAM activations:
 * int8 x int8 (dot_ss) and int16 x int8 (dot_16). On the AVR, a loop of
 * ld, lpm, muls/mulsu and a 24-bit add: ~15 cycles a multiply-add (avr-gcc's own loop takes
 * ~60, through its widening multiply routine). The sums fit 24 bits: 255 * 127 * 255. */
#ifdef __AVR__
static int32_t dot_ss(const int8_t *a, const int8_t **w, uint8_t n) {
    uint8_t a0, a1, a2, zero, va, vw;
    const int8_t *pw = *w;
    __asm__ volatile(
        "clr %[a0]\n\tclr %[a1]\n\tclr %[a2]\n\tclr %[z]\n"
        "1:\n\t"
        "ld %[va], %a[pa]+\n\t"
        "lpm %[vw], Z+\n\t"
        "muls %[va], %[vw]\n\t"
        "add %[a0], r0\n\t"
        "adc %[a1], r1\n\t"
        "adc %[a2], %[z]\n\t"
        "sbrc r1, 7\n\t"
        "dec %[a2]\n\t"
        "dec %[n]\n\t"
        "brne 1b\n\t"
        "clr r1\n"
        : [a0] "=&r"(a0), [a1] "=&r"(a1), [a2] "=&r"(a2), [z] "=&r"(zero), [va] "=&a"(va),
          [vw] "=&a"(vw), [pa] "+e"(a), "+z"(pw), [n] "+r"(n)
        :
        : "r0", "memory");
    *w = pw;
    return (int32_t)(((uint32_t)a2 << 16) | ((uint16_t)a1 << 8) | a0) << 8 >> 8;
}

#if MLP_INPUT_BITS == 16
/* int16 inputs (low byte unsigned, high byte signed) times int8 weights: two hardware
 * multiplies an input, one weight read; a 32-bit sum. */
static int32_t dot_16(const int16_t *a, const int8_t **w, uint8_t n) {
    uint8_t a0, a1, a2, a3, zero, lo, hi, vw;
    const int8_t *pw = *w;
    __asm__ volatile(
        "clr %[a0]\n\tclr %[a1]\n\tclr %[a2]\n\tclr %[a3]\n\tclr %[z]\n"
        "1:\n\t"
        "ld %[lo], %a[pa]+\n\t"
        "ld %[hi], %a[pa]+\n\t"
        "lpm %[vw], Z+\n\t"
        "mulsu %[vw], %[lo]\n\t"
        "add %[a0], r0\n\t"
        "adc %[a1], r1\n\t"
        "adc %[a2], %[z]\n\t"
        "adc %[a3], %[z]\n\t"
        "sbrs r1, 7\n\t"
        "rjmp 2f\n\t"
        "subi %[a2], 1\n\t"
        "sbc %[a3], %[z]\n"
        "2:\n\t"
        "muls %[hi], %[vw]\n\t"
        "add %[a1], r0\n\t"
        "adc %[a2], r1\n\t"
        "adc %[a3], %[z]\n\t"
        "sbrc r1, 7\n\t"
        "dec %[a3]\n\t"
        "dec %[n]\n\t"
        "brne 1b\n\t"
        "clr r1\n"
        : [a0] "=&d"(a0), [a1] "=&d"(a1), [a2] "=&d"(a2), [a3] "=&r"(a3), [z] "=&r"(zero),
          [lo] "=&a"(lo), [hi] "=&a"(hi), [vw] "=&a"(vw), [pa] "+e"(a), "+z"(pw), [n] "+r"(n)
        :
        : "r0", "memory");
    *w = pw;
    return (int32_t)(((uint32_t)a3 << 24) | ((uint32_t)a2 << 16) | ((uint16_t)a1 << 8) | a0);
}
#endif
#else
static int32_t dot_ss(const int8_t *a, const int8_t **w, uint8_t n) {
    int32_t acc = 0;
    const int8_t *p = *w;
    while (n--) acc += (int16_t)(*a++ * *p++);
    *w = p;
    return acc;
}

#if MLP_INPUT_BITS == 16
static int32_t dot_16(const int16_t *a, const int8_t **w, uint8_t n) {
    int32_t acc = 0;
    const int8_t *p = *w;
    while (n--) acc += (int32_t)*a++ * *p++;
    *w = p;
    return acc;
}
#endif
#endif

/* The network's output before clipping. */
static float forward(void) {
    uint8_t l, r, cur = 0;
    const mlp_layer *L = &layers[0];
    const int8_t *w = L->w;
    for (r = 0; r < L->n_out; r++) {
        /* first layer: the inputs (int16 or int8) */
#if MLP_INPUT_BITS == 16
        h[0][r] = activate(dot_16(x, &w, L->n_in), CTL_RDF(L->s[r]), CTL_RDF(L->b[r]));
#else
        h[0][r] = activate(dot_ss(x, &w, L->n_in), CTL_RDF(L->s[r]), CTL_RDF(L->b[r]));
#endif
    }
    for (l = 1; l <= MLP_N_LAYERS; l++) { /* then int8 activations; the last is the head */
        const int8_t *in = h[cur];
        L = &layers[l];
        w = L->w;
        for (r = 0; r < L->n_out; r++) {
            int32_t acc = dot_ss(in, &w, L->n_in);
            if (l == MLP_N_LAYERS) return (float)acc * CTL_RDF(L->s[r]) + CTL_RDF(L->b[r]);
            h[cur ^ 1][r] = activate(acc, CTL_RDF(L->s[r]), CTL_RDF(L->b[r]));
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
#if MLP_INPUT_BITS == 16
        x[i] = sat16(v);
#else
        x[i] = (int8_t)(v > 127 ? 127 : (v < -127 ? -127 : v));
#endif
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
