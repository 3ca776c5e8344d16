/* test_reference.c — the reference path tracer against published values, quadratures and
 * conservation laws (docs/reference.md). Every comparison allows 3 standard errors of the Monte Carlo value
 * (plus a stated absolute floor for the quadrature's own error), never a hard-coded result.
 *   slab_*      van de Hulst's tables (normal incidence, index-matched), energy balance, threads
 *   grid_*      the trilinear density equals cu_grid_sample; yaw and position put the grid right
 *   transmit_*  ratio tracking against a quadrature of the same density
 *   single_*    single scattering (max_order 1) against a quadrature of the same integral
 *   energy_*    ω = 1: the scattered power seen by the backward estimator over every direction
 *               equals the power removed from the sun's beam
 *   render_*    1 vs 2 threads byte-identical, progressive passes equal one pass, sun below the
 *               horizon gives zero radiance and a finite alpha
 */
#include "reference/reference.h" /* first: the public header stands alone */

#include <stdlib.h>
#include <string.h>

#include "cloud_light/phase.h"
#include "cloud_model/cloud_model.h"
#include "tests/test.h"

/* ---------------------------------------------------------------- slab */

static cu_slab_result slab(double tau, double albedo, int model, double g, long long n, int threads) {
    cu_slab_desc d = {.tau = tau, .albedo = albedo, .phase = {model, g, 0}, .samples = n, .seed = 7, .threads = threads};
    cu_slab_result r;
    cu_error err = {0};
    cu_status st = cu_slab_run(&d, &r, &err);
    CHECK_MSG(st == 0, "slab failed: %s", err.msg);
    return r;
}

static void check_table(const char *what, double v, double se, double table) {
    double dev = fabs(v - table);
    CHECK_MSG(dev <= 3 * se && dev <= 0.005, "%s: %.5f ± %.5f vs van de Hulst %.5f (%.1f se)", what, v, se, table,
              se > 0 ? dev / se : 0.0);
    CHECK_MSG(se > 0 && se < 0.0015, "%s: standard error %.5f is not small enough to test", what, se);
}

TEST(reference, slab_isotropic_conservative) {
    cu_slab_result r = slab(1.0, 1.0, CU_PHASE_ISOTROPIC, 0.0, 400000, 0);
    check_table("isotropic ω=1 τ=1 R", r.R, r.R_se, 0.34133);
    check_table("isotropic ω=1 τ=1 T", r.T, r.T_se, 0.65867);
    CHECK_NEAR(r.R + r.T, 1.0, 1e-12); /* ω = 1: every photon leaves */
    CHECK_NEAR(r.T_direct, exp(-1.0), 1e-15);
}

TEST(reference, slab_hg_conservative) {
    cu_slab_result r = slab(1.0, 1.0, CU_PHASE_HENYEY_GREENSTEIN, 0.5, 400000, 0);
    check_table("HG g=0.5 ω=1 τ=1 T", r.T, r.T_se, 0.82389);
    CHECK_NEAR(r.R + r.T, 1.0, 1e-12);
}

TEST(reference, slab_hg_absorbing_and_energy) {
    cu_slab_result r = slab(1.0, 0.9, CU_PHASE_HENYEY_GREENSTEIN, 0.5, 400000, 0);
    check_table("HG g=0.5 ω=0.9 τ=1 T", r.T, r.T_se, 0.73909);
    /* R + T + A = 1 in expectation; the three are correlated, so bound by the sum of their errors. */
    double sum = r.R + r.T + r.A, tol = 3 * (r.R_se + r.T_se + r.A_se);
    CHECK_MSG(fabs(sum - 1.0) <= tol, "R+T+A = %.5f (tol %.5f)", sum, tol);
    CHECK(r.A > 0.05 && r.A < 0.2);
}

TEST(reference, slab_thin_limit_is_single_scattering) {
    /* τ = 0.01: R is almost all single scattering, R1 = ω∫0^τ e^{−z} ∫0^1 ½ e^{−z/μ} dμ dz for
     * isotropic scattering (by quadrature here); higher orders add O(τ² ln τ) ≈ 3e-4 at most. */
    double tau = 0.01, R1 = 0;
    int nz = 400, nm = 4000;
    for (int i = 0; i < nz; i++) {
        double z = (i + 0.5) * tau / nz, inner = 0;
        for (int j = 0; j < nm; j++) inner += 0.5 * exp(-z / ((j + 0.5) / nm)) / nm;
        R1 += exp(-z) * inner * tau / nz;
    }
    cu_slab_result r = slab(tau, 1.0, CU_PHASE_ISOTROPIC, 0.0, 400000, 0);
    CHECK_MSG(r.R >= R1 - 3 * r.R_se && r.R <= R1 + 3 * r.R_se + 3e-4, "thin slab R %.6f ± %.6f vs R1 %.6f", r.R,
              r.R_se, R1);
}

