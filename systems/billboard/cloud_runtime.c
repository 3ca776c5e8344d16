/* cloud_runtime.c — the cloud feature module: components, the bake-dispatch system, the blend
 * system and the renderer's quads (paper §6.1–6.3, SPEC §5; see cloud_runtime.h).
 *
 * Why one view set per scene cloud and not per entity: entities that show the same scene cloud
 * (the benchmark's 10^5 instances, an editor duplicate) share its images, so the cache is an
 * array indexed by scene cloud and CloudViews holds that index. The formulas of the blend are
 * not repeated here: the blend system hands every cloud to cu_blend_compute_with_elevation
 * (systems/cloud_blend/blend.h) and copies what it decided.
 *
 * Bakes: a set is prepared by one job (voxelise + light), then each view is one job; workers
 * write only their job's data (image, status); done()/drop() run in cu_jobs_dowork on the main
 * thread, where the image becomes a texture and the set's state advances.
 */
#include <math.h>
#include <stddef.h>
#include <stdlib.h>
#include <string.h>

#include "billboard/billboard_internal.h"
#include "cloud_model/cloud_model.h"
#include "core/util.h"

/* ---- reflection ------------------------------------------------------------------------------- */

#define F64(T, m, n, doc_) {.name = #m, .type = CU_F_F64, .offset = offsetof(T, m), .count = (n), .min = 1, .max = 0, .doc = doc_, .flags = CU_FIELD_NOSAVE}
#define I32(T, m, n, doc_) {.name = #m, .type = CU_F_I32, .offset = offsetof(T, m), .count = (n), .min = 1, .max = 0, .doc = doc_, .flags = CU_FIELD_NOSAVE}
#define U32(T, m, doc_) {.name = #m, .type = CU_F_U32, .offset = offsetof(T, m), .count = 1, .min = 1, .max = 0, .doc = doc_, .flags = CU_FIELD_NOSAVE}

static const cu_field cloud_fields[] = {
    I32(cu_cloud_c, scene_index, 1, "index of the scene cloud"),
    F64(cu_cloud_c, center, 3, "world centre (m)"),
    F64(cu_cloud_c, radius, 1, "bounding radius (m)"),
    I32(cu_cloud_c, views, 1, "ring views n"),
    F64(cu_cloud_c, view_distance, 1, "ring radius of the bake (m)"),
    F64(cu_cloud_c, bake_elevation, 1, "elevation of the ring observers (deg)"),
};
const cu_type cu_type_cloud_c = {"Cloud", sizeof(cu_cloud_c), cloud_fields, sizeof cloud_fields / sizeof *cloud_fields};

static const cu_field billboard_fields[] = {
    F64(cu_billboard_c, center, 3, "quad centre (m)"),
    F64(cu_billboard_c, half_size, 1, "half side (m)"),
    F64(cu_billboard_c, yaw, 1, "rotation about y toward the observer (deg)"),
    F64(cu_billboard_c, tilt, 1, "tilt toward an observer below, 0..90 (deg)"),
};
const cu_type cu_type_billboard_c = {"Billboard", sizeof(cu_billboard_c), billboard_fields,
                                     sizeof billboard_fields / sizeof *billboard_fields};

static const cu_enum_item views_states[] = {
    {"pending", CU_VIEWS_PENDING}, {"preview", CU_VIEWS_PREVIEW}, {"full", CU_VIEWS_FULL}, {"failed", CU_VIEWS_FAILED}, {NULL, 0}};
static const cu_field views_fields[] = {
    U32(cu_cloud_views_c, set, "view set in the cache"),
    {.name = "state", .type = CU_F_ENUM, .offset = offsetof(cu_cloud_views_c, state), .count = 1, .enums = views_states,
     .doc = "pending, preview (some views), full", .flags = CU_FIELD_NOSAVE},
    I32(cu_cloud_views_c, ready, 1, "ring views baked"),
    I32(cu_cloud_views_c, total, 1, "ring views"),
};
const cu_type cu_type_cloud_views_c = {"CloudViews", sizeof(cu_cloud_views_c), views_fields,
                                       sizeof views_fields / sizeof *views_fields};

