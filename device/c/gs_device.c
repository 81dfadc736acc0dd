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
static char text[320];
static gs_run_log last_run;
static uint32_t late_ticks;

/* The stream ring and where the stream stands. */
static double ring[GS_STREAM_BUFFER];
static struct {
    uint32_t head;  /* ring index of the next sample to play */
    uint32_t count; /* samples buffered */
    uint32_t next;  /* the sample index the next chunk must start at */
    uint32_t total; /* samples of the stream run while it plays; 0 before START */
    double last;    /* the last value taken: the slew check runs across chunks */
    int leftovers;  /* 1 after a stream run that ended early: its chunks still in flight
                       (not starting at sample 0) are dropped without an ACK */
} st;

/* The state of a run that the host's messages change. */
enum { LINK_OK, LINK_DEAD, LINK_BAD_FRAME };
static struct {
    unsigned code;   /* why the run ends early; 0 while it plays */
    int link;        /* LINK_OK, LINK_DEAD or LINK_BAD_FRAME */
    int say;         /* 1: send ERROR with text before DONE (a stream failure) */
    int streaming;   /* 1: the run plays from the ring */
    uint32_t silent; /* ticks since the last whole frame from the host */
} run;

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

static uint32_t stream_capacity(void)
{
    return cfg->stream_buffer > GS_STREAM_BUFFER ? GS_STREAM_BUFFER : cfg->stream_buffer;
}

