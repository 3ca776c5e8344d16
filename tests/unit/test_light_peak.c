/* test_light_peak.c — the angular shape of multiple scattering toward the sun (docs/light.md §10):
 * the forward peak carried with the direct light (bake.ms_peak; cu_light_params.ms_peak,
 * ms_peak_angle) and the per-view tallies (bake.ms_phase views; cu_light_params.ms_views):
 *   - cu_phase_peak_fraction is the phase function's second Legendre moment (against a quadrature)
 *     and cu_phase_truncation's parts add up to the phase function (mass and mean cosine);
 *   - the similarity scaling keeps the absorption σ(1 − ω) and the transport extinction σ(1 − ωg);
 *     f = 0 gives the medium unchanged, f near 1 stays finite;
 *   - cu_light_compute: f = 0 (asked for with an isotropic phase function, whose peak is 0) is the
 *     same bytes as no scaling; with f > 0, `direct` stays exp(−τ) and direct + peak =
 *     exp(−(1 − ωf)·τ) in every cell (the energy the scaling moves is all there);
 *   - per-view tallies: with an isotropic phase function every view's tally is ms, bit for bit;
 *     averaged over many directions they are ms (the phase function's mean over the sphere is 1);
 *     the view looking toward the sun gets more than the one looking away;
 *   - the same bytes for 1 and 2 threads; stiff cases (g = 0.99, τ of 50 per voxel, the sun at the
 *     horizon and below) finite and >= 0; bad values refused. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "cloud_light/light.h"
#include "cloud_light/phase.h"
#include "tests/test.h"

static double quad_moment(int model, double g, int l) {
    const int n = 200000;
    double s = 0;
    for (int i = 0; i < n; i++) {
        double th = CU_PI * (i + 0.5) / n, mu = cos(th);
        double P = l == 1 ? mu : 0.5 * (3 * mu * mu - 1);
        s += 0.5 * sin(th) * CU_PI / n * cu_phase_eval_exact(model, g, mu) * P;
    }
    return s;
}

TEST(light_peak, peak_fraction_is_the_second_legendre_moment) {
    const double gs[5] = {0.2, 0.5, 0.85, 0.95, 0.99};
    const int models[2] = {CU_PHASE_HENYEY_GREENSTEIN, CU_PHASE_CORNETTE_SHANKS};
    for (int m = 0; m < 2; m++)
        for (int k = 0; k < 5; k++) {
            double f = cu_phase_peak_fraction(models[m], gs[k]), q = quad_moment(models[m], gs[k], 2);
            double g1 = cu_phase_mean_cosine(models[m], gs[k]);
            CHECK_MSG(fabs(f - fmin(q, g1)) < 2e-4, "model %d g %g: f %.6f, quadrature %.6f", models[m], gs[k], f, q);
            CHECK(f >= 0 && f <= g1);
        }
    CHECK(cu_phase_peak_fraction(CU_PHASE_HENYEY_GREENSTEIN, 0.85) == 0.85 * 0.85);
    CHECK(cu_phase_peak_fraction(CU_PHASE_ISOTROPIC, 0.85) == 0.0);
    CHECK(cu_phase_peak_fraction(CU_PHASE_HENYEY_GREENSTEIN, -0.5) == 0.0); /* a backward peak is not truncated */
    CHECK(cu_phase_peak_fraction(CU_PHASE_CORNETTE_SHANKS, 0.0) == 0.0);   /* Rayleigh: <μ> = 0 */
    /* truncation: peak + rest is the phase function */
    const double cuts[3] = {0.5, cos(20 * CU_PI / 180), 0.999};
    for (int k = 0; k < 3; k++) {
        double pc, rc, f = cu_phase_truncation(CU_PHASE_CORNETTE_SHANKS, 0.85, cuts[k], &pc, &rc);
        double g1 = cu_phase_mean_cosine(CU_PHASE_CORNETTE_SHANKS, 0.85);
        CHECK(f > 0 && f < 1);
        CHECK(pc > cuts[k] && pc <= 1.0);
        CHECK_NEAR(f * pc + (1 - f) * rc, g1, 1e-6);
    }
    double pc, rc;
    CHECK(cu_phase_truncation(CU_PHASE_ISOTROPIC, 0, 0.9, &pc, &rc) == 0.0);
    CHECK(cu_phase_truncation(CU_PHASE_CORNETTE_SHANKS, 0.85, 1.0, &pc, &rc) == 0.0);
}

