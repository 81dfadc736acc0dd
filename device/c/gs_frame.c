/* gs_frame.c - frames of the gimbal device protocol: CRC-32 and frame codec. */
#include "gs_frame.h"

#include <string.h>

static uint32_t crc_table[256];
static int crc_table_ready = 0;

static void crc_init(void)
{
    uint32_t i;
    for (i = 0; i < 256u; i++) {
        uint32_t c = i;
        int k;
        for (k = 0; k < 8; k++) {
            c = (c & 1u) ? (0xEDB88320u ^ (c >> 1)) : (c >> 1);
        }
        crc_table[i] = c;
    }
    crc_table_ready = 1;
}

uint32_t gs_crc32(uint32_t crc, const uint8_t *bytes, size_t n)
{
    size_t i;
    if (!crc_table_ready) {
        crc_init();
    }
    crc ^= 0xFFFFFFFFu;
    for (i = 0; i < n; i++) {
        crc = crc_table[(crc ^ bytes[i]) & 0xFFu] ^ (crc >> 8);
    }
    return crc ^ 0xFFFFFFFFu;
}

void gs_put_u16(uint8_t *p, uint16_t v)
{
    p[0] = (uint8_t)(v & 0xFFu);
    p[1] = (uint8_t)((v >> 8) & 0xFFu);
}

void gs_put_u32(uint8_t *p, uint32_t v)
{
    p[0] = (uint8_t)(v & 0xFFu);
    p[1] = (uint8_t)((v >> 8) & 0xFFu);
    p[2] = (uint8_t)((v >> 16) & 0xFFu);
    p[3] = (uint8_t)((v >> 24) & 0xFFu);
}

/* A double's bits as a uint64_t through memcpy (no aliasing tricks); this assumes, as
 * every current platform does, that double is IEEE-754 binary64 with the same byte order
 * as uint64_t. The bytes on the wire are then produced by shifts, whatever that order. */
void gs_put_f64(uint8_t *p, double v)
{
    uint64_t bits;
    int i;
    memcpy(&bits, &v, sizeof bits);
    for (i = 0; i < 8; i++) {
        p[i] = (uint8_t)((bits >> (8 * i)) & 0xFFu);
    }
}

uint16_t gs_get_u16(const uint8_t *p)
{
    return (uint16_t)((unsigned)p[0] | ((unsigned)p[1] << 8));
}

uint32_t gs_get_u32(const uint8_t *p)
{
    return (uint32_t)p[0] | ((uint32_t)p[1] << 8) | ((uint32_t)p[2] << 16) |
           ((uint32_t)p[3] << 24);
}

double gs_get_f64(const uint8_t *p)
{
    uint64_t bits = 0;
    double v;
    int i;
    for (i = 0; i < 8; i++) {
        bits |= (uint64_t)p[i] << (8 * i);
    }
    memcpy(&v, &bits, sizeof v);
    return v;
}

size_t gs_frame_encode(uint8_t *out, size_t cap, uint8_t version, uint8_t type, uint32_t seq,
                       const uint8_t *payload, uint32_t length)
{
    size_t total;
    if (length > GS_MAX_PAYLOAD) {
        return 0;
    }
    total = (size_t)GS_HEADER + length + GS_CRC_BYTES;
    if (cap < total) {
        return 0;
    }
    if (length > 0 && payload != out + GS_HEADER) {
        memmove(out + GS_HEADER, payload, length);
    }
    out[0] = (uint8_t)GS_MAGIC0;
    out[1] = (uint8_t)GS_MAGIC1;
    out[2] = version;
    out[3] = type;
    gs_put_u32(out + 4, seq);
    gs_put_u32(out + 8, length);
    gs_put_u32(out + GS_HEADER + length, gs_crc32(0, out, (size_t)GS_HEADER + length));
    return total;
}

int gs_frame_check_header(const uint8_t *header, uint32_t *length)
{
    uint32_t len;
    if (header[0] != GS_MAGIC0 || header[1] != GS_MAGIC1) {
        return GS_FRAME_MAGIC;
    }
    len = gs_get_u32(header + 8);
    if (len > GS_MAX_PAYLOAD) {
        return GS_FRAME_LENGTH;
    }
    if (header[2] != GS_VERSION) {
        return GS_FRAME_VERSION;
    }
    *length = len;
    return GS_FRAME_OK;
}

int gs_frame_decode(const uint8_t *bytes, size_t n, gs_frame *frame)
{
    uint32_t len = 0;
    size_t total;
    int r;
    if (n < GS_HEADER) {
        return GS_FRAME_SHORT;
    }
    r = gs_frame_check_header(bytes, &len);
    if (r != GS_FRAME_OK) {
        return r;
    }
    total = (size_t)GS_HEADER + len + GS_CRC_BYTES;
    if (n < total) {
        return GS_FRAME_SHORT;
    }
    if (gs_get_u32(bytes + GS_HEADER + len) != gs_crc32(0, bytes, (size_t)GS_HEADER + len)) {
        return GS_FRAME_CRC;
    }
    if (n > total) {
        return GS_FRAME_TRAILING;
    }
    frame->version = bytes[2];
    frame->type = bytes[3];
    frame->seq = gs_get_u32(bytes + 4);
    frame->length = len;
    frame->payload = bytes + GS_HEADER;
    return GS_FRAME_OK;
}
