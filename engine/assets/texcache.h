/* texcache.h — the CPU cache of decoded views and the GPU residency policy (docs/caches.md §2, paper §6.3).
 *
 * At run time the blend of paper §6.3 needs, per cloud, the front view, its two neighbours and the
 * under view (docs/contract.md §5.3); the camera moves, so the next ring views are needed soon. Decoding a PNG
 * and uploading a texture cost milliseconds, so both stages are cached:
 *
 *   disk cache (disk_cache.h) → CPU cache of decoded cu_images → GPU cache of textures
 *
 * Keys are (content hash, view index, level): the hash is the cloud's bake hash, view is the ring
 * index 0..n-1 or CU_VIEW_UNDER / CU_VIEW_SUN, level is CU_CACHE_FULL or CU_CACHE_PREVIEW.
 *
 * CPU cache: LRU by bytes (w·h·16 per float RGBA image). Thread-safe: workers put decoded images,
 * the main thread acquires them. An acquired image is never evicted or freed until released
 * (cu_cpu_view handle with a generation, so a stale handle is detected).
 *
 * GPU cache: the policy and accounting only, no GL. The renderer supplies upload(user, image) →
 * texture id and release(user, id); the cache decides what stays resident under a byte budget.
 * Once per frame: cu_gpu_cache_begin_frame, then pin what the blend needs now and its neighbours
 * (cu_gpu_cache_pin / cu_gpu_cache_pin_ring); pinned entries are never evicted. Unpinned entries
 * go least recently used first. A pinned upload goes through even over the budget (the frame
 * needs it; counted in over_budget); an unpinned upload that does not fit is refused (returns 0).
 * Uploading a key that is resident swaps the texture behind it (a texture-swapped event), which is
 * how a rebake or a hot-reloaded PNG replaces what is shown. Main thread only.
 */
#ifndef CU_TEXCACHE_H
#define CU_TEXCACHE_H

#include <stdbool.h>
#include <stdint.h>

#include "core/image.h"

#define CU_VIEW_UNDER (-1)
#define CU_VIEW_SUN (-2)

typedef struct cu_view_key {
    uint64_t hash;   /* the cloud's bake hash */
    int32_t view;    /* ring index, CU_VIEW_UNDER or CU_VIEW_SUN */
    int32_t level;   /* CU_CACHE_FULL (0), CU_CACHE_PREVIEW (1), ... */
} cu_view_key;

/* ---- CPU cache ---------------------------------------------------------------------------------- */

typedef struct cu_cpu_cache cu_cpu_cache;
typedef struct cu_cpu_view { uint32_t id; } cu_cpu_view; /* slot + generation; 0 = invalid */

typedef struct cu_cpu_cache_desc {
    uint64_t max_bytes;  /* 0: 512 MiB */
} cu_cpu_cache_desc;

typedef struct cu_cpu_cache_stats {
    uint64_t hits, misses, puts, evictions;
    uint64_t bytes, max_bytes;
    int count, acquired;
} cu_cpu_cache_stats;

cu_cpu_cache *cu_cpu_cache_make(const cu_cpu_cache_desc *d); /* NULL when out of memory */
void cu_cpu_cache_destroy(cu_cpu_cache *c);                  /* every view must be released */
/* Insert a decoded image; the cache takes img's pixels (img is zeroed). A previous image of the
 * same key is replaced (freed when its last acquirer releases it). Then evicts LRU unacquired
 * images until the total fits. Returns false (and frees the pixels) when out of memory. */
bool cu_cpu_cache_put(cu_cpu_cache *c, cu_view_key key, cu_image *img);
/* Acquire the image of key (bumps LRU); {0} on a miss. */
cu_cpu_view cu_cpu_cache_acquire(cu_cpu_cache *c, cu_view_key key);
/* The image behind an acquired handle; NULL for a stale or released handle. */
const cu_image *cu_cpu_cache_image(cu_cpu_cache *c, cu_cpu_view v);
void cu_cpu_cache_release(cu_cpu_cache *c, cu_cpu_view v);
bool cu_cpu_cache_contains(cu_cpu_cache *c, cu_view_key key);
/* Drop every image of a hash (a cloud edit made them stale); acquired ones go at release. */
int cu_cpu_cache_invalidate(cu_cpu_cache *c, uint64_t hash);
cu_cpu_cache_stats cu_cpu_cache_query_stats(cu_cpu_cache *c);

/* Disk → CPU: decode the PNG `name` of a verified disk-cache entry (disk_cache.h) and put it as
 * key. Safe on a worker thread. Returns 0, or CU_EXIT_INPUT/CU_EXIT_IO + err (nothing put). */
struct cu_cache_entry;
cu_status cu_cpu_cache_load_png(cu_cpu_cache *c, cu_view_key key, const struct cu_cache_entry *e, const char *name,
                                cu_error *err);

