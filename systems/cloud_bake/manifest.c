/* manifest.c — baking a whole scene: per-cloud images, the content-addressed cache and
 * manifest.json (paper §6.1, docs/contract.md §4 and §6).
 *
 * The manifest is the contract with the run time (billboards, blending, shadows): per cloud its
 * hash, the ring views with their angle and observer, the under view and the sun transmittance
 * map with the world mapping the shadow pass needs. It is written last, atomically, so a reader
 * never sees a manifest naming files that are not there yet.
 *
 * The cache is the general disk cache (engine/assets/disk_cache.h, docs/caches.md): one entry
 * per cloud hash at the full level, whose record holds every file's size and FNV-1a checksum; an
 * entry is reused only when it holds every file this bake needs and each one still verifies (a
 * truncated or edited file is a miss and the entry is removed, so it is rebaked). A put writes a
 * fresh data folder and commits by renaming the record, so a crash never leaves a half entry
 * under a valid name. A selection (cu_bake_desc.select, a plan's products and resolutions) is
 * part of the hash, so a pruned bake never reuses a fuller one's entry or the reverse. Images do not depend on the cloud's x/z position or name (views
 * are relative to the centre), so moved or renamed copies of a cloud hit the same entry; the
 * manifest, which does depend on them, is always regenerated.
 */
#include <cjson/cJSON.h>
#include <inttypes.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "assets/disk_cache.h"
#include "cloud_bake/bake.h"
#include "cloud_light/photons.h"
#include "core/util.h"

#define PATH_CAP 2048

/* Paths are built with this one helper; a path longer than PATH_CAP is cut (and then simply
 * fails to open), which is the worst that can happen with an absurd --out. */
static void fmt_path(char *dst, size_t cap, const char *fmt, ...) __attribute__((format(printf, 3, 4)));
static void fmt_path(char *dst, size_t cap, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    int n = vsnprintf(dst, cap, fmt, ap);
    va_end(ap);
    if (n < 0 && cap) dst[0] = 0;
}

cu_bake_settings cu_bake_settings_for(const cu_bake_desc *d, int i) {
    cu_bake_settings s = cu_scene_cloud_bake(d->scene, i);
    if (d->views > 0) s.views = d->views;
    if (d->resolution > 0) s.resolution = d->resolution;
    if (d->voxels > 0) s.voxels = d->voxels;
    if (d->orders > 0) s.orders = d->orders;
    if (!(s.ray_step > 0)) s.ray_step = 0.5;
    return s;
}

static cu_status check_settings(const cu_cloud_desc *c, const cu_bake_settings *s, cu_error *err) {
    const char *bad = NULL;
    if (s->views < 1 || s->views > CU_MAX_VIEWS) bad = "views";
    else if (s->resolution < 1 || s->resolution > CU_MAX_RESOLUTION) bad = "resolution";
    else if (s->voxels < 1 || s->voxels > CU_MAX_VOXELS) bad = "voxels";
    else if (s->orders < 1 || s->orders > 64) bad = "orders";
    else if (s->pattern_radius < 1 || s->pattern_radius > 64) bad = "pattern_radius";
    else if (!isfinite(s->view_distance) || s->view_distance < 0) bad = "view_distance";
    else if (!isfinite(s->ray_step) || s->ray_step > 64) bad = "ray_step";
    else if (s->pattern_far_radius < 0 || s->pattern_far_radius > 16) bad = "pattern_far_radius";
    else if (s->ms_phase != CU_MS_ISOTROPIC && s->ms_phase != CU_MS_LOBES && s->ms_phase != CU_MS_FLUX &&
             s->ms_phase != CU_MS_VIEWS)
        bad = "ms_phase";
    else if (s->ms_voxels < 0 || s->ms_voxels > CU_MAX_VOXELS) bad = "ms_voxels";
    else if (s->ms_photons < 0 || s->ms_photons > CU_PHOTONS_MAX) bad = "ms_photons";
    else if (s->ms_peak < CU_MS_PEAK_NONE || s->ms_peak > CU_MS_PEAK_TRUNCATED) bad = "ms_peak";
    else if (s->ms_peak == CU_MS_PEAK_TRUNCATED && !(s->ms_peak_angle > 0 && s->ms_peak_angle <= 90)) bad = "ms_peak_angle";
    else if (!(s->ms_cell >= 0 && s->ms_cell <= 1e6)) bad = "ms_cell";
    if (bad) {
        cu_error_set(err, CU_EXIT_INPUT, "cloud '%s': bake.%s is out of range", c->name, bad);
        return CU_EXIT_INPUT;
    }
    return 0;
}

