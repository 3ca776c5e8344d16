/* cloud_source.c — the renderer's cloud source (frame/gfx_scene.h cu_cloud_source) built on the
 * cloud module: real baked clouds for `cumulus render --mode billboard`, `cumulus view` and
 * `cumulus bench frame` (paper §6.2–6.4, docs/contract.md §5). GL-dependent: engine/gfx textures.
 *
 * make: copies the scene, sets up engine/jobs when nobody has, makes a world with
 * cu_clouds_import, spawns one entity per cloud, fills the view cache from a bake folder
 * (desc.bake_dir, manifest.json of `cumulus bake`) and bakes whatever is still missing —
 * synchronously by default (headless frames and tests see every view), or in the background
 * (desc.async), drawing each cloud as soon as a first view has arrived (front views of the
 * current camera first).
 * desc.cache_dir = a folder the runtime keeps itself in synchronous mode: loaded when its
 * manifest matches, else the scene is baked into it with cu_bake_scene (whose per-cloud cache
 * under DIR/entries keeps unchanged clouds), so repeated headless renders skip the bake. Its
 * images are 8-bit PNGs: within about 1/255 of a fresh in-memory bake.
 * frame: observer = the view's eye and look, one cu_world_progress (dispatch, blend, billboard,
 * shadows), completed bakes delivered within 2 ms, the quads back to front.
 * shadow: the ground map of the "cloud_shadow" system as the frame's shadow hook.
 *
 * GPU budget: cu_clouds_source_desc.gpu_budget_bytes (the cloud module's GPU cache of layer
 * textures; 0 = no limit).
 * cu_clouds_source_reload hands an edited scene to a running source (the editor's per-cloud
 * rebake: only the clouds that changed or were added bake).
 *
 * Plan: the source makes the plan of its scene (cu_plan_make of the scene with the
 * bake overrides and the shadow override applied, so it plans what the module bakes; the inputs
 * are the defaults or the plan-inputs hook's: `cumulus play` gives the script's camera path) and
 * the module follows it (cu_clouds_desc.plan, owned here: it outlives the module). A runtime
 * cache (desc.cache_dir) is baked with cu_bake_scene_planned and the same inputs, so its
 * hashes are the ones the module looks for. After a reload (cu_clouds_source_reload or the
 * module's scene watcher) the scene is planned again: plan_continues() checks that the running
 * module already follows the new plan (same products, resolutions, sharing for every continuing
 * cloud, an added cloud kept in full, the same shadow system); then the new plan replaces the old
 * one in place (plan indices renumbered to the new scene's), else the module is made again.
 *
 * Irradiance: baked images are per unit I0 (cloud_bake/bake.h) and cloud.frag multiplies each layer
 * by the frame's u_irradiance (frame/gfx_scene.h cu_gfx_scene_set_sun), so layers are uploaded as baked.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "frame/gfx_scene.h"
#include "billboard_gl/cloud_source.h"
#include "assets/disk_cache.h"
#include "billboard_gl/cloud_gpu_gl.h"
#include "billboard/billboard_internal.h"
#include "plan/bake_plan.h"
#include "core/util.h"

typedef struct source_state {
    cu_scene scene;
    cu_world *w;
    cu_clouds *m;
    bool own_jobs;
    cu_clouds_gl_layers layers; /* the layers' GPU form: the scene's texture_format */
    double t_last;
    /* how the module is made (again, when a reload changes the plan) */
    cu_clouds_desc base;       /* overrides, shadows, budget, progressive (no scene, gpu, plan) */
    bool async;
    char bake_dir[4096], cache_dir[4096], watch[4096];
    char assets_dir[4096];     /* base.paths.assets_dir ("": the default tree) */
    /* the plan the module follows */
    bool follow;
    cu_clouds_plan_inputs_fn plan_fn;
    void *plan_user;
    cu_plan plan;
    bool has_plan;
    char (*plan_names)[CU_NAME_MAX]; /* the planned scene's cloud names (plan.cloud_count) */
    uint64_t reloads_seen;     /* module stats.reloads handled (the scene watcher's) */
    uint64_t remakes;     /* modules made again by module_remake (a new module may reuse the old address) */
    int frame_height;     /* mip trimming: the frames' height (cu_clouds_set_frame_height) */
    bool encode_on_main;  /* the layers' encoding on the main thread (benchmarks) */
} source_state;

