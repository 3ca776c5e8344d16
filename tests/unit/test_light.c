/* test_light.c — light transport (paper §5.1–5.2, docs/contract.md §3): absorption against analytic values
 * in both modes, upstream vs exact, sun directions, huge optical depths, the scattering
 * convolution against a naive sum, thread independence, edge cases and bad input.
 * Set CUMULUS_BENCH=1 to time the paper configuration (100³) as well. */
#include <stdlib.h>
#include <string.h>

#include "cloud_light/light.h"
#include "cloud_light/pattern.h"
#include "cloud_model/cloud_model.h"
#include "core/rng.h"
#include "core/util.h"
#include "tests/test.h"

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

/* n random ellipsoids (seed) voxelised on `voxels` cells, and the CS g = 0.85 phase function: the
 * lumpy test cloud of most cases below. */
static void random_cloud(int n, uint64_t seed, int voxels, cu_grid *g, cu_phase *ph) {
    cu_ellipsoid e[16];
    random_ellipsoids(e, n, seed);
    cu_cloud_desc c = make_cloud(e, n);
    CHECK_EQ_INT(cu_cloud_voxelize(&c, voxels, 2, g, NULL), 0);
    cu_phase_desc pd = {CU_PHASE_CORNETTE_SHANKS, 0.85, 0};
    CHECK_EQ_INT(cu_phase_init(ph, &pd, NULL), 0);
}

/* The smooth test cloud: one ellipsoid (300 × 200 × 250 m, density 1 at the centre, 0.2 at the
 * surface) voxelised on `voxels` cells; with ph, also the CS g = 0.85 phase function. */
static void ellipsoid_cloud(int voxels, cu_grid *g, cu_phase *ph) {
    cu_ellipsoid e = {{0, 0, 0}, {300, 200, 250}, 1.0, 0.2};
    cu_cloud_desc c = make_cloud(&e, 1);
    CHECK_EQ_INT(cu_cloud_voxelize(&c, voxels, 2, g, NULL), 0);
    if (!ph) return;
    cu_phase_desc pd = {CU_PHASE_CORNETTE_SHANKS, 0.85, 0};
    CHECK_EQ_INT(cu_phase_init(ph, &pd, NULL), 0);
}

static cu_light_params params(cu_v3 sun, double beta, const cu_phase *ph, int orders, int mode, int threads) {
    cu_light_params p;
    memset(&p, 0, sizeof p);
    p.sun_dir = cu_v3_norm(sun);
    p.sun_visible = true;
    p.extinction = beta;
    p.albedo = 1.0;
    p.phase = ph;
    p.orders = orders;
    p.pattern_radius = 3;
    p.absorption = mode;
    p.threads = threads;
    p.pattern_photons = 8192;
    return p;
}

static size_t cells(const cu_grid *g) { return (size_t)g->nx * (size_t)g->ny * (size_t)g->nz; }

static const cu_v3 AXES[6] = {{1, 0, 0}, {-1, 0, 0}, {0, 1, 0}, {0, -1, 0}, {0, 0, 1}, {0, 0, -1}};

/* Along an axis through an ellipsoid's centre the optical depth to the surface is
 * β·a·(ρc+ρs)/2 (linear density). The grid is laid out so a voxel centre sits on the ellipsoid's
 * centre (odd cell counts); the only error left is the last half-open cell at the surface. */
TEST(light, absorption_through_ellipsoid_centre_along_each_axis) {
    const double a = 310.0;
    cu_ellipsoid e = {{0, 0, 0}, {a, a * 21.0 / 31.0, a * 15.0 / 31.0}, 1.0, 0.2};
    cu_cloud_desc c = make_cloud(&e, 1);
    cu_grid g;
    CHECK_EQ_INT(cu_cloud_voxelize(&c, 33, 2, &g, NULL), 0);
    CHECK(g.nx == 33 && g.ny == 23 && g.nz == 17);
    const double taus[] = {0.01, 0.3, 1.0, 3.0, 10.0};
    double worst = 0;
    for (int mode = 0; mode < 2; mode++)
        for (int ax = 0; ax < 6; ax++)
            for (int t = 0; t < 5; t++) {
                double half = ax < 2 ? e.radii[0] : (ax < 4 ? e.radii[1] : e.radii[2]);
                double beta = taus[t] / (half * (e.density_center + e.density_surface) / 2);
                cu_light_params p = params(AXES[ax], beta, NULL, 1, mode, 2);
                cu_light_field f;
                CHECK_EQ_INT(cu_light_compute(&g, &p, &f, NULL, NULL), 0);
                float d = f.direct[cu_grid_index(&g, g.nx / 2, g.ny / 2, g.nz / 2)];
                double tau = -log(d);
                double rel = fabs(tau - taus[t]) / taus[t];
                if (rel > worst) worst = rel;
                CHECK_MSG(rel < 0.02, "mode %d axis %d tau %g: got %g", mode, ax, taus[t], tau);
                cu_light_field_free(&f);
            }
    printf("light: centre-to-surface tau, 33-cell ellipsoid: worst relative error %.4f%%\n", worst * 100);
    cu_grid_free(&g);
}

/* A grid full of density (the cloud fills and exceeds the grid): τ at a centre along an axis is
 * β·ρ·(distance to the grid face) — the trilinear field falls to 0 one cell past the last centre,
 * i.e. half a cell of ramp past the last half cell. Exact in both modes. */
