/* plan.c — the bake plan (docs/plan.md): which products each cloud needs, from the allowed camera,
 * the blend's under weight (paper §6.3, docs/contract.md §5.3), the shadow mode and the build; estimates from
 * voxel and pixel counts. The rules and their derivations are in plan.h and docs/plan.md.
 *
 * Why a plan rather than ifs in the bake and the runtime: every decision ("no under view: the
 * calibrated under weight is 0 below e_b = 26.6°, and the highest the centre gets is 12.3°") is
 * made once, printed by `cumulus plan`, and consumed by both.
 */
#include "plan/plan.h"

#include <cjson/cJSON.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "cloud_bake/bake.h"
#include "cloud_light/light.h"
#include "cloud_blend/blend.h"
#include "cloud_model/cloud_model.h"
#include "core/cmath.h"
#include "core/texenc.h"
#include "core/util.h"

#define DEG (180.0 / M_PI)

/* ---- build and calibration -------------------------------------------------------------------- */

void cu_plan_build_features(bool *gl, bool *editor) {
#ifdef CUMULUS_HAVE_GL
    *gl = true;
#else
    *gl = false;
#endif
#ifdef CUMULUS_HAVE_EDITOR
    *editor = true;
#else
    *editor = false;
#endif
}

/* Measured with `cumulus plan default --calibrate-scene` (cu_plan_calibrate on a full bake of the
 * embedded default scene: 7 clouds, 238 images at 256 px, 100 voxels, 2 threads; the bake took
 * 23.6 s on the shared 2-core development machine, 12 Dec 2026); docs/plan.md. */
cu_plan_costs cu_plan_default_costs(void) {
    return (cu_plan_costs){.generator = 3.56e-9,
                           .light = 2.53e-7,
                           .raycast = 5.55e-9,
                           .io = 3.44e-7,
                           .threads = 2,
                           .source = "built-in: a bake of the default scene, 2 threads"};
}

/* ---- geometry --------------------------------------------------------------------------------- */

static double clampd(double x, double lo, double hi) { return x < lo ? lo : x > hi ? hi : x; }

/* Distance from p to the box [lo, hi]. */
static double dist_point_box(const double p[3], const double lo[3], const double hi[3]) {
    double s = 0;
    for (int k = 0; k < 3; k++) {
        double d = p[k] < lo[k] ? lo[k] - p[k] : p[k] > hi[k] ? p[k] - hi[k] : 0;
        s += d * d;
    }
    return sqrt(s);
}

static double dist_box_box(const double alo[3], const double ahi[3], const double blo[3], const double bhi[3]) {
    double s = 0;
    for (int k = 0; k < 3; k++) {
        double d = 0;
        if (ahi[k] < blo[k]) d = blo[k] - ahi[k];
        else if (bhi[k] < alo[k]) d = alo[k] - bhi[k];
        s += d * d;
    }
    return sqrt(s);
}

/* Half diagonal of the frame in degrees (the largest angle off axis that is on screen). */
static double half_diag_deg(double fov, int w, int h) {
    double t = tan(0.5 * fov / DEG);
    double a = (double)w / (double)(h > 0 ? h : 1);
    return atan(t * sqrt(1.0 + a * a)) * DEG;
}

/* On-screen size in pixels of a sphere of radius R at distance d, centre theta degrees off axis
 * (radial magnification 1/cos²θ), in a frame h pixels high with vertical fov. INFINITY when the
 * eye is inside the sphere or the sphere reaches 90° off axis. */
static double screen_pixels(double R, double d, double theta, double fov, int h) {
    if (!(d > R * 1.000001)) return INFINITY;
    double alpha = asin(R / d) * DEG;
    if (theta + alpha >= 89.0) return INFINITY;
    double c = cos(theta / DEG);
    return (double)h * tan(alpha / DEG) / tan(0.5 * fov / DEG) / (c * c);
}

/* The smallest full / 2^j (j >= 0, full divisible by 2^j) that is at least p and at least
 * CU_PLAN_MIN_RESOLUTION: a reduced view is the full view box-filtered by 2^j, i.e. level j of
 * the full view's mip chain (docs/plan.md, "Resolution"). */
static int reduced_resolution(int full, double p) {
    int r = full;
    while (r % 2 == 0 && r / 2 >= p && r / 2 >= CU_PLAN_MIN_RESOLUTION) r /= 2;
    return r;
}

/* ---- share key -------------------------------------------------------------------------------- */

static double quant(double x) { return round(x * 1e9) / 1e9; }

/* The bake hash of this cloud with yaw 0 under the sun as the cloud sees it (object space): two
 * instances with the same key give the same images up to a rotation of the whole set about y. */
static uint64_t share_key(const cu_cloud_desc *c, const cu_bake_settings *st, const cu_sun *sun) {
    cu_cloud_desc k = *c;
    k.yaw = 0;
    cu_v3 l = cu_v3_norm(cu_v3_from(sun->direction));
    cu_v3 lo = cu_yaw_to_object(l, c->yaw);
    cu_sun so = *sun;
    so.direction[0] = quant(lo.x);
    so.direction[1] = quant(lo.y);
    so.direction[2] = quant(lo.z);
    return cu_bake_hash(&k, st, &so);
}

/* An optically thick cloud (docs/light.md §10 "Optically thick clouds": some voxel with β·ρ·h >
 * CU_LIGHT_THICK_TAU) takes the light's thick path, whose per-view tallies cost per photon and view
 * (a march toward each view from every piece of track near the skin): about 2.6e-5 s of CPU per
 * photon and view tally, measured on the castle at β = 5/m with 33 tallies (85 s of CPU, 1e5
 * photons; docs/plan.md). The densest voxel is taken as the densest ellipsoid's largest density,
 * at most 1 (the generator's clamp). */
#define PLAN_THICK_TALLY_S 2.6e-5

static bool plan_thick(const cu_cloud_desc *c, const cu_bake_settings *st) {
    double rho = 0, h;
    int n[3];
    for (int i = 0; i < c->ellipsoid_count; i++)
        rho = fmax(rho, fmax(c->ellipsoids[i].density_center, c->ellipsoids[i].density_surface));
    if (!cu_cloud_grid_shape(c, st->voxels, n, &h)) return false;
    return c->extinction * fmin(rho, 1.0) * h > CU_LIGHT_THICK_TAU;
}

static double wrap360(double a) {
    a = fmod(a, 360.0);
    if (a < 0) a += 360.0;
    if (a >= 360.0) a -= 360.0;
    return a;
}

/* ---- estimates -------------------------------------------------------------------------------- */

