/* test_stability.c — the numerical stability matrix (docs/accuracy.md).
 *
 * Cases are generated combinatorially; every case asserts the invariants that must hold however
 * stiff the input: no NaN/Inf in images, weights, light fields or ECS state; alpha in [0, 1];
 * weights sum to 1; no energy created; monotone in density; continuous where docs/contract.md §5.2 promises.
 *
 * The energy bounds, per unit irradiance I0 (derivation in docs/accuracy.md §stability):
 *  (1) beam: power removed from the sun's beam, Σ_v σt(v)·direct(v)·h³, cannot exceed the beam
 *      crossing the grid box, A⊥ = |Lx|·Ay·Az + |Ly|·Ax·Az + |Lz|·Ax·Ay (a column of constant σt
 *      with direct at voxel centres sums to x/(2 sinh(x/2)) ≤ 1 per unit area, x = σt·h).
 *  (2) multiple scattering: ms = h·Σ_d w[d]·S, w[d] = Σ_j F_j(d)/(4π σ̄ h), S = σs·direct
 *      ≤ ω·β·ρmax and Σ_d F_j(d) ≤ 1 per order, so ms ≤ (M − 1)·ω·(ρmax/ρ̄)/(4π); ρ̄ (the pattern's
 *      density, the mean non-empty ρ) ≥ the smallest non-zero ρ, which gives a bound computable here.
 *  (3) pixel: L = ∫T σs [direct·p/(4π) + ms] ds ≤ ω·alpha·(p_max/(4π) + ms_max), since
 *      ∫T σt ds = alpha and direct ≤ 1.
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "cloud_bake/bake.h"
#include "cloud_blend/blend.h"
#include "billboard/cloud_runtime.h"
#include "cloud_light/light.h"
#include "cloud_light/phase.h"
#include "cloud_model/cloud_model.h"
#include "core/util.h"
#include "ecs/ecs.h"
#include "scene/scene.h"
#include "tests/test.h"

static int g_cases;
/* The tightest observed/bound ratios, printed so a reader sees how sharp each bound is. */
static double g_beam_ratio, g_ms_ratio, g_pixel_ratio;

static bool all_finite(const float *p, size_t n) {
    for (size_t i = 0; i < n; i++)
        if (!isfinite(p[i])) return false;
    return true;
}

/* ---- light + ray cast matrix ---------------------------------------------------------------- */

typedef struct lit {
    cu_grid grid;
    cu_phase phase;
    cu_light_field light;
    cu_volume vol;
    bool ok;
} lit;

static void lit_free(lit *l) {
    cu_volume_fini(&l->vol);
    cu_light_field_free(&l->light);
    cu_phase_fini(&l->phase);
    cu_grid_free(&l->grid);
}

static bool lit_make(lit *l, const cu_cloud_desc *c, int voxels, double g, double beta, double albedo, cu_v3 sun, int orders) {
    memset(l, 0, sizeof *l);
    cu_error err = {0};
    if (cu_cloud_voxelize(c, voxels, 1, &l->grid, &err)) return false;
    cu_phase_desc pd = {.model = CU_PHASE_CORNETTE_SHANKS, .g = g};
    if (cu_phase_init(&l->phase, &pd, &err)) return false;
    cu_light_params lp = {.sun_dir = sun, .sun_visible = sun.y >= 0, .extinction = beta, .albedo = albedo,
                          .phase = &l->phase, .orders = orders, .pattern_radius = 2, .absorption = CU_ABSORB_UPSTREAM,
                          .threads = 1, .pattern_photons = 512};
    if (cu_light_compute(&l->grid, &lp, &l->light, NULL, &err)) {
        fprintf(stderr, "light: %s\n", err.msg);
        return false;
    }
    cu_volume_desc vd = {.grid = &l->grid, .light = &l->light, .extinction = beta, .albedo = albedo, .phase = &l->phase,
                         .sun_dir = sun, .exact_alpha = true, .threads = 1};
    if (cu_volume_init(&l->vol, &vd, &err)) return false;
    l->ok = true;
    return true;
}

static cu_ellipsoid g_sphere = {{0, 0, 0}, {100, 100, 100}, 1.0, 0.5};

static cu_cloud_desc sphere_cloud(void) {
    cu_cloud_desc c;
    memset(&c, 0, sizeof c);
    snprintf(c.name, sizeof c.name, "s");
    c.position[1] = 1500;
    c.extinction = 0.01;
    c.albedo = 1;
    c.ellipsoids = &g_sphere;
    c.ellipsoid_count = 1;
    return c;
}

