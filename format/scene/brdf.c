/* brdf.c — the BRDF models a scene names (triwave/scene.h): parsing of specs, validation and
 * evaluation.  Pure C math, so the solver's reference path evaluates exactly what the bake
 * projected.  Formulas (ω_o towards the viewer, ω_i towards the light, n the normal):
 *   lambert  f = a/π
 *   phong    f = a·(n+2)/(2π)·max(r·ω_i, 0)^n,  r = 2(n·ω_o)n − ω_o   (albedo a at normal view)
 *   blinn    f = a·k_n·max(n·h, 0)^n,  h = normalize(ω_i + ω_o),
 *            k_n = (n+2)(n+4) / (8π(2^(−n/2) + n))   (exact: albedo a at normal view; the
 *            popular (n+8)/(8π) overshoots 1 by up to 7.5% near n = 10, so it is not used)
 *   ggx      f = D·G·F / (4 (n·ω_i)(n·ω_o)),  D = α²/(π((n·h)²(α²−1)+1)²),
 *            G = G1(ω_i)G1(ω_o) (separable Smith), G1(v) = 2(n·v)/((n·v)+√(α²+(1−α²)(n·v)²)),
 *            F = f0 + (1−f0)(1−h·ω_i)^5 (Schlick)
 *   merl-abc f_c = kD_c/π + F_η(h·ω_i)·D_c(h)·G / (π (n·ω_i)(n·ω_o))   per channel c, the
 *            "ABC distribution" microfacet model the fitted table was made for (Löw et al.
 *            2012 ABC lobe as the NDF, parameters fitted to MERL by J. Kronander, as tabulated
 *            in dj_brdf): D_c = A_c / (1 + B(1 − n·h))^C, G = Cook–Torrance V-cavity
 *            min(1, 2(n·h)(n·ω_i)/(h·ω_i), 2(n·h)(n·ω_o)/(h·ω_o)), F_η the unpolarized
 *            dielectric Fresnel reflectance of index η;
 *            the scalar f = Σ_c w_c f_c (default w = Rec. 709 luminance). */
#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "format/common/error_internal.h"
#include "triwave/scene.h"

#define BRDF_PI 3.14159265358979323846

/* Returns a·b for 3-vectors. */
static double dot3(const double a[3], const double b[3])
{
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
}

/* Returns the model name; see header. */
const char *tw_brdf_model_name(tw_brdf_model m)
{
    switch (m) {
    case TW_BRDF_LAMBERT: return "lambert";
    case TW_BRDF_PHONG: return "phong";
    case TW_BRDF_BLINN: return "blinn";
    case TW_BRDF_GGX: return "ggx";
    case TW_BRDF_MERL_ABC: return "merl-abc";
    }
    return "unknown";
}

/* Unpolarized Fresnel reflectance of a dielectric of index eta at cosine c (Cook–Torrance). */
static double fresnel_dielectric(double c, double eta)
{
    double g2 = eta * eta - 1.0 + c * c;
    if (g2 <= 0.0) return 1.0; /* total internal reflection (eta < 1) */
    double g = sqrt(g2);
    double a = (g - c) / (g + c);
    double b = (c * (g + c) - 1.0) / (c * (g - c) + 1.0);
    return 0.5 * a * a * (1.0 + b * b);
}

/* GGX Smith G1 for cosine nv and roughness alpha. */
static double ggx_g1(double nv, double alpha)
{
    double a2 = alpha * alpha;
    return 2.0 * nv / (nv + sqrt(a2 + (1.0 - a2) * nv * nv));
}

