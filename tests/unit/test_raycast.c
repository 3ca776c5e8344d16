/* test_raycast.c — the ray caster of paper §5.3 (docs/contract.md §3.6) against analytic values:
 * alpha through an ellipsoid's centre, the lit integral of a uniform medium, the phase direction,
 * ω = 0, huge optical depths, empty / one-voxel / cut-off grids, brick skipping and threads. */
#include <stdlib.h>
#include <string.h>

#include "cloud_bake/raycast.h"
#include "cloud_model/cloud_model.h"
#include "tests/test.h"

static cu_cloud_desc one_ellipsoid(cu_ellipsoid *e) {
    cu_cloud_desc c;
    memset(&c, 0, sizeof c);
    strcpy(c.name, "t");
    c.extinction = 0.01;
    c.albedo = 1;
    e->center[0] = e->center[1] = e->center[2] = 0;
    e->radii[0] = 400;
    e->radii[1] = 250;
    e->radii[2] = 300;
    e->density_center = 1.0;
    e->density_surface = 0.2;
    c.ellipsoids = e;
    c.ellipsoid_count = 1;
    return c;
}

/* one_ellipsoid plus two smaller ones off its centre (a lumpier cloud, several bricks). */
static cu_cloud_desc three_ellipsoids(cu_ellipsoid es[3]) {
    cu_cloud_desc c = one_ellipsoid(&es[0]);
    es[1] = es[0];
    es[1].center[0] = 350;
    es[1].radii[0] = 150;
    es[2] = es[0];
    es[2].center[1] = 200;
    es[2].radii[1] = 120;
    c.ellipsoid_count = 3;
    c.ellipsoids = es;
    return c;
}

/* A hand-made light field over a grid: direct and ms constant. */
static cu_light_field const_light(const cu_grid *g, float direct, float ms) {
    cu_light_field f;
    memset(&f, 0, sizeof f); /* no ms lobes, no ambient light */
    f.nx = g->nx;
    f.ny = g->ny;
    f.nz = g->nz;
    size_t n = (size_t)g->nx * (size_t)g->ny * (size_t)g->nz;
    f.direct = malloc(n * sizeof(float));
    f.ms = malloc(n * sizeof(float));
    for (size_t i = 0; i < n; i++) {
        f.direct[i] = direct;
        f.ms[i] = ms;
    }
    return f;
}

static void free_light(cu_light_field *f) {
    free(f->direct);
    free(f->ms);
}

TEST(raycast, alpha_through_ellipsoid_centre_matches_analytic) {
    cu_ellipsoid e;
    cu_cloud_desc c = one_ellipsoid(&e);
    cu_grid g;
    CHECK_EQ_INT(cu_cloud_voxelize(&c, 100, 1, &g, NULL), 0);
    const double taus[] = {0.01, 0.03, 0.1, 0.3, 1, 3, 9, 10};
    double worst = 0;
    for (int axis = 0; axis < 3; axis++) {
        double a = e.radii[axis];
        for (int k = 0; k < 8; k++) {
            double tau = taus[k];
            double beta = tau / (a * (e.density_center + e.density_surface));
            for (int exact = 0; exact < 2; exact++) {
                cu_volume v;
                cu_volume_desc d = {.grid = &g, .extinction = beta, .albedo = 1, .exact_alpha = exact != 0};
                CHECK_EQ_INT(cu_volume_init(&v, &d, NULL), 0);
                double o[3] = {0, 0, 0}, dir[3] = {0, 0, 0};
                o[axis] = -2 * a;
                dir[axis] = 1;
                cu_ray_result r;
                cu_volume_trace(&v, cu_v3_from(o), cu_v3_from(dir), &r);
                double expect_alpha = 1 - exp(-tau);
                double got_tau = -log(1.0 - (double)r.alpha);
                if (exact || tau < 9.2) {
                    /* within 1% of τ (the paper's grid: 100 cells on the longest side) */
                    CHECK_MSG(fabs(got_tau - tau) <= 0.01 * tau, "axis %d tau %g exact %d: measured tau %.6g alpha %.7g vs %.7g",
                              axis, tau, exact, got_tau, r.alpha, expect_alpha);
                    if (fabs(got_tau - tau) / tau > worst) worst = fabs(got_tau - tau) / tau;
                } else {
                    /* early termination: alpha is short by at most t_min */
                    CHECK_MSG(r.alpha >= expect_alpha - 1.1e-4 && r.alpha <= 1.0f, "axis %d tau %g: alpha %.7g", axis, tau,
                              r.alpha);
                }
                /* the reverse direction gives the same depth */
                cu_ray_result r2;
                o[axis] = 2 * a;
                dir[axis] = -1;
                cu_volume_trace(&v, cu_v3_from(o), cu_v3_from(dir), &r2);
                if (exact) CHECK_NEAR(r2.tau, r.tau, 1e-4 * tau);
                cu_volume_fini(&v);
            }
        }
    }
    fprintf(stderr, "alpha through the centre: worst relative tau error %.3g%%\n", worst * 100);
    cu_grid_free(&g);
}