static cu_status render_small(const cu_volume *v, cu_v3 eye, int res, cu_image *img) {
    cu_error err = {0};
    double d = cu_v3_len(eye);
    cu_camera cam = cu_camera_look(eye, cu_v3_make(0, 0, 0), d > 1e-9 ? 2 * atan(150.0 / d) / CU_DEG : 90, res, res);
    if (d <= 1e-9) cam = cu_camera_look(eye, cu_v3_make(1, 0.3, 0.2), 90, res, res);
    const double irr[3] = {1, 1, 1};
    return cu_volume_render(v, &cam, irr, 1, img, NULL, &err);
}

TEST(stability, light_matrix) {
    const double taus[] = {1e-6, 1e-3, 1, 100, 1e4};
    const double gs[] = {-0.99, 0, 0.9, 0.99, 0.999};
    const double albedos[] = {0, 1};
    const cu_v3 suns[] = {cu_v3_make(0, 1, 0), cu_v3_make(1, 0, 0), cu_v3_norm(cu_v3_make(0.3, -0.8, 0.2)),
                          cu_v3_make(0, 0, 1), cu_v3_norm(cu_v3_make(1, 1, 1))};
    const char *sun_names[] = {"zenith", "horizon", "below", "axis_z", "diagonal"};
    cu_cloud_desc c = sphere_cloud();
    const int M = 3;
    for (int ti = 0; ti < 5; ti++)
        for (int gi = 0; gi < 5; gi++)
            for (int ai = 0; ai < 2; ai++)
                for (int si = 0; si < 5; si++) {
                    g_cases++;
                    double beta = taus[ti] / (100.0 * 1.5);
                    lit a, b;
                    bool ok = lit_make(&a, &c, 10, gs[gi], beta, albedos[ai], suns[si], M);
                    bool ok2 = ok && lit_make(&b, &c, 10, gs[gi], 2 * beta, albedos[ai], suns[si], M);
                    CHECK_MSG(ok && ok2, "tau %g g %g albedo %g sun %s: light/volume failed", taus[ti], gs[gi], albedos[ai], sun_names[si]);
                    if (!ok || !ok2) {
                        if (ok) lit_free(&a);
                        continue;
                    }
                    size_t nv = (size_t)a.grid.nx * (size_t)a.grid.ny * (size_t)a.grid.nz;
                    double h = a.grid.voxel, rmax = 0, rmin_nz = INFINITY, removed = 0;
                    bool finite = all_finite(a.light.direct, nv) && all_finite(a.light.ms, nv), range = true, mono = true;
                    for (size_t v = 0; v < nv; v++) {
                        float rho = a.grid.density[v];
                        if (rho > rmax) rmax = rho;
                        if (rho > 0 && rho < rmin_nz) rmin_nz = rho;
                        range &= a.light.direct[v] >= 0 && a.light.direct[v] <= 1 && a.light.ms[v] >= 0;
                        mono &= b.light.direct[v] <= a.light.direct[v] + 1e-6f;
                        removed += beta * rho * a.light.direct[v] * h * h * h;
                    }
                    double ms_bound = rmin_nz < INFINITY ? (M - 1) * albedos[ai] * (rmax / rmin_nz) / (4 * CU_PI) : 0;
                    double ms_max = 0;
                    for (size_t v = 0; v < nv; v++) ms_max = fmax(ms_max, a.light.ms[v]);
                    double ax = a.grid.nx * h, ay = a.grid.ny * h, az = a.grid.nz * h;
                    cu_v3 L = suns[si];
                    double aperp = fabs(L.x) * ay * az + fabs(L.y) * ax * az + fabs(L.z) * ax * ay;
                    g_beam_ratio = fmax(g_beam_ratio, removed / aperp);
                    if (ms_bound > 0) g_ms_ratio = fmax(g_ms_ratio, ms_max / ms_bound);
                    CHECK_MSG(finite, "tau %g g %g w %g sun %s: light field not finite", taus[ti], gs[gi], albedos[ai], sun_names[si]);
                    CHECK_MSG(range, "tau %g g %g w %g sun %s: direct outside [0,1] or ms < 0", taus[ti], gs[gi], albedos[ai], sun_names[si]);
                    CHECK_MSG(mono, "tau %g g %g w %g sun %s: direct grew with density", taus[ti], gs[gi], albedos[ai], sun_names[si]);
                    CHECK_MSG(removed <= 1.05 * aperp + 1e-9, "tau %g g %g sun %s: beam power removed %g > A_perp %g",
                              taus[ti], gs[gi], sun_names[si], removed, aperp);
                    CHECK_MSG(ms_max <= ms_bound * (1 + 1e-4) + 1e-12, "tau %g g %g w %g sun %s: ms %g > bound %g", taus[ti],
                              gs[gi], albedos[ai], sun_names[si], ms_max, ms_bound);
                    if (suns[si].y < 0) CHECK_MSG(ms_max == 0, "sun below: ms %g != 0", ms_max);
                    double pmax = fmax(cu_phase_eval_exact(CU_PHASE_CORNETTE_SHANKS, gs[gi], 1.0),
                                       cu_phase_eval_exact(CU_PHASE_CORNETTE_SHANKS, gs[gi], -1.0));
                    const cu_v3 eyes[] = {cu_v3_make(1500, -1500, 0), cu_v3_make(0, -1500, 0), cu_v3_make(0, 0, 0)};
                    for (int e = 0; e < 3; e++) {
                        cu_image ia = {0}, ib = {0};
                        if (render_small(&a.vol, eyes[e], 8, &ia) || render_small(&b.vol, eyes[e], 8, &ib)) {
                            CHECK_MSG(0, "render failed");
                            cu_image_free(&ia);
                            cu_image_free(&ib);
                            continue;
                        }
                        size_t np = (size_t)ia.width * (size_t)ia.height;
                        CHECK_MSG(all_finite(ia.rgba, 4 * np), "tau %g g %g sun %s eye %d: image not finite", taus[ti], gs[gi], sun_names[si], e);
                        for (size_t p = 0; p < np; p++) {
                            float al = ia.rgba[4 * p + 3], rad = ia.rgba[4 * p];
                            double bound = albedos[ai] * al * (pmax / (4 * CU_PI) + ms_bound);
                            if (bound > 1e-6) g_pixel_ratio = fmax(g_pixel_ratio, rad / bound);
                            if (!(al >= 0 && al <= 1) || !(rad >= 0) || rad > bound * (1 + 1e-3) + 1e-7 ||
                                ib.rgba[4 * p + 3] < al - 1e-5f || (suns[si].y < 0 && rad != 0)) {
                                CHECK_MSG(0, "tau %g g %g w %g sun %s eye %d px %zu: alpha %g (2x: %g) radiance %g bound %g", taus[ti],
                                          gs[gi], albedos[ai], sun_names[si], e, p, al, ib.rgba[4 * p + 3], rad, bound);
                                break;
                            }
                        }
                        cu_image_free(&ia);
                        cu_image_free(&ib);
                    }
                    lit_free(&a);
                    lit_free(&b);
                }
}

