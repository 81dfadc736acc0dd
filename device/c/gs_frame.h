/* gs_frame.h - frames of the gimbal device protocol, version 1 (docs/device-protocol.md).
 *
 * Portable C99: no malloc, no assumption about host endianness (every integer is
 * assembled byte by byte), caller-owned buffers. */
#ifndef GS_FRAME_H
#define GS_FRAME_H

#include <stddef.h>
#include <stdint.h>

#define GS_MAGIC0 0x47u /* 'G' */
#define GS_MAGIC1 0x53u /* 'S' */
#define GS_VERSION 1u
#define GS_HEADER 12u
#define GS_CRC_BYTES 4u
#define GS_MAX_PAYLOAD 65536u
#define GS_MAX_FRAME (GS_HEADER + GS_MAX_PAYLOAD + GS_CRC_BYTES)

/* Results of the frame functions. */
enum gs_frame_result {
    GS_FRAME_OK = 0,
    GS_FRAME_SHORT = -1,    /* fewer bytes than the frame needs */
    GS_FRAME_MAGIC = -2,    /* not "GS" */
    GS_FRAME_VERSION = -3,  /* another protocol version */
    GS_FRAME_LENGTH = -4,   /* payload longer than GS_MAX_PAYLOAD */
    GS_FRAME_CRC = -5,      /* CRC does not match */
    GS_FRAME_TRAILING = -6, /* bytes after the frame */
    GS_FRAME_NOSPACE = -7   /* the output buffer is too small */
};

/* A decoded frame; payload points into the caller's buffer. */
typedef struct {
    uint8_t version;
    uint8_t type;
    uint32_t seq;
    uint32_t length;
    const uint8_t *payload;
} gs_frame;

/* CRC-32 (IEEE 802.3 / zlib / PNG: reflected polynomial 0xEDB88320, initial and final
 * XOR 0xFFFFFFFF), table-driven. Incremental like zlib's crc32(): start with crc = 0 and
 * pass each result back in; gs_crc32(0, "123456789", 9) == 0xCBF43926. */
uint32_t gs_crc32(uint32_t crc, const uint8_t *bytes, size_t n);

/* Little-endian helpers. */
void gs_put_u16(uint8_t *p, uint16_t v);
void gs_put_u32(uint8_t *p, uint32_t v);
void gs_put_f64(uint8_t *p, double v);
uint16_t gs_get_u16(const uint8_t *p);
uint32_t gs_get_u32(const uint8_t *p);
double gs_get_f64(const uint8_t *p);

/* Encodes one frame into out (capacity cap): header, payload, CRC. Returns the frame's
 * length in bytes, or 0 when length > GS_MAX_PAYLOAD or out is too small. payload may be
 * NULL when length is 0. payload may lie inside out at offset GS_HEADER (encode in place). */
size_t gs_frame_encode(uint8_t *out, size_t cap, uint8_t version, uint8_t type, uint32_t seq,
                       const uint8_t *payload, uint32_t length);

/* Checks a frame's 12-byte header against GS_VERSION: magic, version, length. On
 * GS_FRAME_OK *length is the payload length. */
int gs_frame_check_header(const uint8_t *header, uint32_t *length);

/* Decodes exactly one frame held in bytes[0..n): header checks, then the CRC. */
int gs_frame_decode(const uint8_t *bytes, size_t n, gs_frame *frame);

#endif