TEST(reference, slab_threads_identical) {
    cu_slab_result a = slab(2.0, 0.95, CU_PHASE_CORNETTE_SHANKS, 0.85, 50000, 1);
    cu_slab_result b = slab(2.0, 0.95, CU_PHASE_CORNETTE_SHANKS, 0.85, 50000, 2);
    CHECK(memcmp(&a.R, &b.R, sizeof(double)) == 0);
    CHECK(memcmp(&a.T, &b.T, sizeof(double)) == 0);
    CHECK(memcmp(&a.A, &b.A, sizeof(double)) == 0);
    CHECK(memcmp(&a.T_se, &b.T_se, sizeof(double)) == 0);
}

TEST(reference, slab_rejects_bad_input) {
    cu_slab_result r;
    cu_error err = {0};
    CHECK_EQ_INT(cu_slab_run(&(cu_slab_desc){.tau = -1, .albedo = 1}, &r, &err), CU_EXIT_INPUT);
    CHECK(strstr(err.msg, "--tau") != NULL);
    CHECK_EQ_INT(cu_slab_run(&(cu_slab_desc){.tau = 1, .albedo = 1.5}, &r, &err), CU_EXIT_INPUT);
    CHECK(strstr(err.msg, "--albedo") != NULL);
    CHECK_EQ_INT(cu_slab_run(&(cu_slab_desc){.tau = 1, .albedo = 1, .phase = {CU_PHASE_HENYEY_GREENSTEIN, 1.5, 0}}, &r, &err),
                 CU_EXIT_INPUT);
}

/* ---------------------------------------------------------------- grids */

/* A grid filled by fn(x, y, z) in voxel indices. */
static cu_grid make_grid(int nx, int ny, int nz, double voxel, float (*fn)(int, int, int, int, int, int)) {
    cu_grid g;
    double origin[3] = {-0.5 * nx * voxel, -0.5 * ny * voxel, -0.5 * nz * voxel};
    cu_status st = cu_grid_alloc(&g, nx, ny, nz, voxel, origin);
    CHECK(st == 0);
    for (int z = 0; z < nz; z++)
        for (int y = 0; y < ny; y++)
            for (int x = 0; x < nx; x++) g.density[cu_grid_index(&g, x, y, z)] = fn(x, y, z, nx, ny, nz);
    return g;
}

static float fill_ones(int x, int y, int z, int nx, int ny, int nz) {
    (void)x, (void)y, (void)z, (void)nx, (void)ny, (void)nz;
    return 1.0f;
}

/* Density 1 inside a sphere of radius (n/2 − 1) voxels about the grid centre, smooth-ish rim. */
static float fill_sphere(int x, int y, int z, int nx, int ny, int nz) {
    double cx = x + 0.5 - 0.5 * nx, cy = y + 0.5 - 0.5 * ny, cz = z + 0.5 - 0.5 * nz;
    double r = sqrt(cx * cx + cy * cy + cz * cz), R = 0.5 * nx - 1;
    return r <= R ? (float)(1.0 - 0.5 * r / R) : 0.0f;
}

/* Something lumpy and asymmetric with empty blocks (exercises the majorant DDA). */
static float fill_lumpy(int x, int y, int z, int nx, int ny, int nz) {
    (void)nx, (void)ny, (void)nz;
    uint64_t h = cu_hash3((uint64_t)x, (uint64_t)y, (uint64_t)z);
    if (x < 3 || y < 2 || z < 2 || x >= nx - 2 || y >= ny - 2 || z >= nz - 2) return 0.0f;
    if (((x / 4) + (y / 4) + (z / 4)) % 3 == 0) return 0.0f; /* empty blocks */
    return (float)(h % 1000) / 1000.0f;
}

static cu_ref_scene *make_scene(const cu_grid *g, double beta, double albedo, int model, double gg, const double pos[3],
                                double yaw, const double sun[3], int max_order) {
    cu_ref_cloud_desc c = {.grid = g, .yaw = yaw, .extinction = beta, .albedo = albedo, .phase = {model, gg, 0}};
    memcpy(c.position, pos, sizeof c.position);
    cu_ref_desc d = {.clouds = &c, .cloud_count = 1, .irradiance = {1, 1, 1}, .max_order = max_order};
    memcpy(d.sun_dir, sun, sizeof d.sun_dir);
    cu_ref_scene *s = NULL;
    cu_error err = {0};
    cu_status st = cu_ref_scene_make(&s, &d, &err);
    CHECK_MSG(st == 0, "scene: %s", err.msg);
    return s;
}

