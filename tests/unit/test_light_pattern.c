/* test_light_pattern.c — the reference pattern of multiple scattering (paper §5.2, docs/contract.md §3.4):
 * energy is never created, thin- and thick-medium limits, forward scattering, determinism. */
#include <stdlib.h>
#include <string.h>

#include "cloud_light/pattern.h"
#include "tests/test.h"

static cu_pattern make(cu_v3 sun, const cu_phase *ph, double sigma_h, double albedo, int R, int M, int photons,
                       int threads) {
    cu_pattern p;
    cu_pattern_desc d = {sun, ph, sigma_h, albedo, R, M, photons, threads, 0};
    cu_error err = {0};
    cu_status st = cu_pattern_make(&d, &p, &err);
    CHECK_MSG(st == 0, "pattern: %s", err.msg);
    return p;
}

/* Per order j, Σ_d F_j(d) ≤ ω·Σ_d F_(j−1)(d) ≤ 1 (to rounding, 1e-9): each further flight carries at most what the
 * previous one delivered. Many σ̄h, g, R, M, ω. */
TEST(light_pattern, energy_is_never_created) {
    const double sh[] = {1e-4, 0.01, 0.1, 1.0, 10.0, 1e3};
    const double gs[] = {-0.5, 0.0, 0.85, 0.95};
    const int Rs[] = {1, 2, 4, 6};
    const int Ms[] = {2, 3, 6};
    const double albedo[] = {1.0, 0.7};
    double most = 0;
    int n = 0;
    for (int a = 0; a < 6; a++)
        for (int b = 0; b < 4; b++)
            for (int c = 0; c < 4; c++)
                for (int m = 0; m < 3; m++) {
                    cu_phase ph;
                    cu_phase_desc pd = {CU_PHASE_CORNETTE_SHANKS, gs[b], 0};
                    CHECK_EQ_INT(cu_phase_init(&ph, &pd, NULL), 0);
                    double w = albedo[(a + b + c + m) % 2];
                    cu_pattern p = make(cu_v3_make(0.4, 0.8, 0.2), &ph, sh[a], w, Rs[c], Ms[m], 2048, 2);
                    double prev = 1.0;
                    for (int j = 1; j < Ms[m]; j++) {
                        double s = cu_pattern_order_sum(&p, j);
                        CHECK_MSG(s >= 0 && s <= 1.0 + 1e-9, "sh %g g %g R %d M %d order %d: sum %.6f", sh[a], gs[b], Rs[c],
                                  Ms[m], j, s);
                        double bound = (j == 1 ? 1.0 : w) * prev;
                        CHECK_MSG(s <= bound * (1 + 1e-9), "sh %g g %g R %d M %d order %d: %.6f > %.6f", sh[a], gs[b], Rs[c],
                                  Ms[m], j, s, bound);
                        if (s > most) most = s;
                        prev = s;
                    }
                    for (int i = 0; i < p.count; i++) CHECK(p.weight[i] >= 0 && isfinite(p.weight[i]));
                    cu_pattern_free(&p);
                    cu_phase_fini(&ph);
                    n++;
                }
    printf("light_pattern: %d patterns, largest per-order transfer sum %.6f\n", n, most);
    CHECK(most > 0.9); /* the thick cases do reach ~1: the bound is tight, not vacuous */
}

/* Optically thick voxels: almost all scattered light collides again in the source voxel, and
 * with ω = 1 every order delivers nearly everything. */
TEST(light_pattern, thick_limit) {
    cu_pattern p = make(cu_v3_make(0, 1, 0), NULL, 1e3, 1.0, 2, 4, 4096, 2);
    int centre = -1;
    for (int i = 0; i < p.count; i++)
        if (p.offset[3 * i] == 0 && p.offset[3 * i + 1] == 0 && p.offset[3 * i + 2] == 0) centre = i;
    CHECK(centre >= 0);
    CHECK_MSG(p.frac[centre] > 0.99, "F_1(0) = %g", p.frac[centre]);
    for (int j = 1; j < 4; j++) CHECK_NEAR(cu_pattern_order_sum(&p, j), 1.0, 1e-3);
    cu_pattern_free(&p);
}

/* Optically thin voxels, isotropic phase, a neighbour 3 cells away along x: the point-to-point
 * estimate F_1(d) ≈ σ̄·e^(−σ̄|d|)/(4π|d|²) (cell volume 1) — within the Monte Carlo noise and the
 * finite size of the cells (10%). */
TEST(light_pattern, thin_limit_matches_point_formula) {
    const double sh = 0.01;
    cu_pattern p = make(cu_v3_make(0, 1, 0), NULL, sh, 1.0, 4, 2, 1 << 17, 2);
    const int targets[3][3] = {{3, 0, 0}, {0, 0, -3}, {2, 2, 1}};
    for (int t = 0; t < 3; t++) {
        int i = -1;
        for (int k = 0; k < p.count; k++)
            if (p.offset[3 * k] == targets[t][0] && p.offset[3 * k + 1] == targets[t][1] &&
                p.offset[3 * k + 2] == targets[t][2])
                i = k;
        CHECK(i >= 0);
        double r = sqrt((double)(targets[t][0] * targets[t][0] + targets[t][1] * targets[t][1] +
                                 targets[t][2] * targets[t][2]));
        double want = sh * exp(-sh * r) / (4 * CU_PI * r * r);
        CHECK_MSG(fabs(p.frac[i] - want) < 0.1 * want, "offset %d: F_1 %.4g vs point formula %.4g", t, p.frac[i], want);
    }
    cu_pattern_free(&p);
}

