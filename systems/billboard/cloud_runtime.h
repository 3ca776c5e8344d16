/* cloud_runtime.h — cloud entities at run time: billboards, the triple-layer blend, the under
 * layer, asynchronous bakes and cloud shadows as one ECS feature module (paper §6.2–6.4,
 * docs/contract.md §5).
 *
 * Usage:
 *     cu_world *w = cu_world_make(NULL);
 *     cu_clouds *m = cu_clouds_import(w, &(cu_clouds_desc){.scene = &scene, .gpu = gpu});
 *     cu_clouds_spawn(m);                            // one entity per scene cloud
 *     each frame: cu_clouds_set_observer(m, eye, look);
 *                 cu_clouds_update(m);               // hot reload (watched scene / bake folder)
 *                 cu_world_progress(w, dt);          // dispatch bakes, blend, billboard, shadows
 *                 cu_jobs_dowork(0, 0.002);          // finished views become textures here
 *                 n = cu_clouds_quads(m, &quads);    // what the renderer draws, back to front
 *     cu_clouds_destroy(m); cu_world_destroy(w);
 *
 * Components (all registered with reflection tables, so the editor and `inspect` can show them):
 *   "Cloud"        cu_cloud_c        which scene cloud, its centre, bounding radius, ring size;
 *   "Billboard"    cu_billboard_c    quad centre, half size (bounding radius), yaw, tilt;
 *   "CloudViews"   cu_cloud_views_c  handle of the cloud's baked view set in the module's cache
 *                                    and its state: pending → preview (some views) → full;
 *   "Blend"        cu_blend_c        front/near/far view indices + weights and the under weight,
 *                                    rewritten every frame;
 *   "ShadowCaster" cu_shadow_caster_c the cloud's shadow footprint on the ground (only when the
 *                                    scene's shadows are not "off").
 * Systems, by phase (registration order inside a phase):
 *   CU_ON_BAKE_DISPATCH "cloud_bake_dispatch"  submits bakes of missing views to engine/jobs:
 *        first one "prepare" job per cloud (voxelise + light, cloud_bake's cu_cloud_volume_load),
 *        then what the entity's last Blend draws (its ring views of weight > 0, the under view
 *        when its weight is > 0, the map of its ground shadow when one is drawn), then the front
 *        view and its neighbours, the under view and the sun transmittance map, then the rest of
 *        the ring by angular distance from the current observer, a few in flight per cloud so
 *        the order follows the camera. Workers only fill their own job data; the main thread
 *        turns images into textures when cu_jobs_dowork delivers them.
 *   CU_ON_BLEND "cloud_blend_weights"  cu_blend_compute (systems/cloud_blend) per cloud: the
 *        formulas live there only; this writes Blend and the Billboard angles.
 *   CU_ON_PRE_RENDER "cloud_shadow"    (absent with shadows "off") rebuilds the ground shadow
 *        map when a caster's under view / transmittance map arrived or it moved, a few rows per
 *        progress into a second buffer swapped in when complete (cu_clouds_desc.shadow_budget).
 * Threads: the world, the view cache and the textures belong to the main thread.
 *
 * Missing views (state preview): a ring slot whose view is not baked yet shows the nearest baked
 * ring view; a missing under view gives its weight to the front slot; a cloud with no ring view
 * yet is not drawn. Weights therefore always sum to 1.
 *
 * GPU cache: every layer texture goes through a cu_gpu_cache (engine/assets/texcache.h)
 * with the budget cu_clouds_desc.gpu_budget_bytes; cu_clouds_quads pins what the frame draws and
 * the ring neighbours, evicted layers are uploaded again from the CPU copy, and a layer that is
 * not resident or not uploaded yet (gpu.layer_ready) is replaced by the nearest one that is.
 *
 * Compositing: layers are premultiplied linear colour (cu_image), uploaded as RGBA16F with
 * mipmaps by the GPU callback (engine/gfx cu_gfx_texture_make_layer): filtering premultiplied
 * values cannot make dark or bright halos at cloud edges (tests/unit/test_runtime_gpu.c checks a
 * white cloud over a white sky).
 */
#ifndef CU_CLOUD_RUNTIME_H
#define CU_CLOUD_RUNTIME_H