/* ---- the light options beyond the paper, docs/contract.md §3.8 (docs/light.md §8) over the same extremes ----
 * Coarse ms grid (off, 4 cells, 1 cell), ambient light (none, sky + ground), ms shape (isotropic,
 * lobes) × optical depth × g → ±1 × sun (zenith, horizon, below): the light field and a small
 * image stay finite and non-negative, ambient J ≤ (sky + ground)/2, alpha in [0, 1], and with the
 * sun below the horizon a pixel holds only the ambient light: radiance ≤ ω·alpha·max J. */
TEST(stability, light_matrix_beyond_spec) {
    const double taus[] = {1e-6, 1, 1e4};
    const double gs[] = {-0.999, 0.85, 0.999};
    const cu_v3 suns[] = {cu_v3_make(0, 1, 0), cu_v3_make(1, 0, 0), cu_v3_norm(cu_v3_make(0.3, -0.8, 0.2))};
    const int coarse[] = {0, 4, 1};
    cu_cloud_desc c = sphere_cloud();
    for (int ti = 0; ti < 3; ti++)
        for (int gi = 0; gi < 3; gi++)
            for (int si = 0; si < 3; si++)
                for (int ci = 0; ci < 3; ci++)
                    for (int opt = 0; opt < 4; opt++) {
                        g_cases++;
                        const bool amb = opt & 1, lobes = opt & 2;
                        const double sky = amb ? 0.04 : 0, ground = amb ? 0.02 : 0;
                        double beta = taus[ti] / (100.0 * 1.5);
                        lit l;
                        memset(&l, 0, sizeof l);
                        cu_error err = {0};
                        cu_phase_desc pd = {.model = CU_PHASE_CORNETTE_SHANKS, .g = gs[gi]};
                        bool ok = !cu_cloud_voxelize(&c, 10, 1, &l.grid, &err) && !cu_phase_init(&l.phase, &pd, &err);
                        cu_light_params lp = {.sun_dir = suns[si], .sun_visible = suns[si].y >= 0, .extinction = beta,
                                              .albedo = 1, .phase = &l.phase, .orders = 4, .pattern_radius = 2,
                                              .absorption = CU_ABSORB_UPSTREAM, .threads = 1, .pattern_photons = 512,
                                              .ambient_sky = sky, .ambient_ground = ground, .ms_voxels = coarse[ci]};
                        ok = ok && !cu_light_compute(&l.grid, &lp, &l.light, NULL, &err);
                        cu_volume_desc vd = {.grid = &l.grid, .light = &l.light, .extinction = beta, .albedo = 1,
                                             .phase = &l.phase, .sun_dir = suns[si], .exact_alpha = true, .threads = 1,
                                             .ms_lobes = lobes};
                        ok = ok && !cu_volume_init(&l.vol, &vd, &err);
                        CHECK_MSG(ok, "tau %g g %g sun %d coarse %d opt %d: %s", taus[ti], gs[gi], si, coarse[ci], opt, err.msg);
                        if (!ok) {
                            lit_free(&l);
                            continue;
                        }
                        size_t nv = (size_t)l.grid.nx * (size_t)l.grid.ny * (size_t)l.grid.nz;
                        bool good = all_finite(l.light.direct, nv) && all_finite(l.light.ms, nv);
                        double jmax = 0;
                        for (size_t v = 0; v < nv; v++) {
                            good &= l.light.ms[v] >= 0;
                            if (l.light.ambient) {
                                good &= isfinite(l.light.ambient[v]) && l.light.ambient[v] >= 0;
                                jmax = fmax(jmax, l.light.ambient[v]);
                            }
                        }
                        CHECK_MSG(good, "tau %g g %g sun %d coarse %d opt %d: light field", taus[ti], gs[gi], si, coarse[ci], opt);
                        CHECK_MSG(jmax <= 0.5 * (sky + ground) * (1 + 1e-5), "ambient J %g", jmax);
                        CHECK_MSG(amb == (l.light.ambient != NULL), "ambient field present: %d", l.light.ambient != NULL);
                        const cu_v3 eyes[] = {cu_v3_make(1500, -1500, 0), cu_v3_make(0, 0, 0)};
                        for (int e = 0; e < 2; e++) {
                            cu_image im = {0};
                            if (render_small(&l.vol, eyes[e], 8, &im)) {
                                CHECK_MSG(0, "render failed");
                                continue;
                            }
                            size_t np = (size_t)im.width * (size_t)im.height;
                            CHECK_MSG(all_finite(im.rgba, 4 * np), "image not finite");
                            for (size_t p = 0; p < np; p++) {
                                float al = im.rgba[4 * p + 3], rad = im.rgba[4 * p];
                                bool bad = !(al >= 0 && al <= 1) || !(rad >= 0) ||
                                           (suns[si].y < 0 && rad > al * jmax * (1 + 1e-3) + 1e-9);
                                if (bad) {
                                    CHECK_MSG(0, "tau %g g %g sun %d coarse %d opt %d eye %d px %zu: alpha %g radiance %g J %g",
                                              taus[ti], gs[gi], si, coarse[ci], opt, e, p, al, rad, jmax);
                                    break;
                                }
                            }
                            cu_image_free(&im);
                        }
                        lit_free(&l);
                    }
}