/* Evaluates the BRDF; see header. */
double tw_brdf_eval(const tw_brdf *b, const double n[3], const double wo[3], const double wi[3])
{
    double co = dot3(n, wo), ci = dot3(n, wi);
    if (co <= 0.0 || ci <= 0.0) return 0.0;
    switch (b->model) {
    case TW_BRDF_LAMBERT:
        return b->albedo / BRDF_PI;
    case TW_BRDF_PHONG: {
        double r[3];
        for (int a = 0; a < 3; a++) r[a] = 2.0 * co * n[a] - wo[a];
        double c = dot3(r, wi);
        if (c <= 0.0) return 0.0;
        return b->albedo * (b->exponent + 2.0) / (2.0 * BRDF_PI) * pow(c, b->exponent);
    }
    case TW_BRDF_BLINN:
    case TW_BRDF_GGX: {
        double h[3] = {wi[0] + wo[0], wi[1] + wo[1], wi[2] + wo[2]};
        double hl = sqrt(dot3(h, h));
        if (!(hl > 0.0)) return 0.0;
        for (int a = 0; a < 3; a++) h[a] /= hl;
        double nh = dot3(n, h);
        if (nh <= 0.0) return 0.0;
        if (b->model == TW_BRDF_BLINN)
        {
            double ex = b->exponent;
            double k = (ex + 2.0) * (ex + 4.0) / (8.0 * BRDF_PI * (pow(2.0, -0.5 * ex) + ex));
            return b->albedo * k * pow(nh, ex);
        }
        double a2 = b->alpha * b->alpha;
        double t = nh * nh * (a2 - 1.0) + 1.0;
        double D = a2 / (BRDF_PI * t * t);
        double G = ggx_g1(ci, b->alpha) * ggx_g1(co, b->alpha);
        double hi = dot3(h, wi);
        double m = 1.0 - (hi < 0.0 ? 0.0 : hi);
        double F = b->f0 + (1.0 - b->f0) * m * m * m * m * m;
        return D * G * F / (4.0 * ci * co);
    }
    case TW_BRDF_MERL_ABC: {
        double h[3] = {wi[0] + wo[0], wi[1] + wo[1], wi[2] + wo[2]};
        double hl = sqrt(dot3(h, h));
        if (!(hl > 0.0)) return 0.0;
        for (int a = 0; a < 3; a++) h[a] /= hl;
        double nh = dot3(n, h), hi = dot3(h, wi), ho = dot3(h, wo);
        if (nh <= 0.0 || hi <= 0.0 || ho <= 0.0) return 0.0;
        double G = fmin(1.0, fmin(2.0 * nh * ci / hi, 2.0 * nh * co / ho));
        double F = fresnel_dielectric(hi > 1.0 ? 1.0 : hi, b->abc_ior);
        double shape = pow(1.0 + b->abc_b * (1.0 - nh), -b->abc_c);
        double f = 0.0;
        for (int c = 0; c < 3; c++)
            f += b->channel_weight[c] *
                 (b->abc_kd[c] / BRDF_PI + F * b->abc_a[c] * shape * G / (BRDF_PI * ci * co));
        return f;
    }
    }
    return 0.0;
}

/* Returns 1 when x is finite and in [lo, hi]. */
static int in_range(double x, double lo, double hi)
{
    return isfinite(x) && x >= lo && x <= hi;
}

/* Checks every parameter; see header. */
tw_result tw_brdf_validate(const tw_brdf *b, tw_error *err)
{
    if (!b) return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "brdf: NULL");
    switch (b->model) {
    case TW_BRDF_LAMBERT:
        if (!in_range(b->albedo, 0, 1))
            return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "brdf lambert: albedo %g not in [0, 1]", b->albedo);
        return TW_OK;
    case TW_BRDF_PHONG:
    case TW_BRDF_BLINN:
        if (!in_range(b->exponent, 1e-6, 1e6))
            return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "brdf %s: exponent %g not in (0, 1e6]",
                                tw_brdf_model_name(b->model), b->exponent);
        if (!in_range(b->albedo, 0, 1))
            return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "brdf %s: scale %g not in [0, 1]",
                                tw_brdf_model_name(b->model), b->albedo);
        return TW_OK;
    case TW_BRDF_GGX:
        if (!in_range(b->alpha, 1e-3, 1))
            return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "brdf ggx: alpha %g not in [0.001, 1]", b->alpha);
        if (!in_range(b->f0, 0, 1))
            return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "brdf ggx: f0 %g not in [0, 1]", b->f0);
        return TW_OK;
    case TW_BRDF_MERL_ABC:
        for (int c = 0; c < 3; c++) {
            if (!in_range(b->abc_kd[c], 0, 1e3) || !in_range(b->abc_a[c], 0, 1e9) ||
                !in_range(b->channel_weight[c], 0, 1))
                return tw_error_set(err, TW_ERR_INVALID_ARGUMENT,
                                    "brdf merl-abc: channel %d kD %g / A %g / weight %g out of range",
                                    c, b->abc_kd[c], b->abc_a[c], b->channel_weight[c]);
        }
        if (!in_range(b->abc_b, 0, 1e12) || !in_range(b->abc_c, 0, 1e3) ||
            !in_range(b->abc_ior, 1e-3, 1e3))
            return tw_error_set(err, TW_ERR_INVALID_ARGUMENT,
                                "brdf merl-abc: B %g, C %g or ior %g out of range", b->abc_b,
                                b->abc_c, b->abc_ior);
        return TW_OK;
    }
    return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "brdf: unknown model %d", (int)b->model);
}