/* With direct = 1 and ms = 0 everywhere, L = ω·p(μ)/(4π)·(1 − T∞) exactly whatever the density
 * profile: checks the integrator and the sign of μ (looking toward the sun is forward scatter). */
TEST(raycast, lit_uniform_field_and_phase_direction) {
    cu_ellipsoid e;
    cu_cloud_desc c = one_ellipsoid(&e);
    cu_grid g;
    CHECK_EQ_INT(cu_cloud_voxelize(&c, 40, 1, &g, NULL), 0);
    cu_light_field lf = const_light(&g, 1.0f, 0.0f);
    cu_phase ph;
    cu_phase_desc pd = {CU_PHASE_CORNETTE_SHANKS, 0.85, 0};
    CHECK_EQ_INT(cu_phase_init(&ph, &pd, NULL), 0);
    cu_volume v;
    cu_volume_desc d = {.grid = &g, .light = &lf, .extinction = 0.004, .albedo = 0.9, .phase = &ph,
                        .sun_dir = cu_v3_make(1, 0, 0)};
    CHECK_EQ_INT(cu_volume_init(&v, &d, NULL), 0);
    cu_ray_result toward, away;
    cu_volume_trace(&v, cu_v3_make(-1000, 10, 5), cu_v3_make(1, 0, 0), &toward); /* looks at the sun: μ = 1 */
    cu_volume_trace(&v, cu_v3_make(1000, 10, 5), cu_v3_make(-1, 0, 0), &away);   /* sun behind: μ = −1 */
    double pf = cu_phase_eval_exact(CU_PHASE_CORNETTE_SHANKS, 0.85, 1.0) / (4 * CU_PI);
    double pb = cu_phase_eval_exact(CU_PHASE_CORNETTE_SHANKS, 0.85, -1.0) / (4 * CU_PI);
    CHECK(toward.alpha > 0.5);
    CHECK_NEAR(toward.radiance, 0.9 * pf * toward.alpha, 1e-4 * 0.9 * pf);
    CHECK_NEAR(away.radiance, 0.9 * pb * away.alpha, 1e-4 * 0.9 * pb);
    CHECK(toward.radiance > 10 * away.radiance);
    cu_volume_fini(&v);
    /* ms alone: L = ω·ms·(1 − T∞), no phase */
    free_light(&lf);
    lf = const_light(&g, 0.0f, 0.25f);
    CHECK_EQ_INT(cu_volume_init(&v, &d, NULL), 0);
    cu_volume_trace(&v, cu_v3_make(0, -1000, 0), cu_v3_make(0, 1, 0), &away);
    CHECK_NEAR(away.radiance, 0.9 * 0.25 * away.alpha, 1e-5);
    cu_volume_fini(&v);
    free_light(&lf);
    cu_phase_fini(&ph);
    cu_grid_free(&g);
}

TEST(raycast, zero_albedo_scatters_nothing) {
    cu_ellipsoid e;
    cu_cloud_desc c = one_ellipsoid(&e);
    cu_grid g;
    CHECK_EQ_INT(cu_cloud_voxelize(&c, 30, 1, &g, NULL), 0);
    cu_light_field lf = const_light(&g, 1.0f, 0.3f);
    cu_volume v;
    cu_volume_desc d = {.grid = &g, .light = &lf, .extinction = 0.01, .albedo = 0, .sun_dir = cu_v3_make(0, 1, 0)};
    CHECK_EQ_INT(cu_volume_init(&v, &d, NULL), 0);
    cu_camera cam = cu_camera_look(cu_v3_make(0, -2000, 100), cu_v3_make(0, 0, 0), 30, 33, 33);
    cu_image img;
    CHECK_EQ_INT(cu_volume_render(&v, &cam, (double[3]){1, 1, 1}, 2, &img, NULL, NULL), 0);
    double rad = 0, alpha = 0;
    for (int i = 0; i < 33 * 33; i++) {
        rad += img.rgba[i * 4] + img.rgba[i * 4 + 1] + img.rgba[i * 4 + 2];
        alpha += img.rgba[i * 4 + 3];
    }
    CHECK(rad == 0.0);
    CHECK(alpha > 10);
    cu_image_free(&img);
    cu_volume_fini(&v);
    free_light(&lf);
    cu_grid_free(&g);
}

