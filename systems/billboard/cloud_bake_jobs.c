/* cloud_bake_jobs.c — the bakes of the view cache: the bake jobs (engine/jobs), their delivery,
 * and the bake-dispatch system that submits them (phase CU_ON_BAKE_DISPATCH).
 *
 * A set is prepared by one job (voxelise + light), then each view is one job; with progressive
 * bakes a preview job (a coarse volume and the front views at low resolution) goes first. Workers
 * write only their job's data (image, status); done()/drop() run in cu_jobs_dowork on the main
 * thread, where the image becomes a texture and the set's state advances. A job carries its
 * set's uid and generation: a result of an older generation, or of a set a reload removed, is
 * dropped and counted, never shown.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "billboard/billboard_internal.h"
#include "plan/plan.h"
#include "core/image.h"
#include "core/util.h"

typedef struct bake_job {
    cu_clouds *m;
    int set;        /* index into m->sets at submit (a hint: a reload may move or remove the set) */
    uint32_t uid;   /* the set's uid: what delivery looks it up by */
    char cloud[CU_NAME_MAX]; /* its name, for the events of a set removed meanwhile */
    int slot;       /* -1: prepare; -2: preview; -3: relight; 0..n-1 ring; n under; n+1 transmittance */
    bool relit;     /* a view of a new light field for a slot already shown (cross-fades in) */
    bool relight_work; /* counted in m->relight_inflight until delivered */
    cu_v3 lit;      /* the sun direction of its light (views: cv's; prepare, relight: j->sun's) */
    uint32_t gen;   /* the set's generation at submit: a result of an older one is dropped */
    double t_submit;
    double run_s;   /* worker: the wall seconds run() took (read at delivery) */
    /* worker inputs (copied at submit) */
    cu_cloud_desc desc; /* deep copy (prepare, preview): an edit may replace the set's meanwhile */
    bool has_desc;
    cu_bake_settings s;
    cu_sun sun;
    int threads;
    bool generic_loop;
    cu_clouds_gpu gpu;     /* layer_prepare runs here (docs/sky_scale.md §1: encoding off the main thread) */
    cu_cloud_volume *cv;   /* the set's volume (view jobs; kept alive by cv_users / retired) */
    cu_bake_view view;
    cu_bake_shadow_map sm;
    int pslots[3], pcount; /* preview: ring slots and their cameras */
    cu_bake_view pview[3];
    /* worker outputs */
    cu_cloud_volume *cv_out;
    cu_image img;
    cu_image pimg[3];
    void *prep, *pprep[3]; /* gpu.layer_prepare of img / pimg (NULL: none) */
    char *file;            /* a bake folder's PNG to decode instead of a view to cast (cu_clouds_load_submit) */
    uint64_t file_sig;
} bake_job;

uint64_t cu_clouds_set_key(const cu_clouds *m, const cu_view_set *vs) {
    return m->key_base | (uint64_t)(vs->gen & 0xfffu) << 20 | (uint64_t)(vs->uid & 0xfffffu);
}

/* The set a job was submitted for, NULL when a reload removed it. */
static cu_view_set *job_set(cu_clouds *m, const bake_job *j) {
    if (j->set >= 0 && j->set < m->set_count && m->sets[j->set].uid == j->uid) return &m->sets[j->set];
    for (int i = 0; i < m->set_count; i++)
        if (m->sets[i].uid == j->uid) return &m->sets[i];
    return NULL;
}

static cu_status job_body(cu_job_ctx *ctx, bake_job *j);

static cu_status job_run(cu_job_ctx *ctx, void *data) {
    bake_job *j = data;
    double t0 = cu_wall_seconds();
    cu_status st = job_body(ctx, j);
    j->run_s = cu_wall_seconds() - t0;
    return st;
}

static cu_status job_body(cu_job_ctx *ctx, bake_job *j) {
    if (j->file) { /* a bake folder's view: decoded, its layer prepared (docs/sky_scale.md §3) */
        cu_status st = cu_image_read_png(&j->img, j->file, &ctx->err);
        if (!st && j->gpu.layer_prepare && !cu_job_cancelled(ctx)) j->prep = j->gpu.layer_prepare(j->gpu.user, &j->img);
        return st;
    }
    if (j->slot == -2) {
        /* the preview: a coarse volume and the front views at low resolution, one job, so it
         * arrives long before the full-resolution prepare step is through */
        cu_cloud_volume cv = {0};
        cu_status st = cu_cloud_volume_load(&cv, &j->desc, &j->s, &j->sun, j->threads, j->generic_loop, NULL, &ctx->err);
        for (int i = 0; i < j->pcount && !st; i++) {
            if (cu_job_cancelled(ctx)) { st = CU_EXIT_IO; break; }
            st = cu_volume_render(&cv.volume, &j->pview[i].camera, cv.irradiance, j->threads, &j->pimg[i], NULL, &ctx->err);
        }
        cu_cloud_volume_unload(&cv);
        for (int i = 0; i < j->pcount && !st && j->gpu.layer_prepare; i++)
            j->pprep[i] = j->gpu.layer_prepare(j->gpu.user, &j->pimg[i]);
        return st;
    }
    if (j->slot == -3) {
        /* a new sun: a new light field for the kept voxel grid (docs/time_of_day.md) */
        j->cv_out = calloc(1, sizeof *j->cv_out);
        if (!j->cv_out) {
            cu_error_set(&ctx->err, CU_EXIT_IO, "CLOUDS: out of memory");
            return CU_EXIT_IO;
        }
        return cu_cloud_volume_relight(j->cv_out, j->cv, &j->desc, &j->s, &j->sun, j->threads, j->generic_loop, NULL, &ctx->err);
    }
    if (j->slot < 0) {
        j->cv_out = calloc(1, sizeof *j->cv_out);
        if (!j->cv_out) {
            cu_error_set(&ctx->err, CU_EXIT_IO, "CLOUDS: out of memory");
            return CU_EXIT_IO;
        }
        return cu_cloud_volume_load(j->cv_out, &j->desc, &j->s, &j->sun, j->threads, j->generic_loop, NULL,
                                    &ctx->err);
    }
    if (cu_job_cancelled(ctx)) return CU_EXIT_IO;
    if (j->slot == j->s.views + 1)
        return cu_volume_render_transmittance(&j->cv->volume, cu_v3_make(0, 0, 0), j->sm.right_obj, j->sm.up_obj,
                                              j->sm.dir_obj, j->sm.size, j->sm.resolution, j->threads, &j->img,
                                              &ctx->err);
    cu_status st = cu_bake_view_render(j->cv, &j->view, j->threads, &j->img, NULL, &ctx->err); /* maybe reduced by the plan */
    if (!st && j->gpu.layer_prepare && !cu_job_cancelled(ctx)) j->prep = j->gpu.layer_prepare(j->gpu.user, &j->img);
    return st;
}

