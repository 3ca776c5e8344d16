/* test_cloud_model.c — the voxel generator against the formula of docs/contract.md §2.1 (paper §4): layout,
 * density at voxel centres, trilinear sampling, thread independence, edge cases, bad input. */
#include <stdlib.h>
#include <string.h>

#include "cloud_model/cloud_model.h"
#include "core/rng.h"
#include "core/util.h"
#include "tests/test.h"

/* The formula of docs/contract.md §2.1 written independently of the generator (double precision). */
static double spec_density(const cu_cloud_desc *c, double x, double y, double z) {
    double sum = 0;
    for (int i = 0; i < c->ellipsoid_count; i++) {
        const cu_ellipsoid *e = &c->ellipsoids[i];
        double dx = (x - e->center[0]) / e->radii[0], dy = (y - e->center[1]) / e->radii[1],
               dz = (z - e->center[2]) / e->radii[2];
        double r = sqrt(dx * dx + dy * dy + dz * dz);
        if (r <= 1.0) sum += e->density_center + (e->density_surface - e->density_center) * r;
    }
    return sum < 1.0 ? sum : 1.0;
}

static cu_cloud_desc make_cloud(cu_ellipsoid *e, int n) {
    cu_cloud_desc c;
    memset(&c, 0, sizeof c);
    strcpy(c.name, "t");
    c.extinction = 0.01;
    c.albedo = 1;
    c.ellipsoids = e;
    c.ellipsoid_count = n;
    return c;
}

/* 12 random overlapping ellipsoids, seeded. */
static void random_ellipsoids(cu_ellipsoid *e, int n, uint64_t seed) {
    cu_rng r = cu_rng_seed(seed, 3);
    for (int i = 0; i < n; i++) {
        for (int k = 0; k < 3; k++) {
            e[i].center[k] = (cu_rng_f64(&r) - 0.5) * 600.0;
            e[i].radii[k] = 80.0 + cu_rng_f64(&r) * 250.0;
        }
        e[i].density_center = 0.3 + 0.7 * cu_rng_f64(&r);
        e[i].density_surface = 0.3 * cu_rng_f64(&r);
    }
}

TEST(cloud_model, layout_longest_side_gets_voxels) {
    cu_ellipsoid e = {{10, -20, 5}, {400, 250, 300}, 1.0, 0.2};
    cu_cloud_desc c = make_cloud(&e, 1);
    cu_grid g;
    CHECK_EQ_INT(cu_cloud_voxelize(&c, 50, 1, &g, NULL), 0);
    CHECK_EQ_INT(g.nx, 50);
    /* h = 800/48; y needs ceil(500/h) + 2 = 32 cells, z ceil(600/h) + 2 = 38. */
    CHECK_NEAR(g.voxel, 800.0 / 48.0, 1e-12);
    CHECK_EQ_INT(g.ny, 32);
    CHECK_EQ_INT(g.nz, 38);
    /* The longest side's box starts one voxel before the ellipsoid. */
    CHECK_NEAR(g.origin[0], 10 - 400 - g.voxel, 1e-9);
    /* The margin cells are empty and the grid covers the box. */
    for (int k = 0; k < 3; k++) {
        int n = k == 0 ? g.nx : (k == 1 ? g.ny : g.nz);
        CHECK(g.origin[k] <= e.center[k] - e.radii[k] + 1e-9);
        CHECK(g.origin[k] + n * g.voxel >= e.center[k] + e.radii[k] - 1e-9);
    }
    for (int y = 0; y < g.ny; y++)
        for (int z = 0; z < g.nz; z++) {
            CHECK(g.density[cu_grid_index(&g, 0, y, z)] == 0.0f);
            CHECK(g.density[cu_grid_index(&g, g.nx - 1, y, z)] == 0.0f);
        }
    CHECK_EQ_INT(cu_cloud_grid_bytes(&c, 50), (size_t)g.nx * (size_t)g.ny * (size_t)g.nz * sizeof(float));
    cu_grid_free(&g);
}

TEST(cloud_model, density_matches_spec_formula_at_every_centre) {
    cu_ellipsoid e[12];
    random_ellipsoids(e, 12, 11);
    cu_cloud_desc c = make_cloud(e, 12);
    cu_grid g;
    CHECK_EQ_INT(cu_cloud_voxelize(&c, 48, 2, &g, NULL), 0);
    double worst = 0;
    int inside = 0, clamped = 0;
    for (int z = 0; z < g.nz; z++)
        for (int y = 0; y < g.ny; y++)
            for (int x = 0; x < g.nx; x++) {
                double px = g.origin[0] + (x + 0.5) * g.voxel, py = g.origin[1] + (y + 0.5) * g.voxel,
                       pz = g.origin[2] + (z + 0.5) * g.voxel;
                double want = spec_density(&c, px, py, pz);
                double got = g.density[cu_grid_index(&g, x, y, z)];
                if (fabs(got - want) > worst) worst = fabs(got - want);
                inside += want > 0;
                clamped += want == 1.0;
            }
    CHECK_MSG(worst < 1e-5, "max |generator - formula| = %g", worst);
    CHECK(inside > 1000);
    CHECK(clamped > 0); /* the min(1, .) branch is exercised */
    cu_grid_free(&g);
}