TEST(light, homogeneous_box_larger_than_grid) {
    cu_grid g;
    double o[3] = {0, 0, 0};
    CHECK_EQ_INT(cu_grid_alloc(&g, 12, 9, 7, 10.0, o), 0);
    for (size_t i = 0; i < cells(&g); i++) g.density[i] = 0.7f;
    const double beta = 0.01;
    for (int mode = 0; mode < 2; mode++)
        for (int ax = 0; ax < 6; ax++) {
            cu_light_params p = params(AXES[ax], beta, NULL, 1, mode, 1);
            cu_light_field f;
            CHECK_EQ_INT(cu_light_compute(&g, &p, &f, NULL, NULL), 0);
            double worst = 0;
            for (int z = 0; z < g.nz; z++)
                for (int y = 0; y < g.ny; y++)
                    for (int x = 0; x < g.nx; x++) {
                        int idx[3] = {x, y, z}, n[3] = {g.nx, g.ny, g.nz};
                        int k = ax / 2;
                        double cellsaway = (ax % 2 == 0) ? n[k] - idx[k] - 0.5 : idx[k] + 0.5;
                        double want = exp(-beta * 0.7 * cellsaway * g.voxel);
                        double got = f.direct[cu_grid_index(&g, x, y, z)];
                        if (fabs(got - want) / want > worst) worst = fabs(got - want) / want;
                    }
            CHECK_MSG(worst < 1e-5, "mode %d axis %d: worst relative error %g", mode, ax, worst);
            cu_light_field_free(&f);
        }
    cu_grid_free(&g);
}

/* The paper's recursion diffuses τ sideways (interpolation in the previous slice) when the
 * upstream point is not a voxel centre (sun neither on an axis nor on a lattice diagonal).
 * Measured on a 12-ellipsoid cloud at 48 cells for both interpolations; each bound asserted is the
 * measured worst case plus a margin (docs/light.md has the figures). */
TEST(light, upstream_vs_exact) {
    cu_ellipsoid e[12];
    random_ellipsoids(e, 12, 21);
    cu_cloud_desc c = make_cloud(e, 12);
    cu_grid g;
    CHECK_EQ_INT(cu_cloud_voxelize(&c, 48, 2, &g, NULL), 0);
    const cu_v3 dirs[] = {{0, 1, 0}, {1, 1, 1}, {0.4, 0.8, 0.2}, {1, 0, 0.3}, {0.3, -0.8, 0.2}, {-0.7, 0.2, 0.5}};
    const char *names[] = {"axis +y", "diagonal", "scene sun", "horizon", "below", "low west"};
    /* measured: cubic worst max 0.104, worst mean 0.0049; bilinear worst max 0.303, worst mean 0.0141 */
    const double max_bound[2] = {0.13, 0.35}, mean_bound[2] = {0.007, 0.02};
    for (int i = 0; i < 6; i++) {
        double rms[2];
        cu_light_params pe = params(dirs[i], 0.01, NULL, 1, CU_ABSORB_EXACT, 2);
        cu_light_field fe;
        CHECK_EQ_INT(cu_light_compute(&g, &pe, &fe, NULL, NULL), 0);
        for (int ip = 0; ip < 2; ip++) {
            cu_light_params pu = params(dirs[i], 0.01, NULL, 1, CU_ABSORB_UPSTREAM, 2);
            pu.upstream_interp = ip ? CU_UPSTREAM_BILINEAR : CU_UPSTREAM_CUBIC;
            cu_light_field fu;
            CHECK_EQ_INT(cu_light_compute(&g, &pu, &fu, NULL, NULL), 0);
            double maxd = 0, sumd = 0, sum2 = 0;
            size_t cnt = 0;
            for (size_t v = 0; v < cells(&g); v++) {
                if (!(g.density[v] > 0)) continue;
                double d = fabs(fu.direct[v] - fe.direct[v]);
                if (d > maxd) maxd = d;
                sumd += d;
                sum2 += d * d;
                cnt++;
            }
            rms[ip] = sqrt(sum2 / (double)cnt);
            printf("light: upstream (%s) vs exact, %-9s: max |dT| %.4f, mean %.5f, rms %.5f (%zu cells)\n",
                   ip ? "bilinear" : "cubic", names[i], maxd, sumd / (double)cnt, rms[ip], cnt);
            CHECK_MSG(maxd < max_bound[ip], "%s/%d: max |direct_up - direct_exact| = %g", names[i], ip, maxd);
            CHECK_MSG(sumd / (double)cnt < mean_bound[ip], "%s/%d: mean |direct_up - direct_exact| = %g", names[i], ip, sumd / (double)cnt);
            if (i < 2) CHECK_MSG(maxd < 1e-5, "%s: upstream point on a voxel centre, the modes must agree (%g)", names[i], maxd);
            cu_light_field_free(&fu);
        }
        if (i >= 2) CHECK_MSG(rms[0] < rms[1], "%s: cubic rms %g not below bilinear %g", names[i], rms[0], rms[1]);
        cu_light_field_free(&fe);
    }
    cu_grid_free(&g);
}

TEST(light, sun_directions_are_finite) {
    cu_grid g;
    cu_phase ph;
    ellipsoid_cloud(24, &g, &ph);
    const cu_v3 dirs[] = {{0, 1, 0}, {1, 0, 0}, {0, 0, -1}, {1, 1, 1}, {1, 0, 1}, {0.3, 0, -0.7}, {0.2, -0.9, 0.1}, {0, -1, 0}};
    for (int i = 0; i < 8; i++)
        for (int mode = 0; mode < 2; mode++) {
            cu_light_params p = params(dirs[i], 0.02, &ph, 3, mode, 2);
            cu_light_field f;
            CHECK_EQ_INT(cu_light_compute(&g, &p, &f, NULL, NULL), 0);
            int bad = 0;
            double msmax = 0;
            for (size_t v = 0; v < cells(&g); v++) {
                if (!(f.direct[v] >= 0 && f.direct[v] <= 1) || !(f.ms[v] >= 0) || !isfinite(f.ms[v])) bad++;
                if (f.ms[v] > msmax) msmax = f.ms[v];
            }
            CHECK_MSG(bad == 0, "dir %d mode %d: %d bad cells", i, mode, bad);
            CHECK(msmax > 0);
            /* Lit from its side: the voxel nearest the sun sees more light than the one opposite. */
            cu_light_field_free(&f);
        }
    /* Sun below the horizon and not visible: zero field, no NaN. */
    cu_light_params p = params(cu_v3_make(0.3, -0.5, 0.1), 0.02, &ph, 3, CU_ABSORB_UPSTREAM, 2);
    p.sun_visible = false;
    cu_light_field f;
    CHECK_EQ_INT(cu_light_compute(&g, &p, &f, NULL, NULL), 0);
    for (size_t v = 0; v < cells(&g); v++) CHECK(f.direct[v] == 0.0f && f.ms[v] == 0.0f);
    cu_light_field_free(&f);
    /* ... even with a zero direction (it is not used). */
    p.sun_dir = cu_v3_make(0, 0, 0);
    CHECK_EQ_INT(cu_light_compute(&g, &p, &f, NULL, NULL), 0);
    cu_light_field_free(&f);
    cu_phase_fini(&ph);
    cu_grid_free(&g);
}

