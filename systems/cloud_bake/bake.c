/* bake.c — one cloud from ellipsoids to images (paper §4–§6.1, docs/contract.md §2–4), the views of §6.1
 * and the content hash; the scene loop, manifest and cache are in manifest.c.
 *
 * Why the work is split this way: the light field does not depend on the observer, so it is
 * computed once per cloud and every view is only a projection of it (the paper's Table 1 is per
 * image because it recomputed everything per image). Views are rendered in batches (manifest.c):
 * with many images each worker casts and writes whole images on its own (no per-row hand-off,
 * no barrier between casting and PNG encoding); with fewer images than 2× threads the rows of
 * each image are spread instead. Either way a pixel depends on nothing but its own ray, so the bytes
 * are the same for any thread count.
 */
#include "cloud_bake/bake.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "core/util.h"

uint64_t cu_fnv1a64(const void *data, size_t n, uint64_t h) {
    const unsigned char *p = data;
    for (size_t i = 0; i < n; i++) {
        h ^= p[i];
        h *= 0x100000001b3ull;
    }
    return h;
}

/* Canonical little-endian encodings, so the hash is the same on every machine. */
static uint64_t hash_u64(uint64_t h, uint64_t x) {
    unsigned char b[8];
    for (int k = 0; k < 8; k++) b[k] = (unsigned char)(x >> (8 * k));
    return cu_fnv1a64(b, 8, h);
}

static uint64_t hash_f64(uint64_t h, double x) {
    if (x == 0) x = 0.0; /* −0 and +0 give the same images */
    if (isnan(x)) x = NAN;
    uint64_t bits;
    memcpy(&bits, &x, sizeof bits);
    return hash_u64(h, bits);
}

static uint64_t hash_i(uint64_t h, long long x) { return hash_u64(h, (uint64_t)x); }

static cu_v3 sun_unit(const cu_sun *sun) {
    cu_v3 l = cu_v3_norm(cu_v3_from(sun->direction));
    if (!(cu_v3_len(l) > 0.5)) l = cu_v3_make(0, 1, 0); /* degenerate: the zenith */
    return l;
}

/* bake.ms_cell (docs/light.md §10, "Session 7, large clouds"): where ms_voxels would make the ms
 * cells (f voxels a side, f as light.c's ms_factor) larger than ms_cell metres, the smaller f that
 * keeps them within it (at most CU_BAKE_MAX_PHOTON_SIDE cells a side), as the ms_voxels that gives
 * it, and the photons times (f / f')³: as many per cell as before. Otherwise (false) the settings
 * as they are. From the cloud's grid shape, so the hash and the bake agree. */
bool cu_bake_ms_grid(const cu_cloud_desc *c, const cu_bake_settings *s, int *ms_voxels, int *ms_photons) {
    *ms_voxels = s->ms_voxels;
    *ms_photons = s->ms_photons;
    int n[3];
    double voxel;
    if (!(s->ms_cell > 0) || s->ms_photons <= 0 || s->ms_voxels <= 0 || !cu_cloud_grid_shape(c, s->voxels, n, &voxel))
        return false;
    int nmax = n[0] > n[1] ? (n[0] > n[2] ? n[0] : n[2]) : (n[1] > n[2] ? n[1] : n[2]);
    if (s->ms_voxels >= nmax || !(voxel > 0)) return false;
    int f0 = (nmax + s->ms_voxels - 1) / s->ms_voxels;
    if (f0 * voxel <= s->ms_cell) return false;
    int f = (int)floor(s->ms_cell / voxel), fmin = (nmax + CU_BAKE_MAX_PHOTON_SIDE - 1) / CU_BAKE_MAX_PHOTON_SIDE;
    if (f < fmin) f = fmin;
    if (f < 1) f = 1;
    if (f >= f0) return false;
    *ms_voxels = (nmax + f - 1) / f; /* ceil(nmax / it) == f */
    double k = (double)f0 / f, np = s->ms_photons * k * k * k;
    *ms_photons = np < CU_BAKE_MAX_PHOTONS ? (int)lround(np) : CU_BAKE_MAX_PHOTONS;
    return true;
}