static const cu_field blend_fields[] = {
    I32(cu_blend_c, view, 3, "front, near, far view"),
    I32(cu_blend_c, visible, 1, "in the view this frame"),
    F64(cu_blend_c, weight, 3, "their weights"),
    F64(cu_blend_c, under_weight, 1, "under-view weight OB"),
    F64(cu_blend_c, phi, 1, "observer angle (deg)"),
    F64(cu_blend_c, r, 1, "ground distance (m)"),
    F64(cu_blend_c, a, 1, "offset from the front view (deg)"),
    F64(cu_blend_c, e, 1, "elevation behind OB (deg)"),
};
const cu_type cu_type_blend_c = {"Blend", sizeof(cu_blend_c), blend_fields, sizeof blend_fields / sizeof *blend_fields};

static const cu_field shadow_fields[] = {
    F64(cu_shadow_caster_c, min, 2, "footprint min (x, z)"),
    F64(cu_shadow_caster_c, max, 2, "footprint max (x, z)"),
};
const cu_type cu_type_shadow_caster_c = {"ShadowCaster", sizeof(cu_shadow_caster_c), shadow_fields,
                                         sizeof shadow_fields / sizeof *shadow_fields};

/* ---- view cache ----------------------------------------------------------------------------- */

static cu_view_set *set_of(const cu_clouds *m, uint32_t set) {
    return set >= 1 && (int)set <= m->set_count ? &m->sets[set - 1] : NULL;
}

void cu_clouds_set_refresh(cu_view_set *vs) {
    int ready = 0;
    bool failed = vs->prep == PREP_FAILED;
    for (int k = 0; k < vs->n; k++) ready += vs->slots[k].state == SLOT_READY;
    vs->ready_ring = ready;
    bool rest = vs->slots[vs->n].state == SLOT_READY && vs->slots[vs->n + 1].state == SLOT_READY;
    if (ready == 0) vs->state = failed ? CU_VIEWS_FAILED : CU_VIEWS_PENDING;
    else if (ready == vs->n && rest) vs->state = CU_VIEWS_FULL;
    else vs->state = CU_VIEWS_PREVIEW;
}

void cu_clouds_slot_store(cu_clouds *m, cu_view_set *vs, int k, cu_image *img) {
    cu_view_slot *sl = &vs->slots[k];
    if (sl->tex && m->d.gpu.destroy) m->d.gpu.destroy(m->d.gpu.user, sl->tex);
    sl->tex = 0;
    cu_image_free(&sl->img);
    bool layer = k <= vs->n; /* ring views and the under view are drawn */
    if (layer && m->d.gpu.layer_make) sl->tex = m->d.gpu.layer_make(m->d.gpu.user, img);
    bool keep = k >= vs->n || m->d.keep_images || !m->d.gpu.layer_make;
    if (keep) {
        sl->img = *img;
    } else {
        cu_image_free(img);
    }
    memset(img, 0, sizeof *img);
    sl->state = SLOT_READY;
    if (k >= vs->n) vs->version++;
    cu_clouds_set_refresh(vs);
}

/* Free the volume once nothing in flight can read it. */
static void maybe_unload(cu_view_set *vs) {
    if (vs->inflight > 0 || !vs->cv) return;
    bool all = true;
    for (int k = 0; k < vs->n + 2; k++)
        if (vs->slots[k].state == SLOT_EMPTY || vs->slots[k].state == SLOT_QUEUED) all = false;
    if (!all && vs->prep == PREP_READY) return;
    cu_cloud_volume_unload(vs->cv);
    free(vs->cv);
    vs->cv = NULL;
    if (vs->prep == PREP_READY && !all) vs->prep = PREP_NONE;
}

/* ---- bake jobs -------------------------------------------------------------------------------- */

typedef struct bake_job {
    cu_clouds *m;
    int set;        /* index into m->sets */
    int slot;       /* -1: prepare; 0..n-1 ring; n under; n+1 transmittance */
    /* worker inputs (copied at submit) */
    const cu_cloud_desc *desc;
    cu_bake_settings s;
    cu_sun sun;
    int threads;
    const cu_cloud_volume *cv;
    cu_bake_view view;
    cu_bake_shadow_map sm;
    /* worker outputs */
    cu_cloud_volume *cv_out;
    cu_image img;
} bake_job;

