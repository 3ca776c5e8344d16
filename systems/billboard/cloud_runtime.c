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
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "assets/events.h"
#include "assets/watch.h"
#include "billboard/billboard_internal.h"
#include "plan/plan.h"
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

/* ---- issue 11: the plan (cu_clouds_desc.plan) ------------------------------------------------ */

/* The plan's entry of set vs (NULL: no plan, or a cloud added since the plan was made). */
static const cu_plan_cloud *plan_entry_of(const cu_clouds *m, const cu_view_set *vs) {
    const cu_plan *p = m->d.plan;
    int pi = vs->plan_index;
    return p && pi >= 0 && pi < p->cloud_count ? &p->clouds[pi] : NULL;
}

static const cu_plan_cloud *plan_entry(const cu_clouds *m, int i) {
    return i >= 0 && i < m->set_count ? plan_entry_of(m, &m->sets[i]) : NULL;
}

/* Whether the plan shows cloud i with another cloud's set: the same images (content hash) with
 * ring_phi0 = 0, i.e. an instance moved in x/z only. A share with a rotated ring (Δyaw ≠ 0 under
 * a zenith sun) would need the ring, the under view and the map rotated per instance, which the
 * Cloud component cannot say: such a cloud bakes its own set here. */
static bool plan_follows_share(const cu_plan_cloud *pc, int self) {
    return pc && pc->source >= 0 && pc->source != self && fmod(pc->ring_phi0, 360.0) == 0;
}

/* The products the plan wants of set i (CU_PLAN_* bits; every product without a plan): 0 for a
 * cloud that is not drawn and casts no visible shadow, and for one shown with another's set. */
static unsigned planned(const cu_clouds *m, int i) {
    if (!m->d.plan) return CU_PLAN_ALL;
    /* a reload may reorder, add or remove clouds: the plan names the clouds of the scene it was
     * made for (plan_index); a cloud added since has no plan entry and gets every product */
    if (i < 0 || i >= m->set_count || m->sets[i].plan_index < 0) return CU_PLAN_ALL;
    const cu_plan_cloud *pc = plan_entry(m, i);
    if (!pc || plan_follows_share(pc, m->sets[i].plan_index)) return 0;
    return pc->products & CU_PLAN_ALL;
}

/* The set whose entity shows cloud i (i itself, or the plan's source of a shared set), -1: none. */
static int plan_shown_by(const cu_clouds *m, int i) {
    const cu_plan_cloud *pc = plan_entry(m, i);
    if (plan_follows_share(pc, m->sets[i].plan_index)) {
        for (int k = 0; k < m->set_count; k++)
            if (m->sets[k].plan_index == pc->source) return planned(m, k) ? k : -1;
        return -1;
    }
    return planned(m, i) ? i : -1;
}

/* Pixels per side of set vs's ring and under views: the plan's (reduced) resolution, never above
 * the settings'. The views are still cast on the settings' grid and box-averaged
 * (cu_bake_view_reduce), so a reduced view is a mip level of the full one (docs/plan.md). */
static int plan_view_res(const cu_clouds *m, const cu_view_set *vs) {
    const cu_plan_cloud *pc = plan_entry_of(m, vs);
    int r = vs->s.resolution;
    return pc && pc->resolution > 0 && pc->resolution < r ? pc->resolution : r;
}

/* Pixels per side of set vs's transmittance map (the plan's own resolution for it). */
static int plan_trans_res(const cu_clouds *m, const cu_view_set *vs) {
    const cu_plan_cloud *pc = plan_entry_of(m, vs);
    return pc && pc->trans_resolution > 0 ? pc->trans_resolution : vs->s.resolution;
}

/* Whether slot k (0..n-1 ring, n under, n+1 transmittance) of set si is planned. */
static bool slot_planned(const cu_clouds *m, const cu_view_set *vs, int k) {
    unsigned pr = planned(m, vs->scene_index);
    return k < vs->n ? (pr & CU_PLAN_RING) != 0 : k == vs->n ? (pr & CU_PLAN_UNDER) != 0 : (pr & CU_PLAN_TRANS) != 0;
}

/* cu_clouds_set_refresh asks for every product; with a plan a set is full once its planned
 * products are (a set with none is full from the start: nothing to wait for). */
static void plan_refresh(const cu_clouds *m, cu_view_set *vs) {
    if (!m->d.plan || !vs->slots || vs->prep == PREP_FAILED) return;
    for (int k = 0; k < vs->n + 2; k++)
        if (slot_planned(m, vs, k) && !(vs->slots[k].state == SLOT_READY && vs->slots[k].level >= 2)) return;
    vs->state = CU_VIEWS_FULL;
    double now = cu_now();
    if (vs->t_preview == 0) vs->t_preview = now;
    if (vs->t_full == 0) vs->t_full = now;
}

/* ---- layer textures: the GPU cache (issue 7; engine/assets/texcache.h) -----------------------
 * Every ring and under view is uploaded through the module's cu_gpu_cache, keyed by the set's uid
 * and generation (an edit's new images never meet the old keys) and the slot; level 0 is whatever
 * the slot shows (a full-resolution image replaces the preview under the same key). */

static cu_view_key layer_key(const cu_view_set *vs, int k) {
    return (cu_view_key){(uint64_t)vs->uid << 32 | vs->gen, k < vs->n ? k : CU_VIEW_UNDER, 0};
}

static uint32_t cache_upload(void *user, const cu_image *img) {
    cu_clouds *m = user;
    uint32_t id = m->d.gpu.layer_make(m->d.gpu.user, img);
    if (id) m->stats.textures_made++;
    return id;
}

static void cache_release(void *user, uint32_t id) {
    cu_clouds *m = user;
    if (m->d.gpu.destroy) m->d.gpu.destroy(m->d.gpu.user, id);
}

static void cache_evicted(void *user, cu_view_key key, uint64_t bytes) {
    cu_clouds *m = user;
    m->stats.evictions++;
    const cu_view_set *vs = NULL;
    for (int i = 0; i < m->set_count && !vs; i++)
        if (m->sets[i].uid == (uint32_t)(key.hash >> 32)) vs = &m->sets[i];
    int slot = vs ? (key.view == CU_VIEW_UNDER ? vs->n : key.view) : key.view;
    CU_EVENT("texture-evicted", CU_EVF_STR("cloud", vs ? vs->desc.name : ""), CU_EVF_INT("slot", slot),
             CU_EVF_INT("generation", (uint32_t)key.hash), CU_EVF_INT("bytes", bytes));
}

static void gpu_note_peak(cu_clouds *m) {
    uint64_t b = cu_gpu_cache_query_stats(m->gcache).bytes;
    if (b > m->gpu_max_bytes) m->gpu_max_bytes = b;
}

/* The texture of slot k for this frame (cu_clouds_quads call qf): pinned, found, or uploaded again
 * from the CPU copy when the budget had evicted it; 0 when it cannot be (not baked, no copy, the
 * upload failed). Resolved once per frame per slot. */
static uint32_t layer_tex(cu_clouds *m, cu_view_set *vs, int k, uint64_t qf, bool *ready) {
    cu_view_slot *sl = &vs->slots[k];
    *ready = false;
    if (!m->gcache || sl->state != SLOT_READY) return 0;
    if (sl->res_frame == qf) {
        *ready = sl->res_ready;
        return sl->res_tex;
    }
    cu_view_key key = layer_key(vs, k);
    if (sl->pin_frame != qf) {
        cu_gpu_cache_pin(m->gcache, key); /* pinned before use: nothing later this frame evicts it */
        sl->pin_frame = qf;
    }
    uint32_t id = cu_gpu_cache_find(m->gcache, key);
    if (!id && sl->img.rgba) {
        id = cu_gpu_cache_upload(m->gcache, key, &sl->img);
        if (id) {
            if (sl->uploaded) {
                m->stats.reuploads++;
                CU_EVENT("texture-reuploaded", CU_EVF_STR("cloud", vs->desc.name), CU_EVF_INT("slot", k),
                         CU_EVF_INT("generation", vs->gen));
            }
            sl->uploaded = true;
            gpu_note_peak(m);
        }
    }
    sl->res_frame = qf;
    sl->res_tex = id;
    sl->res_ready = id && (!m->d.gpu.layer_ready || m->d.gpu.layer_ready(m->d.gpu.user, id));
    *ready = sl->res_ready;
    return id;
}

