/* report_sweep.c — the sweeps of `cumulus report` (docs/accuracy.md): error against run time.
 *
 * One cloud of the scene is measured alone, lit by the scene's sun. Observers are held out: ring
 * observers at φ = 17.3°, 101.9°, 200.6°, 285.7° (none is a multiple of 360°/128, so no n of the
 * sweep has baked there), elevated and moved observers derived from them. For every observer the
 * camera looks at the cloud centre with tan(fov/2) = R/d, so its image spans the bounding sphere
 * exactly as a baked view does, and the billboard quad (perpendicular to the line of sight for an
 * eye at or below the centre, docs/contract.md §5.5) maps pixel for pixel onto the image.
 *
 * Truth: the reference path tracer (systems/reference) on a grid of `ref_voxels`, all orders,
 * `ref_spp` samples per pixel; its per-pixel standard error is taken out of squared errors
 * (rmse_rad_nc). Two kinds of point:
 *   volume    the bake's ray caster rendered directly from the held-out camera with the point's
 *             settings (M, R, voxels, cosine table, ray step, absorption): the error of the light
 *             model. Cost: load_s (generator + pattern + absorption + scattering + volume) plus
 *             view_s (one view's ray cast); bake_s estimates a whole bake, load_s + (n+1)·view_s.
 *   billboard n ring views and the under view baked at the scene settings, blended on the CPU at
 *             the held-out position as the convex combination (docs/contract.md §5.4) of the premultiplied
 *             layers (paper or linear blend, paper or calibrated under layer), compared with the
 *             reference and with the volume render from the same position (the latter isolates
 *             the view interpolation). Cost: bake_s measured (load + every view), frame_ms = CPU
 *             time of cu_blend_compute + the per-pixel compositing of the layers (no GL).
 * Memory: bake (grid + light field + sample volume) or run time (n+1 layers as RGBA16F).
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "cloud_bake/bake.h"
#include "cloud_blend/blend.h"
#include "cloud_model/cloud_model.h"
#include "core/util.h"
#include "reference/reference.h"
#include "report/report.h"

const char *const cu_report_sweeps[] = {"n", "blend", "under", "elevation", "distance", "M", "radius",
                                        "voxels", "table", "step", "absorption", "orders_tau", NULL};

#define MAX_OBS 64
#define MAX_ROWS 64

typedef struct obs {
    cu_v3 eye;
    double extinction, g;
    int max_order;
    int res, spp;
    cu_ref_image ref;
    bool has_ref;
} obs;

typedef struct row {
    char series[32], value[32];
    double xval;
    int observers;
    cu_report_metrics m;      /* averaged over observers */
    double rel_rmse_self, ssim_self; /* vs the volume render (billboard) or the sweep's finest point (volume) */
    double ref_noise;         /* mean rel_rms of the references used */
    double load_s, view_s, bake_s, frame_ms;
    double mem_bytes;
} row;

typedef struct ctx {
    const cu_report_desc *d;
    cu_cloud_desc cloud;
    cu_bake_settings base;
    cu_sun sun;
    int res, spp, threads, ref_voxels;
    double radius;
    cu_grid ref_grid;
    obs obs[MAX_OBS];
    int nobs;
    int done, total;
    FILE *summary;
    cu_v3 centre;
    double ref_seconds, ref_noise_sum;
    int ref_count;
} ctx;

static void progress(ctx *c, const char *what) {
    c->done++;
    if (!c->d->progress) return;
    int w = 30, k = c->total ? c->done * w / c->total : w;
    if (k > w) k = w;
    fprintf(stderr, "\rreport [");
    for (int i = 0; i < w; i++) fputc(i < k ? '#' : ' ', stderr);
    fprintf(stderr, "] %3d%% %-28.28s", c->total ? 100 * c->done / c->total : 100, what);
    if (c->done >= c->total) fputc('\n', stderr);
    fflush(stderr);
}

/* The held-out camera in world space: at eye, looking at the centre, spanning the bounding sphere. */
static cu_camera held_out_world_camera(const ctx *c, cu_v3 eye, int res) {
    double d = cu_v3_len(cu_v3_sub(c->centre, eye));
    cu_camera w = cu_camera_look(eye, c->centre, 2.0 * atan(c->radius / d) / CU_DEG, res, res);
    w.tan_half_fov = c->radius / d;
    return w;
}

/* The same camera in the cloud's object space (what cu_volume_render takes). */
static cu_camera held_out_camera(const ctx *c, cu_v3 eye, int res) {
    cu_camera w = held_out_world_camera(c, eye, res);
    cu_camera o = w;
    o.eye = cu_yaw_to_object(cu_v3_sub(w.eye, c->centre), c->cloud.yaw);
    o.right = cu_yaw_to_object(w.right, c->cloud.yaw);
    o.up = cu_yaw_to_object(w.up, c->cloud.yaw);
    o.fwd = cu_yaw_to_object(w.fwd, c->cloud.yaw);
    return o;
}

static obs *get_ref(ctx *c, cu_v3 eye, double extinction, double g, int max_order, int res, int spp, cu_error *err) {
    for (int i = 0; i < c->nobs; i++) {
        obs *o = &c->obs[i];
        if (cu_v3_len(cu_v3_sub(o->eye, eye)) < 1e-6 && o->extinction == extinction && o->g == g && o->max_order == max_order &&
            o->res == res && o->spp == spp)
            return o;
    }
    if (c->nobs >= MAX_OBS) {
        cu_error_set(err, CU_EXIT_IO, "report: too many reference images");
        return NULL;
    }
    obs *o = &c->obs[c->nobs];
    memset(o, 0, sizeof *o);
    o->eye = eye;
    o->extinction = extinction;
    o->g = g;
    o->max_order = max_order;
    o->res = res;
    o->spp = spp;
    cu_ref_cloud_desc rc = {.grid = &c->ref_grid, .yaw = c->cloud.yaw, .extinction = extinction,
                            .albedo = c->cloud.albedo, .phase = c->base.phase};
    rc.phase.g = g;
    for (int k = 0; k < 3; k++) rc.position[k] = c->cloud.position[k];
    cu_ref_desc rd = {.clouds = &rc, .cloud_count = 1, .max_order = max_order,
                      .ambient_sky = c->sun.ambient[0], .ambient_ground = c->sun.ambient[1]};
    for (int k = 0; k < 3; k++) {
        rd.sun_dir[k] = c->sun.direction[k];
        rd.irradiance[k] = 1.0; /* per unit I0, as the baked views it is compared with (cu_bake_hash) */
    }
    cu_ref_scene *rs = NULL;
    cu_status st = cu_ref_scene_make(&rs, &rd, err);
    if (st) return NULL;
    double dist = cu_v3_len(cu_v3_sub(c->centre, eye));
    cu_ref_render_desc q = {.fov = 2.0 * atan(c->radius / dist) / CU_DEG, .width = res, .height = res, .spp = spp,
                            .seed = c->d->seed ? c->d->seed : 1, .threads = c->threads, .quiet = true};
    q.eye[0] = eye.x; q.eye[1] = eye.y; q.eye[2] = eye.z;
    for (int k = 0; k < 3; k++) q.look[k] = c->cloud.position[k];
    st = cu_ref_render(rs, &q, &o->ref, err);
    cu_ref_scene_destroy(rs);
    if (st) return NULL;
    o->has_ref = true;
    c->ref_seconds += o->ref.seconds;
    c->ref_noise_sum += o->ref.rel_rms;
    c->ref_count++;
    c->nobs++;
    return o;
}