static cu_status job_run(cu_job_ctx *ctx, void *data) {
    bake_job *j = data;
    if (j->slot < 0) {
        j->cv_out = calloc(1, sizeof *j->cv_out);
        if (!j->cv_out) {
            cu_error_set(&ctx->err, CU_EXIT_IO, "CLOUDS: out of memory");
            return CU_EXIT_IO;
        }
        return cu_cloud_volume_load(j->cv_out, j->desc, &j->s, &j->sun, j->threads, NULL, &ctx->err);
    }
    if (cu_job_cancelled(ctx)) return CU_EXIT_IO;
    if (j->slot == j->s.views + 1)
        return cu_volume_render_transmittance(&j->cv->volume, cu_v3_make(0, 0, 0), j->sm.right_obj, j->sm.up_obj,
                                              j->sm.dir_obj, j->sm.size, j->sm.resolution, j->threads, &j->img,
                                              &ctx->err);
    return cu_volume_render(&j->cv->volume, &j->view.camera, j->cv->irradiance, j->threads, &j->img, NULL, &ctx->err);
}

static void job_free(bake_job *j) {
    if (j->cv_out) {
        cu_cloud_volume_unload(j->cv_out);
        free(j->cv_out);
    }
    cu_image_free(&j->img);
    free(j);
}

static void job_done(cu_job job, cu_job_state state, void *data, const cu_error *err) {
    (void)job;
    bake_job *j = data;
    cu_clouds *m = j->m;
    cu_view_set *vs = &m->sets[j->set];
    vs->inflight--;
    m->jobs_moved++;
    if (j->slot < 0) {
        if (state == CU_JOB_DONE && !m->destroying) {
            vs->cv = j->cv_out;
            j->cv_out = NULL;
            vs->radius = vs->cv->radius;
            cu_bake_shadow_map_place(&vs->desc, vs->cv->radius, vs->cv->sun_world, vs->s.resolution, &vs->sm);
            vs->has_sm = true;
            vs->prep = PREP_READY;
        } else {
            vs->prep = PREP_FAILED;
            if (state != CU_JOB_DONE)
                CU_ERROR("CLOUDS", "cloud '%s': bake failed: %s", vs->desc.name, err && err->msg[0] ? err->msg : "?");
        }
    } else if (state == CU_JOB_DONE && !m->destroying) {
        cu_clouds_slot_store(m, vs, j->slot, &j->img);
    } else {
        vs->slots[j->slot].state = SLOT_FAILED;
        CU_ERROR("CLOUDS", "cloud '%s': view %d failed: %s", vs->desc.name, j->slot, err && err->msg[0] ? err->msg : "?");
    }
    cu_clouds_set_refresh(vs);
    maybe_unload(vs);
    job_free(j);
}

static void job_drop(cu_job job, void *data) {
    (void)job;
    bake_job *j = data;
    cu_view_set *vs = &j->m->sets[j->set];
    vs->inflight--;
    j->m->jobs_moved++;
    if (j->slot < 0) vs->prep = PREP_NONE;
    else if (vs->slots[j->slot].state == SLOT_QUEUED) vs->slots[j->slot].state = SLOT_EMPTY;
    maybe_unload(vs);
    job_free(j);
}

