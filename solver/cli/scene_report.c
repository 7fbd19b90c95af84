/* scene_report.c — the "scene" object of the --json summaries (scene_report_internal.h). */
#include "solver/cli/scene_report_internal.h"

#include "cli/cli_internal.h"

void tw_scene_json(FILE *fp, const tw_scene *s, const char *path, int ascii)
{
    tw_scene_stats st = {.size = sizeof st};
    tw_scene_get_stats(s, &st);
    fprintf(fp, "{\"file\": ");
    tw_cli_json_string(fp, path, ascii);
    fprintf(fp, ", \"chunks_needed\": %llu, \"chunks_total\": %llu, \"reference_chunks_read\": "
            "%llu, \"bytes_read\": %llu, \"file_bytes\": %llu, \"bytes_decoded\": %llu, "
            "\"decode_seconds\": %.6f}", (unsigned long long)st.chunks_read,
            (unsigned long long)st.chunks_total, (unsigned long long)st.reference_chunks_read,
            (unsigned long long)st.bytes_read, (unsigned long long)st.file_bytes,
            (unsigned long long)st.bytes_decoded, st.decode_seconds);
}