uint64_t cu_bake_hash(const cu_cloud_desc *c, const cu_bake_settings *s, const cu_sun *sun) {
    uint64_t h = CU_FNV_OFFSET;
    h = cu_fnv1a64("cumulus-bake", 12, h);
    h = hash_i(h, CU_BAKE_FORMAT_VERSION);
    h = hash_i(h, c->ellipsoid_count);
    for (int i = 0; i < c->ellipsoid_count; i++) {
        const cu_ellipsoid *e = &c->ellipsoids[i];
        for (int k = 0; k < 3; k++) h = hash_f64(h, e->center[k]);
        for (int k = 0; k < 3; k++) h = hash_f64(h, e->radii[k]);
        h = hash_f64(h, e->density_center);
        h = hash_f64(h, e->density_surface);
    }
    h = hash_f64(h, c->extinction);
    h = hash_f64(h, c->albedo);
    h = hash_f64(h, c->position[1]);
    h = hash_f64(h, fmod(fmod(c->yaw, 360.0) + 360.0, 360.0));
    h = hash_i(h, s->views);
    h = hash_i(h, s->resolution);
    h = hash_i(h, s->voxels);
    h = hash_i(h, s->orders);
    h = hash_i(h, s->pattern_radius);
    h = hash_f64(h, s->view_distance);
    h = hash_i(h, s->absorption);
    h = hash_f64(h, s->ray_step);
    h = hash_i(h, s->phase.model);
    h = hash_f64(h, s->phase.g);
    h = hash_i(h, s->phase.table_size);
    cu_v3 l = sun_unit(sun);
    cu_v3 lo = cu_yaw_to_object(l, c->yaw);
    h = hash_f64(h, lo.x);
    h = hash_f64(h, lo.y);
    h = hash_f64(h, lo.z);
    h = hash_i(h, l.y >= 0);
    /* The views are baked per unit I0 (docs/contract.md §1.3): the sun's colour and intensity apply
     * at draw time and change no byte. The unit irradiance is still hashed so that the hashes (and
     * bytes) of views baked under the white sun are those of earlier builds. */
    for (int k = 0; k < 3; k++) h = hash_f64(h, 1.0);
    if (sun->ambient_layout == CU_AMBIENT_SPLIT) /* sky and ground per unit radiance: their values are not baked */
        h = cu_fnv1a64("ambient-split", 13, h);
    else if (sun->ambient[0] > 0 || sun->ambient[1] > 0) { /* beyond the paper; absent: old hashes stay */
        h = cu_fnv1a64("ambient", 7, h);
        h = hash_f64(h, sun->ambient[0]);
        h = hash_f64(h, sun->ambient[1]);
    }
    if (s->pattern_far_radius > s->pattern_radius || s->ms_phase || s->ms_voxels) { /* beyond the paper */
        h = cu_fnv1a64("light", 5, h);
        h = hash_i(h, s->pattern_far_radius > s->pattern_radius ? s->pattern_far_radius : 0);
        h = hash_i(h, s->ms_phase);
        h = hash_i(h, s->ms_voxels);
    }
    if (s->ms_photons) { /* beyond the paper; absent: old hashes stay */
        h = cu_fnv1a64("photons", 7, h);
        h = hash_i(h, s->ms_photons);
    }
    int ms_voxels, ms_photons;
    if (cu_bake_ms_grid(c, s, &ms_voxels, &ms_photons)) { /* only where it changes the grid: old hashes stay */
        h = cu_fnv1a64("ms_cell", 7, h);
        h = hash_i(h, ms_voxels);
        h = hash_i(h, ms_photons);
    }
    if (s->ms_peak) { /* beyond the paper; absent: old hashes stay */
        h = cu_fnv1a64("peak", 4, h);
        h = hash_i(h, s->ms_peak);
        if (s->ms_peak == CU_MS_PEAK_TRUNCATED) h = hash_f64(h, s->ms_peak_angle);
    }
    return h;
}