cu_plan_estimate cu_plan_estimate_cloud(const cu_cloud_desc *c, const cu_bake_settings *st, unsigned products,
                                        int view_resolution, int trans_resolution, const cu_plan_costs *k) {
    cu_plan_estimate e;
    memset(&e, 0, sizeof e);
    if (!products) return e;
    int views = ((products & CU_PLAN_RING) ? st->views : 0) + ((products & CU_PLAN_UNDER) ? 1 : 0);
    int trans = (products & CU_PLAN_TRANS) ? 1 : 0;
    int images = views + trans;
    double vox = (double)cu_cloud_grid_bytes(c, st->voxels) / sizeof(float);
    int tr = trans_resolution > 0 ? trans_resolution : st->resolution;
    int vr = view_resolution > 0 && view_resolution < st->resolution ? view_resolution : st->resolution;
    /* a reduced view is supersampled on the full-resolution grid: its rays are the full view's,
     * only its pixels (PNG, upload, texture) are fewer */
    double rays_v = (double)st->resolution * (double)st->resolution;
    double pxv = (double)vr * (double)vr, pxt = (double)tr * (double)tr;
    double px_all = pxv * views + pxt * trans;
    double rays_all = rays_v * views + pxt * trans;
    double px = fmax(pxv, pxt);
    double steps = (double)st->voxels / (st->ray_step > 0 ? st->ray_step : 0.5);
    /* the light stage scales with the kernel taps (2R+1)³ of the multiple-scattering pass,
     * calibrated at the default R = 4 (729 taps) and M = 3 */
    double taps = pow(2.0 * st->pattern_radius + 1.0, 3.0) / 729.0;
    /* the coarse multiple-scattering grid (bake.ms_voxels, docs/light.md §8) convolves f³ times
     * fewer cells, f = ceil(voxels / ms_voxels) */
    if (st->ms_voxels > 0 && st->ms_voxels < st->voxels) {
        double f = ceil((double)st->voxels / st->ms_voxels);
        taps /= f * f * f;
    }
    double light = st->orders > 1 ? k->light * (0.25 + 0.75 * taps) : k->light * 0.25;
    /* photon tracing instead of the pattern (bake.ms_photons, docs/light.md §9) costs per photon
     * and order, not per voxel: about 1e-7 s of CPU per photon-order for the sun's and the ambient
     * light's passes together (the default scene's 7 clouds, 2e5 photons, M = 32: 2.2 s on 2 threads) */
    double photon_s = 0;
    if (st->orders > 1 && st->ms_photons > 0) {
        int ms_voxels, photons; /* a large cloud's finer grid takes more photons (bake.ms_cell) */
        cu_bake_ms_grid(c, st, &ms_voxels, &photons);
        light = k->light * 0.25;
        photon_s = 1e-7 * (double)photons * (double)st->orders / (k->threads > 0 ? k->threads : 1);
        if (st->ms_phase == CU_MS_VIEWS && plan_thick(c, st)) /* the ring views and the under view */
            photon_s += PLAN_THICK_TALLY_S * (double)photons * (double)((st->views > 0 ? st->views : 1) + 1) /
                        (k->threads > 0 ? k->threads : 1);
    }
    e.voxels = vox;
    e.pixels = px_all;
    e.images = images;
    e.sets = 1;
    e.rays = rays_all;
    e.seconds = k->generator * vox * (double)c->ellipsoid_count + light * vox + photon_s +
                k->raycast * rays_all * steps + k->io * px_all;
    /* grid (ρ) + direct + ms + padded interleaved cells (4 floats) + occupancy byte, and the
     * images held as float RGBA: one per worker when whole images go to workers (images >= 2 ×
     * threads, cast and written at once), else every image of the cloud (rows spread) */
    int threads = k->threads > 0 ? k->threads : 1;
    int held = images >= 2 * threads ? threads : images;
    e.bake_bytes = vox * (4.0 + 4.0 + 4.0 + 16.0 + 1.0) + (double)held * px * 16.0;
    /* run time: RGBA16F with a full mip chain (4/3) */
    e.texture_bytes = px_all * 8.0 * 4.0 / 3.0;
    return e;
}

static void est_add(cu_plan_estimate *a, const cu_plan_estimate *b) {
    a->seconds += b->seconds;
    if (b->bake_bytes > a->bake_bytes) a->bake_bytes = b->bake_bytes;
    a->texture_bytes += b->texture_bytes;
    a->voxels += b->voxels;
    a->pixels += b->pixels;
    a->rays += b->rays;
    a->images += b->images;
    a->sets += b->sets;
}

/* ---- the plan --------------------------------------------------------------------------------- */

typedef struct cam {
    bool script;
    const double (*eye)[3];
    const double (*look)[3];
    int frames;
    double lo[3], hi[3];
    double fov, far_plane, hd; /* hd: half diagonal, degrees */
    int w, h;
} cam;

/* Is the sphere (C, R) on screen from this script frame, within the far plane? theta_out: angle
 * of the centre off the view axis. */
static bool frame_sees(const cam *k, int f, cu_v3 C, double R, double *theta_out, double *d_out) {
    cu_v3 e = cu_v3_from(k->eye[f]);
    cu_v3 fwd = cu_v3_norm(cu_v3_sub(cu_v3_from(k->look[f]), e));
    cu_v3 to = cu_v3_sub(C, e);
    double d = cu_v3_len(to);
    *d_out = d;
    /* the far plane clips by eye-space depth; the quad's content lies within R·√2 of the centre */
    if (cu_v3_dot(to, fwd) - R * M_SQRT2 > k->far_plane) return false;
    if (d <= R) {
        *theta_out = 0;
        return true;
    }
    double th = acos(clampd(cu_v3_dot(fwd, cu_v3_scale(to, 1.0 / d)), -1, 1)) * DEG;
    *theta_out = th;
    return th <= k->hd + asin(R / d) * DEG;
}

static bool is_edited(const cu_plan_inputs *in, int i) {
    for (int k = 0; k < in->script_edited_count; k++)
        if (in->script_edited[k] == i) return true;
    return false;
}

/* Can the shadow of cloud c show on the terrain? The footprint is the run time's own
 * (systems/billboard/shadow.c, cu_clouds_caster_footprint): physical shadows, the corners of the
 * transmittance map's square (side 2R, perpendicular to L) projected along −L onto heights 0 and
 * terrain.height; paper shadows, the square C ± R. The ground map covers the union of those
 * footprints clipped to the terrain, so a cloud is left out only when its footprint misses the
 * terrain square: then the map (its extent and texels) is the same with and without it. The far
 * plane prunes shadows only when the whole terrain is beyond it. */
static bool shadow_visible(const cu_scene *s, const cam *k, const cu_cloud_desc *c, double R, char *why, size_t cap) {
    cu_v3 L = cu_v3_norm(cu_v3_from(s->sun.direction));
    double half = 0.5 * s->terrain.size, H = s->terrain.height;
    cu_v3 C = cu_v3_from(c->position);
    double lo[3] = {INFINITY, 0, INFINITY}, hi[3] = {-INFINITY, H, -INFINITY};
    if (s->shadows == CU_SHADOWS_PAPER) {
        lo[0] = C.x - R; lo[2] = C.z - R;
        hi[0] = C.x + R; hi[2] = C.z + R;
    } else {
        if (!(L.y > 0.02)) {
            /* the run time draws no ground shadow with the sun this low (dir.y >= −0.02) */
            snprintf(why, cap, "sun at or below the horizon: no ground shadow");
            return false;
        }
        cu_bake_shadow_map sm;
        cu_bake_shadow_map_place(c, R, L, 1, &sm);
        for (int q = 0; q < 8; q++) {
            double su = (q & 1) ? 0.5 : -0.5, sv = (q & 2) ? 0.5 : -0.5, h = (q & 4) ? H : 0.0;
            cu_v3 X = cu_v3_add(sm.center, cu_v3_add(cu_v3_scale(sm.right, su * sm.size), cu_v3_scale(sm.up, sv * sm.size)));
            double t = (h - X.y) / sm.dir.y;
            double x = X.x + t * sm.dir.x, z = X.z + t * sm.dir.z;
            lo[0] = fmin(lo[0], x); hi[0] = fmax(hi[0], x);
            lo[2] = fmin(lo[2], z); hi[2] = fmax(hi[2], z);
        }
    }
    lo[0] = fmax(lo[0], -half); lo[2] = fmax(lo[2], -half);
    hi[0] = fmin(hi[0], half); hi[2] = fmin(hi[2], half);
    if (!(hi[0] > lo[0]) || !(hi[2] > lo[2])) {
        snprintf(why, cap, "its shadow falls outside the terrain square");
        return false;
    }
    double tlo[3] = {-half, 0, -half}, thi[3] = {half, H, half};
    double dmin = INFINITY, dfoot = INFINITY;
    if (k->script)
        for (int f = 0; f < k->frames; f++) {
            dmin = fmin(dmin, dist_point_box(k->eye[f], tlo, thi));
            dfoot = fmin(dfoot, dist_point_box(k->eye[f], lo, hi));
        }
    else {
        dmin = dist_box_box(k->lo, k->hi, tlo, thi);
        dfoot = dist_box_box(k->lo, k->hi, lo, hi);
    }
    /* depth z = distance·cos θ with θ up to the half diagonal: beyond the far plane for sure only
     * when distance·cos(θd) > far */
    if (dmin * cos(k->hd / DEG) > k->far_plane) {
        snprintf(why, cap, "the terrain is %.0f m away, beyond the far plane (%.0f m) at any angle", dmin, k->far_plane);
        return false;
    }
    snprintf(why, cap, "its shadow reaches the terrain %.0f m from the camera", dfoot);
    return true;
}

