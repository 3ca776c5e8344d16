/* cloud_source.c — the renderer's cloud source (app/gfx_scene.h cu_cloud_source) built on the
 * cloud module: real baked clouds for `cumulus render --mode billboard`, `cumulus view` and
 * `cumulus bench frame` (issue 6; paper §6.2–6.4, SPEC §5). GL-dependent: engine/gfx textures.
 *
 * make: copies the scene, sets up engine/jobs when nobody has, makes a world with
 * cu_clouds_import, spawns one entity per cloud, fills the view cache from a bake folder
 * ($CUMULUS_BAKE_DIR, manifest.json of `cumulus bake`) and bakes whatever is still missing —
 * synchronously by default (headless frames and tests see every view), or in the background
 * with $CUMULUS_CLOUDS_ASYNC=1 (cu_clouds_source_set_async), drawing each cloud as soon as a
 * first view has arrived (front views of the current camera first).
 * $CUMULUS_CLOUD_CACHE = a folder the runtime keeps itself in synchronous mode: loaded when its
 * manifest matches, else the scene is baked into it with cu_bake_scene (whose per-cloud cache
 * under DIR/entries keeps unchanged clouds), so repeated headless renders skip the bake. Its
 * images are 8-bit PNGs: within about 1/255 of a fresh in-memory bake.
 * frame: observer = the view's eye and look, one cu_world_progress (dispatch, blend, billboard,
 * shadows), completed bakes delivered within 2 ms, the quads back to front.
 * shadow: the ground map of the "cloud_shadow" system as the frame's shadow hook.
 *
 * GPU budget: cu_clouds_source_desc.gpu_budget_bytes, or for the registered source
 * $CUMULUS_GPU_BUDGET_MB (the cloud module's GPU cache of layer textures; unset = no limit).
 * cu_clouds_source_reload hands an edited scene to a running source (the editor's per-cloud
 * rebake: only the clouds that changed or were added bake).
 *
 * Irradiance: baked images already hold I0·L (cloud_bake/raycast.h), and cloud.frag multiplies
 * each layer by u_irradiance again; the layers are divided by I0 here so it is applied once.
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "app/gfx_scene.h"
#include "billboard/cloud_source.h"
#include "billboard/cloud_gpu_gl.h"
#include "billboard/billboard_internal.h"
#include "core/util.h"

static bool g_async;
static bool g_async_set;

void cu_clouds_source_set_async(bool async) {
    g_async = async;
    g_async_set = true;
}

static char g_watch[4096];

void cu_clouds_source_set_watch(const char *scene_path) {
    snprintf(g_watch, sizeof g_watch, "%s", scene_path ? scene_path : "");
}

static bool source_async(void) {
    if (g_async_set) return g_async;
    const char *e = getenv("CUMULUS_CLOUDS_ASYNC");
    return e && *e && strcmp(e, "0") != 0;
}

typedef struct source_state {
    cu_scene scene;
    cu_world *w;
    cu_clouds *m;
    bool own_jobs;
    double irradiance[3];
    double t_last;
} source_state;

static void source_destroy(void *user) {
    source_state *s = user;
    if (!s) return;
    cu_clouds_destroy(s->m);
    if (s->w) cu_world_destroy(s->w);
    if (s->own_jobs) cu_jobs_shutdown();
    cu_reflect_free(&cu_type_scene, &s->scene);
    free(s);
}

cu_status cu_clouds_source_make(const cu_scene *scene, const cu_clouds_source_desc *d, void **user, cu_error *err) {
    *user = NULL;
    source_state *s = calloc(1, sizeof *s);
    if (!s || !cu_reflect_copy(&cu_type_scene, &s->scene, scene)) {
        free(s);
        cu_error_set(err, CU_EXIT_IO, "CLOUDS: out of memory");
        return CU_EXIT_IO;
    }
    for (int c = 0; c < 3; c++) s->irradiance[c] = scene->sun.irradiance[c];
    if (!cu_jobs_valid()) {
        if (cu_jobs_setup(&(cu_jobs_desc){.threads = d ? d->threads : 0})) {
            source_destroy(s);
            cu_error_set(err, CU_EXIT_IO, "CLOUDS: cannot start the bake workers");
            return CU_EXIT_IO;
        }
        s->own_jobs = true;
    }
    s->w = cu_world_make(&(cu_world_desc){.name = "clouds"});
    cu_clouds_desc cd = {.scene = &s->scene,
                         .gpu = cu_clouds_gpu_gl(s->irradiance)};
    if (d) {
        cd.views = d->views;
        cd.resolution = d->resolution;
        cd.voxels = d->voxels;
        cd.orders = d->orders;
        cd.keep_images = d->keep_images;
        cd.shadows = d->shadows;
        cd.gpu_budget_bytes = d->gpu_budget_bytes;
    } else {
        /* the registered source: render / view / play / bench frame take the budget from here */
        const char *b = getenv("CUMULUS_GPU_BUDGET_MB");
        char *end = NULL;
        double mb = b && *b ? strtod(b, &end) : 0;
        if (b && *b && (!end || *end || !(mb >= 0) || mb > 1e7)) {
            cu_error_set(err, CU_EXIT_INPUT, "CUMULUS_GPU_BUDGET_MB=%s: not a number of MiB in [0, 1e7]", b);
            source_destroy(s);
            return CU_EXIT_INPUT;
        }
        if (mb > 0) cd.gpu_budget_bytes = (uint64_t)(mb * 1048576.0);
    }
    /* issue 7: in the background mode the preview (64², front views) comes first */
    cd.progressive = d ? d->async : source_async();
    s->m = s->w ? cu_clouds_import(s->w, &cd) : NULL;
    if (!s->m) {
        source_destroy(s);
        cu_error_set(err, CU_EXIT_IO, "CLOUDS: cannot set up the cloud module");
        return CU_EXIT_IO;
    }
    cu_clouds_spawn(s->m);
    cu_clouds_set_observer(s->m, cu_v3_from(scene->camera.eye), cu_v3_from(scene->camera.look));
    const char *dir = d && d->bake_dir ? d->bake_dir : getenv("CUMULUS_BAKE_DIR");
    if (dir && *dir) {
        int loaded = 0;
        cu_error e = {0};
        if (cu_clouds_load_manifest(s->m, dir, &loaded, &e))
            CU_WARN("CLOUDS", "bake folder not used: %s", e.msg);
        else
            CU_INFO("CLOUDS", "%s: %d of %d clouds loaded from the bake", dir, loaded, scene->cloud_count);
    }
    bool async = d ? d->async : source_async();
    const char *cache = d && d->cache_dir ? d->cache_dir : getenv("CUMULUS_CLOUD_CACHE");
    if (!async && cache && *cache) {
        /* a bake folder kept by the runtime: used when it matches, re-baked (cloud_bake's own
         * per-cloud cache under it keeps the unchanged clouds) when it does not */
        int loaded = 0;
        cu_error e = {0};
        cu_clouds_load_manifest(s->m, cache, &loaded, &e);
        if (cu_clouds_incomplete(s->m) > 0) {
            char entries[2048];
            snprintf(entries, sizeof entries, "%s/entries", cache);
            cu_bake_report rep;
            cu_bake_desc bd = {.scene = &s->scene, .out_dir = cache, .cache_dir = entries};
            if (d) {
                bd.views = d->views;
                bd.resolution = d->resolution;
                bd.voxels = d->voxels;
                bd.orders = d->orders;
            }
            memset(&e, 0, sizeof e);
            if (cu_bake_scene(&bd, &rep, &e) || cu_clouds_load_manifest(s->m, cache, &loaded, &e))
                CU_WARN("CLOUDS", "cloud cache %s not used: %s", cache, e.msg);
            else
                CU_INFO("CLOUDS", "cloud cache %s: baked %d cloud(s), %d from its entries", cache,
                        rep.cache_misses, rep.cache_hits);
        } else {
            CU_INFO("CLOUDS", "cloud cache %s: %d cloud(s) loaded", cache, loaded);
        }
    }
    if (!async) {
        double t0 = cu_now();
        if (!cu_clouds_bake_all(s->m, s->w, 0))
            CU_WARN("CLOUDS", "%d cloud(s) could not be baked completely", cu_clouds_incomplete(s->m));
        CU_INFO("CLOUDS", "views of %d cloud(s) ready in %.2f s", scene->cloud_count, cu_now() - t0);
        cu_clouds_shadow_map sm = cu_clouds_query_shadow(s->m);
        if (sm.lit) {
            float lo = 1;
            for (int i = 0; i < sm.width * sm.height; i++) lo = sm.lit[i] < lo ? sm.lit[i] : lo;
            CU_INFO("CLOUDS", "shadow map %dx%d over %.0f x %.0f m, darkest texel lit %.3f", sm.width, sm.height,
                    sm.extent[0], sm.extent[1], lo);
        }
    }
    const char *watch = d && d->watch_scene ? d->watch_scene : g_watch;
    if (watch && *watch) {
        cu_error e = {0};
        if (cu_clouds_watch_scene(s->m, watch, &e)) CU_WARN("RELOAD", "%s: not watched: %s", watch, e.msg);
        else CU_INFO("RELOAD", "watching %s", watch);
        if (dir && *dir && cu_clouds_watch_bake_dir(s->m, dir, &e)) CU_WARN("RELOAD", "%s: not watched: %s", dir, e.msg);
    }
    s->t_last = cu_now();
    *user = s;
    return 0;
}