TEST(raycast, huge_optical_depth_is_finite_and_monotone) {
    cu_ellipsoid e;
    cu_cloud_desc c = one_ellipsoid(&e);
    cu_grid g;
    CHECK_EQ_INT(cu_cloud_voxelize(&c, 30, 1, &g, NULL), 0);
    cu_light_field lf = const_light(&g, 0.5f, 0.1f);
    float prev_alpha = -1, prev_tau = -1;
    for (double tau = 1e-3; tau <= 1.1e4; tau *= 10) {
        double beta = tau / (400 * 1.2);
        cu_volume v;
        cu_volume_desc d = {.grid = &g, .light = &lf, .extinction = beta, .albedo = 1, .exact_alpha = true};
        CHECK_EQ_INT(cu_volume_init(&v, &d, NULL), 0);
        cu_ray_result r;
        cu_volume_trace(&v, cu_v3_make(-1000, 0, 0), cu_v3_make(1, 0, 0), &r);
        CHECK(isfinite(r.radiance) && isfinite(r.alpha) && isfinite(r.tau));
        CHECK(r.alpha >= prev_alpha && r.alpha <= 1.0f);
        CHECK(r.tau > prev_tau);
        /* energy: L ≤ ω·(direct·p/4π + ms)·alpha with p = 1 */
        CHECK_MSG(r.radiance <= (0.5f / (4 * (float)CU_PI) + 0.1f) * r.alpha * 1.0001f, "tau %g: L %.9g alpha %.9g bound %.9g", tau, r.radiance, r.alpha, (0.5f / (4 * (float)CU_PI) + 0.1f) * r.alpha);
        prev_alpha = r.alpha;
        prev_tau = r.tau;
        cu_volume_fini(&v);
    }
    CHECK(prev_alpha == 1.0f);
    free_light(&lf);
    cu_grid_free(&g);
}

TEST(raycast, empty_and_one_voxel_clouds) {
    cu_cloud_desc c;
    memset(&c, 0, sizeof c);
    cu_grid g;
    CHECK_EQ_INT(cu_cloud_voxelize(&c, 100, 1, &g, NULL), 0); /* no ellipsoids: one empty cell */
    cu_volume v;
    cu_volume_desc d = {.grid = &g, .extinction = 0.01, .albedo = 1};
    CHECK_EQ_INT(cu_volume_init(&v, &d, NULL), 0);
    cu_camera cam = cu_camera_look(cu_v3_make(0, 0, -10), cu_v3_make(0, 0, 0), 60, 9, 9);
    cu_image img;
    CHECK_EQ_INT(cu_volume_render(&v, &cam, NULL, 1, &img, NULL, NULL), 0);
    for (int i = 0; i < 81 * 4; i++) CHECK(img.rgba[i] == 0.0f);
    cu_image_free(&img);
    cu_volume_fini(&v);
    cu_grid_free(&g);

    /* one voxel of density 1, 10 m: the ray through its centre sees τ = β·ρ·(integral of the
     * trilinear tent) = β·10·0.75 */
    double origin[3] = {-5, -5, -5};
    CHECK_EQ_INT(cu_grid_alloc(&g, 1, 1, 1, 10.0, origin), 0);
    g.density[0] = 1;
    cu_light_field lf = const_light(&g, 1, 0);
    d.grid = &g;
    d.light = &lf;
    d.exact_alpha = true;
    CHECK_EQ_INT(cu_volume_init(&v, &d, NULL), 0);
    cu_ray_result r;
    cu_volume_trace(&v, cu_v3_make(0, 0, -100), cu_v3_make(0, 0, 1), &r);
    CHECK_NEAR(r.tau, 0.01 * 10 * 0.75, 1e-3 * 0.075);
    CHECK(r.radiance > 0 && isfinite(r.radiance));
    cu_volume_fini(&v);
    free_light(&lf);
    cu_grid_free(&g);
}

