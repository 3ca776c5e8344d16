/* report_light.c — the light-model sweep of `cumulus report --light-sweep` (docs/accuracy.md "Light
 * models", docs/light.md §10): each light model of the bake against the reference path tracer from
 * eight directions around the sun, on three clouds and three phase functions; error against bake
 * time with the Pareto front; the targets of docs/light.md §10 per view.
 *
 * Views, by the angle between the eye's line of sight and the direction toward the sun: 0°
 * (looking toward the sun: the sun behind the cloud), 30°, 60°, 90°, 120°, 150°, 180° (the sun
 * behind the eye), in the vertical plane through the sun, on the horizontal side s × up; and from
 * straight below. The eyes are 3000 m from the scene's cloud's centre, 2500 m from the single
 * cloud's (another cloud of the scene: 3000 m × its bounding radius over the scene cloud's), which
 * is put at (0, 1500, 0); every camera looks at the centre with a 40° vertical field of view.
 * Clouds: the scene's cloud (the embedded scene's cloud 0, `castle`), the single cloud
 * (assets/scenes/single_cloud.json), the single cloud with three times its β ("thick"), the single
 * cloud three times larger in every dimension at its own β ("big": the optical depths of "thick",
 * seen from the same 2500 m, so it spans three times the angle: ±25° of the view), and the scene's
 * cloud at β = 5/m ("<name>5", the stiff case; only when asked for). Phase functions:
 * Cornette–Shanks 0.85, Henyey–Greenstein 0.85, isotropic. The sun: the scene's direction,
 * irradiance 1, no ambient light (the sweep measures the sun's multiple scattering).
 *
 * The bake (per model) is a cu_cloud_volume lit with the model's settings, the per-view tallies of
 * ms_phase "views" made toward the sweep's eyes, rendered as `cumulus render --mode volume` does
 * (a world ray per pixel through cu_cloud_volume_trace, the flux term aimed at each eye). The truth
 * is systems/reference on the same voxels (exact phase function, all orders, seeded), as `cumulus
 * render --mode reference`. Per view, on the green channel of the premultiplied radiance:
 *   ratio      mean bake / mean reference over the pixels the reference covers (alpha > 0.5);
 *   abslog     |log ratio|;
 *   block_rmse RMSE of 4×4-pixel block means over the blocks the reference covers fully, over the
 *              reference's mean; ref_noise the same of the reference's own standard error (its
 *              per-pixel standard errors summed over the block); net_rmse sqrt(max(0, rmse² − noise²));
 *   met        abslog <= 0.08 and net_rmse <= 0.15 (the targets of docs/light.md §10).
 * Costs: light_s = the bake's light (voxelise, scatter, sample volume: cu_cloud_volume_load with the
 * bake's own 33 view tallies), ring_view_s = one ring view of the bake ray cast at bake_resolution,
 * bake_s = light_s + (views + 1)·ring_view_s (an estimate of the whole bake of the cloud).
 * Every file is written atomically; the error figures do not depend on the thread count.
 */
#include <math.h>
#include <stdint.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "cloud_bake/bake.h"
#include "cloud_model/cloud_model.h"
#include "core/util.h"
#include "reference/reference.h"
#include "report/report.h"

const char *const cu_report_light_views[CU_REPORT_LIGHT_VIEWS] = {"0", "30", "60", "90", "120", "150", "180", "below"};
static const double k_angles[7] = {0, 30, 60, 90, 120, 150, 180};

#define TARGET_ABSLOG 0.08
#define TARGET_NET_RMSE 0.15
#define MAX_MODELS CU_REPORT_LIGHT_MAX_MODELS
#define MAX_CASES 16

/* ---- what is swept --------------------------------------------------------------------------- */

typedef struct model {
    char name[16];
    cu_bake_settings s;
} model;

typedef struct lcase {
    char cloud[CU_NAME_MAX + 2], phase[4];
    cu_cloud_desc c;
    cu_phase_desc ph;
    double dist;
    cu_ellipsoid *owned; /* "big": its scaled ellipsoids (freed with the run), else NULL */
} lcase;

/* The sweep's bake settings before the model's: the default scene's geometry of the bake. */
static cu_bake_settings base_settings(const cu_phase_desc *ph) {
    cu_scene def;
    memset(&def, 0, sizeof def);
    cu_scene_defaults(&def);
    cu_bake_settings b = def.bake;
    b.views = 32;
    b.resolution = 256;
    b.voxels = 100;
    b.view_distance = 3000;
    b.absorption = CU_ABSORB_UPSTREAM;
    b.ray_step = 1;
    b.phase = *ph;
    b.phase.table_size = 0;
    return b;
}

/* paper: the reference pattern, M 3, R 4, isotropic ms; flux: photons 10⁵, M 32, ms_voxels 32, the
 * P1 flux term (docs/light.md §9); deltam: flux with ms_peak delta-m; views: the photons' per-view
 * tallies, M 64 (the default scene's); views_xN: those with N (2..100) times the photons; views_mN: on N (4..256) ms cells a side; views_mNxK: on N cells with K times the photons; truncN: flux with the
 * peak truncated at N degrees. */
#define LIGHT_SWEEP_MS_CELL 60.0 /* m: the default scene's bake.ms_cell (docs/light.md §10, "Session 7, large clouds") */

