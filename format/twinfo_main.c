/* twinfo_main.c — twinfo: placeholder until the container lands. */
#include <stdio.h>

/* Reports that twinfo is not built yet; returns 1. */
int main(void)
{
    fprintf(stderr, "twinfo: not built yet\n");
    return 1;
}