/* A cloud larger than its grid (density up to the border, cut off) and an observer inside it. */
TEST(raycast, cloud_larger_than_grid_and_eye_inside) {
    double origin[3] = {-50, -50, -50};
    cu_grid g;
    CHECK_EQ_INT(cu_grid_alloc(&g, 10, 10, 10, 10.0, origin), 0);
    for (int i = 0; i < 1000; i++) g.density[i] = 1;
    cu_volume v;
    cu_volume_desc d = {.grid = &g, .extinction = 0.01, .albedo = 1, .exact_alpha = true};
    CHECK_EQ_INT(cu_volume_init(&v, &d, NULL), 0);
    cu_ray_result r;
    /* through the whole box along x: interior (n−1) cells + two 0.375-cell ramps */
    cu_volume_trace(&v, cu_v3_make(-500, 0.1, 0.2), cu_v3_make(1, 0, 0), &r);
    CHECK_NEAR(r.tau, 0.01 * 10 * (9 + 0.75), 1e-3);
    /* from the centre outwards: half of it */
    cu_volume_trace(&v, cu_v3_make(0, 0.1, 0.2), cu_v3_make(1, 0, 0), &r);
    CHECK_NEAR(r.tau, 0.01 * 10 * (4.5 + 0.375), 1e-3);
    cu_camera cam = cu_camera_look(cu_v3_make(1, 2, 3), cu_v3_make(20, 0, 0), 90, 16, 16);
    cu_image img;
    CHECK_EQ_INT(cu_volume_render(&v, &cam, NULL, 2, &img, NULL, NULL), 0);
    for (int i = 0; i < 256; i++) CHECK(img.rgba[i * 4 + 3] > 0.2f && isfinite(img.rgba[i * 4]));
    cu_image_free(&img);
    cu_volume_fini(&v);
    cu_grid_free(&g);
}

static void render_view(const cu_grid *g, const cu_light_field *lf, const cu_phase *ph, int threads, bool all_bricks,
                        cu_image *img) {
    cu_volume v;
    cu_volume_desc d = {.grid = g, .light = lf, .extinction = 0.01, .albedo = 1, .phase = ph,
                        .sun_dir = cu_v3_make(0.4, 0.8, 0.2)};
    CHECK_EQ_INT(cu_volume_init(&v, &d, NULL), 0);
    if (all_bricks) memset(v.brick_occupied, 1, (size_t)v.bx * (size_t)v.by * (size_t)v.bz);
    cu_camera cam = cu_camera_look(cu_v3_make(-3000, -1500, 300), cu_v3_make(0, 0, 0), 20, 64, 64);
    CHECK_EQ_INT(cu_volume_render(&v, &cam, (double[3]){1, 0.9, 0.8}, threads, img, NULL, NULL), 0);
    cu_volume_fini(&v);
}

TEST(raycast, threads_and_brick_skipping_change_no_bit) {
    cu_ellipsoid es[3];
    cu_cloud_desc c = three_ellipsoids(es);
    cu_grid g;
    CHECK_EQ_INT(cu_cloud_voxelize(&c, 48, 2, &g, NULL), 0);
    /* a light field that varies in space so any misplaced sample shows */
    cu_light_field lf = const_light(&g, 0, 0);
    for (int i = 0; i < g.nx * g.ny * g.nz; i++) {
        lf.direct[i] = (float)(((unsigned)i * 7919u) % 1000u) / 1000.0f;
        lf.ms[i] = (float)(((unsigned)i * 104729u) % 1000u) / 4000.0f;
    }
    cu_phase ph;
    cu_phase_desc pd = {CU_PHASE_HENYEY_GREENSTEIN, 0.6, 0};
    CHECK_EQ_INT(cu_phase_init(&ph, &pd, NULL), 0);
    cu_image a, b, full;
    render_view(&g, &lf, &ph, 1, false, &a);
    render_view(&g, &lf, &ph, 2, false, &b);
    render_view(&g, &lf, &ph, 2, true, &full);
    size_t bytes = (size_t)a.width * (size_t)a.height * 4 * sizeof(float);
    CHECK(memcmp(a.rgba, b.rgba, bytes) == 0);
    CHECK(memcmp(a.rgba, full.rgba, bytes) == 0);
    double asum = 0;
    for (int i = 0; i < a.width * a.height; i++) asum += a.rgba[i * 4 + 3];
    CHECK(asum > 100); /* the cloud is in view */
    cu_image_free(&a);
    cu_image_free(&b);
    cu_image_free(&full);
    cu_phase_fini(&ph);
    free_light(&lf);
    cu_grid_free(&g);
}

