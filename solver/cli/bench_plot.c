/* bench_plot.c — reports of `twsolve bench`: the Markdown summary table and a hand-written
 * SVG log-log plot of relative RMS error against time per vertex, one curve (the Pareto
 * front: no other configuration of the family is both faster and more accurate) per family. */
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#include "format/common/atomic_internal.h"
#include "solver/cli/bench_plot_internal.h"

uint64_t bench_file_size(const char *path)
{
    struct stat st;
    return stat(path, &st) == 0 ? (uint64_t)st.st_size : 0;
}

/* Returns 1 when rows a and b belong to the same panel (mesh and light). */
static int same_panel(const bench_row *a, const bench_row *b)
{
    return !strcmp(a->mesh, b->mesh) && !strcmp(a->light, b->light);
}

/* Prints a configuration's budgets as "v/rho/l eps". */
static void print_budgets(FILE *fp, const bench_row *r)
{
    fprintf(fp, "%ld/%ld/%ld", r->bv, r->br, r->bl);
    if (!strcmp(r->path, "tensor")) fprintf(fp, " ε=%g", r->eps);
}

void bench_print_table(FILE *fp, const bench_row *rows, size_t n)
{
    for (size_t p = 0; p < n; p++) {
        int first = 1;
        for (size_t q = 0; q < p; q++) first &= !same_panel(&rows[q], &rows[p]);
        if (!first) continue;
        fprintf(fp, "\n### %s under %s (L = %u, %zu vertices evaluated, %u threads)\n\n",
                rows[p].mesh, rows[p].light, rows[p].level, rows[p].vertices, rows[p].threads);
        fprintf(fp, "| family V/L/ρ | configs | smallest error (CPU µs/vertex; budgets V/ρ/L) | "
                    "fastest ≤ 1%% error: CPU µs/vertex, M evals/s per core (budgets) | "
                    "fastest ≤ 5%% |\n"
                    "|---|---|---|---|---|\n");
        for (size_t a = p; a < n; a++) {
            if (!same_panel(&rows[a], &rows[p])) continue;
            int seen = 0;
            for (size_t b = p; b < a; b++)
                seen |= same_panel(&rows[b], &rows[p]) && !strcmp(rows[b].label, rows[a].label);
            if (seen) continue;
            const bench_row *best = NULL, *f1 = NULL, *f5 = NULL;
            size_t count = 0;
            for (size_t b = a; b < n; b++) {
                const bench_row *r = &rows[b];
                if (!same_panel(r, &rows[p]) || strcmp(r->label, rows[a].label)) continue;
                count++;
                if (!best || r->err < best->err) best = r;
                if (r->err <= 0.01 && (!f1 || r->cpu_us < f1->cpu_us)) f1 = r;
                if (r->err <= 0.05 && (!f5 || r->cpu_us < f5->cpu_us)) f5 = r;
            }
            fprintf(fp, "| %s | %zu | %.4f (%.3g; ", rows[a].label, count, best->err,
                    best->cpu_us);
            print_budgets(fp, best);
            fprintf(fp, ") | ");
            if (f1) {
                fprintf(fp, "%.3g, %.3g (", f1->cpu_us, 1.0 / f1->cpu_us);
                print_budgets(fp, f1);
                fprintf(fp, ")");
            } else fprintf(fp, "not reached");
            fprintf(fp, " | ");
            if (f5) {
                fprintf(fp, "%.3g (", f5->cpu_us);
                print_budgets(fp, f5);
                fprintf(fp, ")");
            } else fprintf(fp, "not reached");
            fprintf(fp, " |\n");
        }
    }
}

int bench_write_table(const char *path, const bench_row *rows, size_t n, tw_error *err)
{
    tw_atomic_file af;
    if (tw_atomic_open(&af, path, err) != TW_OK) return -1;
    bench_print_table(af.fp, rows, n);
    return tw_atomic_commit(&af, err) == TW_OK ? 0 : -1;
}