static void stream_reset(void)
{
    st.head = 0;
    st.count = 0;
    st.next = 0;
    st.total = 0;
    st.last = 0.0;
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
    put_u32(stream_capacity());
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

/* Checks count values (sample first on, following prev) against |u| max and slew max; 0,
 * or GS_LIMIT with text naming the sample. */
static unsigned check_limits(uint32_t first, unsigned count, const uint8_t *values, double prev)
{
    double step_max = cfg->slew_max / cfg->sample_rate;
    unsigned i;
    for (i = 0; i < count; i++) {
        double v = gs_get_f64(values + 8u * i);
        unsigned long at = (unsigned long)first + i;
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

/* Checks an UPLOAD's values (following the stored samples); 0, or the error code with
 * text. */
static unsigned check_upload(uint32_t first, unsigned count, const uint8_t *values)
{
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
    return check_limits(first, count, values, stored > 0 ? input[stored - 1] : 0.0);
}

/* Checks a STREAM chunk: in order, within the ring's room and the run's total (once
 * started), within the limits; 0, or the error code with text. */
static unsigned check_stream(uint32_t first, unsigned count, const uint8_t *values)
{
    if (first != st.next) {
        sprintf(text, "STREAM at sample %lu where %lu was due", (unsigned long)first,
                (unsigned long)st.next);
        return GS_BAD_STATE;
    }
    if ((uint32_t)count > stream_capacity() - st.count) {
        sprintf(text,
                "a STREAM chunk of %u samples with %lu buffered: more than the %lu the "
                "stream buffer holds",
                count, (unsigned long)st.count, (unsigned long)stream_capacity());
        return GS_TOO_LONG;
    }
    if ((uint32_t)count > 0xFFFFFFFFu - first) {
        sprintf(text, "a stream of more than 2^32 - 1 samples");
        return GS_TOO_LONG;
    }
    if (st.total != 0 && first + count > st.total) {
        sprintf(text, "a STREAM chunk up to sample %lu, beyond the %lu samples started",
                (unsigned long)(first + count), (unsigned long)st.total);
        return GS_TOO_LONG;
    }
    return check_limits(first, count, values, st.last);
}

/* Puts a checked chunk into the ring. */
static void stream_take(unsigned count, const uint8_t *values)
{
    uint32_t cap = stream_capacity();
    for (; count > 0; count--, values += 8) {
        double v = gs_get_f64(values);
        ring[(st.head + st.count) % cap] = v;
        st.count++;
        st.next++;
        st.last = v;
    }
}

static double stream_pop(void)
{
    double v = ring[st.head];
    st.head = (st.head + 1) % stream_capacity();
    st.count--;
    return v;
}

/* Ends the run (the first reason given is the one reported). */
static void end_run(unsigned code)
{
    if (run.code == 0) {
        run.code = code;
    }
}

/* Takes one message from the host while a run plays, waiting at most timeout_ms: a PING
 * is answered, a STREAM chunk checked, taken and acknowledged, an ABORT or anything else
 * ends the run. RX_NONE when nothing came, else what rx_poll said. */
static int hear(uint32_t timeout_ms)
{
    int r = rx_poll(timeout_ms);
    unsigned type;
    if (r == RX_NONE) {
        return r;
    }
    if (r == RX_CLOSED) {
        run.link = LINK_DEAD;
        end_run(GS_WATCHDOG);
        return r;
    }
    if (r == RX_BAD) {
        run.link = LINK_BAD_FRAME;
        end_run(GS_BAD_FRAME);
        return r;
    }
    run.silent = 0;
    type = rx.frame.type;
    in_begin();
    if (type == T_PING) {
        uint32_t token = get_u32();
        if (!in_end()) {
            sprintf(text, "a PING payload of %lu bytes", (unsigned long)in.len);
            run.link = LINK_BAD_FRAME;
            end_run(GS_BAD_FRAME);
            return r;
        }
        begin();
        put_u32(token);
        if (send(T_PONG) != 0) {
            run.link = LINK_DEAD;
            end_run(GS_WATCHDOG);
        }
    } else if (type == T_ABORT) {
        end_run(GS_HOST_ABORT);
    } else if (type == T_STREAM && run.streaming) {
        uint32_t first = get_u32();
        unsigned count = get_u16();
        const uint8_t *values = take(8u * count);
        unsigned code;
        if (!in_end()) {
            sprintf(text, "a STREAM payload that does not parse");
            run.link = LINK_BAD_FRAME;
            end_run(GS_BAD_FRAME);
            return r;
        }
        code = check_stream(first, count, values);
        if (code != 0) {
            strcat(text, "; the run was aborted and the input ramped to 0 V");
            run.say = 1;
            end_run(code);
            return r;
        }
        stream_take(count, values);
        begin();
        put_u32(rx.frame.seq);
        put_u32(st.count);
        if (send(T_ACK) != 0) {
            run.link = LINK_DEAD;
            end_run(GS_WATCHDOG);
        }
    } else if (run.streaming) {
        sprintf(text, "message type 0x%02x while streaming; the run was aborted", type);
        run.say = 1;
        end_run(GS_BAD_STATE);
    } else {
        end_run(GS_BAD_STATE);
    }
    return r;
}

/* Plays n samples on the tick, from the input store or (streaming) the ring; sends DATA
 * blocks, answers pings, takes chunks, watches the link, the angle and the ring; ramps
 * down; sends ERROR for a stream failure, then DONE while the link works. */
static int play(uint32_t n, uint32_t watchdog_ticks, int streaming)
{
    unsigned width = cfg->outputs + cfg->extras;
    uint32_t block_first = 0, in_block = 0, k;
    /* Streaming, DATA is how the host sees the ring drain: blocks of at most a quarter of
     * it. */
    uint32_t block_max = GS_BLOCK;
    double last_u = 0.0;
    if (streaming && stream_capacity() / 4u < block_max) {
        block_max = stream_capacity() / 4u > 0 ? stream_capacity() / 4u : 1u;
    }
    memset(&last_run, 0, sizeof last_run);
    memset(&run, 0, sizeof run);
    run.streaming = streaming;
    last_run.streamed = (unsigned)streaming;
    late_ticks = 0;
    for (k = 0; k < n && run.code == 0; k++) {
        unsigned c;
        double u;
        hal_wait_tick();
        if (streaming && st.count == 0) {
            uint32_t waited = 0;
            /* A chunk may have come during the tick. */
            while (run.code == 0 && st.count == 0 && hear(0) == RX_FRAME) {
            }
            /* A port without a real clock waits for the host. */
            while (run.code == 0 && st.count == 0 && waited < cfg->stream_wait_ms) {
                if (hear(1) == RX_NONE) {
                    waited++;
                }
            }
            if (run.code == 0 && st.count == 0) {
                last_run.underruns = 1;
                sprintf(text,
                        "the stream buffer ran empty at sample %lu of %lu; the run was "
                        "aborted and the input ramped to 0 V",
                        (unsigned long)k, (unsigned long)n);
                run.say = 1;
                end_run(GS_UNDERRUN);
            }
            if (run.code != 0) {
                break;
            }
        }
        u = streaming ? stream_pop() : input[k];
        hal_write_dac(u);
        last_u = u;
        last_run.samples = k + 1;
        hal_read_sensors(sensors);
        for (c = 0; c < width; c++) {
            block[in_block * width + c] = sensors[c];
        }
        in_block++;
        if (cfg->angle_channel >= 0 && cfg->angle_limit > 0.0 &&
            fabs(sensors[cfg->angle_channel]) > cfg->angle_limit) {
            end_run(GS_ANGLE);
        }
        if (in_block == block_max || k + 1 == n || run.code != 0) {
            if (send_block(block_first, in_block) != 0) {
                run.link = LINK_DEAD;
                end_run(GS_WATCHDOG);
                break;
            }
            block_first = k + 1;
            in_block = 0;
        }
        /* What the host says while the device plays. */
        while (run.code == 0 && hear(0) == RX_FRAME) {
        }
        if (run.code == 0 && ++run.silent > watchdog_ticks) {
            end_run(GS_WATCHDOG);
        }
    }
    /* The samples of a run that a message, the watchdog or the ring ended. */
    if (in_block > 0 && run.link != LINK_DEAD && send_block(block_first, in_block) != 0) {
        run.link = LINK_DEAD;
    }
    /* A complete run ends at 0 V too when its input did not: the DAC rests at 0 V
     * between runs (the next upload is checked from 0 V). */
    last_run.ramp_ticks = ramp_down(last_u);
    last_run.last_u = last_u;
    last_run.late_ticks = late_ticks;
    last_run.abort_code = (uint16_t)run.code;
    if (run.link == LINK_DEAD) {
        return -1;
    }
    if (run.say) {
        begin();
        put_u16(run.code);
        put_str(text);
        if (send(T_ERROR) != 0) {
            return -1;
        }
    }
    begin();
    put_u32(last_run.samples);
    put_u32(last_run.late_ticks);
    put_u32(0); /* overruns */
    put_u32(last_run.underruns);
    put_u8(run.code != 0);
    put_u16(run.code);
    if (send(T_DONE) != 0) {
        return -1;
    }
    if (run.link == LINK_BAD_FRAME) {
        return send_error(GS_BAD_FRAME, text);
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
    if (type != T_STREAM) {
        st.leftovers = 0;
    }
    if (type == T_STREAM) {
        uint32_t first = get_u32();
        unsigned count = get_u16();
        const uint8_t *values = take(8u * count);
        unsigned code;
        if (!in_end()) {
            return send_error(GS_BAD_FRAME, "a STREAM payload that does not parse");
        }
        if (stream_capacity() == 0) {
            return send_error(GS_BAD_STATE,
                              "STREAM to a device that does not stream (its stream buffer is 0)");
        }
        if (stored != 0) {
            return send_error(GS_BAD_STATE,
                              "STREAM after UPLOAD: a run either uploads or streams its input");
        }
        if (st.leftovers && first != 0) {
            return 0; /* a chunk of the stream run that ended early, still in flight */
        }
        st.leftovers = 0;
        code = check_stream(first, count, values);
        if (code != 0) {
            stream_reset();
            return send_error(code, text);
        }
        stream_take(count, values);
        begin();
        put_u32(rx.frame.seq);
        put_u32(st.count);
        return send(T_ACK) == 0 ? 0 : -1;
    }
    if (type == T_UPLOAD) {
        uint32_t first = get_u32();
        unsigned count = get_u16();
        const uint8_t *values = take(8u * count);
        unsigned code;
        if (!in_end()) {
            return send_error(GS_BAD_FRAME, "an UPLOAD payload that does not parse");
        }
        if (st.next != 0) {
            return send_error(GS_BAD_STATE,
                              "UPLOAD after STREAM: a run either uploads or streams its input");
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
        ticks = ceil((double)(wd_ms != 0 ? wd_ms : cfg->watchdog_ms) * cfg->sample_rate / 1000.0);
        if (ticks >= 4294967295.0) {
            ticks = 4294967295.0;
        }
        if (mode == 1) {
            if (stream_capacity() == 0) {
                return send_error(GS_BAD_STATE, "START(stream) on a device that does not "
                                                "stream (its stream buffer is 0)");
            }
            if (stored != 0 || st.count == 0 || st.next > samples) {
                sprintf(text,
                        "START(stream) of %lu samples with %lu streamed: send the first "
                        "chunks with STREAM before START",
                        (unsigned long)samples, (unsigned long)st.next);
                return send_error(GS_BAD_STATE, text);
            }
            st.total = samples;
            r = play(samples, (uint32_t)ticks, 1);
            /* Each run streams its own input; chunks of one that ended early may still
             * be on their way. */
            stream_reset();
            st.leftovers = last_run.abort_code != 0;
            return r;
        }
        if (samples != stored || stored == 0) {
            sprintf(text, "START(play) of %lu samples with %lu stored", (unsigned long)samples,
                    (unsigned long)stored);
            return send_error(GS_BAD_STATE, text);
        }
        r = play(samples, (uint32_t)ticks, 0);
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
    stream_reset();
    st.leftovers = 0;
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
