/* cloud_source.h — the cloud module as the renderer's cloud source (frame/gfx_scene.h
 * cu_cloud_source; docs/runtime_systems.md, paper §6.2–6.4). GL builds only (cloud_source.c uses engine/gfx).
 *
 * cu_clouds_source(&desc) is the source a frame draws the scene's baked clouds with
 * (cu_gfx_scene_make's `clouds`: `cumulus render --mode billboard`, `view`, `play`, `bench frame`;
 * app/clouds.c fills the desc from the command line and the environment). Settings
 * (cu_clouds_source_desc): bake_dir = a folder written by `cumulus bake` whose matching clouds are
 * loaded instead of baked; cache_dir = a folder the runtime keeps as such a bake itself
 * (synchronous mode); async = bake in the background while frames are drawn (default: make
 * waits until every view is baked — the synchronous mode of headless renders and tests);
 * gpu_budget_bytes = the GPU memory budget of the cloud layers (0 = no limit).
 *
 * The bake plan: by default the source makes the plan of its scene (systems/plan
 * cu_plan_make; the allowed camera is the scene's camera.bounds, else the terrain square or the
 * clouds' square, the frame 1280×720 with the scene's fov — the inputs `cumulus bake` uses, so a
 * folder of `cumulus bake SCENE` loads in full) and the module follows it (cu_clouds_desc.plan):
 * clouds that cannot be seen get no entity, products no allowed frame uses are not baked, views
 * are baked at the plan's (supersampled) resolution. cu_clouds_source_desc.no_plan (`--no-plan`
 * of render, view, play) bakes everything instead; plan_inputs gives the plan a script's camera
 * path (`cumulus play`).
 * The plan is for a 1280×720 frame (or the script's): a larger frame may show a reduced view a
 * little softer than the full one would be.
 * Reloads: an edited scene (cu_clouds_source_reload or the scene watcher) is planned again; when
 * the new plan keeps for every continuing cloud what the old one kept (and an added cloud in
 * full), the module reloads in place; otherwise the module is made again from the edited scene
 * (every cloud baked or loaded again; cu_clouds_source_module then returns the new module).
 */
#ifndef CU_CLOUD_SOURCE_H
#define CU_CLOUD_SOURCE_H

#include <stdbool.h>

#include "frame/gfx_scene.h"
#include "billboard/cloud_runtime.h"
#include "core/log.h"
#include "plan/plan.h"
#include "scene/scene.h"

/* Fills *in (zeroed by the caller) with the plan inputs for `scene` (the scene the source is made
 * of: cloud indices of in->script_edited are its). The arrays *in points to must stay valid until
 * the next call (the source reads them only inside cu_plan_make). Returns 0 or a cu_status. */
typedef cu_status (*cu_clouds_plan_inputs_fn)(void *user, const cu_scene *scene, cu_plan_inputs *in, cu_error *err);

typedef struct cu_clouds_source_desc {
    bool async;             /* bake in the background (frames show what has arrived) */
    const char *bake_dir;   /* a `cumulus bake` folder to load from (read only); NULL: none */
    const char *cache_dir;  /* a folder kept as such a bake (read, re-baked when stale; sync mode); NULL: none */
    int views, resolution, voxels, orders; /* bake overrides, 0 = the scene's */
    int shadows;            /* cu_clouds_desc.shadows */
    int threads;            /* workers when the source starts engine/jobs itself; 0 = cores − 1 */
    bool keep_images;
    const char *watch_scene; /* hot-reload this scene file (and the bake folder); NULL: none */
    uint64_t gpu_budget_bytes; /* cu_clouds_desc.gpu_budget_bytes (0 = no limit) */
    bool no_plan;           /* bake every product of every cloud (no cu_clouds_desc.plan) */
    cu_clouds_plan_inputs_fn plan_inputs; /* the plan inputs (NULL: the defaults) */
    void *plan_inputs_user;
    bool generic_loop;      /* cu_clouds_desc.generic_loop (its bakes and those of cache_dir) */
    cu_path_policy paths;   /* cu_clouds_desc.paths, for the manifests of bake_dir and cache_dir
                             * (copied; zero: any name) */
    /* mip trimming (docs/sky_scale.md §2): the height in pixels of the tallest frame drawn (0 =
     * that of the tallest render target alive, cu_gfx_target_height_max: a window's frames too);
     * keep_all_mips: no trimming (cu_clouds_desc.keep_all_mips) */
    int frame_height;
    bool keep_all_mips;
    bool encode_on_main;    /* cu_clouds_gl_layers.encode_on_main and cu_clouds_desc.load_on_main (benchmarks) */
} cu_clouds_source_desc;

/* The make of the source (d NULL: every setting 0). The state is released by the source's destroy. */
cu_status cu_clouds_source_make(const cu_scene *scene, const cu_clouds_source_desc *d, void **user, cu_error *err);
/* The module and world behind a source state (tests, inspect). */
cu_clouds *cu_clouds_source_module(void *user);
cu_world *cu_clouds_source_world(void *user);
/* The editor's per-cloud rebake: give the running source an edited scene without
 * rebuilding it: cu_clouds_reload_scene on its module (clouds matched by name; added ones spawn
 * and bake, removed ones go, only clouds whose bake hash changed bake again, the rest keep their
 * textures; layers are per unit I0, so a change of the sun's irradiance alone bakes nothing: the
 * frame's cu_gfx_scene_set_sun applies it). Returns
 * cu_clouds_reload_scene's status; *changed as there. */
cu_status cu_clouds_source_reload(void *user, const cu_scene *scene, int *changed, cu_error *err);
/* the plan the source follows (NULL: none, no_plan). Valid until the next reload/frame. */
const cu_plan *cu_clouds_source_plan(void *user);
/* How the source makes its layers: format, cache of encoded layers and its counts (cloud_gpu_gl.h). */
struct cu_clouds_gl_layers;
const struct cu_clouds_gl_layers *cu_clouds_source_layers(void *user);

/* The source with settings d (its ctx; borrowed: d must outlive every state made from it; NULL:
 * every setting 0), for cu_gfx_scene_make. */
cu_cloud_source cu_clouds_source(const cu_clouds_source_desc *d);
/* The same with no settings (ctx NULL): its frame, destroy, ... hooks for states made by
 * cu_clouds_source_make. */
extern const cu_cloud_source cu_clouds_gfx_source;

#endif