TEST(light_peak, scaling_keeps_absorption_and_transport_extinction) {
    const double fs[4] = {0.1, 0.5, 0.72, 0.9};
    const double omegas[3] = {1.0, 0.9, 0.5};
    for (int i = 0; i < 4; i++)
        for (int j = 0; j < 3; j++) {
            double g1 = 0.95, s, w, g;
            cu_light_delta_m(fs[i], 0.02, omegas[j], g1, &s, &w, &g);
            CHECK_NEAR(s * (1 - w), 0.02 * (1 - omegas[j]), 1e-12);
            CHECK_NEAR(s * (1 - w * g), 0.02 * (1 - omegas[j] * g1), 1e-12);
            CHECK(s < 0.02 && g < g1 && g >= 0);
        }
    double s, w, g;
    cu_light_delta_m(0.0, 0.02, 0.9, 0.85, &s, &w, &g); /* f = 0: unchanged */
    CHECK(s == 0.02 && w == 0.9 && g == 0.85);
    double f99 = cu_phase_peak_fraction(CU_PHASE_CORNETTE_SHANKS, 0.999); /* g → 1 */
    cu_light_delta_m(f99, 0.02, 1.0, cu_phase_mean_cosine(CU_PHASE_CORNETTE_SHANKS, 0.999), &s, &w, &g);
    CHECK(isfinite(s) && s > 0 && w > 0 && w <= 1 && g >= 0 && g <= 0.999);
}

enum { N = 24 };

static cu_grid sphere(double rho) {
    cu_grid g = {.nx = N, .ny = N, .nz = N, .voxel = 20.0};
    g.density = calloc((size_t)N * N * N, sizeof(float));
    for (int z = 0; z < N; z++)
        for (int y = 0; y < N; y++)
            for (int x = 0; x < N; x++) {
                double r = sqrt((x - 11.5) * (x - 11.5) + (y - 11.5) * (y - 11.5) + (z - 11.5) * (z - 11.5));
                g.density[cu_grid_index(&g, x, y, z)] = r < 10.5 ? (float)(rho * (1.0 - 0.6 * r / 10.5)) : 0.0f;
            }
    return g;
}

static cu_light_params params(const cu_phase *ph, double beta, double peak, int threads) {
    cu_light_params p = {.sun_dir = cu_v3_make(0.4, 0.8, 0.2), .sun_visible = true, .extinction = beta, .albedo = 1.0,
                         .phase = ph, .orders = 16, .pattern_radius = 4, .ms_voxels = 12, .ms_photons = 20000,
                         .ms_flux = true, .ms_peak = peak, .threads = threads};
    return p;
}

static bool same(const float *a, const float *b, size_t n) {
    return (!a && !b) || (a && b && memcmp(a, b, n * sizeof(float)) == 0);
}

