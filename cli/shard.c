/* shard.c — --shard K/N | auto | auto:N: which part of a job this process makes, given on
 * the command line or read from a cluster launcher's environment (rules in
 * shard_internal.h, user documentation in docs/CLUSTER.md). */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "cli/cli_internal.h"
#include "cli/shard_internal.h"

/* A variable as read: absent, a decimal integer, or something else. */
typedef struct shard_var {
    const char *name;  /* variable name */
    const char *text;  /* its value (NULL: unset) */
    long value;        /* the integer, when text parsed */
} shard_var;

/* Reads variable `name` into *v; returns 0 (unset or a decimal integer ≤ 2^31) or -1 after
 * printing that its value is not one. */
static int shard_getenv(const char *prog, const char *name, shard_var *v)
{
    *v = (shard_var){.name = name, .text = getenv(name)};
    if (!v->text) return 0;
    const char *p = v->text;
    long x = 0;
    for (; *p >= '0' && *p <= '9' && x <= (1L << 31); p++) x = 10 * x + (*p - '0');
    if (p == v->text || *p || x > (1L << 31)) {
        fprintf(stderr, "%s: --shard auto: %s='%s' is not a non-negative integer\n", prog,
                name, v->text);
        return -1;
    }
    v->value = x;
    return 0;
}

/* Prints that variable `set` is set while `missing` is not (launcher `who`); returns -1. */
static int shard_partial(const char *prog, const shard_var *set, const char *missing,
                         const char *who)
{
    fprintf(stderr, "%s: --shard auto: %s=%s is set but %s is not (a partial %s environment)\n",
            prog, set->name, set->text, missing, who);
    return -1;
}

/* Checks a part k of n read from rank/size (names in the message); 0 or -1. */
static int shard_check(const char *prog, const shard_var *rank, long k, long n,
                       const char *size_desc)
{
    if (n < 1 || n > (long)TW_SHARD_MAX_COUNT) {
        fprintf(stderr, "%s: --shard auto: %s gives %ld parts (must be 1..%u)\n", prog, size_desc,
                n, TW_SHARD_MAX_COUNT);
        return -1;
    }
    if (k < 0 || k >= n) {
        fprintf(stderr, "%s: --shard auto: %s=%s gives part %ld, outside 0..%ld (%s = %ld)\n",
                prog, rank->name, rank->text, k, n - 1, size_desc, n);
        return -1;
    }
    return 0;
}

/* A rank/size launcher (Open MPI, PMI): 1 with (*k, *n), 0 when absent, -1 on a refusal. */
static int shard_rank_size(const char *prog, const char *rank_name, const char *size_name,
                           const char *who, long *k, long *n)
{
    shard_var r, s;
    if (shard_getenv(prog, rank_name, &r) || shard_getenv(prog, size_name, &s)) return -1;
    if (!r.text && !s.text) return 0;
    if (!s.text) return shard_partial(prog, &r, size_name, who);
    if (!r.text) return shard_partial(prog, &s, rank_name, who);
    if (shard_check(prog, &r, r.value, s.value, size_name)) return -1;
    *k = r.value, *n = s.value;
    return 1;
}

/* A Slurm job array: 1 with (*k, *n), 0 when absent, -1 on a refusal. */
static int shard_slurm(const char *prog, long *k, long *n)
{
    shard_var id, cnt, lo, hi, step;
    if (shard_getenv(prog, "SLURM_ARRAY_TASK_ID", &id) ||
        shard_getenv(prog, "SLURM_ARRAY_TASK_COUNT", &cnt) ||
        shard_getenv(prog, "SLURM_ARRAY_TASK_MIN", &lo) ||
        shard_getenv(prog, "SLURM_ARRAY_TASK_MAX", &hi) ||
        shard_getenv(prog, "SLURM_ARRAY_TASK_STEP", &step))
        return -1;
    if (!id.text && !cnt.text && !lo.text && !hi.text) return 0;
    const char *who = "Slurm array";
    if (!id.text) return shard_partial(prog, cnt.text ? &cnt : lo.text ? &lo : &hi,
                                       "SLURM_ARRAY_TASK_ID", who);
    if (!cnt.text && !(lo.text && hi.text))
        return shard_partial(prog, &id, lo.text ? "SLURM_ARRAY_TASK_MAX"
                                        : hi.text ? "SLURM_ARRAY_TASK_MIN"
                                                  : "SLURM_ARRAY_TASK_COUNT (or _MIN and _MAX)",
                             who);
    long st = step.text ? step.value : 1, base = lo.text ? lo.value : 0;
    if (st < 1) {
        fprintf(stderr, "%s: --shard auto: SLURM_ARRAY_TASK_STEP=%s must be at least 1\n", prog,
                step.text);
        return -1;
    }
    if (lo.text && hi.text && hi.value < lo.value) {
        fprintf(stderr, "%s: --shard auto: SLURM_ARRAY_TASK_MIN=%s exceeds SLURM_ARRAY_TASK_MAX=%s\n",
                prog, lo.text, hi.text);
        return -1;
    }
    long count = cnt.text ? cnt.value : (hi.value - lo.value) / st + 1;
    if (cnt.text && lo.text && hi.text && cnt.value != (hi.value - lo.value) / st + 1) {
        fprintf(stderr, "%s: --shard auto: SLURM_ARRAY_TASK_COUNT=%s but MIN=%s, MAX=%s, STEP=%ld "
                "span %ld tasks: the array is not one range (give --shard K/N)\n", prog,
                cnt.text, lo.text, hi.text, st, (hi.value - lo.value) / st + 1);
        return -1;
    }
    if (id.value < base || (id.value - base) % st) {
        fprintf(stderr, "%s: --shard auto: SLURM_ARRAY_TASK_ID=%s is not MIN=%ld plus a multiple "
                "of STEP=%ld\n", prog, id.text, base, st);
        return -1;
    }
    long part = (id.value - base) / st;
    if (shard_check(prog, &id, part, count, cnt.text ? "SLURM_ARRAY_TASK_COUNT"
                                                      : "SLURM_ARRAY_TASK_MIN..MAX"))
        return -1;
    *k = part, *n = count;
    return 1;
}

