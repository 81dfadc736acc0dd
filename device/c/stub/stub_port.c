/* stub_port.c - a POSIX test port of the reference gimbal device: a TCP server on
 * 127.0.0.1 for the link, the stub plant of stub_plant.h for the hardware layer, ticks as
 * fast as possible (or on a realtime clock with --realtime).
 *
 * gs_stub [--port N] [--realtime] [--angle-limit RAD] [--slew-max V/s] [--dac-log PATH]
 *         [--max-samples N] [--stream-buffer N]
 * Prints "port N" on stdout once it listens, serves one host, then prints
 * "end CODE samples N abort CODE ramp TICKS late N underruns N streamed 0|1" and exits 0. */
#define _POSIX_C_SOURCE 200809L

#include "../gs_device.h"
#include "../gs_link.h"
#include "../hal.h"
#include "stub_plant.h"

#include <arpa/inet.h>
#include <errno.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <poll.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <time.h>
#include <unistd.h>

static int conn = -1;
static int realtime = 0;
static struct timespec next_tick;
static double dac = 0.0, rate = 0.0, angle = 0.0;
static FILE *dac_log = NULL;

/* --- the byte transport --- */

long gs_link_read(uint8_t *buf, size_t n, uint32_t timeout_ms)
{
    struct pollfd p;
    ssize_t got;
    int r;
    p.fd = conn;
    p.events = POLLIN;
    p.revents = 0;
    do {
        r = poll(&p, 1, (int)timeout_ms);
    } while (r < 0 && errno == EINTR);
    if (r < 0) {
        return -1;
    }
    if (r == 0) {
        return 0;
    }
    do {
        got = recv(conn, buf, n, 0);
    } while (got < 0 && errno == EINTR);
    return got <= 0 ? -1 : (long)got;
}

int gs_link_write(const uint8_t *buf, size_t n)
{
    while (n > 0) {
        ssize_t sent = send(conn, buf, n, 0);
        if (sent < 0 && errno == EINTR) {
            continue;
        }
        if (sent <= 0) {
            return -1;
        }
        buf += sent;
        n -= (size_t)sent;
    }
    return 0;
}

/* --- the hardware layer, on the stub plant --- */

void hal_write_dac(double u)
{
    dac = u;
    if (dac_log != NULL) {
        fprintf(dac_log, "%.17g\n", u);
    }
}

void hal_read_sensors(double *values)
{
    values[0] = rate;
    values[1] = angle;
}

void hal_wait_tick(void)
{
    if (realtime) {
        struct timespec now;
        long period_ns = (long)(1e9 / STUB_FS);
        long late_ns;
        next_tick.tv_nsec += period_ns;
        while (next_tick.tv_nsec >= 1000000000L) {
            next_tick.tv_nsec -= 1000000000L;
            next_tick.tv_sec++;
        }
        while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &next_tick, NULL) == EINTR) {
        }
        clock_gettime(CLOCK_MONOTONIC, &now);
        late_ns = (long)(now.tv_sec - next_tick.tv_sec) * 1000000000L +
                  (now.tv_nsec - next_tick.tv_nsec);
        if (late_ns > period_ns / 2) {
            gs_note_late_tick();
        }
    }
    /* The period that ends now, with the DAC held at its value. */
    rate = STUB_A * rate + STUB_B * dac;
    angle = angle + rate * STUB_DT;
}

int main(int argc, char **argv)
{
    static gs_config cfg;
    struct sockaddr_in addr;
    socklen_t len = sizeof addr;
    int port = 0, listener, one = 1, i, code;
    const gs_run_log *log;

    cfg.name = "gs_stub (C reference device, stub plant)";
    cfg.sample_rate = STUB_FS;
    cfg.input_name = "u";
    cfg.input_unit = "V";
    cfg.outputs = 1;
    cfg.extras = 1;
    cfg.channel_names[0] = "y";
    cfg.channel_units[0] = "rad/s";
    cfg.channel_names[1] = "angle";
    cfg.channel_units[1] = "rad";
    cfg.max_samples = GS_MAX_SAMPLES;
    cfg.stream_buffer = GS_STREAM_BUFFER;
    cfg.u_max = 10.0;
    cfg.slew_max = 2.0 * 10.0 * STUB_FS;
    cfg.angle_limit = 0.0;
    cfg.angle_channel = 1;
    cfg.watchdog_ms = 500;

    for (i = 1; i < argc; i++) {
        if (strcmp(argv[i], "--port") == 0 && i + 1 < argc) {
            port = atoi(argv[++i]);
        } else if (strcmp(argv[i], "--realtime") == 0) {
            realtime = 1;
        } else if (strcmp(argv[i], "--angle-limit") == 0 && i + 1 < argc) {
            cfg.angle_limit = atof(argv[++i]);
        } else if (strcmp(argv[i], "--slew-max") == 0 && i + 1 < argc) {
            cfg.slew_max = atof(argv[++i]);
        } else if (strcmp(argv[i], "--max-samples") == 0 && i + 1 < argc) {
            cfg.max_samples = (uint32_t)strtoul(argv[++i], NULL, 10);
        } else if (strcmp(argv[i], "--stream-buffer") == 0 && i + 1 < argc) {
            cfg.stream_buffer = (uint32_t)strtoul(argv[++i], NULL, 10);
        } else if (strcmp(argv[i], "--dac-log") == 0 && i + 1 < argc) {
            dac_log = fopen(argv[++i], "w");
            if (dac_log == NULL) {
                perror("dac log");
                return 2;
            }
        } else {
            fprintf(stderr, "usage: gs_stub [--port N] [--realtime] [--angle-limit RAD] "
                            "[--slew-max V/s] [--dac-log PATH] [--max-samples N] "
                            "[--stream-buffer N]\n");
            return 2;
        }
    }
    /* Fast ticks are no clock: an empty stream ring waits for the host (up to the default
     * watchdog time of link silence) instead of underrunning at once. */
    cfg.stream_wait_ms = realtime ? 0u : cfg.watchdog_ms;
    signal(SIGPIPE, SIG_IGN);
    listener = socket(AF_INET, SOCK_STREAM, 0);
    if (listener < 0) {
        perror("socket");
        return 1;
    }
    setsockopt(listener, SOL_SOCKET, SO_REUSEADDR, &one, sizeof one);
    memset(&addr, 0, sizeof addr);
    addr.sin_family = AF_INET;
    addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    addr.sin_port = htons((uint16_t)port);
    if (bind(listener, (struct sockaddr *)&addr, sizeof addr) != 0 || listen(listener, 1) != 0 ||
        getsockname(listener, (struct sockaddr *)&addr, &len) != 0) {
        perror("bind");
        return 1;
    }
    printf("port %u\n", (unsigned)ntohs(addr.sin_port));
    fflush(stdout);
    conn = accept(listener, NULL, NULL);
    if (conn < 0) {
        perror("accept");
        return 1;
    }
    setsockopt(conn, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);
    clock_gettime(CLOCK_MONOTONIC, &next_tick);
    code = gs_device_serve(&cfg);
    log = gs_last_run();
    printf("end %d samples %lu abort %u ramp %lu late %lu underruns %lu streamed %u\n", code,
           (unsigned long)log->samples, (unsigned)log->abort_code,
           (unsigned long)log->ramp_ticks, (unsigned long)log->late_ticks,
           (unsigned long)log->underruns, log->streamed);
    fflush(stdout);
    if (dac_log != NULL) {
        fclose(dac_log);
    }
    close(conn);
    close(listener);
    return 0;
}