TEST(raycast, transmittance_map_through_centre) {
    cu_ellipsoid e;
    cu_cloud_desc c = one_ellipsoid(&e);
    cu_grid g;
    CHECK_EQ_INT(cu_cloud_voxelize(&c, 100, 2, &g, NULL), 0);
    cu_volume v;
    cu_volume_desc d = {.grid = &g, .extinction = 0.004, .albedo = 1};
    CHECK_EQ_INT(cu_volume_init(&v, &d, NULL), 0);
    /* straight down, odd resolution: the middle texel's line passes through the centre */
    cu_image img;
    CHECK_EQ_INT(cu_volume_render_transmittance(&v, cu_v3_make(0, 0, 0), cu_v3_make(1, 0, 0), cu_v3_make(0, 0, 1),
                                                cu_v3_make(0, -1, 0), 1000, 33, 2, &img, NULL),
                 0);
    float t = img.rgba[(16 * 33 + 16) * 4];
    double expect = exp(-0.004 * 250 * 1.2);
    CHECK_NEAR(t, expect, 0.01 * 0.004 * 250 * 1.2 * expect);
    CHECK(img.rgba[0] == 1.0f); /* corner: outside the ellipsoid */
    cu_image_free(&img);
    cu_volume_fini(&v);
    cu_grid_free(&g);
}

TEST(raycast, sun_below_horizon_no_nan) {
    cu_ellipsoid e;
    cu_cloud_desc c = one_ellipsoid(&e);
    cu_grid g;
    CHECK_EQ_INT(cu_cloud_voxelize(&c, 24, 1, &g, NULL), 0);
    cu_light_field lf = const_light(&g, 0, 0); /* sun_visible = false: the light field is zero */
    cu_volume v;
    cu_volume_desc d = {.grid = &g, .light = &lf, .extinction = 0.01, .albedo = 1, .sun_dir = cu_v3_make(0.3, -0.9, 0)};
    CHECK_EQ_INT(cu_volume_init(&v, &d, NULL), 0);
    cu_camera cam = cu_camera_look(cu_v3_make(0, -1500, -3000), cu_v3_make(0, 0, 0), 20, 16, 16);
    cu_image img;
    CHECK_EQ_INT(cu_volume_render(&v, &cam, (double[3]){1, 1, 1}, 2, &img, NULL, NULL), 0);
    for (int i = 0; i < 256 * 4; i++) CHECK(isfinite(img.rgba[i]));
    for (int i = 0; i < 256; i++) CHECK(img.rgba[i * 4] == 0.0f);
    cu_image_free(&img);
    cu_volume_fini(&v);
    /* a zero sun vector must not give NaN either */
    d.sun_dir = cu_v3_make(0, 0, 0);
    CHECK_EQ_INT(cu_volume_init(&v, &d, NULL), 0);
    cu_ray_result r;
    cu_volume_trace(&v, cu_v3_make(0, -1000, 0), cu_v3_make(0, 1, 0), &r);
    CHECK(isfinite(r.radiance) && isfinite(r.alpha));
    cu_volume_fini(&v);
    free_light(&lf);
    cu_grid_free(&g);
}

TEST(raycast, rejects_mismatched_light_field) {
    double origin[3] = {0, 0, 0};
    cu_grid g;
    CHECK_EQ_INT(cu_grid_alloc(&g, 4, 4, 4, 1.0, origin), 0);
    cu_light_field lf = const_light(&g, 1, 0);
    lf.nx = 3;
    cu_volume v;
    cu_error err = {0};
    cu_volume_desc d = {.grid = &g, .light = &lf, .extinction = 0.01, .albedo = 1};
    CHECK_EQ_INT(cu_volume_init(&v, &d, &err), CU_EXIT_INPUT);
    CHECK(strstr(err.msg, "does not match") != NULL);
    lf.nx = 4;
    d.extinction = NAN;
    CHECK_EQ_INT(cu_volume_init(&v, &d, &err), CU_EXIT_INPUT);
    free_light(&lf);
    cu_grid_free(&g);
}

TEST(raycast, yaw_round_trip) {
    cu_v3 p = cu_v3_make(3, 4, 5);
    cu_v3 q = cu_yaw_to_object(cu_yaw_to_world(p, 37), 37);
    CHECK_NEAR(q.x, 3, 1e-12);
    CHECK_NEAR(q.y, 4, 1e-12);
    CHECK_NEAR(q.z, 5, 1e-12);
    cu_v3 x = cu_yaw_to_world(cu_v3_make(1, 0, 0), 90); /* object +x at world φ = 90°: +z */
    CHECK_NEAR(x.z, 1, 1e-12);
}

/* The AVX2 + FMA loop and the generic one agree to rounding (they differ only in fused
 * multiply-adds); on a machine without AVX2 both runs take the generic loop. */