static void module_teardown(source_state *s) {
    cu_clouds_destroy(s->m);
    s->m = NULL;
    if (s->w) cu_world_destroy(s->w);
    s->w = NULL;
}

static void plan_release(source_state *s) {
    if (s->has_plan) cu_plan_free(&s->plan);
    s->has_plan = false;
    free(s->plan_names);
    s->plan_names = NULL;
}

const cu_clouds_gl_layers *cu_clouds_source_layers(void *user) {
    const source_state *s = user;
    return s ? &s->layers : NULL;
}

static void source_destroy(void *user) {
    source_state *s = user;
    if (!s) return;
    module_teardown(s);
    plan_release(s); /* after the module: it reads the plan until it is gone */
    cu_disk_cache_close(s->layers.cache);
    if (s->own_jobs) cu_jobs_shutdown();
    cu_reflect_free(&cu_type_scene, &s->scene);
    free(s);
}

/* The scene as the module sees it: the shadow override applied (a shallow copy). */
static cu_scene shadowed(const source_state *s, const cu_scene *sc) {
    cu_scene r = *sc;
    if (s->base.shadows > 0) r.shadows = s->base.shadows - 1;
    return r;
}

static cu_status plan_inputs(const source_state *s, const cu_scene *sc, cu_plan_inputs *in, cu_error *err) {
    memset(in, 0, sizeof *in);
    return s->plan_fn ? s->plan_fn(s->plan_user, sc, in, err) : 0;
}

/* The plan of scene sc with the module's bake overrides and shadow mode (what it bakes). */
static cu_status make_plan(const source_state *s, const cu_scene *sc, cu_plan *p, cu_error *err) {
    memset(p, 0, sizeof *p);
    cu_scene sh = shadowed(s, sc), rs;
    cu_bake_desc bd = {.scene = &sh, .views = s->base.views, .resolution = s->base.resolution,
                       .voxels = s->base.voxels, .orders = s->base.orders};
    cu_status st = cu_bake_resolved_scene(&bd, &rs, err);
    if (st) return st;
    cu_plan_inputs in;
    if (!(st = plan_inputs(s, sc, &in, err))) st = cu_plan_make(&rs, &in, p, err);
    cu_bake_resolved_scene_release(&rs);
    return st;
}

/* Take plan p (made of scene sc) as the one followed. */
static bool plan_take(source_state *s, cu_plan *p, const cu_scene *sc) {
    char (*names)[CU_NAME_MAX] = calloc((size_t)(p->cloud_count > 0 ? p->cloud_count : 1), sizeof *names);
    if (!names) {
        cu_plan_free(p);
        return false;
    }
    for (int i = 0; i < p->cloud_count && i < sc->cloud_count; i++) snprintf(names[i], sizeof names[i], "%s", sc->clouds[i].name);
    plan_release(s);
    s->plan = *p;
    s->has_plan = true;
    s->plan_names = names;
    return true;
}

static void plan_log(const source_state *s) {
    if (!s->has_plan) return;
    const cu_plan *p = &s->plan;
    int drawn = 0;
    for (int i = 0; i < p->cloud_count; i++) drawn += p->clouds[i].products != 0 || p->clouds[i].source >= 0;
    CU_INFO("CLOUDS", "following the plan (%s camera): %d of %d cloud(s) drawn, %d baked set(s), %d ring views, "
            "%d under views, %d transmittance maps", p->camera_source, drawn, p->cloud_count, p->baked_sets,
            p->ring_views, p->under_views, p->transmittance_maps);
}

/* Make the world and the module of s->scene (following s->plan when there is one), fill it from
 * the bake folder / runtime cache, bake synchronously unless async, watch. */