#include <stdbool.h>
#include <stdint.h>

#include "cloud_blend/blend.h"
#include "core/cmath.h"
#include "core/image.h"
#include "core/util.h"
#include "ecs/ecs.h"
#include "gfx/renderer.h" /* cu_cloud_quad (types only: no GL here) */
#include "scene/scene.h"

/* ---- components ------------------------------------------------------------------------------ */

typedef struct cu_cloud_c {
    int scene_index;      /* index into the scene's clouds */
    double center[3];     /* world (the cloud's position) */
    double radius;        /* bounding radius, >= 1 m */
    int views;            /* ring views n */
    double view_distance; /* ring radius of the bake */
    double bake_elevation;/* cached eb of the calibrated under mode */
} cu_cloud_c;

typedef struct cu_billboard_c {
    double center[3];
    double half_size;     /* metres */
    double yaw, tilt;     /* degrees (renderer.h's convention) */
} cu_billboard_c;

typedef enum cu_views_state {
    CU_VIEWS_PENDING = 0, /* nothing baked yet: not drawn */
    CU_VIEWS_PREVIEW = 1, /* some ring views baked: drawn with substitutes */
    CU_VIEWS_FULL = 2,    /* every ring view, the under view and the transmittance map */
    CU_VIEWS_FAILED = 3,  /* the bake failed (logged): not drawn */
} cu_views_state;

typedef struct cu_cloud_views_c {
    uint32_t set;         /* handle into the module's view cache (index | generation << 20) */
    int state;            /* cu_views_state */
    int ready;            /* ring views baked */
    int total;            /* ring views n */
} cu_cloud_views_c;

typedef struct cu_blend_c {
    int view[3];          /* front, near, far */
    double weight[3];     /* (1 − OB) included */
    double under_weight;  /* OB */
    double phi, r, a, e;  /* degrees / metres, as cu_blend_result */
    int visible;          /* 1: in the view cone this frame (written); 0: culled, the fields above
                             keep the last frame it was visible in (cu_clouds_set_view) */
} cu_blend_c;

typedef struct cu_shadow_caster_c {
    double min[2], max[2]; /* ground footprint (x, z), metres */
} cu_shadow_caster_c;

extern const cu_type cu_type_cloud_c, cu_type_billboard_c, cu_type_cloud_views_c, cu_type_blend_c,
    cu_type_shadow_caster_c;

/* ---- module ---------------------------------------------------------------------------------- */

/* How views become textures (main thread). NULL callbacks: keep CPU images only (tests, bench).
 * Ids are cu_texture ids of engine/gfx, 0 = failed. */
typedef struct cu_clouds_gpu {
    uint32_t (*layer_make)(void *user, const cu_image *img);            /* premultiplied layer */
    uint32_t (*shadow_make)(void *user, const float *lit, int w, int h);/* fraction lit, row 0 = min z */
    bool (*shadow_update)(void *user, uint32_t id, const float *lit);   /* same size */
    void (*destroy)(void *user, uint32_t id);
    void *user;
    /* optional: whether a layer made by layer_make can be drawn yet (engine/gfx uploads
     * under a per-frame budget: a texture is pending until a later frame begins). A quad never
     * draws a layer that is not ready while a ready ring view can stand in for it. NULL: always. */
    bool (*layer_ready)(void *user, uint32_t id);
    /* optional: the GPU bytes of the texture layer_make makes of img (the budget counts them);
     * NULL: RGBA16F with mips, w·h·11 */
    uint64_t (*layer_bytes)(void *user, const cu_image *img);
    /* optional, mip trimming (docs/sky_scale.md §2): layer `id` made again with only its levels
     * first.. (first 0: all of them), drawable at once, its exact bytes in *bytes; the module then
     * destroys id. 0: it cannot be (id stays). NULL: layers keep every level. */
    uint32_t (*layer_remake)(void *user, uint32_t id, int first, uint64_t *bytes);
    /* optional, the part of layer_make that needs no GL (encoding a compact layer,
     * docs/sky_scale.md §1), called on the job worker that baked img, concurrently with other
     * workers and the main thread: its result (NULL: none) is handed to layer_make_prepared on the
     * main thread with the same image, or to layer_prepared_free when the view is dropped. */
    void *(*layer_prepare)(void *user, const cu_image *img);
    uint32_t (*layer_make_prepared)(void *user, const cu_image *img, void *prepared); /* takes prepared */
    void (*layer_prepared_free)(void *user, void *prepared);
} cu_clouds_gpu;