cu_clouds_gpu_stats cu_clouds_query_gpu(const cu_clouds *m) {
    cu_clouds_gpu_stats r = {0};
    if (!m || !m->gcache) return r;
    cu_gpu_cache_stats s = cu_gpu_cache_query_stats(m->gcache);
    r.bytes = s.bytes;
    r.pinned_bytes = s.pinned_bytes;
    r.budget_bytes = m->gbounded ? s.budget_bytes : 0;
    r.max_bytes = m->gpu_max_bytes;
    r.resident = s.count;
    r.pinned = s.pinned;
    r.uploads = s.uploads;
    r.evictions = s.evictions;
    r.reuploads = m->stats.reuploads;
    r.over_budget = s.over_budget;
    return r;
}

cu_clouds_textures cu_clouds_query_textures(const cu_clouds *m) {
    cu_clouds_textures t = {0};
    if (!m) return t;
    for (int i = 0; i < m->set_count; i++) {
        const cu_view_set *vs = &m->sets[i];
        for (int k = 0; vs->slots && k < vs->n + 2; k++) t.images += vs->slots[k].img.rgba != NULL;
    }
    t.layers = m->gcache ? cu_gpu_cache_query_stats(m->gcache).count : 0;
    t.shadow_maps = m->shadow_tex != 0;
    t.layers_made = m->stats.textures_made;
    return t;
}

static cu_view_set *set_of(const cu_clouds *m, uint32_t set) {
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
    if (vs->state >= CU_VIEWS_PREVIEW && vs->state != CU_VIEWS_FAILED && vs->t_preview == 0) vs->t_preview = now = cu_now();
    if (vs->state == CU_VIEWS_FULL && vs->t_full == 0) vs->t_full = now > 0 ? now : cu_now();
}

/* Store img into slot k at a level (1 preview, 2 full): the texture is swapped in here, on the
 * main thread, so it shows from the next frame on. */
static void slot_store_level(cu_clouds *m, cu_view_set *vs, int k, cu_image *img, int level) {
    cu_clouds_slot_store(m, vs, k, img);
    vs->slots[k].level = level;
    if (level < 2) m->stats.previews++;
    else m->stats.fulls++;
    cu_clouds_set_refresh(vs);
    plan_refresh(m, vs); /* issue 11: with a plan the set is full once its planned products are */
    CU_EVENT(CU_EV_TEXTURE_SWAPPED, CU_EVF_STR("cloud", vs->desc.name), CU_EVF_INT("slot", k),
             CU_EVF_STR("level", level < 2 ? "preview" : "full"), CU_EVF_INT("generation", vs->gen),
             CU_EVF_STR("state", vs->state == CU_VIEWS_FULL ? "full" : "preview"));
}

void cu_clouds_slot_store(cu_clouds *m, cu_view_set *vs, int k, cu_image *img) {
    cu_view_slot *sl = &vs->slots[k];
    cu_image_free(&sl->img);
    bool layer = k <= vs->n; /* ring views and the under view are drawn */
    sl->uploaded = false;
    sl->res_frame = 0; /* resolved again at the next quads */
    if (layer && m->gcache) {
        /* uploaded now (swapping a preview behind the same key) when the budget has room; else
         * at the first frame that needs it. A refused upload must not leave the old image up. */
        cu_view_key key = layer_key(vs, k);
        sl->uploaded = cu_gpu_cache_upload(m->gcache, key, img) != 0;
        if (!sl->uploaded) cu_gpu_cache_evict(m->gcache, key);
        else gpu_note_peak(m);
    }
    bool keep = k >= vs->n || m->d.keep_images || !m->gcache || m->gbounded;
    if (keep) {
        sl->img = *img;
    } else {
        cu_image_free(img);
    }
    memset(img, 0, sizeof *img);
    sl->state = SLOT_READY;
    sl->level = 2;
    if (k >= vs->n) vs->version++;
    cu_clouds_set_refresh(vs);
    plan_refresh(m, vs);
}

/* Free the volume once nothing in flight can read it. */
static void maybe_unload(cu_view_set *vs) {
    if (vs->inflight > 0 || !vs->cv) return;
    bool all = true;
    for (int k = 0; k < vs->n + 2; k++) {
        const cu_view_slot *sl = &vs->slots[k];
        if (sl->state == SLOT_EMPTY || sl->state == SLOT_QUEUED || sl->busy || (sl->state == SLOT_READY && sl->level < 2))
            all = false;
    }
    if (!all && vs->prep == PREP_READY) return;
    cu_cloud_volume_unload(vs->cv);
    free(vs->cv);
    vs->cv = NULL;
    if (vs->prep == PREP_READY && !all) vs->prep = PREP_NONE;
}

/* ---- bake jobs -------------------------------------------------------------------------------- */

typedef struct bake_job {
    cu_clouds *m;
    int set;        /* index into m->sets at submit (a hint: a reload may move or remove the set) */
    uint32_t uid;   /* the set's uid: what delivery looks it up by */
    char cloud[CU_NAME_MAX]; /* its name, for the events of a set removed meanwhile */
    int slot;       /* -1: prepare; -2: preview; 0..n-1 ring; n under; n+1 transmittance */
    uint32_t gen;   /* the set's generation at submit: a result of an older one is dropped */
    double t_submit;
    /* worker inputs (copied at submit) */
    cu_cloud_desc desc; /* deep copy (prepare, preview): an edit may replace the set's meanwhile */
    bool has_desc;
    cu_bake_settings s;
    cu_sun sun;
    int threads;
    cu_cloud_volume *cv;   /* the set's volume (view jobs; kept alive by cv_users / retired) */
    cu_bake_view view;
    cu_bake_shadow_map sm;
    int pslots[3], pcount; /* preview: ring slots and their cameras */
    cu_bake_view pview[3];
    /* worker outputs */
    cu_cloud_volume *cv_out;
    cu_image img;
    cu_image pimg[3];
} bake_job;

static uint64_t set_key(const cu_clouds *m, const cu_view_set *vs) {
    return m->key_base | (uint64_t)(vs->gen & 0xfffu) << 20 | (uint64_t)(vs->uid & 0xfffffu);
}

/* The set a job was submitted for, NULL when a reload removed it. */
static cu_view_set *job_set(cu_clouds *m, const bake_job *j) {
    if (j->set >= 0 && j->set < m->set_count && m->sets[j->set].uid == j->uid) return &m->sets[j->set];
    for (int i = 0; i < m->set_count; i++)
        if (m->sets[i].uid == j->uid) return &m->sets[i];
    return NULL;
}

static cu_status job_run(cu_job_ctx *ctx, void *data) {
    bake_job *j = data;
    if (j->slot == -2) {
        /* the preview: a coarse volume and the front views at low resolution, one job, so it
         * arrives long before the full-resolution prepare step is through */
        cu_cloud_volume cv = {0};
        cu_status st = cu_cloud_volume_load(&cv, &j->desc, &j->s, &j->sun, j->threads, NULL, &ctx->err);
        for (int i = 0; i < j->pcount && !st; i++) {
            if (cu_job_cancelled(ctx)) { st = CU_EXIT_IO; break; }
            st = cu_volume_render(&cv.volume, &j->pview[i].camera, cv.irradiance, j->threads, &j->pimg[i], NULL, &ctx->err);
        }
        cu_cloud_volume_unload(&cv);
        return st;
    }
    if (j->slot < 0) {
        j->cv_out = calloc(1, sizeof *j->cv_out);
        if (!j->cv_out) {
            cu_error_set(&ctx->err, CU_EXIT_IO, "CLOUDS: out of memory");
            return CU_EXIT_IO;
        }
        return cu_cloud_volume_load(j->cv_out, &j->desc, &j->s, &j->sun, j->threads, NULL, &ctx->err);
    }
    if (cu_job_cancelled(ctx)) return CU_EXIT_IO;
    if (j->slot == j->s.views + 1)
        return cu_volume_render_transmittance(&j->cv->volume, cu_v3_make(0, 0, 0), j->sm.right_obj, j->sm.up_obj,
                                              j->sm.dir_obj, j->sm.size, j->sm.resolution, j->threads, &j->img,
                                              &ctx->err);
    return cu_bake_view_render(j->cv, &j->view, j->threads, &j->img, NULL, &ctx->err); /* issue 11: maybe reduced */
}

