/* test_terrain.c — the seeded height field (paper §6, docs/contract.md §5.7): exact reproducibility, ranges,
 * normals, bilinear lookup, mesh and input validation.
 *
 * The reference constants below were generated once by this implementation (gcc 12 -O2 on
 * x86-64) and checked identical under gcc -O0, -O3 -march=native -ffp-contract=fast, -m32 and
 * clang -O0/-O3; they are pinned as regression constants so any float drift or change of the
 * algorithm fails here.
 *
 * Regenerated (12:50 UTC) because the generator itself changed: the ridge fold
 * v → −|v − mean| between diamond-square and the valley (terrain.c, fold_ridges), which gives the
 * default scene its crests and twice the slopes at the same height. New values checked identical
 * under gcc -O0, -O2, -O3 -march=native -ffp-contract=fast and clang -O3.
 */
#include <stdint.h>
#include <string.h>

#include "terrain/terrain.h"
#include "tests/test.h"

static uint32_t bits(float f) {
    uint32_t u;
    memcpy(&u, &f, 4);
    return u;
}

/* FNV-1a over the bit patterns of all heights. */
static uint64_t fnv_heights(const cu_heightfield *hf) {
    uint64_t h = 1469598103934665603ull;
    for (size_t i = 0; i < (size_t)hf->n * (size_t)hf->n; i++) h = (h ^ bits(hf->h[i])) * 1099511628211ull;
    return h;
}

static cu_terrain_desc desc(unsigned seed, double size, int res, double height, double rough) {
    cu_terrain_desc d = {seed, size, res, height, rough};
    return d;
}

TEST(terrain, reference_heights_seed1) {
    cu_terrain_desc d = desc(1, 8000, 257, 400, 0.5);
    cu_heightfield hf;
    cu_error e;
    CHECK_EQ_INT(cu_terrain_generate(&d, &hf, &e), 0);
    CHECK_EQ_INT(hf.n, 257);
    CHECK_EQ_INT(bits(hf.h[0]), 0x42a964a5u);
    CHECK_EQ_INT(bits(hf.h[256]), 0x43ae1dd8u);
    CHECK_EQ_INT(bits(hf.h[33024]), 0x411d6576u);
    CHECK_EQ_INT(bits(hf.h[66048]), 0x43988d42u);
    CHECK_EQ_INT(bits(hf.h[778]), 0x42eaeaecu);
    CHECK_MSG(fnv_heights(&hf) == 0xa2f2d3d118b14b3bull, "heights hash 0x%016llx", (unsigned long long)fnv_heights(&hf));
    cu_heightfield_free(&hf);
}

TEST(terrain, reference_heights_other_params) {
    cu_terrain_desc d = desc(42, 5000, 100, 1000, 0.8);
    cu_heightfield hf;
    cu_error e;
    CHECK_EQ_INT(cu_terrain_generate(&d, &hf, &e), 0);
    CHECK_EQ_INT(hf.n, 129);
    CHECK_EQ_INT(bits(hf.h[0]), 0x44392d01u);
    CHECK_EQ_INT(bits(hf.h[128]), 0x4450a8c2u);
    CHECK_EQ_INT(bits(hf.h[8320]), 0x436ff98fu);
    CHECK_EQ_INT(bits(hf.h[16640]), 0x4457413bu);
    CHECK_EQ_INT(bits(hf.h[394]), 0x4430c5d4u);
    CHECK_MSG(fnv_heights(&hf) == 0xdbf488e161b8ec69ull, "heights hash 0x%016llx", (unsigned long long)fnv_heights(&hf));
    cu_heightfield_free(&hf);
    d = desc(7, 100, 2, 10, 1.0);
    CHECK_EQ_INT(cu_terrain_generate(&d, &hf, &e), 0);
    CHECK_EQ_INT(hf.n, 2);
    CHECK_MSG(fnv_heights(&hf) == 0xfd73d2b408fb1223ull, "n=2 hash 0x%016llx", (unsigned long long)fnv_heights(&hf));
    cu_heightfield_free(&hf);
    d = desc(3, 100, 3, 10, 0.25);
    CHECK_EQ_INT(cu_terrain_generate(&d, &hf, &e), 0);
    CHECK_EQ_INT(hf.n, 3);
    CHECK_MSG(fnv_heights(&hf) == 0x39a0104026167a34ull, "n=3 hash 0x%016llx", (unsigned long long)fnv_heights(&hf));
    cu_heightfield_free(&hf);
}