/* Writes the shortest %g form of x (up to 17 digits) that parses back to x into buf. */
static void fmt_num(char *buf, size_t n, double x)
{
    for (int prec = 1; prec <= 17; prec++) {
        snprintf(buf, n, "%.*g", prec, x);
        if (strtod(buf, NULL) == x) return;
    }
}

/* Parses all of s as a finite double into *v; returns 0 or -1. */
static int parse_num(const char *s, double *v)
{
    char *end;
    errno = 0;
    double x = strtod(s, &end);
    if (!*s || *end || errno || !isfinite(x)) return -1;
    *v = x;
    return 0;
}

/* Finds the ABC fit row of `name` in the CSV at path and fills the abc_* fields of *b. */
static tw_result brdf_merl_lookup(const char *path, const char *name, tw_brdf *b, tw_error *err)
{
    static const char header[] = "name,kD_r,kD_g,kD_b,A_r,A_g,A_b,B,C,ior";
    if (!path)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT,
                            "brdf merl:%s: no MERL ABC fit table given", name);
    FILE *fp = fopen(path, "r");
    if (!fp) return tw_error_set(err, TW_ERR_IO, "%s: cannot open: %s", path, strerror(errno));
    char line[1024];
    unsigned long ln = 0;
    tw_result r = TW_ERR_NOT_FOUND;
    while (fgets(line, sizeof line, fp)) {
        ln++;
        line[strcspn(line, "\r\n")] = '\0';
        if (ln == 1) {
            if (strcmp(line, header)) {
                r = tw_error_set(err, TW_ERR_CORRUPT, "%s:1: header is not '%s'", path, header);
                break;
            }
            continue;
        }
        char *f[10];
        int nf = 0;
        for (char *p = line, *q; nf < 10; p = q + 1) {
            f[nf++] = p;
            q = strchr(p, ',');
            if (!q) break;
            *q = '\0';
        }
        if (nf != 10) {
            r = tw_error_set(err, TW_ERR_CORRUPT, "%s:%lu: expected 10 fields", path, ln);
            break;
        }
        if (strcmp(f[0], name)) continue;
        double v[9];
        int bad = 0;
        for (int k = 0; k < 9; k++) bad |= parse_num(f[k + 1], &v[k]);
        if (bad) {
            r = tw_error_set(err, TW_ERR_CORRUPT, "%s:%lu: a field of '%s' is not a number",
                             path, ln, name);
            break;
        }
        for (int c = 0; c < 3; c++) {
            b->abc_kd[c] = v[c];
            b->abc_a[c] = v[3 + c];
        }
        b->abc_b = v[6];
        b->abc_c = v[7];
        b->abc_ior = v[8];
        r = TW_OK;
        break;
    }
    fclose(fp);
    if (r == TW_ERR_NOT_FOUND)
        tw_error_set(err, r, "brdf merl:%s: no such material in %s", name, path);
    return r;
}

