/* test_basis.c — the basis index map (triwave/basis.h): hand-worked indices of the L = 3
 * picture in docs/CONVENTIONS.md, every index of L = 0..6 against a table painted from the
 * layout's block rectangles, encode ∘ decode = identity, range checks, and the meaning
 * of an index: the finest coefficients of the 2D basis function b (inverse tw_dwt2 of e_b)
 * equal the outer product of its v and u factors computed from the 1D transform. */
#include "harness.h"
#include "triwave/basis.h"
#include "triwave/dwt.h"

/* Hand-worked entries of the 8 × 8 (L = 3) layout. */
static void test_picture(void)
{
    struct {
        unsigned row, col, level, type;
        uint64_t tv, tu;
    } want[] = {
        {0, 0, 0, TW_BASIS_AA, 0, 0}, {0, 1, 0, TW_BASIS_AD, 0, 0}, {1, 0, 0, TW_BASIS_DA, 0, 0},
        {1, 1, 0, TW_BASIS_DD, 0, 0}, {0, 3, 1, TW_BASIS_AD, 0, 1}, {1, 2, 1, TW_BASIS_AD, 1, 0},
        {3, 0, 1, TW_BASIS_DA, 1, 0}, {2, 3, 1, TW_BASIS_DD, 0, 1}, {3, 7, 2, TW_BASIS_AD, 3, 3},
        {6, 1, 2, TW_BASIS_DA, 2, 1}, {5, 6, 2, TW_BASIS_DD, 1, 2}, {7, 7, 2, TW_BASIS_DD, 3, 3},
    };
    for (size_t k = 0; k < sizeof want / sizeof want[0]; k++) {
        unsigned level, type;
        uint64_t tv, tu, b = (uint64_t)want[k].row * 8 + want[k].col, back;
        CHECK(tw_basis2_decode(3, b, &level, &type, &tv, &tu) == TW_OK, "decode %llu",
              (unsigned long long)b);
        CHECK(level == want[k].level && type == want[k].type && tv == want[k].tv &&
                  tu == want[k].tu,
              "b=%llu (row %u col %u): got level %u type %u tv %llu tu %llu",
              (unsigned long long)b, want[k].row, want[k].col, level, type,
              (unsigned long long)tv, (unsigned long long)tu);
        CHECK(tw_basis2_encode(3, level, type, tv, tu, &back) == TW_OK && back == b, "encode");
    }
    unsigned vk, uk;
    CHECK(tw_basis2_factors(TW_BASIS_AD, &vk, &uk) == TW_OK && vk == TW_BASIS_PHI &&
              uk == TW_BASIS_PSI, "ad = φ(v)ψ(u)");
    CHECK(tw_basis2_factors(TW_BASIS_DA, &vk, &uk) == TW_OK && vk == TW_BASIS_PSI &&
              uk == TW_BASIS_PHI, "da = ψ(v)φ(u)");
    CHECK(tw_basis2_factors(4, &vk, &uk) == TW_ERR_RANGE, "type 4");
}

/* One painted cell of the layout table. */
typedef struct cell {
    unsigned level, type;
    uint64_t tv, tu;
    int painted; /* how many rectangles covered the cell */
} cell;

/* Paints the block rectangles of the coeffs_to_array layout (docs/CONVENTIONS.md: aa is the
 * cell (0, 0); level l with s = 2^l puts ad at rows [0, s) × cols [s, 2s), da at [s, 2s) ×
 * [0, s), dd at [s, 2s) × [s, 2s), translates counted from the rectangle's corner) into a
 * 2^L × 2^L table, then checks tw_basis2_decode on every b and that each cell was painted
 * exactly once.  The table is built by walking rectangles, not by decoding indices. */
static void test_layout_table(void)
{
    for (unsigned L = 0; L <= 6; L++) {
        uint64_t N = (uint64_t)1 << L, bad = 0;
        cell *tab = calloc(N * N, sizeof *tab);
        tab[0] = (cell){.level = 0, .type = TW_BASIS_AA, .painted = 1};
        for (unsigned l = 0; l < L; l++) {
            uint64_t s = (uint64_t)1 << l;
            struct { unsigned type; uint64_t r0, c0; } rect[3] = {
                {TW_BASIS_AD, 0, s}, {TW_BASIS_DA, s, 0}, {TW_BASIS_DD, s, s}};
            for (int q = 0; q < 3; q++)
                for (uint64_t r = 0; r < s; r++)
                    for (uint64_t c = 0; c < s; c++) {
                        cell *x = &tab[(rect[q].r0 + r) * N + rect[q].c0 + c];
                        *x = (cell){.level = l, .type = rect[q].type, .tv = r, .tu = c,
                                    .painted = x->painted + 1};
                    }
        }
        for (uint64_t b = 0; b < N * N; b++) {
            unsigned level = 99, type = 99;
            uint64_t tv = 99, tu = 99;
            const cell *x = &tab[b];
            if (x->painted != 1 || tw_basis2_decode(L, b, &level, &type, &tv, &tu) != TW_OK ||
                level != x->level || type != x->type || tv != x->tv || tu != x->tu) {
                if (bad++ < 5)
                    fprintf(stderr, "L=%u b=%llu: table level %u type %u tv %llu tu %llu "
                            "(painted %d), decoded %u %u %llu %llu\n", L,
                            (unsigned long long)b, x->level, x->type,
                            (unsigned long long)x->tv, (unsigned long long)x->tu, x->painted,
                            level, type, (unsigned long long)tv, (unsigned long long)tu);
            }
        }
        CHECK(bad == 0, "L=%u: %llu of %llu indices disagree with the painted layout", L,
              (unsigned long long)bad, (unsigned long long)(N * N));
        free(tab);
    }
}