/* ---- generator: voxels 1 … 400, radii down to a voxel and beyond, overlaps ------------------ */

TEST(stability, generator_matrix) {
    cu_ellipsoid big = {{0, 0, 0}, {1000, 10, 10}, 1, 0.2};
    cu_ellipsoid tiny = {{100, 0, 0}, {0.01, 0.01, 0.01}, 1, 1};
    cu_ellipsoid ov[3] = {{{0, 0, 0}, {300, 200, 200}, 0.9, 0.5}, {{50, 0, 0}, {300, 200, 200}, 0.9, 0.5}, {{-50, 20, 0}, {300, 200, 200}, 0.9, 0.5}};
    cu_ellipsoid huge = {{0, 0, 0}, {1e5, 1e5, 1e5}, 1, 0};
    struct { const char *name; cu_ellipsoid *e; int n; } shapes[] = {
        {"flat", &big, 1}, {"tiny", &tiny, 1}, {"overlap", ov, 3}, {"huge", &huge, 1}};
    const int voxels[] = {1, 2, 3, 7, 400};
    for (int si = 0; si < 4; si++)
        for (int vi = 0; vi < 5; vi++) {
            if (voxels[vi] == 400 && si != 0) continue; /* 400 only on the flat cloud: fast */
            g_cases++;
            cu_cloud_desc c = sphere_cloud();
            c.ellipsoids = shapes[si].e;
            c.ellipsoid_count = shapes[si].n;
            cu_grid g;
            cu_error err = {0};
            cu_status st = cu_cloud_voxelize(&c, voxels[vi], 1, &g, &err);
            CHECK_MSG(st == 0, "%s voxels %d: %s", shapes[si].name, voxels[vi], err.msg);
            if (st) continue;
            size_t n = (size_t)g.nx * (size_t)g.ny * (size_t)g.nz;
            CHECK(g.nx >= 1 && g.ny >= 1 && g.nz >= 1 && g.voxel > 0 && isfinite(g.voxel));
            int longest = g.nx > g.ny ? (g.nx > g.nz ? g.nx : g.nz) : (g.ny > g.nz ? g.ny : g.nz);
            CHECK_MSG(longest == voxels[vi], "%s voxels %d: longest side %d", shapes[si].name, voxels[vi], longest);
            float mx = 0;
            bool ok = true;
            for (size_t i = 0; i < n; i++) {
                ok &= isfinite(g.density[i]) && g.density[i] >= 0 && g.density[i] <= 1;
                if (g.density[i] > mx) mx = g.density[i];
            }
            CHECK_MSG(ok, "%s voxels %d: density outside [0,1]", shapes[si].name, voxels[vi]);
            if (si == 2 && voxels[vi] >= 7) CHECK_MSG(mx == 1.0f, "overlap: max density %g, want clamped to 1", mx);
            cu_grid_free(&g);
        }
    /* monotone: adding an ellipsoid inside the box never lowers a voxel's density */
    for (int vi = 2; vi < 4; vi++) {
        g_cases++;
        cu_cloud_desc c = sphere_cloud();
        c.ellipsoids = ov;
        c.ellipsoid_count = 2;
        cu_grid g2, g3;
        cu_error err = {0};
        cu_ellipsoid inner[3] = {ov[0], ov[1], {{0, 0, 0}, {100, 80, 80}, 0.3, 0.1}};
        cu_cloud_desc c3 = c;
        c3.ellipsoids = inner;
        c3.ellipsoid_count = 3;
        if (cu_cloud_voxelize(&c, voxels[vi], 1, &g2, &err) || cu_cloud_voxelize(&c3, voxels[vi], 1, &g3, &err)) {
            CHECK(0);
            continue;
        }
        CHECK(g2.nx == g3.nx && g2.ny == g3.ny && g2.nz == g3.nz);
        size_t n = (size_t)g2.nx * (size_t)g2.ny * (size_t)g2.nz;
        bool mono = true;
        for (size_t i = 0; i < n && g2.nx == g3.nx; i++) mono &= g3.density[i] >= g2.density[i];
        CHECK_MSG(mono, "voxels %d: density decreased when an ellipsoid was added", voxels[vi]);
        cu_grid_free(&g2);
        cu_grid_free(&g3);
    }
}