static bool submit(cu_clouds *m, int set, int slot, int priority) {
    cu_view_set *vs = &m->sets[set];
    bake_job *j = calloc(1, sizeof *j);
    if (!j) return false;
    j->m = m;
    j->set = set;
    j->slot = slot;
    j->desc = &vs->desc;
    j->s = vs->s;
    j->sun = m->scene->sun;
    j->threads = m->d.bake_threads > 0 ? m->d.bake_threads : 1;
    j->cv = vs->cv;
    if (slot >= 0 && slot < vs->n) {
        cu_error e = {0};
        if (cu_bake_ring_view(&vs->desc, vs->radius, &vs->s, slot, &j->view, &e)) {
            CU_ERROR("CLOUDS", "cloud '%s': %s", vs->desc.name, e.msg);
            free(j);
            vs->slots[slot].state = SLOT_FAILED;
            return false;
        }
    } else if (slot == vs->n) {
        cu_error e = {0};
        if (cu_bake_under_view(&vs->desc, vs->radius, vs->s.resolution, &j->view, &e)) {
            CU_WARN("CLOUDS", "cloud '%s': no under view: %s", vs->desc.name, e.msg);
            free(j);
            vs->slots[slot].state = SLOT_FAILED;
            return false;
        }
    } else if (slot == vs->n + 1) {
        j->sm = vs->sm;
    }
    cu_job h = cu_jobs_submit(&(cu_job_desc){.run = job_run, .done = job_done, .drop = job_drop, .data = j,
                                             .priority = priority, .key = m->key_base | (uint64_t)set,
                                             .name = slot < 0 ? "cloud_prepare" : "cloud_view"});
    if (!h.id) {
        free(j);
        return false;
    }
    vs->inflight++;
    m->jobs_moved++;
    if (slot < 0) vs->prep = PREP_QUEUED;
    else vs->slots[slot].state = SLOT_QUEUED;
    return true;
}

/* Submit what set vs misses, nearest to the observer first. */
static void dispatch_set(cu_clouds *m, int si, const cu_cloud_c *c) {
    cu_view_set *vs = &m->sets[si];
    if (vs->state == CU_VIEWS_FULL || vs->prep == PREP_FAILED) return;
    if (vs->prep == PREP_NONE) {
        submit(m, si, -1, 3000);
        return;
    }
    if (vs->prep != PREP_READY) return;
    int budget = m->inflight_cap - vs->inflight;
    /* ring views by angular distance from the observer's φ (in view steps): first the front
     * view and its two neighbours (what a preview shows), then the under view and the
     * transmittance map (the under layer, shadows), then the rest of the ring */
    double dx = m->eye.x - c->center[0], dz = m->eye.z - c->center[2];
    double phi = (dx == 0 && dz == 0) ? 0 : atan2(dz, dx) / CU_DEG;
    if (!isfinite(phi)) phi = 0;
    double f = phi / (360.0 / vs->n);
    for (int stage = 0; stage < 3 && budget > 0; stage++) {
        if (stage == 1) {
            for (int k = vs->n; k < vs->n + 2 && budget > 0; k++)
                if (vs->slots[k].state == SLOT_EMPTY && submit(m, si, k, 2500)) budget--;
            continue;
        }
        for (int rank = 0; budget > 0; rank++) {
            int best = -1;
            double bd = 1e300;
            for (int k = 0; k < vs->n; k++) {
                if (vs->slots[k].state != SLOT_EMPTY) continue;
                double d = fmod(fabs(k - f), (double)vs->n);
                if (vs->n - d < d) d = vs->n - d;
                if (d < bd) { bd = d; best = k; }
            }
            if (best < 0 || (stage == 0 && bd > 1.5)) break;
            if (!submit(m, si, best, stage == 0 ? 2600 - (int)(bd * 10) : 2000 - (int)fmin(bd * 10, 1000))) break;
            budget--;
        }
    }
}

/* What the CloudViews columns copy, summed over the sets: unchanged + nothing left to submit
 * means the per-entity pass can be skipped (a static, fully baked sky costs nothing here). */
static uint64_t sets_epoch(const cu_clouds *m) {
    uint64_t h = 0;
    for (int i = 0; i < m->set_count; i++) {
        const cu_view_set *vs = &m->sets[i];
        h = (h ^ ((uint64_t)vs->state | (uint64_t)vs->ready_ring << 3 | vs->version << 24)) * 0x100000001b3ull;
    }
    return h;
}

