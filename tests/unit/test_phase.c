/* test_phase.c — phase functions: normalisation, mean cosine, sampling, table error (docs/contract.md §3.3, §3.5). */
#include "cloud_light/phase.h"
#include "tests/test.h"

static const double G[] = {-0.9, 0.0, 0.5, 0.85, 0.95, 0.99};

TEST(phase, integrates_to_one_and_mean_cosine) {
    for (int m = 0; m < 3; m++)
        for (int k = 0; k < 6; k++) {
            double mc;
            double n = cu_phase_integrate(m, G[k], 1e-8, &mc);
            CHECK_MSG(fabs(n - 1.0) < 1e-4, "model %d g %g: integral %.8f", m, G[k], n);
            double expect = cu_phase_mean_cosine(m, m == CU_PHASE_ISOTROPIC ? 0.0 : G[k]);
            CHECK_MSG(fabs(mc - (m == CU_PHASE_ISOTROPIC ? 0.0 : expect)) < 1e-4, "model %d g %g: <mu> %.6f vs %.6f", m,
                      G[k], mc, expect);
        }
}

TEST(phase, stiff_g_is_finite) {
    const double gs[] = {-0.999, 0.999, 0.9999};
    for (int k = 0; k < 3; k++)
        for (int i = 0; i <= 100; i++) {
            double p = cu_phase_eval_exact(CU_PHASE_CORNETTE_SHANKS, gs[k], -1.0 + 0.02 * i);
            CHECK(isfinite(p) && p > 0);
        }
}

TEST(phase, sampling_matches_mean_cosine) {
    for (int m = 0; m < 3; m++)
        for (int k = 0; k < 6; k++) {
            cu_rng r = cu_rng_seed(7, (uint64_t)(m * 10 + k));
            double sum = 0, sum2 = 0;
            int n = 200000;
            for (int i = 0; i < n; i++) {
                double mu = cu_phase_sample_mu(m, G[k], &r);
                sum += mu;
                sum2 += mu * mu;
            }
            double mean = sum / n, var = sum2 / n - mean * mean;
            double se = sqrt(var / n);
            double expect = m == CU_PHASE_ISOTROPIC ? 0.0 : cu_phase_mean_cosine(m, G[k]);
            CHECK_MSG(fabs(mean - expect) < 4 * se + 1e-6, "model %d g %g: sampled <mu> %.5f vs %.5f (se %.2g)", m, G[k], mean,
                      expect, se);
        }
}

TEST(phase, sample_direction_is_unit) {
    cu_phase p;
    cu_phase_desc d = {CU_PHASE_CORNETTE_SHANKS, 0.85, 0};
    CHECK_EQ_INT(cu_phase_init(&p, &d, NULL), 0);
    cu_rng r = cu_rng_seed(1, 1);
    cu_v3 in = cu_v3_norm(cu_v3_make(0.3, -0.8, 0.2));
    double sum = 0;
    for (int i = 0; i < 100000; i++) {
        cu_v3 o = cu_phase_sample(&p, in, &r);
        CHECK_NEAR(cu_v3_len(o), 1.0, 1e-9);
        sum += cu_v3_dot(o, in);
    }
    CHECK_NEAR(sum / 100000, cu_phase_mean_cosine(CU_PHASE_CORNETTE_SHANKS, 0.85), 0.005);
    cu_phase_fini(&p);
}

TEST(phase, one_degree_table_is_too_coarse_for_stiff_g) {
    /* The paper's 181-entry (1°) table: fine at g = 0.85, far off at g = 0.99. */
    cu_phase p;
    double rel85, rel99, n85, n99;
    cu_phase_desc d = {CU_PHASE_CORNETTE_SHANKS, 0.85, 181};
    CHECK_EQ_INT(cu_phase_init(&p, &d, NULL), 0);
    cu_phase_table_error(&p, &rel85, &n85);
    cu_phase_fini(&p);
    d.g = 0.99;
    CHECK_EQ_INT(cu_phase_init(&p, &d, NULL), 0);
    cu_phase_table_error(&p, &rel99, &n99);
    cu_phase_fini(&p);
    fprintf(stderr, "1-degree table: g=0.85 max rel %.3g norm err %.3g; g=0.99 max rel %.3g norm err %.3g\n", rel85, n85,
            rel99, n99);
    CHECK(rel85 < 0.05);
    CHECK(rel99 > 0.5);
    CHECK(fabs(n85) < 0.01);
}

TEST(phase, rejects_bad_g) {
    cu_phase p;
    cu_error err = {0};
    cu_phase_desc d = {CU_PHASE_HENYEY_GREENSTEIN, 1.0, 0};
    CHECK_EQ_INT(cu_phase_init(&p, &d, &err), CU_EXIT_INPUT);
    d.g = NAN;
    CHECK_EQ_INT(cu_phase_init(&p, &d, &err), CU_EXIT_INPUT);
}