/* Folder name of cloud i: its index (names may repeat) and a file-system-safe name. */
static void cloud_folder(int i, const char *name, char *out, size_t cap) {
    char safe[41];
    size_t k = 0;
    for (const char *p = name; *p && k < sizeof safe - 1; p++) {
        char ch = *p;
        int ok = (ch >= 'a' && ch <= 'z') || (ch >= 'A' && ch <= 'Z') || (ch >= '0' && ch <= '9') || ch == '-' || ch == '_';
        safe[k++] = ok ? ch : '_';
    }
    safe[k] = 0;
    fmt_path(out, cap, "cloud_%d%s%s", i, k ? "_" : "", safe);
}

/* ---- one cloud's images -------------------------------------------------------------------- */

enum { JOB_RING, JOB_UNDER, JOB_TRANS };

typedef struct job {
    int kind;
    cu_bake_view view;
    char stem[PATH_CAP];
    cu_image img;
    uint64_t samples;
    double cast_s, write_s; /* this item's own casting and writing time (fused mode) */
    cu_status st;
    cu_error err;
} job;

typedef struct jobs_ctx {
    const cu_cloud_volume *cv;
    const cu_bake_shadow_map *sm;
    job *jobs;
    int inner_threads;
    bool write_float;
} jobs_ctx;

static void render_job(void *vctx, int i, int thread) {
    (void)thread;
    jobs_ctx *c = vctx;
    job *j = &c->jobs[i];
    if (j->kind == JOB_TRANS)
        j->st = cu_volume_render_transmittance(&c->cv->volume, cu_v3_make(0, 0, 0), c->sm->right_obj, c->sm->up_obj,
                                               c->sm->dir_obj, c->sm->size, c->sm->resolution, c->inner_threads,
                                               &j->img, &j->err);
    else
        j->st = cu_bake_view_render(c->cv, &j->view, c->inner_threads, &j->img, &j->samples, &j->err);
}

static void write_job(void *vctx, int i, int thread) {
    (void)thread;
    jobs_ctx *c = vctx;
    job *j = &c->jobs[i];
    if (j->st) return;
    char path[PATH_CAP + 8];
    fmt_path(path, sizeof path, "%s.png", j->stem);
    j->st = cu_image_write_png(&j->img, path, &j->err);
    if (!j->st && c->write_float) j->st = cu_image_write_pfm_pair(&j->img, j->stem, &j->err);
    cu_image_free(&j->img);
}

/* Cast one image and write it at once (whole images per worker): no barrier between casting and
 * writing, and only one image per worker is held in memory. */
static void fused_job(void *vctx, int i, int thread) {
    jobs_ctx *c = vctx;
    job *j = &c->jobs[i];
    double t0 = cu_wall_seconds();
    render_job(vctx, i, thread);
    double t1 = cu_wall_seconds();
    write_job(vctx, i, thread);
    j->cast_s = t1 - t0;
    j->write_s = cu_wall_seconds() - t1;
}

/* The selection of cloud i with every resolution resolved (NULL select: everything). */
static cu_bake_select select_for(const cu_bake_desc *d, int i, const cu_bake_settings *s) {
    cu_bake_select sel = {.products = CU_BAKE_ALL, .resolution = s->resolution, .trans_resolution = s->resolution};
    if (d->select) {
        sel = d->select[i];
        sel.products &= CU_BAKE_ALL;
        if (sel.resolution <= 0) sel.resolution = s->resolution;
        if (sel.trans_resolution <= 0) sel.trans_resolution = s->resolution;
        /* views are reduced from the settings' resolution, never enlarged beyond it */
        if (sel.resolution > s->resolution) sel.resolution = s->resolution;
    }
    return sel;
}

