/* A learned policy's MLP in integers (ballbeam_apps/export_c/params_mlp.py describes the
 * number formats): the history as int16 counts, the normalisation folded into the first
 * layer, int16 weights (the first layer) and int8 (after it) in flash, stored offset to
 * unsigned, table indices in fixed point. */
#include "ctl_params.h"
#if CTL_HAS_MLP
#include <math.h>
#include <string.h>

#include "ctl_mlp.h"

typedef struct {
    const uint8_t *w;  /* n_out rows of n_in weights + 128 (layer 0: uint16, + 32768), flash */
    const int32_t *c;  /* per row: the sum's constant (bias, offsets' cross terms) */
    const uint8_t *sh; /* per row (hidden layers): the sum's shift ... */
    const uint16_t *m; /* ... and the multiplier to table (ReLU) steps, 2^-16 */
    uint8_t n_in, n_out;
} mlp_layer;

static const mlp_layer layers[MLP_N_LAYERS + 1] = MLP_LAYER_TABLE;

static int16_t hist[MLP_N_STACK][MLP_FRAME_DIM];
static uint8_t empty = 1;
static uint16_t x[MLP_INPUTS];      /* clamped counts + 32768 (little-endian: low byte first) */
static uint8_t h[2][MLP_MAX_WIDTH]; /* activations in Q7 + 128 */

void mlp_reset(void) { empty = 1; }

static int16_t frame_q(float v, uint8_t j) {
    float q = (v - CTL_RDF(MLP_FRAME_CENTRE[j])) * CTL_RDF(MLP_FRAME_INV_STEP[j]);
    if (q > 32767.0f) q = 32767.0f;
    if (q < -32767.0f) q = -32767.0f;
    return (int16_t)lroundf(q);
}

/* Dot products of n unsigned weights read from flash (advancing *w) with RAM inputs:
 * uint16 by uint16 (dot_w16: Σ w x / 256, each product's four byte products kept in three
 * sums of 24, 24 and 16 bits, the lowest's low byte dropped) and uint8 by uint8 (dot_8). On
 * the AVR a loop of ld, lpm, mul and adds, two multiply-adds a turn: ~31 cycles a
 * multiply-add for dot_w16, ~11 for dot_8. */
#ifdef __AVR__
#define MACW                                                                                \
    "ld %[xl], %a[pa]+\n\tld %[xh], %a[pa]+\n\tlpm %[wl], Z+\n\tlpm %[wh], Z+\n\t"            \
    "mul %[wh], %[xh]\n\tadd %[h0], r0\n\tadc %[h1], r1\n\tadc %[h2], %[z]\n\t"             \
    "mul %[wl], %[xh]\n\tadd %[m0], r0\n\tadc %[m1], r1\n\tadc %[m2], %[z]\n\t"             \
    "mul %[wh], %[xl]\n\tadd %[m0], r0\n\tadc %[m1], r1\n\tadc %[m2], %[z]\n\t"             \
    "mul %[wl], %[xl]\n\tadd %[l0], r1\n\tadc %[l1], %[z]\n\t"
static uint32_t dot_w16(const uint16_t *a, const uint16_t **w, uint8_t n) {
    uint8_t h0, h1, h2, m0, m1, m2, l0, l1, zero, xl, xh, wl, wh;
    const uint16_t *pw = *w;
    __asm__ volatile(
        "clr %[h0]\n\tclr %[h1]\n\tclr %[h2]\n\tclr %[m0]\n\tclr %[m1]\n\tclr %[m2]\n\t"
        "clr %[l0]\n\tclr %[l1]\n\tclr %[z]\n\t"
        "lsr %[n]\n\t"
        "brcc 2f\n\t" MACW
        "2:\n\t"
        "tst %[n]\n\t"
        "breq 3f\n"
        "1:\n\t" MACW MACW
        "dec %[n]\n\t"
        "brne 1b\n"
        "3:\n\t"
        "clr r1\n"
        : [h0] "=&r"(h0), [h1] "=&r"(h1), [h2] "=&r"(h2), [m0] "=&r"(m0), [m1] "=&r"(m1),
          [m2] "=&r"(m2), [l0] "=&r"(l0), [l1] "=&r"(l1), [z] "=&r"(zero), [xl] "=&r"(xl),
          [xh] "=&r"(xh), [wl] "=&r"(wl), [wh] "=&r"(wh), [pa] "+e"(a), "+z"(pw), [n] "+r"(n)
        :
        : "r0", "memory");
    *w = pw;
    return ((((uint32_t)h2 << 16) | ((uint16_t)h1 << 8) | h0) << 8) +
           (((uint32_t)m2 << 16) | ((uint16_t)m1 << 8) | m0) + (((uint16_t)l1 << 8) | l0);
}