enum { CU_CLOUDS_SHADOWS_SCENE = 0, CU_CLOUDS_SHADOWS_PHYSICAL, CU_CLOUDS_SHADOWS_PAPER, CU_CLOUDS_SHADOWS_OFF };

typedef struct cu_clouds_desc {
    const cu_scene *scene;  /* required; must outlive the module and not change under it */
    cu_clouds_gpu gpu;
    int views, resolution, voxels, orders; /* bake overrides, 0 = the scene's */
    int shadows;            /* 0: the scene's; else cu_shadow_mode + 1 (CU_CLOUDS_SHADOWS_*) */
    int shadow_resolution;  /* texels on the long side of the ground map; 0 = 1024 */
    /* the ground map is rebuilt over several progress calls (docs/time_of_day.md §8): at most
     * this many caster-texels each (a row is never split), the finished map swapped in whole;
     * 0 = CU_CLOUDS_SHADOW_BUDGET; < 0: the whole map in the progress its casters changed */
    int shadow_budget;
    int inflight_per_cloud; /* view jobs in flight (queued, running or awaiting delivery) per
                               cloud; 0 = 2·threads + 2 */
    int bake_threads;       /* threads inside one job (the prepare step); 0 = 1 */
    bool generic_loop;      /* the ray caster's generic inner loop (cloud_bake/raycast.h) */
    bool keep_images;       /* keep CPU copies of ring views (tests); under/transmittance always kept */
    bool no_bake;           /* never submit bakes (bench, manifest-only) */
    /* progressive bake: first a low-resolution preview of the views nearest the camera
     * (preview_resolution², from a coarse volume of at most preview_voxels), then full resolution */
    bool progressive;
    int preview_resolution; /* 0 = 64 (a preview is only made when the bake's resolution is larger) */
    int preview_voxels;     /* 0 = 32 */
    /* follow a plan (cu_plan_make of this scene, systems/plan; it must outlive the
     * module). cu_clouds_spawn makes no entity for a cloud with no products, the dispatch bakes
     * only the planned products (a set is full when they are), and there is no cloud_shadow
     * system when no cloud casts a visible shadow. NULL: every product of every cloud. */
    const struct cu_plan *plan;
    /* GPU cache: the layer textures (ring and under views) are resident under this many
     * bytes (engine/assets/texcache.h cu_gpu_cache; counted as w·h·11: RGBA16F plus its mip chain,
     * rounded up). Each cu_clouds_quads pins what its quads draw and the ring neighbours (front ±2,
     * under view); the rest goes least recently used first and is uploaded again from the CPU copy
     * (kept for every view under a finite budget) when a frame needs it. 0 = no limit (nothing is
     * ever evicted, and ring images are not kept on the CPU: the default). */
    uint64_t gpu_budget_bytes;
    /* the names a bake folder's manifest.json gives its files (cu_clouds_load_manifest, hot
     * reload): with paths.contained each stays inside the manifest's folder (asset root of
     * core/util.h cu_path_resolve_in, paths.assets_dir borrowed for the module's life), checked
     * before anything is loaded. Zero: any name (the library default). */
    cu_path_policy paths;
    /* time of day (docs/time_of_day.md): a change of the sun's direction (cu_clouds_set_sun) is a
     * change of light, not of shape. Views are relit from the kept voxel grid, drawn ones first;
     * a drawn cloud keeps its last lit views until the relit ones arrive, which cross-fade in over
     * fade_time seconds of progress dt (0 = 0.5 s; < 0: no fade). A slot is relit when its
     * lighting's sun is more than relight_angle degrees from the true sun (0 = 1°). */
    double fade_time;
    double relight_angle;
    /* mip trimming (docs/sky_scale.md §2; needs gpu.layer_remake, a view with a fov and the frame's
     * height, cu_clouds_set_frame_height): each cloud's layers keep only the mip levels its nearest
     * quad can sample, one level finer for safety; levels come back in the very cu_clouds_quads
     * call whose quads need them, and are dropped only after trim_frames calls (0 = 30) in which
     * no quad needed them, half a level past the boundary (hysteresis). keep_all_mips: off. */
    bool keep_all_mips;
    int trim_frames;
    /* relights aim ahead (docs/time_of_day.md §4): while the sun turns steadily (its angular
     * velocity estimated from successive cu_clouds_set_sun calls over the progress dt), a relight is
     * lit for the sun relight_lead seconds on (0 = measured: the time from a relight's submit to its
     * first relit view plus half the time between two relights of a set — until a set was relit twice,
     * the time between two relights of any sets times the sets drawn; < 0 = the true sun). No
     * prediction after a jump (more than CU_CLOUDS_SUN_JUMP degrees in one step), above
     * CU_CLOUDS_SUN_FAST °/s, or when the sun was not set for 0.5 s. */
    double relight_lead;
    /* cu_clouds_load_manifest decodes the bake folder's PNGs and prepares their layers
     * (gpu.layer_prepare: the compact encoding) on the engine/jobs workers, the main thread only
     * stores them (docs/sky_scale.md §3). load_on_main: all of it on the calling thread, as before
     * (benchmarks). */
    bool load_on_main;
} cu_clouds_desc;