TEST(reference, grid_density_matches_cu_grid_sample) {
    cu_grid g = make_grid(13, 9, 11, 7.0, fill_lumpy);
    double pos[3] = {0, 0, 0}, sun[3] = {0, 1, 0};
    cu_ref_scene *s = make_scene(&g, 0.02, 1, CU_PHASE_ISOTROPIC, 0, pos, 0, sun, 0);
    cu_rng r = cu_rng_seed(3, 4);
    double worst = 0;
    for (int i = 0; i < 20000; i++) {
        cu_v3 p = cu_v3_make((cu_rng_f64(&r) * 1.2 - 0.6) * 13 * 7, (cu_rng_f64(&r) * 1.2 - 0.6) * 9 * 7,
                             (cu_rng_f64(&r) * 1.2 - 0.6) * 11 * 7);
        double a = cu_ref_extinction(s, p), b = 0.02 * cu_grid_sample(&g, p.x, p.y, p.z);
        if (fabs(a - b) > worst) worst = fabs(a - b);
    }
    CHECK_MSG(worst < 1e-7, "reference density differs from cu_grid_sample by %g", worst);
    cu_ref_scene_destroy(s);
    cu_grid_free(&g);
}

/* exp(−∫σt) from o along d, by the midpoint rule on `steps` over [0, len]. */
static double quad_transmittance(const cu_ref_scene *s, cu_v3 o, cu_v3 d, double len, int steps) {
    double h = len / steps, tau = 0;
    for (int i = 0; i < steps; i++) tau += cu_ref_extinction(s, cu_v3_add(o, cu_v3_scale(d, (i + 0.5) * h))) * h;
    return exp(-tau);
}

TEST(reference, grid_yaw_and_position) {
    /* A 20×4×4 bar of density 1, voxel 10 m: along object x the trilinear chord is 20 voxels
     * (19 full plus two half-voxel ramps of mean 1/2), across it 4. With yaw 90° object +x is
     * world +z (yaw turns toward increasing φ = atan2(z, x)), so a world ray along z sees τ = β·200 m and one along x sees β·40 m. */
    cu_grid g = make_grid(20, 4, 4, 10.0, fill_ones);
    double pos[3] = {500, 1500, -300}, sun[3] = {0, 1, 0};
    cu_ref_scene *s = make_scene(&g, 0.01, 1, CU_PHASE_ISOTROPIC, 0, pos, 90.0, sun, 0);
    cu_v3 c = cu_v3_from(pos);
    double Tz = quad_transmittance(s, cu_v3_add(c, cu_v3_make(0, 0, -500)), cu_v3_make(0, 0, 1), 1000, 200000);
    double Tx = quad_transmittance(s, cu_v3_add(c, cu_v3_make(-500, 0, 0)), cu_v3_make(1, 0, 0), 1000, 200000);
    CHECK_NEAR(Tz, exp(-2.0), 1e-5);
    CHECK_NEAR(Tx, exp(-0.4), 1e-5);
    /* The object-space bar end at +x sits at world z = +100 (yaw maps +x to +z). */
    CHECK(cu_ref_extinction(s, cu_v3_add(c, cu_v3_make(0, 0, 95))) > 0.004);
    CHECK(cu_ref_extinction(s, cu_v3_add(c, cu_v3_make(-95, 0, 0))) == 0.0);
    cu_ref_scene_destroy(s);
    cu_grid_free(&g);
}

/* Ratio tracking along three rays against the midpoint quadrature; `full` fills the grid up to its
 * faces so the half-voxel rim of the trilinear support (outside the last block face) is crossed. */
static void transmit_case(int full) {
    cu_grid g = full ? make_grid(5, 7, 6, 8.0, fill_ones) : make_grid(16, 12, 14, 8.0, fill_lumpy);
    double pos[3] = {10, 20, 30}, sun[3] = {0.3, 0.9, 0.1};
    cu_ref_scene *s = make_scene(&g, 0.03, 1, CU_PHASE_ISOTROPIC, 0, pos, 33.0, sun, 0);
    cu_v3 dirs[3] = {cu_v3_norm(cu_v3_make(1, 0.1, 0.05)), cu_v3_norm(cu_v3_make(-0.3, 0.2, 1)),
                     cu_v3_norm(cu_v3_make(0.2, -1, 0.3))};
    for (int k = 0; k < 3; k++) {
        cu_v3 o = cu_v3_sub(cu_v3_from(pos), cu_v3_scale(dirs[k], 200));
        double q = quad_transmittance(s, o, dirs[k], 400, 100000);
        cu_rng r = cu_rng_seed(11, (uint64_t)k);
        int n = 100000;
        double sum = 0, sum2 = 0;
        for (int i = 0; i < n; i++) {
            double t = cu_ref_transmittance(s, o, dirs[k], &r);
            sum += t;
            sum2 += t * t;
        }
        double m = sum / n, se = sqrt((sum2 / n - m * m) / n);
        CHECK_MSG(fabs(m - q) <= 3 * se + 1e-5, "ray %d: ratio tracking %.5f ± %.5f vs quadrature %.5f", k, m, se, q);
        CHECK(q > 0.02 && q < 0.98); /* the ray does cross the cloud */
    }
    cu_ref_scene_destroy(s);
    cu_grid_free(&g);
}