static bool model_make(const char *name, const cu_phase_desc *ph, model *m) {
    cu_bake_settings b = base_settings(ph);
    int a = 0, x = 0, mc = 0;
    char tail = 0;
    if (!strcmp(name, "paper")) {
        b.orders = 3;
        b.pattern_radius = 4;
    } else if (!strcmp(name, "flux") || !strcmp(name, "deltam") || !strcmp(name, "views") ||
               (sscanf(name, "trunc%d%c", &a, &tail) == 1 && a > 0 && a < 90) ||
               (sscanf(name, "views_x%d%c", &x, &tail) == 1 && x >= 2 && x <= 100) ||
               (sscanf(name, "views_m%d%c", &mc, &tail) == 1 && mc >= 4 && mc <= 256) ||
               (sscanf(name, "views_m%dx%d%c", &mc, &x, &tail) == 2 && mc >= 4 && mc <= 256 && x >= 2 && x <= 100)) {
        b.orders = 32;
        b.pattern_radius = 16;
        b.ms_phase = CU_MS_FLUX;
        b.ms_voxels = 32;
        b.ms_photons = 100000;
        if (!strcmp(name, "deltam")) b.ms_peak = CU_MS_PEAK_DELTA_M;
        if (!strcmp(name, "views") || x || mc) b.ms_phase = CU_MS_VIEWS;
        if (mc) b.ms_voxels = mc; /* views_mN: the tallies on N ms cells a side (the grid's error) */
        if (b.ms_phase == CU_MS_VIEWS) {
            b.orders = 64;   /* the default scene's: an isotropic photon in the castle needs more than 32 */
            if (!mc) b.ms_cell = LIGHT_SWEEP_MS_CELL; /* the default scene's bake.ms_cell */
        }
        if (x) b.ms_photons = 100000 * x; /* views_xN: the same tallies with N times the photons (noise against bias) */
        if (a > 0) {
            b.ms_peak = CU_MS_PEAK_TRUNCATED;
            b.ms_peak_angle = a;
        }
    } else {
        return false;
    }
    snprintf(m->name, sizeof m->name, "%s", name);
    m->s = b;
    return true;
}

static bool phase_make(const char *name, cu_phase_desc *ph) {
    memset(ph, 0, sizeof *ph);
    ph->g = 0.85;
    if (!strcmp(name, "cs")) ph->model = CU_PHASE_CORNETTE_SHANKS;
    else if (!strcmp(name, "hg")) ph->model = CU_PHASE_HENYEY_GREENSTEIN;
    else if (!strcmp(name, "iso")) ph->model = CU_PHASE_ISOTROPIC;
    else return false;
    return true;
}

/* "CLOUD-PHASE": CLOUD the name of one of the scene's clouds, single, thick, big or <name>5 (the
 * scene's cloud d->scene_cloud at β = 5/m). */
static bool case_make(const cu_report_light_desc *d, const char *spec, lcase *k) {
    memset(k, 0, sizeof *k);
    const char *dash = strrchr(spec, '-');
    if (!dash || dash == spec || (size_t)(dash - spec) >= sizeof k->cloud) return false;
    memcpy(k->cloud, spec, (size_t)(dash - spec));
    k->cloud[dash - spec] = 0;
    if (!phase_make(dash + 1, &k->ph)) return false;
    snprintf(k->phase, sizeof k->phase, "%s", dash + 1);
    char stiff[CU_NAME_MAX + 2];
    snprintf(stiff, sizeof stiff, "%s5", d->scene_cloud->name);
    const cu_cloud_desc *named = NULL;
    for (int i = 0; i < d->scene_cloud_count && !named; i++)
        if (!strcmp(k->cloud, d->scene_clouds[i].name)) named = &d->scene_clouds[i];
    if (!named && !strcmp(k->cloud, d->scene_cloud->name)) named = d->scene_cloud;
    if (named) { /* framed as the scene's cloud is: 3000 m for it, in proportion to the bounding radius for the others */
        k->c = *named;
        k->dist = 3000;
        if (named != d->scene_cloud && strcmp(named->name, d->scene_cloud->name))
            k->dist = 3000 * fmax(cu_cloud_bounding_radius(named), 1.0) / fmax(cu_cloud_bounding_radius(d->scene_cloud), 1.0);
    } else if (!strcmp(k->cloud, stiff)) {
        k->c = *d->scene_cloud;
        k->dist = 3000;
        k->c.extinction = 5.0;
    } else if (!strcmp(k->cloud, "single") || !strcmp(k->cloud, "thick")) {
        k->c = *d->single_cloud;
        k->dist = 2500;
        if (!strcmp(k->cloud, "thick")) k->c.extinction *= 3;
    } else if (!strcmp(k->cloud, "big")) { /* every centre and half-axis ×3, β and densities the single cloud's */
        k->c = *d->single_cloud;
        k->dist = 2500;
        int n = k->c.ellipsoid_count;
        if (n > 0 && !(k->owned = malloc((size_t)n * sizeof *k->owned))) return false;
        for (int i = 0; i < n; i++) {
            k->owned[i] = k->c.ellipsoids[i];
            for (int a = 0; a < 3; a++) k->owned[i].center[a] *= 3, k->owned[i].radii[a] *= 3;
        }
        k->c.ellipsoids = k->owned;
    } else {
        return false;
    }
    k->c.position[0] = 0;
    k->c.position[1] = 1500;
    k->c.position[2] = 0;
    k->c.has_bake = false;
    k->c.has_phase = false;
    return true;
}

/* The eyes of the eight views about centre (the sun's direction sun). */
static void sweep_eyes(cu_v3 centre, cu_v3 sun, double dist, cu_v3 eyes[CU_REPORT_LIGHT_VIEWS]) {
    cu_v3 s = cu_v3_norm(sun);
    cu_v3 e = cu_v3_norm(cu_v3_make(-s.z, 0, s.x)); /* s × up: horizontal, perpendicular to s */
    for (int i = 0; i < 7; i++) {
        double t = k_angles[i] * CU_DEG;
        cu_v3 u = cu_v3_add(cu_v3_scale(s, -cos(t)), cu_v3_scale(e, sin(t))); /* from the cloud to the eye */
        eyes[i] = cu_v3_add(centre, cu_v3_scale(u, dist));
    }
    eyes[7] = cu_v3_make(centre.x, centre.y - dist, centre.z + 0.05 * dist);
}

/* ---- list parsing ---------------------------------------------------------------------------- */

/* Split a comma list into items (at most cap, each < isz). Returns the count, or -1. */
static int split(const char *list, char items[][32], int cap) {
    int n = 0;
    const char *p = list;
    while (*p) {
        const char *q = strchr(p, ',');
        size_t len = q ? (size_t)(q - p) : strlen(p);
        if (len == 0 || len >= 32 || n >= cap) return -1;
        memcpy(items[n], p, len);
        items[n][len] = 0;
        n++;
        if (!q) break;
        p = q + 1;
        if (!*p) return -1;
    }
    return n;
}

/* ---- rendering ------------------------------------------------------------------------------- */

typedef struct vol_ctx {
    const cu_cloud_volume *cv;
    const cu_camera *cam;
    float *g; /* green of the premultiplied radiance (per unit I0) */
} vol_ctx;

