/* CSV rows of float64 values: every value as printf's "%.17g" (17 significant digits, which read back
 * to the same double), non-finite values spelled as Python spells them (nan, inf, -inf), so the C and
 * the Python formatting write the same bytes.
 *
 * glibc's "%.17g" costs about 0.5 us per value. Here the 17 digits of v = m 2^q come from one
 * multiplication of m by a 128-bit significand of 10^(16-k) (pow10_table.h, rounded down): the
 * product is short of the exact one by less than two units of its 128-bit top, so its correctly
 * rounded integer is certain unless the fraction lies within that of one half. Those rare cases,
 * and compilers without 128-bit integers or on big-endian machines, go to snprintf. */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include "cosim_native.h"
#include "pow10_table.h"

/* The longest "%.17g" text is 24 characters (sign, 17 digits, point, "e-308"); write_g's eight-byte
 * stores reach at most 26 characters past the value's start. */
#define WIDEST_WRITE 40

/* The fast path needs 128-bit integers, GCC's bit builtins and little-endian byte order. */
#if defined(__SIZEOF_INT128__) && defined(__GNUC__) && defined(__BYTE_ORDER__) && \
    __BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__
#define FAST_TEXT 1
#else
#define FAST_TEXT 0
#endif

#if FAST_TEXT
static const char PAIRS[201] =
    "00010203040506070809101112131415161718192021222324252627282930313233343536373839"
    "40414243444546474849505152535455565758596061626364656667686970717273747576777879"
    "8081828384858687888990919293949596979899";

typedef unsigned __int128 u128;

/* floor(m 2^q 10^p) into *whole and whether it rounds up into *up; 1 if the rounding is certain, 0 if not,
 * -1 if p is out of the table. The product with the high half of 10^p's significand is short of the exact
 * one by less than 2^53 units of its top (1/64 of a unit of the integer), which settles all but the
 * fractions near one half; those take the low half too (then short by less than 2 units). */
static int scaled(uint64_t m, int q, int p, uint64_t *whole, int *up)
{
    if (p < POW10_MIN || p > POW10_MAX)
        return -1;
    int i = p - POW10_MIN;
    int r = -(64 + q + POW10_SHIFT[i]); /* m 2^q 10^p = top 2^-r (+ the shortfall) */
    if (r < 54 || r > 100)
        return -1;
    u128 top = (u128)m * POW10_HIGH[i];
    u128 half = (u128)1 << (r - 1);
    u128 fraction = top & (((u128)1 << r) - 1);
    int certain = 1;
    if (fraction <= half && fraction + ((u128)1 << 53) + 2 > half) {
        top += ((u128)m * POW10_LOW[i]) >> 64;
        fraction = top & (((u128)1 << r) - 1);
        certain = !(fraction <= half && fraction + 2 > half); /* else within the error of a tie */
    }
    u128 floor_part = top >> r;
    if (floor_part >= ((u128)1 << 63))
        return -1;
    *whole = (uint64_t)floor_part;
    *up = fraction > half;
    return certain;
}
#endif

/* The 17 significant digits of |v| (finite, non-zero) as an integer *n in [10^16, 10^17) and its
 * decimal exponent X (v = d.dddd x 10^X); 0 if not certain. */
static int seventeen_digits(double v, uint64_t *digits, int *exponent)
{
#if FAST_TEXT
    uint64_t bits;
    memcpy(&bits, &v, sizeof bits);
    int biased = (int)((bits >> 52) & 0x7ff);
    uint64_t m = bits & ((1ULL << 52) - 1);
    int q;
    if (biased == 0) { /* subnormal: normalise m to 53 bits */
        q = -1074;
        while (m < (1ULL << 52)) {
            m <<= 1;
            q -= 1;
        }
    } else {
        m |= 1ULL << 52;
        q = biased - 1075;
    }
    /* 2^(q+52) <= |v| < 2^(q+53): k is floor(log10 |v|) or one less (78913 / 2^18 ~ log10 2) */
    int k = ((q + 52) * 78913) >> 18;
    uint64_t n;
    int up;
    int certain = scaled(m, q, 16 - k, &n, &up);
    if (certain >= 0 && n >= 100000000000000000ULL) { /* the exponent is one more */
        k += 1;
        certain = scaled(m, q, 16 - k, &n, &up);
    }
    if (certain <= 0)
        return 0; /* out of the table, or a tie of the 17th digit: let snprintf decide */
    n += (uint64_t)up;
    if (n >= 100000000000000000ULL) { /* rounded up to 10^17 */
        n /= 10;
        k += 1;
    }
    if (n < 10000000000000000ULL)
        return 0; /* cannot happen for an estimate at most one too small; be safe */
    *digits = n;
    *exponent = k;
    return 1;
#else
    (void)v;
    (void)digits;
    (void)exponent;
    return 0;
#endif
}

