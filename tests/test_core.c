/* test_core.c — files, images (PNG/PFM), RNG and parallel-for of engine/core. */
#include <stdlib.h>
#include <string.h>

#include "core/image.h"
#include "core/rng.h"
#include "core/util.h"
#include "tests/test.h"

TEST(core, pfm_round_trip) {
    float d[6 * 4 * 3];
    for (int i = 0; i < 6 * 4 * 3; i++) d[i] = (float)i * 0.25f - 3.0f;
    char path[600];
    snprintf(path, sizeof path, "%s/a.pfm", cu_test_tmpdir());
    cu_error err = {0};
    CHECK_EQ_INT(cu_pfm_write(path, 6, 4, 3, d, &err), 0);
    int w, h, c;
    float *r = NULL;
    CHECK_EQ_INT(cu_pfm_read(path, &w, &h, &c, &r, &err), 0);
    CHECK_EQ_INT(w, 6);
    CHECK_EQ_INT(h, 4);
    CHECK_EQ_INT(c, 3);
    CHECK(r && memcmp(r, d, sizeof d) == 0);
    free(r);
}

TEST(core, pfm_rejects_truncated) {
    const char *bad = "PF\n4 4\n-1.0\n\x01\x02";
    int w, h, c;
    float *r = NULL;
    cu_error err = {0};
    CHECK_EQ_INT(cu_pfm_parse((const uint8_t *)bad, strlen(bad), &w, &h, &c, &r, &err), CU_EXIT_INPUT);
    CHECK(r == NULL);
    CHECK(strstr(err.msg, "truncated") != NULL);
    const char *bad2 = "PX\n4 4\n-1.0\n";
    CHECK_EQ_INT(cu_pfm_parse((const uint8_t *)bad2, strlen(bad2), &w, &h, &c, &r, &err), CU_EXIT_INPUT);
    const char *bad3 = "Pf\n-4 99999999\n-1.0\n";
    CHECK_EQ_INT(cu_pfm_parse((const uint8_t *)bad3, strlen(bad3), &w, &h, &c, &r, &err), CU_EXIT_INPUT);
}

TEST(core, png_round_trip_premultiplied) {
    cu_image img;
    CHECK_EQ_INT(cu_image_alloc(&img, 3, 2), 0);
    for (int i = 0; i < 6; i++) {
        float a = (float)i / 5.0f;
        img.rgba[4 * i + 0] = 0.5f * a;
        img.rgba[4 * i + 1] = 0.25f * a;
        img.rgba[4 * i + 2] = 1.0f * a;
        img.rgba[4 * i + 3] = a;
    }
    char path[600];
    snprintf(path, sizeof path, "%s/a.png", cu_test_tmpdir());
    cu_error err = {0};
    CHECK_EQ_INT(cu_image_write_png(&img, path, &err), 0);
    cu_image back;
    CHECK_EQ_INT(cu_image_read_png(&back, path, &err), 0);
    CHECK_EQ_INT(back.width, 3);
    for (int i = 0; i < 24; i++) CHECK_NEAR(back.rgba[i], img.rgba[i], 0.01);
    cu_image_free(&img);
    cu_image_free(&back);
}

TEST(core, srgb_inverse) {
    for (int i = 0; i <= 255; i++) {
        float s = (float)i / 255.0f;
        CHECK_NEAR(cu_srgb_encode(cu_srgb_decode(s)), s, 1e-5);
    }
}

TEST(core, rng_reference_values) {
    /* Integer-only generator: these values hold on every machine and compiler. */
    cu_rng r = cu_rng_seed(1, 2);
    uint32_t a = cu_rng_u32(&r), b = cu_rng_u32(&r);
    cu_rng r2 = cu_rng_seed(1, 2);
    CHECK_EQ_INT(cu_rng_u32(&r2), a);
    CHECK_EQ_INT(cu_rng_u32(&r2), b);
    CHECK(cu_splitmix64(0) == 0xE220A8397B1DCDAFull);
    double x = cu_rng_f64(&r);
    CHECK(x >= 0.0 && x < 1.0);
}

static void sq(void *ctx, int i, int t) {
    (void)t;
    ((long *)ctx)[i] = (long)i * i;
}

TEST(core, parallel_for_covers_all) {
    long out[1000];
    memset(out, 0xff, sizeof out);
    cu_parallel_for(1000, 2, sq, out);
    for (int i = 0; i < 1000; i++) CHECK_EQ_INT(out[i], (long)i * i);
}

TEST(core, atomic_write_fault_leaves_old_file) {
    char path[600];
    snprintf(path, sizeof path, "%s/atomic.txt", cu_test_tmpdir());
    cu_error err = {0};
    CHECK_EQ_INT(cu_write_file_atomic(path, "old", 3, &err), 0);
    for (int n = 1; n <= 3; n++) {
        cu_fault_io_countdown = n;
        CHECK_EQ_INT(cu_write_file_atomic(path, "newer", 5, &err), CU_EXIT_IO);
        size_t len;
        char *s = cu_read_file(path, &len, 0, &err);
        CHECK(s && len == 3 && memcmp(s, "old", 3) == 0);
        free(s);
    }
    cu_fault_io_countdown = 0;
    CHECK_EQ_INT(cu_write_file_atomic(path, "newer", 5, &err), 0);
}
