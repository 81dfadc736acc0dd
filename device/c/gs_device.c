/* gs_device.c - the device state machine of the gimbal device protocol. */
#include "gs_device.h"

#include "gs_frame.h"
#include "gs_link.h"
#include "hal.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

/* Message types. */
enum {
    T_HELLO = 0x01, T_CAPS = 0x02, T_UPLOAD = 0x03, T_ACK = 0x04, T_START = 0x05,
    T_DATA = 0x06, T_DONE = 0x07, T_ABORT = 0x08, T_ERROR = 0x09, T_PING = 0x0A,
    T_PONG = 0x0B, T_STREAM = 0x0C
};

/* How long an idle device waits in one read before it asks again, ms. */
#define IDLE_WAIT_MS 1000u

static const gs_config *cfg;
static double input[GS_MAX_SAMPLES];
static uint32_t stored;
static uint8_t txbuf[GS_MAX_FRAME];
static uint32_t tx_seq;
static double block[GS_BLOCK * GS_MAX_CHANNELS];
static double sensors[GS_MAX_CHANNELS];
static char text[256];
static gs_run_log last_run;
static uint32_t late_ticks;

/* The frame being received: bytes so far, and the frame's total once the header came. */
static struct {
    uint8_t buf[GS_MAX_FRAME];
    size_t have;
    size_t total;
    uint32_t expected_seq;
    gs_frame frame;
} rx;

enum { RX_NONE = 0, RX_FRAME = 1, RX_CLOSED = -1, RX_BAD = -2 };

void gs_note_late_tick(void) { late_ticks++; }

const gs_run_log *gs_last_run(void) { return &last_run; }

static uint32_t max_samples(void)
{
    return (cfg->max_samples == 0 || cfg->max_samples > GS_MAX_SAMPLES) ? GS_MAX_SAMPLES
                                                                       : cfg->max_samples;
}

/* Reads towards the next frame, waiting at most timeout_ms for each piece. RX_FRAME: a
 * whole sound frame is in rx.frame (valid until the next call); RX_NONE: not yet;
 * RX_CLOSED; RX_BAD: a bad magic, version, length, CRC or sequence number (text says). */
static int rx_poll(uint32_t timeout_ms)
{
    for (;;) {
        size_t need = rx.have < GS_HEADER ? GS_HEADER : rx.total;
        long got = gs_link_read(rx.buf + rx.have, need - rx.have, timeout_ms);
        if (got < 0) {
            return RX_CLOSED;
        }
        if (got == 0) {
            return RX_NONE;
        }
        rx.have += (size_t)got;
        if (rx.have == GS_HEADER) {
            uint32_t len = 0;
            int r = gs_frame_check_header(rx.buf, &len);
            if (r != GS_FRAME_OK) {
                sprintf(text, "%s", r == GS_FRAME_MAGIC     ? "bad magic, not \"GS\""
                                    : r == GS_FRAME_VERSION ? "a frame of another protocol version"
                                                            : "a payload over 65536 bytes");
                return RX_BAD;
            }
            rx.total = (size_t)GS_HEADER + len + GS_CRC_BYTES;
        }
        if (rx.have >= GS_HEADER && rx.have == rx.total) {
            rx.have = 0;
            if (gs_frame_decode(rx.buf, rx.total, &rx.frame) != GS_FRAME_OK) {
                sprintf(text, "a frame whose CRC does not match its bytes");
                return RX_BAD;
            }
            if (rx.frame.seq != rx.expected_seq) {
                sprintf(text, "sequence number %lu where %lu was due",
                        (unsigned long)rx.frame.seq, (unsigned long)rx.expected_seq);
                return RX_BAD;
            }
            rx.expected_seq++;
            return RX_FRAME;
        }
    }
}

/* Payload writing, into txbuf after the header. */
static uint8_t *out_at;
static uint8_t *begin(void)
{
    out_at = txbuf + GS_HEADER;
    return out_at;
}
static void put_u8(unsigned v) { *out_at++ = (uint8_t)v; }
static void put_u16(unsigned v)
{
    gs_put_u16(out_at, (uint16_t)v);
    out_at += 2;
}
static void put_u32(uint32_t v)
{
    gs_put_u32(out_at, v);
    out_at += 4;
}
static void put_f64(double v)
{
    gs_put_f64(out_at, v);
    out_at += 8;
}
static void put_str(const char *s)
{
    size_t n = s == NULL ? 0 : strlen(s);
    if (n > 0xFFFFu) {
        n = 0xFFFFu;
    }
    put_u16((unsigned)n);
    if (n > 0) {
        memcpy(out_at, s, n);
    }
    out_at += n;
}