uint64_t cu_bake_hash_select(const cu_cloud_desc *c, const cu_bake_settings *s, const cu_sun *sun,
                             const cu_bake_select *sel) {
    uint64_t h = cu_bake_hash(c, s, sun);
    if (!sel) return h;
    unsigned pr = sel->products & CU_BAKE_ALL;
    int res = sel->resolution > 0 ? sel->resolution : s->resolution;
    int tres = sel->trans_resolution > 0 ? sel->trans_resolution : s->resolution;
    if (pr == CU_BAKE_ALL && res == s->resolution && tres == s->resolution) return h;
    h = cu_fnv1a64("select", 6, h);
    h = hash_i(h, pr);
    h = hash_i(h, (pr & (CU_BAKE_RING | CU_BAKE_UNDER)) ? res : 0);
    h = hash_i(h, (pr & CU_BAKE_TRANS) ? tres : 0);
    return h;
}

void cu_cloud_volume_unload(cu_cloud_volume *cv) {
    if (!cv) return;
    cu_volume_fini(&cv->volume);
    cu_light_field_free(&cv->light);
    cu_phase_fini(&cv->phase);
    cu_grid_free(&cv->grid);
}

/* Everything of a volume that does not depend on the sun: placement and the voxel grid. */
static cu_status volume_shape(cu_cloud_volume *cv, const cu_cloud_desc *c, const cu_bake_settings *s, int threads,
                              cu_error *err) {
    memset(cv, 0, sizeof *cv);
    if (!isfinite(c->extinction) || c->extinction < 0 || !isfinite(c->albedo) || c->albedo < 0 || c->albedo > 1) {
        cu_error_set(err, CU_EXIT_INPUT, "cloud '%s': extinction must be >= 0 and albedo in [0, 1]", c->name);
        return CU_EXIT_INPUT;
    }
    cv->position = cu_v3_from(c->position);
    cv->yaw = c->yaw;
    cv->radius = fmax(cu_cloud_bounding_radius(c), 1.0);
    return cu_cloud_voxelize(c, s->voxels, threads, &cv->grid, err);
}

