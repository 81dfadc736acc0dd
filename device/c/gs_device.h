/* gs_device.h - the device side of the gimbal device protocol, version 1
 * (docs/device-protocol.md): HELLO -> CAPS, UPLOAD (checked against the limits) -> ACK,
 * START (play from memory) -> DATA blocks while playing on the device clock -> DONE;
 * streaming: STREAM chunks (checked) into a ring buffer -> ACK with the samples buffered,
 * START (stream) -> DATA while the host keeps the ring filled -> DONE, an empty ring an
 * underrun; PING -> PONG; ABORT, a watchdog on the link and an angle limit, each ending the
 * run with a ramp to 0 V at the slew limit.
 *
 * Portable C99, no malloc: every buffer is static, the input store holds GS_MAX_SAMPLES
 * samples and the stream ring GS_STREAM_BUFFER (compile-time constants). The port provides
 * hal.h and gs_link.h. */
#ifndef GS_DEVICE_H
#define GS_DEVICE_H

#include <stdint.h>

#ifndef GS_MAX_SAMPLES
#define GS_MAX_SAMPLES 65536u
#endif
/* Samples of the stream ring (8 bytes each); gs_config.stream_buffer may use fewer. */
#ifndef GS_STREAM_BUFFER
#define GS_STREAM_BUFFER 8192u
#endif
/* Recorded channels (outputs + extras) at most. */
#ifndef GS_MAX_CHANNELS
#define GS_MAX_CHANNELS 8u
#endif
/* Samples of one DATA block: 0.1 s at 2500 Hz. */
#define GS_BLOCK 250u

/* Error and abort codes. */
#define GS_BAD_FRAME 1u
#define GS_BAD_STATE 2u
#define GS_LIMIT 3u
#define GS_TOO_LONG 4u
#define GS_ANGLE 5u
#define GS_WATCHDOG 6u
#define GS_UNDERRUN 7u
#define GS_VERSION_CODE 8u
#define GS_HOST_ABORT 9u

/* What the device is and allows: its CAPS. One input (the DAC). */
typedef struct {
    const char *name;
    double sample_rate; /* Hz */
    const char *input_name, *input_unit;
    unsigned outputs, extras; /* outputs + extras <= GS_MAX_CHANNELS */
    const char *channel_names[GS_MAX_CHANNELS]; /* outputs, then extras */
    const char *channel_units[GS_MAX_CHANNELS];
    uint32_t max_samples; /* 0 or more than GS_MAX_SAMPLES: GS_MAX_SAMPLES */
    uint32_t stream_buffer; /* samples of the stream ring, 0: no streaming; more than
                               GS_STREAM_BUFFER: GS_STREAM_BUFFER */
    uint32_t stream_wait_ms; /* 0 on a real clock: a tick that finds the ring empty is an
                                underrun. A port whose ticks are not real time (the stub's
                                fast mode) sets how long an empty ring waits for the host:
                                the ms of link silence, in 1 ms reads, before it underruns */
    double u_max;         /* V */
    double slew_max;      /* V/s */
    double angle_limit;   /* rad, 0: none */
    int angle_channel;    /* index of the angle in the recorded channels, -1: none */
    uint32_t watchdog_ms; /* default, when START says 0 */
} gs_config;

/* How the last run ended. */
typedef struct {
    uint32_t samples;    /* played */
    uint32_t late_ticks; /* counted by gs_note_late_tick */
    uint32_t overruns;   /* always 0: a DATA frame that cannot be written ends the run */
    uint32_t underruns;  /* 0 or 1: an empty stream ring aborts the run */
    unsigned streamed;   /* 1: the run played from the stream ring */
    uint16_t abort_code; /* 0: complete */
    double last_u;       /* the DAC when the run ended, V */
    uint32_t ramp_ticks; /* ticks of the ramp to 0 V */
} gs_run_log;

/* Serves one host over the link until it hangs up (returns 0) or the device ends the
 * session with an ERROR (returns its code). The DAC is at 0 V whenever it returns. */
int gs_device_serve(const gs_config *config);

/* Called by the port's hal_wait_tick when a tick came later than half a period. */
void gs_note_late_tick(void);

/* The log of the last run (all zero before the first). */
const gs_run_log *gs_last_run(void);

#endif