typedef struct cu_clouds cu_clouds;

/* The defaults of cu_clouds_desc.relight_angle (degrees) and fade_time (seconds); the angle's
 * measured error is in docs/time_of_day.md. */
#define CU_CLOUDS_RELIGHT_ANGLE 1.0
#define CU_CLOUDS_FADE_TIME 0.5
/* The default of cu_clouds_desc.shadow_budget (caster-texels per progress; the measured cost per
 * caster-texel is in docs/time_of_day.md §8). */
#define CU_CLOUDS_SHADOW_BUDGET 131072
/* The sun's motion relights predict (cu_clouds_desc.relight_lead): a step larger than JUMP degrees
 * is a jump, a rate above FAST degrees per second is not predicted, and LEAD_MAX caps how far
 * ahead (seconds and degrees). */
#define CU_CLOUDS_SUN_JUMP 5.0
#define CU_CLOUDS_SUN_FAST 15.0
#define CU_CLOUDS_LEAD_MAX_S 6.0
#define CU_CLOUDS_LEAD_MAX_DEG 8.0

/* Register the components and systems into w (needs engine/jobs set up to bake). Returns NULL
 * (logged) on bad input or OOM. Release with cu_clouds_destroy before cu_world_destroy. */
cu_clouds *cu_clouds_import(cu_world *w, const cu_clouds_desc *d);
/* Cancel this module's jobs, wait for their delivery, free textures and the cache. */
void cu_clouds_destroy(cu_clouds *m);

typedef struct cu_clouds_components {
    cu_component cloud, billboard, views, blend, shadow;
    cu_system dispatch, weights, shadow_system; /* shadow_system is {0} with shadows "off" */
} cu_clouds_components;
cu_clouds_components cu_clouds_query_components(const cu_clouds *m);

/* One entity per scene cloud (with CloudViews pending). Returns how many were made. */
int cu_clouds_spawn(cu_clouds *m);
/* An entity for scene cloud i (for benches: many entities may share one scene cloud). */
cu_entity cu_clouds_spawn_one(cu_clouds *m, int scene_index, const double center[3]);

/* The observer of the next progress (camera eye and look-at point); every cloud is blended. */
void cu_clouds_set_observer(cu_clouds *m, cu_v3 eye, cu_v3 look);
/* The same with the camera's vertical field of view and aspect (width/height): clouds whose
 * bounding sphere lies wholly outside the view's cone are culled (Blend.visible = 0, no quad, no
 * blend computed). fov_deg <= 0: no culling. */
void cu_clouds_set_view(cu_clouds *m, cu_v3 eye, cu_v3 look, double fov_deg, double aspect);
/* The height in pixels of the frames drawn (mip trimming, cu_clouds_desc.keep_all_mips: a frame
 * taller than this may sample trimmed levels); 0 (the default): unknown, every level is kept. */