/* Writes s to fp with XML special characters escaped. */
static void xml_text(FILE *fp, const char *s)
{
    for (; *s; s++) {
        if (*s == '<') fputs("&lt;", fp);
        else if (*s == '>') fputs("&gt;", fp);
        else if (*s == '&') fputs("&amp;", fp);
        else fputc(*s, fp);
    }
}

/* qsort order of row pointers: time ascending, then error ascending. */
static int row_time_cmp(const void *a, const void *b)
{
    const bench_row *x = *(const bench_row *const *)a, *y = *(const bench_row *const *)b;
    if (x->cpu_us != y->cpu_us) return x->cpu_us < y->cpu_us ? -1 : 1;
    return (x->err > y->err) - (x->err < y->err);
}

int bench_write_svg(const char *path, const bench_row *rows, size_t n, tw_error *err)
{
    static const char *palette[] = {"#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd",
                                    "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22", "#17becf"};
    const double pw = 520, ph = 380, ml = 70, mr = 230, mt = 40, mb = 55;
    size_t panels = 0, *first = malloc((n ? n : 1) * sizeof *first);
    const bench_row **sel = malloc((n ? n : 1) * sizeof *sel);
    if (!first || !sel) {
        free(first), free(sel);
        return -1;
    }
    for (size_t p = 0; p < n; p++) {
        int is_first = 1;
        for (size_t q = 0; q < p; q++) is_first &= !same_panel(&rows[q], &rows[p]);
        if (is_first) first[panels++] = p;
    }
    size_t cols = panels > 1 ? 2 : 1, prow = (panels + cols - 1) / cols;
    double W = cols * (pw + ml + mr), H = (prow ? prow : 1) * (ph + mt + mb);
    tw_atomic_file af;
    if (tw_atomic_open(&af, path, err) != TW_OK) {
        free(first), free(sel);
        return -1;
    }
    FILE *fp = af.fp;
    fprintf(fp, "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n<svg xmlns=\"http://www.w3.org/2000/svg\" "
                "width=\"%.0f\" height=\"%.0f\" font-family=\"sans-serif\" font-size=\"12\">\n"
                "<rect width=\"100%%\" height=\"100%%\" fill=\"white\"/>\n", W, H);
    for (size_t pi = 0; pi < panels; pi++) {
        const bench_row *P = &rows[first[pi]];
        double ox = (pi % cols) * (pw + ml + mr) + ml, oy = (pi / cols) * (ph + mt + mb) + mt;
        double xmin = INFINITY, xmax = -INFINITY, ymin = INFINITY, ymax = -INFINITY;
        for (size_t i = 0; i < n; i++) {
            if (!same_panel(&rows[i], P) || !(rows[i].cpu_us > 0) || !(rows[i].err > 0)) continue;
            xmin = fmin(xmin, log10(rows[i].cpu_us)), xmax = fmax(xmax, log10(rows[i].cpu_us));
            ymin = fmin(ymin, log10(rows[i].err)), ymax = fmax(ymax, log10(rows[i].err));
        }
        if (!(xmin <= xmax)) xmin = -1, xmax = 1, ymin = -3, ymax = 0;
        xmin = floor(xmin), xmax = ceil(xmax), ymin = floor(ymin), ymax = ceil(ymax);
        if (xmax <= xmin) xmax = xmin + 1;
        if (ymax <= ymin) ymax = ymin + 1;
#define SX(x) (ox + ((x) - xmin) / (xmax - xmin) * pw)
#define SY(y) (oy + ph - ((y) - ymin) / (ymax - ymin) * ph)
        fprintf(fp, "<text x=\"%.1f\" y=\"%.1f\" font-size=\"14\">", ox, oy - 14);
        xml_text(fp, P->mesh);
        fputs(" under ", fp);
        xml_text(fp, P->light);
        fprintf(fp, " (L = %u)</text>\n<rect x=\"%.1f\" y=\"%.1f\" width=\"%.1f\" height=\"%.1f\" "
                "fill=\"none\" stroke=\"black\"/>\n", P->level, ox, oy, pw, ph);
        for (double d = xmin; d <= xmax + 1e-9; d += 1) {
            fprintf(fp, "<line x1=\"%.1f\" y1=\"%.1f\" x2=\"%.1f\" y2=\"%.1f\" stroke=\"#ddd\"/>"
                    "<text x=\"%.1f\" y=\"%.1f\" text-anchor=\"middle\">1e%+.0f</text>\n",
                    SX(d), oy, SX(d), oy + ph, SX(d), oy + ph + 16, d);
        }
        for (double d = ymin; d <= ymax + 1e-9; d += 1) {
            fprintf(fp, "<line x1=\"%.1f\" y1=\"%.1f\" x2=\"%.1f\" y2=\"%.1f\" stroke=\"#ddd\"/>"
                    "<text x=\"%.1f\" y=\"%.1f\" text-anchor=\"end\">1e%+.0f</text>\n",
                    ox, SY(d), ox + pw, SY(d), ox - 6, SY(d) + 4, d);
        }
        if (ymin < -2 && ymax > -2) /* the 1% line */
            fprintf(fp, "<line x1=\"%.1f\" y1=\"%.1f\" x2=\"%.1f\" y2=\"%.1f\" stroke=\"#999\" "
                    "stroke-dasharray=\"4 3\"/><text x=\"%.1f\" y=\"%.1f\" fill=\"#666\">1%%</text>\n",
                    ox, SY(-2.0), ox + pw, SY(-2.0), ox + 4, SY(-2.0) - 4);
        fprintf(fp, "<text x=\"%.1f\" y=\"%.1f\" text-anchor=\"middle\">CPU time per vertex (µs, "
                "one core)</text>\n", ox + pw / 2, oy + ph + 38);
        fprintf(fp, "<text transform=\"translate(%.1f,%.1f) rotate(-90)\" text-anchor=\"middle\">"
                "relative RMS error vs reference</text>\n", ox - 48, oy + ph / 2);
        size_t nl = 0;
        for (size_t a = 0; a < n; a++) {
            if (!same_panel(&rows[a], P)) continue;
            int seen = 0;
            for (size_t b = 0; b < a; b++) seen |= same_panel(&rows[b], P) && !strcmp(rows[b].label, rows[a].label);
            if (seen) continue;
            const char *col = palette[nl % (sizeof palette / sizeof *palette)];
            size_t m = 0;
            for (size_t b = 0; b < n; b++)
                if (same_panel(&rows[b], P) && !strcmp(rows[b].label, rows[a].label) &&
                    rows[b].cpu_us > 0 && rows[b].err > 0)
                    sel[m++] = &rows[b];
            qsort(sel, m, sizeof *sel, row_time_cmp);
            for (size_t k = 0; k < m; k++)
                fprintf(fp, "<circle cx=\"%.1f\" cy=\"%.1f\" r=\"2.5\" fill=\"%s\" fill-opacity=\"0.45\"/>\n",
                        SX(log10(sel[k]->cpu_us)), SY(log10(sel[k]->err)), col);
            fprintf(fp, "<polyline fill=\"none\" stroke=\"%s\" stroke-width=\"2\" points=\"", col);
            double best = INFINITY;
            for (size_t k = 0; k < m; k++)
                if (sel[k]->err < best) {
                    best = sel[k]->err;
                    fprintf(fp, "%.1f,%.1f ", SX(log10(sel[k]->cpu_us)), SY(log10(sel[k]->err)));
                }
            fprintf(fp, "\"/>\n<line x1=\"%.1f\" y1=\"%.1f\" x2=\"%.1f\" y2=\"%.1f\" stroke=\"%s\" "
                    "stroke-width=\"3\"/><text x=\"%.1f\" y=\"%.1f\">", ox + pw + 12,
                    oy + 12 + 18.0 * nl, ox + pw + 32, oy + 12 + 18.0 * nl, col, ox + pw + 38,
                    oy + 16 + 18.0 * nl);
            xml_text(fp, rows[a].label);
            fputs("</text>\n", fp);
            nl++;
        }
#undef SX
#undef SY
    }
    fputs("</svg>\n", fp);
    free(first), free(sel);
    return tw_atomic_commit(&af, err) == TW_OK ? 0 : -1;
}