static void vol_row(void *vctx, int y, int thread) {
    (void)thread;
    vol_ctx *c = vctx;
    const cu_camera *cam = c->cam;
    const cu_cloud_volume *cv = c->cv;
    for (int x = 0; x < cam->width; x++) {
        cu_v3 d = cu_camera_ray(cam, x + 0.5, y + 0.5);
        double rad = 0;
        /* the bounding-sphere test of `render --mode volume` */
        cu_v3 oc = cu_v3_sub(cv->position, cam->eye);
        double t = cu_v3_dot(oc, d), r = cv->radius + 2.0 * cv->grid.voxel;
        if (!(cu_v3_dot(oc, oc) - t * t > r * r) && (t > 0 || cu_v3_dot(oc, oc) <= r * r)) {
            cu_ray_result rr;
            cu_cloud_volume_trace(cv, cam->eye, d, &rr);
            rad = rr.radiance;
        }
        c->g[(size_t)y * (size_t)cam->width + (size_t)x] = (float)rad;
    }
}

/* ---- metrics --------------------------------------------------------------------------------- */

static void view_metrics(const cu_ref_image *ref, const float *vol, cu_report_light_row *r) {
    const int w = ref->width, h = ref->height;
    double sr = 0, sv = 0;
    int npx = 0;
    for (int i = 0; i < w * h; i++)
        if (ref->alpha[i] > 0.5f) {
            sr += ref->radiance[3 * i + 1];
            sv += vol[i];
            npx++;
        }
    double mr = sr / (npx > 0 ? npx : 1), mv = sv / (npx > 0 ? npx : 1);
    double se = 0, fl = 0;
    int nb = 0;
    for (int by = 0; by + 3 < h; by += 4)
        for (int bx = 0; bx + 3 < w; bx += 4) {
            bool full = true;
            for (int j = 0; j < 4 && full; j++)
                for (int i = 0; i < 4; i++)
                    if (!(ref->alpha[(by + j) * w + bx + i] > 0.5f)) { full = false; break; }
            if (!full) continue;
            double br = 0, bv = 0, f = 0;
            for (int j = 0; j < 4; j++)
                for (int i = 0; i < 4; i++) {
                    int p = (by + j) * w + bx + i;
                    br += ref->radiance[3 * p + 1];
                    bv += vol[p];
                    double s = ref->stderr_rgb[3 * p + 1];
                    f += s * s;
                }
            br /= 16;
            bv /= 16;
            se += (bv - br) * (bv - br);
            fl += f / 256.0;
            nb++;
        }
    r->ref_mean = mr;
    r->bake_mean = mv;
    r->pixels = npx;
    r->blocks = nb;
    r->ratio = mr > 0 ? mv / mr : NAN;
    r->abslog = r->ratio > 0 ? fabs(log(r->ratio)) : INFINITY;
    r->block_rmse = nb && mr > 0 ? sqrt(se / nb) / mr : NAN;
    r->ref_noise = nb && mr > 0 ? sqrt(fl / nb) / mr : NAN;
    double n = isfinite(r->ref_noise) ? r->ref_noise : 0;
    r->net_rmse = isfinite(r->block_rmse) ? sqrt(fmax(0.0, r->block_rmse * r->block_rmse - n * n)) : NAN;
    r->met = r->abslog <= TARGET_ABSLOG && r->net_rmse <= TARGET_NET_RMSE;
}

/* ---- the run --------------------------------------------------------------------------------- */

typedef struct run {
    const cu_report_light_desc *d;
    int w, h, spp, threads, bake_res;
    cu_sun sun;
    model models[MAX_MODELS];
    int nmodels;
    lcase cases[MAX_CASES];
    int ncases;
    int views[CU_REPORT_LIGHT_VIEWS]; /* indices into cu_report_light_views */
    int nviews;
    int step, steps;
    double t0;
} run;

static void say(run *r, const char *fmt, ...) __attribute__((format(printf, 2, 3)));
static void say(run *r, const char *fmt, ...) {
    if (!r->d->progress) return;
    va_list ap;
    va_start(ap, fmt);
    fprintf(stderr, "light sweep [%d/%d, %.0f s] ", r->step, r->steps, cu_wall_seconds() - r->t0);
    vfprintf(stderr, fmt, ap);
    fputc('\n', stderr);
    fflush(stderr);
    va_end(ap);
}