/* GNU parallel's PARALLEL_SEQ against an explicit n (0: none given): 1 with *k, 0 when
 * absent, -1 on a refusal. */
static int shard_parallel(const char *prog, long n, long *k)
{
    shard_var seq;
    if (shard_getenv(prog, "PARALLEL_SEQ", &seq)) return -1;
    if (!seq.text) return 0;
    if (!n) {
        fprintf(stderr, "%s: --shard auto: PARALLEL_SEQ=%s is set (GNU parallel), which does not "
                "say how many parts there are: give --shard auto:N\n", prog, seq.text);
        return -1;
    }
    if (seq.value < 1 || seq.value > n) {
        fprintf(stderr, "%s: --shard auto:%ld: PARALLEL_SEQ=%s is outside 1..%ld (GNU parallel "
                "numbers its jobs from 1)\n", prog, n, seq.text, n);
        return -1;
    }
    *k = seq.value - 1;
    return 1;
}

/* Reads the part from the environment for auto (n = 0) or auto:n; 0 or -1. */
static int shard_auto(const char *prog, long n, tw_shard *s)
{
    struct {
        const char *name;
        long k, n;
        int found;
    } src[4] = {{.name = "slurm-array"}, {.name = "openmpi"}, {.name = "pmi"},
                {.name = "gnu-parallel", .n = n}};
    src[0].found = shard_slurm(prog, &src[0].k, &src[0].n);
    src[1].found = shard_rank_size(prog, "OMPI_COMM_WORLD_RANK", "OMPI_COMM_WORLD_SIZE",
                                   "Open MPI", &src[1].k, &src[1].n);
    src[2].found = shard_rank_size(prog, "PMI_RANK", "PMI_SIZE", "PMI", &src[2].k, &src[2].n);
    src[3].found = shard_parallel(prog, n, &src[3].k);
    int first = -1;
    s->source[0] = 0;
    for (int i = 0; i < 4; i++) {
        if (src[i].found < 0) return -1;
        if (!src[i].found) continue;
        if (first < 0) first = i;
        if (src[i].k != src[first].k || src[i].n != src[first].n) {
            fprintf(stderr, "%s: --shard auto: launchers disagree: %s says part %ld of %ld, %s "
                    "part %ld of %ld (give --shard K/N)\n", prog, src[first].name, src[first].k,
                    src[first].n, src[i].name, src[i].k, src[i].n);
            return -1;
        }
        if (s->source[0]) strcat(s->source, "+");
        strcat(s->source, src[i].name);
    }
    if (first < 0) {
        fprintf(stderr, "%s: --shard auto%s: no launcher found: looked for SLURM_ARRAY_TASK_ID "
                "(with _COUNT or _MIN/_MAX), OMPI_COMM_WORLD_RANK/_SIZE, PMI_RANK/PMI_SIZE and "
                "PARALLEL_SEQ%s\n", prog, n ? ":N" : "", n ? "" : " (with auto:N)");
        return -1;
    }
    if (n && src[first].n != n) {
        fprintf(stderr, "%s: --shard auto:%ld: %s runs %ld parts, not %ld\n", prog, n,
                src[first].name, src[first].n, n);
        return -1;
    }
    s->index = (uint32_t)src[first].k;
    s->count = (uint32_t)src[first].n;
    return 0;
}

int tw_shard_parse(const char *prog, const char *value, tw_shard *s)
{
    *s = (tw_shard){.count = 1};
    const char *v = value ? value : "";
    if (!strcmp(v, "auto")) return shard_auto(prog, 0, s);
    if (!strncmp(v, "auto:", 5)) {
        long n;
        if (tw_cli_parse_long(prog, "--shard auto:N", v + 5, 1, TW_SHARD_MAX_COUNT, &n)) return -1;
        return shard_auto(prog, n, s);
    }
    char buf[64];
    long a, b;
    snprintf(buf, sizeof buf, "%s", v);
    char *sl = strchr(buf, '/');
    if (!sl) {
        fprintf(stderr, "%s: --shard: '%s' is not K/N, auto or auto:N\n", prog, v);
        return -1;
    }
    *sl = 0;
    if (tw_cli_parse_long(prog, "--shard (N)", sl + 1, 1, TW_SHARD_MAX_COUNT, &b) ||
        tw_cli_parse_long(prog, "--shard (K)", buf, 0, b - 1, &a))
        return -1;
    *s = (tw_shard){.index = (uint32_t)a, .count = (uint32_t)b, .source = "explicit"};
    return 0;
}

int tw_shard_name(const char *pattern, uint32_t k, char *out, size_t cap)
{
    size_t n = 0;
    int held = 0, any = 0;
    for (const char *p = pattern; *p; p++) {
        char num[16];
        const char *put = p;
        size_t len = 1;
        if (*p == '%') {
            any = 1;
            if (p[1] == '%') {
                p++;
            } else if (p[1] == 'd' && !held) {
                held = 1;
                len = (size_t)snprintf(num, sizeof num, "%u", (unsigned)k);
                put = num;
                p++;
            } else {
                return -1;
            }
        }
        if (n + len >= cap) return -1;
        memcpy(out + n, put, len);
        n += len;
    }
    if (!cap) return -1;
    out[n] = 0;
    return held ? 1 : any ? -1 : 0;
}