/* Sends what was put since begin() as a frame of type; 0, or -1 when the link failed. */
static int send(uint8_t type)
{
    uint32_t len = (uint32_t)(out_at - (txbuf + GS_HEADER));
    size_t n = gs_frame_encode(txbuf, sizeof txbuf, (uint8_t)GS_VERSION, type, tx_seq,
                               txbuf + GS_HEADER, len);
    tx_seq++;
    return gs_link_write(txbuf, n);
}

static int send_error(unsigned code, const char *why)
{
    begin();
    put_u16(code);
    put_str(why);
    (void)send(T_ERROR);
    return (int)code;
}

/* Payload reading: fields in order; running past the end or leaving bytes is bad. */
static struct {
    const uint8_t *p;
    uint32_t len, at;
    int bad;
} in;
static void in_begin(void)
{
    in.p = rx.frame.payload;
    in.len = rx.frame.length;
    in.at = 0;
    in.bad = 0;
}
static const uint8_t *take(uint32_t n)
{
    const uint8_t *p = in.p + in.at;
    if (in.bad || in.len - in.at < n) {
        in.bad = 1;
        return NULL;
    }
    in.at += n;
    return p;
}
static unsigned get_u8(void)
{
    const uint8_t *p = take(1);
    return p ? p[0] : 0u;
}
static unsigned get_u16(void)
{
    const uint8_t *p = take(2);
    return p ? gs_get_u16(p) : 0u;
}
static uint32_t get_u32(void)
{
    const uint8_t *p = take(4);
    return p ? gs_get_u32(p) : 0u;
}
static void skip_str(void) { (void)take(get_u16()); }
/* 1 when the whole payload was read exactly. */
static int in_end(void) { return !in.bad && in.at == in.len; }

static int send_caps(void)
{
    unsigned i;
    begin();
    put_str(cfg->name);
    put_u8(GS_VERSION);
    put_f64(cfg->sample_rate);
    put_u8(1);
    put_str(cfg->input_name);
    put_str(cfg->input_unit);
    put_u8(cfg->outputs);
    for (i = 0; i < cfg->outputs; i++) {
        put_str(cfg->channel_names[i]);
        put_str(cfg->channel_units[i]);
    }
    put_u8(cfg->extras);
    for (i = cfg->outputs; i < cfg->outputs + cfg->extras; i++) {
        put_str(cfg->channel_names[i]);
        put_str(cfg->channel_units[i]);
    }
    put_u32(max_samples());
    put_u32(0); /* no streaming */
    put_f64(cfg->u_max);
    put_f64(cfg->slew_max);
    put_f64(cfg->angle_limit);
    put_u32(cfg->watchdog_ms);
    return send(T_CAPS);
}

/* Ramps the DAC from u to 0 V at the slew limit: the fewest equal steps of at most
 * slew max / fs, a step a tick, ending at exactly 0 V; the ticks it took. */
static uint32_t ramp_down(double u)
{
    double step = cfg->slew_max / cfg->sample_rate;
    double ticks = ceil(fabs(u) / step * (1.0 - 1e-12));
    uint32_t n = ticks > 0.0 ? (uint32_t)ticks : (u != 0.0 ? 1u : 0u), k;
    for (k = 1; k <= n; k++) {
        hal_wait_tick();
        hal_write_dac(k == n ? 0.0 : u * ((double)(n - k) / (double)n));
    }
    return n;
}

/* The link's state after a run. */
enum { LINK_OK, LINK_DEAD, LINK_BAD_FRAME };

/* Sends DATA for the count samples of the block, from sample first; 0, or -1. */
static int send_block(uint32_t first, uint32_t count)
{
    unsigned width = cfg->outputs + cfg->extras;
    uint32_t v;
    begin();
    put_u32(first);
    put_u16(count * width);
    for (v = 0; v < count * width; v++) {
        put_f64(block[v]);
    }
    return send(T_DATA);
}

/* Plays samples 0..n of the input on the tick; sends DATA blocks, answers pings, watches
 * the link and the angle; ramps down; sends DONE while the link works. */