typedef struct share_item {
    uint64_t key;
    int index;
} share_item;

static int cmp_share(const void *a, const void *b) {
    const share_item *x = a, *y = b;
    if (x->key != y->key) return x->key < y->key ? -1 : 1;
    return (x->index > y->index) - (x->index < y->index);
}

static void camera_region(const cu_scene *s, const cu_plan_inputs *in, cam *k, cu_plan *p) {
    double maxh = in->max_height > 0 ? in->max_height : CU_PLAN_DEFAULT_MAX_HEIGHT;
    if (s->camera.has_bounds) {
        memcpy(k->lo, s->camera.bounds.min, sizeof k->lo);
        memcpy(k->hi, s->camera.bounds.max, sizeof k->hi);
        snprintf(p->camera_source, sizeof p->camera_source, "bounds");
    } else if (s->has_terrain) {
        double h = 0.5 * s->terrain.size;
        k->lo[0] = k->lo[2] = -h;
        k->hi[0] = k->hi[2] = h;
        k->lo[1] = 0;
        k->hi[1] = maxh;
        snprintf(p->camera_source, sizeof p->camera_source, "terrain");
    } else {
        double e = 0;
        for (int i = 0; i < s->cloud_count; i++) {
            const cu_cloud_desc *c = &s->clouds[i];
            cu_bake_settings st = cu_scene_cloud_bake(s, i);
            double r = cu_cloud_bounding_radius(c);
            e = fmax(e, fmax(fabs(c->position[0]), fabs(c->position[2])) + r + st.view_distance);
        }
        if (e <= 0) e = s->bake.view_distance > 0 ? s->bake.view_distance : 3000.0;
        k->lo[0] = k->lo[2] = -e;
        k->hi[0] = k->hi[2] = e;
        k->lo[1] = 0;
        k->hi[1] = maxh;
        snprintf(p->camera_source, sizeof p->camera_source, "clouds");
    }
    if (in->script_eye && in->script_frames > 0) {
        k->script = true;
        k->eye = in->script_eye;
        k->look = in->script_look;
        k->frames = in->script_frames;
        for (int j = 0; j < 3; j++) {
            k->lo[j] = INFINITY;
            k->hi[j] = -INFINITY;
        }
        for (int f = 0; f < k->frames; f++)
            for (int j = 0; j < 3; j++) {
                k->lo[j] = fmin(k->lo[j], k->eye[f][j]);
                k->hi[j] = fmax(k->hi[j], k->eye[f][j]);
            }
        snprintf(p->camera_source, sizeof p->camera_source, "script");
    }
    memcpy(p->cam_min, k->lo, sizeof p->cam_min);
    memcpy(p->cam_max, k->hi, sizeof p->cam_max);
}

/* What the allowed camera can make of one cloud: its closest distance, the highest elevation of
 * its centre, the largest under weight and on-screen size, and whether it is on screen at all. */
typedef struct reach {
    double dmin, emax, obmax, pmax;
    bool seen;
} reach;

/* ... along a script's camera path: frame by frame, each value where the cloud is on screen. */
static reach reach_script(const cu_scene *s, const cam *k, int i, cu_v3 C, double R) {
    reach a = {.dmin = INFINITY, .emax = -90, .obmax = 0, .pmax = 0, .seen = false};
    for (int f = 0; f < k->frames; f++) {
        double th, d;
        a.dmin = fmin(a.dmin, cu_v3_len(cu_v3_sub(C, cu_v3_from(k->eye[f]))));
        if (!frame_sees(k, f, C, R, &th, &d)) continue;
        a.seen = true;
        cu_blend_input bi = cu_blend_input_for_cloud(s, i, cu_v3_from(k->eye[f]), cu_v3_from(k->look[f]));
        cu_blend_result br;
        cu_blend_compute(&bi, &br);
        a.obmax = fmax(a.obmax, br.under_weight);
        double r = hypot(C.x - k->eye[f][0], C.z - k->eye[f][2]);
        a.emax = fmax(a.emax, atan2(C.y - k->eye[f][1], r) * DEG);
        a.pmax = fmax(a.pmax, screen_pixels(R, d, fmin(th, k->hd), k->fov, k->h));
    }
    return a;
}

/* ... from anywhere in the camera region, looking anywhere: bounds of each value. */
static reach reach_region(const cu_scene *s, const cam *k, cu_v3 C, double R, const cu_bake_settings *st) {
    reach a;
    double cp[3] = {C.x, C.y, C.z};
    a.dmin = dist_point_box(cp, k->lo, k->hi);
    a.seen = (a.dmin - R * M_SQRT2) * cos(k->hd / DEG) <= k->far_plane;
    /* ground distance range from the eye rectangle to the centre's ground projection */
    double dx = C.x < k->lo[0] ? k->lo[0] - C.x : C.x > k->hi[0] ? C.x - k->hi[0] : 0;
    double dz = C.z < k->lo[2] ? k->lo[2] - C.z : C.z > k->hi[2] ? C.z - k->hi[2] : 0;
    double rmin = hypot(dx, dz);
    double fx = fmax(fabs(C.x - k->lo[0]), fabs(C.x - k->hi[0])), fz = fmax(fabs(C.z - k->lo[2]), fabs(C.z - k->hi[2]));
    double rmax = hypot(fx, fz);
    double hmax = C.y - k->lo[1];
    if (hmax > 0) a.emax = rmin > 0 ? atan2(hmax, rmin) * DEG : 90.0;
    else a.emax = rmax > 0 ? atan2(hmax, rmax) * DEG : -90.0;
    if (s->runtime.under == CU_UNDER_CALIBRATED) {
        double eb = cu_blend_bake_elevation(C.y, 0.0, st->view_distance);
        a.obmax = clampd((a.emax - eb) / (90.0 - eb), 0, 1);
    } else {
        /* paper: OB = view elevation / 90; with the cloud on screen the view direction
         * can be raised up to e + α + the half diagonal */
        double alpha = a.dmin > R ? asin(R / a.dmin) * DEG : 90.0;
        a.obmax = clampd((a.emax + alpha + k->hd) / 90.0, 0, 1);
    }
    a.pmax = screen_pixels(R, a.dmin, k->hd, k->fov, k->h);
    return a;
}

/* Ring views: made when the cloud is on screen (pc->visible). */
static unsigned plan_ring(cu_plan_cloud *pc, const cam *k, bool edited, double R) {
    if (pc->visible) {
        if (edited) snprintf(pc->why_ring, sizeof pc->why_ring, "the script edits this cloud: kept in full");
        else
            snprintf(pc->why_ring, sizeof pc->why_ring, "visible: %.0f m from the closest allowed eye (far plane %.0f m)",
                     fmax(pc->min_distance - R, 0), k->far_plane);
        return CU_PLAN_RING;
    }
    snprintf(pc->why_ring, sizeof pc->why_ring,
             k->script ? "never on screen within the far plane (%.0f m) in any script frame"
                       : "beyond the far plane (%.0f m, eye-space depth) from every allowed position",
             k->far_plane);
    return 0;
}

