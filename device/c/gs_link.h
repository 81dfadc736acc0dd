/* gs_link.h - the byte transport under the reference gimbal device: two functions the
 * port provides (a UART, a USB CDC endpoint, a TCP socket in the POSIX stub). */
#ifndef GS_LINK_H
#define GS_LINK_H

#include <stddef.h>
#include <stdint.h>

/* Reads at most n bytes into buf, waiting at most timeout_ms for the first of them
 * (0: do not wait; the device calls it with 0 while it plays, and with 1 while an empty
 * stream ring waits on a port that sets stream_wait_ms). Returns the bytes read, 0 when none came in time, -1 when the link is
 * closed or failed. */
long gs_link_read(uint8_t *buf, size_t n, uint32_t timeout_ms);

/* Writes all n bytes of buf. Returns 0, or -1 when the link is closed or failed. */
int gs_link_write(const uint8_t *buf, size_t n);

#endif