/* encode ∘ decode is the identity on every index, and the counts per (level, type) are right. */
static void test_bijection(void)
{
    for (unsigned L = 0; L <= 7; L++) {
        uint64_t n = (uint64_t)1 << (2 * L), bad = 0, count[16][4];
        memset(count, 0, sizeof count);
        for (uint64_t b = 0; b < n; b++) {
            unsigned level, type;
            uint64_t tv, tu, back;
            if (tw_basis2_decode(L, b, &level, &type, &tv, &tu) != TW_OK ||
                tw_basis2_encode(L, level, type, tv, tu, &back) != TW_OK || back != b)
                bad++;
            else
                count[level][type]++;
        }
        CHECK(bad == 0, "L=%u: %llu indices do not round-trip", L, (unsigned long long)bad);
        CHECK(count[0][0] == 1, "L=%u one aa", L);
        for (unsigned l = 0; l < L; l++)
            for (unsigned t = 1; t <= 3; t++)
                CHECK(count[l][t] == ((uint64_t)1 << (2 * l)), "L=%u level %u type %u: %llu", L,
                      l, t, (unsigned long long)count[l][t]);
        for (uint64_t i = 0; i < ((uint64_t)1 << L); i++) {
            unsigned level, kind;
            uint64_t t, back;
            CHECK(tw_basis1_decode(L, i, &level, &kind, &t) == TW_OK &&
                      tw_basis1_encode(L, level, kind, t, &back) == TW_OK && back == i,
                  "1D L=%u i=%llu", L, (unsigned long long)i);
        }
    }
    unsigned level, type;
    uint64_t tv, tu, b;
    CHECK(tw_basis2_decode(3, 64, &level, &type, &tv, &tu) == TW_ERR_RANGE, "b = 4^L");
    CHECK(tw_basis2_decode(16, 0, &level, &type, &tv, &tu) == TW_ERR_RANGE, "L = 16");
    CHECK(tw_basis2_decode(3, 0, NULL, &type, &tv, &tu) == TW_ERR_INVALID_ARGUMENT, "NULL");
    CHECK(tw_basis2_encode(3, 3, TW_BASIS_DD, 0, 0, &b) == TW_ERR_RANGE, "level = L");
    CHECK(tw_basis2_encode(3, 1, TW_BASIS_AD, 2, 0, &b) == TW_ERR_RANGE, "tv = 2^l");
    CHECK(tw_basis2_encode(3, 1, TW_BASIS_AA, 0, 0, &b) == TW_ERR_RANGE, "aa at level 1");
    CHECK(tw_basis2_encode(0, 0, TW_BASIS_AA, 0, 0, &b) == TW_OK && b == 0, "L = 0 aa");
    CHECK(tw_basis1_decode(3, 8, &level, &type, &tv) == TW_ERR_RANGE, "1D i = 2^L");
    CHECK(tw_basis1_encode(3, 1, TW_BASIS_PHI, 0, &b) == TW_ERR_RANGE, "1D φ at level 1");
    CHECK(tw_basis1_encode(3, 2, TW_BASIS_PSI, 3, &b) == TW_OK && b == 7, "1D ψ_2,3 = 7");
}

/* Finest coefficients (length 2^L) of the 1D function kind/level/t: tw_dwt1_inverse to
 * depth L−level of the unit vector at t (φ) or 2^level + t (ψ). */
static void factor(const tw_family *f, unsigned L, unsigned level, unsigned kind, uint64_t t,
                   double *out, double *work)
{
    size_t n = (size_t)1 << L;
    memset(out, 0, n * sizeof *out);
    out[(kind == TW_BASIS_PSI ? ((size_t)1 << level) : 0) + t] = 1.0;
    tw_dwt1_inverse(f, out, L, L - level, work);
}

/* The 2D basis function of index b is the outer product v-factor(row) × u-factor(col). */
static void test_meaning(void)
{
    const char *fams[] = {"haar", "db3", "coif2", "sym5"};
    for (int k = 0; k < 4; k++) {
        tw_family *f = NULL;
        tw_family_create(fams[k], &f, NULL);
        for (unsigned L = 1; L <= 5; L++) {
            size_t n = (size_t)1 << L;
            double *a = malloc(n * n * sizeof *a), *w = malloc(tw_dwt_work_size(L) * sizeof *w);
            double fv[32], fu[32];
            double worst = 0.0;
            for (uint64_t b = 0; b < n * n; b++) {
                unsigned level, type, vk, uk;
                uint64_t tv, tu;
                tw_basis2_decode(L, b, &level, &type, &tv, &tu);
                tw_basis2_factors(type, &vk, &uk);
                memset(a, 0, n * n * sizeof *a);
                a[b] = 1.0;
                tw_dwt2_inverse(f, a, L, w);
                factor(f, L, level, vk, tv, fv, w);
                factor(f, L, level, uk, tu, fu, w);
                for (size_t r = 0; r < n; r++)
                    for (size_t c = 0; c < n; c++)
                        worst = fmax(worst, fabs(a[r * n + c] - fv[r] * fu[c]));
            }
            CHECK(worst <= 1e-12, "%s L=%u: 2D basis vs outer product of factors: %g",
                  fams[k], L, worst);
            free(a);
            free(w);
        }
        tw_family_destroy(f);
    }
}

int main(void)
{
    test_picture();
    test_layout_table();
    test_bijection();
    test_meaning();
    return th_finish("test_basis");
}