/* The under view: made when it is drawn with a weight > 0, or projected as a paper shadow. swhy:
 * why the cloud's shadow shows or not. */
static unsigned plan_under(const cu_scene *s, cu_plan_cloud *pc, const cam *k, bool edited, double cy,
                           const cu_bake_settings *st, const char *swhy) {
    double obmax = pc->max_under_weight, emax = pc->max_elevation;
    bool under_draw = pc->visible && (obmax > 0 || edited);
    bool under_shadow = pc->casts_shadow && s->shadows == CU_SHADOWS_PAPER;
    if (under_draw || under_shadow) {
        if (edited) snprintf(pc->why_under, sizeof pc->why_under, "the script edits this cloud: kept in full");
        else if (under_draw)
            snprintf(pc->why_under, sizeof pc->why_under, "under weight reaches %.3f (%s mode, centre up to %.1f° high)",
                     obmax, s->runtime.under == CU_UNDER_CALIBRATED ? "calibrated" : "paper", emax);
        else snprintf(pc->why_under, sizeof pc->why_under, "paper shadows project it (%s)", swhy);
        return CU_PLAN_UNDER;
    }
    if (!pc->visible) {
        snprintf(pc->why_under, sizeof pc->why_under, "not visible");
    } else if (s->runtime.under == CU_UNDER_CALIBRATED) {
        snprintf(pc->why_under, sizeof pc->why_under,
                 "calibrated under weight is 0 below e_b = %.1f°; the centre is at most %.1f° high",
                 cu_blend_bake_elevation(cy, 0.0, st->view_distance), emax);
    } else {
        snprintf(pc->why_under, sizeof pc->why_under,
                 k->script ? "paper under weight (view elevation/90°) is 0 in every frame that shows the cloud"
                           : "paper under weight is 0: the cloud stays below the horizon by more than the half diagonal");
    }
    return 0;
}

/* The transmittance map: made for a physical shadow that shows. */
static unsigned plan_trans(const cu_scene *s, cu_plan_cloud *pc, const char *swhy) {
    if (pc->casts_shadow && s->shadows == CU_SHADOWS_PHYSICAL) {
        snprintf(pc->why_trans, sizeof pc->why_trans, "physical shadows: %s", swhy);
        return CU_PLAN_TRANS;
    }
    if (s->shadows == CU_SHADOWS_OFF) {
        snprintf(pc->why_trans, sizeof pc->why_trans, "shadows are off");
    } else if (!s->has_terrain) {
        snprintf(pc->why_trans, sizeof pc->why_trans, "no terrain to cast shadows on");
    } else if (s->shadows == CU_SHADOWS_PAPER) {
        snprintf(pc->why_trans, sizeof pc->why_trans, "paper shadows use the under view");
    } else {
        snprintf(pc->why_trans, sizeof pc->why_trans, "no visible shadow: %s", swhy);
    }
    return 0;
}

/* Pixels per side of the ring and under views (products prod): the bake's resolution res, or a
 * reduced one when the cloud never covers that many pixels on screen (docs/plan.md, "Resolution"). */
static int plan_resolution(const cu_scene *s, const cu_plan_inputs *in, cu_plan_cloud *pc, unsigned prod, bool edited,
                           int res) {
    double pmax = pc->max_pixels, dmin = pc->min_distance;
    bool under_shadow = pc->casts_shadow && s->shadows == CU_SHADOWS_PAPER;
    if (!(prod & (CU_PLAN_RING | CU_PLAN_UNDER))) {
        snprintf(pc->why_resolution, sizeof pc->why_resolution, "%s", prod ? "shadow map only: the bake's resolution" : "nothing baked");
    } else if (under_shadow) {
        snprintf(pc->why_resolution, sizeof pc->why_resolution,
                 "kept at %d: paper shadows project the under view onto the terrain", res);
    } else if (in->exact) {
        snprintf(pc->why_resolution, sizeof pc->why_resolution, "kept at %d: exact plan (no resolution reduction)", res);
    } else if (edited || in->script_edits_bake) {
        snprintf(pc->why_resolution, sizeof pc->why_resolution, "kept at %d: the script edits %s", res,
                 edited ? "this cloud" : "the bake settings");
    } else if (!isfinite(pmax)) {
        snprintf(pc->why_resolution, sizeof pc->why_resolution, "kept at %d: unbounded on-screen size (the eye may enter the bounding sphere, or it spans 90° off axis)", res);
    } else {
        int want = reduced_resolution(res, ceil(pmax));
        if (want < res) {
            snprintf(pc->why_resolution, sizeof pc->why_resolution,
                     "%d: at most %.0f px on screen (%.0f m away at closest); %d×%d rays per pixel", want, pmax, dmin,
                     res / want, res / want);
            res = want;
        } else {
            snprintf(pc->why_resolution, sizeof pc->why_resolution, "kept at %d: up to %.0f px on screen", res, pmax);
        }
    }
    return prod ? res : 0;
}

/* The plan of cloud i alone (sharing comes after): what the camera can see of it, its products
 * and their resolution, each decision with its reason. */
static void plan_cloud(const cu_scene *s, const cu_plan_inputs *in, const cam *k, bool shadows_on, int i,
                       cu_plan_cloud *pc) {
    const cu_cloud_desc *c = &s->clouds[i];
    cu_bake_settings st = cu_scene_cloud_bake(s, i);
    if (!(st.ray_step > 0)) st.ray_step = 0.5;
    cu_v3 C = cu_v3_from(c->position);
    double R = fmax(cu_cloud_bounding_radius(c), 1.0);
    bool edited = is_edited(in, i);
    pc->source = -1;

    /* distances, elevation, on-screen size, under weight */
    reach a = k->script ? reach_script(s, k, i, C, R) : reach_region(s, k, C, R, &st);
    pc->min_distance = a.dmin;
    pc->max_elevation = a.emax;
    pc->max_under_weight = a.obmax;
    pc->max_pixels = a.pmax;
    pc->visible = a.seen || edited;

    /* why the shadow shows or not: quoted in why_under and why_trans after a prefix of at most 27
     * bytes, so 128 (127 characters) always fits their 160 */
    char swhy[128] = "";
    pc->casts_shadow = shadows_on && (edited || in->script_edits_sun || shadow_visible(s, k, c, R, swhy, sizeof swhy));
    if (shadows_on && (edited || in->script_edits_sun))
        snprintf(swhy, sizeof swhy, "the script %s", edited ? "edits this cloud" : "moves the sun");

    unsigned prod = plan_ring(pc, k, edited, R);
    prod |= plan_under(s, pc, k, edited, C.y, &st, swhy);
    prod |= plan_trans(s, pc, swhy);
    pc->products = prod;
    pc->resolution = plan_resolution(s, in, pc, prod, edited, st.resolution);
    pc->trans_resolution = (prod & CU_PLAN_TRANS) ? st.resolution : 0;
    pc->views = (prod & CU_PLAN_RING) ? st.views : 0;
    pc->settings = st; /* the full resolution: reduced views are supersampled on its grid */
    pc->share_key = share_key(c, &st, &s->sun);
}

/* Sharing: among clouds with the same key (resolution left out: the group takes the largest),
 * the first in scene order bakes and the others point at it. Sorted, so 100000 clouds are
 * grouped in n log n. False: out of memory. */
