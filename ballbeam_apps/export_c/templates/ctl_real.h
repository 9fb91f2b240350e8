/* The controller's number type and flash access, one header for the AVR and the host.
 *
 * avr-gcc's float and double are both IEEE binary32, so on the ATmega328P ctl_real is float
 * whatever CTL_REAL says. The host build uses float too (the arithmetic that is flashed);
 * `make host REAL=double` builds the same source in binary64 (a check of the port itself).
 * Tables marked CTL_FLASH stay in flash on the AVR (PROGMEM) and are read with CTL_RD*.
 */
#ifndef CTL_REAL_H
#define CTL_REAL_H

#include <stdint.h>

#ifndef CTL_REAL
#define CTL_REAL float
#endif
typedef CTL_REAL ctl_real;

#ifdef __AVR__
#include <avr/pgmspace.h>
#define CTL_FLASH PROGMEM
#define CTL_RDF(x) pgm_read_float(&(x))
#define CTL_RDU8(x) ((uint8_t)pgm_read_byte(&(x)))
#define CTL_RDU16(x) ((uint16_t)pgm_read_word(&(x)))
#define CTL_RDW(x) ((int16_t)pgm_read_word(&(x)))
#define CTL_RDL(x) ((int32_t)pgm_read_dword(&(x)))
#else
#define CTL_FLASH
#define CTL_RDF(x) ((ctl_real)(x))
#define CTL_RDU8(x) (x)
#define CTL_RDU16(x) (x)
#define CTL_RDW(x) (x)
#define CTL_RDL(x) (x)
#endif

#endif
