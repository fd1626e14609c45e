/* Firmware-in-the-loop main: one control step per message from the host, over semihosting stdio.
 *
 * Built with -DZG_HEADER='"P.h"' -DZG_PREFIX=P. Messages are lines of hexadecimal 32-bit words:
 *   host:     S <seq> <w_0> ... <w_{5 N W - 1}> <check>   (q, qd, qr, qdr, qddr; W words per value)
 *   firmware: T <seq> <w_0> ... <w_{N W - 1}> <check>     (tau), or E <seq> <reason> on a bad message
 * <check> is FNV-1a over the sequence number and the words. Q ends the run.
 */
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include ZG_HEADER

#define ZG_CAT2(a, b) a##b
#define ZG_CAT(a, b) ZG_CAT2(a, b)
#define ZG_REAL ZG_CAT(ZG_PREFIX, _real)
#define ZG_STATE ZG_CAT(ZG_PREFIX, _state)
#define WORDS (sizeof(ZG_REAL) / 4u)
#define IN_WORDS (5u * ZG_N * WORDS)
#define OUT_WORDS (ZG_N * WORDS)

extern void initialise_monitor_handles(void);
void zg_marker_begin(void) __attribute__((noinline));
void zg_marker_end(void) __attribute__((noinline));

/* the instruction trace counts what runs between these two */
void zg_marker_begin(void)
{
    __asm volatile("");
}

void zg_marker_end(void)
{
    __asm volatile("");
}

static uint32_t check(uint32_t seq, const uint32_t *w, unsigned n)
{
    uint32_t h = 2166136261u;
    unsigned i;
    h = (h ^ seq) * 16777619u;
    for (i = 0; i < n; ++i) {
        h = (h ^ w[i]) * 16777619u;
    }
    return h;
}

static char line[64 + 9 * (IN_WORDS + 2)];
static uint32_t in[IN_WORDS], out[OUT_WORDS];

int main(void)
{
    static ZG_STATE s;
    ZG_REAL x[5][ZG_N], tau[ZG_N];
    initialise_monitor_handles();
    ZG_CAT(ZG_PREFIX, _init)(&s);
    printf("R %u %u\n", (unsigned)ZG_N, (unsigned)WORDS);
    fflush(stdout);
    while (fgets(line, sizeof line, stdin) != NULL) {
        char *p = line + 1, *end;
        unsigned long seq;
        unsigned i;
        int bad = 0;
        if (line[0] == 'Q') {
            break;
        }
        seq = strtoul(p, &end, 16);
        if (line[0] != 'S' || end == p) {
            printf("E 0 not-a-sample\n");
            fflush(stdout);
            continue;
        }
        for (i = 0; i < IN_WORDS && !bad; ++i) {
            p = end;
            in[i] = (uint32_t)strtoul(p, &end, 16);
            bad = end == p;
        }
        p = end;
        if (bad || (uint32_t)strtoul(p, &end, 16) != check((uint32_t)seq, in, IN_WORDS) || end == p) {
            printf("E %lx %s\n", seq, bad ? "truncated" : "checksum");
            fflush(stdout);
            continue;
        }
        memcpy(x, in, sizeof x);
        zg_marker_begin();
        ZG_CAT(ZG_PREFIX, _step)(&s, x[0], x[1], x[2], x[3], x[4], tau);
        zg_marker_end();
        memcpy(out, tau, sizeof out);
        printf("T %lx", seq);
        for (i = 0; i < OUT_WORDS; ++i) {
            printf(" %lx", (unsigned long)out[i]);
        }
        printf(" %lx\n", (unsigned long)check((uint32_t)seq, out, OUT_WORDS));
        fflush(stdout);
    }
    exit(0);
}