/* Light cv's grid for sun: phase, light field, sample volume (what depends on the sun). */
static cu_status volume_light(cu_cloud_volume *cv, const cu_cloud_desc *c, const cu_bake_settings *s,
                              const cu_sun *sun, const cu_v3 *eyes, int neyes, int threads, bool generic_loop,
                              const cu_light_field *ambient_from, cu_bake_timings *t, cu_error *err) {
    /* bake.ms_phase views: the directions of the tallies, object space (the ring views and the under
     * view, as cu_bake_ring_view and cu_bake_under_view place them, unless the caller names eyes) */
    cu_v3 tdir[CU_BAKE_MAX_VIEW_TALLIES], teye[CU_BAKE_MAX_VIEW_TALLIES];
    int ntd = 0;
    if (s->ms_phase == CU_MS_VIEWS && s->ms_photons > 0) {
        int n = eyes ? neyes : (s->views > 0 ? s->views : 1) + 1;
        if (n > CU_BAKE_MAX_VIEW_TALLIES || n < 0) {
            cu_error_set(err, CU_EXIT_INPUT, "cloud '%s': bake.ms_phase views: %d views, at most %d tallies", c->name, n,
                         CU_BAKE_MAX_VIEW_TALLIES);
            cu_cloud_volume_unload(cv);
            return CU_EXIT_INPUT;
        }
        cu_v3 centre = cu_v3_from(c->position);
        for (int i = 0; i < n; i++) {
            cu_v3 e;
            if (eyes) e = eyes[i];
            else if (i < n - 1) {
                double a = 360.0 * (double)i / (double)(n - 1) * CU_DEG;
                e = cu_v3_make(c->position[0] + s->view_distance * cos(a), 0.0, c->position[2] + s->view_distance * sin(a));
            } else e = cu_v3_make(c->position[0], 0.0, c->position[2]);
            cu_v3 o = cu_yaw_to_object(cu_v3_sub(e, centre), c->yaw);
            double l = cu_v3_len(o);
            if (l > 0) teye[ntd] = o, tdir[ntd++] = cu_v3_scale(o, 1.0 / l);
        }
    }
    cv->sun_world = sun_unit(sun);
    cv->sun_object = cu_yaw_to_object(cv->sun_world, c->yaw);
    cv->sun_visible = cv->sun_world.y >= 0;
    for (int k = 0; k < 3; k++) cv->irradiance[k] = 1.0; /* per unit I0: see cu_bake_hash */
    double t1 = cu_wall_seconds();
    cu_status st = cu_phase_init(&cv->phase, &s->phase, err);
    if (st) {
        cu_cloud_volume_unload(cv);
        return st;
    }
    int ms_voxels, ms_photons;
    cu_bake_ms_grid(c, s, &ms_voxels, &ms_photons);
    cu_light_params lp = {.sun_dir = cv->sun_object,
                          .sun_visible = cv->sun_visible,
                          .extinction = c->extinction,
                          .albedo = c->albedo,
                          .phase = &cv->phase,
                          .orders = s->orders,
                          .pattern_radius = s->pattern_radius,
                          .absorption = s->absorption,
                          .pattern_far_radius = s->pattern_far_radius > s->pattern_radius ? s->pattern_far_radius : 0,
                          .ambient_sky = sun->ambient[0],
                          .ambient_ground = sun->ambient[1],
                          .ambient_split = sun->ambient_layout == CU_AMBIENT_SPLIT,
                          .ms_voxels = ms_voxels,
                          .ms_photons = ms_photons,
                          .ms_flux = s->ms_phase == CU_MS_FLUX && s->ms_photons > 0,
                          .ms_peak = s->ms_peak == CU_MS_PEAK_DELTA_M && s->ms_photons > 0
                                         ? cu_phase_peak_fraction(cv->phase.model, cv->phase.g)
                                         : 0.0,
                          .ms_peak_angle = s->ms_peak == CU_MS_PEAK_TRUNCATED && s->ms_photons > 0 ? s->ms_peak_angle : 0.0,
                          .ms_views = ntd ? tdir : NULL,
                          .ms_view_count = ntd,
                          .ms_view_eyes = ntd ? teye : NULL,
                          .threads = threads,
                          .ambient_from = ambient_from};
    cu_light_timings lt = {0};
    st = cu_light_compute(&cv->grid, &lp, &cv->light, &lt, err);
    if (st) {
        cu_cloud_volume_unload(cv);
        return st;
    }
    double t2 = cu_wall_seconds();
    cu_volume_desc vd = {.grid = &cv->grid,
                         .light = &cv->light,
                         .extinction = c->extinction,
                         .albedo = c->albedo,
                         .phase = &cv->phase,
                         .sun_dir = cv->sun_object,
                         .step = s->ray_step,
                         .ms_lobes = s->ms_phase == CU_MS_LOBES,
                         .generic_loop = generic_loop,
                         .threads = threads};
    st = cu_volume_init(&cv->volume, &vd, err);
    if (st) {
        cu_cloud_volume_unload(cv);
        return st;
    }
    double t3 = cu_wall_seconds();
    if (t) {
        t->pattern += lt.pattern;
        t->absorption += lt.absorption;
        t->scattering += lt.scattering;
        /* the phase set-up and anything the light stage did not itemise counts as absorption */
        double rest = (t2 - t1) - (lt.pattern + lt.absorption + lt.scattering);
        if (rest > 0) t->absorption += rest;
        t->raycast += t3 - t2; /* building the sample volume is part of the projection */
    }
    return 0;
}