TEST(light_peak, zero_peak_is_todays_light_and_the_moved_energy_is_all_there) {
    const size_t n = (size_t)N * N * N;
    cu_grid g = sphere(1.0);
    cu_phase iso, cs;
    cu_phase_desc di = {CU_PHASE_ISOTROPIC, 0, 0}, dc = {CU_PHASE_CORNETTE_SHANKS, 0.85, 0};
    CHECK_EQ_INT(cu_phase_init(&iso, &di, NULL), 0);
    CHECK_EQ_INT(cu_phase_init(&cs, &dc, NULL), 0);
    /* isotropic: the peak is 0, so asking for it changes nothing */
    cu_light_field a, b;
    cu_light_params pa = params(&iso, 0.02, 0.0, 2), pb = params(&iso, 0.02, cu_phase_peak_fraction(iso.model, iso.g), 2);
    pb.ms_peak = 0.5; /* clamped to <μ> = 0 */
    CHECK_EQ_INT(cu_light_compute(&g, &pa, &a, NULL, NULL), 0);
    CHECK_EQ_INT(cu_light_compute(&g, &pb, &b, NULL, NULL), 0);
    CHECK(same(a.direct, b.direct, n) && same(a.ms, b.ms, n) && same(a.ms_dir, b.ms_dir, 3 * n));
    CHECK(b.ms_peak == NULL);
    cu_light_field_free(&a);
    cu_light_field_free(&b);
    /* CS 0.85 with its peak: direct unchanged, direct + peak = exp(−(1 − f)·τ) */
    double f = cu_phase_peak_fraction(cs.model, cs.g);
    pa = params(&cs, 0.02, 0.0, 2);
    pb = params(&cs, 0.02, f, 2);
    CHECK_EQ_INT(cu_light_compute(&g, &pa, &a, NULL, NULL), 0);
    CHECK_EQ_INT(cu_light_compute(&g, &pb, &b, NULL, NULL), 0);
    CHECK(same(a.direct, b.direct, n));
    CHECK(b.ms_peak != NULL);
    double worst = 0, moved = 0;
    int checked = 0;
    for (size_t i = 0; i < n; i++) {
        if (!(a.direct[i] > 1e-6f)) continue;
        double tau = -log((double)a.direct[i]);
        double want = exp(-(1 - f) * tau), got = (double)b.direct[i] + (double)b.ms_peak[i];
        worst = fmax(worst, fabs(got - want) / want);
        moved += b.ms_peak[i];
        checked++;
    }
    printf("light_peak: f %.4f, %d cells, worst |direct + peak − exp(−(1−f)τ)| / it %.2e, Σ peak %.3f\n", f, checked,
           worst, moved);
    CHECK(checked > 1000);
    CHECK_MSG(worst < 2e-5, "direct + peak off by %g", worst);
    CHECK(moved > 0);
    /* the scaled medium scatters less: the photons' fluence (orders ≥ 2 of the scaled light) is lower */
    double sa = 0, sb = 0;
    for (size_t i = 0; i < n; i++) sa += a.ms[i], sb += b.ms[i];
    CHECK(sb > 0 && sb < sa);
    CHECK(b.ms_peak_g > 0 && b.ms_peak_g < 1);
    cu_light_field_free(&a);
    cu_light_field_free(&b);
    cu_phase_fini(&iso);
    cu_phase_fini(&cs);
    free(g.density);
}

TEST(light_peak, same_bytes_for_one_and_two_threads) {
    const size_t n = (size_t)N * N * N;
    cu_grid g = sphere(1.0);
    cu_phase cs;
    cu_phase_desc dc = {CU_PHASE_CORNETTE_SHANKS, 0.85, 0};
    CHECK_EQ_INT(cu_phase_init(&cs, &dc, NULL), 0);
    double f = cu_phase_peak_fraction(cs.model, cs.g);
    const cu_v3 dirs[3] = {cu_v3_make(0, -1, 0), cu_v3_make(1, 0, 0), cu_v3_make(-0.4, 0.8, 0.2)};
    const cu_v3 eyes[3] = {cu_v3_make(240, -3000, 240), cu_v3_make(3240, 240, 240), cu_v3_make(-960, 2640, 840)};
    for (int mode = 0; mode < 4; mode++) { /* delta-M, truncation, per-view tallies, toward observers */
        cu_light_field a, b;
        cu_light_params p1 = params(&cs, 0.03, mode ? 0 : f, 1), p2 = params(&cs, 0.03, mode ? 0 : f, 2);
        if (mode == 1) p1.ms_peak_angle = p2.ms_peak_angle = 20;
        if (mode >= 2) p1.ms_views = p2.ms_views = dirs, p1.ms_view_count = p2.ms_view_count = 3;
        if (mode == 3) p1.ms_view_eyes = p2.ms_view_eyes = eyes;
        CHECK_EQ_INT(cu_light_compute(&g, &p1, &a, NULL, NULL), 0);
        CHECK_EQ_INT(cu_light_compute(&g, &p2, &b, NULL, NULL), 0);
        CHECK(same(a.direct, b.direct, n) && same(a.ms, b.ms, n) && same(a.ms_dir, b.ms_dir, 3 * n) &&
              same(a.ms_peak, b.ms_peak, n));
        CHECK(mode >= 2 || (a.ms_peak != NULL && a.ms_peak_g == b.ms_peak_g));
        if (mode >= 2) {
            size_t nc = (size_t)a.ms_view_nx * a.ms_view_ny * a.ms_view_nz;
            CHECK(a.ms_view && b.ms_view && a.ms_view_count == 3 && same(a.ms_view, b.ms_view, 3 * nc));
        }
        cu_light_field_free(&a);
        cu_light_field_free(&b);
    }
    cu_phase_fini(&cs);
    free(g.density);
}