#define MAC8                                                                                \
    "ld %[va], %a[pa]+\n\tlpm %[vw], Z+\n\t"                                                \
    "mul %[va], %[vw]\n\tadd %[a0], r0\n\tadc %[a1], r1\n\tadc %[a2], %[z]\n\t"
static uint32_t dot_8(const uint8_t *a, const uint8_t **w, uint8_t n) {
    uint8_t a0, a1, a2, zero, va, vw;
    const uint8_t *pw = *w;
    __asm__ volatile(
        "clr %[a0]\n\tclr %[a1]\n\tclr %[a2]\n\tclr %[z]\n\t"
        "lsr %[n]\n\t"
        "brcc 2f\n\t" MAC8
        "2:\n\t"
        "tst %[n]\n\t"
        "breq 3f\n"
        "1:\n\t" MAC8 MAC8
        "dec %[n]\n\t"
        "brne 1b\n"
        "3:\n\t"
        "clr r1\n"
        : [a0] "=&r"(a0), [a1] "=&r"(a1), [a2] "=&r"(a2), [z] "=&r"(zero), [va] "=&r"(va),
          [vw] "=&r"(vw), [pa] "+e"(a), "+z"(pw), [n] "+r"(n)
        :
        : "r0", "memory");
    *w = pw;
    return ((uint32_t)a2 << 16) | ((uint16_t)a1 << 8) | a0;
}
#else
static uint32_t dot_w16(const uint16_t *a, const uint16_t **w, uint8_t n) {
    uint32_t acc = 0;
    const uint16_t *p = *w;
    while (n--) acc += ((uint32_t)*a++ * *p++) >> 8; /* what the AVR's byte sums give */
    *w = p;
    return acc;
}

static uint32_t dot_8(const uint8_t *a, const uint8_t **w, uint8_t n) {
    uint32_t acc = 0;
    const uint8_t *p = *w;
    while (n--) acc += (uint32_t)(*a++ * *p++);
    *w = p;
    return acc;
}
#endif

/* A hidden neuron's output (Q7 + 128) from its signed sum with the row's constant. */
static uint8_t activate(int32_t acc, uint8_t shift, uint16_t m) {
    int32_t v = acc >> shift;
    int16_t t;
    if (v > 32767) v = 32767;
    if (v < -32767) v = -32767;
    t = (int16_t)(((int32_t)(int16_t)v * m) >> 16);
#if MLP_RELU
    return (uint8_t)(128 + (t <= 0 ? 0 : (t >= 127 ? 127 : t)));
#else
    t += MLP_TANH_STEPS / 2;
    return CTL_RDU8(MLP_TANH[t <= 0 ? 0 : (t >= MLP_TANH_STEPS - 1 ? MLP_TANH_STEPS - 1 : t)]);
#endif
}

/* The network's output before clipping. The sums are unsigned; 128 times the sum of the
 * inputs (the weights' offset, over 256 in the first layer) comes off each row's, modulo
 * 2^32. */
static float forward(void) {
    uint8_t l, r, cur = 0;
    uint16_t i;
    uint32_t total = 0;
    const mlp_layer *L = &layers[0];
    const uint16_t *w0 = (const uint16_t *)L->w;
    const uint8_t *w;
    for (i = 0; i < MLP_INPUTS; i++) total += x[i];
    total <<= 7;
    for (r = 0; r < L->n_out; r++) {
        int32_t acc = (int32_t)(dot_w16(x, &w0, L->n_in) - total + (uint32_t)CTL_RDL(L->c[r]));
        h[0][r] = activate(acc, CTL_RDU8(L->sh[r]), CTL_RDU16(L->m[r]));
    }
    for (l = 1; l <= MLP_N_LAYERS; l++) { /* then the activations; the last is the head */
        const uint8_t *in = h[cur];
        L = &layers[l];
        w = L->w;
        total = 0;
        for (r = 0; r < L->n_in; r++) total += in[r];
        total <<= 7;
        for (r = 0; r < L->n_out; r++) {
            int32_t acc = (int32_t)(dot_8(in, &w, L->n_in) - total + (uint32_t)CTL_RDL(L->c[r]));
            if (l == MLP_N_LAYERS) return (float)acc * MLP_HEAD_SCALE + MLP_HEAD_BIAS;
            h[cur ^ 1][r] = activate(acc, CTL_RDU8(L->sh[r]), CTL_RDU16(L->m[r]));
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
    for (i = 0; i < MLP_INPUTS; i++) { /* where normalisation clips: the position's bounds */
        int16_t q = (&hist[0][0])[i], lo = CTL_RDW(MLP_X_LO[i]), hi = CTL_RDW(MLP_X_HI[i]);
        x[i] = (uint16_t)(q < lo ? lo : (q > hi ? hi : q)) ^ 0x8000u;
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