static cu_status setup(run *r, const cu_report_light_desc *d, cu_error *err) {
    memset(r, 0, sizeof *r);
    cu_status st;
    r->d = d;
    if (!d->scene_cloud || !d->single_cloud || !d->sun || !d->out_dir) {
        cu_error_set(err, CU_EXIT_INPUT, "report: light sweep: the scene's cloud, the single cloud, the sun and --out are needed");
        return CU_EXIT_INPUT;
    }
    r->w = d->width > 0 ? d->width : (d->quick ? 64 : 96);
    r->h = r->w * 3 / 4;
    if (r->w % 4 || r->h < 4) {
        cu_error_set(err, CU_EXIT_INPUT, "--resolution: %d: the light sweep's images need a width divisible by 4 (height 3/4 of it)", r->w);
        return CU_EXIT_INPUT;
    }
    r->spp = d->ref_spp > 0 ? d->ref_spp : (d->quick ? 32 : 64);
    r->threads = d->threads;
    r->bake_res = d->bake_resolution > 0 ? d->bake_resolution : (d->quick ? 64 : 256);
    r->sun = *d->sun;
    for (int k = 0; k < 3; k++) r->sun.irradiance[k] = 1;
    r->sun.ambient[0] = r->sun.ambient[1] = 0;
    char items[MAX_CASES > MAX_MODELS ? MAX_CASES : MAX_MODELS][32];
    const char *ml = d->models && *d->models ? d->models : (d->quick ? "paper,flux,views" : "paper,flux,deltam,views");
    int n = split(ml, items, MAX_MODELS), bad = -1;
    cu_phase_desc cs = {.model = CU_PHASE_CORNETTE_SHANKS, .g = 0.85};
    for (int i = 0; i < n && bad < 0; i++) {
        if (!model_make(items[i], &cs, &r->models[i])) bad = i;
        for (int j = 0; bad < 0 && j < i; j++)
            if (!strcmp(items[i], items[j])) bad = i;
    }
    if (n <= 0 || bad >= 0) {
        cu_error_set(err, CU_EXIT_INPUT, "--models: %s: a comma list of paper, flux, deltam, views, views_xN (N in 2..100), views_mN (N in 4..256), views_mNxK, truncN (N in 1..89 degrees), each once%s%s",
                     ml, bad >= 0 ? "; not this one: " : "", bad >= 0 ? items[bad] : "");
        return CU_EXIT_INPUT;
    }
    r->nmodels = n;
    char quick_cases[3][CU_NAME_MAX + 8], full_cases[12][CU_NAME_MAX + 8];
    const char *sc = d->scene_cloud->name;
    snprintf(quick_cases[0], sizeof quick_cases[0], "single-iso");
    snprintf(quick_cases[1], sizeof quick_cases[1], "single-hg");
    snprintf(quick_cases[2], sizeof quick_cases[2], "%s-cs", sc);
    static const char *const clouds[4] = {NULL, "single", "thick", "big"}, *const phases[3] = {"cs", "hg", "iso"};
    for (int c = 0; c < 4; c++)
        for (int p = 0; p < 3; p++) snprintf(full_cases[3 * c + p], sizeof full_cases[0], "%s-%s", c ? clouds[c] : sc, phases[p]);
    if (d->cases && *d->cases) {
        n = split(d->cases, items, MAX_CASES);
        for (int i = 0; i < n; i++)
            if (!case_make(d, items[i], &r->cases[i])) {
                cu_error_set(err, CU_EXIT_INPUT, "--cases: %s: not a case (CLOUD-PHASE, CLOUD a cloud of the scene, single, thick, big or %s5, PHASE cs, hg or iso)",
                             items[i], sc);
                return CU_EXIT_INPUT;
            }
        if (n <= 0) {
            cu_error_set(err, CU_EXIT_INPUT, "--cases: %s: a comma list of CLOUD-PHASE", d->cases);
            return CU_EXIT_INPUT;
        }
        r->ncases = n;
    } else {
        r->ncases = d->quick ? 3 : 12;
        for (int i = 0; i < r->ncases; i++) case_make(d, d->quick ? quick_cases[i] : full_cases[i], &r->cases[i]);
    }
    if (d->views && *d->views) {
        n = split(d->views, items, CU_REPORT_LIGHT_VIEWS);
        for (int i = 0; i < n; i++) {
            int k = 0;
            while (k < CU_REPORT_LIGHT_VIEWS && strcmp(items[i], cu_report_light_views[k])) k++;
            for (int j = 0; j < i && k < CU_REPORT_LIGHT_VIEWS; j++)
                if (r->views[j] == k) k = CU_REPORT_LIGHT_VIEWS;
            if (k == CU_REPORT_LIGHT_VIEWS) { n = -1; break; }
            r->views[i] = k;
        }
        if (n <= 0) {
            cu_error_set(err, CU_EXIT_INPUT, "--views: %s: a comma list of 0, 30, 60, 90, 120, 150, 180, below, each once", d->views);
            return CU_EXIT_INPUT;
        }
        r->nviews = n;
    } else {
        r->nviews = CU_REPORT_LIGHT_VIEWS;
        for (int i = 0; i < r->nviews; i++) r->views[i] = i;
    }
    for (int i = 0; i < r->ncases; i++)
        for (int m = 0; m < r->nmodels; m++) {
            model mm;
            model_make(r->models[m].name, &r->cases[i].ph, &mm);
            char msg[256];
            if (cu_bake_settings_problem(&mm.s, msg, sizeof msg)) {
                cu_error_set(err, CU_EXIT_INPUT, "--models: %s: %s", mm.name, msg);
                return CU_EXIT_INPUT;
            }
        }
    r->steps = r->ncases * (1 + r->nmodels);
    r->t0 = cu_wall_seconds();
    if (d->ref_cache && (st = cu_mkdirs(d->ref_cache, err))) return st;
    return cu_mkdirs(d->out_dir, err);
}

/* The cases' own storage (setup zeroes the run, so the cases not made hold NULL). */
static void cases_free(run *r) {
    for (int i = 0; i < MAX_CASES; i++) free(r->cases[i].owned), r->cases[i].owned = NULL;
}

/* The reference cache (--ref-cache DIR): one file per case and view, named by the case, the view,
 * the size, the samples and a hash of what the image depends on (the voxels' density, β, ω, the
 * phase function, the sun, the eye, the seed); the file holds that key again and is used only when
 * it matches bit for bit, else the image is rendered and the file written (atomically). */
#define REF_KEY 16
#define REF_MAGIC 0x31464552u /* "REF1" */
static uint64_t ref_hash(const double *key) {
    uint64_t h = 1469598103934665603ull;
    const unsigned char *b = (const unsigned char *)key;
    for (size_t i = 0; i < REF_KEY * sizeof(double); i++) h = (h ^ b[i]) * 1099511628211ull;
    return h;
}

static void ref_key(const run *r, const lcase *k, const cu_grid *g, const cu_ref_render_desc *q, double key[REF_KEY]) {
    memset(key, 0, REF_KEY * sizeof(double));
    uint64_t dh = 1469598103934665603ull; /* the voxels' density, byte by byte */
    const size_t n = (size_t)g->nx * (size_t)g->ny * (size_t)g->nz;
    const unsigned char *b = (const unsigned char *)g->density;
    for (size_t i = 0; i < n * sizeof(float); i++) dh = (dh ^ b[i]) * 1099511628211ull;
    key[0] = (double)(dh >> 11), key[1] = g->voxel, key[2] = k->c.extinction, key[3] = k->c.albedo;
    key[4] = k->ph.model, key[5] = k->ph.g, key[6] = r->sun.direction[0], key[7] = r->sun.direction[1];
    key[8] = r->sun.direction[2], key[9] = q->eye[0], key[10] = q->eye[1], key[11] = q->eye[2];
    key[12] = (double)q->seed, key[13] = q->spp, key[14] = q->width, key[15] = q->height;
}

