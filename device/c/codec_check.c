/* codec_check.c - the C frame codec on text lines, for cross-checks against other codecs.
 *
 * Each line on stdin is one request; each answer is one line on stdout:
 *   D <frame hex>                           -> OK <version> <type> <seq> <payload hex or ->
 *                                              or ERR <reason>
 *   E <version> <type> <seq> <payload hex or -> -> <frame hex>  (or ERR <reason>)
 *   C <bytes hex or ->                      -> <crc32, 8 hex digits>
 * Numbers are decimal. Everything lives in static buffers. */
#include "gs_frame.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define LINE_MAX_CHARS (2u * GS_MAX_FRAME + 64u)

static char line[LINE_MAX_CHARS + 2];
static uint8_t bytes[GS_MAX_FRAME + 1];
static uint8_t frame_out[GS_MAX_FRAME];

static int hex_digit(char c)
{
    if (c >= '0' && c <= '9') {
        return c - '0';
    }
    if (c >= 'a' && c <= 'f') {
        return c - 'a' + 10;
    }
    if (c >= 'A' && c <= 'F') {
        return c - 'A' + 10;
    }
    return -1;
}

/* Parses hex (or "-" for nothing) into out; returns the byte count or -1. */
static long parse_hex(const char *s, uint8_t *out, size_t cap)
{
    size_t n = 0;
    if (strcmp(s, "-") == 0) {
        return 0;
    }
    while (s[0] != '\0') {
        int hi = hex_digit(s[0]);
        int lo = hi < 0 ? -1 : hex_digit(s[1]);
        if (lo < 0 || n >= cap) {
            return -1;
        }
        out[n++] = (uint8_t)(hi * 16 + lo);
        s += 2;
    }
    return (long)n;
}

static void print_hex(const uint8_t *p, size_t n)
{
    static const char digits[] = "0123456789abcdef";
    size_t i;
    if (n == 0) {
        putchar('-');
    }
    for (i = 0; i < n; i++) {
        putchar(digits[p[i] >> 4]);
        putchar(digits[p[i] & 15u]);
    }
}

static const char *reason(int r)
{
    switch (r) {
    case GS_FRAME_SHORT: return "SHORT";
    case GS_FRAME_MAGIC: return "MAGIC";
    case GS_FRAME_VERSION: return "VERSION";
    case GS_FRAME_LENGTH: return "LENGTH";
    case GS_FRAME_CRC: return "CRC";
    case GS_FRAME_TRAILING: return "TRAILING";
    case GS_FRAME_NOSPACE: return "NOSPACE";
    default: return "UNKNOWN";
    }
}

static void decode(const char *hex)
{
    gs_frame f;
    long n = parse_hex(hex, bytes, sizeof bytes);
    int r;
    if (n < 0) {
        puts("ERR HEX");
        return;
    }
    r = gs_frame_decode(bytes, (size_t)n, &f);
    if (r != GS_FRAME_OK) {
        printf("ERR %s\n", reason(r));
        return;
    }
    printf("OK %u %u %lu ", (unsigned)f.version, (unsigned)f.type, (unsigned long)f.seq);
    print_hex(f.payload, f.length);
    putchar('\n');
}

static void encode(char *args)
{
    unsigned long version, type, seq;
    char *end;
    char *hex;
    long n;
    size_t len;
    version = strtoul(args, &end, 10);
    type = strtoul(end, &end, 10);
    seq = strtoul(end, &end, 10);
    while (*end == ' ') {
        end++;
    }
    hex = end;
    n = parse_hex(hex, bytes, GS_MAX_PAYLOAD + 1u);
    if (n < 0 || version > 255u || type > 255u || seq > 0xFFFFFFFFul) {
        puts("ERR ARGS");
        return;
    }
    len = gs_frame_encode(frame_out, sizeof frame_out, (uint8_t)version, (uint8_t)type,
                          (uint32_t)seq, bytes, (uint32_t)n);
    if (len == 0) {
        puts("ERR LENGTH");
        return;
    }
    print_hex(frame_out, len);
    putchar('\n');
}

int main(void)
{
    while (fgets(line, sizeof line, stdin) != NULL) {
        size_t n = strlen(line);
        while (n > 0 && (line[n - 1] == '\n' || line[n - 1] == '\r')) {
            line[--n] = '\0';
        }
        if (n < 2 || line[1] != ' ') {
            puts("ERR REQUEST");
        } else if (line[0] == 'D') {
            decode(line + 2);
        } else if (line[0] == 'E') {
            encode(line + 2);
        } else if (line[0] == 'C') {
            long m = parse_hex(line + 2, bytes, sizeof bytes);
            if (m < 0) {
                puts("ERR HEX");
            } else {
                printf("%08lx\n", (unsigned long)gs_crc32(0, bytes, (size_t)m));
            }
        } else {
            puts("ERR REQUEST");
        }
        fflush(stdout);
    }
    return 0;
}