static const double k_ring_phi[4] = {17.3, 101.9, 200.6, 285.7};

static cu_v3 ring_eye(const ctx *c, double phi_deg, double dist_scale, double elev_deg) {
    /* distance = dist_scale × the ring's slant distance; elevation of the centre seen from the eye */
    double h = c->cloud.position[1], vd = c->base.view_distance;
    double slant = sqrt(vd * vd + h * h) * dist_scale;
    double e = elev_deg < 0 ? atan2(h, vd) : elev_deg * CU_DEG, p = phi_deg * CU_DEG;
    return cu_v3_add(c->centre, cu_v3_make(slant * cos(e) * cos(p), -slant * sin(e), slant * cos(e) * sin(p)));
}

static void metrics_add(cu_report_metrics *acc, const cu_report_metrics *m) {
    acc->rmse_rad += m->rmse_rad; acc->rmse_rad_nc += m->rmse_rad_nc; acc->rel_rmse += m->rel_rmse;
    acc->rmse_alpha += m->rmse_alpha; acc->rel_mean += m->rel_mean; acc->ssim += m->ssim;
    acc->mean_test += m->mean_test; acc->mean_ref += m->mean_ref;
    acc->finite = acc->finite && m->finite;
}
static void metrics_div(cu_report_metrics *acc, int n) {
    if (n <= 0) return;
    acc->rmse_rad /= n; acc->rmse_rad_nc /= n; acc->rel_rmse /= n; acc->rmse_alpha /= n; acc->rel_mean /= n;
    acc->ssim /= n; acc->mean_test /= n; acc->mean_ref /= n;
}

/* Compare two cu_images (self-convergence: no reference noise). */
static void compare_images(const cu_image *a, const cu_image *b, cu_report_metrics *m) {
    int n = b->width * b->height;
    float *rad = malloc(sizeof(float) * 3 * (size_t)n), *al = malloc(sizeof(float) * (size_t)n);
    if (!rad || !al) {
        free(rad); free(al);
        memset(m, 0, sizeof *m);
        m->rel_rmse = NAN;
        return;
    }
    for (int i = 0; i < n; i++) {
        for (int k = 0; k < 3; k++) rad[3 * i + k] = b->rgba[4 * i + k];
        al[i] = b->rgba[4 * i + 3];
    }
    cu_report_compare(a, rad, al, NULL, m);
    free(rad);
    free(al);
}

static double volume_bytes(const cu_cloud_volume *cv) {
    double cells = (double)cv->grid.nx * cv->grid.ny * cv->grid.nz;
    double pad = (double)cv->volume.px * cv->volume.py * cv->volume.pz;
    return cells * 4 * 3 + pad * (16 + 1) + (double)cv->volume.bx * cv->volume.by * cv->volume.bz;
}

/* ---- volume points --------------------------------------------------------------------------- */

typedef struct vpoint {
    row r;
    cu_image img[4];
    int nimg;
} vpoint;

static cu_status eval_volume(ctx *c, const cu_cloud_desc *cloud, const cu_bake_settings *s, const cu_v3 *eyes, int neyes,
                             vpoint *p, cu_error *err) {
    cu_cloud_volume cv;
    cu_bake_timings t = {0};
    /* best of two loads: the machine is shared, the minimum is the least disturbed figure */
    double t0 = cu_wall_seconds();
    cu_status st = cu_cloud_volume_load(&cv, cloud, s, &c->sun, c->threads, c->d->generic_loop, &t, err);
    if (st) return st;
    p->r.load_s = cu_wall_seconds() - t0;
    cu_cloud_volume_unload(&cv);
    t0 = cu_wall_seconds();
    st = cu_cloud_volume_load(&cv, cloud, s, &c->sun, c->threads, c->d->generic_loop, &t, err);
    if (st) return st;
    p->r.load_s = fmin(p->r.load_s, cu_wall_seconds() - t0);
    p->r.mem_bytes = volume_bytes(&cv);
    cu_report_metrics acc = {.finite = true};
    double noise = 0, vs = 0;
    p->nimg = 0;
    for (int i = 0; i < neyes && i < 4; i++) {
        obs *o = get_ref(c, eyes[i], c->cloud.extinction, s->phase.g, 0, c->res, c->spp, err);
        if (!o) { st = err->status ? err->status : CU_EXIT_IO; break; }
        cu_camera cam = held_out_camera(c, eyes[i], c->res);
        double t1 = cu_wall_seconds();
        st = cu_volume_render(&cv.volume, &cam, cv.irradiance, c->threads, &p->img[i], NULL, err);
        vs += cu_wall_seconds() - t1;
        if (st) break;
        p->nimg++;
        cu_report_metrics m;
        cu_report_compare(&p->img[i], o->ref.radiance, o->ref.alpha, o->ref.stderr_rgb, &m);
        metrics_add(&acc, &m);
        noise += o->ref.rel_rms;
    }
    cu_cloud_volume_unload(&cv);
    if (st) return st;
    metrics_div(&acc, p->nimg);
    p->r.m = acc;
    p->r.observers = p->nimg;
    p->r.ref_noise = p->nimg ? noise / p->nimg : 0;
    p->r.view_s = p->nimg ? vs / p->nimg : 0;
    p->r.bake_s = p->r.load_s + p->r.view_s * (s->views + 1);
    p->r.frame_ms = NAN;
    return 0;
}

/* ---- billboard -------------------------------------------------------------------------------- */

typedef struct baked {
    int n;
    cu_image *views;
    cu_image under;
    double bake_s;
} baked;

static void baked_free(baked *b) {
    if (b->views)
        for (int i = 0; i < b->n; i++) cu_image_free(&b->views[i]);
    free(b->views);
    cu_image_free(&b->under);
    memset(b, 0, sizeof *b);
}

static cu_status bake_views(ctx *c, const cu_cloud_volume *cv, double load_s, int n, baked *b, cu_error *err) {
    memset(b, 0, sizeof *b);
    b->n = n;
    b->views = calloc((size_t)n, sizeof *b->views);
    if (!b->views) {
        cu_error_set(err, CU_EXIT_IO, "report: out of memory");
        return CU_EXIT_IO;
    }
    cu_bake_settings s = c->base;
    s.views = n;
    s.resolution = c->res;
    double t0 = cu_wall_seconds();
    for (int i = 0; i < n; i++) {
        cu_bake_view v;
        cu_status st = cu_bake_ring_view(&c->cloud, cv->radius, &s, i, &v, err);
        if (!st) st = cu_volume_render(&cv->volume, &v.camera, cv->irradiance, c->threads, &b->views[i], NULL, err);
        if (st) return st;
    }
    cu_bake_view u;
    cu_status st = cu_bake_under_view(&c->cloud, cv->radius, c->res, &u, err);
    if (!st) st = cu_volume_render(&cv->volume, &u.camera, cv->irradiance, c->threads, &b->under, NULL, err);
    b->bake_s = load_s + (cu_wall_seconds() - t0);
    return st;
}

