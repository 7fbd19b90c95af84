/* merl_table.c — the lookup order of the MERL ABC fit table (merl_table_internal.h). */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "precompute/cli/merl_table_internal.h"

#ifndef TW_DATADIR
#define TW_DATADIR "/usr/local/share/triwave"
#endif

/* Appends text to the ", "-separated list s[cap] (truncated, always terminated). */
static void list_append(char *s, size_t cap, const char *text)
{
    size_t n = strlen(s);
    if (n + 1 < cap) snprintf(s + n, cap - n, "%s%s", n ? ", " : "", text);
}

/* Copies path into buf[cap] and returns buf when it is readable; else notes it in tried. */
static const char *try_path(const char *path, char *buf, size_t cap, char *tried, size_t tcap)
{
    if (strlen(path) < cap && access(path, R_OK) == 0) {
        memcpy(buf, path, strlen(path) + 1);
        return buf;
    }
    list_append(tried, tcap, path);
    return NULL;
}

/* Returns the build-time data directory; see header. */
const char *twgen_merl_table_installed_dir(void) { return TW_DATADIR; }

/* Finds the table; see header. */
const char *twgen_merl_table_find(const char *flag, char *buf, size_t cap, char *tried,
                                  size_t tcap)
{
    if (tcap) tried[0] = '\0';
    if (flag) return flag;
    const char *env = getenv("TW_MERL_TABLE");
    if (env && *env) return env;
    const char *hit = try_path(TW_DATADIR "/brdf/" TW_MERL_TABLE_FILE, buf, cap, tried, tcap);
    if (hit) return hit;
    char exe[4096];
    ssize_t n = readlink("/proc/self/exe", exe, sizeof exe - 1);
    if (n <= 0) return NULL;
    exe[n] = '\0';
    char *slash = strrchr(exe, '/');
    if (!slash) return NULL;
    *slash = '\0';
    static const char *const rel[] = {"/../share/triwave/brdf/", "/../data/brdf/"};
    for (size_t k = 0; k < sizeof rel / sizeof rel[0]; k++) {
        char path[4096 + 64];
        snprintf(path, sizeof path, "%s%s%s", exe, rel[k], TW_MERL_TABLE_FILE);
        if ((hit = try_path(path, buf, cap, tried, tcap))) return hit;
    }
    return NULL;
}
