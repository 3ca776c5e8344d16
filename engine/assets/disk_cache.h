/* disk_cache.h — the content-addressed disk cache of baked images (docs/caches.md, docs/reliability.md).
 *
 * A bake is expensive (paper §5, Table 1) and its images depend only on what the caller hashes
 * (cloud model, bake settings, phase, sun direction, format version: see cu_bake_hash), so the
 * result is stored under that 64-bit hash and reused by any later run with the same inputs.
 *
 * Usage:
 *     cu_disk_cache *dc = cu_disk_cache_open(&(cu_disk_cache_desc){.dir = opt_dir}, &err);
 *     cu_cache_entry e;
 *     if (cu_disk_cache_get(dc, hash, CU_CACHE_FULL, &e) == CU_CACHE_HIT)
 *         use(e.dir, e.files[i].name)              // every file verified (size + FNV-1a 64)
 *     else
 *         cu_disk_cache_put(dc, hash, CU_CACHE_FULL, (cu_cache_file[]){{"view_0.png", .path = p}}, 1, &err);
 *     cu_disk_cache_close(dc);
 *
 * Layout under DIR (docs/caches.md has the details):
 *     <hash16>_<level>.json              the entry record, written last and atomically: the commit
 *     <hash16>_<level>.<pid>-<seq>/      the data folder the record names (files of the entry)
 *     *.tmp.<pid>, uncommitted folders   temporaries of a writer; never taken for entries
 * A put writes a fresh data folder, then the record (temp + fsync + rename over the old record),
 * then removes the old data folder. A crash or an I/O fault at any point leaves the old version
 * or the new one, never a mix; what it leaves behind is removed by cu_disk_cache_clean (run by
 * open) once its writer process is gone.
 *
 * Verification: get reads every file and compares size and checksum with the record; a missing
 * record, a missing/truncated/flipped file or a malformed record is a miss ("corrupt" counted and
 * logged) and the entry is removed, so it is rebaked and never shown.
 *
 * Levels (progressive bake): an entry exists per (hash, level): CU_CACHE_PREVIEW (e.g. 64²) and
 * CU_CACHE_FULL; cu_disk_cache_levels says which records are present without reading the data.
 *
 * GC: the total size is bounded (desc.max_bytes); the least recently used entries (the data
 * folder's mtime, set on every hit and put) go first; the entry just written is never evicted.
 *
 * Threads and processes: one cache object may be used from several threads; several processes
 * may share a folder (temporaries carry the pid; records are replaced by rename). Two writers of
 * the same hash at once each commit a complete entry; the last rename wins.
 */
#ifndef CU_DISK_CACHE_H
#define CU_DISK_CACHE_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "core/log.h"

#define CU_DISK_CACHE_LAYOUT 1            /* version of this folder layout and record format */
#define CU_CACHE_MAX_FILES 4200          /* files per entry (views ≤ 1024, ×3 with --float, + under, sun) */
#define CU_CACHE_NAME_MAX 64             /* file name bytes, NUL included */
#define CU_CACHE_PATH_MAX 1024

typedef enum cu_cache_level {
    CU_CACHE_FULL = 0,     /* full resolution */
    CU_CACHE_PREVIEW = 1,  /* low-resolution preview of a progressive bake */
    CU_CACHE_LEVELS = 8,   /* levels are 0..7; the two above are the named ones */
} cu_cache_level;

typedef enum cu_cache_result {
    CU_CACHE_MISS = 0,     /* no record */
    CU_CACHE_HIT = 1,      /* present and verified */
    CU_CACHE_CORRUPT = 2,  /* a record was there but did not verify: removed, treat as a miss */
} cu_cache_result;

typedef struct cu_disk_cache cu_disk_cache;

typedef struct cu_disk_cache_desc {
    const char *dir;           /* NULL/"": cu_disk_cache_default_dir() */
    uint64_t max_bytes;        /* 0: 2 GiB */
    int format;                /* the caller's format version, recorded and compared; 0: 1 */
    bool no_clean;             /* true: open does not remove stale temporaries */
    bool quiet;                /* true: no cache-hit/cache-miss events (corruption is still logged) */
} cu_disk_cache_desc;

/* One file of a put: its name inside the entry and either bytes in memory or a file to copy. */
typedef struct cu_cache_file {
    const char *name;          /* [A-Za-z0-9._-], 1..63 bytes, not "." or ".." */
    const void *data;          /* bytes, or NULL to copy `path` */
    size_t size;
    const char *path;          /* used when data is NULL */
} cu_cache_file;

typedef struct cu_cache_file_info {
    char name[CU_CACHE_NAME_MAX];
    uint64_t size;
    uint64_t checksum;         /* FNV-1a 64 */
} cu_cache_file_info;

/* A verified entry: its data folder and files. Release with cu_cache_entry_free. */
typedef struct cu_cache_entry {
    uint64_t hash;
    int level;
    int format;
    char dir[CU_CACHE_PATH_MAX];   /* the data folder; files are dir/name */
    int file_count;
    cu_cache_file_info *files;     /* owned */
} cu_cache_entry;