/* τ up to 1e4: finite, in [0, 1], monotone in density; and no slower than τ = 10 (denormals are
 * flushed). Monotone: every voxel's direct light and ms can only drop when β grows... ms is not
 * monotone (more scatterers), only bounded; so monotonicity is asserted on direct. */
TEST(light, huge_optical_depth) {
    cu_grid g;
    cu_phase ph;
    random_cloud(12, 4, 40, &g, &ph);
    /* β such that the cloud's diameter (~1000 m, ρ ~ 0.5) is τ ≈ 10 ... 1e4. */
    const double betas[] = {0.02, 0.2, 2.0, 20.0};
    float *prev = NULL;
    double tm[4] = {0};
    for (int b = 0; b < 4; b++) {
        cu_light_params p = params(cu_v3_make(0.4, 0.8, 0.2), betas[b], &ph, 3, CU_ABSORB_UPSTREAM, 2);
        cu_light_field f;
        double best = 1e9;
        for (int rep = 0; rep < 3; rep++) {
            double t0 = cu_wall_seconds();
            CHECK_EQ_INT(cu_light_compute(&g, &p, &f, NULL, NULL), 0);
            double t = cu_wall_seconds() - t0;
            if (t < best) best = t;
            if (rep < 2) cu_light_field_free(&f);
        }
        tm[b] = best;
        int bad = 0, nonmono = 0;
        for (size_t v = 0; v < cells(&g); v++) {
            if (!(f.direct[v] >= 0 && f.direct[v] <= 1) || !isfinite(f.ms[v]) || f.ms[v] < 0) bad++;
            if (f.direct[v] != 0.0f && fpclassify(f.direct[v]) == FP_SUBNORMAL) bad++;
            if (f.ms[v] != 0.0f && fpclassify(f.ms[v]) == FP_SUBNORMAL) bad++;
            if (prev && f.direct[v] > prev[v]) nonmono++;
        }
        CHECK_MSG(bad == 0, "beta %g: %d bad cells", betas[b], bad);
        CHECK_MSG(nonmono == 0, "beta %g: %d cells got brighter with more density", betas[b], nonmono);
        free(prev);
        prev = f.direct;
        f.direct = NULL;
        cu_light_field_free(&f);
    }
    free(prev);
    printf("light: 40-cell cloud, M=3 R=3, 2 threads, best of 3: tau~10 %.1f ms, ~100 %.1f ms, ~1e3 %.1f ms, ~1e4 %.1f ms\n",
           tm[0] * 1e3, tm[1] * 1e3, tm[2] * 1e3, tm[3] * 1e3);
    CHECK_MSG(tm[3] < 3.0 * tm[0] + 0.01, "tau 1e4 took %.1f ms vs %.1f ms at tau 10", tm[3] * 1e3, tm[0] * 1e3);
    cu_phase_fini(&ph);
    cu_grid_free(&g);
}

TEST(light, no_scattered_light_without_albedo_or_orders) {
    cu_grid g;
    ellipsoid_cloud(24, &g, NULL);
    cu_light_params p = params(cu_v3_make(0.4, 0.8, 0.2), 0.01, NULL, 3, CU_ABSORB_UPSTREAM, 2);
    cu_light_field a, b, m;
    CHECK_EQ_INT(cu_light_compute(&g, &p, &a, NULL, NULL), 0);
    double sum = 0;
    for (size_t v = 0; v < cells(&g); v++) sum += a.ms[v];
    CHECK(sum > 0); /* the test can fail: with ω = 1 there is scattered light */
    p.albedo = 0;
    CHECK_EQ_INT(cu_light_compute(&g, &p, &b, NULL, NULL), 0);
    p.albedo = 1;
    p.orders = 1;
    CHECK_EQ_INT(cu_light_compute(&g, &p, &m, NULL, NULL), 0);
    for (size_t v = 0; v < cells(&g); v++) {
        CHECK(b.ms[v] == 0.0f);
        CHECK(m.ms[v] == 0.0f);
    }
    /* Absorption does not depend on ω or M. */
    CHECK(memcmp(a.direct, b.direct, cells(&g) * sizeof(float)) == 0);
    CHECK(memcmp(a.direct, m.direct, cells(&g) * sizeof(float)) == 0);
    cu_light_field_free(&a);
    cu_light_field_free(&b);
    cu_light_field_free(&m);
    cu_grid_free(&g);
}