TEST(raycast, simd_and_generic_loops_agree) {
    cu_ellipsoid e;
    cu_cloud_desc c = one_ellipsoid(&e);
    cu_grid g;
    CHECK_EQ_INT(cu_cloud_voxelize(&c, 40, 1, &g, NULL), 0);
    cu_light_field lf = const_light(&g, 0, 0);
    for (int i = 0; i < g.nx * g.ny * g.nz; i++) {
        lf.direct[i] = (float)(((unsigned)i * 7919u) % 1000u) / 1000.0f;
        lf.ms[i] = 0.05f;
    }
    cu_volume v;
    cu_volume_desc d = {.grid = &g, .light = &lf, .extinction = 0.01, .albedo = 0.9, .sun_dir = cu_v3_make(0.4, 0.8, 0.2)};
    CHECK_EQ_INT(cu_volume_init(&v, &d, NULL), 0);
    cu_camera cam = cu_camera_look(cu_v3_make(-2500, -1500, 300), cu_v3_make(0, 0, 0), 22, 48, 48);
    cu_image a, b;
    bool had = v.simd;
    CHECK_EQ_INT(cu_volume_render(&v, &cam, NULL, 1, &a, NULL, NULL), 0);
    v.simd = false; /* never switch the AVX2 loop on: the CPU may lack it */
    CHECK_EQ_INT(cu_volume_render(&v, &cam, NULL, 1, &b, NULL, NULL), 0);
    double maxd = 0, sum = 0;
    for (int i = 0; i < 48 * 48 * 4; i++) {
        maxd = fmax(maxd, fabs(a.rgba[i] - b.rgba[i]));
        sum += a.rgba[i];
    }
    CHECK(sum > 10);
    CHECK_MSG(maxd < 1e-4, "loops differ by %g", maxd);
    cu_image_free(&a);
    cu_image_free(&b);
    v.simd = had;
    cu_volume_fini(&v);
    /* the desc picks the generic loop for one volume, whatever the CPU has */
    d.generic_loop = true;
    CHECK_EQ_INT(cu_volume_init(&v, &d, NULL), 0);
    CHECK(!v.simd);
    cu_volume_fini(&v);
    free_light(&lf);
    cu_grid_free(&g);
}

/* cu_volume_render traces the rays of a row MARCH_RAYS at a time (the AVX2 loop marches them side
 * by side, raycast.c trace_group), supersampled rows too; each must equal cu_volume_trace of its
 * own ray bit for bit: plain light, ms lobes with the ambient channel, exact alpha, and early
 * termination at a high t_min (rays of a group stop at different samples). Odd widths leave
 * rays outside the groups; k = 3 leaves one ray of each pixel's 9 outside. */
TEST(raycast, grouped_rays_equal_single_rays) {
    cu_ellipsoid es[3];
    cu_cloud_desc c = three_ellipsoids(es);
    cu_grid g;
    CHECK_EQ_INT(cu_cloud_voxelize(&c, 40, 1, &g, NULL), 0);
    cu_light_field lf = const_light(&g, 0, 0);
    size_t n = (size_t)g.nx * (size_t)g.ny * (size_t)g.nz;
    lf.ambient = malloc(n * sizeof(float));
    for (size_t i = 0; i < n; i++) {
        lf.direct[i] = (float)(((unsigned)i * 7919u) % 1000u) / 1000.0f;
        lf.ms[i] = (float)(((unsigned)i * 104729u) % 1000u) / 4000.0f;
        lf.ambient[i] = 0.01f + (float)(i % 7) * 0.002f;
    }
    cu_phase ph;
    cu_phase_desc pd = {CU_PHASE_HENYEY_GREENSTEIN, 0.7, 0};
    CHECK_EQ_INT(cu_phase_init(&ph, &pd, NULL), 0);
    int checked = 0, differ = 0, stopped = 0;
    bool simd = false;
    for (int variant = 0; variant < 4; variant++) {
        lf.ms_lobes = variant == 1 ? 2 : 0;
        lf.ms_lobe_g[0] = 0.7; lf.ms_lobe_w[0] = 0.6;
        lf.ms_lobe_g[1] = 0.49; lf.ms_lobe_w[1] = 0.4;
        cu_volume v;
        cu_volume_desc d = {.grid = &g, .light = &lf, .extinction = variant == 3 ? 0.05 : 0.01, .albedo = 0.9,
                            .phase = &ph, .sun_dir = cu_v3_make(0.4, 0.8, 0.2), .ms_lobes = variant == 1,
                            .exact_alpha = variant == 2, .t_min = variant == 3 ? 0.3 : 0};
        CHECK_EQ_INT(cu_volume_init(&v, &d, NULL), 0);
        simd = v.simd;
        for (int k = 1; k <= 3; k++) {
            cu_camera cam = cu_camera_look(cu_v3_make(-2500, -1200, 400), cu_v3_make(0, 0, 0), 22, 39 * k, 33 * k);
            cu_image img;
            CHECK_EQ_INT(cu_volume_render_supersampled(&v, &cam, NULL, k, 2, &img, NULL, NULL), 0);
            for (int y = 0; y < 33; y++)
                for (int x = 0; x < 39; x++) {
                    double L = 0, A = 0;
                    for (int s = 0; s < k * k; s++) {
                        cu_ray_result r;
                        cu_volume_trace(&v, cam.eye, cu_camera_ray(&cam, x * k + s % k + 0.5, y * k + s / k + 0.5), &r);
                        L += r.radiance;
                        A += r.alpha;
                        stopped += r.alpha > 0.69f && variant == 3; /* T fell below t_min = 0.3 */
                    }
                    const float *px = img.rgba + 4 * ((size_t)y * 39 + (size_t)x);
                    const double inv = 1.0 / ((double)k * (double)k); /* as render_row_ss */
                    float want_l = k == 1 ? (float)L : (float)(L * inv), want_a = k == 1 ? (float)A : (float)(A * inv);
                    if (memcmp(&px[0], &want_l, sizeof want_l) || memcmp(&px[3], &want_a, sizeof want_a)) differ++;
                    checked++;
                }
            cu_image_free(&img);
        }
        cu_volume_fini(&v);
    }
    printf("grouped vs single rays (%s loop): %d pixels over 4 light variants and k = 1..3, %d differ; %d early stops\n",
           simd ? "AVX2, rays side by side" : "generic, one ray at a time", checked, differ, stopped);
    CHECK_EQ_INT(differ, 0);
    CHECK(stopped > 100);
    cu_phase_fini(&ph);
    free(lf.ambient);
    lf.ambient = NULL;
    free_light(&lf);
    cu_grid_free(&g);
}

