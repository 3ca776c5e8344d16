/* clouds.h — the cloud source and the gfx settings every GL command draws with (GL builds only).
 *
 * The source is systems/billboard_gl's (cu_clouds_source), made for each scene with the settings
 * the command set here (flags) and, for what a flag leaves unset, the environment, read when a
 * scene's clouds are made: CUMULUS_BAKE_DIR = a folder written by `cumulus bake` whose matching
 * clouds are loaded instead of baked; CUMULUS_CLOUD_CACHE = a folder the runtime keeps as such a
 * bake itself (synchronous mode); CUMULUS_CLOUDS_ASYNC=1 = bake in the background while frames
 * are drawn (default: the synchronous mode of headless renders and tests); CUMULUS_GPU_BUDGET_MB =
 * the GPU memory budget of the cloud layers in MiB (unset or 0 = no limit).
 */
#ifndef CU_APP_CLOUDS_H
#define CU_APP_CLOUDS_H

#include <stdbool.h>

#include "billboard_gl/cloud_source.h"
#include "frame/gfx_scene.h"

/* The source to pass to cu_gfx_scene_make (and the playthrough host). */
const cu_cloud_source *cu_app_clouds(void);
/* Settings of the sources made from now on. */
void cu_app_clouds_set_async(bool async);  /* overrides $CUMULUS_CLOUDS_ASYNC */
void cu_app_clouds_set_plan(bool follow);  /* false: `--no-plan`, bake every product */
/* The GPU budget of the cloud layers in MiB (`--gpu-budget` of render, view and play); it
 * overrides $CUMULUS_GPU_BUDGET_MB; 0 = no limit, < 0 = back to the environment. */
void cu_app_clouds_set_gpu_budget(double mib);
/* The plan inputs (`cumulus play`: the script's camera path). NULL: the defaults. */
void cu_app_clouds_set_plan_inputs(cu_clouds_plan_inputs_fn fn, void *user);
/* Watch this scene file (and the bake folder) and hot-reload the clouds that changed at the next
 * frame (`cumulus view SCENE`). NULL: none. */
void cu_app_clouds_set_watch(const char *scene_path);

/* The gfx settings of every GL session of the commands: CUMULUS_GFX_DIRECT=0 = the HDR + present
 * path everywhere (cu_gfx_desc.hdr_always, for comparisons); the shaders from cu_app.assets_dir
 * ($CUMULUS_ASSETS, cli.h). */
const cu_gfx_desc *cu_app_gfx_desc(void);

#endif