TEST(cloud_model, identical_bytes_with_1_and_2_threads) {
    cu_ellipsoid e[12];
    random_ellipsoids(e, 12, 5);
    cu_cloud_desc c = make_cloud(e, 12);
    cu_grid a, b;
    CHECK_EQ_INT(cu_cloud_voxelize(&c, 64, 1, &a, NULL), 0);
    CHECK_EQ_INT(cu_cloud_voxelize(&c, 64, 2, &b, NULL), 0);
    CHECK(a.nx == b.nx && a.ny == b.ny && a.nz == b.nz);
    CHECK(memcmp(a.density, b.density, (size_t)a.nx * (size_t)a.ny * (size_t)a.nz * sizeof(float)) == 0);
    cu_grid_free(&a);
    cu_grid_free(&b);
}

TEST(cloud_model, trilinear_sample) {
    cu_ellipsoid e = {{0, 0, 0}, {300, 200, 250}, 1.0, 0.2};
    cu_cloud_desc c = make_cloud(&e, 1);
    cu_grid g;
    CHECK_EQ_INT(cu_cloud_voxelize(&c, 32, 1, &g, NULL), 0);
    /* At a voxel centre the sample is the voxel's value. */
    for (int t = 0; t < 50; t++) {
        int x = (t * 7) % g.nx, y = (t * 5) % g.ny, z = (t * 3) % g.nz;
        double px = g.origin[0] + (x + 0.5) * g.voxel, py = g.origin[1] + (y + 0.5) * g.voxel,
               pz = g.origin[2] + (z + 0.5) * g.voxel;
        CHECK_NEAR(cu_grid_sample(&g, px, py, pz), g.density[cu_grid_index(&g, x, y, z)], 1e-6);
    }
    /* Half-way between two centres along x: the mean. */
    int x = 10, y = g.ny / 2, z = g.nz / 2;
    double px = g.origin[0] + (x + 1.0) * g.voxel, py = g.origin[1] + (y + 0.5) * g.voxel,
           pz = g.origin[2] + (z + 0.5) * g.voxel;
    double want = 0.5 * (g.density[cu_grid_index(&g, x, y, z)] + g.density[cu_grid_index(&g, x + 1, y, z)]);
    CHECK_NEAR(cu_grid_sample(&g, px, py, pz), want, 1e-6);
    /* Outside the grid, far away, NaN: 0. */
    CHECK(cu_grid_sample(&g, 1e6, 0, 0) == 0.0f);
    CHECK(cu_grid_sample(&g, g.origin[0] - 0.01, 0, 0) == 0.0f);
    CHECK(cu_grid_sample(&g, NAN, 0, 0) == 0.0f);
    CHECK(cu_grid_sample(&g, 1e300, -1e300, 0) == 0.0f);
    cu_grid_free(&g);
}

TEST(cloud_model, empty_cloud_is_one_zero_cell) {
    cu_cloud_desc c = make_cloud(NULL, 0);
    cu_grid g;
    CHECK_EQ_INT(cu_cloud_voxelize(&c, 100, 2, &g, NULL), 0);
    CHECK(g.nx == 1 && g.ny == 1 && g.nz == 1);
    CHECK(g.density[0] == 0.0f);
    CHECK(cu_cloud_bounding_radius(&c) == 0.0);
    CHECK(cu_grid_sample(&g, 0, 0, 0) == 0.0f);
    cu_grid_free(&g);
}

TEST(cloud_model, tiny_grids) {
    cu_ellipsoid e = {{0, 0, 0}, {100, 100, 100}, 1.0, 0.5};
    cu_cloud_desc c = make_cloud(&e, 1);
    for (int v = 1; v <= 4; v++) {
        cu_grid g;
        CHECK_EQ_INT(cu_cloud_voxelize(&c, v, 2, &g, NULL), 0);
        CHECK_EQ_INT(g.nx, v);
        CHECK_EQ_INT(g.ny, v);
        CHECK_EQ_INT(g.nz, v);
        if (v == 1) {
            CHECK_NEAR(g.voxel, 200.0, 1e-9);
            CHECK_NEAR(g.density[0], 1.0, 1e-6); /* the one centre is the ellipsoid's centre */
        }
        if (v == 3) CHECK_NEAR(g.density[cu_grid_index(&g, 1, 1, 1)], 1.0, 1e-6);
        cu_grid_free(&g);
    }
    /* A flat ellipsoid: the short sides still get at least one cell plus margins. */
    cu_ellipsoid f = {{0, 0, 0}, {500, 1e-3, 500}, 1.0, 0.5};
    cu_cloud_desc cf = make_cloud(&f, 1);
    cu_grid g;
    CHECK_EQ_INT(cu_cloud_voxelize(&cf, 20, 1, &g, NULL), 0);
    CHECK_EQ_INT(g.ny, 3);
    cu_grid_free(&g);
}