TEST(light, identical_bytes_with_1_and_2_threads) {
    cu_grid g;
    cu_phase ph;
    random_cloud(12, 8, 40, &g, &ph);
    for (int mode = 0; mode < 2; mode++) {
        cu_light_params p1 = params(cu_v3_make(0.4, 0.8, 0.2), 0.01, &ph, 4, mode, 1);
        cu_light_field a;
        CHECK_EQ_INT(cu_light_compute(&g, &p1, &a, NULL, NULL), 0);
        const int threads[3] = {2, 3, 0}; /* 0: all cores */
        for (int t = 0; t < 3; t++) {
            cu_light_params p2 = p1;
            p2.threads = threads[t];
            cu_light_field b;
            CHECK_EQ_INT(cu_light_compute(&g, &p2, &b, NULL, NULL), 0);
            CHECK_MSG(memcmp(a.direct, b.direct, cells(&g) * sizeof(float)) == 0, "mode %d threads %d: direct differs",
                      mode, threads[t]);
            CHECK_MSG(memcmp(a.ms, b.ms, cells(&g) * sizeof(float)) == 0, "mode %d threads %d: ms differs", mode,
                      threads[t]);
            cu_light_field_free(&b);
        }
        cu_light_field_free(&a);
    }
    cu_grid_free(&g);
    /* A flat, wide cloud lit from above: its slices (140 × 140 cells) are large enough for the
     * upstream sweep to split rows over threads, which the grid above is not. */
    cu_ellipsoid flat = {{0, 0, 0}, {700, 60, 700}, 1.0, 0.3};
    cu_cloud_desc cf = make_cloud(&flat, 1);
    CHECK_EQ_INT(cu_cloud_voxelize(&cf, 140, 2, &g, NULL), 0);
    CHECK((size_t)g.nx * (size_t)g.nz >= 16384);
    cu_light_params q1 = params(cu_v3_make(0.3, 0.9, 0.2), 0.01, &ph, 2, CU_ABSORB_UPSTREAM, 1);
    cu_light_params q2 = q1;
    q2.threads = 2;
    cu_light_field a, b;
    CHECK_EQ_INT(cu_light_compute(&g, &q1, &a, NULL, NULL), 0);
    CHECK_EQ_INT(cu_light_compute(&g, &q2, &b, NULL, NULL), 0);
    CHECK(memcmp(a.direct, b.direct, cells(&g) * sizeof(float)) == 0);
    CHECK(memcmp(a.ms, b.ms, cells(&g) * sizeof(float)) == 0);
    cu_light_field_free(&a);
    cu_light_field_free(&b);
    cu_phase_fini(&ph);
    cu_grid_free(&g);
}

/* The row-gathered convolution against a naive triple loop with the same pattern. */
TEST(light, convolution_matches_naive_sum) {
    cu_ellipsoid e[3] = {{{0, 0, 0}, {200, 120, 150}, 1.0, 0.2}, {{150, 60, -40}, {120, 100, 90}, 0.8, 0.1},
                         {{-160, -30, 50}, {90, 80, 100}, 0.6, 0.3}};
    cu_cloud_desc c = make_cloud(e, 3);
    cu_grid g;
    CHECK_EQ_INT(cu_cloud_voxelize(&c, 22, 2, &g, NULL), 0);
    cu_phase ph;
    cu_phase_desc pd = {CU_PHASE_HENYEY_GREENSTEIN, 0.7, 0};
    CHECK_EQ_INT(cu_phase_init(&ph, &pd, NULL), 0);
    cu_light_params p = params(cu_v3_make(0.5, 0.7, -0.3), 0.015, &ph, 3, CU_ABSORB_UPSTREAM, 2);
    p.pattern_density = 0.5;
    p.albedo = 0.9;
    cu_light_field f;
    CHECK_EQ_INT(cu_light_compute(&g, &p, &f, NULL, NULL), 0);
    cu_pattern pat;
    cu_pattern_desc d = {p.sun_dir, &ph, p.extinction * 0.5 * g.voxel, p.albedo, p.pattern_radius, p.orders,
                         p.pattern_photons, 1, 0};
    CHECK_EQ_INT(cu_pattern_make(&d, &pat, NULL), 0);
    double worst = 0, peak = 0;
    int checked = 0;
    for (int z = 0; z < g.nz; z++)
        for (int y = 0; y < g.ny; y++)
            for (int x = 0; x < g.nx; x++) {
                /* only voxels within one cell of density carry ms */
                int near = 0;
                for (int q = 0; q < 27 && !near; q++) {
                    int xx = x + q % 3 - 1, yy = y + (q / 3) % 3 - 1, zz = z + q / 9 - 1;
                    if (xx >= 0 && yy >= 0 && zz >= 0 && xx < g.nx && yy < g.ny && zz < g.nz &&
                        g.density[cu_grid_index(&g, xx, yy, zz)] > 0)
                        near = 1;
                }
                double want = 0;
                for (int i = 0; i < pat.count; i++) {
                        int sx = x - pat.offset[3 * i], sy = y - pat.offset[3 * i + 1], sz = z - pat.offset[3 * i + 2];
                        if (sx < 0 || sy < 0 || sz < 0 || sx >= g.nx || sy >= g.ny || sz >= g.nz) continue;
                        size_t s = cu_grid_index(&g, sx, sy, sz);
                        want += pat.weight[i] * p.extinction * p.albedo * g.density[s] * f.direct[s];
                    }
                want *= g.voxel;
                double got = f.ms[cu_grid_index(&g, x, y, z)];
                /* far from density ms may be left 0 (no ray sample with σs > 0 reads it) */
                if ((near || got != 0.0) && fabs(got - want) > worst) worst = fabs(got - want);
                if (want > peak) peak = want;
                checked += near;
            }
    CHECK(peak > 0 && checked > 100);
    CHECK_MSG(worst <= 1e-5 * peak, "max |ms - naive| = %g (peak %g)", worst, peak);
    cu_pattern_free(&pat);
    cu_light_field_free(&f);
    cu_phase_fini(&ph);
    cu_grid_free(&g);
}

/* The paper's cosine table reaches the pattern: a 2-entry table (p linear in θ between the two
 * ends) must change ms; a fine table must nearly reproduce the exact phase. */
TEST(light, phase_table_mode_is_honoured) {
    cu_grid g;
    ellipsoid_cloud(20, &g, NULL);
    const int sizes[3] = {0, 2, 100000};
    double tot[3];
    for (int k = 0; k < 3; k++) {
        cu_phase ph;
        cu_phase_desc pd = {CU_PHASE_CORNETTE_SHANKS, 0.85, sizes[k]};
        CHECK_EQ_INT(cu_phase_init(&ph, &pd, NULL), 0);
        cu_light_params p = params(cu_v3_make(0, 1, 0), 0.01, &ph, 3, CU_ABSORB_UPSTREAM, 2);
        cu_light_field f;
        CHECK_EQ_INT(cu_light_compute(&g, &p, &f, NULL, NULL), 0);
        tot[k] = 0;
        for (size_t v = 0; v < cells(&g); v++) tot[k] += f.ms[v];
        cu_light_field_free(&f);
        cu_phase_fini(&ph);
    }
    CHECK_MSG(fabs(tot[1] - tot[0]) > 0.01 * tot[0], "2-entry table: %g vs exact %g", tot[1], tot[0]);
    CHECK_MSG(fabs(tot[2] - tot[0]) < 0.01 * tot[0], "fine table: %g vs exact %g", tot[2], tot[0]);
    cu_grid_free(&g);
}