static void job_free(bake_job *j) {
    if (j->cv_out) {
        cu_cloud_volume_unload(j->cv_out);
        free(j->cv_out);
    }
    cu_image_free(&j->img);
    for (int i = 0; i < 3; i++) cu_image_free(&j->pimg[i]);
    if (j->has_desc) cu_reflect_free(&cu_type_cloud, &j->desc);
    free(j);
}

static const char *job_kind(const bake_job *j) {
    if (j->slot == -2) return "preview";
    if (j->slot == -1) return "prepare";
    return "view";
}

/* A volume of an older generation that jobs still read: freed when the last of them is delivered. */
static void retired_release(cu_clouds *m, cu_cloud_volume *cv) {
    for (int i = 0; i < m->retired_count; i++) {
        if (m->retired[i].cv != cv) continue;
        if (--m->retired[i].refs <= 0) {
            cu_cloud_volume_unload(cv);
            free(cv);
            m->retired[i] = m->retired[--m->retired_count];
        }
        return;
    }
}

/* The delivery of a job of an older generation: never shown, counted. */
static bool deliver_stale(cu_clouds *m, bake_job *j, const char *why) {
    cu_view_set *vs = job_set(m, j);
    if (vs && j->gen == vs->gen) {
        j->set = (int)(vs - m->sets);
        return false;
    }
    m->stale_inflight--;
    m->stats.stale_dropped++;
    m->jobs_moved++;
    if (j->cv) retired_release(m, j->cv);
    CU_EVENT(CU_EV_BAKE_CANCELLED, CU_EVF_STR("cloud", j->cloud), CU_EVF_STR("job", job_kind(j)),
             CU_EVF_INT("slot", j->slot), CU_EVF_INT("generation", j->gen), CU_EVF_INT("current", vs ? (int)vs->gen : -1),
             CU_EVF_STR("why", vs ? why : "removed"));
    job_free(j);
    return true;
}

static void dispatch_set(cu_clouds *m, int si, const cu_cloud_c *c, cu_entity e);

static void job_done(cu_job job, cu_job_state state, void *data, const cu_error *err) {
    (void)job;
    bake_job *j = data;
    cu_clouds *m = j->m;
    if (deliver_stale(m, j, "stale")) return;
    cu_view_set *vs = &m->sets[j->set];
    vs->inflight--;
    if (j->cv) vs->cv_users--;
    m->jobs_moved++;
    CU_EVENT(CU_EV_BAKE_DONE, CU_EVF_STR("cloud", vs->desc.name), CU_EVF_STR("job", job_kind(j)),
             CU_EVF_INT("slot", j->slot), CU_EVF_INT("generation", j->gen),
             CU_EVF_BOOL("ok", state == CU_JOB_DONE), CU_EVF_NUM("ms", 1000 * (cu_now() - j->t_submit)));
    if (j->slot == -2) {
        vs->preview = 2;
        if (state == CU_JOB_DONE && !m->destroying) {
            for (int i = 0; i < j->pcount; i++) {
                cu_view_slot *sl = &vs->slots[j->pslots[i]];
                if (sl->state == SLOT_READY && sl->level >= 2) continue; /* full came first */
                bool busy = sl->busy;
                slot_store_level(m, vs, j->pslots[i], &j->pimg[i], 1);
                sl->busy = busy;
            }
        } else if (state != CU_JOB_DONE) {
            CU_WARN("CLOUDS", "cloud '%s': preview failed: %s", vs->desc.name, err && err->msg[0] ? err->msg : "?");
        }
    } else if (j->slot < 0) {
        if (state == CU_JOB_DONE && !m->destroying) {
            vs->cv = j->cv_out;
            j->cv_out = NULL;
            vs->radius = vs->cv->radius;
            cu_bake_shadow_map_place(&vs->desc, vs->cv->radius, vs->cv->sun_world, plan_trans_res(m, vs), &vs->sm);
            vs->has_sm = true;
            vs->prep = PREP_READY;
            /* the views go out now rather than at the next frame's dispatch: the worker would sit
             * idle until then (up to a frame, on the path edit → on-screen full resolution) */
            cu_entity de = {vs->dispatch_entity};
            const cu_cloud_c *dc = de.id && cu_entity_alive(m->world, de) ? cu_get(m->world, de, m->c.cloud) : NULL;
            if (dc && !m->d.no_bake && cu_jobs_valid()) dispatch_set(m, j->set, dc, de);
        } else {
            vs->prep = PREP_FAILED;
            if (state != CU_JOB_DONE)
                CU_ERROR("CLOUDS", "cloud '%s': bake failed: %s", vs->desc.name, err && err->msg[0] ? err->msg : "?");
        }
    } else if (state == CU_JOB_DONE && !m->destroying) {
        vs->slots[j->slot].busy = false;
        slot_store_level(m, vs, j->slot, &j->img, 2);
    } else {
        vs->slots[j->slot].busy = false;
        if (vs->slots[j->slot].state != SLOT_READY) vs->slots[j->slot].state = SLOT_FAILED;
        else vs->slots[j->slot].level = 2; /* keep the preview, bake no further */
        CU_ERROR("CLOUDS", "cloud '%s': view %d failed: %s", vs->desc.name, j->slot, err && err->msg[0] ? err->msg : "?");
    }
    cu_clouds_set_refresh(vs);
    maybe_unload(vs);
    job_free(j);
}

static void job_drop(cu_job job, void *data) {
    (void)job;
    bake_job *j = data;
    if (deliver_stale(j->m, j, "cancelled")) return;
    cu_view_set *vs = &j->m->sets[j->set];
    vs->inflight--;
    if (j->cv) vs->cv_users--;
    j->m->jobs_moved++;
    CU_EVENT(CU_EV_BAKE_CANCELLED, CU_EVF_STR("cloud", vs->desc.name), CU_EVF_STR("job", job_kind(j)),
             CU_EVF_INT("slot", j->slot), CU_EVF_INT("generation", j->gen), CU_EVF_STR("why", "cancelled"));
    if (j->slot == -2) vs->preview = 0;
    else if (j->slot < 0) vs->prep = PREP_NONE;
    else {
        vs->slots[j->slot].busy = false;
        if (vs->slots[j->slot].state == SLOT_QUEUED) vs->slots[j->slot].state = SLOT_EMPTY;
    }
    maybe_unload(vs);
    job_free(j);
}

#define CU_PREVIEW_PHOTONS 10000

static int preview_res(const cu_clouds *m) { return m->d.preview_resolution > 0 ? m->d.preview_resolution : 64; }