/* A box of density 1 filling the grid (16³ voxels of 10 m): at β = 5/m every voxel has β·ρ·h = 50. */
static cu_grid full_box(void) {
    cu_grid g;
    const double o[3] = {-80, -80, -80};
    CHECK_EQ_INT(cu_grid_alloc(&g, 16, 16, 16, 10.0, o), 0);
    for (size_t i = 0; i < 16 * 16 * 16; i++) g.density[i] = 1.0f;
    return g;
}

/* The skin march of optically thick volumes (docs/light.md §10 "Optically thick clouds"): a view ray
 * onto the top face of a thick box, lit by the sun through that face. Laterally the density is
 * uniform and along y it ramps from 1 at the last voxel centre to 0 half a voxel past the face, so
 * near the face's middle the medium is plane-stratified, where single scattering from a half-space
 * is ω·p(μ)/(4π)·μ0/(μ0 + μv) whatever the profile. The light field's direct light is 1e-11 (about
 * exp(−τ) at the voxel centres; only the sun's depth marched from each sample lights the skin) and
 * its ms 0. The one-sample-per-step march gives about 0 here (and, with exp(−τ) at voxel centres, a third of the truth on the castle at β = 5/m). */
TEST(raycast, thick_volume_skin_matches_half_space_single_scattering) {
    cu_grid g = full_box();
    cu_light_field lf = const_light(&g, 1e-11f, 0.0f); /* about exp(−τ) at the centres: none of it reaches the skin */
    cu_phase ph;
    cu_phase_desc pd = {CU_PHASE_CORNETTE_SHANKS, 0.85, 0};
    CHECK_EQ_INT(cu_phase_init(&ph, &pd, NULL), 0);
    const cu_v3 suns[3] = {cu_v3_make(0.3, 1.0, 0.2), cu_v3_make(-0.6, 0.5, 0.1), cu_v3_make(0.1, 0.3, -0.9)};
    const cu_v3 dirs[3] = {cu_v3_make(0.4, -1.0, -0.1), cu_v3_make(-0.2, -0.6, 0.5), cu_v3_make(0.0, -1.0, 0.0)};
    double worst = 0;
    for (int s = 0; s < 3; s++)
        for (int k = 0; k < 3; k++) {
            cu_volume v;
            cu_volume_desc d = {.grid = &g, .light = &lf, .extinction = 5.0, .albedo = 0.9, .phase = &ph, .sun_dir = suns[s], .step = 1};
            CHECK_EQ_INT(cu_volume_init(&v, &d, NULL), 0);
            CHECK(v.thick);
            cu_v3 L = cu_v3_norm(suns[s]), dv = cu_v3_norm(dirs[k]);
            cu_v3 eye = cu_v3_sub(cu_v3_make(3, 80, -2), cu_v3_scale(dv, 500)); /* aimed at the top face's middle */
            cu_ray_result r;
            cu_volume_trace(&v, eye, dv, &r);
            double mu0 = L.y, muv = -dv.y;
            double want = 0.9 * cu_phase_eval(&ph, cu_v3_dot(L, dv)) / (4 * CU_PI) * mu0 / (mu0 + muv);
            double e = fabs(r.radiance / want - 1);
            if (e > worst) worst = e;
            CHECK_MSG(e < 0.02, "sun %d view %d: %.6g, half-space %.6g", s, k, r.radiance, want);
            CHECK(r.alpha > 0.999f);
            cu_volume_fini(&v);
        }
    printf("thick skin against the half-space: worst %.4f\n", worst);
    /* the same box ten times thinner per voxel is not thick and takes the ordinary march */
    cu_volume v;
    cu_volume_desc d = {.grid = &g, .light = &lf, .extinction = 0.3, .albedo = 0.9, .phase = &ph, .sun_dir = suns[0]};
    CHECK_EQ_INT(cu_volume_init(&v, &d, NULL), 0);
    CHECK(!v.thick);
    cu_volume_fini(&v);
    free_light(&lf);
    cu_phase_fini(&ph);
    cu_grid_free(&g);
}

