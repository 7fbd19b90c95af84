/* scene_cmd.c — twgen scene: placeholder until its owner lands the real command. */
#include <stdio.h>

#include "precompute/cli/commands_internal.h"

/* Reports that the command is not built yet; returns 1. */
int twgen_cmd_scene(int argc, char **argv)
{
    (void)argc;
    (void)argv;
    fprintf(stderr, "twgen scene: not built yet\n");
    return 1;
}