TEST(reference, transmit_ratio_tracking_matches_quadrature) {
    transmit_case(0);
    transmit_case(1);
}

/* Single-scattered radiance per unit I0 along a camera ray, by nested midpoint quadrature. */
static double quad_single(const cu_ref_scene *s, cu_v3 o, cu_v3 d, double len, int steps, double albedo, int model,
                          double gg) {
    bool vis;
    cu_v3 sun = cu_ref_sun(s, &vis);
    double h = len / steps, tau = 0, L = 0;
    double p = cu_phase_eval_exact(model, gg, cu_v3_dot(sun, d)) / (4 * CU_PI);
    for (int i = 0; i < steps; i++) {
        cu_v3 x = cu_v3_add(o, cu_v3_scale(d, (i + 0.5) * h));
        double st = cu_ref_extinction(s, x);
        if (st > 0) {
            double Tc = exp(-(tau + 0.5 * st * h));
            double Ts = quad_transmittance(s, x, sun, 300, 1500);
            L += Tc * albedo * st * Ts * p * h;
        }
        tau += st * h;
    }
    return L;
}

TEST(reference, single_scattering_matches_quadrature) {
    /* A homogeneous 8³ box (voxel 10 m, β = 0.012: τ ≈ 1 across), CS g = 0.85, ω = 0.8, yawed and
     * moved; two camera rays, one looking almost into the sun (strong forward peak), one sideways. */
    cu_grid g = make_grid(8, 8, 8, 10.0, fill_ones);
    double pos[3] = {-40, 900, 70}, sun[3] = {0.5, 0.7, -0.2};
    cu_ref_scene *s = make_scene(&g, 0.012, 0.8, CU_PHASE_CORNETTE_SHANKS, 0.85, pos, 25.0, sun, 1);
    bool vis;
    cu_v3 L = cu_ref_sun(s, &vis);
    CHECK(vis);
    cu_v3 dirs[2] = {cu_v3_norm(cu_v3_add(L, cu_v3_make(0.1, -0.05, 0.12))), cu_v3_norm(cu_v3_make(0.2, -0.1, 1))};
    for (int k = 0; k < 2; k++) {
        cu_v3 o = cu_v3_sub(cu_v3_add(cu_v3_from(pos), cu_v3_make(3, -2, 4)), cu_v3_scale(dirs[k], 150));
        double q = quad_single(s, o, dirs[k], 300, 3000, 0.8, CU_PHASE_CORNETTE_SHANKS, 0.85);
        cu_rng r = cu_rng_seed(5, (uint64_t)k);
        int n = 100000;
        double sum = 0, sum2 = 0;
        for (int i = 0; i < n; i++) {
            double v;
            cu_ref_trace(s, o, dirs[k], &r, &v, NULL);
            sum += v;
            sum2 += v * v;
        }
        double m = sum / n, se = sqrt((sum2 / n - m * m) / n);
        CHECK_MSG(fabs(m - q) <= 3 * se + 1e-4 * q, "ray %d: single scattering %.6f ± %.6f vs quadrature %.6f", k, m,
                  se, q);
        CHECK_MSG(se < 0.02 * q, "ray %d: se %.6f too large to test (q %.6f)", k, se, q);
    }
    cu_ref_scene_destroy(s);
    cu_grid_free(&g);
}

TEST(reference, orders_add_up) {
    /* More orders can only add light; order 1 alone is strictly less than all orders in a τ ≈ 3 sphere. */
    cu_grid g = make_grid(16, 16, 16, 10.0, fill_sphere);
    double pos[3] = {0, 0, 0}, sun[3] = {0, 1, 0};
    double m[2];
    for (int k = 0; k < 2; k++) {
        cu_ref_scene *s = make_scene(&g, 0.03, 1, CU_PHASE_HENYEY_GREENSTEIN, 0.5, pos, 0, sun, k == 0 ? 1 : 0);
        cu_rng r = cu_rng_seed(9, 1);
        double sum = 0;
        for (int i = 0; i < 20000; i++) {
            double v;
            cu_ref_trace(s, cu_v3_make(-300, -20, 5), cu_v3_make(1, 0, 0), &r, &v, NULL);
            sum += v;
        }
        m[k] = sum / 20000;
        cu_ref_scene_destroy(s);
    }
    CHECK_MSG(m[1] > 1.3 * m[0], "all orders %.5f vs single %.5f", m[1], m[0]);
    cu_grid_free(&g);
}