static void dispatch_run(cu_iter *it) {
    cu_clouds *m = it->user;
    bool can_bake = !m->d.no_bake && cu_jobs_valid() && !m->destroying;
    uint64_t epoch = sets_epoch(m);
    int count = cu_component_count(it->world, m->c.views);
    if (m->dispatch_idle && epoch == m->dispatch_epoch && count == m->dispatch_count) return;
    m->frame++;
    while (cu_iter_next(it)) {
        const cu_cloud_c *c = cu_iter_column(it, 0);
        cu_cloud_views_c *v = cu_iter_column(it, 1);
        for (int i = 0; i < it->count; i++) {
            cu_view_set *vs = set_of(m, v[i].set);
            if (!vs) continue;
            if (vs->seen_frame != m->frame) {
                vs->seen_frame = m->frame;
                if (can_bake) dispatch_set(m, (int)(vs - m->sets), &c[i]);
            }
            v[i].state = vs->state;
            v[i].ready = vs->ready_ring;
            v[i].total = vs->n;
        }
    }
    /* idle when every set shown is final (full, failed, or nothing left it could submit) */
    bool idle = true;
    for (int i = 0; i < m->set_count && idle; i++) {
        const cu_view_set *vs = &m->sets[i];
        if (vs->seen_frame != m->frame) continue;
        if (vs->inflight > 0) idle = false;
        else if (can_bake && vs->state != CU_VIEWS_FULL && vs->prep != PREP_FAILED) idle = false;
    }
    m->dispatch_idle = idle;
    m->dispatch_epoch = sets_epoch(m);
    m->dispatch_count = count;
}

/* ---- blend and billboard ------------------------------------------------------------------------ */

static void weights_run(cu_iter *it) {
    cu_clouds *m = it->user;
    cu_blend_input in = {0};
    in.eye = m->eye;
    in.view_dir = cu_v3_sub(m->look, m->eye);
    in.blend = m->scene->runtime.blend;
    in.under = m->scene->runtime.under;
    const double e = cu_blend_view_elevation(in.view_dir);
    const bool cull = m->cull;
    const cu_v3 fwd = cu_v3_norm(in.view_dir);
    const double ca = m->cone_cos, sa = m->cone_sin;
    cu_blend_result r;
    while (cu_iter_next(it)) {
        const cu_cloud_c *c = cu_iter_column(it, 0);
        cu_blend_c *b = cu_iter_column(it, 1);
        cu_billboard_c *q = cu_iter_column(it, 2);
        for (int i = 0; i < it->count; i++) {
            if (cull) {
                /* outside when the angle to the centre exceeds the cone's half-angle plus the
                 * sphere's angular radius: cos θ < cos(α + β) */
                double dx = c[i].center[0] - in.eye.x, dy = c[i].center[1] - in.eye.y, dz = c[i].center[2] - in.eye.z;
                double dist = sqrt(dx * dx + dy * dy + dz * dz), rad = c[i].radius;
                if (dist > rad) {
                    double sb = rad / dist, cb = sqrt(1 - sb * sb);
                    if (dx * fwd.x + dy * fwd.y + dz * fwd.z < dist * (ca * cb - sa * sb)) {
                        b[i].visible = 0;
                        continue;
                    }
                }
            }
            b[i].visible = 1;
            in.center = cu_v3_from(c[i].center);
            in.radius = c[i].radius;
            in.views = c[i].views;
            in.view_distance = c[i].view_distance;
            in.bake_elevation = c[i].bake_elevation;
            cu_blend_compute_with_elevation(&in, e, &r);
            for (int k = 0; k < 3; k++) {
                b[i].view[k] = r.view[k];
                b[i].weight[k] = r.weight[k];
            }
            b[i].under_weight = r.under_weight;
            b[i].phi = r.phi;
            b[i].r = r.r;
            b[i].a = r.a;
            b[i].e = r.e;
            q[i].center[0] = c[i].center[0];
            q[i].center[1] = c[i].center[1];
            q[i].center[2] = c[i].center[2];
            q[i].half_size = r.half_size;
            q[i].yaw = r.yaw;
            q[i].tilt = r.tilt;
        }
    }
}

/* ---- module ------------------------------------------------------------------------------------- */