static cu_status source_make(const cu_scene *scene, void **user, cu_error *err) {
    return cu_clouds_source_make(scene, NULL, user, err);
}

static int source_frame(void *user, const cu_view_desc *v, const cu_cloud_quad **quads) {
    source_state *s = user;
    *quads = NULL;
    if (!s) return 0;
    double now = cu_now(), dt = now - s->t_last;
    s->t_last = now;
    /* cull to the view's cone; the target's aspect is not in the view desc: 2.4 covers 21:9 */
    cu_clouds_set_view(s->m, cu_v3_from(v->eye), cu_v3_from(v->look), v->fov > 0 ? v->fov : 60, 2.4);
    cu_clouds_update(s->m); /* issue 7: hot reload, at the frame boundary */
    cu_world_progress(s->w, dt);
    cu_jobs_dowork(0, 0.002);
    return cu_clouds_quads(s->m, quads);
}

static bool source_shadow(void *user, cu_texture *tex, double origin[2], double extent[2]) {
    source_state *s = user;
    if (!s) return false;
    cu_clouds_shadow_map sm = cu_clouds_query_shadow(s->m);
    if (!sm.texture) return false;
    tex->id = sm.texture;
    memcpy(origin, sm.origin, 2 * sizeof(double));
    memcpy(extent, sm.extent, 2 * sizeof(double));
    return true;
}

