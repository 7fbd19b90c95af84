/* shard_internal.h — the --shard flag of the tools that split a job into parts (twgen
 * tensor, twsolve refine): an explicit part "K/N", or "auto" / "auto:N", which reads the part
 * from the environment a cluster launcher sets.  Private to the tools (libtwcli.a).
 *
 * Launchers and the variables read (docs/CLUSTER.md):
 *   slurm-array   SLURM_ARRAY_TASK_ID with SLURM_ARRAY_TASK_COUNT and/or SLURM_ARRAY_TASK_MIN
 *                 and SLURM_ARRAY_TASK_MAX (SLURM_ARRAY_TASK_STEP, default 1):
 *                 K = (ID − MIN) / STEP (MIN 0 when only COUNT is set), N = COUNT or
 *                 (MAX − MIN) / STEP + 1; both given must agree.
 *   openmpi       OMPI_COMM_WORLD_RANK, OMPI_COMM_WORLD_SIZE
 *   pmi           PMI_RANK, PMI_SIZE (MPICH/Hydra, Intel MPI, srun --mpi=pmi2)
 *   gnu-parallel  PARALLEL_SEQ (1-based), only with auto:N: K = PARALLEL_SEQ − 1
 * Rules, each refusal a message naming the variables and values:
 *   1. A launcher whose variables are only partly set (a rank without a size, an array ID
 *      without a count or range), a value that is not a decimal integer, or a part outside
 *      its range is refused, even when another launcher is complete.
 *   2. Every launcher found must give the same (K, N); with auto:N, N must equal theirs.
 *   3. PARALLEL_SEQ without auto:N is refused (GNU parallel does not export the job count).
 *   4. No launcher at all is refused, naming every variable looked for. */
#ifndef TW_CLI_SHARD_INTERNAL_H
#define TW_CLI_SHARD_INTERNAL_H

#include <stddef.h>
#include <stdint.h>

#define TW_SHARD_MAX_COUNT (1u << 20) /* largest N accepted */

/* One part of a job. */
typedef struct tw_shard {
    uint32_t index;    /* K, 0-based */
    uint32_t count;    /* N ≥ 1 (1: the whole job) */
    char source[64];   /* "explicit", or the launchers used joined by '+' ("openmpi") */
} tw_shard;

/* Parses the value of --shard ("K/N", "auto", "auto:N") into *s, reading the environment
 * for auto; returns 0, or -1 after printing "PROG: --shard ...: reason" to stderr. */
int tw_shard_parse(const char *prog, const char *value, tw_shard *s);

/* Writes `pattern` with its one "%d" replaced by part index k into out[cap] ("%%" is a
 * literal %); returns 1 when it held a %d, 0 when it holds no '%' (copied as is), -1 for any
 * other use of '%', a second %d, or a name that does not fit. */
int tw_shard_name(const char *pattern, uint32_t k, char *out, size_t cap);

#endif