static bool plan_shares(const cu_scene *s, const cu_plan_inputs *in, cu_plan *p) {
    share_item *items = malloc((size_t)s->cloud_count * sizeof *items);
    if (!items) return false;
    int n = 0;
    for (int i = 0; i < s->cloud_count; i++) {
        cu_plan_cloud *pc = &p->clouds[i];
        if (!pc->products || is_edited(in, i)) continue;
        cu_bake_settings a = pc->settings;
        a.resolution = 1;
        items[n++] = (share_item){share_key(&s->clouds[i], &a, &s->sun), i};
    }
    qsort(items, (size_t)n, sizeof *items, cmp_share);
    int run = 0; /* first item of the current run of equal keys: its cloud bakes */
    for (int q = 1; q < n; q++) {
        if (items[q].key != items[run].key) {
            run = q;
            continue;
        }
        int i = items[q].index, j = items[run].index;
        cu_plan_cloud *pc = &p->clouds[i], *pj = &p->clouds[j];
        pc->source = j;
        pc->ring_phi0 = wrap360(s->clouds[i].yaw - s->clouds[j].yaw);
        pj->products |= pc->products;
        if (pc->resolution > pj->resolution) pj->resolution = pc->resolution;
        if (pc->trans_resolution > pj->trans_resolution) pj->trans_resolution = pc->trans_resolution;
        if (pc->settings.resolution > pj->settings.resolution) pj->settings.resolution = pc->settings.resolution;
        if (pj->views < pc->views) pj->views = pc->views;
        snprintf(pc->why_shared, sizeof pc->why_shared, "same model, settings, height and object-space sun as '%s'%s",
                 s->clouds[j].name, pc->ring_phi0 != 0 ? " (rotated: ring_phi0 = Δyaw)" : "");
        /* members with other bake resolutions: a reduced view must still divide the grid */
        if (pj->resolution > 0 && pj->settings.resolution % pj->resolution != 0) pj->resolution = pj->settings.resolution;
    }
    free(items);
    return true;
}

/* Run-time texture bytes in the scene's runtime.texture_format (docs/sky_scale.md §1): the
 * compact formats hold the ring and under views at 1 byte per texel with their mip chains
 * (exactly: 4×4 blocks of 16 bytes), the GPU bytes the cloud module's cache counts; the
 * transmittance map is no GPU texture (it stays on the CPU, where the ground's one shadow map
 * is made of every cloud's), so it is not counted. RGBA16F keeps the estimate as it was. */
static void est_format(cu_plan_estimate *e, const cu_bake_settings *st, unsigned products, int view_resolution,
                       int trans_resolution, int fmt) {
    if (fmt == CU_TEXTURE_RGBA16F || !products) return;
    if (products & CU_PLAN_TRANS) {
        int tr = trans_resolution > 0 ? trans_resolution : st->resolution;
        e->texture_bytes -= (double)tr * tr * 8.0 * 4.0 / 3.0;
    }
    int views = ((products & CU_PLAN_RING) ? st->views : 0) + ((products & CU_PLAN_UNDER) ? 1 : 0);
    int vr = view_resolution > 0 && view_resolution < st->resolution ? view_resolution : st->resolution;
    int f = fmt == CU_TEXTURE_BC3 ? CU_TEXENC_BC3 : CU_TEXENC_LA_RGTC;
    e->texture_bytes += views * ((double)cu_texenc_bytes(f, vr, vr, 0) - (double)vr * vr * 8.0 * 4.0 / 3.0);
}

/* Estimates and totals: of everything, and of what the plan bakes. */
static void plan_totals(const cu_scene *s, cu_plan *p) {
    for (int i = 0; i < s->cloud_count; i++) {
        cu_plan_cloud *pc = &p->clouds[i];
        cu_bake_settings full = cu_scene_cloud_bake(s, i);
        if (!(full.ray_step > 0)) full.ray_step = 0.5;
        cu_plan_estimate ef = cu_plan_estimate_cloud(&s->clouds[i], &full, CU_PLAN_ALL, 0, 0, &p->costs);
        est_format(&ef, &full, CU_PLAN_ALL, 0, 0, s->runtime.texture_format);
        est_add(&p->everything, &ef);
        if (pc->source == -1 && pc->products) {
            pc->est = cu_plan_estimate_cloud(&s->clouds[i], &pc->settings, pc->products, pc->resolution,
                                             pc->trans_resolution, &p->costs);
            est_format(&pc->est, &pc->settings, pc->products, pc->resolution, pc->trans_resolution,
                       s->runtime.texture_format);
            est_add(&p->plan, &pc->est);
            p->baked_sets++;
            if (pc->products & CU_PLAN_RING) p->ring_views += pc->settings.views;
            if (pc->products & CU_PLAN_UNDER) p->under_views++;
            if (pc->products & CU_PLAN_TRANS) p->transmittance_maps++;
        }
    }
}

/* The systems the plan schedules, each with its reason. */
static void plan_systems(const cu_scene *s, cu_plan *p) {
    bool any_drawn = false, any_shadow = false;
    for (int i = 0; i < s->cloud_count; i++) {
        any_drawn |= (p->clouds[i].products & (CU_PLAN_RING)) != 0;
        any_shadow |= p->clouds[i].casts_shadow;
    }
    cu_plan_build_features(&p->systems[4].scheduled, &p->systems[5].scheduled);
    p->systems[0] = (cu_plan_system){.name = "terrain", .scheduled = s->has_terrain};
    snprintf(p->systems[0].why, sizeof p->systems[0].why, "%s", s->has_terrain ? "the scene has a terrain" : "no terrain");
    p->systems[1] = (cu_plan_system){.name = "cloud_bake_dispatch", .scheduled = p->baked_sets > 0};
    if (p->baked_sets > 0) snprintf(p->systems[1].why, sizeof p->systems[1].why, "%d baked sets", p->baked_sets);
    else snprintf(p->systems[1].why, sizeof p->systems[1].why, "nothing to bake");
    p->systems[2] = (cu_plan_system){.name = "cloud_blend_weights", .scheduled = any_drawn};
    snprintf(p->systems[2].why, sizeof p->systems[2].why, "%s", any_drawn ? "clouds are drawn" : "no cloud is drawn");
    p->systems[3] = (cu_plan_system){.name = "cloud_shadow", .scheduled = any_shadow};
    snprintf(p->systems[3].why, sizeof p->systems[3].why, "%s",
             any_shadow ? "a cloud casts a visible shadow"
                        : s->shadows == CU_SHADOWS_OFF ? "shadows are off"
                                                       : !s->has_terrain ? "no terrain" : "no visible shadow");
    bool gl = p->systems[4].scheduled, ed = p->systems[5].scheduled;
    p->systems[4].name = "renderer_gl";
    snprintf(p->systems[4].why, sizeof p->systems[4].why, "%s", gl ? "built with CUMULUS_HAVE_GL" : "built without GL: left out");
    p->systems[5].name = "editor";
    snprintf(p->systems[5].why, sizeof p->systems[5].why, "%s", ed ? "built with CUMULUS_HAVE_EDITOR" : "built without the editor: left out");
}