/* Bilinear sample of an image at pixel coordinates (x, y) (centres at +0.5), zero outside. */
static void sample(const cu_image *img, double x, double y, float out[4]) {
    x -= 0.5;
    y -= 0.5;
    int x0 = (int)floor(x), y0 = (int)floor(y);
    double fx = x - x0, fy = y - y0;
    for (int k = 0; k < 4; k++) out[k] = 0;
    for (int j = 0; j < 2; j++)
        for (int i = 0; i < 2; i++) {
            int xi = x0 + i, yj = y0 + j;
            if (xi < 0 || yj < 0 || xi >= img->width || yj >= img->height) continue;
            double w = (i ? fx : 1 - fx) * (j ? fy : 1 - fy);
            const float *p = img->rgba + 4 * ((size_t)yj * (size_t)img->width + (size_t)xi);
            for (int k = 0; k < 4; k++) out[k] += (float)(w * p[k]);
        }
}

/* The convex combination (docs/contract.md §5.4) of the premultiplied layers, drawn on the held-out camera as the
 * GPU draws the billboard: each pixel's ray meets the quad (centre, normal/right/up and half size
 * from the blend result), the quad coordinates (uq, vq) pick the texel of every ring layer, and the
 * under layer is sampled at (uq·sin φ + vq·cos φ, −uq·cos φ + vq·sin φ) (blend.h); bilinear,
 * transparent outside the quad. For an eye at or below the centre looking at it the quad is
 * perpendicular to the line of sight and the ring layers map pixel for pixel. */
static cu_status composite(const baked *b, const cu_blend_result *br, const cu_camera *cam, cu_v3 centre, cu_image *out,
                           cu_error *err) {
    const int res = cam->width;
    if (cu_image_alloc(out, res, cam->height)) {
        cu_error_set(err, CU_EXIT_IO, "report: out of memory");
        return CU_EXIT_IO;
    }
    const int vres = b->views[0].width;
    double sp = sin(br->phi * CU_DEG), cp = cos(br->phi * CU_DEG), hs = br->half_size > 0 ? br->half_size : 1;
    for (int y = 0; y < cam->height; y++)
        for (int x = 0; x < res; x++) {
            float *o = out->rgba + 4 * ((size_t)y * (size_t)res + (size_t)x);
            cu_v3 d = cu_camera_ray(cam, x + 0.5, y + 0.5);
            double den = cu_v3_dot(d, br->normal);
            if (!(fabs(den) > 1e-12)) continue;
            double t = cu_v3_dot(cu_v3_sub(centre, cam->eye), br->normal) / den;
            if (!(t > 0)) continue;
            cu_v3 q = cu_v3_sub(cu_v3_add(cam->eye, cu_v3_scale(d, t)), centre);
            double uq = cu_v3_dot(q, br->right) / hs, vq = cu_v3_dot(q, br->up) / hs;
            if (fabs(uq) > 1 || fabs(vq) > 1) continue;
            double px = (uq + 1) / 2 * vres, py = (1 - vq) / 2 * vres;
            for (int j = 0; j < 3; j++) {
                if (br->weight[j] == 0) continue;
                float s[4];
                sample(&b->views[br->view[j]], px, py, s);
                for (int k = 0; k < 4; k++) o[k] += (float)(br->weight[j] * s[k]);
            }
            if (br->under_weight > 0) {
                double u = uq * sp + vq * cp, v = -uq * cp + vq * sp;
                float s[4];
                sample(&b->under, (u + 1) / 2 * vres, (1 - v) / 2 * vres, s);
                for (int k = 0; k < 4; k++) o[k] += (float)(br->under_weight * s[k]);
            }
        }
    return 0;
}

static cu_blend_input blend_input(const ctx *c, cu_v3 eye, int n, int blend, int under) {
    cu_blend_input in = {.eye = eye, .view_dir = cu_v3_sub(c->centre, eye), .center = c->centre,
                         .radius = c->radius, .views = n, .blend = blend, .under = under,
                         .view_distance = c->base.view_distance};
    return in;
}

/* Billboard point: blend at each eye, compare with the reference and the volume render. */
static cu_status eval_billboard(ctx *c, const cu_cloud_volume *cv, const baked *b, int blend, int under,
                                const cu_v3 *eyes, int neyes, row *r, cu_error *err) {
    cu_report_metrics acc = {.finite = true};
    double self = 0, self_ssim = 0, fms = 0, noise = 0;
    int used = 0;
    for (int i = 0; i < neyes; i++) {
        obs *o = get_ref(c, eyes[i], c->cloud.extinction, c->base.phase.g, 0, c->res, c->spp, err);
        if (!o) return err->status ? err->status : CU_EXIT_IO;
        cu_image bb = {0}, vol = {0};
        double t0 = cu_wall_seconds();
        cu_blend_input in = blend_input(c, eyes[i], b->n, blend, under);
        cu_blend_result br;
        cu_blend_compute(&in, &br);
        cu_camera wcam = held_out_world_camera(c, eyes[i], c->res);
        cu_status st = composite(b, &br, &wcam, c->centre, &bb, err);
        fms += (cu_wall_seconds() - t0) * 1e3;
        if (st) return st;
        cu_camera cam = held_out_camera(c, eyes[i], c->res);
        st = cu_volume_render(&cv->volume, &cam, cv->irradiance, c->threads, &vol, NULL, err);
        if (st) {
            cu_image_free(&bb);
            return st;
        }
        cu_report_metrics m, mv;
        cu_report_compare(&bb, o->ref.radiance, o->ref.alpha, o->ref.stderr_rgb, &m);
        compare_images(&bb, &vol, &mv);
        metrics_add(&acc, &m);
        self += mv.rel_rmse;
        self_ssim += mv.ssim;
        noise += o->ref.rel_rms;
        used++;
        cu_image_free(&bb);
        cu_image_free(&vol);
    }
    metrics_div(&acc, used);
    r->m = acc;
    r->observers = used;
    r->rel_rmse_self = used ? self / used : NAN;
    r->ssim_self = used ? self_ssim / used : NAN;
    r->ref_noise = used ? noise / used : 0;
    r->frame_ms = used ? fms / used : NAN;
    r->bake_s = b->bake_s;
    r->mem_bytes = (double)(b->n + 1) * c->res * c->res * 8;
    return 0;
}

/* ---- output ------------------------------------------------------------------------------------ */