static int play(uint32_t n, uint32_t watchdog_ticks)
{
    unsigned width = cfg->outputs + cfg->extras;
    uint32_t block_first = 0, in_block = 0, silent = 0, k;
    unsigned code = 0;
    int link = LINK_OK;
    double last_u = 0.0;
    memset(&last_run, 0, sizeof last_run);
    late_ticks = 0;
    for (k = 0; k < n && code == 0; k++) {
        unsigned c;
        hal_wait_tick();
        hal_write_dac(input[k]);
        last_u = input[k];
        last_run.samples = k + 1;
        hal_read_sensors(sensors);
        for (c = 0; c < width; c++) {
            block[in_block * width + c] = sensors[c];
        }
        in_block++;
        if (cfg->angle_channel >= 0 && cfg->angle_limit > 0.0 &&
            fabs(sensors[cfg->angle_channel]) > cfg->angle_limit) {
            code = GS_ANGLE;
        }
        if (in_block == GS_BLOCK || k + 1 == n || code != 0) {
            if (send_block(block_first, in_block) != 0) {
                link = LINK_DEAD;
                code = GS_WATCHDOG;
                break;
            }
            block_first = k + 1;
            in_block = 0;
        }
        /* What the host says while the device plays. */
        for (;;) {
            int r = rx_poll(0);
            if (r == RX_NONE) {
                break;
            }
            if (r == RX_CLOSED) {
                link = LINK_DEAD;
                code = GS_WATCHDOG;
                break;
            }
            if (r == RX_BAD) {
                link = LINK_BAD_FRAME;
                code = GS_BAD_FRAME;
                break;
            }
            silent = 0;
            in_begin();
            if (rx.frame.type == T_PING) {
                uint32_t token = get_u32();
                if (!in_end()) {
                    sprintf(text, "a PING payload of %lu bytes", (unsigned long)in.len);
                    link = LINK_BAD_FRAME;
                    code = GS_BAD_FRAME;
                    break;
                }
                begin();
                put_u32(token);
                if (send(T_PONG) != 0) {
                    link = LINK_DEAD;
                    code = GS_WATCHDOG;
                    break;
                }
            } else if (rx.frame.type == T_ABORT) {
                code = GS_HOST_ABORT;
            } else {
                code = GS_BAD_STATE;
            }
        }
        if (code == 0 && ++silent > watchdog_ticks) {
            code = GS_WATCHDOG;
        }
    }
    /* The samples of a run that a message or the watchdog ended. */
    if (in_block > 0 && link != LINK_DEAD && send_block(block_first, in_block) != 0) {
        link = LINK_DEAD;
    }
    /* A complete run ends at 0 V too when its input did not: the DAC rests at 0 V
     * between runs (the next upload is checked from 0 V). */
    last_run.ramp_ticks = ramp_down(last_u);
    last_run.last_u = last_u;
    last_run.late_ticks = late_ticks;
    last_run.abort_code = (uint16_t)code;
    if (link == LINK_DEAD) {
        return -1;
    }
    begin();
    put_u32(last_run.samples);
    put_u32(last_run.late_ticks);
    put_u32(0); /* overruns */
    put_u32(0); /* underruns */
    put_u8(code != 0);
    put_u16(code);
    if (send(T_DONE) != 0) {
        return -1;
    }
    if (link == LINK_BAD_FRAME) {
        return send_error(GS_BAD_FRAME, text);
    }
    return 0;
}

/* Checks an UPLOAD's values (following the stored samples) against the limits; 0, or the
 * error code with text naming the sample. */
static unsigned check_upload(uint32_t first, unsigned count, const uint8_t *values)
{
    double step_max = cfg->slew_max / cfg->sample_rate;
    double prev = stored > 0 ? input[stored - 1] : 0.0;
    unsigned i;
    if (first != stored) {
        sprintf(text, "UPLOAD at sample %lu where %lu was due", (unsigned long)first,
                (unsigned long)stored);
        return GS_BAD_STATE;
    }
    if ((uint32_t)count > max_samples() - stored) {
        sprintf(text, "more than the %lu samples this device stores",
                (unsigned long)max_samples());
        return GS_TOO_LONG;
    }
    for (i = 0; i < count; i++) {
        double v = gs_get_f64(values + 8u * i);
        unsigned long at = (unsigned long)(first + i);
        if (!isfinite(v) || fabs(v) > cfg->u_max) {
            sprintf(text, "sample %lu: |u| = %.17g V over the %g V limit", at, fabs(v),
                    cfg->u_max);
            return GS_LIMIT;
        }
        if (fabs(v - prev) > step_max * (1.0 + 1e-12)) {
            sprintf(text, "sample %lu: a step of %.17g V, over the slew limit of %g V/s", at,
                    fabs(v - prev), cfg->slew_max);
            return GS_LIMIT;
        }
        prev = v;
    }
    return 0;
}