/* ---- scene loader: negative, NaN, infinite values are exit 2 with file:line:col -------------- */

TEST(stability, loader_rejects_bad_values) {
    const char *pre = "{\"version\": 1, \"sun\": {\"direction\": [0.4, 0.8, 0.2]}, \"camera\": {\"eye\": [-3000, 50, 0], \"look\": [0, 1500, 0]}, \"clouds\": [{\"name\": \"a\", \"position\": [0, 1500, 0], ";
    const char *bad[] = {
        "\"ellipsoids\": [{\"center\": [0,0,0], \"radii\": [-400, 250, 300]}]}]}",
        "\"ellipsoids\": [{\"center\": [0,0,0], \"radii\": [0, 250, 300]}]}]}",
        "\"ellipsoids\": [{\"center\": [0,0,0], \"radii\": [NaN, 250, 300]}]}]}",
        "\"ellipsoids\": [{\"center\": [0,0,0], \"radii\": [400, 250, 300], \"density_center\": -1}]}]}",
        "\"ellipsoids\": [{\"center\": [0,0,0], \"radii\": [400, 250, 300], \"density_surface\": -0.2}]}]}",
        "\"ellipsoids\": [{\"center\": [0,0,0], \"radii\": [1e999, 250, 300]}]}]}",
        "\"ellipsoids\": [{\"center\": [0,0,\"nan\"], \"radii\": [400, 250, 300]}]}]}",
        "\"extinction\": -0.01, \"ellipsoids\": [{\"center\": [0,0,0], \"radii\": [400, 250, 300]}]}]}",
        "\"extinction\": NaN, \"ellipsoids\": [{\"center\": [0,0,0], \"radii\": [400, 250, 300]}]}]}",
        "\"albedo\": -0.5, \"ellipsoids\": [{\"center\": [0,0,0], \"radii\": [400, 250, 300]}]}]}",
        "\"albedo\": 1.5, \"ellipsoids\": [{\"center\": [0,0,0], \"radii\": [400, 250, 300]}]}]}",
        "\"bake\": {\"voxels\": -5}, \"ellipsoids\": [{\"center\": [0,0,0], \"radii\": [400, 250, 300]}]}]}",
        "\"bake\": {\"views\": 0}, \"ellipsoids\": [{\"center\": [0,0,0], \"radii\": [400, 250, 300]}]}]}",
        "\"bake\": {\"phase\": {\"g\": 1.5}}, \"ellipsoids\": [{\"center\": [0,0,0], \"radii\": [400, 250, 300]}]}]}",
        "\"bake\": {\"view_distance\": -3000}, \"ellipsoids\": [{\"center\": [0,0,0], \"radii\": [400, 250, 300]}]}]}",
        "\"position\": [0, -Infinity, 0], \"ellipsoids\": [{\"center\": [0,0,0], \"radii\": [400, 250, 300]}]}]}",
    };
    for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
        g_cases++;
        char text[1024];
        snprintf(text, sizeof text, "%s%s", pre, bad[i]);
        cu_scene s;
        cu_error err = {0};
        cu_status st = cu_scene_load_memory(&s, text, strlen(text), "bad.json", &err);
        CHECK_MSG(st == CU_EXIT_INPUT, "case %zu: status %d (want 2) for %s", i, st, bad[i]);
        CHECK_MSG(strncmp(err.msg, "bad.json:1:", 11) == 0, "case %zu: message '%s' does not name bad.json:line:col", i, err.msg);
        if (st == 0) cu_scene_free(&s);
    }
    /* the good one loads (so the cases above fail for their value, not the frame) */
    char text[1024];
    snprintf(text, sizeof text, "%s%s", pre, "\"ellipsoids\": [{\"center\": [0,0,0], \"radii\": [400, 250, 300]}]}]}");
    cu_scene s;
    cu_error err = {0};
    CHECK_EQ_INT(cu_scene_load_memory(&s, text, strlen(text), "good.json", &err), 0);
    cu_scene_free(&s);
}