static void job_free(bake_job *j) {
    if (j->relight_work) j->m->relight_inflight--;
    if (j->relight_work && j->slot < 0) j->m->relight_fields--;
    if (j->cv_out) cu_clouds_volume_free(j->cv_out);
    cu_image_free(&j->img);
    for (int i = 0; i < 3; i++) cu_image_free(&j->pimg[i]);
    if (j->gpu.layer_prepared_free) {
        if (j->prep) j->gpu.layer_prepared_free(j->gpu.user, j->prep);
        for (int i = 0; i < 3; i++)
            if (j->pprep[i]) j->gpu.layer_prepared_free(j->gpu.user, j->pprep[i]);
    }
    if (j->has_desc) cu_reflect_free(&cu_type_cloud, &j->desc);
    free(j->file);
    free(j);
}

static const char *job_kind(const bake_job *j) {
    if (j->file) return "load";
    if (j->slot == -3) return "relight";
    if (j->slot == -2) return "preview";
    if (j->slot == -1) return "prepare";
    return "view";
}

/* The volume's memory given back on a worker: run() frees it; drop() (cancelled, or at shutdown)
 * frees it when run() did not. Before every bake (it takes a few ms), so memory never piles up
 * behind a queue of relights. */
typedef struct volume_free_job { cu_cloud_volume *cv; bool freed; } volume_free_job;

static cu_status volume_free_run(cu_job_ctx *ctx, void *data) {
    (void)ctx;
    volume_free_job *f = data;
    cu_cloud_volume_unload(f->cv);
    free(f->cv);
    f->freed = true;
    return 0;
}

static void volume_free_drop(cu_job job, void *data) {
    (void)job;
    volume_free_job *f = data;
    if (!f->freed) {
        cu_cloud_volume_unload(f->cv);
        free(f->cv);
    }
    free(f);
}

static void volume_free_done(cu_job job, cu_job_state state, void *data, const cu_error *err) {
    (void)state;
    (void)err;
    volume_free_drop(job, data);
}

void cu_clouds_volume_free(cu_cloud_volume *cv) {
    if (!cv) return;
    volume_free_job *f = cu_jobs_valid() ? malloc(sizeof *f) : NULL;
    if (f) {
        *f = (volume_free_job){cv, false};
        if (cu_jobs_submit(&(cu_job_desc){.run = volume_free_run, .done = volume_free_done, .drop = volume_free_drop,
                                           .data = f, .priority = 1 << 30, .name = "cloud_volume_free"}).id)
            return;
        free(f);
    }
    cu_cloud_volume_unload(cv);
    free(cv);
}