TEST(terrain, seed_changes_heights_and_repeats_exactly) {
    cu_terrain_desc d = desc(5, 1000, 65, 100, 0.6);
    cu_heightfield a, b, c;
    cu_error e;
    CHECK_EQ_INT(cu_terrain_generate(&d, &a, &e), 0);
    CHECK_EQ_INT(cu_terrain_generate(&d, &b, &e), 0);
    d.seed = 6;
    CHECK_EQ_INT(cu_terrain_generate(&d, &c, &e), 0);
    CHECK(memcmp(a.h, b.h, sizeof(float) * 65 * 65) == 0);
    CHECK(memcmp(a.h, c.h, sizeof(float) * 65 * 65) != 0);
    cu_heightfield_free(&a);
    cu_heightfield_free(&b);
    cu_heightfield_free(&c);
}

TEST(terrain, range_is_zero_to_height) {
    for (unsigned seed = 1; seed <= 8; seed++) {
        cu_terrain_desc d = desc(seed, 2000, 33 + (int)seed, 250, 0.1 * seed + 0.15);
        cu_heightfield hf;
        cu_error e;
        CHECK_EQ_INT(cu_terrain_generate(&d, &hf, &e), 0);
        float lo = 1e30f, hi = -1e30f;
        for (int i = 0; i < hf.n * hf.n; i++) {
            if (hf.h[i] < lo) lo = hf.h[i];
            if (hf.h[i] > hi) hi = hf.h[i];
        }
        CHECK_MSG(lo == 0.0f && hi == 250.0f, "seed %u: [%g, %g]", seed, lo, hi);
        cu_heightfield_free(&hf);
    }
    cu_terrain_desc d = desc(1, 2000, 33, 0, 0.5); /* flat */
    cu_heightfield hf;
    cu_error e;
    CHECK_EQ_INT(cu_terrain_generate(&d, &hf, &e), 0);
    for (int i = 0; i < hf.n * hf.n; i++) CHECK(hf.h[i] == 0.0f && hf.normal[3 * i + 1] == 1.0f);
    cu_heightfield_free(&hf);
}

TEST(terrain, resolution_rounds_up) {
    CHECK_EQ_INT(cu_terrain_rounded_resolution(2), 2);
    CHECK_EQ_INT(cu_terrain_rounded_resolution(3), 3);
    CHECK_EQ_INT(cu_terrain_rounded_resolution(4), 5);
    CHECK_EQ_INT(cu_terrain_rounded_resolution(100), 129);
    CHECK_EQ_INT(cu_terrain_rounded_resolution(257), 257);
    CHECK_EQ_INT(cu_terrain_rounded_resolution(258), 513);
    CHECK_EQ_INT(cu_terrain_rounded_resolution(8193), 8193);
}

