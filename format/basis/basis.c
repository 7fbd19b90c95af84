/* basis.c — index ↔ (level, type, translate) for the 1D and 2D pyramid layouts
 * (include/triwave/basis.h states the map). */
#include "triwave/basis.h"

/* Returns floor(log2 x) for x >= 1. */
static unsigned ilog2(uint64_t x)
{
    unsigned l = 0;
    while (x >>= 1) l++;
    return l;
}

tw_result tw_basis1_decode(unsigned L, uint64_t i, unsigned *level, unsigned *kind,
                           uint64_t *t)
{
    if (!level || !kind || !t) return TW_ERR_INVALID_ARGUMENT;
    if (L > 30 || i >= ((uint64_t)1 << L)) return TW_ERR_RANGE;
    if (i == 0) {
        *level = 0;
        *kind = TW_BASIS_PHI;
        *t = 0;
        return TW_OK;
    }
    unsigned l = ilog2(i);
    *level = l;
    *kind = TW_BASIS_PSI;
    *t = i - ((uint64_t)1 << l);
    return TW_OK;
}

tw_result tw_basis1_encode(unsigned L, unsigned level, unsigned kind, uint64_t t, uint64_t *i)
{
    if (!i) return TW_ERR_INVALID_ARGUMENT;
    if (L > 30) return TW_ERR_RANGE;
    if (kind == TW_BASIS_PHI) {
        if (level != 0 || t != 0) return TW_ERR_RANGE;
        *i = 0;
        return TW_OK;
    }
    if (kind != TW_BASIS_PSI || level >= L || t >= ((uint64_t)1 << level)) return TW_ERR_RANGE;
    *i = ((uint64_t)1 << level) + t;
    return TW_OK;
}

tw_result tw_basis2_decode(unsigned L, uint64_t b, unsigned *level, unsigned *type,
                           uint64_t *tv, uint64_t *tu)
{
    if (!level || !type || !tv || !tu) return TW_ERR_INVALID_ARGUMENT;
    if (L > 15 || b >= ((uint64_t)1 << (2 * L))) return TW_ERR_RANGE;
    uint64_t row = b >> L, col = b & (((uint64_t)1 << L) - 1);
    if (row == 0 && col == 0) {
        *level = 0;
        *type = TW_BASIS_AA;
        *tv = *tu = 0;
        return TW_OK;
    }
    unsigned l = ilog2(row > col ? row : col);
    uint64_t s = (uint64_t)1 << l;
    *level = l;
    if (row < s) {
        *type = TW_BASIS_AD;
        *tv = row;
        *tu = col - s;
    } else if (col < s) {
        *type = TW_BASIS_DA;
        *tv = row - s;
        *tu = col;
    } else {
        *type = TW_BASIS_DD;
        *tv = row - s;
        *tu = col - s;
    }
    return TW_OK;
}

tw_result tw_basis2_encode(unsigned L, unsigned level, unsigned type, uint64_t tv,
                           uint64_t tu, uint64_t *b)
{
    if (!b) return TW_ERR_INVALID_ARGUMENT;
    if (L > 15) return TW_ERR_RANGE;
    if (type == TW_BASIS_AA) {
        if (level != 0 || tv != 0 || tu != 0) return TW_ERR_RANGE;
        *b = 0;
        return TW_OK;
    }
    if (type > TW_BASIS_DD || level >= L) return TW_ERR_RANGE;
    uint64_t s = (uint64_t)1 << level;
    if (tv >= s || tu >= s) return TW_ERR_RANGE;
    uint64_t row = type == TW_BASIS_AD ? tv : s + tv;
    uint64_t col = type == TW_BASIS_DA ? tu : s + tu;
    *b = (row << L) | col;
    return TW_OK;
}

tw_result tw_basis2_factors(unsigned type, unsigned *v_kind, unsigned *u_kind)
{
    if (!v_kind || !u_kind) return TW_ERR_INVALID_ARGUMENT;
    switch (type) {
    case TW_BASIS_AA: *v_kind = TW_BASIS_PHI; *u_kind = TW_BASIS_PHI; return TW_OK;
    case TW_BASIS_AD: *v_kind = TW_BASIS_PHI; *u_kind = TW_BASIS_PSI; return TW_OK;
    case TW_BASIS_DA: *v_kind = TW_BASIS_PSI; *u_kind = TW_BASIS_PHI; return TW_OK;
    case TW_BASIS_DD: *v_kind = TW_BASIS_PSI; *u_kind = TW_BASIS_PSI; return TW_OK;
    default: return TW_ERR_RANGE;
    }
}