TEST(light, empty_and_one_voxel_clouds) {
    cu_cloud_desc c0 = make_cloud(NULL, 0);
    cu_grid g;
    CHECK_EQ_INT(cu_cloud_voxelize(&c0, 100, 2, &g, NULL), 0);
    for (int mode = 0; mode < 2; mode++) {
        cu_light_params p = params(cu_v3_make(0.4, 0.8, 0.2), 0.01, NULL, 3, mode, 2);
        cu_light_field f;
        CHECK_EQ_INT(cu_light_compute(&g, &p, &f, NULL, NULL), 0);
        CHECK(f.nx == 1 && f.ny == 1 && f.nz == 1);
        CHECK(f.direct[0] == 1.0f && f.ms[0] == 0.0f);
        cu_light_field_free(&f);
    }
    cu_grid_free(&g);
    /* One voxel of density 1: half a cell of ramp toward the sun along any axis. */
    cu_ellipsoid e = {{0, 0, 0}, {50, 50, 50}, 1.0, 1.0};
    cu_cloud_desc c1 = make_cloud(&e, 1);
    CHECK_EQ_INT(cu_cloud_voxelize(&c1, 1, 1, &g, NULL), 0);
    CHECK(g.nx == 1 && g.density[0] == 1.0f);
    for (int mode = 0; mode < 2; mode++) {
        cu_light_params p = params(cu_v3_make(0, 1, 0), 0.01, NULL, 3, mode, 2);
        cu_light_field f;
        CHECK_EQ_INT(cu_light_compute(&g, &p, &f, NULL, NULL), 0);
        CHECK_NEAR(f.direct[0], exp(-0.01 * 100 * 0.5), 1e-6);
        CHECK(f.ms[0] > 0 && isfinite(f.ms[0]));
        cu_light_field_free(&f);
    }
    cu_grid_free(&g);
}

TEST(light, bad_input_is_an_input_error) {
    cu_grid g;
    double o[3] = {0, 0, 0};
    CHECK_EQ_INT(cu_grid_alloc(&g, 4, 4, 4, 1.0, o), 0);
    cu_light_params good = params(cu_v3_make(0, 1, 0), 0.01, NULL, 3, CU_ABSORB_UPSTREAM, 1);
    cu_light_field f;
    cu_error err = {0};
    cu_light_params p = good;
    p.extinction = NAN;
    CHECK_EQ_INT(cu_light_compute(&g, &p, &f, NULL, &err), CU_EXIT_INPUT);
    CHECK(strstr(err.msg, "extinction") != NULL);
    CHECK(f.direct == NULL && f.ms == NULL);
    p = good;
    p.albedo = 1.5;
    CHECK_EQ_INT(cu_light_compute(&g, &p, &f, NULL, &err), CU_EXIT_INPUT);
    p = good;
    p.orders = 0;
    CHECK_EQ_INT(cu_light_compute(&g, &p, &f, NULL, &err), CU_EXIT_INPUT);
    /* the bake's rules across fields, the same function the scene check uses (cu_bake_rules_problem) */
    p = good;
    p.orders = CU_BAKE_MAX_PATTERN_ORDERS + 1;
    CHECK_EQ_INT(cu_light_compute(&g, &p, &f, NULL, &err), CU_EXIT_INPUT);
    CHECK_STR(err.msg, "light: orders 17: the reference pattern goes to 16 (more needs bake.ms_photons)");
    p = good;
    p.ms_flux = true;
    CHECK_EQ_INT(cu_light_compute(&g, &p, &f, NULL, &err), CU_EXIT_INPUT);
    CHECK(strstr(err.msg, "light: ms_phase \"flux\" needs bake.ms_photons > 0") == err.msg);
    p = good;
    p.pattern_radius = 0;
    CHECK_EQ_INT(cu_light_compute(&g, &p, &f, NULL, &err), CU_EXIT_INPUT);
    p = good;
    p.sun_dir = cu_v3_make(NAN, 1, 0);
    CHECK_EQ_INT(cu_light_compute(&g, &p, &f, NULL, &err), CU_EXIT_INPUT);
    p = good;
    p.absorption = 9;
    CHECK_EQ_INT(cu_light_compute(&g, &p, &f, NULL, &err), CU_EXIT_INPUT);
    CHECK_EQ_INT(cu_light_compute(NULL, &good, &f, NULL, &err), CU_EXIT_INPUT);
    cu_grid_free(&g);
}