void cu_clouds_set_frame_height(cu_clouds *m, int pixels);

/* Load a bake folder written by cu_bake_scene / `cumulus bake` into the view cache of every
 * cloud whose manifest hash matches. Returns 0, CU_EXIT_INPUT (malformed manifest) or CU_EXIT_IO. */
cu_status cu_clouds_load_manifest(cu_clouds *m, const char *dir, int *loaded, cu_error *err);
/* The same without waiting (docs/sky_scale.md §3): each file's decode and layer preparation is
 * submitted to engine/jobs and the view is stored when cu_jobs_dowork delivers it (a frame's
 * delivery budget); a set bakes nothing while its files load, and what they miss bakes after.
 * *queued = clouds whose files were submitted. Without a job system (or with load_on_main) it is
 * cu_clouds_load_manifest. */
cu_status cu_clouds_load_manifest_async(cu_clouds *m, const char *dir, int *queued, cu_error *err);

/* Progress + deliver until every cloud is full (or failed), or timeout_s passes. Returns true
 * when everything is baked. The synchronous mode of headless renders and tests. */
bool cu_clouds_bake_all(cu_clouds *m, cu_world *w, double timeout_s);

/* Clouds still waiting for views (pending or preview). */
int cu_clouds_incomplete(const cu_clouds *m);

/* The renderer's quads for the current Blend/Billboard state (renderer.h's cu_cloud_quad),
 * sorted back to front from the last observer; owned by the module, valid until the next call. */
int cu_clouds_quads(cu_clouds *m, const cu_cloud_quad **quads);

/* The baked image of one view of an entity's set (slot 0..n-1 ring, n under, n+1 transmittance),
 * NULL when not baked or not kept. */
const cu_image *cu_clouds_view_image(const cu_clouds *m, cu_entity e, int slot);
/* Its layer texture when resident in the GPU cache now (slots 0..n), else 0 (not baked, evicted,
 * no GPU callbacks). Counts as a use for the cache's LRU order. */
uint32_t cu_clouds_view_texture(const cu_clouds *m, cu_entity e, int slot);

/* ---- edits, staleness, hot reload ------------------------------------------------------------
 * Every view set has a generation. An edit bumps it, cancels the set's undelivered jobs by key
 * (cu_jobs_cancel_key: the key carries the generation), drops the set's views (a stale image is
 * never shown: the cloud is pending until the new generation's first view arrives) and lets the
 * dispatch bake it again. Edits come from:
 *   - cu_clouds_edit (shape, parameters, position of one scene cloud);
 *   - a change notification on the Cloud component (cu_set / cu_modified) whose centre height
 *     differs from the baked one (the ring's elevation changes the images; a horizontal move only
 *     moves the billboard, docs/contract.md §4);
 *   - cu_clouds_reload_scene / the scene watcher: only clouds whose bake hash changed.
 * Results of older generations that still arrive are dropped and counted (stats.stale_dropped). */

/* Replace scene cloud i's description (deep copy). Entities showing it whose centre was the old
 * position follow the new one. Returns 0 or CU_EXIT_INPUT (bad index) / CU_EXIT_IO (OOM). */
cu_status cu_clouds_edit(cu_clouds *m, int scene_index, const cu_cloud_desc *desc);
/* Diff a newly loaded (or edited: the editor calls this after every committed edit) scene against
 * the running one, without rebuilding the module. The cloud count may differ. Each new cloud
 * continues a running one matched by, in this order: the same name; else (a rename) a running
 * cloud baked with the same bake hash; else the one at the same index (renamed and edited in
 * place). Then:
 *   - matched, same bake hash (model, settings, sun; the height is part of it): keeps its views
 *     and textures (same ids); a horizontal move only moves its entities (those that stood at the
 *     old position);
 *   - matched, other hash: rebaked (new generation, its jobs cancelled, cloud-edited "reloaded");
 *   - new cloud: a new view set, one entity at its position, baked (cloud-edited "added");
 *   - running cloud with no match: its entities are destroyed, its jobs cancelled, its textures
 *     and images freed (cloud-edited "removed").
 * Scene indices follow s: Cloud.scene_index / CloudViews.set of kept entities are renumbered
 * (entity ids stay), so scene index i names s->clouds[i] afterwards. The shadow map is
 * recomputed when casters come or go. The module keeps its own copy of s from then on (s may be
 * freed). Returns 0, CU_EXIT_INPUT (NULL) or CU_EXIT_IO (out of memory: the running scene
 * stays). *changed (may be NULL) = clouds that will bake (rebaked + added);
 * stats.clouds_added / clouds_removed count the others. */