#if FAST_TEXT
/* The eight decimal digits of x < 10^8 as ASCII, the first digit in the lowest byte: the quotients
 * by 10^4, 10^2 and 10 taken in parallel lanes of one 64-bit word (10486 / 2^20 and 103 / 2^10 are
 * exact divisions by 100 and 10 below 10^4 and 10^2). */
static uint64_t eight_digits(uint32_t x)
{
    uint64_t v = (uint64_t)(x / 10000u) | ((uint64_t)(x % 10000u) << 32);
    uint64_t q = ((v * 10486u) >> 20) & 0x0000007F0000007FULL;
    v = q | ((v - q * 100u) << 16);
    q = ((v * 103u) >> 10) & 0x000F000F000F000FULL;
    v = q | ((v - q * 10u) << 8);
    return v + 0x3030303030303030ULL;
}

static void store8(char *p, uint64_t word)
{
    memcpy(p, &word, 8);
}

/* "%.17g" of the digits n and exponent x: fixed notation for -4 <= x < 17, else exponent notation,
 * trailing zeros (and a bare point) removed. The digits are stored eight at a time: what a store
 * writes past the value's end is written over by what follows (p has WIDEST_WRITE characters). */
static char *write_g(char *p, int negative, uint64_t n, int x)
{
    const uint64_t zeros = 0x3030303030303030ULL;
    uint64_t rest = n % 10000000000000000ULL;
    char first = (char)('0' + n / 10000000000000000ULL);
    uint64_t w1 = eight_digits((uint32_t)(rest / 100000000u)), w2 = eight_digits((uint32_t)(rest % 100000000u));
    int last = 0; /* the index of the last digit that is not a trailing zero */
    if (w2 != zeros)
        last = 16 - __builtin_clzll(w2 ^ zeros) / 8;
    else if (w1 != zeros)
        last = 8 - __builtin_clzll(w1 ^ zeros) / 8;
    if (negative)
        *p++ = '-';
    if (x < -4 || x >= 17) {
        p[0] = first;
        if (last > 0) {
            p[1] = '.';
            store8(p + 2, w1);
            store8(p + 10, w2);
            p += last + 2;
        } else {
            p += 1;
        }
        *p++ = 'e';
        int e = x;
        if (e < 0) {
            *p++ = '-';
            e = -e;
        } else {
            *p++ = '+';
        }
        if (e >= 100)
            *p++ = (char)('0' + e / 100);
        memcpy(p, PAIRS + 2 * (e % 100), 2);
        return p + 2;
    }
    if (x < 0) {
        memcpy(p, "0.000", 5);
        p += 1 - x;
        p[0] = first;
        store8(p + 1, w1);
        store8(p + 9, w2);
        return p + last + 1;
    }
    p[0] = first;
    store8(p + 1, w1);
    store8(p + 9, w2);
    if (last <= x) /* a whole number */
        return p + x + 1;
    /* the point after digit x, the digits after it moved one place on */
    if (x < 8) {
        p[1 + x] = '.';
        store8(p + 2 + x, w1 >> (8 * x));
        store8(p + 10, w2);
    } else if (x == 8) {
        p[9] = '.';
        store8(p + 10, w2);
    } else {
        p[1 + x] = '.';
        store8(p + 2 + x, w2 >> (8 * (x - 8)));
    }
    return p + last + 2;
}
#endif

static char *write_value(char *p, const char *end, double v)
{
    uint64_t digits;
    int x;
    if (isnan(v)) {
        memcpy(p, "nan", 3);
        return p + 3;
    }
    if (isinf(v)) {
        if (v < 0.0) {
            memcpy(p, "-inf", 4);
            return p + 4;
        }
        memcpy(p, "inf", 3);
        return p + 3;
    }
    if (v == 0.0) {
        if (signbit(v))
            *p++ = '-';
        *p++ = '0';
        return p;
    }
#if FAST_TEXT
    if (seventeen_digits(v, &digits, &x))
        return write_g(p, v < 0.0, digits, x);
#endif
    return p + snprintf(p, (size_t)(end - p), "%.17g", v);
}

long cosim_format_csv(const double *values, long rows, long columns, char *buffer, long size)
{
    char *p = buffer;
    const char *end = buffer + size;
    for (long r = 0; r < rows; r++) {
        const double *row = values + r * columns;
        for (long c = 0; c < columns; c++) {
            if (end - p < WIDEST_WRITE + 1)
                return -1;
            p = write_value(p, end, row[c]);
            *p++ = (c + 1 < columns) ? ',' : '\n';
        }
    }
    return (long)(p - buffer);
}

long cosim_csv_slow_values(const double *values, long count)
{
    long slow = 0;
    for (long k = 0; k < count; k++) {
        uint64_t digits;
        int x;
        double v = values[k];
        if (isfinite(v) && v != 0.0 && !seventeen_digits(v, &digits, &x))
            slow++;
    }
    return slow;
}