TEST(cloud_model, bounding_radius_covers_every_inside_centre) {
    cu_ellipsoid e[12];
    random_ellipsoids(e, 12, 9);
    cu_cloud_desc c = make_cloud(e, 12);
    double R = cu_cloud_bounding_radius(&c);
    cu_grid g;
    CHECK_EQ_INT(cu_cloud_voxelize(&c, 40, 2, &g, NULL), 0);
    double far = 0;
    for (int z = 0; z < g.nz; z++)
        for (int y = 0; y < g.ny; y++)
            for (int x = 0; x < g.nx; x++)
                if (g.density[cu_grid_index(&g, x, y, z)] != 0.0f) {
                    double px = g.origin[0] + (x + 0.5) * g.voxel, py = g.origin[1] + (y + 0.5) * g.voxel,
                           pz = g.origin[2] + (z + 0.5) * g.voxel;
                    double d = sqrt(px * px + py * py + pz * pz);
                    if (d > far) far = d;
                }
    CHECK_MSG(far <= R, "farthest dense centre %g beyond radius %g", far, R);
    CHECK(far > 0.8 * R); /* and the bound is not absurdly loose */
    cu_grid_free(&g);
    /* Exact for a centred ellipsoid. */
    cu_ellipsoid s = {{0, 0, 0}, {400, 250, 300}, 1, 0.2};
    cu_cloud_desc cs = make_cloud(&s, 1);
    CHECK_NEAR(cu_cloud_bounding_radius(&cs), 400.0, 1e-9);
}

TEST(cloud_model, bad_input_is_an_input_error) {
    cu_ellipsoid e = {{0, 0, 0}, {100, 0, 100}, 1.0, 0.5};
    cu_cloud_desc c = make_cloud(&e, 1);
    cu_grid g;
    cu_error err = {0};
    CHECK_EQ_INT(cu_cloud_voxelize(&c, 32, 1, &g, &err), CU_EXIT_INPUT);
    CHECK(strstr(err.msg, "radii") != NULL);
    CHECK(g.density == NULL);
    e.radii[1] = NAN;
    CHECK_EQ_INT(cu_cloud_voxelize(&c, 32, 1, &g, &err), CU_EXIT_INPUT);
    e.radii[1] = 100;
    e.center[2] = INFINITY;
    CHECK_EQ_INT(cu_cloud_voxelize(&c, 32, 1, &g, &err), CU_EXIT_INPUT);
    e.center[2] = 0;
    CHECK_EQ_INT(cu_cloud_voxelize(&c, 0, 1, &g, &err), CU_EXIT_INPUT);
    CHECK_EQ_INT(cu_cloud_voxelize(&c, CU_MAX_VOXELS + 1, 1, &g, &err), CU_EXIT_INPUT);
    CHECK_EQ_INT(cu_cloud_grid_bytes(&c, 0), 0);
    /* Extreme but valid: a micro-ellipsoid far from a big one (tiny cells stay bounded). */
    cu_ellipsoid two[2] = {{{0, 0, 0}, {1e-9, 1e-9, 1e-9}, 1, 1}, {{1e6, 0, 0}, {1, 1, 1}, 1, 1}};
    cu_cloud_desc c2 = make_cloud(two, 2);
    CHECK_EQ_INT(cu_cloud_voxelize(&c2, 16, 2, &g, &err), 0);
    cu_grid_free(&g);
}

/* The generator target: 12 ellipsoids at 100³ in ≤ 20 ms (2 threads). Timing is printed;
 * the assertion is loose (shared, noisy machine) unless CUMULUS_BENCH is set. */
TEST(cloud_model, speed_12_ellipsoids_100) {
    cu_ellipsoid e[12];
    random_ellipsoids(e, 12, 1);
    cu_cloud_desc c = make_cloud(e, 12);
    double best = 1e9;
    for (int rep = 0; rep < 5; rep++) {
        cu_grid g;
        double t0 = cu_wall_seconds();
        CHECK_EQ_INT(cu_cloud_voxelize(&c, 100, 2, &g, NULL), 0);
        double t = cu_wall_seconds() - t0;
        if (t < best) best = t;
        cu_grid_free(&g);
    }
    printf("cloud_model: 12 ellipsoids at 100^3, 2 threads: best of 5 = %.2f ms\n", best * 1e3);
    CHECK_MSG(best < (getenv("CUMULUS_BENCH") ? 0.020 : 0.5), "generator took %.1f ms", best * 1e3);
}