cu_status cu_clouds_reload_scene(cu_clouds *m, const cu_scene *s, int *changed, cu_error *err);
/* Watch a scene file / a bake folder (manifest.json + PNGs of `cumulus bake`, or the runtime's
 * cache) for changes; cu_clouds_update applies them. Returns 0 or CU_EXIT_IO. */
cu_status cu_clouds_watch_scene(cu_clouds *m, const char *path, cu_error *err);
cu_status cu_clouds_watch_bake_dir(cu_clouds *m, const char *dir, cu_error *err);
/* Once per frame on the main thread, before cu_world_progress: polls the watchers. A scene that
 * changed is loaded and reloaded (cu_clouds_reload_scene); a malformed one keeps the last good
 * scene and logs "RELOAD: file:line:col: ..." (retried when it changes again); a file still being
 * written is retried. A changed bake folder re-reads the PNGs whose size/mtime changed into the
 * views of matching clouds (re-uploaded). Returns how many changes were applied. */
int cu_clouds_update(cu_clouds *m);

typedef struct cu_clouds_stats {
    uint64_t edits;          /* generations bumped */
    uint64_t cancelled;      /* jobs cancelled by edits (cu_jobs_cancel_key) */
    uint64_t stale_dropped;  /* results of an older generation dropped (never shown) */
    uint64_t previews, fulls;/* preview / full-resolution views swapped in */
    uint64_t reloads, reload_failed, files_swapped;
    uint64_t textures_made;  /* layer textures made by gpu.layer_make (counted) */
    double layer_make_s;     /* main-thread wall seconds inside gpu.layer_make / layer_make_prepared
                                (encoding included where no worker prepared the layer) */
    uint64_t clouds_added, clouds_removed; /* by cu_clouds_reload_scene */
    uint64_t evictions, reuploads;         /* GPU cache: layers evicted by the budget / uploaded again */
    /* time of day (docs/time_of_day.md) */
    uint64_t voxelisations;  /* prepare jobs delivered (voxelise + light) */
    uint64_t relights;       /* relight jobs delivered (a new light field from the kept grid) */
    double relight_s;        /* the worker's wall seconds in those relight jobs, summed */
    uint64_t relit_views;    /* relit views swapped in (each cross-fades) */
    uint64_t superseded;     /* queued relight view jobs cancelled: a newer light field came */
    uint64_t shadow_builds;  /* ground shadow maps swapped in */
    uint64_t shadow_frames_max; /* most progress calls one of them took (start to swap) */
    /* cu_clouds_load_manifest (docs/sky_scale.md §3): views stored from bake folders, the calling
     * thread's CPU seconds and the wall seconds inside it */
    uint64_t views_loaded;
    double load_main_cpu_s, load_wall_s;
} cu_clouds_stats;
/* The relights' aim now (docs/time_of_day.md §4): *lead_s = how far ahead of the true sun in
 * seconds (0: the true sun), *rate_deg = the sun's estimated angular velocity (°/s), dir = the
 * aim (unit); false without a module. */
bool cu_clouds_query_aim(const cu_clouds *m, double *lead_s, double *rate_deg, double dir[3]);
cu_clouds_stats cu_clouds_query_stats(const cu_clouds *m);
/* What the module holds now (a terrain-only scene holds nothing): live layer textures
 * (ring and under views), the ground shadow map texture (0 or 1), CPU images kept, and the layer
 * textures made so far (stats.textures_made). */
typedef struct cu_clouds_textures {
    int layers, shadow_maps, images;
    uint64_t layers_made;
} cu_clouds_textures;
cu_clouds_textures cu_clouds_query_textures(const cu_clouds *m);
/* The GPU cache of the layer textures (zero without GPU callbacks): resident and pinned bytes of
 * the last cu_clouds_quads, the budget, textures resident, evictions, re-uploads, uploads that
 * went over the budget because a frame needed them. */
