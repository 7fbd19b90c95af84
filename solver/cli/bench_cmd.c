/* bench_cmd.c — twsolve bench: placeholder until its owner lands the real command. */
#include <stdio.h>

#include "solver/cli/commands_internal.h"

/* Reports that the command is not built yet; returns 1. */
int twsolve_cmd_bench(int argc, char **argv)
{
    (void)argc;
    (void)argv;
    fprintf(stderr, "twsolve bench: not built yet\n");
    return 1;
}
