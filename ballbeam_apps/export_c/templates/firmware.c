/* The bench's firmware (Côrte Real (2021), Appendix A; "line N" is a line of its listing),
 * ported from the Arduino core to avr-libc, with the exported controller (ctl_step) in place
 * of its moving average, estimator, predictor, PD and compensators (lines 250-299).
 *
 * Kept from the listing: Timer1's 20 ms fast PWM on OC1A (lines 137-143), the free-running
 * ADC and its two 36-sample windows (lines 121-124, 177-184), the mode filter (186-199), the
 * calibration mapping with its inverse levels and zone steps (126-133, 201-212), the validity
 * test and counter (214-231), the handover/fusion (233-248), the reference generator (148-173),
 * the pulse (303-304) and the report line (308-317), paced by Timer1's overflow (line 322).
 * The controller runs once control has engaged (validLimit valid cycles, line 226); an invalid
 * reading then reaches it as such (obs[3] = 0), as in the simulator, instead of dropping
 * control for another validLimit cycles. The serial command interpreter (lines 320-588) tunes
 * the PD, which is not here; only `report` is kept.
 */
#include <avr/io.h>
#include <math.h>
#include <stdint.h>

#include "controller.h"
#include "ctl_params.h"

#define MAP_LEVELS 14
static const int16_t range_level[MAP_LEVELS] = FW_RANGE_LEVEL;          /* lines 37-38 */
static const uint8_t volt_level[2][MAP_LEVELS] = FW_VOLT_LEVEL;          /* lines 39-41 */
static float inv_level[MAP_LEVELS], step_zone[2][MAP_LEVELS - 1], range_mm[2];

static int wave = FW_WAVE;                                               /* line 20 */
static unsigned long Tr = FW_TR_US, tr;                                  /* lines 21-23 */
static float tf, xr = FW_XR, peak = FW_PEAK;                             /* lines 24-27 */
static int valid_count = -1;                                             /* line 50 */
static uint8_t control, report;                                          /* lines 76, 108 */
static float last_action;

static void uart_init(void) { /* Serial.begin(115200), line 117: U2X, UBRR = 16 */
    UCSR0A = 1 << U2X0;
    UBRR0 = 16;
    UCSR0B = (1 << TXEN0) | (1 << RXEN0);
    UCSR0C = (1 << UCSZ01) | (1 << UCSZ00);
}

static void uart_put(char c) {
    while (!(UCSR0A & (1 << UDRE0))) {
    }
    UDR0 = c;
}

static void print_long(long v) {
    char buf[11];
    uint8_t n = 0;
    unsigned long u = v < 0 ? -(unsigned long)v : (unsigned long)v;
    if (v < 0) uart_put('-');
    do {
        buf[n++] = (char)('0' + u % 10);
        u /= 10;
    } while (u);
    while (n) uart_put(buf[--n]);
}

static void print_float(float v, uint8_t digits) { /* Print::printFloat */
    float rounding = 0.5f;
    uint8_t i;
    unsigned long ip;
    if (v < 0) {
        uart_put('-');
        v = -v;
    }
    for (i = 0; i < digits; i++) rounding /= 10.0f;
    v += rounding;
    ip = (unsigned long)v;
    print_long((long)ip);
    v -= (float)ip;
    if (digits) uart_put('.');
    for (i = 0; i < digits; i++) {
        uint8_t d;
        v *= 10.0f;
        d = (uint8_t)v;
        uart_put((char)('0' + d));
        v -= d;
    }
}

static void setup(void) {
    uint8_t i, j;
    uart_init();
    DIDR0 = (1 << ADC0D) | (1 << ADC1D);                               /* lines 121-124 */
    ADMUX = (1 << REFS0) | (1 << ADLAR);
    ADCSRA = (1 << ADPS2) | (1 << ADPS1) | (1 << ADPS0);
    ADCSRB = 0; /* free running */
    ADCSRA |= (1 << ADEN) | (1 << ADSC) | (1 << ADIF) | (1 << ADATE);
    for (i = 0; i < 2; i++)                                            /* lines 128-133 */
        for (j = 0; j < MAP_LEVELS; j++) {
            inv_level[j] = (float)1 / range_level[j];
            if (j > 0)
                step_zone[i][j - 1] = (inv_level[j] - inv_level[j - 1]) /
                                      (volt_level[i][j] - volt_level[i][j - 1]);
        }
    DDRB = 1 << DDB1;                                                  /* lines 137-143 */
    PORTB = (uint8_t)~(1 << DDB1);
    ICR1 = 39999;
    OCR1A = FW_SERVO_OFFSET;
    TCCR1A = (1 << COM1A1) | (1 << WGM11);
    TCCR1B = (1 << WGM13) | (1 << WGM12) | (1 << CS11);
    TIMSK1 = 0;
}

static void reference(void) { /* lines 150-173 */
    tr += FW_T * 1e6f;
    if (tr >= Tr) tr -= Tr;
    tf = (float)tr / Tr;
    switch (wave) {
    case 1: xr = sin(2 * FW_PI * tf) * peak; break;
    case 2: xr = tf < 0.5f ? peak : -peak; break;
    case 3: xr = tf < 0.5f ? (4 * tf - 1) * peak : (3 - 4 * tf) * peak; break;
    case 4: xr = (2 * tf - 1) * peak; break;
    }
}