typedef struct cu_clouds_gpu_stats {
    uint64_t bytes, pinned_bytes, budget_bytes, max_bytes; /* max_bytes: most resident after any quads call */
    int resident, pinned;
    uint64_t uploads, evictions, reuploads, over_budget;
    uint64_t trims, grows;  /* layers remade with fewer / more mip levels (docs/sky_scale.md §2) */
    uint64_t full_bytes;    /* what the resident layers would hold with every level */
} cu_clouds_gpu_stats;
cu_clouds_gpu_stats cu_clouds_query_gpu(const cu_clouds *m);
/* Generation and timing of scene cloud i's set (tests, bench, editor): t_edit = cu_wall_seconds() of its
 * last edit (0 = never; a cloud added by a reload counts as edited then), t_preview / t_full =
 * when it first reached preview / full (every view) since then, t_onscreen_full = the first
 * cu_clouds_quads since then in which every layer its quads draw (front/near/far with weight > 0,
 * the under view when its weight > 0, and the map of its ground shadow when one is drawn) was at
 * full resolution (0 = not yet). */
typedef struct cu_clouds_set_info {
    uint32_t generation;
    int state, ready, previews;  /* previews: ring slots showing the low-resolution preview */
    double t_edit, t_preview, t_full, t_onscreen_full;
} cu_clouds_set_info;
cu_clouds_set_info cu_clouds_query_set(const cu_clouds *m, int scene_index);

/* ---- time of day (docs/time_of_day.md) ----------------------------------------------------------
 * The true sun direction (toward the sun; normalised here; a zero or non-finite one is ignored).
 * Cheap every frame: no allocation, no log, no generation. The views are relit in the background
 * (cu_clouds_desc.relight_angle, fade_time); a drawn cloud never becomes undrawn by it. The
 * sun's colour and intensity are not this call's business (they do not change the view sets). */
void cu_clouds_set_sun(cu_clouds *m, const double dir[3]);
/* The sun of the lighting an entity's quad draws (the newer one of a cross-fade): that of its
 * layer of the largest weight (a missing view: the nearest ring view standing in). false when it
 * draws nothing. */
bool cu_clouds_lit_sun(const cu_clouds *m, cu_entity e, double dir[3]);

/* ---- shadows (paper §6.4, docs/contract.md §5.6) ---------------------------------------------- */

/* The fraction of sunlight reaching ground point p: the product over every caster of its
 * factor (physical: the transmittance map sampled bilinearly where the line from p toward the sun
 * crosses the map plane, 1 outside it or when the cloud is below p; paper: 1 − luminance of the
 * under view sampled at p's (x, z) straight below, clamped to [0, 1]). 1 with shadows "off". */
double cu_clouds_shadow_at(const cu_clouds *m, cu_v3 p);

/* The ground shadow map the renderer samples: fraction lit per texel over the world rectangle
 * origin..origin+extent in (x, z), row 0 at min z; texel (i, j) is evaluated at its centre on the
 * terrain surface. id = 0 when there is none (shadows off, no terrain, no caster ready). */
typedef struct cu_clouds_shadow_map {
    uint32_t texture;
    int width, height;
    double origin[2], extent[2];
    const float *lit;     /* width*height, owned by the module */
    uint64_t version;     /* bumped on every recompute */
} cu_clouds_shadow_map;
cu_clouds_shadow_map cu_clouds_query_shadow(const cu_clouds *m);

/* Finish the ground map now: the rebuild in progress, then one for the casters as they are (what
 * cu_clouds_bake_all does before it returns, so a synchronous render draws the final map). */
void cu_clouds_shadow_finish(cu_clouds *m);
/* Whether a rebuild of the ground map is in progress (the map shown is the previous one). */
bool cu_clouds_shadow_building(const cu_clouds *m);

/* Terrain height at (x, z) used by the shadow map (0 outside the terrain or without one). */
double cu_clouds_ground_height(const cu_clouds *m, double x, double z);

#endif