TEST(terrain, valley_centre_is_low) {
    /* The carved valley lowers the centre by the first-level amplitude: over many seeds the
     * central disc must lie below the outer ring (fails if the valley is lost). */
    for (unsigned seed = 1; seed <= 20; seed++) {
        cu_terrain_desc d = desc(seed, 8000, 129, 400, 0.5);
        cu_heightfield hf;
        cu_error e;
        CHECK_EQ_INT(cu_terrain_generate(&d, &hf, &e), 0);
        double in = 0, out = 0;
        int nin = 0, nout = 0;
        for (int z = 0; z < hf.n; z++)
            for (int x = 0; x < hf.n; x++) {
                double dx = x - 64.0, dz = z - 64.0, r = sqrt(dx * dx + dz * dz) / 64.0;
                if (r < 0.3) in += hf.h[z * hf.n + x], nin++;
                else if (r > 0.8) out += hf.h[z * hf.n + x], nout++;
            }
        CHECK_MSG(in / nin < out / nout, "seed %u: centre %.1f vs ring %.1f", seed, in / nin, out / nout);
        cu_heightfield_free(&hf);
    }
}

TEST(terrain, normals_unit_and_match_slope) {
    cu_terrain_desc d = desc(9, 3000, 129, 600, 0.7);
    cu_heightfield hf;
    cu_error e;
    CHECK_EQ_INT(cu_terrain_generate(&d, &hf, &e), 0);
    const int n = hf.n;
    const double s = hf.size / (n - 1);
    double worst = 0;
    for (int i = 0; i < n * n; i++) {
        const float *v = hf.normal + 3 * i;
        double l = sqrt((double)v[0] * v[0] + (double)v[1] * v[1] + (double)v[2] * v[2]);
        if (fabs(l - 1) > worst) worst = fabs(l - 1);
        CHECK(v[1] > 0);
    }
    CHECK_MSG(worst < 1e-6, "normal length error %.3g", worst);
    /* Interior: n ∝ (−∂h/∂x, 1, −∂h/∂z) with central differences. */
    for (int z = 1; z < n - 1; z += 7)
        for (int x = 1; x < n - 1; x += 5) {
            const float *v = hf.normal + 3 * (z * n + x);
            double gx = (hf.h[z * n + x + 1] - hf.h[z * n + x - 1]) / (2 * s);
            double gz = (hf.h[(z + 1) * n + x] - hf.h[(z - 1) * n + x]) / (2 * s);
            CHECK_NEAR(-v[0] / v[1], gx, 1e-4 * (1 + fabs(gx)));
            CHECK_NEAR(-v[2] / v[1], gz, 1e-4 * (1 + fabs(gz)));
        }
    cu_v3 nn = cu_heightfield_normal_at(&hf, 123.4, -567.8);
    CHECK_NEAR(cu_v3_len(nn), 1.0, 1e-12);
    nn = cu_heightfield_normal_at(&hf, NAN, 1e30);
    CHECK(isfinite(nn.x) && isfinite(nn.y) && isfinite(nn.z));
    cu_heightfield_free(&hf);
}

TEST(terrain, bilinear_lookup) {
    cu_terrain_desc d = desc(11, 1000, 17, 100, 0.5);
    cu_heightfield hf;
    cu_error e;
    CHECK_EQ_INT(cu_terrain_generate(&d, &hf, &e), 0);
    const int n = hf.n;
    const double s = 1000.0 / (n - 1);
    for (int z = 0; z < n; z++)
        for (int x = 0; x < n; x++)
            CHECK_NEAR(cu_heightfield_height(&hf, -500 + x * s, -500 + z * s), hf.h[z * n + x], 1e-4);
    /* Cell centre = mean of its four corners. */
    double mid = cu_heightfield_height(&hf, -500 + 3.5 * s, -500 + 6.5 * s);
    double expect = 0.25 * ((double)hf.h[6 * n + 3] + hf.h[6 * n + 4] + hf.h[7 * n + 3] + hf.h[7 * n + 4]);
    CHECK_NEAR(mid, expect, 1e-4);
    /* Clamped outside, finite for NaN. */
    CHECK_NEAR(cu_heightfield_height(&hf, -1e9, -1e9), hf.h[0], 1e-6);
    CHECK_NEAR(cu_heightfield_height(&hf, 1e9, 1e9), hf.h[n * n - 1], 1e-6);
    CHECK(isfinite(cu_heightfield_height(&hf, NAN, INFINITY)));
    cu_heightfield_free(&hf);
}

