/* cloud_module.c — the cloud feature module (paper §6.1–6.3; see cloud_runtime.h): import and
 * destroy, the view sets of the cache, the observer, the spawn of cloud entities.
 *
 * Why one view set per scene cloud and not per entity: entities that show the same scene cloud
 * (the benchmark's 10^5 instances, an editor duplicate) share its images, so the cache is an
 * array indexed by scene cloud and CloudViews holds that index.
 *
 * The other files of the module (billboard_internal.h holds what they share):
 *   cloud_components.c   the components' reflection tables
 *   cloud_plan.c         what the bake plan asks of each set
 *   cloud_gpu_cache.c    the layer textures (GPU cache) and the slots' images
 *   cloud_bake_jobs.c    the bake jobs and the bake-dispatch system
 *   cloud_blend_weights.c the blend system
 *   cloud_quads.c        what the renderer draws
 *   cloud_reload.c       edits, staleness, hot reload of the scene and the bake folder
 *   cloud_manifest.c     views loaded from a bake folder
 *   shadow.c             the ground shadow system (paper §6.4)
 */
#include <math.h>
#include <stdlib.h>

#include "assets/watch.h"
#include "billboard/billboard_internal.h"
#include "plan/plan.h"
#include "cloud_model/cloud_model.h"
#include "core/util.h"

static uint64_t g_module_serial;

/* The bake settings of scene cloud i under this module's overrides. */
cu_bake_settings cu_clouds_settings_for(const cu_clouds *m, const cu_scene *sc, int i) {
    const cu_clouds_desc *d = &m->d;
    cu_bake_settings s = cu_scene_cloud_bake(sc, i);
    if (d->views > 0) s.views = d->views;
    if (d->resolution > 0) s.resolution = d->resolution;
    if (d->voxels > 0) s.voxels = d->voxels;
    if (d->orders > 0) s.orders = d->orders;
    if (!(s.ray_step > 0)) s.ray_step = 0.5;
    if (s.views < 1) s.views = 1;
    if (s.views > CU_MAX_VIEWS) s.views = CU_MAX_VIEWS;
    return s;
}

/* A fresh set for cloud i of scene sc (nothing baked). plan_index is the caller's. */
bool cu_clouds_set_init(cu_clouds *m, cu_view_set *vs, const cu_scene *sc, int i) {
    vs->scene_index = i;
    vs->uid = ++m->next_uid;
    vs->seen_frame = UINT64_MAX; /* no entity has shown it yet */
    vs->s = cu_clouds_settings_for(m, sc, i);
    vs->sun = sc->sun;
    vs->n = vs->s.views;
    vs->slots = calloc((size_t)vs->n + 2, sizeof *vs->slots);
    if (!vs->slots || !cu_reflect_copy(&cu_type_cloud, &vs->desc, &sc->clouds[i])) return false;
    vs->radius = fmax(cu_cloud_bounding_radius(&vs->desc), 1.0);
    vs->hash = cu_bake_hash(&vs->desc, &vs->s, &sc->sun);
    /* a set made by a reload is not in m->sets yet, and has no plan entry (plan_index -1) */
    int tres = vs->plan_index >= 0 ? cu_clouds_plan_trans_res(m, vs) : vs->s.resolution;
    cu_bake_shadow_map_place(&vs->desc, vs->radius, cu_v3_from(sc->sun.direction), tres, &vs->sm);
    vs->has_sm = true;
    return true;
}