/* Mean and standard error of n path samples along one ray. */
static void ray_stats(const cu_ref_scene *s, cu_v3 o, cu_v3 d, int n, uint64_t seed, double *m, double *se) {
    cu_rng r = cu_rng_seed(seed, 77);
    double sum = 0, sum2 = 0;
    for (int i = 0; i < n; i++) {
        double v;
        cu_ref_trace(s, o, d, &r, &v, NULL);
        sum += v;
        sum2 += v * v;
    }
    *m = sum / n;
    *se = sqrt(fmax(0, sum2 / n - *m * *m) / n);
}

TEST(reference, two_clouds_are_one_medium) {
    /* Two overlapping clouds (same frame, densities a and b) must light exactly like one cloud of
     * density a + b: checks the superposition of tentative-collision streams and the product of
     * transmittances. */
    cu_grid ga = make_grid(12, 12, 12, 10.0, fill_lumpy), gb = make_grid(12, 12, 12, 10.0, fill_sphere);
    cu_grid gs = make_grid(12, 12, 12, 10.0, fill_ones);
    for (size_t i = 0; i < 12 * 12 * 12; i++) gs.density[i] = ga.density[i] + gb.density[i];
    cu_ref_cloud_desc c2[2] = {
        {.grid = &ga, .position = {5, 7, -3}, .yaw = 20, .extinction = 0.02, .albedo = 0.9, .phase = {CU_PHASE_HENYEY_GREENSTEIN, 0.5, 0}},
        {.grid = &gb, .position = {5, 7, -3}, .yaw = 20, .extinction = 0.02, .albedo = 0.9, .phase = {CU_PHASE_HENYEY_GREENSTEIN, 0.5, 0}}};
    cu_ref_cloud_desc c1 = c2[0];
    c1.grid = &gs;
    cu_ref_desc d2 = {.clouds = c2, .cloud_count = 2, .sun_dir = {0.3, 0.8, -0.4}, .irradiance = {1, 1, 1}};
    cu_ref_desc d1 = d2;
    d1.clouds = &c1;
    d1.cloud_count = 1;
    cu_ref_scene *s1 = NULL, *s2 = NULL;
    cu_error err = {0};
    CHECK(cu_ref_scene_make(&s1, &d1, &err) == 0 && cu_ref_scene_make(&s2, &d2, &err) == 0);
    cu_v3 dir = cu_v3_norm(cu_v3_make(1, 0.2, 0.1)), o = cu_v3_sub(cu_v3_make(5, 7, -3), cu_v3_scale(dir, 150));
    double m1, se1, m2, se2;
    ray_stats(s1, o, dir, 60000, 8, &m1, &se1);
    ray_stats(s2, o, dir, 60000, 9, &m2, &se2);
    CHECK_MSG(fabs(m1 - m2) <= 3.5 * sqrt(se1 * se1 + se2 * se2) && se1 < 0.03 * m1, "one cloud %.5f ± %.5f, two %.5f ± %.5f",
              m1, se1, m2, se2);
    double q1 = quad_transmittance(s1, o, dir, 300, 30000), q2 = quad_transmittance(s2, o, dir, 300, 30000);
    CHECK_NEAR(q1, q2, 1e-7); /* float sum of the two grids vs the double sum */
    cu_rng r = cu_rng_seed(4, 4);
    double sum = 0, sum2 = 0;
    for (int i = 0; i < 40000; i++) {
        double t = cu_ref_transmittance(s2, o, dir, &r);
        sum += t;
        sum2 += t * t;
    }
    double m = sum / 40000, se = sqrt((sum2 / 40000 - m * m) / 40000);
    CHECK_MSG(fabs(m - q1) <= 3 * se + 1e-5 && q1 < 0.9, "two-cloud ratio tracking %.5f ± %.5f vs %.5f", m, se, q1);
    cu_ref_scene_destroy(s1);
    cu_ref_scene_destroy(s2);
    cu_grid_free(&ga);
    cu_grid_free(&gb);
    cu_grid_free(&gs);
}

/* ---------------------------------------------------------------- energy */