static const char *k_header =
    "sweep,series,value,observers,rel_rmse,rmse_rad,rmse_rad_nc,rmse_alpha,rel_mean,ssim,rel_rmse_self,ssim_self,"
    "ref_noise,mean_test,mean_ref,load_s,view_s,bake_s,frame_ms,mem_bytes";

static cu_status write_csv(const ctx *c, const char *sweep, const row *rows, int n, cu_error *err) {
    char path[1100], name[64];
    snprintf(name, sizeof name, "%s.csv", sweep);
    cu_path_join(path, sizeof path, c->d->out_dir, name);
    size_t cap = 4096 + (size_t)n * 512;
    char *buf = malloc(cap);
    if (!buf) {
        cu_error_set(err, CU_EXIT_IO, "%s: out of memory", path);
        return CU_EXIT_IO;
    }
    size_t len = (size_t)snprintf(buf, cap, "%s\n", k_header);
    for (int i = 0; i < n; i++) {
        const row *r = &rows[i];
        /* NaN (not applicable) is written as 0 only for frame_ms of volume points, and -1 for
         * self metrics that do not apply, so every numeric column parses. */
        len += (size_t)snprintf(buf + len, cap - len,
                                "%s,%s,%s,%d,%.6g,%.6g,%.6g,%.6g,%.6g,%.6g,%.6g,%.6g,%.6g,%.6g,%.6g,%.6g,%.6g,%.6g,%.6g,%.0f\n",
                                sweep, r->series, r->value, r->observers, r->m.rel_rmse, r->m.rmse_rad, r->m.rmse_rad_nc,
                                r->m.rmse_alpha, r->m.rel_mean, r->m.ssim, isfinite(r->rel_rmse_self) ? r->rel_rmse_self : -1,
                                isfinite(r->ssim_self) ? r->ssim_self : -1, r->ref_noise, r->m.mean_test, r->m.mean_ref,
                                r->load_s, r->view_s, r->bake_s, isfinite(r->frame_ms) ? r->frame_ms : 0, r->mem_bytes);
    }
    cu_status st = cu_write_file_atomic(path, buf, len, err);
    free(buf);
    return st;
}

/* Plot rows grouped by series: x = cost column, y = error column. */
static cu_status plot_rows(const ctx *c, const char *file, const char *title, const char *xlabel, const char *ylabel,
                           const row *rows, int n, int xcol, int ycol, cu_error *err) {
    cu_report_series ser[8];
    double xs[8][MAX_ROWS], ys[8][MAX_ROWS];
    const char *labels[8][MAX_ROWS];
    int ns = 0;
    for (int i = 0; i < n; i++) {
        int s = 0;
        while (s < ns && strcmp(ser[s].name, rows[i].series) != 0) s++;
        if (s == ns) {
            if (ns == 8) continue;
            ser[ns] = (cu_report_series){.name = rows[i].series, .x = xs[ns], .y = ys[ns], .labels = labels[ns], .n = 0};
            ns++;
        }
        if (ser[s].n >= MAX_ROWS) continue;
        const row *r = &rows[i];
        double x = xcol == 0 ? r->load_s + r->view_s : xcol == 1 ? r->bake_s : r->frame_ms;
        double y = ycol == 0 ? fabs(r->m.rel_rmse) : ycol == 1 ? r->rel_rmse_self : 1.0 - r->m.ssim;
        xs[s][ser[s].n] = x;
        ys[s][ser[s].n] = y;
        labels[s][ser[s].n] = r->value;
        ser[s].n++;
    }
    char path[1100];
    cu_path_join(path, sizeof path, c->d->out_dir, file);
    return cu_report_plot_svg(path, title, xlabel, ylabel, ser, ns, err);
}

static void summary_rows(ctx *c, const char *sweep, const row *rows, int n) {
    if (!c->summary) return;
    fprintf(c->summary, "## %s\n%-12s %-8s %9s %9s %9s %8s %8s %8s %9s %9s %9s %10s\n", sweep, "series", "value", "rel_rmse",
            "rmse_a", "rel_mean", "ssim", "self", "ssim_s", "load_s", "bake_s", "frame_ms", "mem_MB");
    for (int i = 0; i < n; i++) {
        const row *r = &rows[i];
        fprintf(c->summary, "%-12s %-8s %9.4f %9.4f %+9.4f %8.4f %8.4f %8.4f %9.3f %9.3f %9.3f %10.2f\n", r->series, r->value,
                r->m.rel_rmse, r->m.rmse_alpha, r->m.rel_mean, r->m.ssim, r->rel_rmse_self, r->ssim_self, r->load_s, r->bake_s,
                isfinite(r->frame_ms) ? r->frame_ms : 0.0, r->mem_bytes / 1048576.0);
    }
    fprintf(c->summary, "\n");
    fflush(c->summary);
}

/* ---- the sweeps ------------------------------------------------------------------------------- */

typedef enum { P_M, P_RADIUS, P_VOXELS, P_TABLE, P_STEP, P_ABSORB } param;