cu_clouds *cu_clouds_import(cu_world *w, const cu_clouds_desc *d) {
    if (!w || !d || !d->scene) {
        CU_ERROR("CLOUDS", "import: no world or scene");
        return NULL;
    }
    cu_clouds *m = calloc(1, sizeof *m);
    if (!m) return NULL;
    m->world = w;
    m->scene = d->scene;
    m->d = *d;
    m->shadows = d->shadows >= 1 && d->shadows <= CU_SHADOWS_OFF + 1 ? d->shadows - 1 : d->scene->shadows;
    if (d->plan) { /* docs/plan.md: no shadow system when the plan has no cloud casting a visible shadow */
        bool any = false;
        for (int i = 0; i < d->plan->cloud_count; i++) any |= d->plan->clouds[i].casts_shadow;
        if (!any) m->shadows = CU_SHADOWS_OFF;
    }
    m->key_base = (0xC10Dull << 48) | ((++g_module_serial & 0xffffull) << 32);
    int threads = cu_jobs_valid() ? cu_jobs_threads() : 1;
    /* In flight counts a job until the main thread delivers it, at the next frame: with 2 per
     * worker, a view finished early in a frame left its worker idle until then (one 20 ms view
     * per 33 ms, the frame's 16.7 ms quantum twice). Two more keep the workers fed: the paper
     * cloud's whole set after an edit went from 0.98 to 0.86–0.91 s on one worker. */
    m->inflight_cap = d->inflight_per_cloud > 0 ? d->inflight_per_cloud : 2 * threads + 2;
    /* time of day (docs/time_of_day.md): the scene's sun until cu_clouds_set_sun */
    m->sun = cu_v3_from(d->scene->sun.direction);
    if (!(cu_v3_len(m->sun) > 0) || !isfinite(cu_v3_len(m->sun))) m->sun = cu_v3_make(0, 1, 0);
    m->sun_idle = m->sun;
    m->aim = cu_v3_norm(m->sun); /* the relights' aim (cloud_bake_jobs.c) */
    double qa = d->relight_angle > 0 && d->relight_angle < 90 ? d->relight_angle : CU_CLOUDS_RELIGHT_ANGLE;
    m->relight_cos = cos(qa * CU_DEG);
    m->idle_cos = cos(0.25 * qa * CU_DEG);
    m->fade_time = d->fade_time > 0 ? d->fade_time : d->fade_time < 0 ? 0 : CU_CLOUDS_FADE_TIME;
    if (d->gpu.layer_make && !cu_clouds_gpu_cache_make(m)) goto fail;
    m->set_count = d->scene->cloud_count;
    m->sets = calloc((size_t)(m->set_count > 0 ? m->set_count : 1), sizeof *m->sets);
    if (!m->sets) goto fail;
    for (int i = 0; i < m->set_count; i++) {
        m->sets[i].plan_index = i;
        if (!cu_clouds_set_init(m, &m->sets[i], d->scene, i)) goto fail;
        cu_clouds_plan_refresh(m, &m->sets[i]);
    }
    m->c.cloud = cu_component_register(w, &(cu_component_desc){.name = "Cloud", .size = sizeof(cu_cloud_c), .type = &cu_type_cloud_c});
    m->c.billboard = cu_component_register(w, &(cu_component_desc){.name = "Billboard", .size = sizeof(cu_billboard_c), .type = &cu_type_billboard_c});
    m->c.views = cu_component_register(w, &(cu_component_desc){.name = "CloudViews", .size = sizeof(cu_cloud_views_c), .type = &cu_type_cloud_views_c});
    m->c.blend = cu_component_register(w, &(cu_component_desc){.name = "Blend", .size = sizeof(cu_blend_c), .type = &cu_type_blend_c});
    if (!m->c.cloud.id || !m->c.billboard.id || !m->c.views.id || !m->c.blend.id) goto fail;
    m->c.dispatch = cu_system_register(w, &(cu_system_desc){.name = "cloud_bake_dispatch", .phase = CU_ON_BAKE_DISPATCH,
                                                            .query = {.with = {m->c.cloud, m->c.views}},
                                                            .fn = cu_clouds_dispatch_run, .user = m});
    m->c.weights = cu_system_register(w, &(cu_system_desc){.name = "cloud_blend_weights", .phase = CU_ON_BLEND,
                                                           .query = {.with = {m->c.cloud, m->c.blend, m->c.billboard}},
                                                           .fn = cu_clouds_weights_run, .user = m, .pack = true});
    if (!m->c.dispatch.id || !m->c.weights.id) goto fail;
    /* a change of a Cloud component may be an edit (its height: the ring's elevation) */
    if (!cu_observer_register(w, &(cu_observer_desc){.component = m->c.cloud,
                                                     .events = CU_EVENT_ADDED | CU_EVENT_SET | CU_EVENT_CHANGED,
                                                     .fn = cu_clouds_observe_cloud, .user = m}).id)
        goto fail;
    if (m->shadows != CU_SHADOWS_OFF) {
        m->c.shadow = cu_component_register(w, &(cu_component_desc){.name = "ShadowCaster", .size = sizeof(cu_shadow_caster_c),
                                                                    .type = &cu_type_shadow_caster_c});
        if (!m->c.shadow.id) goto fail;
        if (d->scene->has_terrain) {
            cu_error e = {0};
            if (cu_terrain_generate(&d->scene->terrain, &m->hf, &e) == 0) m->has_ground = true;
            else CU_WARN("CLOUDS", "shadows: no terrain heights: %s", e.msg);
        }
        cu_clouds_shadow_register(m);
        if (!m->c.shadow_system.id) goto fail;
    }
    return m;
fail:
    CU_ERROR("CLOUDS", "import failed");
    cu_clouds_destroy(m);
    return NULL;
}