TEST(reference, estimators_agree) {
    /* Plain NEE, two-sample MIS, guided and guided+MIS estimate the same radiance (CS g = 0.85,
     * ω = 0.95, a τ ≈ 3 sphere, side and near-forward views). */
    cu_grid g = make_grid(16, 16, 16, 10.0, fill_sphere);
    cu_ref_cloud_desc c = {.grid = &g, .extinction = 0.03, .albedo = 0.95, .phase = {CU_PHASE_CORNETTE_SHANKS, 0.85, 0}};
    cu_v3 sun = cu_v3_norm(cu_v3_make(0.2, 0.9, 0.3));
    cu_v3 rays[2] = {cu_v3_make(1, 0, 0), cu_v3_norm(cu_v3_add(sun, cu_v3_make(0.3, 0, 0)))};
    for (int k = 0; k < 2; k++) {
        double m[5], se[5];
        for (int e = CU_REF_ESTIMATOR_NEE; e <= CU_REF_ESTIMATOR_GUIDED_MIS; e++) {
            cu_ref_desc d = {.clouds = &c, .cloud_count = 1, .sun_dir = {sun.x, sun.y, sun.z}, .irradiance = {1, 1, 1},
                             .estimator = e};
            cu_ref_scene *s = NULL;
            cu_error err = {0};
            CHECK(cu_ref_scene_make(&s, &d, &err) == 0);
            cu_v3 o = cu_v3_sub(cu_v3_make(5, -10, 3), cu_v3_scale(rays[k], 200));
            ray_stats(s, o, rays[k], 40000, 3, &m[e], &se[e]);
            cu_ref_scene_destroy(s);
        }
        for (int e = CU_REF_ESTIMATOR_MIS; e <= CU_REF_ESTIMATOR_GUIDED_MIS; e++) {
            double tol = 3.5 * sqrt(se[e] * se[e] + se[1] * se[1]);
            CHECK_MSG(fabs(m[e] - m[1]) <= tol, "ray %d estimator %d: %.5f ± %.5f vs NEE %.5f ± %.5f", k, e, m[e], se[e],
                      m[1], se[1]);
            CHECK_MSG(se[e] < 0.05 * m[e], "ray %d estimator %d: se %.5f too large (mean %.5f)", k, e, se[e], m[e]);
        }
    }
    cu_grid_free(&g);
}

TEST(reference, energy_conservative_cloud) {
    /* ω = 1, no ground. Power removed from a sun beam of unit irradiance through a disk of radius Rb
     * (covering the cloud) = ∫disk (1 − T) dA. All of it must leave the cloud as scattered light,
     * whose power is ∫S² dω ∫disk⊥ L_s dA: estimated with the path tracer's backward estimator from
     * uniformly random directions and disk points (estimator L·4π·πRb²). */
    cu_grid g = make_grid(16, 16, 16, 10.0, fill_sphere);
    double pos[3] = {0, 0, 0}, sun[3] = {0.3, 0.8, 0.5};
    cu_ref_scene *s = make_scene(&g, 0.03, 1.0, CU_PHASE_HENYEY_GREENSTEIN, 0.5, pos, 0, sun, 0);
    bool vis;
    cu_v3 L = cu_ref_sun(s, &vis);
    double Rb = 90.0; /* density vanishes beyond 7 + √3 voxels from the centre */
    cu_v3 t, b;
    cu_frame(L, &t, &b);
    int nq = 120;
    double removed = 0, cell = 2 * Rb / nq;
    for (int i = 0; i < nq; i++)
        for (int j = 0; j < nq; j++) {
            double u = -Rb + (i + 0.5) * cell, v = -Rb + (j + 0.5) * cell;
            if (u * u + v * v > Rb * Rb) continue;
            cu_v3 o = cu_v3_add(cu_v3_add(cu_v3_scale(L, 200), cu_v3_scale(t, u)), cu_v3_scale(b, v));
            removed += (1 - quad_transmittance(s, o, cu_v3_scale(L, -1), 400, 800)) * cell * cell;
        }
    cu_rng r = cu_rng_seed(21, 0);
    int n = 120000;
    double sum = 0, sum2 = 0, area = CU_PI * Rb * Rb;
    for (int i = 0; i < n; i++) {
        double z = 1 - 2 * cu_rng_f64(&r), ph = 2 * CU_PI * cu_rng_f64(&r), sz = sqrt(fmax(0, 1 - z * z));
        cu_v3 w = cu_v3_make(sz * cos(ph), sz * sin(ph), z); /* direction the light leaves in */
        double rad = Rb * sqrt(cu_rng_f64(&r)), ang = 2 * CU_PI * cu_rng_f64(&r);
        cu_v3 e1, e2;
        cu_frame(w, &e1, &e2);
        cu_v3 o = cu_v3_add(cu_v3_scale(w, 200),
                            cu_v3_add(cu_v3_scale(e1, rad * cos(ang)), cu_v3_scale(e2, rad * sin(ang))));
        double Ls;
        cu_ref_trace(s, o, cu_v3_scale(w, -1), &r, &Ls, NULL);
        double est = Ls * 4 * CU_PI * area;
        sum += est;
        sum2 += est * est;
    }
    double m = sum / n, se = sqrt((sum2 / n - m * m) / n);
    CHECK_MSG(fabs(m - removed) <= 3 * se + 0.002 * removed, "scattered power %.2f ± %.2f m² vs removed %.2f m²", m, se,
              removed);
    CHECK_MSG(se < 0.02 * removed, "se %.2f too large (removed %.2f)", se, removed);
    CHECK(removed > 0.3 * area); /* a real test: much of the beam interacts */
    cu_ref_scene_destroy(s);
    cu_grid_free(&g);
}