cu_status cu_plan_make(const cu_scene *s, const cu_plan_inputs *in0, cu_plan *p, cu_error *err) {
    cu_plan_inputs in0z;
    memset(&in0z, 0, sizeof in0z);
    const cu_plan_inputs *in = in0 ? in0 : &in0z;
    memset(p, 0, sizeof *p);
    if (!s) {
        cu_error_set(err, CU_EXIT_INPUT, "PLAN: no scene");
        return CU_EXIT_INPUT;
    }
    p->costs = in->costs ? *in->costs : cu_plan_default_costs();
    cam k;
    memset(&k, 0, sizeof k);
    k.fov = in->fov > 0 ? in->fov : (s->camera.fov > 0 ? s->camera.fov : 60.0);
    k.far_plane = s->camera.far_plane > 0 ? s->camera.far_plane : 100000.0;
    k.w = in->width > 0 ? in->width : CU_PLAN_DEFAULT_WIDTH;
    k.h = in->height > 0 ? in->height : CU_PLAN_DEFAULT_HEIGHT;
    k.hd = half_diag_deg(k.fov, k.w, k.h);
    if (in->script_frames > 0 && (!in->script_eye || !in->script_look)) {
        cu_error_set(err, CU_EXIT_INPUT, "PLAN: script frames without a camera path");
        return CU_EXIT_INPUT;
    }
    camera_region(s, in, &k, p);
    p->exact = in->exact;
    p->fov = k.fov;
    p->far_plane = k.far_plane;
    p->width = k.w;
    p->height = k.h;
    p->cloud_count = s->cloud_count;
    if (s->cloud_count > 0) {
        p->clouds = calloc((size_t)s->cloud_count, sizeof *p->clouds);
        if (!p->clouds) {
            cu_error_set(err, CU_EXIT_IO, "PLAN: out of memory");
            return CU_EXIT_IO;
        }
    }
    bool shadows_on = s->shadows != CU_SHADOWS_OFF && s->has_terrain;
    for (int i = 0; i < s->cloud_count; i++) plan_cloud(s, in, &k, shadows_on, i, &p->clouds[i]);
    if (s->cloud_count > 1 && !in->script_edits_sun && !plan_shares(s, in, p)) {
        cu_plan_free(p);
        cu_error_set(err, CU_EXIT_IO, "PLAN: out of memory");
        return CU_EXIT_IO;
    }
    plan_totals(s, p);
    plan_systems(s, p);
    return 0;
}

void cu_plan_free(cu_plan *p) {
    if (!p) return;
    free(p->clouds);
    memset(p, 0, sizeof *p);
}

unsigned cu_plan_products(const cu_plan *p, int i) {
    if (!p || i < 0 || i >= p->cloud_count) return 0;
    const cu_plan_cloud *c = &p->clouds[i];
    return c->source == -1 ? c->products : 0;
}

cu_bake_settings cu_plan_settings(const cu_plan *p, int i) {
    cu_bake_settings s;
    memset(&s, 0, sizeof s);
    if (!p || i < 0 || i >= p->cloud_count) return s;
    return p->clouds[i].settings;
}

cu_status cu_plan_scene(const cu_plan *p, const cu_scene *s, cu_scene *out, int *index_out, cu_error *err) {
    *out = *s;
    out->clouds = NULL;
    out->cloud_count = 0;
    int n = 0;
    for (int i = 0; i < s->cloud_count && i < p->cloud_count; i++)
        if (cu_plan_products(p, i)) n++;
    if (n > 0) {
        out->clouds = calloc((size_t)n, sizeof *out->clouds);
        if (!out->clouds) {
            cu_error_set(err, CU_EXIT_IO, "PLAN: out of memory");
            return CU_EXIT_IO;
        }
    }
    for (int i = 0; i < s->cloud_count; i++) {
        if (index_out) index_out[i] = -1;
        if (i >= p->cloud_count || !cu_plan_products(p, i)) continue;
        cu_cloud_desc *c = &out->clouds[out->cloud_count];
        *c = s->clouds[i];
        c->has_bake = true;
        c->bake = p->clouds[i].settings;
        c->has_phase = false; /* the settings already hold the resolved phase */
        if (index_out) index_out[i] = out->cloud_count;
        out->cloud_count++;
    }
    return 0;
}

void cu_plan_scene_release(cu_scene *out) {
    if (!out) return;
    free(out->clouds);
    out->clouds = NULL;
    out->cloud_count = 0;
}

/* ---- calibration ------------------------------------------------------------------------------ */

cu_status cu_plan_calibrate(const cu_scene *scene, const char *tmp_dir, int voxels, int res, int threads,
                            bool generic_loop, cu_plan_costs *out, cu_error *err) {
    static const char *text =
        "{\"version\": 1, \"sun\": {\"direction\": [0.4, 0.8, 0.2]},\n"
        " \"bake\": {\"views\": 8},\n"
        " \"clouds\": [{\"name\": \"cal\", \"position\": [0, 1500, 0], \"extinction\": 0.01,\n"
        "   \"ellipsoids\": [{\"center\": [0, 0, 0], \"radii\": [400, 250, 300]},\n"
        "                  {\"center\": [150, 120, 0], \"radii\": [250, 200, 220]}]}],\n"
        " \"camera\": {\"eye\": [-3000, 50, 0], \"look\": [0, 1500, 0]}}\n";
    cu_scene own;
    bool mine = scene == NULL;
    if (mine) {
        cu_status st = cu_scene_load_memory(&own, text, strlen(text), "calibration", err);
        if (st) return st;
        scene = &own;
    }
    cu_bake_desc d = {.scene = scene, .out_dir = tmp_dir, .threads = threads, .voxels = voxels, .resolution = res,
                      .generic_loop = generic_loop};
    cu_bake_report r;
    cu_status st = cu_bake_scene(&d, &r, err);
    if (!st) {
        double vox = 0, voxe = 0, pxs = 0, px = 0;
        for (int i = 0; i < scene->cloud_count; i++) {
            cu_bake_settings bs = cu_bake_settings_for(&d, i);
            double v = (double)cu_cloud_grid_bytes(&scene->clouds[i], bs.voxels) / sizeof(float);
            double p1 = (double)bs.resolution * bs.resolution * (bs.views + 2);
            vox += v;
            voxe += v * scene->clouds[i].ellipsoid_count;
            px += p1;
            pxs += p1 * bs.voxels / (bs.ray_step > 0 ? bs.ray_step : 0.5);
        }
        if (vox > 0 && px > 0) {
            out->generator = r.t.generator / voxe;
            out->light = (r.t.pattern + r.t.absorption + r.t.scattering) / vox;
            out->raycast = r.t.raycast / pxs;
            out->io = r.t.io / px;
        } else {
            *out = cu_plan_default_costs();
        }
        out->threads = r.threads;
        out->source = mine ? "measured now: cu_plan_calibrate, built-in cloud" : "measured now: cu_plan_calibrate on the scene";
    }
    if (mine) cu_scene_free(&own);
    return st;
}

/* ---- output ----------------------------------------------------------------------------------- */

static const char *yes(bool b) { return b ? "yes" : "no"; }

/* ---- shares and fields (docs/plan.md "Shares and cloud fields") ------------------------------- */

/* The baked set cloud i is drawn with: its own or its source's; -1 when it has none. */
static int set_of(const cu_plan *p, int i) {
    const cu_plan_cloud *c = &p->clouds[i];
    int r = c->source >= 0 ? c->source : i;
    return p->clouds[r].products ? r : -1;
}

/* Per field: its clouds, the sets they are drawn with, the clouds that draw another's set; and
 * what the variations cost (each height level, each yaw step: one set per template). */
typedef struct field_sum { int clouds, sets, shared, templates, bound; char cost[200]; } field_sum;

