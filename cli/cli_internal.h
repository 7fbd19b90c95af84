/* cli_internal.h — what the three tools (twgen, twsolve, twinfo), their tests and the
 * benchmarks share: strict number parsing for flags, the --threads rule, the stderr progress
 * bar, JSON string output and a monotonic clock.  Private: built into libtwcli.a, never into
 * libtriwave, which prints nothing and reports progress only through tw_progress_fn.
 *
 * Exit statuses of every tool: 0 ok, 1 failure, 2 usage error (TW_EXIT_*). */
#ifndef TW_CLI_INTERNAL_H
#define TW_CLI_INTERNAL_H

#include <stddef.h>
#include <stdint.h>
#include <stdio.h>

#include "triwave/common.h"

enum { TW_EXIT_OK = 0, TW_EXIT_FAILURE = 1, TW_EXIT_USAGE = 2 };

/* Parses all of s as a base-10 integer in [lo, hi] into *out; returns 0, or -1 after
 * printing "PROG: FLAG: 'S' is not an integer in [lo, hi]" to stderr. */
int tw_cli_parse_long(const char *prog, const char *flag, const char *s, long lo, long hi,
                      long *out);

/* Parses all of s as a finite double in [lo, hi]; same reporting as tw_cli_parse_long. */
int tw_cli_parse_double(const char *prog, const char *flag, const char *s, double lo,
                        double hi, double *out);

/* Returns the thread count for --threads N: N itself, or the number of online cores for 0. */
unsigned tw_cli_threads(long n);

/* Progress on stderr.  On a terminal: a bar with percentage and ETA, drawn once the job has
 * run over a second, redrawn at most 10 times a second, cleared by finish.  Otherwise (a pipe
 * or a file): one plain line each time the work crosses another tenth,
 *     "label: 40% (1234/3085) 12.3 s"
 * (percent rounded down, done/total units, seconds since start; totals below 2^57), so at
 * most 10 lines per job and a log shows progress from the start.  Nothing when quiet. */
typedef struct tw_progress {
    const char *label;   /* shown before the bar or line */
    uint64_t total;      /* units of work (callers may raise it before the first update) */
    double start;        /* monotonic seconds at start */
    double last_draw;    /* monotonic seconds of the last redraw (terminal) */
    int enabled;         /* 0 when quiet */
    int terminal;        /* 1: stderr is a terminal (bar); 0: plain lines */
    int drawn;           /* 1 once a bar was drawn (finish then clears the line) */
    unsigned tenths;     /* tenths of the work already reported by a plain line (0..10) */
} tw_progress;

/* Starts progress of `total` units (0 is read as 1); quiet != 0 silences it. */
void tw_progress_start(tw_progress *p, const char *label, uint64_t total, int quiet);

/* Reports that `done` units of total are complete (thread-safe enough: call from one
 * thread, e.g. inside an OpenMP master/critical section). */
void tw_progress_update(tw_progress *p, uint64_t done);

/* Clears the bar line if one was drawn (plain lines stay). */
void tw_progress_finish(tw_progress *p);

/* A tw_progress_fn (triwave/common.h) for library calls that report progress: `bar` is a
 * started tw_progress; sets its total and reports done.  Always returns 0 (never stops). */
int tw_progress_callback(void *bar, uint64_t done, uint64_t total);

/* Writes the n bytes at s to fp as a JSON string literal: quotes, backslashes, newlines and
 * control bytes escaped; with ascii != 0 bytes >= 0x7f too (\u00XX), so that arbitrary
 * bytes from a file still give valid ASCII JSON; otherwise they pass through (UTF-8). */
void tw_cli_json_bytes(FILE *fp, const char *s, size_t n, int ascii);

/* tw_cli_json_bytes of the NUL-terminated string s. */
void tw_cli_json_string(FILE *fp, const char *s, int ascii);

/* Checks the folder of every non-NULL output path in paths[0..n) (tw_output_dir_check);
 * returns 0, or -1 after printing "PROG: output P: directory D/ is missing" (or "is not a
 * directory", "is not writable") to stderr.  Tools call it before any work; exit 1 then. */
int tw_cli_check_outputs(const char *prog, const char *const *paths, size_t n);

/* Prints "PROG: unknown flag 'FLAG'; see PROG --help" to stderr (the one convention of
 * twgen, twsolve and twinfo, whose callers then exit TW_EXIT_USAGE). */
void tw_cli_unknown_flag(const char *prog, const char *flag);

/* Reports flag, given last with no value after it: "PROG: FLAG needs a value; see PROG
 * --help" when it is one of valued[0..n) (the flags that take a value), else the unknown-flag
 * line (tw_cli_unknown_flag), so an unknown flag is called unknown wherever it stands.
 * Returns TW_EXIT_USAGE. */
int tw_cli_no_value(const char *prog, const char *flag, const char *const *valued, size_t n);

/* Comma lists (list.c).  A list is one or more non-empty items separated by single commas:
 * no empty item (",," or a leading comma), no trailing comma, at most max items.  On bad
 * input each function prints one line to stderr, "PROG: FLAG: 'S' is empty" (or "has an
 * empty item (item K)", "ends with a comma", "has too many items (at most MAX)", or an
 * item's own tw_cli_parse_* message) and returns -1.
 *
 * tw_cli_split_list: on success returns the count n and sets *buf to a malloc'd copy of s
 * cut at the commas, items[0..n) pointing into it (items holds max pointers; the caller
 * frees *buf).  On failure *buf is NULL. */
int tw_cli_split_list(const char *prog, const char *flag, const char *s, size_t max,
                      char **buf, char **items);

/* Parses the comma list s of integers in [lo, hi] into out[0..n) (out holds max); returns n
 * or -1 (the rules and messages above; an item as tw_cli_parse_long). */
int tw_cli_parse_long_list(const char *prog, const char *flag, const char *s, long lo, long hi,
                           size_t max, long *out);

/* The same for finite numbers in [lo, hi] (tw_cli_parse_double). */
int tw_cli_parse_double_list(const char *prog, const char *flag, const char *s, double lo,
                             double hi, size_t max, double *out);

/* One flag of a command: its name and whether a value follows it.  A command lists its flags
 * once in a table, which is then the one place that says which flags take a value. */
typedef struct tw_cli_flag {
    const char *name; /* "--threads", "-q" */
    int valued;       /* 1: the next argument is its value */
} tw_cli_flag;

/* Returns flag's entry in table[0..n), or NULL after printing the unknown-flag line
 * (tw_cli_unknown_flag) or, for a valued flag with no argument after it (has_value 0),
 * "PROG: FLAG needs a value; see PROG --help" (tw_cli_no_value); the caller then exits
 * TW_EXIT_USAGE. */
const tw_cli_flag *tw_cli_flag_lookup(const char *prog, const tw_cli_flag *table, size_t n,
                                      const char *flag, int has_value);

/* Prints "(see PROG --help)" to stderr after a usage error's own message, unless
 * tw_cli_unknown_flag already pointed there. */
void tw_cli_see_help(const char *prog);

/* The monotonic clock, tw_now_seconds(), lives below every layer. */
#include "format/common/clock_internal.h"

#endif