static int bad_cells(const cu_light_field *lf, size_t n) {
    int bad = 0;
    for (size_t i = 0; i < n; i++) {
        if (!isfinite(lf->direct[i]) || lf->direct[i] < 0 || !isfinite(lf->ms[i]) || lf->ms[i] < 0) bad++;
        if (lf->ms_peak && (!isfinite(lf->ms_peak[i]) || lf->ms_peak[i] < 0)) bad++;
        if (lf->ms_dir)
            for (int k = 0; k < 3; k++)
                if (!isfinite(lf->ms_dir[(size_t)k * n + i])) bad++;
    }
    return bad;
}

TEST(light_peak, stiff_cases_stay_finite) {
    const size_t n = (size_t)N * N * N;
    cu_phase sharp, cs;
    cu_phase_desc d99 = {CU_PHASE_CORNETTE_SHANKS, 0.99, 0}, dc = {CU_PHASE_CORNETTE_SHANKS, 0.85, 0};
    CHECK_EQ_INT(cu_phase_init(&sharp, &d99, NULL), 0);
    CHECK_EQ_INT(cu_phase_init(&cs, &dc, NULL), 0);
    /* g = 0.99; τ of 50 per voxel (β·ρ·h = 50 at the centre); the sun at the horizon and below */
    const cu_phase *phases[2] = {&sharp, &cs};
    const double betas[2] = {0.02, 2.5};
    const cu_v3 suns[3] = {cu_v3_make(0.4, 0.8, 0.2), cu_v3_make(1.0, 0.0, 0.3), cu_v3_make(0.3, -0.8, 0.2)};
    cu_grid g = sphere(1.0);
    for (int a = 0; a < 2; a++)
        for (int b = 0; b < 2; b++)
            for (int s = 0; s < 3; s++)
                for (int mode = 0; mode < 4; mode++) { /* delta-M, truncation, per-view tallies, toward observers */
                    cu_light_params p = params(phases[a], betas[b], mode ? 0 : cu_phase_peak_fraction(phases[a]->model, phases[a]->g), 2);
                    if (mode == 1) p.ms_peak_angle = 20;
                    if (mode >= 2) p.ms_views = suns, p.ms_view_count = 3;
                    /* observers far off, inside the cloud, and on a corner of the ms cells */
                    const cu_v3 eyes[3] = {cu_v3_make(1200, 2640, 720), cu_v3_make(250, 230, 245), cu_v3_make(240, 240, 240)};
                    if (mode == 3) p.ms_view_eyes = eyes;
                    p.sun_dir = suns[s];
                    p.sun_visible = suns[s].y >= 0;
                    p.ambient_sky = 0.04, p.ambient_ground = 0.02;
                    cu_light_field lf;
                    CHECK_EQ_INT(cu_light_compute(&g, &p, &lf, NULL, NULL), 0);
                    CHECK_MSG(bad_cells(&lf, n) == 0, "g %g beta %g sun %d mode %d", phases[a]->g, betas[b], s, mode);
                    size_t nc = (size_t)lf.ms_view_nx * lf.ms_view_ny * lf.ms_view_nz;
                    for (size_t i = 0; lf.ms_view && i < (size_t)lf.ms_view_count * nc; i++)
                        CHECK(isfinite(lf.ms_view[i]) && lf.ms_view[i] >= 0);
                    double sum = 0;
                    for (size_t i = 0; i < n; i++) sum += lf.ms[i] + (lf.ambient ? lf.ambient[i] : 0);
                    CHECK(sum > 0);
                    cu_light_field_free(&lf);
                }
    /* refused: f outside [0, 1), an angle outside [0, 90], without photons, both ways at once */
    cu_light_params p = params(&cs, 0.02, 1.0, 1);
    cu_light_field lf;
    CHECK_EQ_INT(cu_light_compute(&g, &p, &lf, NULL, NULL), CU_EXIT_INPUT);
    p = params(&cs, 0.02, -0.1, 1);
    CHECK_EQ_INT(cu_light_compute(&g, &p, &lf, NULL, NULL), CU_EXIT_INPUT);
    p = params(&cs, 0.02, 0, 1);
    p.ms_peak_angle = 91;
    CHECK_EQ_INT(cu_light_compute(&g, &p, &lf, NULL, NULL), CU_EXIT_INPUT);
    p = params(&cs, 0.02, 0.5, 1);
    p.ms_peak_angle = 20;
    CHECK_EQ_INT(cu_light_compute(&g, &p, &lf, NULL, NULL), CU_EXIT_INPUT);
    p = params(&cs, 0.02, 0.5, 1);
    p.ms_photons = 0, p.ms_flux = false;
    CHECK_EQ_INT(cu_light_compute(&g, &p, &lf, NULL, NULL), CU_EXIT_INPUT);
    cu_phase_fini(&sharp);
    cu_phase_fini(&cs);
    free(g.density);
}

