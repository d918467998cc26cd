// Constant texts (error messages, the board name) live in flash on an AVR, where every
// string literal would otherwise take RAM.  ZROB_TEXT("...") marks such a text; the
// message builders read texts with text_at().  On the host both are plain C strings.
#ifndef ZROB_TEXT_H
#define ZROB_TEXT_H

#include <stddef.h>

#if defined(__AVR__)
#include <avr/pgmspace.h>
#define ZROB_TEXT(s) PSTR(s)
namespace zrob {
inline char text_at(const char* p, size_t i) { return (char)pgm_read_byte(p + i); }
}  // namespace zrob
#else
#define ZROB_TEXT(s) (s)
namespace zrob {
inline char text_at(const char* p, size_t i) { return p[i]; }
}  // namespace zrob
#endif

#endif
