/*
 * lcm_peer: the C (liblcm) side of `apprentice bench lcm`.
 *
 * Built at bench time by the driver against the liblcm shipped in the PyPI `lcm` wheel:
 *   gcc -O2 -o lcm_peer tools/bench/lcm_peer.c -I$SP/include -L$SP/lib -Wl,-rpath,$SP/lib -llcm
 * (SP = .venv/lib/python3.11/site-packages). Only ever run inside tools/netns-run.
 *
 *   lcm_peer URL echo [SECONDS] [CAPACITY]  republish every BENCH_PING payload unchanged on
 *                                   BENCH_PONG, until SECONDS without a ping (default 5)
 *   lcm_peer URL ping SIZE N        N round trips of SIZE-byte payloads, one at a time; prints
 *                                   one line per round trip: "rtt_ns <ns>" (lost: "lost")
 *   lcm_peer URL sink COUNT [IDLE_MS] [CAPACITY]
 *                                   count BENCH_PING messages until COUNT or IDLE_MS without a
 *                                   message (default 1000); prints one summary line
 *   lcm_peer URL flood SIZE N       publish N SIZE-byte payloads on BENCH_PING as fast as possible
 *
 * Payloads are raw bytes; the first 8 hold the sequence number (little endian) so the pinger
 * can recognise its own pong. The same format is used by the Rust peer
 * (`apprentice bench lcm-peer`), so both implementations move identical bytes.
 */
#define _POSIX_C_SOURCE 200809L
#include <lcm/lcm.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

static int64_t now_ns(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (int64_t) ts.tv_sec * 1000000000LL + ts.tv_nsec;
}

static uint64_t get_seq(const void *data, uint32_t size)
{
    uint64_t s = 0;
    if (size >= 8)
        memcpy(&s, data, 8);
    return s;
}

static lcm_t *g_lcm;

/* ---- echo ---- */
static int64_t g_echoed;
static void on_ping_echo(const lcm_recv_buf_t *rbuf, const char *channel, void *user)
{
    (void) channel;
    (void) user;
    lcm_publish(g_lcm, "BENCH_PONG", rbuf->data, rbuf->data_size);
    g_echoed++;
}

/* ---- ping ---- */
static uint64_t g_want_seq;
static int g_got;
static void on_pong(const lcm_recv_buf_t *rbuf, const char *channel, void *user)
{
    (void) channel;
    (void) user;
    if (get_seq(rbuf->data, rbuf->data_size) == g_want_seq)
        g_got = 1;
}

/* ---- sink ---- */
static int64_t g_count, g_bytes, g_first_ns, g_last_ns;
static uint64_t g_max_seq;
static void on_ping_sink(const lcm_recv_buf_t *rbuf, const char *channel, void *user)
{
    (void) channel;
    (void) user;
    int64_t t = now_ns();
    if (g_count == 0)
        g_first_ns = t;
    g_last_ns = t;
    g_count++;
    g_bytes += rbuf->data_size;
    uint64_t s = get_seq(rbuf->data, rbuf->data_size);
    if (s > g_max_seq)
        g_max_seq = s;
}

static void usage(void)
{
    fprintf(stderr, "usage: lcm_peer URL echo [SECONDS] [CAPACITY] | ping SIZE N | "
                    "sink COUNT [IDLE_MS] [CAPACITY] | flood SIZE N\n");
    exit(2);
}