/* The backward path tracer on a voxel slab against van de Hulst's tables. A 1-voxel-thick grid
 * (trilinear: a triangle profile in y) of 200×200 voxels is a plane-parallel medium of optical
 * thickness β·voxel = 1; R and T of a plane-parallel medium depend on its optical thickness only,
 * not on the profile. Seen from below (above) with cosine-weighted directions, π·L estimates the
 * diffuse transmittance (reflectance) per unit normal irradiance. The slab is 200 thicknesses
 * wide, so its edges are met only within 0.6° of grazing (cosine-weighted measure ~1e-4). */
static void grid_slab(int model, double gg, double albedo, int above, int n, double *mean, double *se) {
    cu_grid g = make_grid(200, 1, 200, 10.0, fill_ones);
    double pos[3] = {0, 0, 0}, sun[3] = {0, 1, 0};
    cu_ref_scene *s = make_scene(&g, 0.1, albedo, model, gg, pos, 0, sun, 0);
    cu_rng r = cu_rng_seed(31, (uint64_t)(model * 2 + above));
    double sum = 0, sum2 = 0;
    for (int i = 0; i < n; i++) {
        double u1 = cu_rng_f64(&r), u2 = cu_rng_f64(&r), sr = sqrt(u1);
        double cy = sqrt(fmax(0, 1 - u1));
        /* Looking down from above (reflected light travels up) or up from below. */
        cu_v3 d = cu_v3_make(sr * cos(2 * CU_PI * u2), above ? -cy : cy, sr * sin(2 * CU_PI * u2));
        cu_v3 o = cu_v3_make(40 * (cu_rng_f64(&r) - 0.5), above ? 20 : -20, 40 * (cu_rng_f64(&r) - 0.5));
        double L;
        cu_ref_trace(s, o, d, &r, &L, NULL);
        sum += CU_PI * L;
        sum2 += CU_PI * CU_PI * L * L;
    }
    *mean = sum / n;
    *se = sqrt((sum2 / n - *mean * *mean) / n);
    cu_ref_scene_destroy(s);
    cu_grid_free(&g);
}

TEST(reference, grid_slab_matches_van_de_hulst) {
    double m, se;
    grid_slab(CU_PHASE_ISOTROPIC, 0, 1.0, 1, 200000, &m, &se);
    check_table("grid slab isotropic ω=1 τ=1 R", m, se, 0.34133);
    grid_slab(CU_PHASE_ISOTROPIC, 0, 1.0, 0, 200000, &m, &se);
    check_table("grid slab isotropic ω=1 τ=1 T", m + exp(-1.0), se, 0.65867);
    grid_slab(CU_PHASE_HENYEY_GREENSTEIN, 0.5, 0.9, 0, 200000, &m, &se);
    check_table("grid slab HG g=0.5 ω=0.9 τ=1 T", m + exp(-1.0), se, 0.73909);
}

/* ---------------------------------------------------------------- images */

static cu_ref_image render_metric(const cu_ref_scene *s, int spp, double target, int metric, int threads) {
    cu_ref_render_desc d = {.eye = {-400, -60, 30}, .look = {0, 0, 0}, .fov = 30, .width = 24, .height = 20,
                            .spp = spp, .target_error = target, .target_metric = metric, .seed = 17,
                            .threads = threads, .quiet = true};
    cu_ref_image img;
    cu_error err = {0};
    cu_status st = cu_ref_render(s, &d, &img, &err);
    CHECK_MSG(st == 0, "render: %s", err.msg);
    return img;
}

static cu_ref_image render_small(const cu_ref_scene *s, int spp, double target, int threads) {
    return render_metric(s, spp, target, CU_REF_TARGET_MEAN, threads);
}

static bool same_image(const cu_ref_image *a, const cu_ref_image *b) {
    size_t n = (size_t)a->width * (size_t)a->height;
    return a->width == b->width && a->height == b->height && !memcmp(a->radiance, b->radiance, n * 3 * sizeof(float)) &&
           !memcmp(a->alpha, b->alpha, n * sizeof(float)) && !memcmp(a->stderr_rgb, b->stderr_rgb, n * 3 * sizeof(float)) &&
           !memcmp(a->alpha_stderr, b->alpha_stderr, n * sizeof(float));
}