/* Parses a spec; see header. */
tw_result tw_brdf_parse(const char *spec, const char *merl_table, tw_brdf *out, tw_error *err)
{
    tw_brdf b;
    char buf[TW_BRDF_SPEC_MAX];
    char *part[4] = {0};
    int np = 0;
    memset(&b, 0, sizeof b);
    memset(out, 0, sizeof *out);
    if (!spec || strlen(spec) >= sizeof buf)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "brdf: spec missing or too long");
    strcpy(buf, spec);
    for (char *p = buf, *q; np < 4; p = q + 1) {
        part[np++] = p;
        q = strchr(p, ':');
        if (!q) break;
        *q = '\0';
        if (np == 4)
            return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "brdf '%s': too many fields", spec);
    }
    double v[3] = {0, 0, 0}; /* up to 3 numeric fields after the model name */
    const char *model = part[0];
    int isnum = strcmp(model, "merl") != 0;
    for (int k = 1; isnum && k < np; k++)
        if (parse_num(part[k], &v[k - 1]))
            return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "brdf '%s': '%s' is not a number",
                                spec, part[k]);
    if (!strcmp(model, "lambert")) {
        if (np > 2) return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "brdf '%s': lambert[:albedo]", spec);
        b.model = TW_BRDF_LAMBERT;
        b.albedo = np > 1 ? v[0] : 1.0;
        char x[32];
        fmt_num(x, sizeof x, b.albedo);
        snprintf(b.spec, sizeof b.spec, "lambert:%s", x);
    } else if (!strcmp(model, "phong") || !strcmp(model, "blinn")) {
        if (np < 2 || np > 3)
            return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "brdf '%s': %s:n[:scale]", spec, model);
        b.model = model[0] == 'p' ? TW_BRDF_PHONG : TW_BRDF_BLINN;
        b.exponent = v[0];
        b.albedo = np > 2 ? v[1] : 1.0;
        char x[32], y[32];
        fmt_num(x, sizeof x, b.exponent);
        fmt_num(y, sizeof y, b.albedo);
        snprintf(b.spec, sizeof b.spec, "%s:%s:%s", model, x, y);
    } else if (!strcmp(model, "ggx")) {
        if (np < 2 || np > 3)
            return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "brdf '%s': ggx:alpha[:f0]", spec);
        b.model = TW_BRDF_GGX;
        b.alpha = v[0];
        b.f0 = np > 2 ? v[1] : 1.0;
        char x[32], y[32];
        fmt_num(x, sizeof x, b.alpha);
        fmt_num(y, sizeof y, b.f0);
        snprintf(b.spec, sizeof b.spec, "ggx:%s:%s", x, y);
    } else if (!strcmp(model, "merl")) {
        if (np < 2 || np > 3 || !*part[1] || strlen(part[1]) >= sizeof b.material)
            return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "brdf '%s': merl:NAME[:r|g|b|lum]", spec);
        const char *ch = np > 2 ? part[2] : "lum";
        double w[3];
        if (!strcmp(ch, "lum")) w[0] = 0.2126, w[1] = 0.7152, w[2] = 0.0722;
        else if (!strcmp(ch, "r")) w[0] = 1, w[1] = 0, w[2] = 0;
        else if (!strcmp(ch, "g")) w[0] = 0, w[1] = 1, w[2] = 0;
        else if (!strcmp(ch, "b")) w[0] = 0, w[1] = 0, w[2] = 1;
        else
            return tw_error_set(err, TW_ERR_INVALID_ARGUMENT,
                                "brdf '%s': channel '%s' is not r, g, b or lum", spec, ch);
        b.model = TW_BRDF_MERL_ABC;
        memcpy(b.channel_weight, w, sizeof w);
        strcpy(b.material, part[1]);
        tw_result r = brdf_merl_lookup(merl_table, part[1], &b, err);
        if (r != TW_OK) return r;
        snprintf(b.spec, sizeof b.spec, "merl:%s:%s", b.material, ch);
    } else {
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT,
                            "brdf '%s': unknown model '%s' (lambert, phong, blinn, ggx, merl)",
                            spec, model);
    }
    tw_error e2;
    if (tw_brdf_validate(&b, &e2) != TW_OK)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "brdf '%s': %s", spec, e2.message);
    *out = b;
    return TW_OK;
}