static bool ref_load(const char *path, const double *key, int w, int h, cu_ref_image *img) {
    cu_error e = {0};
    size_t size = 0, np = (size_t)w * (size_t)h;
    const size_t want = sizeof(uint32_t) + REF_KEY * sizeof(double) + 8 * np * sizeof(float);
    char *buf = cu_read_file(path, &size, want, &e);
    if (!buf) return false;
    uint32_t magic;
    memcpy(&magic, buf, sizeof magic);
    bool ok = size == want && magic == REF_MAGIC && !memcmp(buf + sizeof magic, key, REF_KEY * sizeof(double));
    memset(img, 0, sizeof *img);
    if (ok) {
        img->width = w, img->height = h, img->spp = (int)key[13];
        img->radiance = malloc(3 * np * sizeof(float)), img->alpha = malloc(np * sizeof(float));
        img->stderr_rgb = malloc(3 * np * sizeof(float)), img->alpha_stderr = malloc(np * sizeof(float));
        ok = img->radiance && img->alpha && img->stderr_rgb && img->alpha_stderr;
        if (ok) {
            const char *p = buf + sizeof magic + REF_KEY * sizeof(double);
            memcpy(img->radiance, p, 3 * np * sizeof(float)), p += 3 * np * sizeof(float);
            memcpy(img->alpha, p, np * sizeof(float)), p += np * sizeof(float);
            memcpy(img->stderr_rgb, p, 3 * np * sizeof(float)), p += 3 * np * sizeof(float);
            memcpy(img->alpha_stderr, p, np * sizeof(float));
        } else {
            cu_ref_image_free(img);
        }
    }
    free(buf);
    return ok;
}

static cu_status ref_save(const char *path, const double *key, const cu_ref_image *img, cu_error *err) {
    const size_t np = (size_t)img->width * (size_t)img->height;
    const size_t size = sizeof(uint32_t) + REF_KEY * sizeof(double) + 8 * np * sizeof(float);
    char *buf = malloc(size), *p = buf;
    if (!buf) {
        cu_error_set(err, CU_EXIT_IO, "report: out of memory");
        return CU_EXIT_IO;
    }
    const uint32_t magic = REF_MAGIC;
    memcpy(p, &magic, sizeof magic), p += sizeof magic;
    memcpy(p, key, REF_KEY * sizeof(double)), p += REF_KEY * sizeof(double);
    memcpy(p, img->radiance, 3 * np * sizeof(float)), p += 3 * np * sizeof(float);
    memcpy(p, img->alpha, np * sizeof(float)), p += np * sizeof(float);
    memcpy(p, img->stderr_rgb, 3 * np * sizeof(float)), p += 3 * np * sizeof(float);
    memcpy(p, img->alpha_stderr, np * sizeof(float));
    cu_status st = cu_write_file_atomic(path, buf, size, err);
    free(buf);
    return st;
}

/* The references of one case: one image per view. */
static cu_status case_references(run *r, const lcase *k, const cu_v3 *eyes, cu_ref_image *refs, cu_error *err) {
    cu_grid grid = {0};
    int voxels = r->d->ref_voxels > 0 ? r->d->ref_voxels : 100;
    cu_status st = cu_cloud_voxelize(&k->c, voxels, r->threads, &grid, err);
    if (st) return st;
    cu_ref_cloud_desc rc = {.grid = &grid, .yaw = k->c.yaw, .extinction = k->c.extinction, .albedo = k->c.albedo, .phase = k->ph};
    memcpy(rc.position, k->c.position, sizeof rc.position);
    cu_ref_desc rd = {.clouds = &rc, .cloud_count = 1};
    memcpy(rd.sun_dir, r->sun.direction, sizeof rd.sun_dir);
    memcpy(rd.irradiance, r->sun.irradiance, sizeof rd.irradiance);
    cu_ref_scene *rs = NULL;
    for (int v = 0; v < r->nviews && !st; v++) {
        cu_v3 e = eyes[r->views[v]];
        cu_ref_render_desc q = {.fov = 40, .width = r->w, .height = r->h, .spp = r->spp, .seed = r->d->seed ? r->d->seed : 1,
                                .threads = r->threads, .quiet = true};
        q.eye[0] = e.x, q.eye[1] = e.y, q.eye[2] = e.z;
        memcpy(q.look, k->c.position, sizeof q.look);
        char path[1200] = "";
        double key[REF_KEY];
        if (r->d->ref_cache) {
            ref_key(r, k, &grid, &q, key);
            snprintf(path, sizeof path, "%s/%s-%s-%s-%dx%d-%dspp-%016llx.ref", r->d->ref_cache, k->cloud, k->phase,
                     cu_report_light_views[r->views[v]], r->w, r->h, r->spp, (unsigned long long)ref_hash(key));
            if (ref_load(path, key, r->w, r->h, &refs[v])) continue;
        }
        if (!rs && (st = cu_ref_scene_make(&rs, &rd, err))) break;
        st = cu_ref_render(rs, &q, &refs[v], err);
        if (!st && *path) st = ref_save(path, key, &refs[v], err);
    }
    cu_ref_scene_destroy(rs);
    cu_grid_free(&grid);
    return st;
}