static cu_status module_build(source_state *s, cu_error *err) {
    const cu_scene *scene = &s->scene;
    s->w = cu_world_make(&(cu_world_desc){.name = "clouds"});
    cu_clouds_desc cd = s->base;
    cd.scene = &s->scene;
    s->layers.format = s->scene.runtime.texture_format;
    s->layers.trim = !cd.keep_all_mips;
    s->layers.encode_on_main = s->encode_on_main;
    cd.load_on_main = s->encode_on_main; /* the former path: a bake folder decoded and encoded here */
    s->layers.split = s->scene.sun.ambient_layout == CU_AMBIENT_SPLIT;
    cd.gpu = cu_clouds_gpu_gl_layers(&s->layers);
    cd.plan = s->has_plan ? &s->plan : NULL;
    s->m = s->w ? cu_clouds_import(s->w, &cd) : NULL;
    if (!s->m) {
        cu_error_set(err, CU_EXIT_IO, "CLOUDS: cannot set up the cloud module");
        return CU_EXIT_IO;
    }
    s->reloads_seen = 0;
    plan_log(s);
    cu_clouds_spawn(s->m);
    cu_clouds_set_observer(s->m, cu_v3_from(scene->camera.eye), cu_v3_from(scene->camera.look));
    const char *dir = s->bake_dir;
    if (*dir) {
        int loaded = 0;
        cu_error e = {0};
        /* in the background mode the files load on the workers while frames are drawn */
        if ((s->async ? cu_clouds_load_manifest_async : cu_clouds_load_manifest)(s->m, dir, &loaded, &e))
            CU_WARN("CLOUDS", "bake folder not used: %s", e.msg);
        else
            CU_INFO("CLOUDS", "%s: %d of %d clouds %s the bake", dir, loaded, scene->cloud_count,
                    s->async ? "loading from" : "loaded from");
    }
    const char *cache = s->cache_dir;
    if (!s->async && *cache) {
        /* a bake folder kept by the runtime: used when it matches, re-baked (cloud_bake's own
         * per-cloud cache under it keeps the unchanged clouds) when it does not; with a plan it
         * is baked following the same plan, so its hashes are the ones the module looks for */
        int loaded = 0;
        cu_error e = {0};
        cu_clouds_load_manifest(s->m, cache, &loaded, &e);
        if (cu_clouds_incomplete(s->m) > 0) {
            char entries[4200];
            snprintf(entries, sizeof entries, "%s/entries", cache);
            cu_bake_report rep;
            cu_scene sh = shadowed(s, &s->scene);
            cu_bake_desc bd = {.scene = &sh, .out_dir = cache, .cache_dir = entries, .views = s->base.views,
                               .resolution = s->base.resolution, .voxels = s->base.voxels, .orders = s->base.orders,
                               .generic_loop = s->base.generic_loop};
            memset(&e, 0, sizeof e);
            cu_status bst;
            if (s->has_plan) {
                cu_plan_inputs in;
                bst = plan_inputs(s, &s->scene, &in, &e);
                if (!bst) bst = cu_bake_scene_planned(&bd, &in, NULL, &rep, &e);
            } else {
                bst = cu_bake_scene(&bd, &rep, &e);
            }
            if (bst || cu_clouds_load_manifest(s->m, cache, &loaded, &e))
                CU_WARN("CLOUDS", "cloud cache %s not used: %s", cache, e.msg);
            else
                CU_INFO("CLOUDS", "cloud cache %s: baked %d cloud(s), %d from its entries", cache,
                        rep.cache_misses, rep.cache_hits);
        } else {
            CU_INFO("CLOUDS", "cloud cache %s: %d cloud(s) loaded", cache, loaded);
        }
    }
    if (!s->async) {
        double t0 = cu_wall_seconds();
        if (!cu_clouds_bake_all(s->m, s->w, 0))
            CU_WARN("CLOUDS", "%d cloud(s) could not be baked completely", cu_clouds_incomplete(s->m));
        CU_INFO("CLOUDS", "views of %d cloud(s) ready in %.2f s", scene->cloud_count, cu_wall_seconds() - t0);
        cu_clouds_shadow_map sm = cu_clouds_query_shadow(s->m);
        if (sm.lit) {
            float lo = 1;
            for (int i = 0; i < sm.width * sm.height; i++) lo = sm.lit[i] < lo ? sm.lit[i] : lo;
            CU_INFO("CLOUDS", "shadow map %dx%d over %.0f x %.0f m, darkest texel lit %.3f", sm.width, sm.height,
                    sm.extent[0], sm.extent[1], lo);
        }
    }
    if (*s->watch) {
        cu_error e = {0};
        if (cu_clouds_watch_scene(s->m, s->watch, &e)) CU_WARN("RELOAD", "%s: not watched: %s", s->watch, e.msg);
        else CU_INFO("RELOAD", "watching %s", s->watch);
        if (*dir && cu_clouds_watch_bake_dir(s->m, dir, &e)) CU_WARN("RELOAD", "%s: not watched: %s", dir, e.msg);
    }
    return 0;
}