static bool submit(cu_clouds *m, int set, int slot, int priority) {
    cu_view_set *vs = &m->sets[set];
    bake_job *j = calloc(1, sizeof *j);
    if (!j) return false;
    j->m = m;
    j->set = set;
    j->uid = vs->uid;
    snprintf(j->cloud, sizeof j->cloud, "%s", vs->desc.name);
    j->slot = slot;
    j->gen = vs->gen;
    j->t_submit = cu_now();
    j->s = vs->s;
    j->sun = vs->sun;
    j->threads = m->d.bake_threads > 0 ? m->d.bake_threads : 1;
    if (slot < 0) {
        if (!cu_reflect_copy(&cu_type_cloud, &j->desc, &vs->desc)) {
            free(j);
            return false;
        }
        j->has_desc = true;
    } else {
        j->cv = vs->cv;
    }
    if (slot == -2) {
        /* the front view and its neighbours for the current observer, at preview resolution */
        j->s.resolution = preview_res(m);
        int pv = m->d.preview_voxels > 0 ? m->d.preview_voxels : 32;
        if (j->s.voxels > pv) j->s.voxels = pv;
        /* photon multiple scattering (docs/light.md §9) at a preview's size: at most 10⁴ photons
         * (a few per cent of noise on a 64² image that the full views replace) */
        if (j->s.ms_photons > CU_PREVIEW_PHOTONS) j->s.ms_photons = CU_PREVIEW_PHOTONS;
        double dx = m->eye.x - vs->desc.position[0], dz = m->eye.z - vs->desc.position[2];
        double phi = (dx == 0 && dz == 0) ? 0 : atan2(dz, dx) / CU_DEG;
        if (!isfinite(phi)) phi = 0;
        double f = phi / (360.0 / vs->n);
        int i0 = ((int)lround(f) % vs->n + vs->n) % vs->n;
        int side = f - (double)lround(f) >= 0 ? 1 : -1;
        int cand[3] = {i0, ((i0 + side) % vs->n + vs->n) % vs->n, ((i0 - side) % vs->n + vs->n) % vs->n};
        for (int c = 0; c < 3 && c < vs->n; c++) {
            bool dup = false;
            for (int q = 0; q < j->pcount; q++) dup |= j->pslots[q] == cand[c];
            if (dup) continue;
            cu_error e = {0};
            if (cu_bake_ring_view(&vs->desc, vs->radius, &j->s, cand[c], &j->pview[j->pcount], &e)) continue;
            j->pslots[j->pcount++] = cand[c];
        }
        if (j->pcount == 0) {
            job_free(j);
            vs->preview = 2;
            return false;
        }
    } else if (slot >= 0 && slot < vs->n) {
        cu_error e = {0};
        if (cu_bake_ring_view(&vs->desc, vs->radius, &vs->s, slot, &j->view, &e)) {
            CU_ERROR("CLOUDS", "cloud '%s': %s", vs->desc.name, e.msg);
            free(j);
            vs->slots[slot].state = SLOT_FAILED;
            return false;
        }
        cu_bake_view_reduce(&j->view, plan_view_res(m, vs)); /* issue 11: the plan's resolution */
    } else if (slot == vs->n) {
        cu_error e = {0};
        if (cu_bake_under_view(&vs->desc, vs->radius, vs->s.resolution, &j->view, &e)) {
            CU_WARN("CLOUDS", "cloud '%s': no under view: %s", vs->desc.name, e.msg);
            free(j);
            vs->slots[slot].state = SLOT_FAILED;
            return false;
        }
        cu_bake_view_reduce(&j->view, plan_view_res(m, vs)); /* issue 11: the plan's resolution */
    } else if (slot == vs->n + 1) {
        j->sm = vs->sm;
    }
    cu_job h = cu_jobs_submit(&(cu_job_desc){.run = job_run, .done = job_done, .drop = job_drop, .data = j,
                                             .priority = priority, .key = set_key(m, vs),
                                             .name = slot == -2 ? "cloud_preview" : slot < 0 ? "cloud_prepare" : "cloud_view"});
    if (!h.id) {
        job_free(j);
        return false;
    }
    vs->inflight++;
    if (j->cv) vs->cv_users++;
    m->jobs_moved++;
    if (slot == -2) vs->preview = 1;
    else if (slot < 0) vs->prep = PREP_QUEUED;
    else {
        vs->slots[slot].busy = true;
        if (vs->slots[slot].state == SLOT_EMPTY) vs->slots[slot].state = SLOT_QUEUED;
    }
    CU_EVENT(CU_EV_BAKE_QUEUED, CU_EVF_STR("cloud", vs->desc.name), CU_EVF_STR("job", job_kind(j)),
             CU_EVF_INT("slot", slot), CU_EVF_INT("generation", vs->gen), CU_EVF_INT("priority", priority),
             CU_EVF_INT("resolution", slot >= 0 && slot <= vs->n ? cu_bake_view_resolution(&j->view) /* the plan's */
                                      : slot == vs->n + 1 ? j->sm.resolution : j->s.resolution));
    return true;
}

/* Whether slot k still needs its full-resolution bake. */
static bool needs_full(const cu_view_slot *sl) {
    return !sl->busy && (sl->state == SLOT_EMPTY || (sl->state == SLOT_READY && sl->level < 2));
}

static int shadow_slot(const cu_clouds *m, const cu_view_set *vs);