static uint64_t g_module_serial;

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
    m->key_base = (0xC10Dull << 48) | ((++g_module_serial & 0xffffull) << 32);
    int threads = cu_jobs_valid() ? cu_jobs_threads() : 1;
    m->inflight_cap = d->inflight_per_cloud > 0 ? d->inflight_per_cloud : (2 * threads < 2 ? 2 : 2 * threads);
    m->set_count = d->scene->cloud_count;
    m->sets = calloc((size_t)(m->set_count > 0 ? m->set_count : 1), sizeof *m->sets);
    if (!m->sets) goto fail;
    for (int i = 0; i < m->set_count; i++) {
        cu_view_set *vs = &m->sets[i];
        vs->scene_index = i;
        vs->seen_frame = UINT64_MAX; /* no entity has shown it yet */
        vs->s = cu_scene_cloud_bake(d->scene, i);
        if (d->views > 0) vs->s.views = d->views;
        if (d->resolution > 0) vs->s.resolution = d->resolution;
        if (d->voxels > 0) vs->s.voxels = d->voxels;
        if (d->orders > 0) vs->s.orders = d->orders;
        if (!(vs->s.ray_step > 0)) vs->s.ray_step = 0.5;
        if (vs->s.views < 1) vs->s.views = 1;
        if (vs->s.views > CU_MAX_VIEWS) vs->s.views = CU_MAX_VIEWS;
        vs->n = vs->s.views;
        vs->slots = calloc((size_t)vs->n + 2, sizeof *vs->slots);
        if (!vs->slots || !cu_reflect_copy(&cu_type_cloud, &vs->desc, &d->scene->clouds[i])) goto fail;
        vs->radius = fmax(cu_cloud_bounding_radius(&vs->desc), 1.0);
        vs->hash = cu_bake_hash(&vs->desc, &vs->s, &d->scene->sun);
        cu_bake_shadow_map_place(&vs->desc, vs->radius, cu_v3_from(d->scene->sun.direction), vs->s.resolution, &vs->sm);
        vs->has_sm = true;
    }
    m->c.cloud = cu_component_register(w, &(cu_component_desc){.name = "Cloud", .size = sizeof(cu_cloud_c), .type = &cu_type_cloud_c});
    m->c.billboard = cu_component_register(w, &(cu_component_desc){.name = "Billboard", .size = sizeof(cu_billboard_c), .type = &cu_type_billboard_c});
    m->c.views = cu_component_register(w, &(cu_component_desc){.name = "CloudViews", .size = sizeof(cu_cloud_views_c), .type = &cu_type_cloud_views_c});
    m->c.blend = cu_component_register(w, &(cu_component_desc){.name = "Blend", .size = sizeof(cu_blend_c), .type = &cu_type_blend_c});
    if (!m->c.cloud.id || !m->c.billboard.id || !m->c.views.id || !m->c.blend.id) goto fail;
    m->c.dispatch = cu_system_register(w, &(cu_system_desc){.name = "cloud_bake_dispatch", .phase = CU_ON_BAKE_DISPATCH,
                                                            .query = {.with = {m->c.cloud, m->c.views}},
                                                            .fn = dispatch_run, .user = m});
    m->c.weights = cu_system_register(w, &(cu_system_desc){.name = "cloud_blend_weights", .phase = CU_ON_BLEND,
                                                           .query = {.with = {m->c.cloud, m->c.blend, m->c.billboard}},
                                                           .fn = weights_run, .user = m, .pack = true});
    if (!m->c.dispatch.id || !m->c.weights.id) goto fail;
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
    bool any = false;
    for (int i = 0; i < m->set_count; i++)
        if (m->sets[i].inflight > 0) {
            cu_jobs_cancel_key(m->key_base | (uint64_t)i);
            any = true;
        }
    if (any) {
        /* deliver the drops (a running job finishes first: it reads the set's volume) */
        for (double t0 = cu_now(); cu_now() - t0 < 600;) {
            bool left = false;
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
        for (int k = 0; vs->slots && k < vs->n + 2; k++) {
            if (vs->slots[k].tex && m->d.gpu.destroy) m->d.gpu.destroy(m->d.gpu.user, vs->slots[k].tex);
            cu_image_free(&vs->slots[k].img);
        }
        free(vs->slots);
        cu_reflect_free(&cu_type_cloud, &vs->desc);
    }
    free(m->sets);
    cu_clouds_shadow_free(m);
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
    m->cull = true;
    m->cone_cos = cos(half);
    m->cone_sin = sin(half);
}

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
    for (int i = 0; i < m->set_count; i++) n += cu_clouds_spawn_one(m, i, NULL).id != 0;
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