/* K directions spread over the sphere (Fibonacci), unit */
static void fibonacci(cu_v3 *d, int K) {
    for (int k = 0; k < K; k++) {
        double z = 1.0 - (2.0 * k + 1.0) / K, r = sqrt(fmax(0.0, 1.0 - z * z)), a = k * CU_PI * (3.0 - sqrt(5.0));
        d[k] = cu_v3_make(r * cos(a), z, r * sin(a));
    }
}

TEST(light_peak, view_tallies_are_the_phase_weighted_fluence) {
    cu_grid g = sphere(1.0);
    cu_phase iso, hg, cs;
    cu_phase_desc di = {CU_PHASE_ISOTROPIC, 0, 0}, dh = {CU_PHASE_HENYEY_GREENSTEIN, 0.5, 0},
                  dc = {CU_PHASE_CORNETTE_SHANKS, 0.85, 0};
    CHECK_EQ_INT(cu_phase_init(&iso, &di, NULL), 0);
    CHECK_EQ_INT(cu_phase_init(&hg, &dh, NULL), 0);
    CHECK_EQ_INT(cu_phase_init(&cs, &dc, NULL), 0);
    enum { K = CU_LIGHT_MAX_VIEWS };
    cu_v3 dirs[K];
    fibonacci(dirs, K);
    /* isotropic: every view is ms, bit for bit (on the cells the tallies live on) */
    cu_light_params p = params(&iso, 0.02, 0, 2);
    p.ms_views = dirs, p.ms_view_count = 4;
    cu_light_field lf;
    CHECK_EQ_INT(cu_light_compute(&g, &p, &lf, NULL, NULL), 0);
    const size_t n = (size_t)N * N * N;
    float *fine = malloc(n * sizeof(float));
    for (int k = 0; k < 4; k++) {
        cu_light_view_ms(&lf, k, fine);
        CHECK_MSG(same(fine, lf.ms, n), "isotropic view %d differs from ms", k);
    }
    CHECK(cu_light_view_find(&lf, dirs[2]) == 2);
    CHECK(cu_light_view_find(&lf, cu_v3_norm(cu_v3_add(dirs[0], cu_v3_make(0.2, 0, 0)))) == -1);
    cu_light_field_free(&lf);
    /* HG 0.5: the mean over K directions of the sphere is ms (within the quadrature's error) */
    p = params(&hg, 0.02, 0, 2);
    p.ms_views = dirs, p.ms_view_count = K;
    CHECK_EQ_INT(cu_light_compute(&g, &p, &lf, NULL, NULL), 0);
    double sm = 0, sv = 0;
    for (size_t i = 0; i < n; i++) sm += lf.ms[i];
    for (int k = 0; k < K; k++) {
        cu_light_view_ms(&lf, k, fine);
        for (size_t i = 0; i < n; i++) sv += fine[i] / K;
    }
    printf("light_peak: HG 0.5, %d views: mean view tally / ms = %.4f\n", K, sv / sm);
    CHECK_MSG(fabs(sv / sm - 1) < 0.03, "mean over views %g of ms", sv / sm);
    cu_light_field_free(&lf);
    /* CS 0.85, sun (0.4, 0.8, 0.2): looking toward the sun (the observer on the far side) sees far
     * more multiply scattered light than looking away from it */
    const cu_v3 two[2] = {cu_v3_norm(cu_v3_make(-0.4, -0.8, -0.2)), cu_v3_norm(cu_v3_make(0.4, 0.8, 0.2))};
    p = params(&cs, 0.02, 0, 2);
    p.ms_views = two, p.ms_view_count = 2;
    CHECK_EQ_INT(cu_light_compute(&g, &p, &lf, NULL, NULL), 0);
    double s0 = 0, s1 = 0;
    cu_light_view_ms(&lf, 0, fine);
    for (size_t i = 0; i < n; i++) s0 += fine[i];
    cu_light_view_ms(&lf, 1, fine);
    for (size_t i = 0; i < n; i++) s1 += fine[i];
    printf("light_peak: CS 0.85: toward the sun %.4g, away %.4g, isotropic ms %.4g\n", s0, s1, sm);
    CHECK(s0 > 3 * s1);
    cu_light_field_free(&lf);
    /* refused: with the peak scaling, too many views, no directions */
    p = params(&cs, 0.02, 0.5, 1);
    p.ms_views = dirs, p.ms_view_count = 2;
    CHECK_EQ_INT(cu_light_compute(&g, &p, &lf, NULL, NULL), CU_EXIT_INPUT);
    p = params(&cs, 0.02, 0, 1);
    p.ms_views = dirs, p.ms_view_count = K + 1;
    CHECK_EQ_INT(cu_light_compute(&g, &p, &lf, NULL, NULL), CU_EXIT_INPUT);
    p.ms_views = NULL, p.ms_view_count = 2;
    CHECK_EQ_INT(cu_light_compute(&g, &p, &lf, NULL, NULL), CU_EXIT_INPUT);
    free(fine);
    cu_phase_fini(&iso);
    cu_phase_fini(&hg);
    cu_phase_fini(&cs);
    free(g.density);
}