/* One model on one case: its bake's light and one ring view timed, then each view's image. */
static cu_status case_model(run *r, const lcase *k, const model *m, const cu_v3 *eyes, const cu_ref_image *refs,
                            cu_report_light_row *rows, cu_error *err) {
    const cu_report_light_desc *d = r->d;
    cu_v3 toward[CU_REPORT_LIGHT_VIEWS];
    for (int v = 0; v < r->nviews; v++) toward[v] = eyes[r->views[v]];
    cu_bake_settings s = m->s;
    s.resolution = r->bake_res;
    cu_cloud_volume cv;
    double t0 = cu_wall_seconds();
    cu_status st = cu_cloud_volume_load_toward(&cv, &k->c, &s, &r->sun, toward, r->nviews, r->threads, d->generic_loop, NULL, err);
    if (st) return st;
    double light_s = cu_wall_seconds() - t0;
    /* the bake's own light: with per-view tallies it tallies toward its 33 views, not the sweep's */
    cu_cloud_volume bake_cv, *bcv = &cv;
    if (s.ms_phase == CU_MS_VIEWS) {
        t0 = cu_wall_seconds();
        st = cu_cloud_volume_load(&bake_cv, &k->c, &s, &r->sun, r->threads, d->generic_loop, NULL, err);
        if (st) {
            cu_cloud_volume_unload(&cv);
            return st;
        }
        light_s = cu_wall_seconds() - t0;
        bcv = &bake_cv;
    }
    cu_bake_view bv;
    cu_image img = {0};
    t0 = cu_wall_seconds();
    st = cu_bake_ring_view(&k->c, bcv->radius, &s, 0, &bv, err);
    if (!st) st = cu_bake_view_render(bcv, &bv, r->threads, &img, NULL, err);
    double ring_s = cu_wall_seconds() - t0;
    cu_image_free(&img);
    if (bcv != &cv) cu_cloud_volume_unload(&bake_cv);
    float *g = malloc(sizeof(float) * (size_t)r->w * (size_t)r->h);
    if (!st && !g) {
        cu_error_set(err, CU_EXIT_IO, "report: out of memory");
        st = CU_EXIT_IO;
    }
    for (int v = 0; v < r->nviews && !st; v++) {
        cu_camera cam = cu_camera_look(toward[v], cu_v3_from(k->c.position), 40, r->w, r->h);
        t0 = cu_wall_seconds();
        cu_cloud_volume_aim(&cv, cam.eye, cam.fwd, r->threads);
        vol_ctx vc = {&cv, &cam, g};
        cu_parallel_for(r->h, r->threads, vol_row, &vc);
        double view_s = cu_wall_seconds() - t0;
        cu_report_light_row *row = &rows[v];
        memset(row, 0, sizeof *row);
        snprintf(row->cloud, sizeof row->cloud, "%s", k->cloud);
        snprintf(row->phase, sizeof row->phase, "%s", k->phase);
        snprintf(row->view, sizeof row->view, "%s", cu_report_light_views[r->views[v]]);
        snprintf(row->model, sizeof row->model, "%s", m->name);
        view_metrics(&refs[v], g, row);
        row->light_s = light_s;
        row->ring_view_s = ring_s;
        row->bake_s = light_s + (s.views + 1) * ring_s;
        row->view_s = view_s;
    }
    free(g);
    cu_cloud_volume_unload(&cv);
    return st;
}

/* ---- summaries ------------------------------------------------------------------------------- */

typedef struct msum {
    double mean_abslog, max_abslog, mean_rmse, max_rmse, mean_net, max_net, mean_bake_s, mean_light_s;
    int met, n;
    bool front;
} msum;

static void summarise(const cu_report_light_result *res, const char *model, const char *cloud, const char *phase,
                      const char *view, msum *s) {
    memset(s, 0, sizeof *s);
    for (int i = 0; i < res->nrows; i++) {
        const cu_report_light_row *r = &res->rows[i];
        if ((model && strcmp(r->model, model)) || (cloud && strcmp(r->cloud, cloud)) || (phase && strcmp(r->phase, phase)) ||
            (view && strcmp(r->view, view)))
            continue;
        s->mean_abslog += r->abslog;
        s->max_abslog = fmax(s->max_abslog, r->abslog);
        s->mean_rmse += r->block_rmse;
        s->max_rmse = fmax(s->max_rmse, r->block_rmse);
        s->mean_net += r->net_rmse;
        s->max_net = fmax(s->max_net, r->net_rmse);
        s->mean_bake_s += r->bake_s;
        s->mean_light_s += r->light_s;
        s->met += r->met;
        s->n++;
    }
    if (s->n) {
        s->mean_abslog /= s->n;
        s->mean_rmse /= s->n;
        s->mean_net /= s->n;
        s->mean_bake_s /= s->n;
        s->mean_light_s /= s->n;
    }
}

typedef struct buf {
    char *p;
    size_t n, cap;
    bool oom;
} buf;

static void bprintf(buf *b, const char *fmt, ...) __attribute__((format(printf, 2, 3)));
static void bprintf(buf *b, const char *fmt, ...) {
    if (b->oom) return;
    for (;;) {
        va_list ap;
        va_start(ap, fmt);
        int k = vsnprintf(b->p ? b->p + b->n : NULL, b->p ? b->cap - b->n : 0, fmt, ap);
        va_end(ap);
        if (k < 0) { b->oom = true; return; }
        if (b->p && b->n + (size_t)k < b->cap) { b->n += (size_t)k; return; }
        size_t cap = (b->cap ? b->cap * 2 : 4096) + (size_t)k;
        char *p = realloc(b->p, cap);
        if (!p) { b->oom = true; return; }
        b->p = p;
        b->cap = cap;
    }
}

static cu_status bwrite(buf *b, const char *dir, const char *name, cu_error *err) {
    char path[1100];
    cu_path_join(path, sizeof path, dir, name);
    cu_status st;
    if (b->oom) {
        cu_error_set(err, CU_EXIT_IO, "%s: out of memory", path);
        st = CU_EXIT_IO;
    } else {
        st = cu_write_file_atomic(path, b->p ? b->p : "", b->n, err);
    }
    free(b->p);
    memset(b, 0, sizeof *b);
    return st;
}

/* A figure in JSON: non-finite values are null. */
static void jnum(buf *b, const char *key, double v, bool comma) {
    if (isfinite(v)) bprintf(b, "\"%s\": %.6g%s", key, v, comma ? ", " : "");
    else bprintf(b, "\"%s\": null%s", key, comma ? ", " : "");
}

static const char *const k_csv_header =
    "cloud,phase,view,model,ref_mean,bake_mean,ratio,abslog,block_rmse,ref_noise,net_rmse,met,pixels,blocks,light_s,"
    "ring_view_s,bake_s,view_s";