bool cu_clouds_bake_all(cu_clouds *m, cu_world *w, double timeout_s) {
    double t0 = cu_now();
    int stalled = 0;
    uint64_t last_moved = m->jobs_moved;
    for (;;) {
        cu_world_progress(w, 0);
        cu_jobs_dowork(0, 0);
        bool busy = false, flying = false;
        for (int i = 0; i < m->set_count; i++) {
            const cu_view_set *vs = &m->sets[i];
            busy |= vs->inflight > 0;
            flying |= vs->inflight > 0;
            if (vs->seen_frame != m->frame) continue; /* no entity shows this cloud */
            if (vs->prep != PREP_FAILED && vs->state != CU_VIEWS_FULL && vs->state != CU_VIEWS_FAILED) {
                /* a set with a failed slot and nothing in flight is as done as it gets */
                bool open = vs->inflight > 0 || vs->prep != PREP_READY;
                for (int k = 0; k < vs->n + 2 && !open; k++) open = vs->slots[k].state == SLOT_EMPTY;
                busy |= open;
            }
        }
        if (!busy) break;
        if (!cu_jobs_valid() || m->d.no_bake) return false;
        /* open views, nothing in flight and nothing submitted or delivered since the last pass:
         * the job system refused them */
        uint64_t moved = m->jobs_moved;
        stalled = (flying || moved != last_moved) ? 0 : stalled + 1;
        last_moved = moved;
        if (stalled > 3) {
            CU_ERROR("CLOUDS", "bake stalled: views could not be submitted");
            return false;
        }
        if (timeout_s > 0 && cu_now() - t0 > timeout_s) return false;
        cu_jobs_flush(0.02);
    }
    cu_world_progress(w, 0); /* copy the final states into CloudViews */
    for (int i = 0; i < m->set_count; i++) {
        int s = m->sets[i].state;
        if (m->sets[i].seen_frame == m->frame && (s == CU_VIEWS_PENDING || s == CU_VIEWS_PREVIEW)) return false;
    }
    return true;
}

/* ---- quads ------------------------------------------------------------------------------------ */

/* Texture of ring view k, or of the nearest baked ring view. */
static uint32_t ring_tex(const cu_view_set *vs, int k) {
    if (k >= 0 && k < vs->n && vs->slots[k].state == SLOT_READY) return vs->slots[k].tex;
    for (int d = 1; d <= vs->n / 2; d++) {
        int a = ((k + d) % vs->n + vs->n) % vs->n, b = ((k - d) % vs->n + vs->n) % vs->n;
        if (vs->slots[b].state == SLOT_READY) return vs->slots[b].tex;
        if (vs->slots[a].state == SLOT_READY) return vs->slots[a].tex;
    }
    return 0;
}

static bool quads_reserve(cu_clouds *m, int need) {
    if (need <= m->quad_cap) return true;
    int cap = m->quad_cap ? m->quad_cap : 64;
    while (cap < need) cap *= 2;
    cu_cloud_quad *nq = realloc(m->quads, (size_t)cap * sizeof *nq);
    if (nq) m->quads = nq;
    struct quad_item *ni = realloc(m->items, (size_t)cap * sizeof *ni);
    if (ni) m->items = ni;
    struct quad_item *nt = realloc(m->items_tmp, (size_t)cap * sizeof *nt);
    if (nt) m->items_tmp = nt;
    if (!nq || !ni || !nt) return false;
    m->quad_cap = cap;
    return true;
}

/* Why a radix sort: at 10^4 clouds a comparison sort is most of the frame's CPU budget. The key
 * is the squared distance's float bits inverted (non-negative floats order like their bits), so
 * an ascending LSD radix sort over 3 digits of 11 bits puts the farthest first; it is stable, so
 * equal distances keep declaration order. */
static void radix_far_first(struct quad_item *a, struct quad_item *tmp, int n) {
    int count[2048];
    for (int pass = 0; pass < 3; pass++) {
        int shift = 11 * pass;
        memset(count, 0, sizeof count);
        for (int i = 0; i < n; i++) count[(a[i].key >> shift) & 2047]++;
        int sum = 0;
        for (int d = 0; d < 2048; d++) {
            int c = count[d];
            count[d] = sum;
            sum += c;
        }
        for (int i = 0; i < n; i++) tmp[count[(a[i].key >> shift) & 2047]++] = a[i];
        struct quad_item *t = a;
        a = tmp;
        tmp = t;
    }
    /* three passes: the result is in the second buffer; copy back */
    memcpy(tmp, a, (size_t)n * sizeof *a);
}

