/* Cycles per control step, for simavr: ctl_step over the frames of cycles_obs.h (a recorded
 * episode of the Python controller), each timed by Timer1 at the CPU clock (prescaler 1, its
 * overflows counted). Each frame's action goes to the UART as "a N" (millionths), then the
 * maximum and the mean as "cycles max N mean M frames F"; the CPU then sleeps with interrupts
 * off (simavr exits). */
#include <avr/interrupt.h>
#include <avr/io.h>
#include <avr/sleep.h>

#include "controller.h"
#include "ctl_params.h"
#include "cycles_obs.h"

static volatile uint16_t overflows;
ISR(TIMER1_OVF_vect) { overflows++; }

static void put(char c) {
    while (!(UCSR0A & (1 << UDRE0))) {
    }
    UDR0 = c;
}

static void put_text(const char *s) {
    while (*s) put(*s++);
}

static void put_ulong(unsigned long v) {
    char buf[11];
    uint8_t n = 0;
    do {
        buf[n++] = (char)('0' + v % 10);
        v /= 10;
    } while (v);
    while (n) put(buf[--n]);
}

int main(void) {
    unsigned long worst = 0, total = 0;
    uint16_t f;
    UCSR0A = 1 << U2X0;
    UBRR0 = 16;
    UCSR0B = 1 << TXEN0;
    UCSR0C = (1 << UCSZ01) | (1 << UCSZ00);
    TCCR1A = 0;
    TCCR1B = 1 << CS10;
    TIMSK1 = 1 << TOIE1;
    sei();
    ctl_reset();
    for (f = 0; f < CYC_FRAMES; f++) {
        float obs[CTL_OBS_DIM], action;
        unsigned long cycles;
        uint8_t i;
        for (i = 0; i < CTL_OBS_DIM; i++) obs[i] = pgm_read_float(&CYC_OBS[f][i]);
        cli();
        overflows = 0;
        TCNT1 = 0;
        TIFR1 = 1 << TOV1;
        sei();
        action = ctl_step(obs, pgm_read_float(&CYC_XREF[f]));
        cli();
        cycles = TCNT1;
        if (TIFR1 & (1 << TOV1)) { /* an overflow not yet counted */
            cycles = TCNT1;
            overflows++;
            TIFR1 = 1 << TOV1;
        }
        cycles += (unsigned long)overflows << 16;
        sei();
        total += cycles;
        if (cycles > worst) worst = cycles;
        put_text("a ");  /* the action in millionths, to compare with the host library's */
        if (action < 0) {
            put('-');
            action = -action;
        }
        put_ulong((unsigned long)(action * 1e6f + 0.5f));
        put_text("\r\n");
    }
    put_text("cycles max ");
    put_ulong(worst);
    put_text(" mean ");
    put_ulong(total / CYC_FRAMES);
    put_text(" frames ");
    put_ulong(CYC_FRAMES);
    put_text("\r\n");
    while (!(UCSR0A & (1 << TXC0))) {
    }
    cli();
    sleep_enable();
    sleep_cpu();
    for (;;) {
    }
}