/* Images of a selection: ring views, then the under view, then the transmittance map. */
static int select_images(const cu_bake_select *sel, int views) {
    return ((sel->products & CU_BAKE_RING) ? views : 0) + ((sel->products & CU_BAKE_UNDER) ? 1 : 0) +
           ((sel->products & CU_BAKE_TRANS) ? 1 : 0);
}

/* Stem (relative to the cloud folder) and kind of image k of a selection. */
static int select_item(const cu_bake_select *sel, int views, int k, char *stem, size_t cap) {
    int nr = (sel->products & CU_BAKE_RING) ? views : 0;
    if (k < nr) {
        fmt_path(stem, cap, "view_%03d", k);
        return JOB_RING;
    }
    if (k == nr && (sel->products & CU_BAKE_UNDER)) {
        fmt_path(stem, cap, "under");
        return JOB_UNDER;
    }
    fmt_path(stem, cap, "transmittance");
    return JOB_TRANS;
}

/* The file names (relative to the cloud folder) a complete bake of this selection has. */
static int cloud_files(int views, const cu_bake_select *sel, bool with_float, char (*names)[32], int cap) {
    int n = 0, total = select_images(sel, views);
    for (int i = 0; i < total && n + 3 <= cap; i++) {
        char stem[24];
        select_item(sel, views, i, stem, sizeof stem);
        fmt_path(names[n++], 32, "%s.png", stem);
        if (with_float) {
            fmt_path(names[n++], 32, "%s.pfm", stem);
            fmt_path(names[n++], 32, "%s_alpha.pfm", stem);
        }
    }
    return n;
}

/* Remove the files of products this selection leaves out (left by an earlier, fuller bake into
 * the same folder), so the folder holds only what the manifest names. */
static void remove_unselected(const char *folder, const cu_bake_select *sel) {
    static const char *const sfx[] = {".png", ".pfm", "_alpha.pfm"};
    char p[PATH_CAP];
    for (int k = 0; k < 3; k++) {
        if (!(sel->products & CU_BAKE_UNDER)) {
            fmt_path(p, sizeof p, "%s/under%s", folder, sfx[k]);
            unlink(p);
        }
        if (!(sel->products & CU_BAKE_TRANS)) {
            fmt_path(p, sizeof p, "%s/transmittance%s", folder, sfx[k]);
            unlink(p);
        }
    }
}

typedef struct progress_state {
    const cu_bake_desc *d;
    int done, total;
} progress_state;