static field_sum field_summary(const cu_plan *p, const cu_scene *s, int k, int *mark) {
    field_sum o = {0};
    const cu_cloud_field *f = &s->fields[k];
    for (int i = 0; i < s->cloud_count; i++) mark[i] = 0;
    for (int i = 0; i < s->cloud_count; i++) {
        if (s->clouds[i].field != k + 1) continue;
        o.clouds++;
        int r = set_of(p, i);
        if (r < 0) continue;
        if (r != i) o.shared++;
        if (!mark[r]) o.sets++;
        mark[r] = 1;
    }
    o.templates = f->template_count + f->cloud_count;
    double l = hypot(s->sun.direction[0], s->sun.direction[2]);
    bool zenith = l < 1e-9;
    o.bound = o.templates * f->heights * (zenith ? 1 : f->yaws);
    snprintf(o.cost, sizeof o.cost,
             "%d templates x %d heights x %d yaws: each height is one set per template%s", o.templates, f->heights,
             f->yaws, zenith ? "; yaw steps share the set under a zenith sun" : ", each yaw step too (the sun is not at the zenith)");
    return o;
}

static cJSON *arr3(const double v[3]) { return cJSON_CreateDoubleArray(v, 3); }

static void add_est(cJSON *o, const char *key, const cu_plan_estimate *e) {
    cJSON *x = cJSON_AddObjectToObject(o, key);
    cJSON_AddNumberToObject(x, "seconds", e->seconds);
    cJSON_AddNumberToObject(x, "bake_bytes", e->bake_bytes);
    cJSON_AddNumberToObject(x, "texture_bytes", e->texture_bytes);
    cJSON_AddNumberToObject(x, "voxels", e->voxels);
    cJSON_AddNumberToObject(x, "pixels", e->pixels);
    cJSON_AddNumberToObject(x, "rays", e->rays);
    cJSON_AddNumberToObject(x, "images", e->images);
    cJSON_AddNumberToObject(x, "sets", e->sets);
}

char *cu_plan_to_json(const cu_plan *p, const cu_scene *s) {
    cJSON *root = cJSON_CreateObject();
    cJSON_AddStringToObject(root, "scene", s->path[0] ? s->path : "default");
    cJSON_AddBoolToObject(root, "exact", p->exact);
    cJSON *b = cJSON_AddObjectToObject(root, "build");
    cJSON_AddBoolToObject(b, "gl", p->systems[4].scheduled);
    cJSON_AddBoolToObject(b, "editor", p->systems[5].scheduled);
    cJSON *cj = cJSON_AddObjectToObject(root, "camera");
    cJSON_AddStringToObject(cj, "source", p->camera_source);
    cJSON_AddItemToObject(cj, "min", arr3(p->cam_min));
    cJSON_AddItemToObject(cj, "max", arr3(p->cam_max));
    cJSON_AddNumberToObject(cj, "fov", p->fov);
    cJSON_AddNumberToObject(cj, "far", p->far_plane);
    int fr[2] = {p->width, p->height};
    cJSON_AddItemToObject(cj, "frame", cJSON_CreateIntArray(fr, 2));
    cJSON *sys = cJSON_AddArrayToObject(root, "systems");
    for (int i = 0; i < CU_PLAN_SYSTEMS; i++) {
        cJSON *o = cJSON_CreateObject();
        cJSON_AddStringToObject(o, "name", p->systems[i].name);
        cJSON_AddBoolToObject(o, "scheduled", p->systems[i].scheduled);
        cJSON_AddStringToObject(o, "why", p->systems[i].why);
        cJSON_AddItemToArray(sys, o);
    }
    cJSON *cl = cJSON_AddArrayToObject(root, "clouds");
    for (int i = 0; i < p->cloud_count; i++) {
        const cu_plan_cloud *c = &p->clouds[i];
        cJSON *o = cJSON_CreateObject();
        cJSON_AddStringToObject(o, "name", s->clouds[i].name);
        char hex[17];
        snprintf(hex, sizeof hex, "%016llx", (unsigned long long)c->share_key);
        cJSON_AddStringToObject(o, "share_key", hex);
        cJSON_AddBoolToObject(o, "baked", c->source == -1 && c->products != 0);
        if (c->source >= 0) {
            cJSON_AddStringToObject(o, "shares", s->clouds[c->source].name);
            cJSON_AddNumberToObject(o, "ring_phi0", c->ring_phi0);
            cJSON_AddStringToObject(o, "why_shared", c->why_shared);
        } else {
            cJSON_AddNullToObject(o, "shares");
        }
        cJSON *pr = cJSON_AddObjectToObject(o, "products");
        cJSON *r = cJSON_AddObjectToObject(pr, "ring");
        cJSON_AddNumberToObject(r, "count", c->views);
        cJSON_AddStringToObject(r, "why", c->why_ring);
        cJSON *u = cJSON_AddObjectToObject(pr, "under");
        cJSON_AddBoolToObject(u, "made", (c->products & CU_PLAN_UNDER) != 0);
        cJSON_AddStringToObject(u, "why", c->why_under);
        cJSON *t = cJSON_AddObjectToObject(pr, "transmittance");
        cJSON_AddBoolToObject(t, "made", (c->products & CU_PLAN_TRANS) != 0);
        cJSON_AddStringToObject(t, "why", c->why_trans);
        cJSON_AddNumberToObject(o, "resolution", c->resolution);
        cJSON_AddNumberToObject(t, "resolution", c->trans_resolution);
        cJSON_AddNumberToObject(o, "bake_resolution", c->settings.resolution); /* the rays' grid */
        cJSON_AddStringToObject(o, "why_resolution", c->why_resolution);
        cJSON *left = cJSON_AddArrayToObject(o, "left_out");
        if (!(c->products & CU_PLAN_RING)) cJSON_AddItemToArray(left, cJSON_CreateString("ring"));
        if (!(c->products & CU_PLAN_UNDER)) cJSON_AddItemToArray(left, cJSON_CreateString("under"));
        if (!(c->products & CU_PLAN_TRANS)) cJSON_AddItemToArray(left, cJSON_CreateString("transmittance"));
        if (c->source >= 0) cJSON_AddItemToArray(left, cJSON_CreateString("own set (shared)"));
        cJSON_AddNumberToObject(o, "min_distance", isfinite(c->min_distance) ? c->min_distance : -1);
        cJSON_AddNumberToObject(o, "max_elevation", c->max_elevation);
        cJSON_AddNumberToObject(o, "max_under_weight", c->max_under_weight);
        cJSON_AddNumberToObject(o, "max_pixels", isfinite(c->max_pixels) ? c->max_pixels : -1);
        add_est(o, "estimate", &c->est);
        cJSON_AddItemToArray(cl, o);
    }
    /* shares: every baked set drawn by more than one cloud, with how many draw it */
    int *uses = calloc((size_t)(p->cloud_count ? p->cloud_count : 1), sizeof *uses);
    cJSON *sh = cJSON_AddArrayToObject(root, "shares");
    if (uses) {
        for (int i = 0; i < p->cloud_count; i++) {
            int r = set_of(p, i);
            if (r >= 0) uses[r]++;
        }
        for (int i = 0; i < p->cloud_count; i++)
            if (uses[i] > 1) {
                cJSON *o = cJSON_CreateObject();
                cJSON_AddStringToObject(o, "set", s->clouds[i].name);
                cJSON_AddNumberToObject(o, "clouds", uses[i]);
                cJSON_AddItemToArray(sh, o);
            }
        cJSON *fl = cJSON_AddArrayToObject(root, "fields");
        for (int k = 0; k < s->field_count; k++) {
            field_sum fs = field_summary(p, s, k, uses);
            cJSON *o = cJSON_CreateObject();
            cJSON_AddStringToObject(o, "name", s->fields[k].name);
            cJSON_AddNumberToObject(o, "clouds", fs.clouds);
            cJSON_AddNumberToObject(o, "templates", fs.templates);
            cJSON_AddNumberToObject(o, "sets", fs.sets);
            cJSON_AddNumberToObject(o, "shared", fs.shared);
            cJSON_AddNumberToObject(o, "sets_at_most", fs.bound);
            cJSON_AddStringToObject(o, "cost", fs.cost);
            cJSON_AddItemToArray(fl, o);
        }
        free(uses);
    }
    cJSON *tot = cJSON_AddObjectToObject(root, "totals");
    cJSON_AddNumberToObject(tot, "ring_views", p->ring_views);
    cJSON_AddNumberToObject(tot, "under_views", p->under_views);
    cJSON_AddNumberToObject(tot, "transmittance_maps", p->transmittance_maps);
    cJSON_AddNumberToObject(tot, "baked_sets", p->baked_sets);
    add_est(tot, "plan", &p->plan);
    add_est(tot, "everything", &p->everything);
    cJSON *sv = cJSON_AddObjectToObject(tot, "saving");
    double ts = p->everything.seconds - p->plan.seconds, tb = p->everything.texture_bytes - p->plan.texture_bytes;
    cJSON_AddNumberToObject(sv, "seconds", ts);
    cJSON_AddNumberToObject(sv, "texture_bytes", tb);
    cJSON_AddNumberToObject(sv, "bake_bytes", p->everything.bake_bytes - p->plan.bake_bytes);
    cJSON_AddNumberToObject(sv, "time_fraction", p->everything.seconds > 0 ? ts / p->everything.seconds : 0);
    cJSON_AddNumberToObject(sv, "texture_fraction", p->everything.texture_bytes > 0 ? tb / p->everything.texture_bytes : 0);
    cJSON *k = cJSON_AddObjectToObject(root, "calibration");
    cJSON_AddNumberToObject(k, "generator_s_per_voxel_ellipsoid", p->costs.generator);
    cJSON_AddNumberToObject(k, "light_s_per_voxel", p->costs.light);
    cJSON_AddNumberToObject(k, "raycast_s_per_pixel_step", p->costs.raycast);
    cJSON_AddNumberToObject(k, "io_s_per_pixel", p->costs.io);
    cJSON_AddNumberToObject(k, "threads", p->costs.threads);
    cJSON_AddStringToObject(k, "source", p->costs.source ? p->costs.source : "");
    char *txt = cJSON_Print(root);
    cJSON_Delete(root);
    return txt;
}