/* Stiff thick cases: τ of 50 per voxel, g = 0.99, the sun high, at the horizon and below, light in
 * every channel: every pixel finite and >= 0, alpha <= 1, and 1 vs 2 threads the same bytes. */
TEST(raycast, thick_volume_stiff_cases_finite_and_thread_independent) {
    cu_ellipsoid e;
    cu_cloud_desc c = one_ellipsoid(&e);
    cu_grid g;
    CHECK_EQ_INT(cu_cloud_voxelize(&c, 24, 1, &g, NULL), 0);
    cu_light_field lf = const_light(&g, 0.7f, 0.05f);
    cu_phase ph;
    cu_phase_desc pd = {CU_PHASE_CORNETTE_SHANKS, 0.99, 0};
    CHECK_EQ_INT(cu_phase_init(&ph, &pd, NULL), 0);
    const cu_v3 suns[3] = {cu_v3_make(0.4, 0.8, 0.2), cu_v3_make(1.0, 0.0, 0.3), cu_v3_make(0.3, -0.8, 0.2)};
    for (int s = 0; s < 3; s++) {
        cu_volume v;
        cu_volume_desc d = {.grid = &g, .light = &lf, .extinction = 50.0 / g.voxel, .albedo = 1, .phase = &ph,
                            .sun_dir = suns[s], .exact_alpha = s == 1};
        CHECK_EQ_INT(cu_volume_init(&v, &d, NULL), 0);
        CHECK(v.thick);
        cu_camera cam = cu_camera_look(cu_v3_sub(cu_v3_make(0, 0, 0), cu_v3_scale(cu_v3_norm(suns[(s + 1) % 3]), 2000)),
                                       cu_v3_make(0, 0, 0), 30, 24, 24);
        cu_image a, b;
        CHECK_EQ_INT(cu_volume_render(&v, &cam, (double[3]){1, 1, 1}, 1, &a, NULL, NULL), 0);
        CHECK_EQ_INT(cu_volume_render(&v, &cam, (double[3]){1, 1, 1}, 2, &b, NULL, NULL), 0);
        int bad = 0, lit = 0;
        for (int i = 0; i < 24 * 24 * 4; i++) {
            if (!isfinite(a.rgba[i]) || a.rgba[i] < 0 || (i % 4 == 3 && a.rgba[i] > 1)) bad++;
            if (i % 4 == 0 && a.rgba[i] > 0) lit++;
        }
        CHECK_MSG(bad == 0, "sun %d: %d bad values", s, bad);
        CHECK(lit > 0);
        if (s == 2) { /* a field without direct light (the sun below the horizon): the skin march adds none */
            cu_light_field dark = const_light(&g, 0.0f, 0.0f);
            cu_volume vd;
            d.light = &dark;
            CHECK_EQ_INT(cu_volume_init(&vd, &d, NULL), 0);
            cu_image z;
            CHECK_EQ_INT(cu_volume_render(&vd, &cam, (double[3]){1, 1, 1}, 2, &z, NULL, NULL), 0);
            double sum = 0;
            for (int i = 0; i < 24 * 24; i++) sum += z.rgba[i * 4];
            CHECK(sum == 0.0);
            cu_image_free(&z);
            cu_volume_fini(&vd);
            free_light(&dark);
        }
        CHECK(memcmp(a.rgba, b.rgba, sizeof(float) * 24 * 24 * 4) == 0);
        cu_image_free(&a);
        cu_image_free(&b);
        cu_volume_fini(&v);
    }
    free_light(&lf);
    cu_phase_fini(&ph);
    cu_grid_free(&g);
}