cu_status cu_clouds_source_make(const cu_scene *scene, const cu_clouds_source_desc *d, void **user, cu_error *err) {
    *user = NULL;
    source_state *s = calloc(1, sizeof *s);
    if (!s || !cu_reflect_copy(&cu_type_scene, &s->scene, scene)) {
        free(s);
        cu_error_set(err, CU_EXIT_IO, "CLOUDS: out of memory");
        return CU_EXIT_IO;
    }
    if (!cu_jobs_valid()) {
        if (cu_jobs_setup(&(cu_jobs_desc){.threads = d ? d->threads : 0})) {
            source_destroy(s);
            cu_error_set(err, CU_EXIT_IO, "CLOUDS: cannot start the bake workers");
            return CU_EXIT_IO;
        }
        s->own_jobs = true;
    }
    const cu_clouds_source_desc none = {0};
    if (!d) d = &none;
    cu_clouds_desc *cd = &s->base;
    cd->views = d->views;
    cd->resolution = d->resolution;
    cd->voxels = d->voxels;
    cd->orders = d->orders;
    cd->keep_images = d->keep_images;
    cd->shadows = d->shadows;
    cd->gpu_budget_bytes = d->gpu_budget_bytes;
    cd->generic_loop = d->generic_loop;
    cd->keep_all_mips = d->keep_all_mips;
    s->frame_height = d->frame_height;
    s->encode_on_main = d->encode_on_main;
    snprintf(s->assets_dir, sizeof s->assets_dir, "%s", d->paths.assets_dir ? d->paths.assets_dir : "");
    cd->paths = (cu_path_policy){.assets_dir = s->assets_dir, .contained = d->paths.contained};
    s->async = d->async;
    /* in the background mode the preview (64², front views) comes first */
    cd->progressive = s->async;
    snprintf(s->bake_dir, sizeof s->bake_dir, "%s", d->bake_dir ? d->bake_dir : "");
    snprintf(s->cache_dir, sizeof s->cache_dir, "%s", d->cache_dir ? d->cache_dir : "");
    snprintf(s->watch, sizeof s->watch, "%s", d->watch_scene ? d->watch_scene : "");
    if (*s->cache_dir) {
        /* the encoded compact layers, by content (docs/sky_scale.md §3); without it they are encoded */
        char layers[4200];
        snprintf(layers, sizeof layers, "%s/layers", s->cache_dir);
        cu_error e = {0};
        s->layers.cache = cu_disk_cache_open(&(cu_disk_cache_desc){.dir = layers, .format = CU_TEXENC_VERSION, .quiet = true}, &e);
        if (!s->layers.cache) CU_WARN("CLOUDS", "encoded layers not cached: %s", e.msg);
    }
    /* follow the plan of the scene unless told not to */
    s->follow = !d->no_plan;
    s->plan_fn = d->plan_inputs;
    s->plan_user = d->plan_inputs_user;
    cu_status st;
    if (s->follow) {
        cu_plan p;
        if ((st = make_plan(s, &s->scene, &p, err))) {
            source_destroy(s);
            return st;
        }
        if (!plan_take(s, &p, &s->scene)) {
            source_destroy(s);
            cu_error_set(err, CU_EXIT_IO, "CLOUDS: out of memory");
            return CU_EXIT_IO;
        }
    } else {
        CU_INFO("CLOUDS", "no plan: every product of every cloud is baked");
    }
    if ((st = module_build(s, err))) {
        source_destroy(s);
        return st;
    }
    s->t_last = cu_wall_seconds();
    *user = s;
    return 0;
}

static cu_status source_make(void *ctx, const cu_scene *scene, void **user, cu_error *err) {
    return cu_clouds_source_make(scene, ctx, user, err);
}

/* Whether the running module, after an in-place reload to scene sc, already follows plan np (made
 * of sc): each set's products, resolutions and sharing as np says, and the same shadow system. A
 * set the reload added has no plan entry (the module bakes it in full), so np must keep it in
 * full. */