cu_status cu_cloud_volume_load(cu_cloud_volume *cv, const cu_cloud_desc *c, const cu_bake_settings *s,
                               const cu_sun *sun, int threads, bool generic_loop, cu_bake_timings *t,
                               cu_error *err) {
    return cu_cloud_volume_load_toward(cv, c, s, sun, NULL, 0, threads, generic_loop, t, err);
}

cu_status cu_cloud_volume_load_toward(cu_cloud_volume *cv, const cu_cloud_desc *c, const cu_bake_settings *s,
                                      const cu_sun *sun, const cu_v3 *eyes, int neyes, int threads, bool generic_loop,
                                      cu_bake_timings *t, cu_error *err) {
    double t0 = cu_wall_seconds();
    cu_status st = volume_shape(cv, c, s, threads, err);
    if (st) return st;
    double t1 = cu_wall_seconds();
    if (t) {
        t->generator += t1 - t0;
        t->ellipsoids += c->ellipsoid_count;
    }
    return volume_light(cv, c, s, sun, eyes, neyes, threads, generic_loop, NULL, t, err);
}

cu_status cu_cloud_volume_relight(cu_cloud_volume *cv, const cu_cloud_volume *shape, const cu_cloud_desc *c,
                                  const cu_bake_settings *s, const cu_sun *sun, int threads, bool generic_loop,
                                  cu_bake_timings *t, cu_error *err) {
    memset(cv, 0, sizeof *cv);
    const cu_grid *g = &shape->grid;
    if (!g->density || cu_grid_alloc(&cv->grid, g->nx, g->ny, g->nz, g->voxel, g->origin) != 0) {
        cu_error_set(err, CU_EXIT_IO, "cloud '%s': relight: no voxel grid (out of memory)", c->name);
        return CU_EXIT_IO;
    }
    memcpy(cv->grid.density, g->density, (size_t)g->nx * (size_t)g->ny * (size_t)g->nz * sizeof *g->density);
    cv->position = shape->position;
    cv->yaw = shape->yaw;
    cv->radius = shape->radius;
    /* the ambient light does not depend on the sun: shape's, when it was lit for the same inputs */
    return volume_light(cv, c, s, sun, NULL, 0, threads, generic_loop, &shape->light, t, err);
}

void cu_cloud_volume_unlight(cu_cloud_volume *cv) {
    if (!cv) return;
    cu_volume_fini(&cv->volume);
    cu_light_field_keep_ambient(&cv->light); /* the ambient part stays for cu_cloud_volume_relight */
    cu_phase_fini(&cv->phase);
    memset(&cv->volume, 0, sizeof cv->volume);
    memset(&cv->phase, 0, sizeof cv->phase);
}

void cu_cloud_volume_aim(cu_cloud_volume *cv, cu_v3 eye, cu_v3 fwd, int threads) {
    cu_volume_aim(&cv->volume, cu_yaw_to_object(cu_v3_sub(eye, cv->position), cv->yaw), cu_yaw_to_object(fwd, cv->yaw),
                  threads);
}

void cu_cloud_volume_trace(const cu_cloud_volume *cv, cu_v3 eye, cu_v3 dir, cu_ray_result *r) {
    cu_v3 o = cu_yaw_to_object(cu_v3_sub(eye, cv->position), cv->yaw);
    cu_v3 d = cu_yaw_to_object(dir, cv->yaw);
    cu_volume_trace(&cv->volume, o, d, r);
}

/* A world camera moved into the cloud's object space. */
static cu_camera camera_to_object(cu_camera w, cu_v3 centre, double yaw) {
    cu_camera o = w;
    o.eye = cu_yaw_to_object(cu_v3_sub(w.eye, centre), yaw);
    o.right = cu_yaw_to_object(w.right, yaw);
    o.up = cu_yaw_to_object(w.up, yaw);
    o.fwd = cu_yaw_to_object(w.fwd, yaw);
    return o;
}