/* Sunlight travels along −L: a forward-peaked phase sends more to the cells downstream
 * (dy < 0 for a sun at +y) than upstream; an isotropic one does not prefer either side. */
TEST(light_pattern, forward_scattering_goes_downstream) {
    cu_phase ph;
    cu_phase_desc pd = {CU_PHASE_CORNETTE_SHANKS, 0.85, 0};
    CHECK_EQ_INT(cu_phase_init(&ph, &pd, NULL), 0);
    for (int k = 0; k < 2; k++) {
        cu_pattern p = make(cu_v3_make(0, 1, 0), k ? &ph : NULL, 0.2, 1.0, 3, 2, 16384, 2);
        double down = 0, up = 0, east = 0, west = 0;
        for (int i = 0; i < p.count; i++) {
            if (p.offset[3 * i + 1] < 0) down += p.frac[i];
            if (p.offset[3 * i + 1] > 0) up += p.frac[i];
            if (p.offset[3 * i] > 0) east += p.frac[i];
            if (p.offset[3 * i] < 0) west += p.frac[i];
        }
        if (k)
            CHECK_MSG(down > 3 * up, "g = 0.85: downstream %g vs upstream %g", down, up);
        else
            CHECK_MSG(fabs(down - up) < 0.05 * (down + up), "isotropic: downstream %g vs upstream %g", down, up);
        CHECK_MSG(fabs(east - west) < 0.05 * (east + west), "sideways asymmetry %g vs %g", east, west);
        cu_pattern_free(&p);
    }
    cu_phase_fini(&ph);
}

TEST(light_pattern, identical_with_1_and_2_threads) {
    cu_phase ph;
    cu_phase_desc pd = {CU_PHASE_HENYEY_GREENSTEIN, 0.6, 0};
    CHECK_EQ_INT(cu_phase_init(&ph, &pd, NULL), 0);
    cu_pattern a = make(cu_v3_make(0.3, 0.9, -0.2), &ph, 0.3, 0.95, 4, 5, 5000, 1);
    cu_pattern b = make(cu_v3_make(0.3, 0.9, -0.2), &ph, 0.3, 0.95, 4, 5, 5000, 2);
    CHECK(a.count == b.count);
    CHECK(memcmp(a.frac, b.frac, (size_t)a.count * 4 * sizeof(double)) == 0);
    CHECK(memcmp(a.weight, b.weight, (size_t)a.count * sizeof(float)) == 0);
    cu_pattern_free(&a);
    cu_pattern_free(&b);
    cu_phase_fini(&ph);
}

/* A zero-thickness medium gives the finite limit of the weights, not a division by zero. */
TEST(light_pattern, vanishing_medium_has_finite_weights) {
    cu_pattern p = make(cu_v3_make(0, 1, 0), NULL, 0.0, 1.0, 2, 3, 1024, 1);
    double wsum = 0;
    for (int i = 0; i < p.count; i++) {
        CHECK(isfinite(p.weight[i]) && p.weight[i] >= 0);
        wsum += p.weight[i];
    }
    CHECK(wsum > 0 && wsum < 10);
    cu_pattern_free(&p);
}

TEST(light_pattern, bad_input_is_an_input_error) {
    cu_pattern p;
    cu_error err = {0};
    cu_pattern_desc d = {cu_v3_make(0, 1, 0), NULL, 0.1, 1.0, 4, 3, 0, 1, 0};
    cu_pattern_desc b = d;
    b.radius = 0;
    CHECK_EQ_INT(cu_pattern_make(&b, &p, &err), CU_EXIT_INPUT);
    b = d;
    b.radius = CU_PATTERN_MAX_RADIUS + 1;
    CHECK_EQ_INT(cu_pattern_make(&b, &p, &err), CU_EXIT_INPUT);
    b = d;
    b.orders = 1;
    CHECK_EQ_INT(cu_pattern_make(&b, &p, &err), CU_EXIT_INPUT);
    b = d;
    b.sigma_h = NAN;
    CHECK_EQ_INT(cu_pattern_make(&b, &p, &err), CU_EXIT_INPUT);
    b = d;
    b.albedo = -0.1;
    CHECK_EQ_INT(cu_pattern_make(&b, &p, &err), CU_EXIT_INPUT);
    b = d;
    b.sun_dir = cu_v3_make(0, 0, 0);
    CHECK_EQ_INT(cu_pattern_make(&b, &p, &err), CU_EXIT_INPUT);
    CHECK(p.frac == NULL && p.weight == NULL);
}

/* A coarse cosine table integrates to more than 1 (181 entries at g = 0.99: +23%); the pattern
 * renormalises it, so even then no order carries more than the one before. */
TEST(light_pattern, coarse_phase_table_creates_no_energy) {
    cu_phase ph;
    cu_phase_desc pd = {CU_PHASE_CORNETTE_SHANKS, 0.99, 181};
    CHECK_EQ_INT(cu_phase_init(&ph, &pd, NULL), 0);
    double ne = 0;
    cu_phase_table_error(&ph, NULL, &ne);
    CHECK(ne > 0.1); /* the table really is off */
    cu_pattern p = make(cu_v3_make(0, 1, 0), &ph, 50.0, 1.0, 2, 4, 4096, 2);
    double prev = 1.0;
    for (int j = 1; j < 4; j++) {
        double s = cu_pattern_order_sum(&p, j);
        /* the table ratio is unbiased only on average: allow the Monte Carlo's 1% */
        CHECK_MSG(s <= prev * 1.01, "order %d: %.5f after %.5f", j, s, prev);
        prev = s;
    }
    cu_pattern_free(&p);
    cu_phase_fini(&ph);
}