/* ---- blend: n = 1, 2, 3, 32, 1024 × extreme observers × modes ---------------------------------- */

static double view_weight(const cu_blend_result *r, int v) {
    double w = 0;
    for (int k = 0; k < 3; k++)
        if (r->view[k] == v) w += r->weight[k];
    return w;
}

TEST(stability, blend_observers) {
    const int ns[] = {1, 2, 3, 32, 1024};
    const cu_v3 c = cu_v3_make(0, 1500, 0);
    for (int ni = 0; ni < 5; ni++) {
        int n = ns[ni];
        double d = 360.0 / n, teb = (0.5 * d) * CU_DEG;
        const cu_v3 eyes[] = {c, cu_v3_make(120, 1450, -60), cu_v3_make(0, 0, 0),
                              cu_v3_make(3000 * cos(teb), 0, 3000 * sin(teb)), cu_v3_make(1e7, 0, 0),
                              cu_v3_make(0, 5000, 0), cu_v3_make(NAN, 0, INFINITY)};
        const char *names[] = {"centre", "inside", "below", "teb", "1e7m", "above", "nan"};
        for (int ei = 0; ei < 7; ei++)
            for (int blend = 0; blend < 2; blend++)
                for (int under = 0; under < 2; under++) {
                    g_cases++;
                    cu_blend_input in = {.eye = eyes[ei], .view_dir = cu_v3_sub(c, eyes[ei]), .center = c, .radius = 400,
                                         .views = n, .blend = blend, .under = under, .view_distance = 3000};
                    cu_blend_result r;
                    cu_blend_compute(&in, &r);
                    double sum = r.under_weight;
                    bool ok = isfinite(r.phi) && isfinite(r.a) && isfinite(r.e) && isfinite(r.yaw) && isfinite(r.tilt) &&
                              r.under_weight >= 0 && r.under_weight <= 1;
                    for (int k = 0; k < 3; k++) {
                        ok &= isfinite(r.weight[k]) && r.weight[k] >= -1e-15 && r.weight[k] <= 1 + 1e-15 && r.view[k] >= 0 &&
                              r.view[k] < n;
                        sum += r.weight[k];
                    }
                    CHECK_MSG(ok, "n %d eye %s blend %d under %d: non-finite or out-of-range output", n, names[ei], blend, under);
                    CHECK_MSG(fabs(sum - 1) < 1e-12, "n %d eye %s: weights sum to %.17g", n, names[ei], sum);
                    if (ei == 3 && n >= 2 && under == 1) {
                        /* exactly on a TEB: front and near swap with weights 1/2, 1/2 (ring elevation: OB = 0) */
                        double w0 = view_weight(&r, 0), w1 = view_weight(&r, 1 % n);
                        if (blend == 0 && n >= 3) CHECK_MSG(fabs(w0 - 0.5) < 1e-6 && fabs(w1 - 0.5) < 1e-6, "n %d TEB: %g %g", n, w0, w1);
                    }
                }
    }
}