static cu_status bake_cloud(const cu_bake_desc *d, int ci, const cu_bake_settings *s, const cu_bake_select *sel,
                            const char *folder, int threads, cu_bake_timings *t, progress_state *ps, cu_error *err) {
    const cu_cloud_desc *c = &d->scene->clouds[ci];
    int total = select_images(sel, s->views);
    if (total == 0) return 0; /* nothing selected: not even voxelised */
    cu_cloud_volume cv;
    cu_status st = cu_cloud_volume_load(&cv, c, s, &d->scene->sun, threads, d->generic_loop, t, err);
    if (st) return st;
    cu_bake_shadow_map sm;
    cu_bake_shadow_map_place(c, cv.radius, cv.sun_world, sel->trans_resolution, &sm);

    /* Batches only pace the progress bar (and, in the per-row mode, bound the images held). */
    int batch = 8 * threads;
    if (batch < 16) batch = 16;
    job *jobs = calloc((size_t)batch, sizeof *jobs);
    if (!jobs) {
        cu_cloud_volume_unload(&cv);
        cu_error_set(err, CU_EXIT_IO, "BAKE: out of memory");
        return CU_EXIT_IO;
    }
    bool per_image = total >= 2 * threads;
    jobs_ctx ctx = {&cv, &sm, jobs, per_image ? 1 : threads, d->write_float};
    for (int first = 0; first < total && !st; first += batch) {
        int n = total - first < batch ? total - first : batch;
        for (int k = 0; k < n; k++) {
            job *j = &jobs[k];
            memset(j, 0, sizeof *j);
            int i = first + k;
            char stem[32];
            j->kind = select_item(sel, s->views, i, stem, sizeof stem);
            /* views at a selected (smaller) resolution keep the full-resolution camera and are
             * supersampled on its pixel grid (cu_bake_view_reduce): the image is the full view
             * box-filtered, what the GPU's mip chain of the full view would show */
            if (j->kind == JOB_RING) st = cu_bake_ring_view(c, cv.radius, s, i, &j->view, err);
            else if (j->kind == JOB_UNDER) st = cu_bake_under_view(c, cv.radius, s->resolution, &j->view, err);
            if (st) break;
            if (j->kind != JOB_TRANS) cu_bake_view_reduce(&j->view, sel->resolution);
            fmt_path(j->stem, sizeof j->stem, "%s/%s", folder, stem);
        }
        if (st) break;
        double t0 = cu_wall_seconds();
        if (per_image) {
            /* Casting and writing interleave on the workers; the batch's wall time is split
             * between the two stages in proportion to the time the items spent in each. */
            cu_parallel_for(n, threads, fused_job, &ctx);
            double wall = cu_wall_seconds() - t0, cs = 0, ws = 0;
            for (int k = 0; k < n; k++) {
                cs += jobs[k].cast_s;
                ws += jobs[k].write_s;
            }
            double f = cs + ws > 0 ? cs / (cs + ws) : 1.0;
            t->raycast += wall * f;
            t->io += wall * (1.0 - f);
        } else {
            for (int k = 0; k < n; k++) render_job(&ctx, k, 0);
            double t1 = cu_wall_seconds();
            cu_parallel_for(n, threads, write_job, &ctx);
            t->raycast += t1 - t0;
            t->io += cu_wall_seconds() - t1;
        }
        for (int k = 0; k < n; k++) {
            t->samples += jobs[k].samples;
            cu_image_free(&jobs[k].img);
            if (jobs[k].st && !st) {
                st = jobs[k].st;
                *err = jobs[k].err;
            }
        }
        t->images += n;
        ps->done += n;
        if (d->progress) d->progress(d->progress_user, ps->done, ps->total);
    }
    free(jobs);
    cu_cloud_volume_unload(&cv);
    return st;
}

/* ---- cache (engine/assets/disk_cache.h) -------------------------------------------------------- */

/* Reuse the verified entry (hash, full level) when it holds every file this bake needs; the
 * files are copied into the cloud folder, each re-checked against the record as it is read
 * (cu_cache_entry_read), so a file damaged after the lookup is refused too. True on a hit. */
static bool cache_try(cu_disk_cache *dc, uint64_t hash, char (*names)[32], int nnames, const char *folder) {
    cu_cache_entry e;
    if (cu_disk_cache_get(dc, hash, CU_CACHE_FULL, &e) != CU_CACHE_HIT) return false;
    bool ok = true;
    for (int i = 0; ok && i < nnames; i++) {
        void *data = NULL;
        size_t n = 0;
        cu_error er = {0};
        if (cu_cache_entry_read(&e, names[i], &data, &n, &er)) {
            ok = false; /* not in this entry (e.g. --float asked of a PNG-only entry) or damaged */
            break;
        }
        char p[PATH_CAP];
        fmt_path(p, sizeof p, "%s/%s", folder, names[i]);
        if (cu_write_file_atomic(p, data, n, NULL)) ok = false;
        free(data);
    }
    cu_cache_entry_free(&e);
    return ok;
}

/* Store the cloud folder's files as the entry (hash, full level); the cache copies them into a
 * fresh data folder and commits with an atomic record rename. */
static cu_status cache_store(cu_disk_cache *dc, uint64_t hash, char (*names)[32], int nnames, const char *folder,
                             cu_error *err) {
    if (nnames == 0) return 0;
    cu_cache_file *files = calloc((size_t)nnames, sizeof *files);
    char(*paths)[PATH_CAP] = malloc((size_t)nnames * sizeof *paths);
    cu_status st = 0;
    if (!files || !paths) {
        cu_error_set(err, CU_EXIT_IO, "BAKE: out of memory");
        st = CU_EXIT_IO;
    } else {
        for (int i = 0; i < nnames; i++) {
            fmt_path(paths[i], PATH_CAP, "%s/%s", folder, names[i]);
            files[i].name = names[i];
            files[i].path = paths[i];
        }
        st = cu_disk_cache_put(dc, hash, CU_CACHE_FULL, files, nnames, err);
    }
    free(files);
    free(paths);
    return st;
}