static int source_pending(void *user) {
    source_state *s = user;
    return s ? cu_clouds_incomplete(s->m) : 0;
}

cu_clouds *cu_clouds_source_module(void *user) { return user ? ((source_state *)user)->m : NULL; }
cu_world *cu_clouds_source_world(void *user) { return user ? ((source_state *)user)->w : NULL; }

cu_status cu_clouds_source_reload(void *user, const cu_scene *scene, int *changed, cu_error *err) {
    source_state *s = user;
    if (changed) *changed = 0;
    if (!s || !scene) {
        cu_error_set(err, CU_EXIT_INPUT, "CLOUDS: reload: no source or scene");
        return CU_EXIT_INPUT;
    }
    double keep[3];
    memcpy(keep, s->irradiance, sizeof keep);
    for (int c = 0; c < 3; c++) s->irradiance[c] = scene->sun.irradiance[c];
    cu_status st = cu_clouds_reload_scene(s->m, scene, changed, err);
    if (st) memcpy(s->irradiance, keep, sizeof keep); /* the running scene stays, with its sun */
    return st;
}

const cu_cloud_source cu_clouds_gfx_source = {
    .make = source_make,
    .frame = source_frame,
    .destroy = source_destroy,
    .pending = source_pending,
    .shadow = source_shadow,
};

void cu_clouds_source_register(void) { cu_gfx_set_cloud_source(&cu_clouds_gfx_source); }