TEST(stability, blend_continuity) {
    /* docs/contract.md §5.2: continuous in φ (no popping, also at TEBs and the 0/360 wrap), and the under weight
     * continuous in elevation. Lipschitz bound: |dO_k/dφ| <= (1/2 + 2t)/d <= 1.5/d per view. */
    const int ns[] = {1, 2, 3, 32, 1024};
    const cu_v3 c = cu_v3_make(0, 1500, 0);
    for (int ni = 0; ni < 5; ni++)
        for (int blend = 0; blend < 2; blend++)
            for (int under = 0; under < 2; under++) {
                g_cases++;
                int n = ns[ni];
                double d = 360.0 / n, step = fmin(d / 50, 0.5), worst = 0, bound = 0;
                cu_blend_result prev = {0};
                int steps = (int)ceil(360.0 / step) + 1;
                if (steps > 4000) steps = 4000; /* n = 1024: a window of TEBs around 0 */
                double phi0 = steps == 4000 ? -step * 2000 : 0;
                for (int s = 0; s <= steps; s++) {
                    double phi = (phi0 + s * step) * CU_DEG;
                    cu_v3 e = cu_v3_make(3000 * cos(phi), 200, 3000 * sin(phi));
                    cu_blend_input in = {.eye = e, .view_dir = cu_v3_sub(c, e), .center = c, .radius = 400, .views = n,
                                         .blend = blend, .under = under, .view_distance = 3000};
                    cu_blend_result r;
                    cu_blend_compute(&in, &r);
                    if (s > 0) {
                        int idx[6] = {r.view[0], r.view[1], r.view[2], prev.view[0], prev.view[1], prev.view[2]};
                        for (int k = 0; k < 6; k++) worst = fmax(worst, fabs(view_weight(&r, idx[k]) - view_weight(&prev, idx[k])));
                    }
                    prev = r;
                }
                bound = 1.5 * step / d + 1e-9;
                CHECK_MSG(worst <= bound, "n %d blend %d under %d: weight jump %g over %g° (bound %g)", n, blend, under, worst, step, bound);
            }
    for (int under = 0; under < 2; under++) {
        g_cases++;
        double worst = 0, prev = -1;
        for (int s = 0; s <= 900; s++) {
            double e = s * 0.1 * CU_DEG;
            cu_v3 eye = cu_v3_make(3000 * cos(e), 1500 - 3000 * sin(e), 0);
            cu_blend_input in = {.eye = eye, .view_dir = cu_v3_sub(c, eye), .center = c, .radius = 400, .views = 32,
                                 .under = under, .view_distance = 3000};
            cu_blend_result r;
            cu_blend_compute(&in, &r);
            if (prev >= 0) worst = fmax(worst, fabs(r.under_weight - prev));
            prev = r.under_weight;
        }
        CHECK_MSG(worst < 0.01, "under %d: under weight jumps by %g over 0.1°", under, worst);
    }
}

/* ---- ray casting from extreme observers (centre, inside, below, TEB, 1e7 m) ----------------- */

TEST(stability, render_observers) {
    cu_cloud_desc c = sphere_cloud();
    const double taus[] = {1e-6, 1, 1e4};
    const cu_v3 eyes[] = {cu_v3_make(0, 0, 0), cu_v3_make(30, -20, 10), cu_v3_make(0, -1500, 0),
                          cu_v3_make(3000 * cos(5.625 * CU_DEG), -1500, 3000 * sin(5.625 * CU_DEG)), cu_v3_make(1e7, 0, 0)};
    for (int ti = 0; ti < 3; ti++) {
        lit l;
        if (!lit_make(&l, &c, 12, 0.85, taus[ti] / 150.0, 1, cu_v3_norm(cu_v3_make(0.4, 0.8, 0.2)), 3)) {
            CHECK(0);
            continue;
        }
        for (int ei = 0; ei < 5; ei++) {
            g_cases++;
            cu_image img = {0};
            CHECK(render_small(&l.vol, eyes[ei], 9, &img) == 0);
            size_t np = (size_t)img.width * (size_t)img.height;
            bool ok = img.rgba && all_finite(img.rgba, 4 * np);
            for (size_t p = 0; p < np && ok; p++) ok &= img.rgba[4 * p + 3] >= 0 && img.rgba[4 * p + 3] <= 1 && img.rgba[4 * p] >= 0;
            CHECK_MSG(ok, "tau %g eye %d: non-finite or alpha outside [0,1]", taus[ti], ei);
            cu_image_free(&img);
        }
        lit_free(&l);
    }
}

/* ---- time steps 0 and one hour through the ECS runtime --------------------------------------- */

