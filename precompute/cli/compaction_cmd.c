/* compaction_cmd.c — twgen compaction: placeholder until its owner lands the real command. */
#include <stdio.h>

#include "precompute/cli/commands_internal.h"

/* Reports that the command is not built yet; returns 1. */
int twgen_cmd_compaction(int argc, char **argv)
{
    (void)argc;
    (void)argv;
    fprintf(stderr, "twgen compaction: not built yet\n");
    return 1;
}