/* The perspective camera from `eye` whose image is exactly the 2R square through the centre. */
static cu_status square_view(const cu_cloud_desc *c, double radius, cu_v3 eye, int res, cu_bake_view *v,
                             const char *what, cu_error *err) {
    cu_v3 centre = cu_v3_from(c->position);
    double d = cu_v3_len(cu_v3_sub(centre, eye));
    if (!(d > 1e-6 * fmax(radius, 1.0)) || !isfinite(d)) {
        cu_error_set(err, CU_EXIT_INPUT, "cloud '%s': the %s observer sits on the cloud centre", c->name, what);
        return CU_EXIT_INPUT;
    }
    v->eye = eye;
    v->supersample = 1;
    v->fov = 2.0 * atan(radius / d) / CU_DEG;
    cu_camera w = cu_camera_look(eye, centre, v->fov, res, res);
    w.tan_half_fov = radius / d; /* exact, not through degrees */
    v->camera = camera_to_object(w, centre, c->yaw);
    return 0;
}

cu_status cu_bake_ring_view(const cu_cloud_desc *c, double radius, const cu_bake_settings *s, int i,
                            cu_bake_view *v, cu_error *err) {
    int n = s->views > 0 ? s->views : 1;
    v->index = i;
    v->phi = 360.0 * (double)i / (double)n;
    double a = v->phi * CU_DEG;
    cu_v3 eye = cu_v3_make(c->position[0] + s->view_distance * cos(a), 0.0, c->position[2] + s->view_distance * sin(a));
    return square_view(c, radius, eye, s->resolution, v, "ring", err);
}

cu_status cu_bake_under_view(const cu_cloud_desc *c, double radius, int resolution, cu_bake_view *v, cu_error *err) {
    v->index = -1;
    v->phi = 0;
    if (!(c->position[1] > 0)) {
        cu_error_set(err, CU_EXIT_INPUT, "cloud '%s': position y = %g: the under view needs the centre above the ground",
                     c->name, c->position[1]);
        return CU_EXIT_INPUT;
    }
    return square_view(c, radius, cu_v3_make(c->position[0], 0.0, c->position[2]), resolution, v, "under", err);
}

void cu_bake_view_reduce(cu_bake_view *v, int resolution) {
    int full = v->camera.width;
    if (resolution <= 0 || resolution >= full) return;
    if (full % resolution == 0 && v->camera.height == full) {
        v->supersample = full / resolution;
        return;
    }
    /* not a divisor: the same frustum, fewer pixels */
    v->camera.width = v->camera.height = resolution;
    v->supersample = 1;
}

int cu_bake_view_resolution(const cu_bake_view *v) {
    return v->camera.width / (v->supersample > 1 ? v->supersample : 1);
}

cu_status cu_bake_view_render(const cu_cloud_volume *cv, const cu_bake_view *v, int threads, cu_image *img,
                              uint64_t *samples, cu_error *err) {
    return cu_volume_render_supersampled(&cv->volume, &v->camera, cv->irradiance, v->supersample > 1 ? v->supersample : 1,
                                         threads, img, samples, err);
}

void cu_bake_shadow_map_place(const cu_cloud_desc *c, double radius, cu_v3 sun_world, int resolution,
                              cu_bake_shadow_map *m) {
    cu_v3 centre = cu_v3_from(c->position);
    cu_v3 l = cu_v3_norm(sun_world);
    if (!(cu_v3_len(l) > 0.5)) l = cu_v3_make(0, 1, 0);
    cu_v3 fwd = cu_v3_scale(l, -1.0);
    cu_camera basis = cu_camera_look(centre, cu_v3_add(centre, fwd), 90, resolution, resolution);
    m->center = centre;
    m->right = basis.right;
    m->up = basis.up;
    m->dir = fwd;
    m->right_obj = cu_yaw_to_object(m->right, c->yaw);
    m->up_obj = cu_yaw_to_object(m->up, c->yaw);
    m->dir_obj = cu_yaw_to_object(m->dir, c->yaw);
    m->size = 2.0 * radius;
    m->resolution = resolution;
}