TEST(reference, render_threads_identical_and_passes) {
    cu_grid g = make_grid(16, 16, 16, 10.0, fill_sphere);
    double pos[3] = {0, 0, 0}, sun[3] = {0.4, 0.8, 0.2};
    cu_ref_scene *s = make_scene(&g, 0.03, 1.0, CU_PHASE_CORNETTE_SHANKS, 0.85, pos, 10, sun, 0);
    cu_ref_image a = render_small(s, 8, 0, 1), b = render_small(s, 8, 0, 2);
    CHECK(same_image(&a, &b));
    CHECK(a.cloud_pixels > 20 && a.mean_radiance > 0);
    /* Progressive: 16 + 16 spp (target unreachable) equals one pass of 32. */
    cu_ref_image c = render_small(s, 32, 1e-9, 2), e = render_small(s, 32, 0, 1);
    CHECK_EQ_INT(c.passes, 2);
    CHECK_EQ_INT(c.spp, 32);
    CHECK(same_image(&c, &e));
    CHECK(c.rel_rms < a.rel_rms); /* more samples, less noise */
    /* A reachable target stops early, for either metric, and the metrics mean what they say. */
    cu_ref_image f = render_metric(s, 4096, 0.2, CU_REF_TARGET_RMS, 0);
    CHECK(f.rel_rms <= 0.2 && f.spp < 4096 && f.spp >= 16);
    cu_ref_image h = render_metric(s, 4096, 0.01, CU_REF_TARGET_MEAN, 0);
    CHECK(h.rel_mean <= 0.01 && h.spp < 4096);
    CHECK(h.rel_mean < h.rel_rms && h.rel_median > 0);
    cu_ref_image_free(&h);
    cu_ref_image_free(&a);
    cu_ref_image_free(&b);
    cu_ref_image_free(&c);
    cu_ref_image_free(&e);
    cu_ref_image_free(&f);
    cu_ref_scene_destroy(s);
    cu_grid_free(&g);
}

TEST(reference, render_sun_below_horizon) {
    cu_grid g = make_grid(16, 16, 16, 10.0, fill_sphere);
    double pos[3] = {0, 0, 0}, sun[3] = {0.4, -0.3, 0.2};
    cu_ref_scene *s = make_scene(&g, 0.03, 1.0, CU_PHASE_CORNETTE_SHANKS, 0.85, pos, 0, sun, 0);
    cu_ref_image a = render_small(s, 4, 0, 0);
    size_t n = (size_t)a.width * (size_t)a.height;
    int zero = 0, opaque = 0, finite = 0;
    for (size_t p = 0; p < n; p++) {
        zero += a.radiance[3 * p] == 0 && a.radiance[3 * p + 1] == 0 && a.radiance[3 * p + 2] == 0;
        finite += isfinite(a.alpha[p]) && a.alpha[p] >= -1e-6 && a.alpha[p] <= 1 + 1e-6;
        opaque += a.alpha[p] > 0.5;
    }
    CHECK_EQ_INT(zero, (long long)n);
    CHECK_EQ_INT(finite, (long long)n);
    CHECK(opaque > 10);
    cu_ref_image_free(&a);
    cu_ref_scene_destroy(s);
    cu_grid_free(&g);
}

TEST(reference, scene_rejects_bad_input) {
    cu_grid g = make_grid(4, 4, 4, 10.0, fill_ones);
    cu_ref_cloud_desc c = {.grid = &g, .extinction = -1, .albedo = 1};
    cu_ref_desc d = {.clouds = &c, .cloud_count = 1, .sun_dir = {0, 1, 0}};
    cu_ref_scene *s = NULL;
    cu_error err = {0};
    CHECK_EQ_INT(cu_ref_scene_make(&s, &d, &err), CU_EXIT_INPUT);
    CHECK(strstr(err.msg, "extinction") != NULL && s == NULL);
    c.extinction = 0.01;
    c.albedo = 2;
    CHECK_EQ_INT(cu_ref_scene_make(&s, &d, &err), CU_EXIT_INPUT);
    CHECK(strstr(err.msg, "albedo") != NULL);
    c.albedo = 1;
    g.density[5] = -1.0f;
    CHECK_EQ_INT(cu_ref_scene_make(&s, &d, &err), CU_EXIT_INPUT);
    CHECK(strstr(err.msg, "density") != NULL);
    g.density[5] = 1.0f;
    d.sun_dir[1] = 0;
    CHECK_EQ_INT(cu_ref_scene_make(&s, &d, &err), CU_EXIT_INPUT);
    CHECK(strstr(err.msg, "sun") != NULL);
    cu_grid_free(&g);
}
