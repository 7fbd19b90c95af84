/* merl_table_internal.h — where twgen scene finds the MERL ABC fit table (merl_table.c);
 * the order is documented in data/brdf/README.md and docs/SCENE.md. */
#ifndef TW_MERL_TABLE_INTERNAL_H
#define TW_MERL_TABLE_INTERNAL_H

#include <stddef.h>

#define TW_MERL_TABLE_FILE "merl_abc_fits.csv"

/* Returns the table to read: `flag` (--merl-table) when given, else $TW_MERL_TABLE when set and
 * non-empty, else the first readable of the installed copy (TW_DATADIR/brdf/, fixed at build
 * time), BIN/../share/triwave/brdf/ and BIN/../data/brdf/ (BIN = the running executable's
 * directory), copied into buf[cap].  Returns NULL when none is readable; `tried[tcap]` then
 * lists the paths looked at, separated by ", ". */
const char *twgen_merl_table_find(const char *flag, char *buf, size_t cap, char *tried,
                                  size_t tcap);

/* Returns the installed data directory fixed at build time (TW_DATADIR, e.g.
 * "/usr/local/share/triwave"). */
const char *twgen_merl_table_installed_dir(void);

#endif