/* Submit what set vs misses, nearest to the observer first. */
static void dispatch_set(cu_clouds *m, int si, const cu_cloud_c *c, cu_entity e) {
    cu_view_set *vs = &m->sets[si];
    vs->dispatch_entity = e.id;
    plan_refresh(m, vs);
    if (vs->state == CU_VIEWS_FULL || vs->prep == PREP_FAILED) return;
    if (vs->preview == 0) {
        if (m->d.progressive && plan_view_res(m, vs) > preview_res(m) && vs->ready_ring == 0 &&
            (planned(m, si) & CU_PLAN_RING))
            submit(m, si, -2, 3500);
        else vs->preview = 2;
    }
    if (vs->prep == PREP_NONE) {
        submit(m, si, -1, 3000);
        return;
    }
    if (vs->prep != PREP_READY) return;
    int budget = m->inflight_cap - vs->inflight;
    /* first what the current frame draws (the entity's last Blend): its ring views of weight > 0
     * (front, near, far), the under view when its weight is > 0, the map of the cloud's ground
     * shadow when one is drawn — so the billboard on screen is at full resolution after the
     * prepare step and a handful of views, not after the whole ring */
    const cu_blend_c *b = cu_get(m->world, e, m->c.blend);
    if (b && b->visible) {
        for (int k = 0; k < 3 && budget > 0; k++) {
            int v = b->view[k];
            if (b->weight[k] > 0 && v >= 0 && v < vs->n && needs_full(&vs->slots[v]) && slot_planned(m, vs, v) &&
                submit(m, si, v, 2700 - k))
                budget--;
        }
        if (budget > 0 && b->under_weight > 0 && needs_full(&vs->slots[vs->n]) && slot_planned(m, vs, vs->n) &&
            submit(m, si, vs->n, 2650))
            budget--;
        int sk = shadow_slot(m, vs);
        if (budget > 0 && sk >= 0 && needs_full(&vs->slots[sk]) && slot_planned(m, vs, sk) && submit(m, si, sk, 2640))
            budget--;
    }
    /* then ring views by angular distance from the observer's φ (in view steps): the front view
     * and its two neighbours (what a preview shows), then the under view and the transmittance
     * map (the under layer, shadows), then the rest of the ring */
    double dx = m->eye.x - c->center[0], dz = m->eye.z - c->center[2];
    double phi = (dx == 0 && dz == 0) ? 0 : atan2(dz, dx) / CU_DEG;
    if (!isfinite(phi)) phi = 0;
    double f = phi / (360.0 / vs->n);
    for (int stage = 0; stage < 3 && budget > 0; stage++) {
        if (stage == 1) {
            for (int k = vs->n; k < vs->n + 2 && budget > 0; k++)
                if (needs_full(&vs->slots[k]) && slot_planned(m, vs, k) && submit(m, si, k, 2500)) budget--;
            continue;
        }
        for (int rank = 0; budget > 0; rank++) {
            int best = -1;
            double bd = 1e300;
            for (int k = 0; k < vs->n; k++) {
                if (!needs_full(&vs->slots[k]) || !slot_planned(m, vs, k)) continue;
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
        h = (h ^ ((uint64_t)vs->state | (uint64_t)vs->ready_ring << 3 | vs->version << 24)) * (uint64_t)0x100000001b3ull;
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
                if (can_bake) dispatch_set(m, (int)(vs - m->sets), &c[i], it->entities[i]);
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

/* The bake settings of scene cloud i under this module's overrides. */
static cu_bake_settings settings_for(const cu_clouds *m, const cu_scene *sc, int i) {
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

static void observe_cloud(cu_world *w, cu_entity e, cu_component c, uint32_t event, const void *value, void *user);

/* A fresh set for cloud i of scene sc (nothing baked). plan_index is the caller's. */
static bool set_init(cu_clouds *m, cu_view_set *vs, const cu_scene *sc, int i) {
    vs->scene_index = i;
    vs->uid = ++m->next_uid;
    vs->seen_frame = UINT64_MAX; /* no entity has shown it yet */
    vs->s = settings_for(m, sc, i);
    vs->sun = sc->sun;
    vs->n = vs->s.views;
    vs->slots = calloc((size_t)vs->n + 2, sizeof *vs->slots);
    if (!vs->slots || !cu_reflect_copy(&cu_type_cloud, &vs->desc, &sc->clouds[i])) return false;
    vs->radius = fmax(cu_cloud_bounding_radius(&vs->desc), 1.0);
    vs->hash = cu_bake_hash(&vs->desc, &vs->s, &sc->sun);
    /* a set made by a reload is not in m->sets yet, and has no plan entry (plan_index -1) */
    int tres = vs->plan_index >= 0 ? plan_trans_res(m, vs) : vs->s.resolution;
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
    if (d->plan) { /* issue 11: no shadow system when the plan has no cloud casting a visible shadow */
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
    if (d->gpu.layer_make) {
        /* every layer through the GPU cache; no budget = no limit (the default: nothing evicts) */
        m->gbounded = d->gpu_budget_bytes > 0;
        m->gcache = cu_gpu_cache_make(&(cu_gpu_cache_desc){
            .budget_bytes = m->gbounded ? d->gpu_budget_bytes : UINT64_MAX / 4,
            .bytes_per_texel = 11, /* RGBA16F (8) + mip chain (a third), rounded up */
            .upload = cache_upload, .release = cache_release, .evicted = cache_evicted, .user = m});
        if (!m->gcache) goto fail;
    }
    m->set_count = d->scene->cloud_count;
    m->sets = calloc((size_t)(m->set_count > 0 ? m->set_count : 1), sizeof *m->sets);
    if (!m->sets) goto fail;
    for (int i = 0; i < m->set_count; i++) {
        m->sets[i].plan_index = i;
        if (!set_init(m, &m->sets[i], d->scene, i)) goto fail;
        plan_refresh(m, &m->sets[i]);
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
    /* issue 7: a change of a Cloud component may be an edit (its height: the ring's elevation) */
    if (!cu_observer_register(w, &(cu_observer_desc){.component = m->c.cloud,
                                                     .events = CU_EVENT_ADDED | CU_EVENT_SET | CU_EVENT_CHANGED,
                                                     .fn = observe_cloud, .user = m}).id)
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
            cu_jobs_cancel_key(set_key(m, &m->sets[i]));
            any = true;
        }
    if (any) {
        /* deliver the drops (a running job finishes first: it reads the set's volume) */
        for (double t0 = cu_now(); cu_now() - t0 < 600;) {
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
    for (int i = 0; i < m->set_count; i++) { /* no products: no entity; a shared set: its source's */
        int k = plan_shown_by(m, i);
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
                for (int k = 0; k < vs->n + 2 && !open; k++) open = needs_full(&vs->slots[k]);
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

/* Slot k holds its own full-resolution image (not a preview, not missing). */
static bool slot_full(const cu_view_set *vs, int k) {
    return k >= 0 && k < vs->n + 2 && vs->slots[k].state == SLOT_READY && vs->slots[k].level >= 2;
}

/* The slot the ground shadow map is made of when it is on screen (a terrain to fall on): the
 * transmittance map (physical) or the under view (paper); -1 when no shadow is drawn. */
static int shadow_slot(const cu_clouds *m, const cu_view_set *vs) {
    if (!m->has_ground || !m->c.shadow.id) return -1;
    return m->shadows == CU_SHADOWS_PHYSICAL ? vs->n + 1 : m->shadows == CU_SHADOWS_PAPER ? vs->n : -1;
}

/* Texture of ring view k, or of the nearest ring view whose texture can be drawn now (k not baked
 * yet, evicted and uploaded again this frame, or an upload that failed: never an undefined
 * texture). With none drawable, the first one that exists (the renderer skips it while it is
 * pending). 0 without GPU callbacks. */
static uint32_t ring_tex(cu_clouds *m, cu_view_set *vs, int k, uint64_t qf) {
    if (!m->gcache) return 0;
    bool ready = false;
    uint32_t id = k >= 0 && k < vs->n ? layer_tex(m, vs, k, qf, &ready) : 0, first = id;
    for (int d = 1; !ready && d <= vs->n / 2; d++) {
        int a = ((k + d) % vs->n + vs->n) % vs->n, b = ((k - d) % vs->n + vs->n) % vs->n;
        id = layer_tex(m, vs, b, qf, &ready);
        if (!first) first = id;
        if (!ready) id = layer_tex(m, vs, a, qf, &ready);
        if (!first) first = id;
    }
    return ready ? id : first;
}

/* Slot k is drawn from its own full-resolution image this frame (resolved by layer_tex). */
static bool drawn_full(const cu_clouds *m, const cu_view_set *vs, int k, uint64_t qf) {
    if (!slot_full(vs, k)) return false;
    return !m->gcache || (vs->slots[k].res_frame == qf && vs->slots[k].res_ready);
}

/* Keep slot k resident this frame (the GPU cache's pin; once per frame per slot). */
static void pin_slot(cu_clouds *m, cu_view_set *vs, int k, uint64_t qf) {
    cu_view_slot *sl = &vs->slots[k];
    if (sl->pin_frame == qf) return;
    sl->pin_frame = qf;
    cu_gpu_cache_pin(m->gcache, layer_key(vs, k));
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
    const uint64_t qf = ++m->quad_frame;
    if (m->gcache) {
        /* first pin everything this frame draws and the ring neighbours (front ±2: near and far
         * and the views the camera reaches next) and the under view, so that no upload below
         * evicts a layer another quad of this frame uses; then make them resident (a neighbour
         * evicted earlier is uploaded again now, a frame before the camera reaches it) */
        cu_gpu_cache_begin_frame(m->gcache);
        for (int pass = 0; pass < 2; pass++)
            for (int j = 0; j < n; j++) {
                cu_view_set *vs = &m->sets[m->items[j].vs - m->sets];
                int f = m->items[j].b->view[0];
                bool ready;
                for (int d = -2; d <= 2; d++) {
                    int k = ((f + d) % vs->n + vs->n) % vs->n;
                    if (pass == 0) pin_slot(m, vs, k, qf);
                    else layer_tex(m, vs, k, qf, &ready); /* resident now (uploaded again if evicted) */
                }
                if (pass == 0) pin_slot(m, vs, vs->n, qf);
                else layer_tex(m, vs, vs->n, qf, &ready);
            }
    }
    int nout = 0;
    for (int j = 0; j < n; j++) {
        const struct quad_item *t = &m->items[j];
        cu_view_set *vs = &m->sets[t->vs - m->sets];
        cu_cloud_quad *o = &m->quads[nout];
        for (int k = 0; k < 3; k++) o->center[k] = (float)t->q->center[k];
        o->half_size[0] = o->half_size[1] = (float)t->q->half_size;
        o->yaw = (float)(t->q->yaw * CU_DEG);
        o->tilt = (float)(t->q->tilt * CU_DEG);
        /* the under view is world-fixed (right +x, up +z): rotate it on the yawed quad
         * (blend.h: (u, v) = (uq·sin φ + vq·cos φ, −uq·cos φ + vq·sin φ), a rotation by φ − 90°) */
        o->under_rotation = (float)((t->q->yaw - 90.0) * CU_DEG);
        for (int k = 0; k < 3; k++) {
            o->layers[k].id = ring_tex(m, vs, t->b->view[k], qf);
            o->weights[k] = (float)t->b->weight[k];
        }
        bool under_ready = false;
        uint32_t under = m->gcache ? layer_tex(m, vs, vs->n, qf, &under_ready) : 0;
        if (vs->slots[vs->n].state == SLOT_READY && (under_ready || !m->gcache)) {
            o->layers[3].id = under;
            o->weights[3] = (float)t->b->under_weight;
        } else {
            o->layers[3].id = 0;
            o->weights[3] = 0;
            o->weights[0] += (float)t->b->under_weight;
        }
        /* edit → on-screen full resolution (cu_clouds_set_info.t_onscreen_full): what this quad
         * draws, not the whole set: each layer of weight > 0 is its own slot's full-resolution
         * image, and with GPU callbacks its texture is drawable (not a stand-in) */
        int sk = shadow_slot(m, vs);
        bool full = sk < 0 || !slot_planned(m, vs, sk) || slot_full(vs, sk);
        for (int k = 0; k < 3 && full; k++)
            if (t->b->weight[k] > 0) full = drawn_full(m, vs, t->b->view[k], qf);
        if (full && t->b->under_weight > 0) full = drawn_full(m, vs, vs->n, qf);
        if (vs->quad_frame != qf) {
            vs->quad_frame = qf;
            vs->quad_partial = !full;
        } else if (!full) {
            vs->quad_partial = true;
        }
        /* with GPU callbacks and not one layer up (every upload failed): not drawn, rather than
         * drawn from texture 0 */
        if (m->gcache && !o->layers[0].id) continue;
        nout++;
    }
    n = nout;
    double now = 0;
    for (int i = 0; i < m->set_count; i++) {
        cu_view_set *vs = &m->sets[i];
        if (vs->quad_frame == qf && !vs->quad_partial && vs->t_onscreen_full == 0)
            vs->t_onscreen_full = now > 0 ? now : (now = cu_now());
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
    if (!vs || !m->gcache || slot < 0 || slot > vs->n || vs->slots[slot].state != SLOT_READY) return 0;
    return cu_gpu_cache_find(m->gcache, layer_key(vs, slot));
}

/* ---- edits, staleness, hot reload (issue 7) ----------------------------------------------------- */

static char *dup_str(const char *t) {
    size_t n = strlen(t) + 1;
    char *r = malloc(n);
    if (r) memcpy(r, t, n);
    return r;
}

/* Bump set si's generation: cancel its jobs by key, drop its views (never show a stale image),
 * bake again from the set's current desc/settings/sun. */
/* The set's volume leaves it: freed now, or retired until the jobs still reading it are delivered. */
static void retire_volume(cu_clouds *m, cu_view_set *vs) {
    if (vs->cv) {
        if (vs->cv_users > 0) {
            if (m->retired_count == m->retired_cap) {
                int cap = m->retired_cap ? 2 * m->retired_cap : 8;
                void *nr = realloc(m->retired, (size_t)cap * sizeof *m->retired);
                if (nr) {
                    m->retired = nr;
                    m->retired_cap = cap;
                }
            }
            /* out of memory: the volume leaks rather than being freed under a worker */
            if (m->retired_count < m->retired_cap) m->retired[m->retired_count++] = (struct cu_retired_volume){vs->cv, vs->cv_users};
        } else {
            cu_cloud_volume_unload(vs->cv);
            free(vs->cv);
        }
        vs->cv = NULL;
    }
    vs->cv_users = 0;
}

static void set_invalidate(cu_clouds *m, int si, const char *why) {
    cu_view_set *vs = &m->sets[si];
    int cancelled = vs->inflight > 0 && cu_jobs_valid() ? cu_jobs_cancel_key(set_key(m, vs)) : 0;
    m->stale_inflight += vs->inflight;
    vs->inflight = 0;
    retire_volume(m, vs);
    if (m->gcache) cu_gpu_cache_evict_hash(m->gcache, layer_key(vs, 0).hash);
    vs->gen++;
    for (int k = 0; k < vs->n + 2; k++) {
        cu_image_free(&vs->slots[k].img);
        memset(&vs->slots[k], 0, sizeof vs->slots[k]);
    }
    if (vs->s.views != vs->n) {
        cu_view_slot *ns = calloc((size_t)vs->s.views + 2, sizeof *ns);
        if (ns) {
            free(vs->slots);
            vs->slots = ns;
            vs->n = vs->s.views;
        } else {
            vs->s.views = vs->n; /* out of memory: keep the ring size */
        }
    }
    vs->prep = PREP_NONE;
    vs->preview = 0;
    vs->radius = fmax(cu_cloud_bounding_radius(&vs->desc), 1.0);
    vs->hash = cu_bake_hash(&vs->desc, &vs->s, &vs->sun);
    cu_bake_shadow_map_place(&vs->desc, vs->radius, cu_v3_from(vs->sun.direction), plan_trans_res(m, vs), &vs->sm);
    vs->has_sm = true;
    vs->version++;
    vs->t_edit = cu_now();
    vs->t_preview = vs->t_full = vs->t_onscreen_full = 0;
    cu_clouds_set_refresh(vs);
    m->dispatch_idle = false;
    m->stats.edits++;
    m->stats.cancelled += (uint64_t)cancelled;
    CU_EVENT("cloud-edited", CU_EVF_STR("cloud", vs->desc.name), CU_EVF_INT("generation", vs->gen),
             CU_EVF_INT("cancelled", cancelled), CU_EVF_STR("why", why), CU_EVF_HASH("hash", vs->hash));
}

/* Entities showing set si follow its desc: radius, ring size, and the centre where it was the old
 * position (instances placed elsewhere stay). A change notification goes out for each. */
static void sync_entities(cu_clouds *m, int si, const double old_pos[3]) {
    cu_view_set *vs = &m->sets[si];
    m->in_edit = true;
    cu_iter it = cu_query_iter(m->world, &(cu_query_desc){.with = {m->c.cloud, m->c.views}});
    while (cu_iter_next(&it)) {
        cu_cloud_c *c = cu_iter_column(&it, 0);
        cu_cloud_views_c *v = cu_iter_column(&it, 1);
        for (int i = 0; i < it.count; i++) {
            if (c[i].scene_index != si) continue;
            if (old_pos && c[i].center[0] == old_pos[0] && c[i].center[1] == old_pos[1] && c[i].center[2] == old_pos[2])
                for (int k = 0; k < 3; k++) c[i].center[k] = vs->desc.position[k];
            c[i].radius = vs->radius;
            c[i].views = vs->n;
            c[i].view_distance = vs->s.view_distance > 0 ? vs->s.view_distance : CU_BLEND_DEFAULT_VIEW_DISTANCE;
            c[i].bake_elevation = cu_blend_bake_elevation(c[i].center[1], 0.0, c[i].view_distance);
            v[i].state = vs->state;
            v[i].ready = vs->ready_ring;
            v[i].total = vs->n;
            cu_modified(m->world, it.entities[i], m->c.cloud);
        }
    }
    m->in_edit = false;
}

/* A Cloud component changed: a new height is an edit of the baked images (SPEC §4: the ring
 * observers stand on the ground, so the elevation they see the cloud at changes); a horizontal
 * move only moves the billboard. */
static void observe_cloud(cu_world *w, cu_entity e, cu_component c, uint32_t event, const void *value, void *user) {
    (void)w; (void)c;
    cu_clouds *m = user;
    const cu_cloud_c *cc = value;
    /* a cu_set that adds the component emits ADDED, SET, CHANGED: an entity spawned anywhere
     * (an instance at its own height) is not an edit */
    if (event & CU_EVENT_ADDED) {
        m->added_id = e.id;
        m->added_stage = 1;
        return;
    }
    if (event & CU_EVENT_SET) {
        if (m->added_id == e.id && m->added_stage == 1) m->added_stage = 2;
        else m->added_id = 0;
        return;
    }
    if (m->added_id == e.id && m->added_stage == 2) {
        m->added_id = 0;
        return;
    }
    if (m->in_edit || m->destroying || !cc) return;
    if (cc->scene_index < 0 || cc->scene_index >= m->set_count) return;
    cu_view_set *vs = &m->sets[cc->scene_index];
    if (!isfinite(cc->center[1]) || fabs(cc->center[1] - vs->desc.position[1]) <= 1e-6) return;
    for (int k = 0; k < 3; k++) vs->desc.position[k] = cc->center[k];
    set_invalidate(m, cc->scene_index, "moved");
}

/* Set j stops following its plan share (the plan showed it with set k's images, cu_clouds_spawn
 * gave it an entity of set k at its own position): it leaves the plan (plan_index -1: every
 * product, like a cloud added since) and that entity shows set j again. Why: after an edit of j or
 * of k the two are no longer the same images, and a set without an entity is never dispatched —
 * the edit of a shared copy stayed pending for ever and the copy kept the original's picture, an
 * edit of the original changed the copy's too. */
static void plan_unshare(cu_clouds *m, int j, int k) {
    cu_view_set *vs = &m->sets[j];
    vs->plan_index = -1;
    m->in_edit = true;
    cu_iter it = cu_query_iter(m->world, &(cu_query_desc){.with = {m->c.cloud, m->c.views}});
    while (cu_iter_next(&it)) {
        cu_cloud_c *c = cu_iter_column(&it, 0);
        cu_cloud_views_c *v = cu_iter_column(&it, 1);
        for (int e = 0; e < it.count; e++) {
            if (c[e].scene_index != k || c[e].center[0] != vs->desc.position[0] || c[e].center[2] != vs->desc.position[2])
                continue;
            c[e].scene_index = j;
            v[e].set = (uint32_t)(j + 1);
            cu_modified(m->world, it.entities[e], m->c.cloud);
        }
    }
    m->in_edit = false;
}

/* Before set i is edited: end every plan share it takes part in (plan_unshare). When its images
 * change (content), a copy that followed i is baked on its own from now on (it keeps the old
 * content, i gets the new); a mere move of i leaves its copies as they are (their entities stand
 * at their own positions, which sync_entities does not touch). */
static void plan_unshare_all(cu_clouds *m, int i, bool content) {
    if (!m->d.plan) return;
    const cu_plan_cloud *pc = plan_entry(m, i);
    if (plan_follows_share(pc, m->sets[i].plan_index)) {
        int k = plan_shown_by(m, i);
        if (k >= 0 && k != i) plan_unshare(m, i, k);
        else m->sets[i].plan_index = -1;
        /* nothing was planned, so it was FULL from the start: PENDING now, dispatch bakes it */
        cu_clouds_set_refresh(&m->sets[i]);
    }
    int pi = m->sets[i].plan_index;
    if (pi < 0 || !content) return;
    for (int j = 0; j < m->set_count; j++) {
        if (j == i) continue;
        const cu_plan_cloud *pj = plan_entry(m, j);
        if (!plan_follows_share(pj, m->sets[j].plan_index) || pj->source != pi) continue;
        plan_unshare(m, j, i);
        set_invalidate(m, j, "unshared"); /* never baked (no products): now it is */
    }
}

cu_status cu_clouds_edit(cu_clouds *m, int i, const cu_cloud_desc *desc) {
    if (!m || !desc || i < 0 || i >= m->set_count) {
        CU_ERROR("CLOUDS", "edit: no cloud %d", i);
        return CU_EXIT_INPUT;
    }
    plan_unshare_all(m, i, true);
    cu_view_set *vs = &m->sets[i];
    cu_cloud_desc nd;
    if (!cu_reflect_copy(&cu_type_cloud, &nd, desc)) return CU_EXIT_IO;
    double old[3] = {vs->desc.position[0], vs->desc.position[1], vs->desc.position[2]};
    cu_reflect_free(&cu_type_cloud, &vs->desc);
    vs->desc = nd;
    set_invalidate(m, i, "edited");
    sync_entities(m, i, old);
    return 0;
}

/* The set of a cloud a reload removed: its undelivered jobs are cancelled and count as stale
 * (deliveries find no set with their uid and are dropped), the volume they read is retired, its
 * textures and images are freed at once. */
static void set_release(cu_clouds *m, cu_view_set *vs) {
    int cancelled = vs->inflight > 0 && cu_jobs_valid() ? cu_jobs_cancel_key(set_key(m, vs)) : 0;
    m->stats.cancelled += (uint64_t)cancelled;
    m->stale_inflight += vs->inflight;
    vs->inflight = 0;
    retire_volume(m, vs);
    CU_EVENT("cloud-edited", CU_EVF_STR("cloud", vs->desc.name), CU_EVF_INT("generation", vs->gen),
             CU_EVF_INT("cancelled", cancelled), CU_EVF_STR("why", "removed"), CU_EVF_HASH("hash", vs->hash));
    if (m->gcache) cu_gpu_cache_evict_hash(m->gcache, layer_key(vs, 0).hash);
    for (int k = 0; vs->slots && k < vs->n + 2; k++) cu_image_free(&vs->slots[k].img);
    free(vs->slots);
    cu_reflect_free(&cu_type_cloud, &vs->desc);
    memset(vs, 0, sizeof *vs);
}

/* Entities of removed sets are destroyed, the others follow their set's new index. */
static bool remap_entities(cu_clouds *m, const int *remap, int old_count) {
    cu_entity *gone = NULL;
    int ng = 0, cap = 0;
    bool ok = true;
    m->in_edit = true;
    cu_iter it = cu_query_iter(m->world, &(cu_query_desc){.with = {m->c.cloud, m->c.views}});
    while (cu_iter_next(&it)) {
        cu_cloud_c *c = cu_iter_column(&it, 0);
        cu_cloud_views_c *v = cu_iter_column(&it, 1);
        for (int i = 0; i < it.count; i++) {
            int si = c[i].scene_index;
            if (si < 0 || si >= old_count) continue;
            int ni = remap[si];
            if (ni < 0) {
                if (ng == cap) {
                    cap = cap ? 2 * cap : 16;
                    cu_entity *t = realloc(gone, (size_t)cap * sizeof *t);
                    if (!t) { ok = false; continue; }
                    gone = t;
                }
                gone[ng++] = it.entities[i];
            } else if (ni != si) {
                c[i].scene_index = ni;
                v[i].set = (uint32_t)(ni + 1);
                cu_modified(m->world, it.entities[i], m->c.cloud);
            }
        }
    }
    for (int i = 0; i < ng; i++) cu_entity_destroy(m->world, gone[i]);
    free(gone);
    m->in_edit = false;
    return ok;
}

cu_status cu_clouds_reload_scene(cu_clouds *m, const cu_scene *sc, int *changed, cu_error *err) {
    if (changed) *changed = 0;
    if (!m || !sc) return CU_EXIT_INPUT;
    const int nn = sc->cloud_count, no = m->set_count;
    cu_scene *own = calloc(1, sizeof *own);
    int *match = malloc((size_t)(nn > 0 ? nn : 1) * sizeof *match);  /* new cloud → old set, -1 added */
    int *remap = malloc((size_t)(no > 0 ? no : 1) * sizeof *remap);  /* old set → new index, -1 removed */
    cu_view_set *ns = calloc((size_t)(nn > 0 ? nn : 1), sizeof *ns);
    bool copied = own && cu_reflect_copy(&cu_type_scene, own, sc);
    if (!copied || !match || !remap || !ns) {
        if (copied) cu_scene_free(own);
        free(own);
        free(match);
        free(remap);
        free(ns);
        cu_error_set(err, CU_EXIT_IO, "out of memory");
        return CU_EXIT_IO;
    }
    /* Which running set each new cloud continues: the same name first (the editor's identity of a
     * cloud); then, among the rest, a set baked with the same hash (a renamed cloud keeps its
     * views); then the set at the same index (renamed and edited in place: rebaked, but its
     * entities stay). What is left over is added (new set, entity, bake) or removed. */
    for (int o = 0; o < no; o++) remap[o] = -1;
    for (int i = 0; i < nn; i++) {
        match[i] = -1;
        for (int o = 0; o < no && match[i] < 0; o++)
            if (remap[o] < 0 && strcmp(own->clouds[i].name, m->sets[o].desc.name) == 0) match[i] = o, remap[o] = i;
    }
    for (int i = 0; i < nn; i++) {
        if (match[i] >= 0) continue;
        cu_bake_settings s = settings_for(m, own, i);
        uint64_t h = cu_bake_hash(&own->clouds[i], &s, &own->sun);
        for (int o = 0; o < no && match[i] < 0; o++)
            if (remap[o] < 0 && m->sets[o].hash == h && m->sets[o].n == s.views) match[i] = o, remap[o] = i;
    }
    for (int i = 0; i < nn && i < no; i++)
        if (match[i] < 0 && remap[i] < 0) match[i] = i, remap[i] = i;
    bool ok = true;
    for (int i = 0; i < nn && ok; i++) {
        if (match[i] >= 0) continue;
        ns[i].plan_index = -1;
        ok = set_init(m, &ns[i], own, i);
    }
    if (!ok) { /* out of memory before anything changed: the running scene stays */
        for (int i = 0; i < nn; i++) {
            if (match[i] >= 0) continue;
            free(ns[i].slots);
            cu_reflect_free(&cu_type_cloud, &ns[i].desc);
        }
        cu_scene_free(own);
        free(own);
        free(match);
        free(remap);
        free(ns);
        cu_error_set(err, CU_EXIT_IO, "out of memory");
        return CU_EXIT_IO;
    }
    int n = 0, added = 0, removed = 0;
    bool structural = nn != no;
    for (int o = 0; o < no; o++) structural |= remap[o] != o;
    if (structural) {
        /* plan shares with a removed cloud end first: a copy that showed the removed original's
         * set gets its entity back and bakes on its own; a removed copy's entity (an entity of
         * its original's set standing at the copy's place) becomes its own, so it goes with it */
        for (int o = 0; o < no; o++)
            if (remap[o] < 0) plan_unshare_all(m, o, true);
        if (!remap_entities(m, remap, no)) CU_WARN("CLOUDS", "reload: out of memory: entities of removed clouds kept");
        for (int o = 0; o < no; o++)
            if (remap[o] < 0) {
                set_release(m, &m->sets[o]);
                removed++;
            }
        for (int i = 0; i < nn; i++)
            if (match[i] >= 0) {
                ns[i] = m->sets[match[i]];
                ns[i].scene_index = i;
            }
        free(m->sets);
        m->sets = ns;
        m->set_count = nn;
        ns = NULL;
    }
    for (int i = 0; i < nn; i++) {
        if (match[i] < 0) continue;
        cu_view_set *vs = &m->sets[i];
        cu_bake_settings s = settings_for(m, own, i);
        uint64_t h = cu_bake_hash(&own->clouds[i], &s, &own->sun);
        const double *np = own->clouds[i].position;
        bool moved = np[0] != vs->desc.position[0] || np[1] != vs->desc.position[1] || np[2] != vs->desc.position[2];
        bool same_name = strcmp(own->clouds[i].name, vs->desc.name) == 0;
        if (h == vs->hash && s.views == vs->n && !moved && same_name) continue;
        /* a changed or moved cloud of a plan share: the copy's entity is set k's, so neither the
         * bake below nor sync_entities would reach it */
        if (h != vs->hash || s.views != vs->n || moved) plan_unshare_all(m, i, h != vs->hash || s.views != vs->n);
        double old[3] = {vs->desc.position[0], vs->desc.position[1], vs->desc.position[2]};
        cu_cloud_desc nd;
        if (!cu_reflect_copy(&cu_type_cloud, &nd, &own->clouds[i])) continue;
        cu_reflect_free(&cu_type_cloud, &vs->desc);
        vs->desc = nd;
        if (h != vs->hash || s.views != vs->n) {
            vs->s = s;
            vs->sun = own->sun;
            set_invalidate(m, i, "reloaded");
            n++;
        }
        sync_entities(m, i, old);
    }
    /* added clouds: bake from scratch, one entity each at the scene position */
    for (int i = 0; i < nn; i++) {
        if (match[i] >= 0) continue;
        cu_view_set *vs = &m->sets[i];
        vs->t_edit = cu_now();
        CU_EVENT("cloud-edited", CU_EVF_STR("cloud", vs->desc.name), CU_EVF_INT("generation", vs->gen),
                 CU_EVF_INT("cancelled", 0), CU_EVF_STR("why", "added"), CU_EVF_HASH("hash", vs->hash));
        plan_refresh(m, vs);
        if (planned(m, i)) cu_clouds_spawn_one(m, i, NULL);
        added++;
        n++;
    }
    if (structural) m->shadow_key = 0; /* casters came and went: the ground map is recomputed */
    free(ns);
    free(match);
    free(remap);
    if (m->owned_scene) {
        cu_scene_free(m->owned_scene);
        free(m->owned_scene);
    }
    m->owned_scene = own;
    m->scene = own;
    m->dispatch_idle = false;
    m->stats.clouds_added += (uint64_t)added;
    m->stats.clouds_removed += (uint64_t)removed;
    if (added || removed) CU_INFO("CLOUDS", "reload: %d cloud(s) added, %d removed", added, removed);
    if (changed) *changed = n;
    return 0;
}

static cu_watch *watcher(cu_clouds *m, cu_error *err) {
    if (!m->watch) m->watch = cu_watch_make(&(cu_watch_desc){0}, err);
    return m->watch;
}

cu_status cu_clouds_watch_scene(cu_clouds *m, const char *path, cu_error *err) {
    if (!m || !path || !watcher(m, err)) return CU_EXIT_IO;
    cu_watch_item it = cu_watch_add(m->watch, path, NULL, err);
    if (!it.id) return CU_EXIT_IO;
    if (m->scene_item) cu_watch_remove(m->watch, (cu_watch_item){m->scene_item});
    m->scene_item = it.id;
    free(m->scene_path);
    m->scene_path = dup_str(path);
    return 0;
}

cu_status cu_clouds_watch_bake_dir(cu_clouds *m, const char *dir, cu_error *err) {
    if (!m || !dir || !watcher(m, err)) return CU_EXIT_IO;
    if (m->bake_item_count >= (int)(sizeof m->bake_items / sizeof *m->bake_items)) {
        cu_error_set(err, CU_EXIT_IO, "too many watched bake folders");
        return CU_EXIT_IO;
    }
    /* the folder itself (manifest.json) and, as the watch is not recursive, every folder below it
     * one level deep (the per-cloud folders of the PNGs) */
    cu_watch_item it = cu_watch_add(m->watch, dir, NULL, err);
    if (!it.id) return CU_EXIT_IO;
    m->bake_items[m->bake_item_count++] = it.id;
    free(m->bake_dir);
    m->bake_dir = dup_str(dir);
    return cu_clouds_manifest_watch_subdirs(m, dir, err);
}

static void reload_scene_file(cu_clouds *m, const cu_watch_event *ev) {
    cu_scene ns;
    memset(&ns, 0, sizeof ns);
    cu_error e = {0};
    if (cu_scene_load_file(&ns, ev->path, &e)) {
        /* a malformed (or half-written) edit: the last good scene keeps running */
        m->stats.reload_failed++;
        CU_ERROR("RELOAD", "%s (keeping the last good scene)", e.msg);
        CU_EVENT(CU_EV_RELOAD_FAILED, CU_EVF_STR("file", ev->path), CU_EVF_STR("error", e.msg));
        cu_watch_retry(m->watch, ev->item);
        cu_scene_free(&ns);
        return;
    }
    int changed = 0;
    double t0 = cu_now();
    if (cu_clouds_reload_scene(m, &ns, &changed, &e)) {
        m->stats.reload_failed++;
        CU_ERROR("RELOAD", "%s: %s (keeping the last good scene)", ev->path, e.msg);
        CU_EVENT(CU_EV_RELOAD_FAILED, CU_EVF_STR("file", ev->path), CU_EVF_STR("error", e.msg));
    } else {
        m->stats.reloads++;
        CU_INFO("RELOAD", "%s: %d of %d cloud(s) changed", ev->path, changed, m->set_count);
        CU_EVENT(CU_EV_RELOAD, CU_EVF_STR("file", ev->path), CU_EVF_INT("version", ev->version),
                 CU_EVF_INT("clouds", m->set_count), CU_EVF_INT("changed", changed), CU_EVF_NUM("ms", 1000 * (cu_now() - t0)));
    }
    cu_scene_free(&ns);
}

int cu_clouds_update(cu_clouds *m) {
    if (!m || !m->watch) return 0;
    cu_watch_event ev[16];
    int n = cu_watch_poll(m->watch, ev, 16), applied = 0;
    bool bake_changed = false;
    for (int i = 0; i < n; i++) {
        bool is_scene = ev[i].item.id == m->scene_item;
        if (ev[i].kind == CU_WATCH_RETRY) {
            CU_DEBUG("RELOAD", "%s: still being written, retried", ev[i].path);
            CU_EVENT(CU_EV_RELOAD_RETRY, CU_EVF_STR("file", ev[i].path));
            continue;
        }
        if (is_scene) {
            reload_scene_file(m, &ev[i]);
            applied++;
        } else {
            bake_changed = true;
        }
    }
    if (bake_changed && m->bake_dir) {
        int swapped = 0;
        cu_error e = {0};
        if (cu_clouds_manifest_refresh(m, m->bake_dir, &swapped, &e)) {
            CU_WARN("RELOAD", "%s: %s (keeping the views shown)", m->bake_dir, e.msg);
        } else if (swapped > 0) {
            m->stats.files_swapped += (uint64_t)swapped;
            CU_INFO("RELOAD", "%s: %d view(s) re-read", m->bake_dir, swapped);
            CU_EVENT(CU_EV_RELOAD, CU_EVF_STR("file", m->bake_dir), CU_EVF_INT("views", swapped));
            applied++;
        }
        cu_clouds_manifest_watch_subdirs(m, m->bake_dir, &e);
    }
    return applied;
}

cu_clouds_stats cu_clouds_query_stats(const cu_clouds *m) { return m ? m->stats : (cu_clouds_stats){0}; }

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