static bool plan_continues(const source_state *s, const cu_plan *np, const cu_scene *sc) {
    const cu_clouds *m = s->m;
    const cu_plan *op = &s->plan;
    if (!s->has_plan || m->set_count != np->cloud_count || sc->cloud_count != np->cloud_count) return false;
    bool os = false, ns = false;
    for (int i = 0; i < op->cloud_count; i++) os |= op->clouds[i].casts_shadow;
    for (int i = 0; i < np->cloud_count; i++) ns |= np->clouds[i].casts_shadow;
    if (os != ns) return false;
    for (int i = 0; i < m->set_count; i++) {
        const cu_view_set *vs = &m->sets[i];
        const cu_plan_cloud *n = &np->clouds[i];
        int nsrc = n->source >= 0 && n->source != i ? n->source : -1;
        int pi = vs->plan_index;
        if (pi < 0 || pi >= op->cloud_count) { /* added: baked in full by the module */
            if (n->products != CU_PLAN_ALL || nsrc >= 0) return false;
            if (n->resolution > 0 && n->resolution < vs->s.resolution) return false;
            if (n->trans_resolution > 0 && n->trans_resolution != vs->s.resolution) return false;
            continue;
        }
        const cu_plan_cloud *o = &op->clouds[pi];
        int osrc = o->source >= 0 && o->source != pi ? o->source : -1;
        if (o->products != n->products || o->resolution != n->resolution || o->trans_resolution != n->trans_resolution)
            return false;
        if ((osrc < 0) != (nsrc < 0)) return false;
        if (osrc >= 0 && (o->ring_phi0 != n->ring_phi0 || strcmp(s->plan_names[osrc], sc->clouds[nsrc].name) != 0))
            return false;
    }
    return true;
}

/* Make the module again from scene sc following plan np (taken; NULL: no plan). On failure the
 * source holds no module (frames draw no clouds) and the error is logged. */
static cu_status module_remake(source_state *s, const cu_scene *sc, cu_plan *np, cu_error *err) {
    cu_scene copy;
    memset(&copy, 0, sizeof copy);
    if (!cu_reflect_copy(&cu_type_scene, &copy, sc)) {
        if (np) cu_plan_free(np);
        cu_error_set(err, CU_EXIT_IO, "CLOUDS: out of memory");
        return CU_EXIT_IO;
    }
    s->remakes++;
    module_teardown(s); /* sc may be the module's own scene: copied above */
    plan_release(s);
    cu_reflect_free(&cu_type_scene, &s->scene);
    s->scene = copy;
    if (np && !plan_take(s, np, &s->scene)) {
        cu_error_set(err, CU_EXIT_IO, "CLOUDS: out of memory");
        return CU_EXIT_IO;
    }
    CU_INFO("CLOUDS", "the plan changed with the scene: the cloud module is made again");
    cu_status st = module_build(s, err);
    if (st) {
        CU_ERROR("CLOUDS", "%s", err->msg);
        module_teardown(s);
    }
    return st;
}

/* After the module took scene sc in place (reload or watcher): plan it again and either keep the
 * module (the new plan replaces the old, its indices are the new scene's) or make it again. */
static cu_status replan(source_state *s, const cu_scene *sc, cu_error *err) {
    if (!s->follow) return 0;
    cu_plan np;
    cu_status st = make_plan(s, sc, &np, err);
    if (st) { /* the edited scene cannot be planned: bake everything rather than follow a stale plan */
        CU_WARN("CLOUDS", "the edited scene has no plan (%s): every product is baked", err->msg);
        return module_remake(s, sc, NULL, err);
    }
    if (plan_continues(s, &np, sc)) {
        if (!plan_take(s, &np, sc)) return module_remake(s, sc, NULL, err);
        for (int i = 0; i < s->m->set_count; i++) s->m->sets[i].plan_index = i;
        return 0;
    }
    return module_remake(s, sc, &np, err);
}

static int source_frame(void *user, const cu_view_desc *v, const cu_cloud_quad **quads) {
    source_state *s = user;
    *quads = NULL;
    if (!s || !s->m) return 0;
    double now = cu_wall_seconds(), dt = now - s->t_last;
    s->t_last = now;
    cu_clouds_update(s->m); /* hot reload, at the frame boundary */
    uint64_t reloads = cu_clouds_query_stats(s->m).reloads;
    if (reloads != s->reloads_seen) { /* the watcher gave the module an edited scene: plan it again */
        s->reloads_seen = reloads;
        s->layers.split = s->m->scene->sun.ambient_layout == CU_AMBIENT_SPLIT;
        cu_error e = {0};
        replan(s, s->m->scene, &e);
        if (!s->m) return 0;
    }
    /* cull to the view's cone; the target's aspect is not in the view desc: 2.4 covers 21:9 */
    cu_clouds_set_view(s->m, cu_v3_from(v->eye), cu_v3_from(v->look), v->fov > 0 ? v->fov : 60, 2.4);
    int th = cu_gfx_target_height_max(); /* no frame is taller than the tallest target */
    cu_clouds_set_frame_height(s->m, s->frame_height > 0 ? s->frame_height : th);
    cu_world_progress(s->w, dt);
    cu_jobs_dowork(0, 0.002);
    return cu_clouds_quads(s->m, quads);
}