static cu_status write_outputs(const run *r, cu_report_light_result *res, cu_error *err) {
    const char *dir = r->d->out_dir;
    msum ms[MAX_MODELS];
    double xs[MAX_MODELS], ys[MAX_MODELS];
    bool on[MAX_MODELS];
    for (int m = 0; m < r->nmodels; m++) {
        summarise(res, r->models[m].name, NULL, NULL, NULL, &ms[m]);
        xs[m] = ms[m].mean_bake_s;
        ys[m] = ms[m].mean_abslog;
    }
    cu_report_pareto(xs, ys, r->nmodels, on);
    for (int m = 0; m < r->nmodels; m++) ms[m].front = on[m];
    for (int m = 0; m < r->nmodels; m++) res->met[m] = ms[m].met, res->front[m] = on[m];

    /* CSV: one row per view, case and model */
    buf b = {0};
    bprintf(&b, "%s\n", k_csv_header);
    for (int i = 0; i < res->nrows; i++) {
        const cu_report_light_row *x = &res->rows[i];
        bprintf(&b, "%s,%s,%s,%s,%.6g,%.6g,%.6g,%.6g,%.6g,%.6g,%.6g,%d,%d,%d,%.4f,%.4f,%.4f,%.4f\n", x->cloud, x->phase, x->view,
                x->model, x->ref_mean, x->bake_mean, x->ratio, x->abslog, x->block_rmse, x->ref_noise, x->net_rmse, x->met ? 1 : 0,
                x->pixels, x->blocks, x->light_s, x->ring_view_s, x->bake_s, x->view_s);
    }
    cu_status st = bwrite(&b, dir, "light_sweep.csv", err);

    /* JSON: the settings, per model (with the Pareto front), per case and model, and every row */
    if (!st) {
        bprintf(&b, "{\"sweep\": \"light\", \"quick\": %s, \"width\": %d, \"height\": %d, \"ref_spp\": %d, \"bake_resolution\": %d, "
                    "\"targets\": {\"abslog\": %g, \"net_rmse\": %g},\n \"models\": [",
                r->d->quick ? "true" : "false", r->w, r->h, r->spp, r->bake_res, TARGET_ABSLOG, TARGET_NET_RMSE);
        for (int m = 0; m < r->nmodels; m++) {
            bprintf(&b, "%s\n  {\"model\": \"%s\", ", m ? "," : "", r->models[m].name);
            jnum(&b, "mean_abslog", ms[m].mean_abslog, true);
            jnum(&b, "max_abslog", ms[m].max_abslog, true);
            jnum(&b, "mean_block_rmse", ms[m].mean_rmse, true);
            jnum(&b, "max_block_rmse", ms[m].max_rmse, true);
            jnum(&b, "mean_net_rmse", ms[m].mean_net, true);
            jnum(&b, "max_net_rmse", ms[m].max_net, true);
            jnum(&b, "mean_light_s", ms[m].mean_light_s, true);
            jnum(&b, "mean_bake_s", ms[m].mean_bake_s, true);
            bprintf(&b, "\"met\": %d, \"views\": %d, \"pareto\": %s}", ms[m].met, ms[m].n, ms[m].front ? "true" : "false");
        }
        bprintf(&b, "],\n \"cases\": [");
        for (int k = 0; k < r->ncases; k++)
            for (int m = 0; m < r->nmodels; m++) {
                msum s;
                summarise(res, r->models[m].name, r->cases[k].cloud, r->cases[k].phase, NULL, &s);
                bprintf(&b, "%s\n  {\"cloud\": \"%s\", \"phase\": \"%s\", \"model\": \"%s\", ", k || m ? "," : "", r->cases[k].cloud,
                        r->cases[k].phase, r->models[m].name);
                jnum(&b, "mean_abslog", s.mean_abslog, true);
                jnum(&b, "max_abslog", s.max_abslog, true);
                jnum(&b, "max_net_rmse", s.max_net, true);
                jnum(&b, "bake_s", s.mean_bake_s, true);
                bprintf(&b, "\"met\": %d, \"views\": %d}", s.met, s.n);
            }
        bprintf(&b, "],\n \"rows\": [");
        for (int i = 0; i < res->nrows; i++) {
            const cu_report_light_row *x = &res->rows[i];
            bprintf(&b, "%s\n  {\"cloud\": \"%s\", \"phase\": \"%s\", \"view\": \"%s\", \"model\": \"%s\", ", i ? "," : "", x->cloud,
                    x->phase, x->view, x->model);
            jnum(&b, "ref_mean", x->ref_mean, true);
            jnum(&b, "bake_mean", x->bake_mean, true);
            jnum(&b, "ratio", x->ratio, true);
            jnum(&b, "abslog", x->abslog, true);
            jnum(&b, "block_rmse", x->block_rmse, true);
            jnum(&b, "ref_noise", x->ref_noise, true);
            jnum(&b, "net_rmse", x->net_rmse, true);
            bprintf(&b, "\"met\": %s, \"pixels\": %d, \"blocks\": %d, ", x->met ? "true" : "false", x->pixels, x->blocks);
            jnum(&b, "light_s", x->light_s, true);
            jnum(&b, "ring_view_s", x->ring_view_s, true);
            jnum(&b, "bake_s", x->bake_s, true);
            jnum(&b, "view_s", x->view_s, false);
            bprintf(&b, "}");
        }
        bprintf(&b, "]}\n");
        st = bwrite(&b, dir, "light_sweep.json", err);
    }

    /* Markdown: the tables of docs/light.md §10 */
    if (!st) {
        bprintf(&b, "# Light models against the path tracer\n\n%d case(s) × %d view(s), %dx%d px, reference %d spp; targets |log| <= %g and "
                    "net block RMSE <= %g (docs/light.md §10); bake_s = the bake's light + %d ring views at %d px (wall, seconds: "
                    "varies with the machine's load).\n\n",
                r->ncases, r->nviews, r->w, r->h, r->spp, TARGET_ABSLOG, TARGET_NET_RMSE, r->models[0].s.views + 1, r->bake_res);
        bprintf(&b, "## Per model\n\n| model | mean \\|log\\| | worst \\|log\\| | mean block RMSE | worst | net: mean | worst | "
                    "views within both targets | light s | bake s | Pareto |\n|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|\n");
        for (int m = 0; m < r->nmodels; m++)
            bprintf(&b, "| %s | %.3f | %.3f | %.3f | %.3f | %.3f | %.3f | %d/%d | %.2f | %.2f | %s |\n", r->models[m].name,
                    ms[m].mean_abslog, ms[m].max_abslog, ms[m].mean_rmse, ms[m].max_rmse, ms[m].mean_net, ms[m].max_net, ms[m].met,
                    ms[m].n, ms[m].mean_light_s, ms[m].mean_bake_s, ms[m].front ? "front" : "");
        bprintf(&b, "\n## Per direction (mean over the cases): ratio bake/reference \\| net block RMSE\n\n| model |");
        for (int v = 0; v < r->nviews; v++) bprintf(&b, " %s |", cu_report_light_views[r->views[v]]);
        bprintf(&b, "\n|---|");
        for (int v = 0; v < r->nviews; v++) bprintf(&b, "---|");
        bprintf(&b, "\n");
        for (int m = 0; m < r->nmodels; m++) {
            bprintf(&b, "| %s |", r->models[m].name);
            for (int v = 0; v < r->nviews; v++) {
                double ra = 0, ne = 0;
                int n = 0;
                for (int i = 0; i < res->nrows; i++) {
                    const cu_report_light_row *x = &res->rows[i];
                    if (strcmp(x->model, r->models[m].name) || strcmp(x->view, cu_report_light_views[r->views[v]])) continue;
                    ra += x->ratio, ne += x->net_rmse, n++;
                }
                bprintf(&b, " %.2f \\| %.2f |", n ? ra / n : NAN, n ? ne / n : NAN);
            }
            bprintf(&b, "\n");
        }
        bprintf(&b, "\n## Per case: worst \\|log\\| / worst net block RMSE over the views (views within both targets)\n\n| case |");
        for (int m = 0; m < r->nmodels; m++) bprintf(&b, " %s |", r->models[m].name);
        bprintf(&b, "\n|---|");
        for (int m = 0; m < r->nmodels; m++) bprintf(&b, "---|");
        bprintf(&b, "\n");
        for (int k = 0; k < r->ncases; k++) {
            bprintf(&b, "| %s, %s |", r->cases[k].cloud, r->cases[k].phase);
            for (int m = 0; m < r->nmodels; m++) {
                msum s;
                summarise(res, r->models[m].name, r->cases[k].cloud, r->cases[k].phase, NULL, &s);
                bprintf(&b, " %.3f / %.3f (%d/%d) |", s.max_abslog, s.max_net, s.met, s.n);
            }
            bprintf(&b, "\n");
        }
        bprintf(&b, "\n## Every view: ratio, net block RMSE, the targets\n\n| case | model |");
        for (int v = 0; v < r->nviews; v++) bprintf(&b, " %s |", cu_report_light_views[r->views[v]]);
        bprintf(&b, "\n|---|---|");
        for (int v = 0; v < r->nviews; v++) bprintf(&b, "---|");
        bprintf(&b, "\n");
        for (int i = 0; i < res->nrows; i += r->nviews) {
            bprintf(&b, "| %s, %s | %s |", res->rows[i].cloud, res->rows[i].phase, res->rows[i].model);
            for (int v = 0; v < r->nviews; v++)
                bprintf(&b, " ×%.2f %.2f %s |", res->rows[i + v].ratio, res->rows[i + v].net_rmse, res->rows[i + v].met ? "met" : "**missed**");
            bprintf(&b, "\n");
        }
        st = bwrite(&b, dir, "light_sweep.md", err);
    }

    /* The plot: per model its mean |log| over every view against its mean bake time (the front of
     * the per-model table) */
    if (!st) {
        cu_report_series ser[MAX_MODELS];
        const char *labp[MAX_MODELS];
        for (int m = 0; m < r->nmodels; m++) {
            labp[m] = r->models[m].name;
            ser[m] = (cu_report_series){.name = r->models[m].name, .x = &xs[m], .y = &ys[m], .labels = &labp[m], .n = 1};
        }
        char path[1100];
        cu_path_join(path, sizeof path, dir, "light_sweep.svg");
        st = cu_report_plot_svg(path, "light models: error vs bake time", "bake time of the cloud (s, wall)",
                                "mean |log(bake/reference)|", ser, r->nmodels, err);
    }
    return st;
}

