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
/* Remove path.tmp.<pid> files that cu_write_file_atomic left for `path` when a process died
 * mid-write (kill -9, power loss): those whose pid is not running. Temporaries of a live process
 * are kept (it may be writing). Returns how many were removed. One folder scan: call it where a
 * file is saved repeatedly (a scene, Ctrl+S), not per file of a bake. */
int cu_remove_stale_temps(const char *path);
/* mkdir -p. */
cu_status cu_mkdirs(const char *path, cu_error *err);
bool cu_file_exists(const char *path);
/* dst = dir + "/" + name (bounded). */
void cu_path_join(char *dst, size_t cap, const char *dir, const char *name);

/* Clocks, in seconds. cu_wall_seconds is the wall clock (monotonic: differences are elapsed time);
 * cu_process_cpu_seconds is the CPU time of every thread of the process (what a parallel bake
 * costs), cu_thread_cpu_seconds that of the calling thread only (what one frame costs the thread
 * that drew it, not the workers beside it). */
double cu_wall_seconds(void);
double cu_process_cpu_seconds(void);
double cu_thread_cpu_seconds(void);

/* Growth of a malloc'd array: *p holds *cap items of elem bytes; make room for at least need
 * items, doubling from *cap (or from first when the array is empty) and stopping at max (0 = no
 * bound). On failure (out of memory, need > max, size overflow) *p and *cap are kept. */
bool cu_grow(void **p, size_t *cap, size_t need, size_t elem, size_t first, size_t max);

/* Number of online cores (at least 1). */
int cu_cpu_count(void);

typedef void (*cu_parallel_fn)(void *ctx, int item, int thread);
/* Run fn(ctx, i, thread) for i in [0, n) on `threads` threads (<=0: all cores). Items are taken
 * from a shared atomic counter; returns when all are done. */
void cu_parallel_for(int n, int threads, cu_parallel_fn fn, void *ctx);

/* Fault injection hook for I/O tests: when > 0, the n-th write/rename/fsync in
 * cu_write_file_atomic (and the extra steps of the disk cache) fails, with errno set to
 * cu_fault_io_errno (EIO when 0; tests use EIO and ENOSPC). 0 disables. Not thread-safe: tests
 * set it around single-threaded writes. */
extern int cu_fault_io_countdown;
extern int cu_fault_io_errno;
/* Counts one fault point; true (errno set) when it is the one that must fail. */
bool cu_fault_io_hit(void);

/* File names written inside input files (docs/reliability.md "Paths").
 *
 * A name is relative to the folder of the file that names it (`folder`; NULL: the current
 * folder). Unless allow_any, absolute names are refused, and so are ".." segments that climb out
 * of the asset root: the folder itself, or, for a file inside the shipped assets tree
 * (`assets_dir`; NULL: the default of cu_assets_dir), that tree (so assets/scripts/x.json may
 * name ../scenes/y.json). The check is on the text: "a/../b" is "b", symbolic links are trusted
 * like the folder holding them. Empty names and names of a folder ("a/..") are refused even with
 * allow_any. `kind` names the naming file in messages ("scene", "script", "manifest"). out gets
 * the folder joined with the normalised name; refusal is CU_EXIT_INPUT with a message naming
 * the name, and out[0] = 0. */
cu_status cu_path_resolve_in(const char *assets_dir, const char *folder, const char *name, const char *kind,
                             bool allow_any, char *out, size_t cap, cu_error *err);
/* cu_path_resolve_in with the default assets tree (assets_dir NULL). */
cu_status cu_path_resolve(const char *folder, const char *name, const char *kind, bool allow_any, char *out,
                          size_t cap, cu_error *err);
/* The folder part of a file path into out ("." when it has none, "/" for a file in the root). */
void cu_path_folder(const char *file, char *out, size_t cap);
/* What the readers of names in files (playthrough scripts, editor scripts, bake manifests) pass
 * to cu_path_resolve_in, given to each in its load call or desc. Zero (and a NULL pointer where
 * one is taken) is the library default: the default assets tree, and any name accepted (an
 * embedding program names its own files). The `cumulus` program sets contained unless
 * --allow-any-path is given, and assets_dir from $CUMULUS_ASSETS. */
typedef struct cu_path_policy {
    const char *assets_dir; /* the shipped assets tree (cu_assets_dir); NULL: the default */
    bool contained;         /* names stay inside the asset root (allow_any false); false: any name */
} cu_path_policy;
/* The shipped assets tree (shaders/, scenes/, scripts/): `dir`, or CUMULUS_SOURCE_DIR "/assets"
 * when dir is NULL or "" (the default of every desc's assets_dir). */
const char *cu_assets_dir(const char *dir);

#endif