void cu_clouds_destroy(cu_clouds *m) {
    if (!m) return;
    m->destroying = true;
    bool any = m->stale_inflight > 0;
    for (int i = 0; i < m->set_count; i++)
        if (m->sets[i].inflight > 0) {
            cu_jobs_cancel_key(cu_clouds_set_key(m, &m->sets[i]));
            any = true;
        }
    if (any) {
        /* deliver the drops (a running job finishes first: it reads the set's volume) */
        for (double t0 = cu_wall_seconds(); cu_wall_seconds() - t0 < 600;) {
            bool left = m->stale_inflight > 0;
            for (int i = 0; i < m->set_count; i++) left |= m->sets[i].inflight > 0;
            if (!left || !cu_jobs_valid()) break;
            cu_jobs_flush(0.05);
        }
    }
    for (int i = 0; i < m->set_count; i++) {
        cu_view_set *vs = &m->sets[i];
        if (vs->inflight > 0) continue; /* jobs system gone without delivering: leak rather than crash */
        if (vs->cv) {
            cu_cloud_volume_unload(vs->cv);
            free(vs->cv);
        }
        for (int k = 0; vs->slots && k < vs->n + 2; k++) cu_image_free(&vs->slots[k].img);
        free(vs->slots);
        cu_reflect_free(&cu_type_cloud, &vs->desc);
    }
    free(m->sets);
    cu_gpu_cache_destroy(m->gcache); /* releases every layer texture */
    m->gcache = NULL;
    if (m->stale_inflight == 0) {
        for (int i = 0; i < m->retired_count; i++) {
            cu_cloud_volume_unload(m->retired[i].cv);
            free(m->retired[i].cv);
        }
        free(m->retired);
    }
    if (m->watch) cu_watch_destroy(m->watch);
    free(m->scene_path);
    free(m->bake_dir);
    cu_clouds_shadow_free(m);
    if (m->owned_scene) {
        cu_scene_free(m->owned_scene);
        free(m->owned_scene);
    }
    free(m->quads);
    free(m->items);
    free(m->items_tmp);
    free(m);
}

cu_clouds_components cu_clouds_query_components(const cu_clouds *m) { return m->c; }

void cu_clouds_set_observer(cu_clouds *m, cu_v3 eye, cu_v3 look) {
    m->eye = eye;
    m->look = look;
    m->cull = false;
}

void cu_clouds_set_view(cu_clouds *m, cu_v3 eye, cu_v3 look, double fov_deg, double aspect) {
    cu_clouds_set_observer(m, eye, look);
    if (!(fov_deg > 0 && fov_deg < 180) || !(aspect > 0) || !isfinite(aspect)) return;
    double t = tan(0.5 * fov_deg * CU_DEG), half = atan(t * sqrt(1 + aspect * aspect));
    if (!(half < 0.5 * CU_PI)) return;
    m->tan_half = t;
    m->theta_max = half;
    m->cull = true;
    m->cone_cos = cos(half);
    m->cone_sin = sin(half);
}

void cu_clouds_set_frame_height(cu_clouds *m, int pixels) { m->view_h = pixels > 0 ? pixels : 0; }

