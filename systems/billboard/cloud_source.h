/* cloud_source.h — the cloud module as the renderer's cloud source (app/gfx_scene.h
 * cu_cloud_source; issue 6, paper §6.2–6.4). GL builds only (cloud_source.c uses engine/gfx).
 *
 * cu_clouds_source_register() makes `cumulus render --mode billboard`, `cumulus view` and
 * `cumulus bench frame` draw the scene's baked clouds (app/cmd_clouds.c calls it at start-up).
 * Environment: CUMULUS_BAKE_DIR = a folder written by `cumulus bake` whose matching clouds are
 * loaded instead of baked; CUMULUS_CLOUD_CACHE = a folder the runtime keeps as such a bake itself
 * (synchronous mode); CUMULUS_CLOUDS_ASYNC=1 = bake in the background while frames are
 * drawn (default: make waits until every view is baked — the synchronous mode of headless
 * renders and tests); CUMULUS_GPU_BUDGET_MB = the GPU memory budget of the cloud layers in MiB
 * (cu_clouds_desc.gpu_budget_bytes; unset or 0 = no limit).
 */
#ifndef CU_CLOUD_SOURCE_H
#define CU_CLOUD_SOURCE_H

#include <stdbool.h>

#include "app/gfx_scene.h"
#include "billboard/cloud_runtime.h"
#include "core/log.h"
#include "scene/scene.h"

typedef struct cu_clouds_source_desc {
    bool async;             /* bake in the background (frames show what has arrived) */
    const char *bake_dir;   /* NULL: $CUMULUS_BAKE_DIR (read only) */
    const char *cache_dir;  /* NULL: $CUMULUS_CLOUD_CACHE (read, and re-baked when stale; sync mode) */
    int views, resolution, voxels, orders; /* bake overrides, 0 = the scene's */
    int shadows;            /* cu_clouds_desc.shadows */
    int threads;            /* workers when the source starts engine/jobs itself; 0 = cores − 1 */
    bool keep_images;
    const char *watch_scene; /* issue 7: hot-reload this scene file; NULL: cu_clouds_source_set_watch's */
    uint64_t gpu_budget_bytes; /* issue 7: cu_clouds_desc.gpu_budget_bytes (0 = no limit) */
} cu_clouds_source_desc;

/* The make of the source with explicit settings (tests); the registered make passes NULL
 * (defaults + environment). The state is released by the source's destroy. */
cu_status cu_clouds_source_make(const cu_scene *scene, const cu_clouds_source_desc *d, void **user, cu_error *err);
/* The module and world behind a source state (tests, inspect). */
cu_clouds *cu_clouds_source_module(void *user);
cu_world *cu_clouds_source_world(void *user);
/* issue 7 (the editor's per-cloud rebake): give the running source an edited scene without
 * rebuilding it: cu_clouds_reload_scene on its module (clouds matched by name; added ones spawn
 * and bake, removed ones go, only clouds whose bake hash changed bake again, the rest keep their
 * textures), and the layers uploaded from then on are divided by the new scene's sun irradiance
 * (a changed irradiance changes every bake hash, so every cloud is re-uploaded with it). Returns
 * cu_clouds_reload_scene's status; *changed as there. */
cu_status cu_clouds_source_reload(void *user, const cu_scene *scene, int *changed, cu_error *err);
void cu_clouds_source_set_async(bool async);
/* issue 7: sources made from now on watch this scene file (and the bake folder they load) and
 * hot-reload the clouds that changed at the next frame (`cumulus view SCENE`). NULL: none. */
void cu_clouds_source_set_watch(const char *scene_path);

/* The source itself (make = cu_clouds_source_make with defaults and the environment). */
extern const cu_cloud_source cu_clouds_gfx_source;
void cu_clouds_source_register(void);

#endif
