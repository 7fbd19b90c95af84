/* render_cmd.c — twsolve render: placeholder until its owner lands the real command. */
#include <stdio.h>

#include "solver/cli/commands_internal.h"

/* Reports that the command is not built yet; returns 1. */
int twsolve_cmd_render(int argc, char **argv)
{
    (void)argc;
    (void)argv;
    fprintf(stderr, "twsolve render: not built yet\n");
    return 1;
}