static bool source_shadow(void *user, cu_texture *tex, double origin[2], double extent[2]) {
    source_state *s = user;
    if (!s || !s->m) return false;
    cu_clouds_shadow_map sm = cu_clouds_query_shadow(s->m);
    if (!sm.texture) return false;
    tex->id = sm.texture;
    memcpy(origin, sm.origin, 2 * sizeof(double));
    memcpy(extent, sm.extent, 2 * sizeof(double));
    return true;
}

static int source_pending(void *user) {
    source_state *s = user;
    return s && s->m ? cu_clouds_incomplete(s->m) : 0;
}

static void source_set_sun(void *user, const double dir[3]) {
    source_state *s = user;
    if (!s) return;
    double n = sqrt(dir[0] * dir[0] + dir[1] * dir[1] + dir[2] * dir[2]);
    if (!(n > 0) || !isfinite(n)) return;
    for (int k = 0; k < 3; k++) s->scene.sun.direction[k] = dir[k]; /* a module made again starts there */
    if (s->m) cu_clouds_set_sun(s->m, dir);
}

static bool source_lighting(void *user, int *undrawn, double *lag_deg) {
    source_state *s = user;
    *undrawn = 0;
    *lag_deg = 0;
    if (!s || !s->m) return false;
    cu_clouds_components c = cu_clouds_query_components(s->m);
    cu_iter it = cu_query_iter(s->w, &(cu_query_desc){.with = {c.views, c.blend}});
    while (cu_iter_next(&it)) {
        const cu_cloud_views_c *v = cu_iter_column(&it, 0);
        const cu_blend_c *b = cu_iter_column(&it, 1);
        for (int i = 0; i < it.count; i++) {
            double lit[3];
            if ((v[i].state != CU_VIEWS_PREVIEW && v[i].state != CU_VIEWS_FULL) || !cu_clouds_lit_sun(s->m, it.entities[i], lit)) {
                (*undrawn)++;
                continue;
            }
            if (!b[i].visible) continue;
            cu_v3 a = cu_v3_norm(cu_v3_from(lit)), t = cu_v3_norm(s->m->sun);
            double deg = acos(fmax(-1.0, fmin(1.0, cu_v3_dot(a, t)))) / CU_DEG;
            if (deg > *lag_deg) *lag_deg = deg;
        }
    }
    return true;
}

cu_clouds *cu_clouds_source_module(void *user) { return user ? ((source_state *)user)->m : NULL; }
cu_world *cu_clouds_source_world(void *user) { return user ? ((source_state *)user)->w : NULL; }
const cu_plan *cu_clouds_source_plan(void *user) {
    source_state *s = user;
    return s && s->has_plan ? &s->plan : NULL;
}

cu_status cu_clouds_source_reload(void *user, const cu_scene *scene, int *changed, cu_error *err) {
    source_state *s = user;
    if (changed) *changed = 0;
    if (!s || !scene || !s->m) {
        cu_error_set(err, CU_EXIT_INPUT, "CLOUDS: reload: no source or scene");
        return CU_EXIT_INPUT;
    }
    cu_status st = cu_clouds_reload_scene(s->m, scene, changed, err);
    if (st) return st; /* the running scene stays, with its sun */
    s->layers.split = scene->sun.ambient_layout == CU_AMBIENT_SPLIT; /* a layout change bakes again (its hash) */
    /* the edited scene's plan; a module made again bakes (or loads) every cloud */
    uint64_t before = s->remakes; /* not the module pointer: the allocator may hand the new one the same address */
    st = replan(s, scene, err);
    if (!st && s->remakes != before && changed) *changed = scene->cloud_count;
    return st;
}

const cu_cloud_source cu_clouds_gfx_source = {
    .make = source_make,
    .frame = source_frame,
    .destroy = source_destroy,
    .pending = source_pending,
    .shadow = source_shadow,
    .set_sun = source_set_sun,
    .lighting = source_lighting,
};

cu_cloud_source cu_clouds_source(const cu_clouds_source_desc *d) {
    cu_cloud_source src = cu_clouds_gfx_source;
    src.ctx = (void *)d;
    return src;
}
