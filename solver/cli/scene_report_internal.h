/* scene_report_internal.h — the "scene" object of the --json summaries of twsolve render and
 * twsolve refine: the scene file's path and what the run read of it (scene_report.c). */
#ifndef TW_SOLVER_CLI_SCENE_REPORT_INTERNAL_H
#define TW_SOLVER_CLI_SCENE_REPORT_INTERNAL_H

#include <stdio.h>

#include "triwave/scene.h"

/* Prints {"file": PATH, "chunks_needed": …, "chunks_total": …, "reference_chunks_read": …,
 * "bytes_read": …, "file_bytes": …, "bytes_decoded": …, "decode_seconds": …} for scene s
 * opened from path (tw_scene_get_stats: chunks are (V or one view's ρ̃, vertex chunk) pairs;
 * bytes_read are stored, i.e. compressed, bytes), with the ascii flag of tw_cli_json_string. */
void tw_scene_json(FILE *fp, const tw_scene *s, const char *path, int ascii);

#endif