/* A volume of an older generation that jobs still read: freed when the last of them is delivered. */
static void retired_release(cu_clouds *m, cu_cloud_volume *cv) {
    for (int i = 0; i < m->retired_count; i++) {
        if (m->retired[i].cv != cv) continue;
        if (--m->retired[i].refs <= 0) {
            cu_clouds_volume_free(cv);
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
static void relight_pass(cu_clouds *m);

/* A delivered job no longer reads its volume: the set's current one, or a retired one (a relight
 * replaced it, or an edit) freed with its last reader. */
static void release_cv(cu_clouds *m, cu_view_set *vs, const bake_job *j) {
    if (!j->cv) return;
    if (j->cv == vs->cv) vs->cv_users--;
    else retired_release(m, j->cv);
}

/* Store img into slot k at a level (1 preview, 2 full): the texture is swapped in here, on the
 * main thread, so it shows from the next frame on. */
static void slot_store_level(cu_clouds *m, cu_view_set *vs, int k, cu_image *img, int level, void **prep) {
    cu_clouds_slot_store_prepared(m, vs, k, img, *prep);
    *prep = NULL;
    vs->slots[k].level = level;
    if (level < 2) m->stats.previews++;
    else m->stats.fulls++;
    cu_clouds_set_refresh(vs);
    cu_clouds_plan_refresh(m, vs); /* with a plan the set is full once its planned products are */
    CU_EVENT(CU_EV_TEXTURE_SWAPPED, CU_EVF_STR("cloud", vs->desc.name), CU_EVF_INT("slot", k),
             CU_EVF_STR("level", level < 2 ? "preview" : "full"), CU_EVF_INT("generation", vs->gen),
             CU_EVF_STR("state", vs->state == CU_VIEWS_FULL ? "full" : "preview"));
}

static bool stale_light(const cu_clouds *m, const cu_view_set *vs, int k, cu_v3 sun);

/* Free the volume once nothing in flight can read it (its light only, while slots still wait to
 * be relit through it: docs/time_of_day.md). */
static void maybe_unload(cu_clouds *m, cu_view_set *vs) {
    if (vs->inflight > 0 || !vs->cv) return;
    bool all = true;
    for (int k = 0; k < vs->n + 2; k++) {
        const cu_view_slot *sl = &vs->slots[k];
        if (sl->state == SLOT_EMPTY || sl->state == SLOT_QUEUED || sl->busy || (sl->state == SLOT_READY && sl->level < 2))
            all = false;
    }
    if (!all && vs->prep == PREP_READY) return;
    if (all && vs->prep == PREP_READY && vs->cv_lit) {
        /* while some slot's lighting is off, the light field stays: the next views are cast through
         * it (freed at once, a relight that took longer than the sun needs to move the relight
         * angle was never used, and the set relit for ever without casting a view) */
        cu_v3 sun = m->aim;
        for (int k = 0; k < vs->n + 2; k++)
            if (stale_light(m, vs, k, sun)) return;
    }
    if (all && vs->prep == PREP_READY) {
        /* every view is baked: the light goes, the grid stays for a new sun (docs/time_of_day.md) */
        cu_cloud_volume_unlight(vs->cv);
        vs->cv_lit = false;
        return;
    }
    cu_clouds_volume_free(vs->cv);
    vs->cv = NULL;
    vs->cv_lit = false;
    if (vs->prep == PREP_READY && !all) vs->prep = PREP_NONE;
}

/* The entity the dispatch last baked set vs for, with its Cloud, or NULL. */
static const cu_cloud_c *dispatch_cloud(cu_clouds *m, const cu_view_set *vs, cu_entity *e) {
    e->id = vs->dispatch_entity;
    return e->id && cu_entity_alive(m->world, *e) ? cu_get(m->world, *e, m->c.cloud) : NULL;
}

/* A relight job delivered: its light field replaces the set's (the old one is retired while view
 * jobs still read it); view jobs still queued for an older light are superseded (cancelled and
 * submitted again for this one), then the views go out. */
static void relight_done(cu_clouds *m, cu_view_set *vs, bake_job *j) {
    cu_clouds_retire_volume(m, vs);
    vs->cv = j->cv_out;
    j->cv_out = NULL;
    vs->cv_lit = true;
    vs->cv_sun = j->lit;
    m->stats.relights++;
    m->stats.relight_s += j->run_s;
    for (int k = 0; k < vs->n + 2; k++) {
        cu_view_slot *sl = &vs->slots[k];
        if (sl->busy && sl->job.id && cu_jobs_state(sl->job) == CU_JOB_PENDING && cu_jobs_cancel(sl->job))
            m->stats.superseded++; /* its drop frees the slot for the dispatch below */
    }
}

static void job_done(cu_job job, cu_job_state state, void *data, const cu_error *err) {
    (void)job;
    bake_job *j = data;
    cu_clouds *m = j->m;
    if (deliver_stale(m, j, "stale")) return;
    cu_view_set *vs = &m->sets[j->set];
    vs->inflight--;
    release_cv(m, vs, j);
    m->jobs_moved++;
    CU_EVENT(CU_EV_BAKE_DONE, CU_EVF_STR("cloud", vs->desc.name), CU_EVF_STR("job", job_kind(j)),
             CU_EVF_INT("slot", j->slot), CU_EVF_INT("generation", j->gen),
             CU_EVF_BOOL("ok", state == CU_JOB_DONE), CU_EVF_NUM("ms", 1000 * (cu_wall_seconds() - j->t_submit)),
             CU_EVF_NUM("run_ms", 1000 * j->run_s));
    if (j->slot == -3) {
        vs->relight = 0;
        if (state == CU_JOB_DONE && !m->destroying) {
            relight_done(m, vs, j);
            cu_entity de;
            const cu_cloud_c *dc = dispatch_cloud(m, vs, &de);
            if (dc && !m->d.no_bake && cu_jobs_valid()) dispatch_set(m, j->set, dc, de);
        } else if (state != CU_JOB_DONE) {
            CU_WARN("CLOUDS", "cloud '%s': relight failed: %s", vs->desc.name, err && err->msg[0] ? err->msg : "?");
        }
    } else if (j->slot == -2) {
        vs->preview = 2;
        if (state == CU_JOB_DONE && !m->destroying) {
            for (int i = 0; i < j->pcount; i++) {
                cu_view_slot *sl = &vs->slots[j->pslots[i]];
                if (sl->state == SLOT_READY && sl->level >= 2) continue; /* full came first */
                bool busy = sl->busy;
                slot_store_level(m, vs, j->pslots[i], &j->pimg[i], 1, &j->pprep[i]);
                sl->busy = busy;
                sl->lit = j->lit;
            }
        } else if (state != CU_JOB_DONE) {
            CU_WARN("CLOUDS", "cloud '%s': preview failed: %s", vs->desc.name, err && err->msg[0] ? err->msg : "?");
        }
    } else if (j->slot < 0) {
        if (state == CU_JOB_DONE && !m->destroying) {
            vs->cv = j->cv_out;
            j->cv_out = NULL;
            vs->cv_lit = true;
            vs->cv_sun = j->lit;
            m->stats.voxelisations++;
            vs->radius = vs->cv->radius;
            if (vs->slots[vs->n + 1].state != SLOT_READY) /* else: the shown map's until a new one comes */
                cu_bake_shadow_map_place(&vs->desc, vs->cv->radius, vs->cv->sun_world, cu_clouds_plan_trans_res(m, vs), &vs->sm);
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
    } else if (j->file) {
        cu_view_slot *sl = &vs->slots[j->slot];
        sl->busy = false;
        sl->loading = false;
        sl->job = (cu_job){0};
        if (sl->state == SLOT_QUEUED) sl->state = SLOT_EMPTY; /* stored now, or left to the bake */
        if (state == CU_JOB_DONE && !m->destroying) {
            cu_clouds_slot_store_prepared(m, vs, j->slot, &j->img, j->prep);
            j->prep = NULL;
            sl->file_sig = j->file_sig;
            m->stats.views_loaded++;
            CU_EVENT(CU_EV_TEXTURE_SWAPPED, CU_EVF_STR("cloud", vs->desc.name), CU_EVF_INT("slot", j->slot),
                     CU_EVF_STR("level", "full"), CU_EVF_STR("file", j->file), CU_EVF_INT("generation", vs->gen),
                     CU_EVF_STR("state", vs->state == CU_VIEWS_FULL ? "full" : "preview"));
        } else if (state != CU_JOB_DONE) {
            CU_WARN("CLOUDS", "cloud '%s': %s; the view is baked", vs->desc.name,
                    err && err->msg[0] ? err->msg : "a bake folder's file cannot be read");
        }
    } else if (state == CU_JOB_DONE && !m->destroying) {
        cu_view_slot *sl = &vs->slots[j->slot];
        sl->busy = false;
        sl->job = (cu_job){0};
        if (j->slot == vs->n + 1) vs->sm = j->sm; /* the map and its placement change together */
        if (j->relit && sl->state == SLOT_READY && sl->level >= 2) {
            if (vs->relight_open && cu_v3_dot(j->lit, vs->relight_sun) > 1 - 1e-12 && m->spin_ok >= 3 &&
                vs->t_relight >= m->spin_since) {
                /* the first relit view of the last relight: its latency (the lead) */
                double L = m->time - vs->t_relight;
                m->lead_lat = m->lead_lat_n++ ? m->lead_lat + 0.2 * (L - m->lead_lat) : L;
                vs->relight_open = false;
            }
            cu_clouds_slot_store_relit_prepared(m, vs, j->slot, &j->img, j->lit, j->prep);
            j->prep = NULL;
            m->stats.relit_views++;
            cu_clouds_set_refresh(vs);
        } else {
            slot_store_level(m, vs, j->slot, &j->img, 2, &j->prep);
            sl->lit = j->lit;
        }
    } else {
        vs->slots[j->slot].busy = false;
        vs->slots[j->slot].job = (cu_job){0};
        if (vs->slots[j->slot].state != SLOT_READY) vs->slots[j->slot].state = SLOT_FAILED;
        else vs->slots[j->slot].level = 2; /* keep the preview, bake no further */
        CU_ERROR("CLOUDS", "cloud '%s': view %d failed: %s", vs->desc.name, j->slot, err && err->msg[0] ? err->msg : "?");
    }
    cu_clouds_set_refresh(vs);
    maybe_unload(m, vs);
    bool rw = j->relight_work;
    if (rw && state == CU_JOB_DONE && j->run_s > 0) /* what a relight item costs (the pipeline's depth) */
        m->job_s = m->job_s > 0 ? m->job_s + 0.2 * (j->run_s - m->job_s) : j->run_s;
    job_free(j);
    if (rw) relight_pass(m); /* keep the relight pipeline full (not a frame later) */
}

static void job_drop(cu_job job, void *data) {
    (void)job;
    bake_job *j = data;
    if (deliver_stale(j->m, j, "cancelled")) return;
    cu_view_set *vs = &j->m->sets[j->set];
    vs->inflight--;
    release_cv(j->m, vs, j);
    j->m->jobs_moved++;
    CU_EVENT(CU_EV_BAKE_CANCELLED, CU_EVF_STR("cloud", vs->desc.name), CU_EVF_STR("job", job_kind(j)),
             CU_EVF_INT("slot", j->slot), CU_EVF_INT("generation", j->gen), CU_EVF_STR("why", "cancelled"));
    if (j->slot == -3) vs->relight = 0;
    else if (j->slot == -2) vs->preview = 0;
    else if (j->slot < 0) vs->prep = PREP_NONE;
    else {
        vs->slots[j->slot].busy = false;
        vs->slots[j->slot].loading = false;
        vs->slots[j->slot].job = (cu_job){0};
        if (vs->slots[j->slot].state == SLOT_QUEUED) vs->slots[j->slot].state = SLOT_EMPTY;
    }
    maybe_unload(j->m, vs);
    job_free(j);
}

#define CU_PREVIEW_PHOTONS 10000

static int preview_res(const cu_clouds *m) { return m->d.preview_resolution > 0 ? m->d.preview_resolution : 64; }

/* A job for slot `slot` of set `set` as the set is now (its identity, generation, settings, sun);
 * NULL when out of memory. */
static bake_job *job_new(cu_clouds *m, int set, int slot) {
    const cu_view_set *vs = &m->sets[set];
    bake_job *j = calloc(1, sizeof *j);
    if (!j) return NULL;
    j->m = m;
    j->set = set;
    j->uid = vs->uid;
    snprintf(j->cloud, sizeof j->cloud, "%s", vs->desc.name);
    j->slot = slot;
    j->gen = vs->gen;
    j->t_submit = cu_wall_seconds();
    j->s = vs->s;
    j->sun = vs->sun;
    return j;
}

static bool submit(cu_clouds *m, int set, int slot, int priority) {
    cu_view_set *vs = &m->sets[set];
    bake_job *j = job_new(m, set, slot);
    if (!j) return false;
    j->threads = m->d.bake_threads > 0 ? m->d.bake_threads : 1;
    j->generic_loop = m->d.generic_loop;
    if (slot == -2 || (slot >= 0 && slot <= vs->n)) j->gpu = m->d.gpu; /* drawn layers: prepared on the worker */
    /* relight work (docs/time_of_day.md) is what a moving sun waits for: it takes every core
     * unless bake_threads says otherwise (the same bytes for any count) */
    if (m->d.bake_threads <= 0 && (slot == -3 || (slot >= 0 && vs->slots[slot].state == SLOT_READY && vs->slots[slot].level >= 2)))
        j->threads = cu_cpu_count();
    if (slot < 0) {
        if (!cu_reflect_copy(&cu_type_cloud, &j->desc, &vs->desc)) {
            free(j);
            return false;
        }
        j->has_desc = true;
        /* a new light field is made for the true sun, a relight for the aim: the sun of the time
         * its views will be drawn (docs/time_of_day.md §4) */
        cu_v3 ls = m->aiming && (slot == -3 || vs->ready_ring > 0) ? m->aim : m->sun;
        j->sun.direction[0] = ls.x;
        j->sun.direction[1] = ls.y;
        j->sun.direction[2] = ls.z;
        j->lit = cu_v3_norm(ls);
        if (slot == -3) j->cv = vs->cv; /* the relight reads its grid */
    } else {
        j->cv = vs->cv;
        j->lit = vs->cv_sun;
        j->relit = vs->slots[slot].state == SLOT_READY && vs->slots[slot].level >= 2;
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
        cu_bake_view_reduce(&j->view, cu_clouds_plan_view_res(m, vs)); /* the plan's resolution */
    } else if (slot == vs->n) {
        cu_error e = {0};
        if (cu_bake_under_view(&vs->desc, vs->radius, vs->s.resolution, &j->view, &e)) {
            CU_WARN("CLOUDS", "cloud '%s': no under view: %s", vs->desc.name, e.msg);
            free(j);
            vs->slots[slot].state = SLOT_FAILED;
            return false;
        }
        cu_bake_view_reduce(&j->view, cu_clouds_plan_view_res(m, vs)); /* the plan's resolution */
    } else if (slot == vs->n + 1) {
        /* placed for the sun of the light it is cast through; it replaces vs->sm with the map */
        cu_bake_shadow_map_place(&vs->desc, vs->radius, vs->cv->sun_world, cu_clouds_plan_trans_res(m, vs), &j->sm);
    }
    cu_job h = cu_jobs_submit(&(cu_job_desc){.run = job_run, .done = job_done, .drop = job_drop, .data = j,
                                             .priority = priority, .key = cu_clouds_set_key(m, vs),
                                             .name = slot == -3 ? "cloud_relight" : slot == -2 ? "cloud_preview"
                                                     : slot < 0 ? "cloud_prepare" : "cloud_view"});
    if (!h.id) {
        job_free(j);
        return false;
    }
    vs->inflight++;
    if (j->cv) vs->cv_users++;
    m->jobs_moved++;
    if (slot == -3 || j->relit || (slot == -1 && vs->ready_ring > 0)) {
        j->relight_work = true; /* counted by the relight scheduler */
        m->relight_inflight++;
        if (slot < 0) m->relight_fields++;
    }

    if (slot == -3) {
        vs->relight = 1;
        vs->relight_sun = j->lit;
        /* the time between two relights of a set, while the sun turns steadily (the lead) */
        if (vs->t_relight > 0 && m->spin_ok >= 3 && vs->t_relight >= m->spin_since) {
            double T = m->time - vs->t_relight;
            m->lead_period = m->lead_period_n++ ? m->lead_period + 0.2 * (T - m->lead_period) : T;
        }
        if (m->t_relight_any > 0 && m->spin_ok >= 3 && m->t_relight_any >= m->spin_since) {
            double g = m->time - m->t_relight_any;
            m->lead_gap = m->lead_gap_n++ ? m->lead_gap + 0.2 * (g - m->lead_gap) : g;
        }
        m->t_relight_any = m->time;
        vs->t_relight = m->time;
        vs->relight_open = true;
    } else if (slot == -2) vs->preview = 1;
    else if (slot < 0) vs->prep = PREP_QUEUED;
    else {
        vs->slots[slot].busy = true;
        vs->slots[slot].busy_lit = j->lit;
        vs->slots[slot].job = h;
        if (vs->slots[slot].state == SLOT_EMPTY) vs->slots[slot].state = SLOT_QUEUED;
    }
    CU_EVENT(CU_EV_BAKE_QUEUED, CU_EVF_STR("cloud", vs->desc.name), CU_EVF_STR("job", job_kind(j)),
             CU_EVF_INT("slot", slot), CU_EVF_INT("generation", vs->gen), CU_EVF_INT("priority", priority),
             CU_EVF_INT("resolution", slot >= 0 && slot <= vs->n ? cu_bake_view_resolution(&j->view) /* the plan's */
                                      : slot == vs->n + 1 ? j->sm.resolution : j->s.resolution));
    return true;
}

bool cu_clouds_load_submit(cu_clouds *m, int si, int k, const char *path, uint64_t sig) {
    cu_view_set *vs = &m->sets[si];
    if (k < 0 || k >= vs->n + 2 || vs->slots[k].busy || !cu_jobs_valid()) return false;
    bake_job *j = job_new(m, si, k);
    size_t len = strlen(path) + 1;
    if (!j || !(j->file = malloc(len))) {
        free(j);
        return false;
    }
    memcpy(j->file, path, len);
    j->file_sig = sig;
    j->lit = cu_v3_norm(cu_v3_from(vs->sun.direction));
    if (k <= vs->n) j->gpu = m->d.gpu; /* drawn layers: prepared on the worker */
    cu_job h = cu_jobs_submit(&(cu_job_desc){.run = job_run, .done = job_done, .drop = job_drop, .data = j,
                                             .priority = 4000, .key = cu_clouds_set_key(m, vs), .name = "cloud_load"});
    if (!h.id) {
        job_free(j);
        return false;
    }
    vs->inflight++;
    m->jobs_moved++;
    cu_view_slot *sl = &vs->slots[k];
    sl->busy = true;
    sl->loading = true;
    sl->job = h;
    if (sl->state == SLOT_EMPTY) sl->state = SLOT_QUEUED;
    CU_EVENT(CU_EV_BAKE_QUEUED, CU_EVF_STR("cloud", vs->desc.name), CU_EVF_STR("job", "load"), CU_EVF_INT("slot", k),
             CU_EVF_INT("generation", vs->gen), CU_EVF_INT("priority", 4000), CU_EVF_STR("file", path));
    return true;
}

/* ---- the sun's motion (docs/time_of_day.md §4) -------------------------------------------------
 * The sun set for a progress of dt > 0 is a sample at the module time after it: the angle from the
 * last sample over the module time between them is the sun's angular velocity (about the axis of the two), smoothed
 * over about a quarter of a second. A step of more than CU_CLOUDS_SUN_JUMP degrees is a jump (no
 * prediction until the motion is steady again: 3 samples), and so is a sun not set for
 * SUN_STILL_S. The aim is the true sun turned on by rate × lead. */
#define SUN_STILL_S 0.5
#define SUN_SMOOTH_S 0.25

static void sun_sample(cu_clouds *m, cu_v3 u) {
    double dt = m->time - m->sun_t;
    if (!m->sun_sampled) {
        m->sun_sampled = true;
    } else if (dt > 0) {
        double c = cu_v3_dot(m->sun_prev, u), ang = acos(fmax(-1.0, fmin(1.0, c)));
        cu_v3 ax = cu_v3_cross(m->sun_prev, u);
        double al = cu_v3_len(ax), rate = ang / dt;
        if (ang > CU_CLOUDS_SUN_JUMP * CU_DEG || dt > SUN_STILL_S || !isfinite(rate)) {
            m->spin_ok = 0; /* a jump: the next relight is for the true sun */
            m->spin_rate = 0;
        } else {
            double a = fmin(1.0, dt / SUN_SMOOTH_S);
            if (m->spin_ok == 0) {
                m->spin_rate = rate;
                if (al > 1e-12) m->spin_axis = cu_v3_scale(ax, 1.0 / al);
            } else {
                m->spin_rate += a * (rate - m->spin_rate);
                if (al > 1e-12) m->spin_axis = cu_v3_norm(cu_v3_add(m->spin_axis, cu_v3_scale(cu_v3_sub(cu_v3_scale(ax, 1.0 / al), m->spin_axis), a)));
            }
            if (++m->spin_ok == 3) m->spin_since = m->time;
        }
    }
    m->sun_prev = u;
    m->sun_t = m->time;
}

/* Seconds the relights aim ahead: the desc's, or the measured latency + half the period. */
static double relight_lead(const cu_clouds *m) {
    double lead = m->d.relight_lead;
    if (lead < 0) return 0;
    if (lead == 0) {
        double period = m->lead_period;
        if (!m->lead_period_n) { /* no set relit twice yet: a round of every drawn set */
            int drawn = 0;
            for (int i = 0; i < m->set_count; i++) drawn += m->sets[i].seen_frame == m->frame && m->sets[i].state != CU_VIEWS_PENDING;
            period = m->lead_gap_n ? m->lead_gap * drawn : 0;
        }
        lead = m->lead_lat_n && period > 0 ? m->lead_lat + 0.5 * period : 0;
    }
    return fmin(lead, CU_CLOUDS_LEAD_MAX_S);
}

static cu_v3 rotate_about(cu_v3 v, cu_v3 k, double a) { /* Rodrigues, k unit */
    double c = cos(a), s = sin(a);
    return cu_v3_add(cu_v3_add(cu_v3_scale(v, c), cu_v3_scale(cu_v3_cross(k, v), s)),
                     cu_v3_scale(k, cu_v3_dot(k, v) * (1 - c)));
}

static void aim_update(cu_clouds *m) {
    cu_v3 s = cu_v3_norm(m->sun);
    double lead = relight_lead(m), rate = m->spin_rate;
    m->aiming = !(m->spin_ok < 3 || !(rate > 0) || rate > CU_CLOUDS_SUN_FAST * CU_DEG || !(lead > 0));
    if (!m->aiming) {
        m->aim = s;
        return;
    }
    double a = fmin(rate * lead, CU_CLOUDS_LEAD_MAX_DEG * CU_DEG);
    m->aim = cu_v3_norm(rotate_about(s, m->spin_axis, a));
}

/* Whether slot k still needs its full-resolution bake. */
static bool needs_full(const cu_view_slot *sl) {
    return !sl->busy && (sl->state == SLOT_EMPTY || (sl->state == SLOT_READY && sl->level < 2));
}

/* Slot k is shown and lit for a sun more than the relight angle from the true one. */
static bool stale_light(const cu_clouds *m, const cu_view_set *vs, int k, cu_v3 sun) {
    const cu_view_slot *sl = &vs->slots[k];
    return sl->state == SLOT_READY && sl->level >= 2 && cu_v3_dot(sl->lit, sun) < m->relight_cos &&
           cu_clouds_slot_planned(m, vs, k);
}

/* ... and can be relit now (no job in flight for it, not cross-fading). */
static bool needs_relight(const cu_clouds *m, const cu_view_set *vs, int k, cu_v3 sun) {
    return !vs->slots[k].busy && !vs->slots[k].fading && stale_light(m, vs, k, sun);
}

/* Whether another light field may be queued: at most threads + 1 relight (and prepare) jobs, however
 * deep the pipeline of views is (a relight is the long item: queued ones cannot follow the lag,
 * and the set whose field just arrived would be relit again before the others). */
static bool fields_free(const cu_clouds *m) { return m->relight_fields < cu_jobs_threads() + 1; }

/* The angle in degrees between two unit vectors. */
static double angle_between(cu_v3 a, cu_v3 b) { return acos(fmax(-1.0, fmin(1.0, cu_v3_dot(a, b)))) / CU_DEG; }

/* Time of day (docs/time_of_day.md): what set vs would relight next, and how much it matters.
 * Its next item: a drawn layer (what the entity's Blend draws) whose lighting is off, cast through
 * the newest light field when that is nearer the sun than the layer's own by half the relight
 * angle or more; else a relight job (a light field for the true sun from the kept grid) when its
 * light field is more than the relight angle off and none is in flight; else, the same way as the
 * drawn layers, the under view and the transmittance map, then the ring by angular distance from
 * the front (so a relight and the views of the previous one overlap). *slot = -3 (relight), a slot, or -4 (nothing to submit now).
 * The score: the lag (degrees) of its worst stale drawn layer (a quarter of its worst stale slot's
 * when none is drawn), times 1 + 0.005·its angular size (100·radius/distance, at most 99: at most
 * ×1.5) for a visible cloud, 1 for a culled one (whose drawn layers are none: a quarter of its lag;
 * with 0.1, a tenth of that, a cloud out of view for a while came into view 50° behind: play_day
 * at 60 s): the scheduler takes the largest, so the lag
 * decides and near and large clouds go first among those that lag alike (by size alone a large
 * near cloud, relit again and again, starved the small far ones; with 1 + 0.05·size, at most ×6,
 * a sun moving 3°/s relit the nearest cloud every second and left others 20° behind:
 * docs/time_of_day.md §5). */
static double relight_next(const cu_clouds *m, int si, int *slot) {
    const cu_view_set *vs = &m->sets[si];
    *slot = -4;
    cu_entity e = {vs->dispatch_entity};
    if (!e.id || vs->seen_frame != m->frame || vs->prep == PREP_FAILED || !vs->slots) return 0;
    const cu_cloud_c *c = cu_entity_alive(m->world, e) ? cu_get(m->world, e, m->c.cloud) : NULL;
    const cu_blend_c *b = c ? cu_get(m->world, e, m->c.blend) : NULL;
    if (!c) return 0;
    cu_v3 sun = m->aim; /* the true sun moved on by the lead (docs/time_of_day.md §4) */
    bool shown = b && b->visible;
    int drawn[5], nd = 0;
    if (shown) {
        for (int k = 0; k < 3; k++)
            if (b->weight[k] > 0 && b->view[k] >= 0 && b->view[k] < vs->n) drawn[nd++] = b->view[k];
        if (b->under_weight > 0) drawn[nd++] = vs->n;
        int sk = cu_clouds_shadow_slot(m, vs);
        if (sk >= 0) drawn[nd++] = sk;
    }
    double lag_drawn = 0, lag_any = 0;
    for (int k = 0; k < vs->n + 2; k++) {
        if (!stale_light(m, vs, k, sun)) continue;
        /* a slot whose relit view is on the way counts with that view's light (else the set
         * whose field just arrived, its drawn views in flight, looked the most behind and was
         * relit again before every other) */
        const cu_view_slot *sl = &vs->slots[k];
        cu_v3 eff = sl->busy ? sl->busy_lit : sl->lit;
        if (sl->busy && cu_v3_dot(eff, sun) >= m->relight_cos) continue;
        double a = angle_between(eff, sun);
        lag_any = fmax(lag_any, a);
        for (int q = 0; q < nd; q++)
            if (drawn[q] == k) lag_drawn = fmax(lag_drawn, a);
    }
    if (lag_any == 0) return 0;
    double dist = cu_v3_len(cu_v3_sub(cu_v3_from(c->center), m->eye));
    double size = dist > 0 ? fmin(99, 100 * c->radius / dist) : 99;
    double score = (lag_drawn > 0 ? lag_drawn : 0.25 * lag_any) * (shown ? 1 + 0.005 * size : 1.0);
    if (!vs->cv) { /* views from a bake folder: voxelise first (the prepare job lights for this sun) */
        if (vs->prep == PREP_NONE && fields_free(m)) *slot = -1;
        return score;
    }
    if (vs->prep != PREP_READY || vs->inflight >= m->inflight_cap) return score;
    double cv_off = vs->cv_lit ? angle_between(vs->cv_sun, sun) : 180, gain = 0.5 * acos(m->relight_cos) / CU_DEG;
#define RELIGHT_OK(k) (vs->cv_lit && needs_relight(m, vs, (k), sun) && angle_between(vs->slots[(k)].lit, sun) - cv_off >= gain)
    /* the drawn layers through the light field there is (when it brings them nearer), then the
     * next light field: with a sun that moves during a relight the newest field is always a little
     * off, and relighting first would never cast a view */
    for (int q = 0; q < nd; q++)
        if (RELIGHT_OK(drawn[q])) { *slot = drawn[q]; return score; }
    if ((!vs->cv_lit || cu_v3_dot(vs->cv_sun, sun) < m->relight_cos) && !vs->relight && fields_free(m)) {
        *slot = -3;
        return score;
    }
    if (!vs->cv_lit) return score;
    for (int k = vs->n; k < vs->n + 2; k++)
        if (RELIGHT_OK(k)) { *slot = k; return score; }
    double dx = m->eye.x - c->center[0], dz = m->eye.z - c->center[2];
    double phi = (dx == 0 && dz == 0) ? 0 : atan2(dz, dx) / CU_DEG;
    if (!isfinite(phi)) phi = 0;
    double f = phi / (360.0 / vs->n), bd = 1e300;
    for (int k = 0; k < vs->n; k++) {
        if (!RELIGHT_OK(k)) continue;
        double d = fmod(fabs(k - f), (double)vs->n);
        if (vs->n - d < d) d = vs->n - d;
        if (d < bd) { bd = d; *slot = k; }
    }
#undef RELIGHT_OK
    return score;
}

/* The relight scheduler: while fewer than threads + 1 relight jobs and relit views are in flight
 * (deeper when they are shorter than a frame), submit the next item of the set with the largest
 * score (relight_next). Jobs are submitted only when a worker is about to be free, so the choice
 * follows the lag as it grows (a queued job's priority could not). They all have one priority, so
 * the workers take them in the order chosen: with priorities by kind, a set's low-priority views
 * queued in a deep pipeline never ran, held its in-flight budget, and the set was never relit
 * again (play_day in the ASan build once measured 58° at 60 s with them). Runs after each dispatch and each relight
 * delivery. */
#define RELIGHT_PRIORITY 2300
static void relight_pass(cu_clouds *m) {
    if (m->d.no_bake || !cu_jobs_valid() || m->destroying) return;
    /* results are delivered once a frame: jobs shorter than a frame get a deeper pipeline, or the
     * workers would sit idle until the next frame (at most 8 per worker) */
    int per = 1;
    if (m->job_s > 0 && m->frame_dt > m->job_s) per = (int)fmin(8.0, ceil(m->frame_dt / m->job_s));
    int cap = cu_jobs_threads() * per + 1;
    for (int guard = 0; m->relight_inflight < cap && guard < 64; guard++) {
        int best = -1, bslot = -4;
        double bscore = 0;
        for (int i = 0; i < m->set_count; i++) {
            int slot;
            double sc = relight_next(m, i, &slot);
            if (slot != -4 && sc > bscore) { bscore = sc; best = i; bslot = slot; }
        }
        if (best < 0 || !submit(m, best, bslot, RELIGHT_PRIORITY)) break;
    }
}

/* Submit what set vs misses, nearest to the observer first. */
static void dispatch_set(cu_clouds *m, int si, const cu_cloud_c *c, cu_entity e) {
    cu_view_set *vs = &m->sets[si];
    vs->dispatch_entity = e.id;
    cu_clouds_plan_refresh(m, vs);
    if (vs->state == CU_VIEWS_FULL || vs->prep == PREP_FAILED) return;
    for (int k = 0; k < vs->n + 2; k++) /* its bake folder's files first: what they miss bakes after */
        if (vs->slots[k].loading) return;
    if (vs->preview == 0) {
        if (m->d.progressive && cu_clouds_plan_view_res(m, vs) > preview_res(m) && vs->ready_ring == 0 &&
            (cu_clouds_planned(m, si) & CU_PLAN_RING))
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
            if (b->weight[k] > 0 && v >= 0 && v < vs->n && needs_full(&vs->slots[v]) && cu_clouds_slot_planned(m, vs, v) &&
                submit(m, si, v, 2700 - k))
                budget--;
        }
        if (budget > 0 && b->under_weight > 0 && needs_full(&vs->slots[vs->n]) && cu_clouds_slot_planned(m, vs, vs->n) &&
            submit(m, si, vs->n, 2650))
            budget--;
        int sk = cu_clouds_shadow_slot(m, vs);
        if (budget > 0 && sk >= 0 && needs_full(&vs->slots[sk]) && cu_clouds_slot_planned(m, vs, sk) && submit(m, si, sk, 2640))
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
                if (needs_full(&vs->slots[k]) && cu_clouds_slot_planned(m, vs, k) && submit(m, si, k, 2500)) budget--;
            continue;
        }
        for (int rank = 0; budget > 0; rank++) {
            int best = -1;
            double bd = 1e300;
            for (int k = 0; k < vs->n; k++) {
                if (!needs_full(&vs->slots[k]) || !cu_clouds_slot_planned(m, vs, k)) continue;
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

/* Cross-fades whose time is up end (their old layer is released), drawn or not. */
static void end_fades(cu_clouds *m) {
    bool any = false;
    for (int i = 0; i < m->set_count; i++) {
        cu_view_set *vs = &m->sets[i];
        for (int k = 0; vs->slots && k <= vs->n && k < vs->n + 2; k++) {
            cu_view_slot *sl = &vs->slots[k];
            if (!sl->fading) continue;
            if (m->time - sl->fade_t0 >= m->fade_time) {
                cu_clouds_slot_fade_end(m, vs, k);
                m->dispatch_idle = false; /* the slot may be relit again */
            } else {
                any = true;
            }
        }
    }
    m->fades = any;
}

void cu_clouds_dispatch_run(cu_iter *it) {
    cu_clouds *m = it->user;
    bool can_bake = !m->d.no_bake && cu_jobs_valid() && !m->destroying;
    if (isfinite(it->dt) && it->dt > 0) {
        m->time += it->dt;
        m->frame_dt = m->frame_dt > 0 ? m->frame_dt + 0.1 * (fmin(it->dt, 1.0) - m->frame_dt) : fmin(it->dt, 1.0);
    }
    if (isfinite(it->dt) && it->dt > 0 && m->sun_set) { /* the sun set for this progress, at its time */
        m->sun_set = false;
        sun_sample(m, cu_v3_norm(m->sun));
        aim_update(m);
    } else if (m->spin_ok && m->time - m->sun_t > SUN_STILL_S) { /* not set for a while: the sun stands */
        m->spin_ok = 0;
        m->spin_rate = 0;
        aim_update(m);
        m->dispatch_idle = false;
    }
    if (m->fades) end_fades(m);
    uint64_t epoch = sets_epoch(m);
    int count = cu_component_count(it->world, m->c.views);
    if (m->dispatch_idle && epoch == m->dispatch_epoch && count == m->dispatch_count) return;
    m->frame++;
    while (cu_iter_next(it)) {
        const cu_cloud_c *c = cu_iter_column(it, 0);
        cu_cloud_views_c *v = cu_iter_column(it, 1);
        for (int i = 0; i < it->count; i++) {
            cu_view_set *vs = cu_clouds_set_of(m, v[i].set);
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
    if (can_bake) relight_pass(m);
    for (int i = 0; i < m->set_count && idle; i++)
        if (m->sets[i].seen_frame == m->frame && m->sets[i].inflight > 0) idle = false;
    m->dispatch_idle = idle;
    m->dispatch_epoch = sets_epoch(m);
    m->dispatch_count = count;
    if (idle) m->sun_idle = m->aim;
}

void cu_clouds_set_sun(cu_clouds *m, const double dir[3]) {
    if (!m || !dir) return;
    cu_v3 d = cu_v3_make(dir[0], dir[1], dir[2]);
    double n = cu_v3_len(d);
    if (!(n > 0) || !isfinite(n)) return;
    m->sun = d;
    m->sun_set = true; /* sampled by the next progress, at its module time */
    aim_update(m);
    /* the idle dispatch looks again once the aim has moved a quarter of the relight angle */
    if (cu_v3_dot(m->aim, cu_v3_norm(m->sun_idle)) < m->idle_cos) m->dispatch_idle = false;
}

bool cu_clouds_query_aim(const cu_clouds *m, double *lead_s, double *rate_deg, double dir[3]) {
    if (!m) return false;
    double lead = m->aiming ? relight_lead(m) : 0;
    if (lead_s) *lead_s = lead;
    if (rate_deg) *rate_deg = m->spin_ok ? m->spin_rate / CU_DEG : 0;
    if (dir) {
        dir[0] = m->aim.x;
        dir[1] = m->aim.y;
        dir[2] = m->aim.z;
    }
    return true;
}

bool cu_clouds_lit_sun(const cu_clouds *m, cu_entity e, double dir[3]) {
    if (!m) return false;
    const cu_cloud_views_c *v = cu_get(m->world, e, m->c.views);
    const cu_blend_c *b = cu_get(m->world, e, m->c.blend);
    const cu_view_set *vs = v ? cu_clouds_set_of(m, v->set) : NULL;
    if (!vs || !b || vs->ready_ring == 0) return false;
    /* the layer of the largest weight (the front view, or the under view from below) */
    cu_v3 worst = cu_v3_norm(m->sun);
    double wmax = 0;
    bool any = false;
    for (int k = 0; k < 4; k++) {
        int slot = k < 3 ? b->view[k] : vs->n;
        double w = k < 3 ? b->weight[k] : b->under_weight;
        if (!(w > wmax) || slot < 0 || slot > vs->n || vs->slots[slot].state != SLOT_READY) continue;
        wmax = w;
        worst = vs->slots[slot].lit;
        any = true;
    }
    if (!any) { /* a substitute stands in for the drawn slots: the nearest ready ring view's */
        for (int d = 0; d <= vs->n / 2 && !any; d++)
            for (int sgn = -1; sgn <= 1 && !any; sgn += 2) {
                int k = ((b->view[0] + sgn * d) % vs->n + vs->n) % vs->n;
                if (vs->slots[k].state == SLOT_READY) { worst = vs->slots[k].lit; any = true; }
            }
    }
    if (!any) return false;
    dir[0] = worst.x;
    dir[1] = worst.y;
    dir[2] = worst.z;
    return true;
}

bool cu_clouds_bake_all(cu_clouds *m, cu_world *w, double timeout_s) {
    double t0 = cu_wall_seconds();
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
        if (timeout_s > 0 && cu_wall_seconds() - t0 > timeout_s) return false;
        cu_jobs_flush(0.02);
    }
    cu_world_progress(w, 0); /* copy the final states into CloudViews */
    cu_clouds_shadow_finish(m); /* the ground map of the final casters, not a few rows of it */
    for (int i = 0; i < m->set_count; i++) {
        int s = m->sets[i].state;
        if (m->sets[i].seen_frame == m->frame && (s == CU_VIEWS_PENDING || s == CU_VIEWS_PREVIEW)) return false;
    }
    return true;
}