int main(int argc, char **argv)
{
    if (argc < 3)
        usage();
    setvbuf(stdout, NULL, _IOFBF, 1 << 20);
    g_lcm = lcm_create(argv[1]);
    if (!g_lcm) {
        fprintf(stderr, "lcm_peer: lcm_create(%s) failed\n", argv[1]);
        return 1;
    }
    const char *mode = argv[2];
    if (!strcmp(mode, "echo")) {
        int secs = argc > 3 ? atoi(argv[3]) : 5;
        int cap = argc > 4 ? atoi(argv[4]) : 30;
        lcm_subscription_t *s = lcm_subscribe(g_lcm, "BENCH_PING", on_ping_echo, NULL);
        lcm_subscription_set_queue_capacity(s, cap);
        printf("ready\n");
        fflush(stdout);
        for (;;) {
            int r = lcm_handle_timeout(g_lcm, secs * 1000);
            if (r <= 0)
                break;
        }
        printf("echoed %lld\n", (long long) g_echoed);
    } else if (!strcmp(mode, "ping")) {
        if (argc < 5)
            usage();
        int size = atoi(argv[3]);
        long n = atol(argv[4]);
        if (size < 8)
            size = 8;
        uint8_t *buf = calloc(1, (size_t) size);
        for (int i = 8; i < size; i++)
            buf[i] = (uint8_t) (i * 7);
        lcm_subscribe(g_lcm, "BENCH_PONG", on_pong, NULL);
        for (long i = 0; i < n; i++) {
            g_want_seq = (uint64_t) i + 1;
            memcpy(buf, &g_want_seq, 8);
            g_got = 0;
            int64_t t0 = now_ns();
            lcm_publish(g_lcm, "BENCH_PING", buf, (unsigned) size);
            int64_t deadline = t0 + 1000000000LL;
            while (!g_got) {
                int64_t left_ms = (deadline - now_ns()) / 1000000;
                if (left_ms <= 0)
                    break;
                if (lcm_handle_timeout(g_lcm, (int) left_ms) < 0)
                    break;
            }
            if (g_got)
                printf("rtt_ns %lld\n", (long long) (now_ns() - t0));
            else
                printf("lost\n");
        }
        free(buf);
    } else if (!strcmp(mode, "sink")) {
        if (argc < 4)
            usage();
        long count = atol(argv[3]);
        int idle = argc > 4 ? atoi(argv[4]) : 1000;
        int cap = argc > 5 ? atoi(argv[5]) : 30;
        lcm_subscription_t *s = lcm_subscribe(g_lcm, "BENCH_PING", on_ping_sink, NULL);
        lcm_subscription_set_queue_capacity(s, cap);
        printf("ready\n");
        fflush(stdout);
        /* Wait (up to 30 s) for the first message, then until COUNT or IDLE ms of silence. */
        int64_t start = now_ns();
        while (g_count < count) {
            int to = g_count == 0 ? 100 : idle;
            int r = lcm_handle_timeout(g_lcm, to);
            if (r < 0)
                break;
            if (r == 0 && (g_count > 0 || now_ns() - start > 30000000000LL))
                break;
        }
        printf("sink count %lld bytes %lld first_ns %lld last_ns %lld max_seq %llu dropped -1\n",
               (long long) g_count, (long long) g_bytes, (long long) g_first_ns,
               (long long) g_last_ns, (unsigned long long) g_max_seq);
    } else if (!strcmp(mode, "flood")) {
        if (argc < 5)
            usage();
        int size = atoi(argv[3]);
        long n = atol(argv[4]);
        if (size < 8)
            size = 8;
        uint8_t *buf = calloc(1, (size_t) size);
        for (int i = 8; i < size; i++)
            buf[i] = (uint8_t) (i * 7);
        int64_t t0 = now_ns();
        long errors = 0;
        for (long i = 0; i < n; i++) {
            uint64_t seq = (uint64_t) i + 1;
            memcpy(buf, &seq, 8);
            if (lcm_publish(g_lcm, "BENCH_PING", buf, (unsigned) size) != 0)
                errors++;
        }
        int64_t t1 = now_ns();
        printf("flood sent %ld errors %ld elapsed_ns %lld\n", n, errors, (long long) (t1 - t0));
        free(buf);
    } else {
        usage();
    }
    fflush(stdout);
    lcm_destroy(g_lcm);
    return 0;
}
