/* util.h — files, paths, time and a deterministic parallel-for.
 *
 * Files: every write of a user-visible file goes through cu_write_file_atomic (temporary name in
 * the same folder, fsync, rename), so a crash leaves the old version or the new one, never a mix.
 * Parallel: cu_parallel_for hands out item indices to T threads; results must depend on the item
 * index only (never on which thread ran it), which keeps output byte-identical for any T.
 */
#ifndef CU_UTIL_H
#define CU_UTIL_H

#include <stddef.h>
#include <stdint.h>
#include <stdbool.h>

#include "core/log.h"

/* Read a whole file; returns malloc'd buffer (NUL-terminated, caller frees) or NULL + err. */
char *cu_read_file(const char *path, size_t *size_out, size_t max_size, cu_error *err);
/* Write atomically: path.tmp.<pid> → fsync → rename. Returns 0 or CU_EXIT_IO + err. */
cu_status cu_write_file_atomic(const char *path, const void *data, size_t size, cu_error *err);
/* mkdir -p. */
cu_status cu_mkdirs(const char *path, cu_error *err);
bool cu_file_exists(const char *path);
/* dst = dir + "/" + name (bounded). */
void cu_path_join(char *dst, size_t cap, const char *dir, const char *name);

/* Monotonic seconds. */
double cu_now(void);

/* Number of online cores (at least 1). */
int cu_cpu_count(void);

typedef void (*cu_parallel_fn)(void *ctx, int item, int thread);
/* Run fn(ctx, i, thread) for i in [0, n) on `threads` threads (<=0: all cores). Items are taken
 * from a shared atomic counter; returns when all are done. */
void cu_parallel_for(int n, int threads, cu_parallel_fn fn, void *ctx);

/* Fault injection hook for I/O tests (issue 13): when > 0, the n-th write/rename/fsync in
 * cu_write_file_atomic fails with EIO. 0 disables. */
extern int cu_fault_io_countdown;

#endif