static cu_status volume_sweep(ctx *c, const char *sweep, param what, const double *vals, int nv, int finest,
                              const cu_v3 *eyes, int neyes, row *all, int *nall, cu_error *err) {
    /* voxels: a second series keeps the pattern's physical radius R·h fixed (R scales with the
     * voxel count), since R is counted in voxels and would otherwise shrink as the grid refines */
    const int base_nv = nv;
    if (what == P_VOXELS || what == P_TABLE) nv *= 2;
    (void)finest;
    vpoint *pts = calloc((size_t)nv, sizeof *pts);
    row rows[MAX_ROWS];
    if (!pts) return CU_EXIT_IO;
    cu_status st = 0;
    for (int i = 0; i < nv && !st; i++) {
        cu_bake_settings s = c->base;
        const bool scaled = i >= base_nv;
        const double *vals_all = vals;
        vals = vals_all + (scaled ? -base_nv : 0);
        s.resolution = c->res;
        const char *name = "";
        switch (what) {
        case P_M: s.orders = (int)vals[i]; name = "M"; break;
        case P_RADIUS: s.pattern_radius = (int)vals[i]; name = "R"; break;
        case P_VOXELS:
            s.voxels = (int)vals[i];
            name = "R=4 voxels";
            if (scaled) {
                int r = (int)lround(c->base.pattern_radius * vals[i] / (c->base.voxels > 0 ? c->base.voxels : 100));
                s.pattern_radius = r < 1 ? 1 : (r > 16 ? 16 : r);
                name = "R*h fixed";
            }
            break;
        case P_TABLE:
            /* second series: the paper's table at a peaked phase function (docs/contract.md §3.5: a 1° table is far
             * too coarse for g >= 0.95) */
            s.phase.table_size = (int)vals[i];
            if (scaled) s.phase.g = 0.99;
            name = scaled ? "table g=0.99" : "table";
            break;
        case P_STEP: s.ray_step = vals[i]; name = "step"; break;
        case P_ABSORB: s.absorption = (int)vals[i]; name = vals[i] == 0 ? "upstream" : "exact"; break;
        }
        snprintf(pts[i].r.series, sizeof pts[i].r.series, "%s", what == P_ABSORB ? sweep : name);
        if (what == P_ABSORB) snprintf(pts[i].r.value, sizeof pts[i].r.value, "%s", name);
        else if (what == P_TABLE && vals[i] == 0) snprintf(pts[i].r.value, sizeof pts[i].r.value, "exact");
        else if (scaled && what == P_VOXELS) snprintf(pts[i].r.value, sizeof pts[i].r.value, "%g/R%d", vals[i], s.pattern_radius);
        else snprintf(pts[i].r.value, sizeof pts[i].r.value, "%g", vals[i]);
        pts[i].r.xval = vals[i];
        st = eval_volume(c, &c->cloud, &s, eyes, neyes, &pts[i], err);
        vals = vals_all;
        char what_s[64];
        snprintf(what_s, sizeof what_s, "%s=%s", sweep, pts[i].r.value);
        progress(c, what_s);
    }
    if (!st) {
        for (int i = 0; i < nv; i++) {
            double sr = 0, ss = 0;
            int k = 0, ref_pt = i;
            for (int j = 0; j < nv; j++)
                if (strcmp(pts[j].r.series, pts[i].r.series) == 0) ref_pt = j; /* the series' last point */
            for (int j = 0; j < pts[i].nimg && j < pts[ref_pt].nimg; j++, k++) {
                cu_report_metrics m;
                compare_images(&pts[i].img[j], &pts[ref_pt].img[j], &m);
                sr += m.rel_rmse;
                ss += m.ssim;
            }
            pts[i].r.rel_rmse_self = k ? sr / k : NAN;
            pts[i].r.ssim_self = k ? ss / k : NAN;
            rows[i] = pts[i].r;
            if (*nall < 256) all[(*nall)++] = pts[i].r;
        }
        st = write_csv(c, sweep, rows, nv, err);
        char file[64], title[128];
        snprintf(file, sizeof file, "%s.svg", sweep);
        snprintf(title, sizeof title, "%s: error vs cost (held-out views, vs path tracer)", sweep);
        if (!st) st = plot_rows(c, file, title, "bake cost: light + one view (s, wall)", "relative RMSE of radiance", rows, nv, 0, 0, err);
        summary_rows(c, sweep, rows, nv);
    }
    for (int i = 0; i < nv; i++)
        for (int j = 0; j < pts[i].nimg; j++) cu_image_free(&pts[i].img[j]);
    free(pts);
    return st;
}

static cu_status orders_tau_sweep(ctx *c, const double *taus, int ntau, const int *orders, int nord, cu_v3 eye,
                                  cu_error *err) {
    /* τ through the centre along the first ellipsoid's x axis: β·a·(ρc + ρs) (docs/reference.md) */
    const cu_ellipsoid *e0 = &c->cloud.ellipsoids[0];
    double path = e0->radii[0] * (e0->density_center + e0->density_surface);
    if (!(path > 0)) path = e0->radii[0] > 0 ? e0->radii[0] : 1.0; /* a zero-density ellipsoid: any scale */
    int res = c->res / 2 > 8 ? c->res / 2 : 8, spp = c->spp / 2 > 8 ? c->spp / 2 : 8;
    char path_csv[1100];
    cu_path_join(path_csv, sizeof path_csv, c->d->out_dir, "orders_tau.csv");
    char *buf = malloc(65536);
    if (!buf) return CU_EXIT_IO;
    size_t len = (size_t)snprintf(buf, 65536, "sweep,tau,extinction,order,ref_mean,ref_se_rel,ref_share,bake_M,bake_mean,"
                                              "bake_share,bake_over_ref,rel_rmse,ssim,load_s\n");
    if (c->summary) fprintf(c->summary, "## orders_tau (mean radiance per unit I0, %dx%d px, %d spp)\n", res, res, spp);
    cu_status st = 0;
    for (int t = 0; t < ntau && !st; t++) {
        double beta = taus[t] / path;
        cu_cloud_desc cl = c->cloud;
        cl.extinction = beta;
        double ref_prev = 0, bake_prev = 0, ref_all = 0, bake_all = 0;
        double rm[8] = {0}, bm[8] = {0}, rse[8] = {0}, rr[8] = {0}, ss[8] = {0}, ls[8] = {0};
        int bM[8] = {0};
        for (int k = 0; k < nord && k < 8 && !st; k++) {
            obs *o = get_ref(c, eye, beta, c->base.phase.g, orders[k], res, spp, err);
            if (!o) { st = err->status ? err->status : CU_EXIT_IO; break; }
            rm[k] = o->ref.mean_radiance;
            rse[k] = o->ref.rel_mean;
            cu_bake_settings s = c->base;
            s.orders = orders[k] == 0 ? 6 : orders[k];
            bM[k] = s.orders;
            cu_cloud_volume cv;
            double t0 = cu_wall_seconds();
            st = cu_cloud_volume_load(&cv, &cl, &s, &c->sun, c->threads, c->d->generic_loop, NULL, err);
            if (st) break;
            ls[k] = cu_wall_seconds() - t0;
            cu_camera cam = held_out_camera(c, eye, res);
            cu_image img = {0};
            st = cu_volume_render(&cv.volume, &cam, cv.irradiance, c->threads, &img, NULL, err);
            cu_cloud_volume_unload(&cv);
            if (st) break;
            cu_report_metrics m;
            cu_report_compare(&img, o->ref.radiance, o->ref.alpha, o->ref.stderr_rgb, &m);
            /* mean over the reference's cloud pixels, like ref.mean_radiance */
            double sum = 0;
            int cnt = 0;
            for (int i = 0; i < res * res; i++)
                if (o->ref.alpha[i] >= 0.01f) {
                    sum += (img.rgba[4 * i] + img.rgba[4 * i + 1] + img.rgba[4 * i + 2]) / 3.0;
                    cnt++;
                }
            bm[k] = cnt ? sum / cnt : 0;
            rr[k] = m.rel_rmse;
            ss[k] = m.ssim;
            cu_image_free(&img);
            char w[64];
            snprintf(w, sizeof w, "orders tau=%g M=%d", taus[t], s.orders);
            progress(c, w);
        }
        if (st) break;
        ref_all = rm[nord - 1];
        bake_all = bm[nord - 1];
        for (int k = 0; k < nord && k < 8; k++) {
            double rs = ref_all > 0 ? (rm[k] - ref_prev) / ref_all : 0, bs = bake_all > 0 ? (bm[k] - bake_prev) / bake_all : 0;
            char ord[16];
            if (orders[k]) snprintf(ord, sizeof ord, "%d", orders[k]);
            else snprintf(ord, sizeof ord, "all");
            len += (size_t)snprintf(buf + len, 65536 - len, "orders_tau,%g,%.6g,%s,%.6g,%.6g,%.6g,%d,%.6g,%.6g,%.6g,%.6g,%.6g,%.6g\n",
                                    taus[t], beta, ord, rm[k], rse[k], rs, bM[k], bm[k], bs, rm[k] > 0 ? bm[k] / rm[k] : 0,
                                    rr[k], ss[k], ls[k]);
            if (c->summary)
                fprintf(c->summary, "tau %5g order <=%-3s ref %.5f (se %.3f) share %5.1f%% | bake M=%d %.5f share %5.1f%% ratio %.3f rel_rmse %.3f\n",
                        taus[t], ord, rm[k], rse[k], 100 * rs, bM[k], bm[k], 100 * bs, rm[k] > 0 ? bm[k] / rm[k] : 0, rr[k]);
            ref_prev = rm[k];
            bake_prev = bm[k];
        }
    }
    if (c->summary) fprintf(c->summary, "\n");
    if (!st) st = cu_write_file_atomic(path_csv, buf, len, err);
    free(buf);
    return st;
}