typedef struct cu_disk_cache_stats {
    uint64_t hits, misses, corrupt;    /* lookups (corrupt ones also count as misses) */
    uint64_t puts, put_failures;
    uint64_t evictions, evicted_bytes;
    uint64_t stale_removed;            /* temporaries and orphans removed by clean */
    uint64_t bytes;                    /* committed bytes as last counted (open, put, gc) */
    int entries;
} cu_disk_cache_stats;

/* The default folder: $XDG_CACHE_HOME/cumulus, else $HOME/.cache/cumulus, else
 * /tmp/cumulus-cache-<uid>. */
void cu_disk_cache_default_dir(char *dst, size_t cap);

/* Create the folder if needed, count what is there, remove stale temporaries. NULL + err
 * (CU_EXIT_IO) when the folder cannot be made. Close with cu_disk_cache_close. */
cu_disk_cache *cu_disk_cache_open(const cu_disk_cache_desc *d, cu_error *err);
void cu_disk_cache_close(cu_disk_cache *c);
const char *cu_disk_cache_dir(const cu_disk_cache *c);
/* The resolved desc (defaults filled in). */
cu_disk_cache_desc cu_disk_cache_query_desc(const cu_disk_cache *c);

/* Store files as the entry (hash, level), replacing any previous one atomically. Returns 0,
 * CU_EXIT_INPUT (bad name/count) or CU_EXIT_IO (err says which step; the previous entry, if
 * any, is still there and nothing half-written is visible). Runs gc when over max_bytes. */
cu_status cu_disk_cache_put(cu_disk_cache *c, uint64_t hash, int level, const cu_cache_file *files, int n,
                            cu_error *err);
/* Look up and verify (hash, level). On a hit fills *e (free with cu_cache_entry_free) and marks
 * the entry used for LRU. A corrupt entry is logged, counted and removed. */
cu_cache_result cu_disk_cache_get(cu_disk_cache *c, uint64_t hash, int level, cu_cache_entry *e);
/* The best level present (lowest level number that verifies: full before preview); e->level
 * says which. A corrupt level is removed and the next one tried. */
cu_cache_result cu_disk_cache_get_best(cu_disk_cache *c, uint64_t hash, cu_cache_entry *e);
void cu_cache_entry_free(cu_cache_entry *e);
/* dst = e->dir/name. */
void cu_cache_entry_path(const cu_cache_entry *e, const char *name, char *dst, size_t cap);
/* Read one file of a hit entry into memory (malloc'd, caller frees) and check it against the
 * record once more, so a file replaced or damaged after the get is never used. Returns 0,
 * CU_EXIT_INPUT (no such file in the entry) or CU_EXIT_IO (unreadable or not matching). */
cu_status cu_cache_entry_read(const cu_cache_entry *e, const char *name, void **data, size_t *size, cu_error *err);
/* Accept the files of entry (hash, level) as they are now: re-record their sizes and checksums
 * (a new record, written atomically). For a deliberate edit of a cached image — the runtime saw
 * the write finish (watch.h) and decoded the file — never for damage found by get. Returns 0,
 * CU_EXIT_INPUT (no such entry, or a file of the record is missing) or CU_EXIT_IO. */
cu_status cu_disk_cache_adopt(cu_disk_cache *c, uint64_t hash, int level, cu_error *err);
/* Bit mask of the levels whose records are present (not verified: cheap, for progressive
 * lookups, "is a preview there?"). */
unsigned cu_disk_cache_levels(cu_disk_cache *c, uint64_t hash);
/* Remove the entry (hash, level); true when there was one. */
bool cu_disk_cache_remove(cu_disk_cache *c, uint64_t hash, int level);
/* Evict least recently used entries until the total is at most max_bytes (0: the desc's);
 * returns the number of bytes freed. */
uint64_t cu_disk_cache_gc(cu_disk_cache *c, uint64_t max_bytes);
/* Remove temporaries and uncommitted/orphaned data folders whose writer process is gone (or
 * older than a day); returns how many were removed. */
int cu_disk_cache_clean(cu_disk_cache *c);
cu_disk_cache_stats cu_disk_cache_query_stats(cu_disk_cache *c);

/* Parse an entry record (for tools and the fuzz target). Returns 0 and fills *e (dir is the
 * record's data folder name, relative) or CU_EXIT_INPUT with a reason; never crashes. */
cu_status cu_disk_cache_parse_record(const char *text, size_t len, cu_cache_entry *e, char *data_dir, size_t cap,
                                     cu_error *err);

/* FNV-1a 64 of bytes, continuing from h (start with CU_CACHE_FNV_OFFSET). */
#define CU_CACHE_FNV_OFFSET 0xcbf29ce484222325ull
uint64_t cu_cache_fnv1a64(const void *data, size_t n, uint64_t h);

#endif