/* ---- GPU cache policy --------------------------------------------------------------------------- */

typedef struct cu_gpu_cache cu_gpu_cache;

typedef uint32_t (*cu_gpu_upload_fn)(void *user, const cu_image *img); /* texture id, 0 = failed */
typedef void (*cu_gpu_release_fn)(void *user, uint32_t tex);
/* Told after the budget made the cache release key's texture (not for swaps, cu_gpu_cache_evict or
 * cu_gpu_cache_evict_hash, which the caller asked for). */
typedef void (*cu_gpu_evicted_fn)(void *user, cu_view_key key, uint64_t bytes);

typedef struct cu_gpu_cache_desc {
    uint64_t budget_bytes;     /* 0: 256 MiB */
    int bytes_per_texel;       /* 0: 4 (RGBA8) */
    /* optional: the exact bytes of img's texture (compact layers, mip chains); NULL:
     * width · height · bytes_per_texel */
    uint64_t (*bytes)(void *user, const cu_image *img);
    cu_gpu_upload_fn upload;   /* required */
    cu_gpu_release_fn release; /* required */
    cu_gpu_evicted_fn evicted; /* optional; NULL: the cache emits a "texture-evicted" event itself */
    void *user;
    /* optional, mip trimming (cu_gpu_cache_trim): texture tex remade with only its levels
     * first.. (first 0: every level), its exact bytes in *bytes; 0 = it cannot be (tex stays) */
    uint32_t (*remake)(void *user, uint32_t tex, int first, uint64_t *bytes);
} cu_gpu_cache_desc;

typedef struct cu_gpu_cache_stats {
    uint64_t hits, misses, uploads, swaps, evictions, refused, failed, over_budget;
    uint64_t trims, grows; /* cu_gpu_cache_trim calls that dropped / brought back levels */
    uint64_t bytes, pinned_bytes, budget_bytes;
    int count, pinned;
} cu_gpu_cache_stats;

cu_gpu_cache *cu_gpu_cache_make(const cu_gpu_cache_desc *d); /* NULL without upload/release */
void cu_gpu_cache_destroy(cu_gpu_cache *c);                  /* releases every texture */
/* A new frame: forget last frame's pins. */
void cu_gpu_cache_begin_frame(cu_gpu_cache *c);
/* Keep key resident this frame (whether it is resident yet or not). */
void cu_gpu_cache_pin(cu_gpu_cache *c, cu_view_key key);
/* Pin ring views front-radius .. front+radius (mod n) and the under view of (hash, level). */
void cu_gpu_cache_pin_ring(cu_gpu_cache *c, uint64_t hash, int level, int n, int front, int radius);
/* The resident texture of key (bumps LRU) or 0. */
uint32_t cu_gpu_cache_find(cu_gpu_cache *c, cu_view_key key);
/* The resident texture of (hash, view) at the best level present (lowest level number), with the
 * level in *level_out; 0 when none is resident. */
uint32_t cu_gpu_cache_find_best(cu_gpu_cache *c, uint64_t hash, int view, int *level_out);
/* Make img resident as key (swapping a resident texture of the same key), evicting unpinned LRU
 * entries as needed. Returns the texture or 0 (refused: no room for an unpinned entry, or the
 * upload failed). */
uint32_t cu_gpu_cache_upload(cu_gpu_cache *c, cu_view_key key, const cu_image *img);
/* Release key's texture when resident (a CPU image replaced it and the upload was refused: the
 * old one must not be shown); returns whether one was. */
bool cu_gpu_cache_evict(cu_gpu_cache *c, cu_view_key key);
/* Release every texture of a hash; returns how many. */
int cu_gpu_cache_evict_hash(cu_gpu_cache *c, uint64_t hash);
bool cu_gpu_cache_is_pinned(cu_gpu_cache *c, cu_view_key key);
/* Mip trimming (docs/sky_scale.md §2): keep only levels first.. of key's texture (desc.remake
 * makes the new one, the old one is released; the bytes counted become the new texture's exact
 * bytes). A trim to fewer levels always fits; bringing levels back is a pinned upload when key is
 * pinned (it goes through over the budget, counted in over_budget) and otherwise needs room (LRU
 * unpinned entries are evicted; refused when they would not make it). Returns the texture now
 * resident (the old one when nothing changed or it could not be remade), 0 when key is not. */
uint32_t cu_gpu_cache_trim(cu_gpu_cache *c, cu_view_key key, int first);
/* The first level key's texture holds (0 after an upload), -1 when it is not resident. */
int cu_gpu_cache_first(cu_gpu_cache *c, cu_view_key key);
/* key's counted bytes, 0 when it is not resident. */
uint64_t cu_gpu_cache_bytes(cu_gpu_cache *c, cu_view_key key);
cu_gpu_cache_stats cu_gpu_cache_query_stats(cu_gpu_cache *c);

#endif