static cu_status write_index(const ctx *c, cu_error *err) {
    char path[1100];
    cu_path_join(path, sizeof path, c->d->out_dir, "index.html");
    char *buf = malloc(65536);
    if (!buf) return CU_EXIT_IO;
    size_t len = (size_t)snprintf(buf, 65536,
                                  "<!doctype html><html><head><meta charset=\"utf-8\"><title>cumulus report</title></head><body>\n"
                                  "<h1>cumulus: error against run time</h1>\n<p>cloud '%s', %d×%d px, reference %d spp on %d voxels, "
                                  "%s mode. Errors are against the path tracer from held-out observers; see docs/accuracy.md.</p>\n",
                                  c->cloud.name, c->res, c->res, c->spp, c->ref_voxels, c->d->quick ? "quick" : "full");
    const char *svgs[] = {"pareto", "pareto_self", "n", "n_vs_volume", "blend", "under", "elevation", "distance", "M", "radius",
                          "voxels", "table", "step", "absorption", NULL};
    for (int i = 0; svgs[i]; i++)
        len += (size_t)snprintf(buf + len, 65536 - len, "<h2>%s</h2><img src=\"%s.svg\" alt=\"%s\"><br>\n", svgs[i], svgs[i], svgs[i]);
    len += (size_t)snprintf(buf + len, 65536 - len, "<h2>CSV</h2><ul>\n");
    for (int i = 0; cu_report_sweeps[i]; i++)
        len += (size_t)snprintf(buf + len, 65536 - len, "<li><a href=\"%s.csv\">%s.csv</a></li>\n", cu_report_sweeps[i], cu_report_sweeps[i]);
    len += (size_t)snprintf(buf + len, 65536 - len, "</ul><p><a href=\"summary.txt\">summary.txt</a></p></body></html>\n");
    cu_status st = cu_write_file_atomic(path, buf, len, err);
    free(buf);
    return st;
}

/* ---- the report ------------------------------------------------------------------------------- */

/* The values of every sweep: the full report's or the quick one's. */
typedef struct sweeps {
    const int *n, *orders;
    const double *M, *R, *V, *T, *S, *E, *D, *tau;
    int nn, nM, nR, nV, nT, nS, nE, nD, ntau, nord;
    int neyes, nveyes; /* held-out observers of the billboard and of the volume sweeps */
} sweeps;

static sweeps sweeps_for(bool q) {
    static const int n_full[] = {4, 8, 16, 32, 64, 128}, n_quick[] = {4, 8, 32};
    static const double M_full[] = {1, 2, 3, 4, 6}, M_quick[] = {1, 3};
    static const double R_full[] = {1, 2, 4, 6, 8, 12, 16}, R_quick[] = {2, 4};
    static const double V_full[] = {25, 50, 100, 200}, V_quick[] = {25, 50};
    static const double T_full[] = {19, 91, 181, 1801, 18001, 0}, T_quick[] = {181, 0};
    static const double S_full[] = {2, 1, 0.5, 0.25}, S_quick[] = {1, 0.5};
    static const double E_full[] = {0, 15, 30, 45, 60, 75, 90}, E_quick[] = {0, 45, 90};
    static const double D_full[] = {0.25, 0.5, 1, 2, 4}, D_quick[] = {0.5, 1, 2};
    static const double tau_full[] = {1, 10, 50}, tau_quick[] = {1};
    static const int ord_full[] = {1, 2, 3, 0}, ord_quick[] = {1, 0};
    return (sweeps){.n = q ? n_quick : n_full, .nn = q ? 3 : 6,
                    .M = q ? M_quick : M_full, .nM = q ? 2 : 5,
                    .R = q ? R_quick : R_full, .nR = q ? 2 : 7,
                    .V = q ? V_quick : V_full, .nV = q ? 2 : 4,
                    .T = q ? T_quick : T_full, .nT = q ? 2 : 6,
                    .S = q ? S_quick : S_full, .nS = q ? 2 : 4,
                    .E = q ? E_quick : E_full, .nE = q ? 3 : 7,
                    .D = q ? D_quick : D_full, .nD = q ? 3 : 5,
                    .tau = q ? tau_quick : tau_full, .ntau = q ? 1 : 3,
                    .orders = q ? ord_quick : ord_full, .nord = q ? 2 : 4,
                    .neyes = q ? 1 : 4, .nveyes = q ? 1 : 2};
}

/* The context of a report of cloud d->cloud: settings, output folder, the reference's grid, the
 * summary file's header. */
static cu_status report_setup(ctx *c, const cu_report_desc *d, cu_error *err) {
    c->d = d;
    c->cloud = d->scene->clouds[d->cloud];
    c->base = cu_scene_cloud_bake(d->scene, d->cloud);
    if (c->cloud.has_phase) c->base.phase = c->cloud.phase;
    c->sun = d->scene->sun;
    c->res = d->resolution > 0 ? d->resolution : (d->quick ? 24 : 64);
    c->spp = d->ref_spp > 0 ? d->ref_spp : (d->quick ? 32 : 256);
    c->ref_voxels = d->ref_voxels > 0 ? d->ref_voxels : (d->quick ? 50 : 200);
    if (d->quick) c->base.voxels = c->base.voxels > 50 ? 50 : c->base.voxels;
    c->threads = d->threads;
    c->centre = cu_v3_from(c->cloud.position);
    c->radius = fmax(cu_cloud_bounding_radius(&c->cloud), 1.0);
    cu_status st = cu_mkdirs(d->out_dir, err);
    if (st) return st;
    if (!(c->cloud.position[1] > 0)) {
        cu_error_set(err, CU_EXIT_INPUT, "report: cloud '%s' must be above the ground", c->cloud.name);
        return CU_EXIT_INPUT;
    }
    st = cu_cloud_voxelize(&c->cloud, c->ref_voxels, c->threads, &c->ref_grid, err);
    if (st) return st;
    char spath[1100];
    cu_path_join(spath, sizeof spath, d->out_dir, "summary.txt");
    c->summary = fopen(spath, "w");
    if (c->summary)
        fprintf(c->summary, "cumulus report: cloud '%s' (%d ellipsoids, beta %g, albedo %g), %dx%d px, reference %d spp on %d voxels, "
                            "bake voxels %d, n %d, M %d, R %d, %s\n\n",
                c->cloud.name, c->cloud.ellipsoid_count, c->cloud.extinction, c->cloud.albedo, c->res, c->res, c->spp,
                c->ref_voxels, c->base.voxels, c->base.views, c->base.orders, c->base.pattern_radius, d->quick ? "quick" : "full");
    return 0;
}