static uint8_t window_mode(uint8_t i) { /* lines 177-199: one channel's window and its mode */
    uint8_t data[36], mode_count = 0, mode_value = 0, j, k;
    for (j = 0; j < 36; j++) {
        ADCSRA |= (1 << ADIF);
        while (!(ADCSRA & (1 << ADIF))) {
        }
        data[j] = ADCH;
    }
    ADMUX = (1 << REFS0) | (1 << ADLAR) | (1 - i);
    for (j = 0; j < 36; j++) {
        uint8_t count = 0;
        for (k = 0; k < 36; k++)
            if (data[j] == data[k]) count++;
        if (count > mode_count) {
            mode_count = count;
            mode_value = data[j];
        }
    }
    return mode_value;
}

static void map_range(uint8_t i, uint8_t code) { /* lines 203-211 */
    uint8_t j;
    if (code >= volt_level[i][MAP_LEVELS - 1])
        range_mm[i] = FW_MIN_RANGE;
    else if (code < volt_level[i][0])
        range_mm[i] = FW_MAX_RANGE;
    else
        for (j = 0; j < MAP_LEVELS - 1; j++)
            if (code >= volt_level[i][j] && code < volt_level[i][j + 1])
                range_mm[i] = 1 / ((code - volt_level[i][j]) * step_zone[i][j] + inv_level[j]);
}

static float position(void) { /* lines 235-248 */
    float xt = 0;
    uint8_t i;
    if (valid_count <= 0) return 0;
    if (range_mm[0] > FW_SET_RANGE && range_mm[1] > FW_SET_RANGE) {
        for (i = 0; i < 2; i++) {
            float weight = (FW_MAX_RANGE - range_mm[i]) /
                           (2 * FW_MAX_RANGE - range_mm[0] - range_mm[1]);
            xt += 2 * (0.5f - i) * (range_mm[i] - FW_MID_RANGE) * weight / 1e3f;
        }
    } else if (range_mm[0] < range_mm[1]) {
        xt = (range_mm[0] - FW_MID_RANGE) / 1e3f;
    } else {
        xt = (FW_MID_RANGE - range_mm[1]) / 1e3f;
    }
    return xt;
}

/* The action's pulse: level + 10 us/deg theta, truncated to Timer1 ticks (the simulator's). */
static int16_t pulse_ticks(float action) {
    float ticks = SERVO_US_PER_DEG * (action * FW_COMMAND_LIMIT_DEG) / SERVO_TICK_US;
    return (int16_t)trunc(ticks + copysign(1e-3f, ticks));
}

static void loop(void) {
    float obs[CTL_OBS_DIM], xt;
    uint8_t i, valid;
    reference();
    for (i = 0; i < 2; i++) map_range(i, window_mode(i));
    valid = !((range_mm[0] == FW_MIN_RANGE) || (range_mm[1] == FW_MIN_RANGE) || /* 216-219 */
              ((range_mm[0] <= FW_SET_RANGE) && (range_mm[1] <= FW_SET_RANGE)) ||
              ((range_mm[0] == FW_MAX_RANGE) && (range_mm[1] == FW_MAX_RANGE)));
    if (!valid) {
        valid_count = 0;
    } else {
        if (valid_count < FW_VALID_LIMIT) valid_count++;
        if (valid_count == FW_VALID_LIMIT && !control) {
            control = 1;
            report = 1;
            tr = 0;
            ctl_reset();
            last_action = 0;
        }
    }
    xt = valid ? position() : 0;
    if (control) {
        int16_t ticks;
        obs[0] = range_mm[0] / 1e3f;
        obs[1] = range_mm[1] / 1e3f;
        obs[2] = xt;
        obs[3] = valid ? 1.0f : 0.0f;
        obs[4] = xr;
        obs[5] = last_action;
        last_action = ctl_step(obs, xr);
        ticks = pulse_ticks(last_action);
        OCR1A = (uint16_t)(FW_SERVO_OFFSET + ticks);                    /* line 304 */
        if (report) {                                                   /* lines 308-317 */
            print_float(xr * 1e3f, 0); uart_put(' ');
            print_float(xt * 1e3f, 2); uart_put(' ');
            print_long(225); uart_put(' ');
            print_long(-225); uart_put(' ');
            print_float(last_action * FW_COMMAND_LIMIT_DEG, 1); uart_put(' ');
            uart_put('\r'); uart_put('\n');
        }
    } else {
        OCR1A = FW_SERVO_OFFSET;
    }
    while (!(TIFR1 & (1 << TOV1))) {                                    /* line 322 */
    }
    TIFR1 = 1 << TOV1;
    while (UCSR0A & (1 << RXC0)) { /* the interpreter's `report` toggle (line 323 on) */
        static char cmd[8];
        static uint8_t n;
        char c = (char)UDR0;
        if (c != '\r' && c != '\n') {
            if (n < sizeof cmd) cmd[n++] = c;
        } else {
            if (n == 6 && cmd[0] == 'r' && cmd[1] == 'e' && cmd[2] == 'p' && cmd[3] == 'o' &&
                cmd[4] == 'r' && cmd[5] == 't')
                report = !report;
            n = 0;
        }
    }
}

int main(void) {
    setup();
    for (;;) loop();
}