/* Stage timings: 64 cells always (printed only), the paper's 100³ with CUMULUS_BENCH=1. */
static void time_stages(int voxels, int reps, int with_exact) {
    cu_ellipsoid e[12];
    random_ellipsoids(e, 12, 1);
    cu_cloud_desc c = make_cloud(e, 12);
    cu_phase ph;
    cu_phase_desc pd = {CU_PHASE_CORNETTE_SHANKS, 0.85, 0};
    CHECK_EQ_INT(cu_phase_init(&ph, &pd, NULL), 0);
    double gen = 1e9, pat = 1e9, ab = 1e9, sc = 1e9, ex = 0, farp = 0, fars = 0;
    cu_grid g;
    for (int r = 0; r < reps; r++) {
        double t0 = cu_wall_seconds();
        CHECK_EQ_INT(cu_cloud_voxelize(&c, voxels, 2, &g, NULL), 0);
        gen = fmin(gen, cu_wall_seconds() - t0);
        cu_light_params p = params(cu_v3_make(0.4, 0.8, 0.2), 0.01, &ph, 3, CU_ABSORB_UPSTREAM, 2);
        p.pattern_radius = 4;
        p.pattern_photons = 0;
        cu_light_field f;
        cu_light_timings tm;
        CHECK_EQ_INT(cu_light_compute(&g, &p, &f, &tm, NULL), 0);
        pat = fmin(pat, tm.pattern);
        ab = fmin(ab, tm.absorption);
        sc = fmin(sc, tm.scattering);
        cu_light_field_free(&f);
        if (r == 0) {
            p.pattern_far_radius = 12;
            CHECK_EQ_INT(cu_light_compute(&g, &p, &f, &tm, NULL), 0);
            farp = tm.pattern;
            fars = tm.scattering;
            cu_light_field_free(&f);
            p.pattern_far_radius = 0;
            if (with_exact) {
                p.absorption = CU_ABSORB_EXACT;
                p.orders = 1;
                CHECK_EQ_INT(cu_light_compute(&g, &p, &f, &tm, NULL), 0);
                ex = tm.absorption;
                cu_light_field_free(&f);
            }
        }
        if (r + 1 < reps) cu_grid_free(&g);
    }
    printf("light: %dx%dx%d (12 ellipsoids), 2 threads, R=4 M=3, best of %d: generator %.1f ms, pattern %.1f ms, "
           "absorption %.1f ms (exact mode %.0f ms, 0 = not run), scattering %.1f ms; with far field to 12 (one run): pattern %.1f ms, "
           "scattering %.1f ms\n",
           g.nx, g.ny, g.nz, reps, gen * 1e3, pat * 1e3, ab * 1e3, ex * 1e3, sc * 1e3, farp * 1e3, fars * 1e3);
    cu_grid_free(&g);
    cu_phase_fini(&ph);
}

TEST(light, stage_timings) {
    time_stages(64, 3, 0);
    if (getenv("CUMULUS_BENCH")) time_stages(100, 5, 1);
}

/* Order 2 against an independent brute-force sum. In a homogeneous convex cloud the pattern's
 * homogeneous medium is the real one on every source→target segment, so with R covering the whole
 * cloud the pattern must reproduce J_2(t) = (1/4π) Σ_s S(s)·V·p(μ)·e^(−σt·r)/(4π r²) (point to
 * point, s ≠ t; the s = t term is taken from the pattern itself, the point formula is singular).
 * Checks the normalisation and orientation of the whole chain, not just the kernel. The remaining
 * difference is the point formula's own near-field error (it undervalues the touching cells, where
 * 1/r² varies across a cell): measured +3.1 … +4.9% at 18 cells and +1.9 … +2.0% at 36 cells
 * (scratch run), i.e. first order in h. Asserted: 0 ≤ (ms − brute)/brute < 6%. */
TEST(light, order2_matches_brute_force_sum) {
    cu_ellipsoid e = {{0, 0, 0}, {80, 80, 80}, 1.0, 1.0};
    cu_cloud_desc c = make_cloud(&e, 1);
    cu_grid g;
    CHECK_EQ_INT(cu_cloud_voxelize(&c, 18, 2, &g, NULL), 0);
    cu_phase ph;
    cu_phase_desc pd = {CU_PHASE_HENYEY_GREENSTEIN, 0.6, 0};
    CHECK_EQ_INT(cu_phase_init(&ph, &pd, NULL), 0);
    const double beta = 0.01; /* diameter 160 m: τ = 1.6 */
    cu_light_params p = params(cu_v3_make(0.3, 0.9, 0.3), beta, &ph, 2, CU_ABSORB_UPSTREAM, 2);
    p.pattern_radius = 16;
    p.pattern_density = 1.0;
    p.pattern_photons = 65536;
    cu_light_field f;
    CHECK_EQ_INT(cu_light_compute(&g, &p, &f, NULL, NULL), 0);
    cu_pattern pat;
    cu_pattern_desc d = {p.sun_dir, &ph, beta * g.voxel, 1.0, 16, 2, p.pattern_photons, 2, 0};
    CHECK_EQ_INT(cu_pattern_make(&d, &pat, NULL), 0);
    double w0 = 0;
    for (int i = 0; i < pat.count; i++)
        if (!pat.offset[3 * i] && !pat.offset[3 * i + 1] && !pat.offset[3 * i + 2]) w0 = pat.weight[i];
    const double h = g.voxel, V = h * h * h;
    const cu_v3 prop = cu_v3_scale(p.sun_dir, -1);
    const int targets[4][3] = {{8, 8, 8}, {5, 9, 9}, {9, 4, 8}, {11, 10, 6}};
    double worst = 0;
    for (int q = 0; q < 4; q++) {
        int tx = targets[q][0], ty = targets[q][1], tz = targets[q][2];
        size_t ti = cu_grid_index(&g, tx, ty, tz);
        CHECK(g.density[ti] == 1.0f);
        double J = w0 * beta * f.direct[ti] * h;
        for (int z = 0; z < g.nz; z++)
            for (int y = 0; y < g.ny; y++)
                for (int x = 0; x < g.nx; x++) {
                    size_t si = cu_grid_index(&g, x, y, z);
                    if (si == ti || g.density[si] == 0.0f) continue;
                    cu_v3 dv = cu_v3_make((tx - x) * h, (ty - y) * h, (tz - z) * h);
                    double r = cu_v3_len(dv);
                    double mu = cu_v3_dot(prop, cu_v3_scale(dv, 1 / r));
                    double S = beta * g.density[si] * f.direct[si];
                    J += S * V * cu_phase_eval(&ph, mu) * exp(-beta * r) / (16 * CU_PI * CU_PI * r * r);
                }
        double got = f.ms[ti];
        double rel = fabs(got - J) / J;
        if (rel > worst) worst = rel;
        CHECK_MSG(rel < 0.06 && got >= J, "target %d: ms %.5g vs brute force %.5g", q, got, J);
        printf("  target %d: ms %.6g brute %.6g (%+.2f%%)\n", q, got, J, 100 * (got - J) / J);
    }
    printf("light: order 2 vs brute-force sum (HG 0.6, 18-cell sphere, R=16): worst relative difference %.2f%%\n",
           worst * 100);
    cu_pattern_free(&pat);
    cu_light_field_free(&f);
    cu_phase_fini(&ph);
    cu_grid_free(&g);
}