/* Ring views n (paper and linear blend) and the blend sweep (n = 8, 32); *def: the view set at
 * the default n, kept for the sweeps that follow. */
static cu_status sweep_n(ctx *c, const cu_cloud_volume *cv, double load_s, const sweeps *v, const cu_v3 *eyes,
                         baked *def, cu_error *err) {
    const bool q = c->d->quick;
    row rows[MAX_ROWS], brows[MAX_ROWS];
    int nrow = 0, nbrow = 0;
    cu_status st = 0;
    for (int i = 0; i < v->nn && !st; i++) {
        baked b;
        st = bake_views(c, cv, load_s, v->n[i], &b, err);
        for (int mode = 0; mode < 2 && !st; mode++) {
            row *r = &rows[nrow++];
            memset(r, 0, sizeof *r);
            snprintf(r->series, sizeof r->series, "%s", mode ? "linear" : "paper");
            snprintf(r->value, sizeof r->value, "%d", v->n[i]);
            r->xval = v->n[i];
            r->load_s = load_s;
            st = eval_billboard(c, cv, &b, mode, CU_UNDER_CALIBRATED, eyes, v->neyes, r, err);
            if (!st && (v->n[i] == 8 || v->n[i] == 32)) brows[nbrow++] = *r;
        }
        char w[32];
        snprintf(w, sizeof w, "n=%d", v->n[i]);
        progress(c, w);
        if (!st && v->n[i] == (q ? 32 : c->base.views)) *def = b;
        else baked_free(&b);
    }
    if (!st) st = write_csv(c, "n", rows, nrow, err);
    if (!st) st = plot_rows(c, "n.svg", "ring views n: billboard vs path tracer", "bake time (s, wall)", "relative RMSE of radiance", rows, nrow, 1, 0, err);
    if (!st) st = plot_rows(c, "n_vs_volume.svg", "ring views n: billboard vs volume render (same position)", "bake time (s, wall)",
                            "relative RMSE vs volume render", rows, nrow, 1, 1, err);
    if (!st) summary_rows(c, "n", rows, nrow);
    if (!st) st = write_csv(c, "blend", brows, nbrow, err);
    if (!st) st = plot_rows(c, "blend.svg", "blend paper vs linear (n = 8, 32)", "frame time, CPU (ms)", "relative RMSE vs volume render", brows, nbrow, 2, 1, err);
    if (!st) summary_rows(c, "blend", brows, nbrow);
    return st;
}

/* Self-check of the whole billboard path (blend weights, quad frame, compositing): at a baked
 * position (ring view 0, the ring's own elevation, calibrated under: OB = 0) the frame must
 * reproduce the baked view (docs/contract.md §5.4), i.e. equal the volume render from there. */
static cu_status check_baked_position(ctx *c, const cu_cloud_volume *cv, const baked *def, cu_error *err) {
    if (!def->views) {
        cu_error_set(err, CU_EXIT_IO, "report: default view set missing");
        return CU_EXIT_IO;
    }
    row chk;
    memset(&chk, 0, sizeof chk);
    cu_v3 e0 = ring_eye(c, 0.0, 1.0, -1);
    cu_status st = eval_billboard(c, cv, def, CU_BLEND_PAPER, CU_UNDER_CALIBRATED, &e0, 1, &chk, err);
    if (c->summary && !st)
        fprintf(c->summary, "baked-position check (phi = 0, n = %d): billboard vs volume render rel RMSE %.3g, alpha RMSE vs path tracer %.4f\n\n",
                def->n, chk.rel_rmse_self, chk.m.rmse_alpha);
    if (!st && !(chk.rel_rmse_self < 1e-3)) {
        cu_error_set(err, CU_EXIT_CHECK, "report: at a baked position the billboard differs from the baked view by %g "
                                         "(relative RMSE; docs/contract.md §5.4 asks it to reproduce it)", chk.rel_rmse_self);
        st = CU_EXIT_CHECK;
    }
    return st;
}

/* Observer elevation and the under mode (paper, calibrated), with the default view set. */
static cu_status sweep_elevation(ctx *c, const cu_cloud_volume *cv, const baked *def, double load_s, const sweeps *v,
                                 cu_error *err) {
    row rows[MAX_ROWS], brows[MAX_ROWS];
    int nrow = 0, nbrow = 0;
    cu_status st = 0;
    for (int i = 0; i < v->nE && !st; i++)
        for (int mode = 0; mode < 2 && !st; mode++) {
            row *r = &rows[nrow++];
            memset(r, 0, sizeof *r);
            snprintf(r->series, sizeof r->series, "%s", mode ? "calibrated" : "paper");
            snprintf(r->value, sizeof r->value, "%g", v->E[i]);
            cu_v3 e = ring_eye(c, k_ring_phi[0], 1.0, v->E[i]);
            r->load_s = load_s;
            st = eval_billboard(c, cv, def, c->d->scene->runtime.blend, mode, &e, 1, r, err);
            if (!st && mode == CU_UNDER_CALIBRATED) brows[nbrow++] = *r;
            progress(c, "elevation");
        }
    if (!st) st = write_csv(c, "under", rows, nrow, err);
    if (!st) st = plot_rows(c, "under.svg", "under layer paper vs calibrated over elevation", "frame time, CPU (ms)", "relative RMSE vs path tracer", rows, nrow, 2, 0, err);
    if (!st) summary_rows(c, "under", rows, nrow);
    if (!st) st = write_csv(c, "elevation", brows, nbrow, err);
    if (!st) st = plot_rows(c, "elevation.svg", "observer elevation (centre seen from the eye)", "frame time, CPU (ms)", "relative RMSE vs path tracer", brows, nbrow, 2, 0, err);
    return st;
}

/* Observer distance (a multiple of the bake's view distance), with the default view set. */
static cu_status sweep_distance(ctx *c, const cu_cloud_volume *cv, const baked *def, double load_s, const sweeps *v,
                                cu_error *err) {
    row rows[MAX_ROWS];
    int nrow = 0;
    cu_status st = 0;
    for (int i = 0; i < v->nD && !st; i++) {
        row *r = &rows[nrow++];
        memset(r, 0, sizeof *r);
        double k = v->D[i];
        snprintf(r->series, sizeof r->series, "distance");
        snprintf(r->value, sizeof r->value, "%gx", k);
        cu_v3 e = ring_eye(c, k_ring_phi[0], k, -1);
        r->load_s = load_s;
        st = eval_billboard(c, cv, def, c->d->scene->runtime.blend, CU_UNDER_CALIBRATED, &e, 1, r, err);
        progress(c, "distance");
    }
    if (!st) st = write_csv(c, "distance", rows, nrow, err);
    if (!st) st = plot_rows(c, "distance.svg", "observer distance / bake view distance", "frame time, CPU (ms)", "relative RMSE vs path tracer", rows, nrow, 2, 0, err);
    if (!st) summary_rows(c, "distance", rows, nrow);
    return st;
}