TEST(stability, runtime_time_steps) {
    cu_scene s;
    cu_error err = {0};
    if (cu_scene_load_default(&s, &err)) {
        CHECK_MSG(0, "%s", err.msg);
        return;
    }
    const double dts[] = {0, 3600};
    const cu_v3 eyes[] = {cu_v3_make(-3000, 50, 0), cu_v3_from(s.clouds[0].position), cu_v3_make(1e7, 10, 1e7)};
    for (int di = 0; di < 2; di++)
        for (int ei = 0; ei < 3; ei++) {
            g_cases++;
            cu_world *w = cu_world_make(NULL);
            cu_clouds *m = w ? cu_clouds_import(w, &(cu_clouds_desc){.scene = &s, .no_bake = true}) : NULL;
            CHECK(m != NULL);
            if (!m) {
                if (w) cu_world_destroy(w);
                continue;
            }
            cu_entity e = cu_clouds_spawn_one(m, 0, s.clouds[0].position);
            cu_v3 look = cu_v3_add(cu_v3_from(s.clouds[0].position), cu_v3_make(1, 2, 3));
            cu_clouds_set_observer(m, eyes[ei], look);
            for (int k = 0; k < 3; k++) cu_world_progress(w, dts[di]);
            const cu_blend_c *b = cu_get(w, e, cu_clouds_query_components(m).blend);
            const cu_billboard_c *q = cu_get(w, e, cu_clouds_query_components(m).billboard);
            CHECK(b != NULL && q != NULL);
            if (b && q) {
                double sum = b->under_weight;
                bool ok = isfinite(b->under_weight) && isfinite(b->phi) && isfinite(q->yaw) && isfinite(q->tilt);
                for (int k = 0; k < 3; k++) {
                    ok &= isfinite(b->weight[k]);
                    sum += b->weight[k];
                }
                CHECK_MSG(ok && fabs(sum - 1) < 1e-9, "dt %g eye %d: blend state finite %d sum %.17g", dts[di], ei, ok, sum);
            }
            cu_clouds_destroy(m);
            cu_world_destroy(w);
        }
    cu_scene_free(&s);
}

/* ---- denormals: a τ = 1e4 bake must not be much slower than a τ = 10 one --------------------- */

static double bake_time(double tau) {
    cu_cloud_desc c = sphere_cloud();
    c.extinction = tau / 150.0;
    cu_bake_settings bs = {.views = 1, .resolution = 48, .voxels = 40, .orders = 3, .pattern_radius = 2,
                           .view_distance = 3000, .ray_step = 0.5, .phase = {.model = CU_PHASE_CORNETTE_SHANKS, .g = 0.85}};
    cu_sun sun = {.direction = {0.4364, 0.8729, 0.2182}, .irradiance = {1, 1, 1}};
    double best = INFINITY;
    for (int rep = 0; rep < 3; rep++) {
        cu_cloud_volume cv;
        cu_error err = {0};
        double t0 = cu_wall_seconds();
        if (cu_cloud_volume_load(&cv, &c, &bs, &sun, 1, false, NULL, &err)) return NAN;
        cu_bake_view v;
        cu_image img = {0};
        for (int i = 0; i < 4; i++) {
            cu_bake_ring_view(&c, cv.radius, &bs, i, &v, &err);
            cu_volume_render(&cv.volume, &v.camera, cv.irradiance, 1, &img, NULL, &err);
            cu_image_free(&img);
        }
        best = fmin(best, cu_wall_seconds() - t0);
        cu_cloud_volume_unload(&cv);
    }
    return best;
}

/* τ = 1e4 (exp(−τ) far below the smallest float in most voxels) against τ = 500, which the ray
 * caster marches the same way: β·ρ·h is above CU_VOLUME_THICK_TAU in both, so both take the skin
 * march of optically thick volumes (docs/light.md §10 "Optically thick clouds"), which costs more
 * per ray than the plain march of τ = 10 (printed, as τ = 1e6 is, not compared). */
TEST(stability, denormals_do_not_slow_the_bake) {
    g_cases++;
    double t10 = bake_time(10), t500 = bake_time(500), t1e4 = bake_time(1e4), t1e6 = bake_time(1e6);
    printf("stability: bake (40 voxels, 4 views 48², 1 thread, best of 3): tau 10 %.4f s, tau 500 %.4f s, tau 1e4 %.4f s "
           "(ratio %.2f), tau 1e6 %.4f s (ratio %.2f)\n", t10, t500, t1e4, t1e4 / t500, t1e6, t1e6 / t500);
    CHECK_MSG(t1e4 / t500 < 3.0, "tau 1e4 bake %.4f s vs tau 500 %.4f s: ratio %.2f >= 3", t1e4, t500, t1e4 / t500);
}

/* Runs last (suite/case names sort after the others? no: registration order) — so count here. */
TEST(stability, zz_case_count) {
    printf("stability: %d cases; tightest observed/bound: beam power %.3f, ms %.3f, pixel radiance %.3f\n", g_cases,
           g_beam_ratio, g_ms_ratio, g_pixel_ratio);
    CHECK_MSG(g_cases >= 200, "only %d cases", g_cases);
}