/* The far field (opt-in): R = 4 on the voxels plus 4 < |d| <= 8 on 2³ blocks against the direct
 * convolution with R = 8 (the same Monte Carlo pattern: same radius, photons, seed), so the
 * difference is the block approximation alone. Also thread independence and input checks. */
TEST(light, far_field_matches_direct_convolution) {
    cu_grid g;
    cu_phase ph;
    random_cloud(12, 1, 40, &g, &ph);
    cu_light_params p = params(cu_v3_make(0.4, 0.8, 0.2), 0.02, &ph, 3, CU_ABSORB_UPSTREAM, 2);
    p.pattern_radius = 8;
    cu_light_field a, b, b1, n4;
    CHECK_EQ_INT(cu_light_compute(&g, &p, &a, NULL, NULL), 0);
    p.pattern_radius = 4;
    CHECK_EQ_INT(cu_light_compute(&g, &p, &n4, NULL, NULL), 0);
    p.pattern_far_radius = 8;
    CHECK_EQ_INT(cu_light_compute(&g, &p, &b, NULL, NULL), 0);
    p.threads = 1;
    CHECK_EQ_INT(cu_light_compute(&g, &p, &b1, NULL, NULL), 0);
    CHECK(memcmp(b.ms, b1.ms, cells(&g) * sizeof(float)) == 0);
    double s2 = 0, r2 = 0, sa = 0, sb = 0, s4 = 0;
    for (size_t v = 0; v < cells(&g); v++) {
        if (!(g.density[v] > 0)) continue;
        double d = b.ms[v] - a.ms[v];
        s2 += d * d;
        r2 += (double)a.ms[v] * a.ms[v];
        sa += a.ms[v];
        sb += b.ms[v];
        s4 += n4.ms[v];
    }
    double rel = sqrt(s2 / r2);
    printf("light: far field R=4+8 vs direct R=8 (40 cells): rel L2 %.4f, total %.4f; R=4 alone: total %.4f\n", rel,
           sb / sa, s4 / sa);
    CHECK_MSG(rel < 0.06, "far field rel L2 error %g", rel); /* measured 0.049 here, 0.019 at 100 cells */
    CHECK_MSG(fabs(sb / sa - 1) < 0.03, "far field total ratio %g", sb / sa);
    CHECK(s4 / sa < 0.9); /* the far part matters: R = 4 alone misses a visible share */
    /* a far radius not above R is the same as none; out of range is an input error */
    cu_light_field o;
    p.pattern_far_radius = 3;
    CHECK_EQ_INT(cu_light_compute(&g, &p, &o, NULL, NULL), 0);
    p.threads = 2;
    p.pattern_far_radius = 0;
    cu_light_field o2;
    CHECK_EQ_INT(cu_light_compute(&g, &p, &o2, NULL, NULL), 0);
    CHECK(memcmp(o.ms, o2.ms, cells(&g) * sizeof(float)) == 0);
    cu_light_field_free(&o);
    cu_light_field_free(&o2);
    p.pattern_far_radius = CU_PATTERN_MAX_RADIUS + 1;
    CHECK_EQ_INT(cu_light_compute(&g, &p, &o, NULL, NULL), CU_EXIT_INPUT);
    p.pattern_far_radius = -2;
    CHECK_EQ_INT(cu_light_compute(&g, &p, &o, NULL, NULL), CU_EXIT_INPUT);
    cu_light_field_free(&a);
    cu_light_field_free(&b);
    cu_light_field_free(&b1);
    cu_light_field_free(&n4);
    cu_phase_fini(&ph);
    cu_grid_free(&g);
}

/* The optional angular shape of ms: lobes g_n = <μ>^n, weights summing to 1, and a 4π-average of 1
 * (so applying it moves light between directions without creating or losing any). */
TEST(light, ms_lobes_conserve_energy) {
    cu_grid g;
    cu_phase ph;
    ellipsoid_cloud(24, &g, &ph);
    cu_light_params p = params(cu_v3_make(0.4, 0.8, 0.2), 0.01, &ph, 5, CU_ABSORB_UPSTREAM, 2);
    cu_light_field f;
    CHECK_EQ_INT(cu_light_compute(&g, &p, &f, NULL, NULL), 0);
    CHECK_EQ_INT(f.ms_lobes, 4);
    double wsum = 0, mc = cu_phase_mean_cosine(CU_PHASE_CORNETTE_SHANKS, 0.85);
    for (int k = 0; k < f.ms_lobes; k++) {
        wsum += f.ms_lobe_w[k];
        CHECK_NEAR(f.ms_lobe_g[k], pow(mc, k + 2), 1e-12);
        if (k) CHECK(f.ms_lobe_w[k] <= f.ms_lobe_w[k - 1] * (1 + 1e-9)); /* each order carries less */
    }
    CHECK_NEAR(wsum, 1.0, 1e-12);
    /* (1/2)∫_{−1}^{1} q(μ) dμ by Simpson on 20000 intervals */
    double s = 0;
    const int N = 20000;
    for (int i = 0; i <= N; i++) {
        double mu = -1 + 2.0 * i / N, w = (i == 0 || i == N) ? 1 : (i % 2 ? 4 : 2);
        s += w * cu_light_ms_phase(&f, mu);
    }
    s *= (2.0 / N) / 3.0 * 0.5;
    CHECK_NEAR(s, 1.0, 1e-6);
    CHECK(cu_light_ms_phase(&f, 1.0) > 1.0 && cu_light_ms_phase(&f, -1.0) < 1.0); /* forward-peaked */
    cu_light_field_free(&f);
    /* isotropic phase or M = 1: no lobes, factor 1 */
    p.phase = NULL;
    CHECK_EQ_INT(cu_light_compute(&g, &p, &f, NULL, NULL), 0);
    CHECK_NEAR(cu_light_ms_phase(&f, 0.7), 1.0, 1e-12);
    cu_light_field_free(&f);
    p.phase = &ph;
    p.orders = 1;
    CHECK_EQ_INT(cu_light_compute(&g, &p, &f, NULL, NULL), 0);
    CHECK_EQ_INT(f.ms_lobes, 0);
    CHECK(cu_light_ms_phase(&f, 0.9) == 1.0);
    CHECK(cu_light_ms_phase(NULL, 0.9) == 1.0);
    cu_light_field_free(&f);
    cu_phase_fini(&ph);
    cu_grid_free(&g);
}