/* Observers' positions (cu_light_params.ms_view_eyes): an observer very far away along a view's
 * direction tallies what the direction alone tallies; a near one, looking toward the sun, sees the
 * cloud's cells at up to ~25° off the sunlight's direction, where the forward-peaked light is
 * dimmer: its tally is lower than the parallel one (docs/light.md §10: the view toward the sun was
 * ×1.09 of the path tracer with one direction for a perspective view from 3 km). */
TEST(light_peak, view_tallies_toward_observers) {
    cu_grid g = sphere(1.0);
    cu_phase cs;
    cu_phase_desc dc = {CU_PHASE_CORNETTE_SHANKS, 0.85, 0};
    CHECK_EQ_INT(cu_phase_init(&cs, &dc, NULL), 0);
    const size_t n = (size_t)N * N * N;
    const cu_v3 ctr = cu_v3_make(240, 240, 240);
    const cu_v3 dirs[3] = {cu_v3_norm(cu_v3_make(-0.4, -0.8, -0.2)), cu_v3_make(1, 0, 0), cu_v3_norm(cu_v3_make(0.4, 0.8, 0.2))};
    double sums[3][3]; /* [directions, far observers, near observers][view] */
    float *fine = malloc(n * sizeof(float));
    for (int mode = 0; mode < 3; mode++) {
        cu_v3 eyes[3];
        for (int k = 0; k < 3; k++) eyes[k] = cu_v3_add(ctr, cu_v3_scale(dirs[k], mode == 1 ? 1e7 : 600.0));
        cu_light_params p = params(&cs, 0.02, 0, 2);
        p.ms_views = dirs, p.ms_view_count = 3, p.ms_view_eyes = mode ? eyes : NULL;
        cu_light_field lf;
        CHECK_EQ_INT(cu_light_compute(&g, &p, &lf, NULL, NULL), 0);
        for (int k = 0; k < 3; k++) {
            cu_light_view_ms(&lf, k, fine);
            sums[mode][k] = 0;
            for (size_t i = 0; i < n; i++) sums[mode][k] += fine[i];
        }
        cu_light_field_free(&lf);
    }
    for (int k = 0; k < 3; k++) {
        printf("light_peak: view %d: direction %.5g, observer at 1e7 m %.5g, at 600 m %.5g\n", k, sums[0][k], sums[1][k],
               sums[2][k]);
        CHECK_MSG(fabs(sums[1][k] / sums[0][k] - 1) < 2e-3, "view %d: far observer %g, direction %g", k, sums[1][k], sums[0][k]);
    }
    CHECK_MSG(sums[2][0] < 0.97 * sums[0][0], "toward the sun: near observer %g, direction %g", sums[2][0], sums[0][0]);
    free(fine);
    cu_phase_fini(&cs);
    free(g.density);
}