cu_entity cu_clouds_spawn_one(cu_clouds *m, int i, const double center[3]) {
    if (i < 0 || i >= m->set_count) return (cu_entity){0};
    cu_view_set *vs = &m->sets[i];
    cu_cloud_c c = {0};
    c.scene_index = i;
    const double *p = center ? center : vs->desc.position;
    for (int k = 0; k < 3; k++) c.center[k] = p[k];
    c.radius = vs->radius;
    c.views = vs->n;
    c.view_distance = vs->s.view_distance > 0 ? vs->s.view_distance : CU_BLEND_DEFAULT_VIEW_DISTANCE;
    c.bake_elevation = cu_blend_bake_elevation(c.center[1], 0.0, c.view_distance);
    cu_entity e = cu_entity_create(m->world);
    if (!e.id) return e;
    cu_cloud_views_c v = {(uint32_t)(i + 1), vs->state, vs->ready_ring, vs->n};
    bool ok = cu_set(m->world, e, m->c.cloud, &c) && cu_set(m->world, e, m->c.views, &v) &&
              cu_set(m->world, e, m->c.blend, NULL) && cu_set(m->world, e, m->c.billboard, NULL);
    if (ok && m->c.shadow.id) ok = cu_set(m->world, e, m->c.shadow, NULL);
    if (!ok) {
        cu_entity_destroy(m->world, e);
        return (cu_entity){0};
    }
    return e;
}

int cu_clouds_spawn(cu_clouds *m) {
    int n = 0;
    for (int i = 0; i < m->set_count; i++) { /* no products: no entity; a shared set: its source's */
        int k = cu_clouds_plan_shown_by(m, i);
        if (k >= 0) n += cu_clouds_spawn_one(m, k, k == i ? NULL : m->sets[i].desc.position).id != 0;
    }
    return n;
}

int cu_clouds_incomplete(const cu_clouds *m) {
    int n = 0;
    for (int i = 0; i < m->set_count; i++) {
        int s = m->sets[i].state;
        n += s == CU_VIEWS_PENDING || s == CU_VIEWS_PREVIEW;
    }
    return n;
}

cu_clouds_stats cu_clouds_query_stats(const cu_clouds *m) { return m ? m->stats : (cu_clouds_stats){0}; }

/* ---- view sets: state and queries ------------------------------------------------------------ */

cu_view_set *cu_clouds_set_of(const cu_clouds *m, uint32_t set) {
    return set >= 1 && (int)set <= m->set_count ? &m->sets[set - 1] : NULL;
}

void cu_clouds_set_refresh(cu_view_set *vs) {
    int ready = 0;
    bool failed = vs->prep == PREP_FAILED;
    int full = 0;
    for (int k = 0; k < vs->n; k++) {
        ready += vs->slots[k].state == SLOT_READY;
        full += vs->slots[k].state == SLOT_READY && vs->slots[k].level >= 2;
    }
    vs->ready_ring = ready;
    bool rest = vs->slots[vs->n].state == SLOT_READY && vs->slots[vs->n + 1].state == SLOT_READY;
    if (ready == 0) vs->state = failed ? CU_VIEWS_FAILED : CU_VIEWS_PENDING;
    else if (full == vs->n && rest) vs->state = CU_VIEWS_FULL;
    else vs->state = CU_VIEWS_PREVIEW;
    double now = 0;
    if (vs->state >= CU_VIEWS_PREVIEW && vs->state != CU_VIEWS_FAILED && vs->t_preview == 0) vs->t_preview = now = cu_wall_seconds();
    if (vs->state == CU_VIEWS_FULL && vs->t_full == 0) vs->t_full = now > 0 ? now : cu_wall_seconds();
}

cu_clouds_set_info cu_clouds_query_set(const cu_clouds *m, int i) {
    cu_clouds_set_info r = {0};
    if (!m || i < 0 || i >= m->set_count) return r;
    const cu_view_set *vs = &m->sets[i];
    r.generation = vs->gen;
    r.state = vs->state;
    r.ready = vs->ready_ring;
    for (int k = 0; k < vs->n; k++) r.previews += vs->slots[k].state == SLOT_READY && vs->slots[k].level < 2;
    r.t_edit = vs->t_edit;
    r.t_preview = vs->t_preview;
    r.t_full = vs->t_full;
    r.t_onscreen_full = vs->t_onscreen_full;
    return r;
}