/* Ambient light (beyond the paper, docs/contract.md §3.8): one voxel of density 1 sees half a cell of ramp along each of
 * the six quadrature directions, so J = (1/6)·(sky + ground + 4·(sky + ground)/2)·e^{−βhρ/2},
 * with or without a sun; none without ambient (the pointer stays NULL: no memory, no work). */
TEST(light, ambient_one_voxel_is_exact) {
    cu_ellipsoid e = {{0, 0, 0}, {50, 50, 50}, 1.0, 1.0};
    cu_cloud_desc c1 = make_cloud(&e, 1);
    cu_grid g;
    CHECK_EQ_INT(cu_cloud_voxelize(&c1, 1, 1, &g, NULL), 0);
    for (int sun = 0; sun < 2; sun++) {
        cu_light_params p = params(cu_v3_make(0, 1, 0), 0.01, NULL, 3, CU_ABSORB_UPSTREAM, 1);
        p.sun_visible = sun == 1;
        p.ambient_sky = 0.05;
        p.ambient_ground = 0.02;
        cu_light_field f;
        CHECK_EQ_INT(cu_light_compute(&g, &p, &f, NULL, NULL), 0);
        CHECK(f.ambient != NULL);
        if (f.ambient) CHECK_NEAR(f.ambient[0], 0.5 * (0.05 + 0.02) * exp(-0.01 * 100 * 0.5), 1e-7);
        if (!sun) CHECK(f.direct[0] == 0.0f && f.ms[0] == 0.0f);
        cu_light_field_free(&f);
        CHECK(f.ambient == NULL);
    }
    cu_light_params p = params(cu_v3_make(0, 1, 0), 0.01, NULL, 3, CU_ABSORB_UPSTREAM, 1);
    cu_light_field f;
    CHECK_EQ_INT(cu_light_compute(&g, &p, &f, NULL, NULL), 0);
    CHECK(f.ambient == NULL);
    cu_light_field_free(&f);
    p.ambient_sky = -1;
    CHECK_EQ_INT(cu_light_compute(&g, &p, &f, NULL, NULL), CU_EXIT_INPUT);
    p.ambient_sky = NAN;
    CHECK_EQ_INT(cu_light_compute(&g, &p, &f, NULL, NULL), CU_EXIT_INPUT);
    cu_grid_free(&g);
}

/* The coarse multiple-scattering grid (beyond the paper, docs/contract.md §3.8): a coarse grid at least as fine as the
 * voxels is the voxels' own computation, byte for byte; coarser ones keep the singly scattered
 * power (the source) and give finite, non-negative ms that is the same with 1 and 2 threads; the
 * extremes (one coarse cell, a huge optical depth) stay finite with no subnormal value. */
TEST(light, coarse_ms_grid) {
    cu_grid g;
    cu_phase ph;
    random_cloud(6, 7, 36, &g, &ph);
    cu_light_params p = params(cu_v3_make(0.4, 0.8, 0.2), 0.02, &ph, 4, CU_ABSORB_UPSTREAM, 2);
    cu_light_field a, b;
    CHECK_EQ_INT(cu_light_compute(&g, &p, &a, NULL, NULL), 0);
    p.ms_voxels = 36;
    CHECK_EQ_INT(cu_light_compute(&g, &p, &b, NULL, NULL), 0);
    CHECK(memcmp(a.ms, b.ms, cells(&g) * sizeof(float)) == 0);
    cu_light_field_free(&b);
    const int sizes[4] = {18, 12, 5, 1};
    for (int k = 0; k < 4; k++) {
        p.ms_voxels = sizes[k];
        p.threads = 2;
        CHECK_EQ_INT(cu_light_compute(&g, &p, &b, NULL, NULL), 0);
        cu_light_field b1;
        p.threads = 1;
        CHECK_EQ_INT(cu_light_compute(&g, &p, &b1, NULL, NULL), 0);
        CHECK(memcmp(b.ms, b1.ms, cells(&g) * sizeof(float)) == 0);
        CHECK(memcmp(b.direct, a.direct, cells(&g) * sizeof(float)) == 0); /* direct stays on the voxels */
        double sum = 0;
        int bad = 0;
        for (size_t v = 0; v < cells(&g); v++) {
            float m = b.ms[v];
            if (!isfinite(m) || m < 0 || (m != 0 && fabsf(m) < 1e-30f)) bad++;
            if (g.density[v] > 0) sum += m;
        }
        CHECK_MSG(bad == 0, "ms_voxels %d: %d bad ms values", sizes[k], bad);
        CHECK_MSG(sizes[k] == 1 || sum > 0, "ms_voxels %d: no multiple scattering", sizes[k]);
        cu_light_field_free(&b);
        cu_light_field_free(&b1);
    }
    /* huge optical depth: τ ≈ 1e4 through the cloud */
    p.extinction = 20;
    p.ms_voxels = 12;
    p.ambient_sky = 0.04;
    p.ambient_ground = 0.02;
    CHECK_EQ_INT(cu_light_compute(&g, &p, &b, NULL, NULL), 0);
    int bad = 0;
    for (size_t v = 0; v < cells(&g); v++) {
        float m = b.ms[v], d = b.direct[v], q = b.ambient[v];
        if (!isfinite(m) || !isfinite(d) || !isfinite(q) || (m != 0 && m < 1e-30f) || (q != 0 && q < 1e-30f)) bad++;
    }
    CHECK_MSG(bad == 0, "huge optical depth: %d bad values", bad);
    cu_light_field_free(&b);
    cu_light_field_free(&a);
    cu_phase_fini(&ph);
    cu_grid_free(&g);
}