cu_status cu_report_light_run(const cu_report_light_desc *d, cu_report_light_result *res, cu_error *err) {
    memset(res, 0, sizeof *res);
    run *r = calloc(1, sizeof *r);
    if (!r) {
        cu_error_set(err, CU_EXIT_IO, "report: out of memory");
        return CU_EXIT_IO;
    }
    cu_status st = setup(r, d, err);
    if (st) {
        cases_free(r);
        free(r);
        return st;
    }
    res->rows = calloc((size_t)(r->ncases * r->nmodels * r->nviews), sizeof *res->rows);
    cu_ref_image *refs = calloc(CU_REPORT_LIGHT_VIEWS, sizeof *refs);
    if (!res->rows || !refs) {
        cu_error_set(err, CU_EXIT_IO, "report: out of memory");
        st = CU_EXIT_IO;
    }
    res->nmodels = r->nmodels;
    for (int m = 0; m < r->nmodels; m++) snprintf(res->models[m], sizeof res->models[m], "%s", r->models[m].name);
    for (int k = 0; k < r->ncases && !st; k++) {
        const lcase *c = &r->cases[k];
        cu_v3 eyes[CU_REPORT_LIGHT_VIEWS];
        sweep_eyes(cu_v3_from(c->c.position), cu_v3_from(r->sun.direction), c->dist, eyes);
        double t0 = cu_wall_seconds();
        st = case_references(r, c, eyes, refs, err);
        r->step++;
        if (!st) say(r, "%s-%s: %d reference images (%dx%d, %d spp) in %.1f s", c->cloud, c->phase, r->nviews, r->w, r->h, r->spp,
                     cu_wall_seconds() - t0);
        for (int m = 0; m < r->nmodels && !st; m++) {
            cu_report_light_row *rows = &res->rows[res->nrows];
            t0 = cu_wall_seconds();
            model mm;
            model_make(r->models[m].name, &c->ph, &mm);
            st = case_model(r, c, &mm, eyes, refs, rows, err);
            if (st) break;
            res->nrows += r->nviews;
            r->step++;
            double ml = 0, mn = 0;
            int met = 0;
            for (int v = 0; v < r->nviews; v++) ml += rows[v].abslog, mn += rows[v].net_rmse, met += rows[v].met;
            say(r, "%s-%s %s: mean |log| %.3f, net block RMSE %.3f, %d/%d views within the targets, light %.2f s (%.1f s)", c->cloud,
                c->phase, mm.name, ml / r->nviews, mn / r->nviews, met, r->nviews, rows[0].light_s, cu_wall_seconds() - t0);
        }
        for (int v = 0; v < CU_REPORT_LIGHT_VIEWS; v++) cu_ref_image_free(&refs[v]);
    }
    free(refs);
    if (!st) st = write_outputs(r, res, err);
    cases_free(r);
    free(r);
    if (st) cu_report_light_result_free(res);
    return st;
}

void cu_report_light_result_free(cu_report_light_result *res) {
    if (!res) return;
    free(res->rows);
    memset(res, 0, sizeof *res);
}