static void mib(char *b, size_t cap, double bytes) { snprintf(b, cap, "%.1f MiB", bytes / (1024.0 * 1024.0)); }

void cu_plan_print(const cu_plan *p, const cu_scene *s, void *file) {
    FILE *f = file;
    fprintf(f, "plan for %s\n", s->path[0] ? s->path : "the default scene");
    fprintf(f, "camera (%s): x %.0f..%.0f, y %.0f..%.0f, z %.0f..%.0f; fov %.1f°, frame %dx%d, far %.0f m\n",
            p->camera_source, p->cam_min[0], p->cam_max[0], p->cam_min[1], p->cam_max[1], p->cam_min[2], p->cam_max[2],
            p->fov, p->width, p->height, p->far_plane);
    fprintf(f, "systems:\n");
    for (int i = 0; i < CU_PLAN_SYSTEMS; i++)
        fprintf(f, "  %-20s %-9s %s\n", p->systems[i].name, p->systems[i].scheduled ? "scheduled" : "left out", p->systems[i].why);
    fprintf(f, "clouds:\n");
    for (int i = 0; i < p->cloud_count; i++) {
        const cu_plan_cloud *c = &p->clouds[i];
        fprintf(f, "  %s", s->clouds[i].name);
        if (c->source >= 0) fprintf(f, ": shares the set of '%s' (%s)\n", s->clouds[c->source].name, c->why_shared);
        else if (!c->products) fprintf(f, ": not baked\n");
        else if (c->resolution && c->settings.resolution != c->resolution)
            fprintf(f, ": baked, views at %d px (supersampled on the %d-px grid)\n", c->resolution, c->settings.resolution);
        else fprintf(f, ": baked at %d px\n", c->resolution);
        fprintf(f, "    ring views    %3d  %s\n", c->views, c->why_ring);
        fprintf(f, "    under view    %3s  %s\n", yes(c->products & CU_PLAN_UNDER), c->why_under);
        fprintf(f, "    transmittance %3s  %s\n", yes(c->products & CU_PLAN_TRANS), c->why_trans);
        fprintf(f, "    resolution    %3d  %s\n", c->resolution, c->why_resolution);
        if (c->trans_resolution) fprintf(f, "    shadow map    %3d  the transmittance map keeps the bake's resolution\n", c->trans_resolution);
        if (c->source == -1 && c->products) {
            char a[32], b[32];
            mib(a, sizeof a, c->est.texture_bytes);
            mib(b, sizeof b, c->est.bake_bytes);
            fprintf(f, "    estimate      %.2f s, %d images, textures %s, bake peak %s\n", c->est.seconds, c->est.images, a, b);
        }
    }
    char a[32], b[32], c2[32], d[32];
    mib(a, sizeof a, p->plan.texture_bytes);
    mib(b, sizeof b, p->everything.texture_bytes);
    mib(c2, sizeof c2, p->plan.bake_bytes);
    mib(d, sizeof d, p->everything.bake_bytes);
    fprintf(f, "totals: %d baked sets, %d ring views, %d under views, %d transmittance maps\n", p->baked_sets, p->ring_views,
            p->under_views, p->transmittance_maps);
    fprintf(f, "  plan:       %.2f s, %d images, textures %s, bake peak %s\n", p->plan.seconds, p->plan.images, a, c2);
    fprintf(f, "  everything: %.2f s, %d images, textures %s, bake peak %s\n", p->everything.seconds, p->everything.images, b, d);
    double ts = p->everything.seconds - p->plan.seconds;
    double tb = p->everything.texture_bytes - p->plan.texture_bytes;
    char tbs[32];
    mib(tbs, sizeof tbs, tb);
    fprintf(f, "  saving:     %.2f s (%.0f%%), textures %s (%.0f%%), %d images, %.1f Mpixels written\n", ts,
            p->everything.seconds > 0 ? 100.0 * ts / p->everything.seconds : 0.0, tbs,
            p->everything.texture_bytes > 0 ? 100.0 * tb / p->everything.texture_bytes : 0.0,
            p->everything.images - p->plan.images, (p->everything.pixels - p->plan.pixels) / 1e6);
    int *uses = calloc((size_t)(p->cloud_count ? p->cloud_count : 1), sizeof *uses);
    if (uses) {
        int nsh = 0, ndraw = 0;
        for (int i = 0; i < p->cloud_count; i++) {
            int r = set_of(p, i);
            if (r >= 0) uses[r]++;
        }
        for (int i = 0; i < p->cloud_count; i++)
            if (uses[i] > 1) {
                nsh++;
                ndraw += uses[i];
            }
        if (nsh) {
            fprintf(f, "shares: %d baked sets are drawn by %d clouds:", nsh, ndraw);
            int shown = 0;
            for (int i = 0; i < p->cloud_count && shown < 16; i++)
                if (uses[i] > 1) fprintf(f, "%s %s x%d", shown++ ? "," : "", s->clouds[i].name, uses[i]);
            fprintf(f, "%s\n", nsh > 16 ? ", ..." : "");
        }
        for (int k = 0; k < s->field_count; k++) {
            field_sum fs = field_summary(p, s, k, uses);
            fprintf(f, "field %s: %d clouds from %d templates drawn with %d baked sets (at most %d: %s); %d clouds draw "
                       "another's set\n",
                    s->fields[k].name, fs.clouds, fs.templates, fs.sets, fs.bound, fs.cost, fs.shared);
        }
        free(uses);
    }
    fprintf(f, "estimates: %s (%d threads)\n", p->costs.source ? p->costs.source : "", p->costs.threads);
}
