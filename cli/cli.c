/* cli.c — flag parsing, thread counts, progress on stderr, JSON strings and the clock the
 * tools share (cli_internal.h). */
#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#include "cli/cli_internal.h"
#include "format/common/atomic_internal.h"

/* Parses a whole base-10 integer in [lo, hi]; see header. */
int tw_cli_parse_long(const char *prog, const char *flag, const char *s, long lo, long hi,
                      long *out)
{
    char *end = NULL;
    errno = 0;
    long v = s ? strtol(s, &end, 10) : 0;
    if (!s || !*s || *end || errno || v < lo || v > hi) {
        fprintf(stderr, "%s: %s: '%s' is not an integer in [%ld, %ld]\n", prog, flag,
                s ? s : "(missing)", lo, hi);
        return -1;
    }
    *out = v;
    return 0;
}

/* Parses a whole finite double in [lo, hi]; see header. */
int tw_cli_parse_double(const char *prog, const char *flag, const char *s, double lo,
                        double hi, double *out)
{
    char *end = NULL;
    errno = 0;
    double v = s ? strtod(s, &end) : 0.0;
    if (!s || !*s || *end || errno || !isfinite(v) || v < lo || v > hi) {
        fprintf(stderr, "%s: %s: '%s' is not a number in [%g, %g]\n", prog, flag,
                s ? s : "(missing)", lo, hi);
        return -1;
    }
    *out = v;
    return 0;
}

/* Checks every output path's folder; see header. */
int tw_cli_check_outputs(const char *prog, const char *const *paths, size_t n)
{
    for (size_t i = 0; i < n; i++) {
        tw_error e = {0};
        if (paths[i] && tw_output_dir_check(paths[i], &e) != TW_OK) {
            fprintf(stderr, "%s: %s\n", prog, e.message);
            return -1;
        }
    }
    return 0;
}

/* 1 once the unknown-flag line (which already points to --help) was printed. */
static int tw_cli_help_said;

/* Prints the unknown-flag message; see header. */
void tw_cli_unknown_flag(const char *prog, const char *flag)
{
    fprintf(stderr, "%s: unknown flag '%s'; see %s --help\n", prog, flag, prog);
    tw_cli_help_said = 1;
}

/* Reports a valued flag without its value, or an unknown one; see header. */
int tw_cli_no_value(const char *prog, const char *flag, const char *const *valued, size_t n)
{
    for (size_t k = 0; k < n; k++) {
        if (strcmp(flag, valued[k])) continue;
        fprintf(stderr, "%s: %s needs a value; see %s --help\n", prog, flag, prog);
        tw_cli_help_said = 1;
        return TW_EXIT_USAGE;
    }
    tw_cli_unknown_flag(prog, flag);
    return TW_EXIT_USAGE;
}

/* Looks a flag up in a command's table; see header. */
const tw_cli_flag *tw_cli_flag_lookup(const char *prog, const tw_cli_flag *table, size_t n,
                                      const char *flag, int has_value)
{
    for (size_t k = 0; k < n; k++) {
        if (strcmp(flag, table[k].name)) continue;
        if (table[k].valued && !has_value) {
            tw_cli_no_value(prog, flag, &table[k].name, 1);
            return NULL;
        }
        return &table[k];
    }
    tw_cli_unknown_flag(prog, flag);
    return NULL;
}

/* Prints the pointer to --help unless the unknown-flag line did; see header. */
void tw_cli_see_help(const char *prog)
{
    if (!tw_cli_help_said) fprintf(stderr, "(see %s --help)\n", prog);
    tw_cli_help_said = 1;
}

/* Returns n, or the online core count (at least 1) when n is 0. */
unsigned tw_cli_threads(long n)
{
    if (n > 0) return (unsigned)n;
    long c = sysconf(_SC_NPROCESSORS_ONLN);
    return c > 0 ? (unsigned)c : 1u;
}

/* Starts progress reporting; see header. */
void tw_progress_start(tw_progress *p, const char *label, uint64_t total, int quiet)
{
    *p = (tw_progress){
        .label = label,
        .total = total ? total : 1,
        .start = tw_now_seconds(),
        .enabled = !quiet,
        .terminal = isatty(STDERR_FILENO),
    };
}

/* Prints the plain line for `done` when it reaches a tenth not reported yet. */
static void tw_progress_line(tw_progress *p, uint64_t done, double now)
{
    uint64_t T = p->total ? p->total : 1, d = done < T ? done : T;
    unsigned tenths = (unsigned)(d * 10 / T); /* exact: d <= T < 2^57 units */
    if (tenths <= p->tenths) return;
    p->tenths = tenths;
    fprintf(stderr, "%s: %u%% (%llu/%llu) %.1f s\n", p->label, (unsigned)(d * 100 / T),
            (unsigned long long)d, (unsigned long long)T, now - p->start);
    fflush(stderr);
}

/* Redraws the terminal bar when due. */
static void tw_progress_bar(tw_progress *p, uint64_t done, double now)
{
    double el = now - p->start;
    if (el < 1.0 || now - p->last_draw < 0.1) return;
    p->last_draw = now;
    double frac = done >= p->total ? 1.0 : (double)done / (double)p->total;
    int width = 30, fill = (int)(frac * width);
    char bar[31];
    for (int i = 0; i < width; i++) bar[i] = i < fill ? '#' : '.';
    bar[width] = '\0';
    double eta = frac > 0.0 ? el * (1.0 - frac) / frac : 0.0;
    fprintf(stderr, "\r%s [%s] %5.1f%%  %.0fs elapsed, ETA %.0fs   ", p->label, bar,
            100.0 * frac, el, eta);
    fflush(stderr);
    p->drawn = 1;
}

/* Reports progress as a bar or a plain line; see header. */
void tw_progress_update(tw_progress *p, uint64_t done)
{
    if (!p->enabled) return;
    double now = tw_now_seconds();
    if (p->terminal) tw_progress_bar(p, done, now);
    else tw_progress_line(p, done, now);
}

/* Clears the bar line; see header. */
void tw_progress_finish(tw_progress *p)
{
    if (p->enabled && p->terminal && p->drawn) {
        fprintf(stderr, "\r%*s\r", 79, "");
        fflush(stderr);
    }
    p->drawn = 0;
}

/* Adapts a tw_progress to tw_progress_fn; see header. */
int tw_progress_callback(void *bar, uint64_t done, uint64_t total)
{
    tw_progress *p = bar;
    p->total = total ? total : 1;
    tw_progress_update(p, done);
    return 0;
}

/* Writes a JSON string literal; see cli_internal.h. */
void tw_cli_json_bytes(FILE *fp, const char *s, size_t n, int ascii)
{
    fputc('"', fp);
    for (size_t i = 0; i < n; i++) {
        unsigned char c = (unsigned char)s[i];
        if (c == '"' || c == '\\') fprintf(fp, "\\%c", c);
        else if (c == '\n') fputs("\\n", fp);
        else if (c < 0x20 || (ascii && c >= 0x7f)) fprintf(fp, "\\u%04x", c);
        else fputc(c, fp);
    }
    fputc('"', fp);
}

/* Writes a C string as a JSON string literal; see cli_internal.h. */
void tw_cli_json_string(FILE *fp, const char *s, int ascii)
{
    tw_cli_json_bytes(fp, s, strlen(s), ascii);
}