TEST(terrain, mesh_counts_and_winding) {
    cu_terrain_desc d = desc(2, 4000, 33, 300, 0.5);
    cu_heightfield hf;
    cu_terrain_mesh m;
    cu_error e;
    CHECK_EQ_INT(cu_terrain_generate(&d, &hf, &e), 0);
    CHECK_EQ_INT(cu_terrain_build_mesh(&hf, &m, &e), 0);
    CHECK_EQ_INT(m.vertex_count, 33 * 33);
    CHECK_EQ_INT(m.index_count, 32 * 32 * 6);
    CHECK_NEAR(m.positions[0], -2000, 1e-3);
    CHECK_NEAR(m.positions[3 * (33 * 33 - 1) + 2], 2000, 1e-3);
    int bad = 0;
    for (int t = 0; t < m.index_count; t += 3) {
        unsigned a = m.indices[t], b = m.indices[t + 1], c = m.indices[t + 2];
        if (a >= (unsigned)m.vertex_count || b >= (unsigned)m.vertex_count || c >= (unsigned)m.vertex_count) {
            bad++;
            continue;
        }
        cu_v3 pa = cu_v3_make(m.positions[3 * a], m.positions[3 * a + 1], m.positions[3 * a + 2]);
        cu_v3 pb = cu_v3_make(m.positions[3 * b], m.positions[3 * b + 1], m.positions[3 * b + 2]);
        cu_v3 pc = cu_v3_make(m.positions[3 * c], m.positions[3 * c + 1], m.positions[3 * c + 2]);
        cu_v3 fn = cu_v3_cross(cu_v3_sub(pb, pa), cu_v3_sub(pc, pa));
        if (!(fn.y > 0)) bad++; /* counter-clockwise from above */
    }
    CHECK_EQ_INT(bad, 0);
    cu_terrain_mesh_free(&m);
    CHECK(m.positions == NULL);
    cu_heightfield_free(&hf);
    CHECK_EQ_INT(cu_terrain_build_mesh(&hf, &m, &e), CU_EXIT_INPUT); /* freed field */
}

TEST(terrain, bad_params_are_input_errors) {
    const cu_terrain_desc bad[] = {
        {1, 8000, 1, 400, 0.5},    {1, 8000, 8194, 400, 0.5}, {1, 8000, -5, 400, 0.5}, {1, 0, 257, 400, 0.5},
        {1, -1, 257, 400, 0.5},    {1, NAN, 257, 400, 0.5},   {1, INFINITY, 257, 400, 0.5},
        {1, 8000, 257, -1, 0.5},   {1, 8000, 257, NAN, 0.5},  {1, 8000, 257, INFINITY, 0.5},
        {1, 8000, 257, 400, 0},    {1, 8000, 257, 400, 1.01}, {1, 8000, 257, 400, NAN},
        {1, 8000, 257, 400, -0.5},
    };
    const char *key[] = {"resolution", "resolution", "resolution", "size", "size", "size", "size", "height",
                         "height", "height", "roughness", "roughness", "roughness", "roughness"};
    for (size_t k = 0; k < sizeof bad / sizeof bad[0]; k++) {
        cu_heightfield hf;
        cu_error e;
        cu_error_clear(&e);
        CHECK_EQ_INT(cu_terrain_generate(&bad[k], &hf, &e), CU_EXIT_INPUT);
        CHECK_MSG(strstr(e.msg, key[k]) != NULL, "case %zu: message '%s' does not name %s", k, e.msg, key[k]);
        CHECK(hf.h == NULL && hf.normal == NULL);
        cu_heightfield_free(&hf); /* safe on a failed field */
    }
    cu_heightfield hf;
    cu_error e;
    CHECK_EQ_INT(cu_terrain_generate(NULL, &hf, &e), CU_EXIT_INPUT);
}