/* The scene rules across fields (scene_check.c): each new setting names the key to blame. */
TEST(light_peak, scene_rules_name_the_key) {
    char msg[256];
    cu_bake_settings b = {.views = 32, .voxels = 100, .orders = 32, .ms_voxels = 32, .ms_photons = 100000,
                          .ms_phase = CU_MS_VIEWS};
    CHECK(cu_bake_settings_problem(&b, msg, sizeof msg) == NULL); /* the default scene's */
    b.ms_peak = CU_MS_PEAK_DELTA_M;
    CHECK_STR(cu_bake_settings_problem(&b, msg, sizeof msg), "ms_peak"); /* not both */
    b.ms_phase = CU_MS_FLUX;
    CHECK(cu_bake_settings_problem(&b, msg, sizeof msg) == NULL);
    b.ms_photons = 0, b.orders = 8;
    CHECK_STR(cu_bake_settings_problem(&b, msg, sizeof msg), "ms_phase"); /* flux needs photons */
    b.ms_phase = CU_MS_ISOTROPIC;
    CHECK_STR(cu_bake_settings_problem(&b, msg, sizeof msg), "ms_peak"); /* delta-m needs photons */
    b.ms_peak = CU_MS_PEAK_NONE, b.ms_phase = CU_MS_VIEWS;
    CHECK_STR(cu_bake_settings_problem(&b, msg, sizeof msg), "ms_phase"); /* views need photons */
    b.ms_photons = 1000, b.views = CU_BAKE_MAX_VIEW_TALLIES;
    CHECK_STR(cu_bake_settings_problem(&b, msg, sizeof msg), "views"); /* a tally per view and the under view */
    b.views = CU_BAKE_MAX_VIEW_TALLIES - 1;
    CHECK(cu_bake_settings_problem(&b, msg, sizeof msg) == NULL);
}