static int handle(int *hello)
{
    unsigned type = rx.frame.type;
    in_begin();
    if (type == T_PING) {
        uint32_t token = get_u32();
        if (!in_end()) {
            return send_error(GS_BAD_FRAME, "a PING payload of the wrong length");
        }
        begin();
        put_u32(token);
        return send(T_PONG) == 0 ? 0 : -1;
    }
    if (type == T_HELLO) {
        unsigned version = get_u8();
        skip_str();
        if (!in_end()) {
            return send_error(GS_BAD_FRAME, "a HELLO payload that does not parse");
        }
        if (version < GS_VERSION) {
            sprintf(text, "the host speaks up to version %u; this device speaks %u", version,
                    (unsigned)GS_VERSION);
            return send_error(GS_VERSION_CODE, text);
        }
        *hello = 1;
        return send_caps() == 0 ? 0 : -1;
    }
    if (type < T_HELLO || type > T_STREAM) {
        sprintf(text, "unknown message type 0x%02x", type);
        return send_error(GS_BAD_FRAME, text);
    }
    if (!*hello) {
        return send_error(GS_BAD_STATE, "a message before HELLO");
    }
    if (type == T_UPLOAD) {
        uint32_t first = get_u32();
        unsigned count = get_u16();
        const uint8_t *values = take(8u * count);
        unsigned code;
        if (!in_end()) {
            return send_error(GS_BAD_FRAME, "an UPLOAD payload that does not parse");
        }
        code = check_upload(first, count, values);
        if (code != 0) {
            stored = 0;
            return send_error(code, text);
        }
        for (; count > 0; count--, values += 8) {
            input[stored++] = gs_get_f64(values);
        }
        begin();
        put_u32(rx.frame.seq);
        put_u32(stored);
        return send(T_ACK) == 0 ? 0 : -1;
    }
    if (type == T_START) {
        unsigned mode = get_u8();
        uint32_t samples = get_u32();
        uint32_t wd_ms = get_u32();
        double ticks;
        int r;
        if (!in_end() || mode > 1) {
            return send_error(GS_BAD_FRAME, "a START payload that does not parse");
        }
        if (mode != 0 || samples != stored || stored == 0) {
            sprintf(text, "START of %lu samples with %lu stored (this device plays from "
                          "memory only)", (unsigned long)samples, (unsigned long)stored);
            return send_error(GS_BAD_STATE, text);
        }
        ticks = ceil((double)(wd_ms != 0 ? wd_ms : cfg->watchdog_ms) * cfg->sample_rate / 1000.0);
        r = play(samples, ticks >= 4294967295.0 ? 0xFFFFFFFFu : (uint32_t)ticks);
        /* Each run plays what was uploaded for it: a repeat uploads again. */
        stored = 0;
        return r;
    }
    if (type == T_ABORT) {
        return 0; /* nothing plays: nothing to stop */
    }
    sprintf(text, "message type 0x%02x is not a host message here", type);
    return send_error(GS_BAD_STATE, text);
}

int gs_device_serve(const gs_config *config)
{
    int hello = 0;
    cfg = config;
    stored = 0;
    tx_seq = 0;
    rx.have = 0;
    rx.expected_seq = 0;
    hal_write_dac(0.0);
    for (;;) {
        int r = rx_poll(IDLE_WAIT_MS);
        if (r == RX_NONE) {
            continue;
        }
        if (r == RX_CLOSED) {
            return 0;
        }
        if (r == RX_BAD) {
            return send_error(GS_BAD_FRAME, text);
        }
        r = handle(&hello);
        if (r < 0) {
            return 0; /* the link failed while answering: the host is gone */
        }
        if (r > 0) {
            return r;
        }
    }
}