/* The billboard sweeps, on one light field cv at the scene settings (loaded in load_s). */
static cu_status billboard_sweeps(ctx *c, const cu_cloud_volume *cv, double load_s, const sweeps *v, const cu_v3 *eyes,
                                  cu_error *err) {
    baked def = {0};
    cu_status st = sweep_n(c, cv, load_s, v, eyes, &def, err);
    if (!st) st = check_baked_position(c, cv, &def, err);
    if (!st) st = sweep_elevation(c, cv, &def, load_s, v, err);
    if (!st) st = sweep_distance(c, cv, &def, load_s, v, err);
    baked_free(&def);
    return st;
}

/* The volume sweeps (the light model); their points are appended to all. */
static cu_status volume_sweeps(ctx *c, const sweeps *v, const cu_v3 *eyes, row *all, int *nall, cu_error *err) {
    static const double A_all[] = {0, 1};
    cu_status st = volume_sweep(c, "M", P_M, v->M, v->nM, v->nM - 1, eyes, v->nveyes, all, nall, err);
    if (!st) st = volume_sweep(c, "radius", P_RADIUS, v->R, v->nR, v->nR - 1, eyes, v->nveyes, all, nall, err);
    if (!st) st = volume_sweep(c, "voxels", P_VOXELS, v->V, v->nV, v->nV - 1, eyes, v->nveyes, all, nall, err);
    /* the cosine table matters only near the forward peak: its sweep also looks at the cloud from
     * the anti-sun side (eye = centre − slant·L, looking toward the sun through the cloud) */
    cu_v3 teyes[2];
    {
        cu_v3 L = cu_v3_norm(cu_v3_from(c->sun.direction));
        double slant = cu_v3_len(cu_v3_sub(eyes[0], c->centre));
        teyes[0] = cu_v3_sub(c->centre, cu_v3_scale(L, slant));
        teyes[1] = eyes[0];
    }
    if (!st) st = volume_sweep(c, "table", P_TABLE, v->T, v->nT, v->nT - 1, teyes, c->d->quick ? 1 : 2, all, nall, err);
    if (!st) st = volume_sweep(c, "step", P_STEP, v->S, v->nS, v->nS - 1, eyes, v->nveyes, all, nall, err);
    if (!st) st = volume_sweep(c, "absorption", P_ABSORB, A_all, 2, 1, eyes, v->nveyes, all, nall, err);
    return st;
}

/* Pareto over every bake setting of the volume sweeps: series = sweep. */
static cu_status pareto_all(ctx *c, row *all, int nall, cu_error *err) {
    for (int i = 0; i < nall; i++) {
        char v[32], lab[80];
        memcpy(v, all[i].value, sizeof v);
        snprintf(lab, sizeof lab, "%s=%s", all[i].series, v);
        snprintf(all[i].value, sizeof all[i].value, "%.31s", lab);
    }
    cu_status st = plot_rows(c, "pareto.svg", "every bake setting: error vs cost", "bake cost: light + one view (s, wall)",
                             "relative RMSE of radiance", all, nall, 0, 0, err);
    if (!st)
        st = plot_rows(c, "pareto_self.svg", "every bake setting: error of the setting alone (vs that sweep's finest point)",
                       "bake cost: light + one view (s, wall)", "relative RMSE vs the finest setting", all, nall, 0, 1, err);
    if (!st && c->summary) {
        double xs[256], ys[256];
        bool on[256];
        for (int i = 0; i < nall; i++) { xs[i] = all[i].load_s + all[i].view_s; ys[i] = fabs(all[i].m.rel_rmse); }
        cu_report_pareto(xs, ys, nall, on);
        fprintf(c->summary, "## Pareto front over the bake settings (cost = light + one view, s; rel_rmse vs path tracer)\n");
        for (int i = 0; i < nall; i++)
            if (on[i]) fprintf(c->summary, "%-20s cost %.3f s  rel_rmse %.4f  ssim %.4f\n", all[i].value, xs[i], ys[i], all[i].m.ssim);
        fprintf(c->summary, "\n");
    }
    return st;
}

cu_status cu_report_run(const cu_report_desc *d, cu_error *err) {
    if (!d || !d->scene || !d->out_dir || d->cloud < 0 || d->cloud >= d->scene->cloud_count) {
        cu_error_set(err, CU_EXIT_INPUT, "report: --cloud: no such cloud (the scene has %d)", d && d->scene ? d->scene->cloud_count : 0);
        return CU_EXIT_INPUT;
    }
    ctx *c = calloc(1, sizeof *c);
    if (!c) return CU_EXIT_IO;
    cu_status st = report_setup(c, d, err);
    if (st) goto out;

    const sweeps v = sweeps_for(d->quick);
    cu_v3 eyes[4];
    for (int i = 0; i < 4; i++) eyes[i] = ring_eye(c, k_ring_phi[i], 1.0, -1);
    c->total = v.nn + v.nM + v.nR + 2 * v.nV + 2 * v.nT + v.nS + 2 + v.nE * 2 + v.nD + v.ntau * v.nord + 1;

    row *all = calloc(256, sizeof *all);
    int nall = 0;
    if (!all) { st = CU_EXIT_IO; goto out; }

    /* billboard sweeps share one light field at the scene settings */
    cu_cloud_volume cv;
    cu_bake_settings bs = c->base;
    bs.resolution = c->res;
    double t0 = cu_wall_seconds();
    st = cu_cloud_volume_load(&cv, &c->cloud, &bs, &c->sun, c->threads, c->d->generic_loop, NULL, err);
    if (st) { free(all); goto out; }
    double load_s = cu_wall_seconds() - t0;
    progress(c, "light field");
    st = billboard_sweeps(c, &cv, load_s, &v, eyes, err);
    cu_cloud_volume_unload(&cv);

    if (!st) st = volume_sweeps(c, &v, eyes, all, &nall, err);
    if (!st) st = pareto_all(c, all, nall, err);
    if (!st) st = orders_tau_sweep(c, v.tau, v.ntau, v.orders, v.nord, eyes[0], err);
    if (!st) st = write_index(c, err);
    if (!st && c->summary)
        fprintf(c->summary, "reference: %d images, %.1f s, mean rel_rms (per-pixel noise / mean) %.3f\n", c->ref_count,
                c->ref_seconds, c->ref_count ? c->ref_noise_sum / c->ref_count : 0.0);
    progress(c, "done");
    free(all);
out:
    if (c->summary) fclose(c->summary);
    for (int i = 0; i < c->nobs; i++) cu_ref_image_free(&c->obs[i].ref);
    cu_grid_free(&c->ref_grid);
    free(c);
    return st;
}