/* ---- manifest ----------------------------------------------------------------------------------- */

static cJSON *vec3(cu_v3 v) {
    double a[3] = {v.x, v.y, v.z};
    return cJSON_CreateDoubleArray(a, 3);
}

static void add_float_names(cJSON *o, const char *rel_stem, bool with_float) {
    if (!with_float) return;
    char p[PATH_CAP];
    fmt_path(p, sizeof p, "%s.pfm", rel_stem);
    cJSON_AddStringToObject(o, "radiance_pfm", p);
    fmt_path(p, sizeof p, "%s_alpha.pfm", rel_stem);
    cJSON_AddStringToObject(o, "alpha_pfm", p);
}

static cu_status manifest_cloud(cJSON *clouds, const cu_bake_desc *d, int ci, const cu_bake_settings *s,
                                const cu_bake_select *sel, const char *folder_rel, const char *hex, cu_error *err) {
    const cu_cloud_desc *c = &d->scene->clouds[ci];
    double radius = fmax(cu_cloud_bounding_radius(c), 1.0);
    cJSON *o = cJSON_CreateObject();
    cJSON_AddItemToArray(clouds, o);
    cJSON_AddStringToObject(o, "name", c->name);
    cJSON_AddStringToObject(o, "hash", hex);
    cJSON_AddItemToObject(o, "position", vec3(cu_v3_from(c->position)));
    cJSON_AddNumberToObject(o, "yaw", c->yaw);
    cJSON_AddNumberToObject(o, "radius", radius);
    cJSON_AddNumberToObject(o, "resolution", sel->resolution);
    cJSON_AddNumberToObject(o, "view_distance", s->view_distance);
    cJSON_AddNumberToObject(o, "products", sel->products);
    cJSON_AddNumberToObject(o, "ring_count", s->views); /* the ring's n, also when no view was made */
    if (sel->source > 0 && sel->source <= d->scene->cloud_count) {
        cJSON *sh = cJSON_AddObjectToObject(o, "shared");
        cJSON_AddNumberToObject(sh, "cloud", sel->source - 1);
        cJSON_AddStringToObject(sh, "name", d->scene->clouds[sel->source - 1].name);
        cJSON_AddNumberToObject(sh, "ring_phi0", sel->ring_phi0);
    }
    cu_v3 sun = cu_v3_norm(cu_v3_from(d->scene->sun.direction));
    cJSON_AddBoolToObject(o, "sun_visible", sun.y >= 0);
    /* what R, G, B of the views hold (docs/time_of_day.md §7); absent: the grey light per unit I0 */
    if (d->scene->sun.ambient_layout == CU_AMBIENT_SPLIT) cJSON_AddStringToObject(o, "channels", "sun-sky-ground");
    cJSON *views = cJSON_AddArrayToObject(o, "views");
    char rel[PATH_CAP], stem[PATH_CAP];
    for (int i = 0; (sel->products & CU_BAKE_RING) && i < s->views; i++) {
        cu_bake_view v;
        cu_status st = cu_bake_ring_view(c, radius, s, i, &v, err);
        if (st) return st;
        cJSON *e = cJSON_CreateObject();
        cJSON_AddNumberToObject(e, "index", i);
        cJSON_AddNumberToObject(e, "phi", v.phi);
        cJSON_AddItemToObject(e, "eye", vec3(v.eye));
        fmt_path(stem, sizeof stem, "%s/view_%03d", folder_rel, i);
        fmt_path(rel, sizeof rel, "%s.png", stem);
        cJSON_AddStringToObject(e, "file", rel);
        cJSON_AddNumberToObject(e, "fov", v.fov);
        cJSON_AddNumberToObject(e, "plane_size", 2.0 * radius);
        add_float_names(e, stem, d->write_float);
        cJSON_AddItemToArray(views, e);
    }
    if (!(sel->products & CU_BAKE_UNDER)) cJSON_AddNullToObject(o, "under");
    else {
    cu_bake_view uv;
    cu_status st = cu_bake_under_view(c, radius, sel->resolution, &uv, err);
    if (st) return st;
    cJSON *u = cJSON_AddObjectToObject(o, "under");
    fmt_path(stem, sizeof stem, "%s/under", folder_rel);
    fmt_path(rel, sizeof rel, "%s.png", stem);
    cJSON_AddStringToObject(u, "file", rel);
    cJSON_AddItemToObject(u, "eye", vec3(uv.eye));
    cJSON_AddNumberToObject(u, "fov", uv.fov);
    cJSON_AddNumberToObject(u, "plane_size", 2.0 * radius);
    cJSON_AddItemToObject(u, "image_up", vec3(cu_v3_make(0, 0, 1)));
    add_float_names(u, stem, d->write_float);
    }

    if (!(sel->products & CU_BAKE_TRANS)) {
        cJSON_AddNullToObject(o, "transmittance");
        return 0;
    }
    cu_bake_shadow_map sm;
    cu_bake_shadow_map_place(c, radius, cu_v3_from(d->scene->sun.direction), sel->trans_resolution, &sm);
    cJSON *t = cJSON_AddObjectToObject(o, "transmittance");
    fmt_path(stem, sizeof stem, "%s/transmittance", folder_rel);
    fmt_path(rel, sizeof rel, "%s.png", stem);
    cJSON_AddStringToObject(t, "file", rel);
    add_float_names(t, stem, d->write_float);
    cJSON_AddStringToObject(t, "encoding", "rgb = exp(-tau) of the whole cloud along direction (linear after sRGB decode), alpha 1");
    cJSON_AddItemToObject(t, "center", vec3(sm.center));
    cJSON_AddItemToObject(t, "right", vec3(sm.right));
    cJSON_AddItemToObject(t, "up", vec3(sm.up));
    cJSON_AddItemToObject(t, "direction", vec3(sm.dir));
    cJSON_AddNumberToObject(t, "size", sm.size);
    cJSON_AddNumberToObject(t, "resolution", sm.resolution);
    /* (u, v) in [0,1]² of a world point P, v = 0 at the top row: u = row0·(P,1), v = row1·(P,1).
     * Points are projected along `direction`, so this maps any terrain point to its texel. */
    double r0[4] = {sm.right.x / sm.size, sm.right.y / sm.size, sm.right.z / sm.size,
                    0.5 - cu_v3_dot(sm.center, sm.right) / sm.size};
    double r1[4] = {-sm.up.x / sm.size, -sm.up.y / sm.size, -sm.up.z / sm.size, 0.5 + cu_v3_dot(sm.center, sm.up) / sm.size};
    cJSON *m = cJSON_AddArrayToObject(t, "uv_from_world");
    cJSON_AddItemToArray(m, cJSON_CreateDoubleArray(r0, 4));
    cJSON_AddItemToArray(m, cJSON_CreateDoubleArray(r1, 4));
    return 0;
}