int cu_clouds_quads(cu_clouds *m, const cu_cloud_quad **out) {
    int n = 0;
    int total = cu_component_count(m->world, m->c.views);
    bool room = quads_reserve(m, total > 0 ? total : 1);
    *out = m->quads;
    if (!room) return 0;
    const double ex = m->eye.x, ey = m->eye.y, ez = m->eye.z;
    cu_iter it = cu_query_iter(m->world, &(cu_query_desc){.with = {m->c.cloud, m->c.blend, m->c.billboard, m->c.views}});
    while (cu_iter_next(&it)) {
        const cu_blend_c *b = cu_iter_column(&it, 1);
        const cu_billboard_c *q = cu_iter_column(&it, 2);
        const cu_cloud_views_c *v = cu_iter_column(&it, 3);
        for (int i = 0; i < it.count && n < m->quad_cap; i++) {
            const cu_view_set *vs = set_of(m, v[i].set);
            if (!vs || vs->ready_ring == 0 || !b[i].visible) continue;
            double dx = q[i].center[0] - ex, dy = q[i].center[1] - ey, dz = q[i].center[2] - ez;
            float d2 = (float)(dx * dx + dy * dy + dz * dz);
            uint32_t bits;
            memcpy(&bits, &d2, sizeof bits);
            if (!(d2 >= 0) || !isfinite(d2)) bits = 0x7f800000u; /* NaN/inf sort as farthest */
            m->items[n] = (struct quad_item){~bits, &b[i], &q[i], vs};
            n++;
        }
    }
    if (n > 1) radix_far_first(m->items, m->items_tmp, n);
    for (int j = 0; j < n; j++) {
        const struct quad_item *t = &m->items[j];
        const cu_view_set *vs = t->vs;
        cu_cloud_quad *o = &m->quads[j];
        for (int k = 0; k < 3; k++) o->center[k] = (float)t->q->center[k];
        o->half_size[0] = o->half_size[1] = (float)t->q->half_size;
        o->yaw = (float)(t->q->yaw * CU_DEG);
        o->tilt = (float)(t->q->tilt * CU_DEG);
        /* the under view is world-fixed (right +x, up +z): rotate it on the yawed quad
         * (blend.h: (u, v) = (uq·sin φ + vq·cos φ, −uq·cos φ + vq·sin φ), a rotation by φ − 90°) */
        o->under_rotation = (float)((t->q->yaw - 90.0) * CU_DEG);
        for (int k = 0; k < 3; k++) {
            o->layers[k].id = ring_tex(vs, t->b->view[k]);
            o->weights[k] = (float)t->b->weight[k];
        }
        if (vs->slots[vs->n].state == SLOT_READY) {
            o->layers[3].id = vs->slots[vs->n].tex;
            o->weights[3] = (float)t->b->under_weight;
        } else {
            o->layers[3].id = 0;
            o->weights[3] = 0;
            o->weights[0] += (float)t->b->under_weight;
        }
    }
    return n;
}

static const cu_view_set *entity_set(const cu_clouds *m, cu_entity e) {
    const cu_cloud_views_c *v = cu_get(m->world, e, m->c.views);
    return v ? set_of(m, v->set) : NULL;
}

const cu_image *cu_clouds_view_image(const cu_clouds *m, cu_entity e, int slot) {
    const cu_view_set *vs = entity_set(m, e);
    if (!vs || slot < 0 || slot >= vs->n + 2 || vs->slots[slot].state != SLOT_READY || !vs->slots[slot].img.rgba)
        return NULL;
    return &vs->slots[slot].img;
}

uint32_t cu_clouds_view_texture(const cu_clouds *m, cu_entity e, int slot) {
    const cu_view_set *vs = entity_set(m, e);
    if (!vs || slot < 0 || slot >= vs->n + 2 || vs->slots[slot].state != SLOT_READY) return 0;
    return vs->slots[slot].tex;
}