cu_status cu_bake_scene(const cu_bake_desc *d, cu_bake_report *r, cu_error *err) {
    double t_start = cu_wall_seconds();
    memset(r, 0, sizeof *r);
    if (!d || !d->scene || !d->out_dir || !*d->out_dir) {
        cu_error_set(err, CU_EXIT_INPUT, "BAKE: no scene or output folder");
        return CU_EXIT_INPUT;
    }
    const cu_scene *sc = d->scene;
    int threads = d->threads > 0 ? d->threads : cu_cpu_count();
    r->threads = threads;
    r->clouds = sc->cloud_count;
    cu_status st = cu_mkdirs(d->out_dir, err);
    if (st) return st;
    if (d->cache_dir && (st = cu_mkdirs(d->cache_dir, err))) return st;

    progress_state ps = {d, 0, 0};
    for (int i = 0; i < sc->cloud_count; i++) {
        cu_bake_settings s = cu_bake_settings_for(d, i);
        if ((st = check_settings(&sc->clouds[i], &s, err))) return st;
        cu_bake_select sel = select_for(d, i, &s);
        if (sel.resolution > CU_MAX_RESOLUTION || sel.trans_resolution > CU_MAX_RESOLUTION) {
            cu_error_set(err, CU_EXIT_INPUT, "cloud '%s': selected resolution is out of range", sc->clouds[i].name);
            return CU_EXIT_INPUT;
        }
        ps.total += select_images(&sel, s.views);
    }
    cu_disk_cache *dc = NULL;
    if (d->cache_dir) {
        dc = cu_disk_cache_open(&(cu_disk_cache_desc){.dir = d->cache_dir, .format = CU_BAKE_FORMAT_VERSION}, err);
        if (!dc) return err && err->status ? err->status : CU_EXIT_IO;
    }

    cJSON *root = cJSON_CreateObject();
    cJSON_AddNumberToObject(root, "version", CU_BAKE_FORMAT_VERSION);
    cJSON *clouds = cJSON_AddArrayToObject(root, "clouds");
    for (int i = 0; i < sc->cloud_count && !st; i++) {
        const cu_cloud_desc *c = &sc->clouds[i];
        cu_bake_settings s = cu_bake_settings_for(d, i);
        cu_bake_select sel = select_for(d, i, &s);
        int nimg = select_images(&sel, s.views);
        char folder_rel[128], folder[PATH_CAP], hex[17];
        cloud_folder(i, c->name, folder_rel, sizeof folder_rel);
        fmt_path(folder, sizeof folder, "%s/%s", d->out_dir, folder_rel);
        uint64_t hash = cu_bake_hash_select(c, &s, &sc->sun, d->select ? &sel : NULL);
        fmt_path(hex, sizeof hex, "%016" PRIx64, hash);
        if ((st = cu_mkdirs(folder, err))) break;
        remove_unselected(folder, &sel);
        int cap = 3 * (nimg + 1);
        char(*names)[32] = malloc((size_t)cap * sizeof *names);
        if (!names) {
            st = CU_EXIT_IO;
            cu_error_set(err, CU_EXIT_IO, "BAKE: out of memory");
            break;
        }
        int nn = cloud_files(s.views, &sel, d->write_float, names, cap);
        bool hit = false, cached = dc && nimg > 0; /* nothing selected: nothing to cache */
        if (cached) {
            double t0 = cu_wall_seconds();
            hit = cache_try(dc, hash, names, nn, folder);
            if (hit) {
                r->t.io += cu_wall_seconds() - t0;
                ps.done += nimg;
                if (d->progress) d->progress(d->progress_user, ps.done, ps.total);
            }
        }
        if (hit) {
            r->cache_hits++;
            CU_INFO("BAKE", "cloud '%s': cache hit %s", c->name, hex);
        } else {
            if (cached) r->cache_misses++;
            st = bake_cloud(d, i, &s, &sel, folder, threads, &r->t, &ps, err);
            if (!st && cached) {
                double t0 = cu_wall_seconds();
                st = cache_store(dc, hash, names, nn, folder, err);
                r->t.io += cu_wall_seconds() - t0;
            }
        }
        free(names);
        if (!st) st = manifest_cloud(clouds, d, i, &s, &sel, folder_rel, hex, err);
        r->images += nimg;
        if (sel.products & CU_BAKE_RING) r->ring_views += s.views;
        if (sel.products & CU_BAKE_UNDER) r->under_views++;
        if (sel.products & CU_BAKE_TRANS) r->transmittance_maps++;
    }
    cu_disk_cache_close(dc);
    if (!st) {
        char *text = cJSON_Print(root);
        char path[PATH_CAP];
        fmt_path(path, sizeof path, "%s/manifest.json", d->out_dir);
        if (!text) {
            st = CU_EXIT_IO;
            cu_error_set(err, CU_EXIT_IO, "BAKE: out of memory for the manifest");
        } else {
            st = cu_write_file_atomic(path, text, strlen(text), err);
        }
        free(text);
    }
    cJSON_Delete(root);
    r->t.total = cu_wall_seconds() - t_start;
    return st;
}
