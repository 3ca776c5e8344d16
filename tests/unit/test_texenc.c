/* test_texenc.c — compact layer encodings (core/texenc.h, docs/sky_scale.md §1) on the CPU:
 * round-trip error of every mip level against the float mip chain on a synthetic cloud (soft
 * alpha, radiance above 1, colour), the extremes (alpha 0 and 1 exact, constant blocks, values
 * above 1), odd sizes (1×1, 5×3, 130×66), sizes in bytes, the content box and determinism.
 * The error of baked layers in frames is measured by test_runtime_gpu. */
#include "tests/test.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "core/texenc.h"

static const int k_formats[2] = {CU_TEXENC_LA_RGTC, CU_TEXENC_BC3};
static const char *k_names[2] = {"la-rgtc", "bc3"};

/* A cloud-like layer: a soft blob of alpha, premultiplied colour = alpha · radiance with radiance
 * up to `peak` and a tint (grey when tint = 0); exactly zero outside a disc. */
static cu_image blob(int w, int h, float peak, float tint) {
    cu_image img;
    cu_image_alloc(&img, w, h);
    for (int y = 0; y < h; y++)
        for (int x = 0; x < w; x++) {
            double u = (x + 0.5) / w - 0.5, v = (y + 0.5) / h - 0.5, r = sqrt(u * u + v * v) * 2.4;
            double a = r >= 1 ? 0 : pow(1 - r * r, 1.5) * (0.8 + 0.2 * sin(17 * u + 9 * v));
            if (a > 1) a = 1;
            double rad = peak * (0.4 + 0.6 * (0.5 + 0.5 * cos(6 * u - 4 * v)));
            float *p = img.rgba + 4 * ((size_t)y * (size_t)w + (size_t)x);
            p[0] = (float)(a * rad * (1 + tint));
            p[1] = (float)(a * rad);
            p[2] = (float)(a * rad * (1 - tint));
            p[3] = (float)a;
        }
    return img;
}

typedef struct err_stats { double max_rgb, max_a, mean_rgb; } err_stats;

/* |decoded − float mip| over a level, colour relative to `range` (the layer's largest value). */
static err_stats level_error(const cu_image *ref, const cu_image *dec, double range) {
    err_stats s = {0};
    size_t n = (size_t)ref->width * (size_t)ref->height;
    for (size_t p = 0; p < n; p++) {
        for (int c = 0; c < 3; c++) {
            double d = fabs(dec->rgba[4 * p + c] - ref->rgba[4 * p + c]) / range;
            s.max_rgb = fmax(s.max_rgb, d);
            s.mean_rgb += d / (3.0 * (double)n);
        }
        s.max_a = fmax(s.max_a, fabs(dec->rgba[4 * p + 3] - ref->rgba[4 * p + 3]));
    }
    return s;
}

/* How far |decoded − float| goes beyond what block compression must allow on channel ch of a
 * level: frac · (the range of the texel's 4×4 block) + abs, in units of scale (the largest ≤ 0 is
 * within). BC4 picks 8 (or 6 + 0 + 1) values between 8-bit endpoints: half a step is 1/14 (1/10)
 * of the range, plus the rounding of the endpoints and of the palette; BC1 has 4 values (1/6)
 * between 5:6:5 endpoints. */
static double over_bound(const cu_image *ref, const cu_image *dec, int ch, double scale, double frac, double abs) {
    double worst = -1;
    int w = ref->width, h = ref->height;
    for (int by = 0; by < h; by += 4)
        for (int bx = 0; bx < w; bx += 4) {
            double lo = 1e30, hi = -1e30;
            for (int y = by; y < by + 4; y++)
                for (int x = bx; x < bx + 4; x++) {
                    double v = ref->rgba[4 * ((size_t)(y < h ? y : h - 1) * (size_t)w + (size_t)(x < w ? x : w - 1)) + ch] / scale;
                    lo = fmin(lo, v); hi = fmax(hi, v);
                }
            for (int y = by; y < by + 4 && y < h; y++)
                for (int x = bx; x < bx + 4 && x < w; x++) {
                    size_t i = 4 * ((size_t)y * (size_t)w + (size_t)x) + (size_t)ch;
                    double d = fabs(dec->rgba[i] - ref->rgba[i]) / scale - (frac * (hi - lo) + abs);
                    worst = fmax(worst, d);
                }
        }
    return worst;
}

TEST(texenc, sizes_and_levels) {
    CHECK_EQ_INT(cu_texenc_levels(256, 256), 9);
    CHECK_EQ_INT(cu_texenc_levels(1, 1), 1);
    CHECK_EQ_INT(cu_texenc_levels(5, 3), 3);
    /* 256²: 4096 + 1024 + 256 + 64 + 16 + 4 + 1 + 1 + 1 blocks of 16 bytes */
    CHECK_EQ_INT(cu_texenc_bytes(CU_TEXENC_LA_RGTC, 256, 256, 0), 16 * (4096 + 1024 + 256 + 64 + 16 + 4 + 1 + 1 + 1));
    CHECK_EQ_INT(cu_texenc_bytes(CU_TEXENC_BC3, 256, 256, 2), 16 * (256 + 64 + 16 + 4 + 1 + 1 + 1));
    CHECK_EQ_INT(cu_texenc_level_bytes(CU_TEXENC_BC3, 5, 3, 0), 2 * 16);
    CHECK_EQ_INT(cu_texenc_format_named("la-rgtc"), CU_TEXENC_LA_RGTC);
    CHECK_EQ_INT(cu_texenc_format_named("bc3"), CU_TEXENC_BC3);
    CHECK_EQ_INT(cu_texenc_format_named("bc7"), 0);
    cu_image img = blob(8, 8, 1, 0);
    cu_texenc e;
    cu_error err = {0};
    CHECK(cu_texenc_encode(&img, 7, &e, &err) == CU_EXIT_INPUT);
    CHECK(cu_texenc_encode(NULL, CU_TEXENC_BC3, &e, &err) == CU_EXIT_INPUT);
    cu_image_free(&img);
}

/* Every level of a 256² synthetic cloud, both formats: grey (la-rgtc exact chroma) and peak 3. */
TEST(texenc, round_trip_error_of_every_level) {
    for (int f = 0; f < 2; f++)
        for (int tinted = 0; tinted < 2; tinted++) {
            float peak = tinted ? 1.0f : 3.0f, tint = tinted ? 0.06f : 0.0f;
            cu_image img = blob(256, 256, peak, tint);
            cu_texenc e;
            cu_error err = {0};
            CHECK(cu_texenc_encode(&img, k_formats[f], &e, &err) == 0);
            CHECK_EQ_INT(e.levels, 9);
            CHECK_EQ_INT(e.bytes, cu_texenc_bytes(k_formats[f], 256, 256, 0));
            double range = peak * (1 + tint);
            err_stats worst = {0};
            double beyond = -1;
            for (int l = 0; l < e.levels; l++) {
                cu_image ref, dec;
                CHECK(cu_texenc_mip(&img, l, &ref, &err) == 0);
                CHECK(cu_texenc_decode(&e, l, &dec, &err) == 0);
                CHECK_EQ_INT(dec.width, ref.width);
                err_stats s = level_error(&ref, &dec, range);
                worst.max_rgb = fmax(worst.max_rgb, s.max_rgb);
                worst.max_a = fmax(worst.max_a, s.max_a);
                if (l == 0) worst.mean_rgb = s.mean_rgb;
                beyond = fmax(beyond, over_bound(&ref, &dec, 3, 1, 0.1, 1.5 / 255));
                if (!tinted) beyond = fmax(beyond, over_bound(&ref, &dec, 1, e.decode[1], f == 0 ? 0.1 : 0.17,
                                                              (f == 0 ? 1.5 : 6.0) / 255));
                if (l == 0) CHECK_MSG(s.max_a <= 2.0 / 255, "%s level 0 alpha %.2f/255", k_names[f], 255 * s.max_a);
                cu_image_free(&ref);
                cu_image_free(&dec);
            }
            printf("%s %s peak %.1f: level 0 mean |err| %.3f/255 of the range; worst over levels: colour %.2f/255, "
                   "alpha %.2f/255 (coarse levels: a few texels per block); beyond the block bound %.2f/255\n",
                   k_names[f], tinted ? "tinted" : "grey", peak, 255 * worst.mean_rgb, 255 * worst.max_rgb,
                   255 * worst.max_a, 255 * beyond);
            CHECK_MSG(beyond <= 0, "%s: %.2f/255 beyond the block bound", k_names[f], 255 * beyond);
            /* on a smooth field, level 0 is within a fraction of a 255th on average; la-rgtc of a
             * tinted layer keeps the mean chroma only (the tint is most of its error) */
            CHECK_MSG(worst.mean_rgb <= (f == 0 ? (tinted ? 6.0 : 0.5) : 1.5) / 255, "%s mean %.3f/255", k_names[f],
                      255 * worst.mean_rgb);
            cu_texenc_free(&e);
            cu_image_free(&img);
        }
}

/* Alpha 0 stays exactly 0 (every channel: no bleeding) and alpha 1 exactly 1 on every level;
 * constant blocks are the constant rounded to 8 bits of the scale; radiance above 1 survives. */
TEST(texenc, extremes) {
    const int W = 64, H = 64;
    cu_image img;
    cu_image_alloc(&img, W, H);
    for (int y = 0; y < H; y++)
        for (int x = 0; x < W; x++) {
            float *p = img.rgba + 4 * (y * W + x);
            if (x < 16) continue;                      /* transparent: zero */
            if (x < 32) { p[0] = p[1] = p[2] = 2.5f; p[3] = 1; continue; } /* opaque, radiance 2.5 */
            if (x < 48) { p[0] = p[1] = p[2] = 0.3f; p[3] = 0.4f; continue; } /* constant */
            float a = (float)((y * 7 + x * 3) % 13) / 12.0f; /* noisy, with exact 0 and 1 mixed in */
            p[0] = p[1] = p[2] = a * 1.7f;
            p[3] = a;
        }
    for (int f = 0; f < 2; f++) {
        cu_texenc e;
        cu_error err = {0};
        CHECK(cu_texenc_encode(&img, k_formats[f], &e, &err) == 0);
        CHECK_NEAR(e.decode[1], 2.5, 1e-6); /* scale = the largest colour value */
        CHECK_EQ_INT(e.box[0], 16);
        CHECK_EQ_INT(e.box[2], 63);
        CHECK_EQ_INT(e.box[1], 0);
        CHECK_EQ_INT(e.box[3], 63);
        for (int l = 0; l < e.levels; l++) {
            cu_image ref, dec;
            CHECK(cu_texenc_mip(&img, l, &ref, &err) == 0 && cu_texenc_decode(&e, l, &dec, &err) == 0);
            int bad_zero = 0, bad_one = 0;
            for (int p = 0; p < ref.width * ref.height; p++) {
                const float *r = ref.rgba + 4 * p, *d = dec.rgba + 4 * p;
                if (r[3] == 0 && r[0] == 0) bad_zero += d[0] != 0 || d[1] != 0 || d[2] != 0 || d[3] != 0;
                if (r[3] == 1) bad_one += d[3] != 1;
            }
            CHECK_MSG(bad_zero == 0, "%s level %d: %d zero texels not zero", k_names[f], l, bad_zero);
            CHECK_MSG(bad_one == 0, "%s level %d: %d opaque texels not opaque", k_names[f], l, bad_one);
            if (l == 0) {
                const float *op = dec.rgba + 4 * (5 * W + 20), *cst = dec.rgba + 4 * (9 * W + 40);
                CHECK_NEAR(op[0], 2.5, 2.5 / 255 + 1e-6);  /* radiance above 1 */
                /* constant: one rounding to 8 bits (BC1: to its 6-bit green endpoint) */
                CHECK_NEAR(cst[1], 0.3, 2.5 * (f == 0 ? 0.5 : 2.1) / 255 + 1e-6);
                CHECK_NEAR(cst[3], 0.4, 0.5 / 255 + 1e-6);
            }
            cu_image_free(&ref);
            cu_image_free(&dec);
        }
        /* deterministic */
        cu_texenc e2;
        CHECK(cu_texenc_encode(&img, k_formats[f], &e2, &err) == 0);
        CHECK(e2.bytes == e.bytes && memcmp(e.data, e2.data, e.bytes) == 0);
        cu_texenc_free(&e2);
        cu_texenc_free(&e);
    }
    cu_image_free(&img);
}

/* Sizes that are not multiples of 4 and 1×1: every level decodes to its float mip. */
TEST(texenc, odd_sizes) {
    static const int sz[3][2] = {{1, 1}, {5, 3}, {130, 66}};
    for (int f = 0; f < 2; f++)
        for (int i = 0; i < 3; i++) {
            cu_image img = blob(sz[i][0], sz[i][1], 1, 0);
            if (sz[i][0] == 1) img.rgba[0] = img.rgba[1] = img.rgba[2] = 0.45f, img.rgba[3] = 0.5f;
            cu_texenc e;
            cu_error err = {0};
            CHECK(cu_texenc_encode(&img, k_formats[f], &e, &err) == 0);
            CHECK_EQ_INT(e.levels, cu_texenc_levels(sz[i][0], sz[i][1]));
            double beyond = -1;
            for (int l = 0; l < e.levels; l++) {
                cu_image ref, dec;
                CHECK(cu_texenc_mip(&img, l, &ref, &err) == 0 && cu_texenc_decode(&e, l, &dec, &err) == 0);
                CHECK_EQ_INT(dec.width, ref.width);
                CHECK_EQ_INT(dec.height, ref.height);
                beyond = fmax(beyond, over_bound(&ref, &dec, 3, 1, 0.1, 1.5 / 255));
                beyond = fmax(beyond, over_bound(&ref, &dec, 1, e.decode[1], f == 0 ? 0.1 : 0.17, (f == 0 ? 1.5 : 6.0) / 255));
                cu_image_free(&ref);
                cu_image_free(&dec);
            }
            CHECK_MSG(beyond <= 0, "%s %dx%d: %.2f/255 beyond the block bound", k_names[f], sz[i][0], sz[i][1], 255 * beyond);
            cu_texenc_free(&e);
            cu_image_free(&img);
        }
}

/* The stored form: pack → unpack gives the same layer; truncated, flipped or foreign bytes are
 * refused with a reason (never a crash). */
TEST(texenc, pack_unpack) {
    cu_image img = blob(130, 66, 2, 0.05f);
    cu_texenc e, back;
    cu_error err = {0};
    CHECK(cu_texenc_encode(&img, CU_TEXENC_LA_RGTC, &e, &err) == 0);
    unsigned char *b = NULL;
    size_t n = 0;
    CHECK(cu_texenc_pack(&e, &b, &n, &err) == 0);
    CHECK(cu_texenc_unpack(b, n, &back, &err) == 0);
    CHECK(back.format == e.format && back.width == e.width && back.height == e.height && back.levels == e.levels);
    CHECK(back.bytes == e.bytes && memcmp(back.data, e.data, e.bytes) == 0);
    CHECK(memcmp(back.decode, e.decode, sizeof e.decode) == 0 && memcmp(back.box, e.box, sizeof e.box) == 0);
    for (int l = 0; l < e.levels; l++) CHECK(back.offset[l] == e.offset[l] && back.size[l] == e.size[l]);
    cu_texenc_free(&back);
    CHECK(cu_texenc_unpack(b, n - 1, &back, &err) == CU_EXIT_INPUT); /* truncated */
    CHECK(back.data == NULL);
    unsigned char *c = malloc(n);
    memcpy(c, b, n);
    c[5]++; /* another version */
    CHECK(cu_texenc_unpack(c, n, &back, &err) == CU_EXIT_INPUT);
    memcpy(c, b, n);
    c[8] = 0xff, c[9] = 0xff, c[10] = 0xff, c[11] = 0x7f; /* width */
    CHECK(cu_texenc_unpack(c, n, &back, &err) == CU_EXIT_INPUT);
    memcpy(c, b, n);
    c[8 + 32] = 0xf0, c[8 + 33] = 0xff, c[8 + 34] = 0xff, c[8 + 35] = 0xff; /* box x0 = -16 */
    CHECK(cu_texenc_unpack(c, n, &back, &err) == CU_EXIT_INPUT);
    CHECK(cu_texenc_unpack((const unsigned char *)"CUTEX", 5, &back, &err) == CU_EXIT_INPUT);
    free(c);
    free(b);
    cu_texenc_free(&e);
    cu_image_free(&img);
}

/* CU_TEXENC_SPLIT (docs/time_of_day.md §7): a layer of three lights — R the sun's, G and B a sky's
 * and a ground's — in la-rgtc keeps R and alpha within the BC4 bound, and G, B become alpha times
 * the layer's least-squares ratio; bc3 | split is plain bc3; the decode survives pack/unpack. */
TEST(texenc, split_layers) {
    cu_image img = blob(64, 48, 2.0f, 0.0f);
    double ga = 0, ba = 0, aa = 0, rmax = 0;
    for (size_t p = 0; p < (size_t)64 * 48; p++) { /* sky 0.3·alpha·(1 + a bit), ground 0.1·alpha */
        float *v = img.rgba + 4 * p;
        rmax = fmax(rmax, v[0]);
        v[1] = 0.3f * v[3] * (1.0f + 0.2f * (float)(p % 7) / 7.0f);
        v[2] = 0.1f * v[3];
        ga += (double)v[1] * v[3], ba += (double)v[2] * v[3], aa += (double)v[3] * v[3];
    }
    cu_texenc e, b, u;
    cu_error err = {0};
    CHECK_EQ_INT(cu_texenc_encode(&img, CU_TEXENC_LA_RGTC | CU_TEXENC_SPLIT, &e, &err), 0);
    CHECK_EQ_INT(e.format, CU_TEXENC_LA_RGTC);
    CHECK(e.decode[3] == 2.0f);
    CHECK(rmax > 1);
    CHECK_NEAR(e.decode[0], rmax, 1e-6); /* scale: the largest R */
    CHECK_NEAR(e.decode[1], ga / aa, 1e-6);
    CHECK_NEAR(e.decode[2], 0.1, 1e-6);
    cu_image dec;
    CHECK_EQ_INT(cu_texenc_decode(&e, 0, &dec, &err), 0);
    CHECK(over_bound(&img, &dec, 0, e.decode[0], 1.0 / 10, 1.5 / 255) <= 0);
    CHECK(over_bound(&img, &dec, 3, 1.0, 1.0 / 10, 1.5 / 255) <= 0);
    int off = 0;
    for (size_t p = 0; p < (size_t)64 * 48; p++) { /* G = k·alpha; B exact but for alpha's rounding (k = 0.1) */
        CHECK_NEAR(dec.rgba[4 * p + 1], e.decode[1] * dec.rgba[4 * p + 3], 1e-6);
        off += fabs(dec.rgba[4 * p + 2] - img.rgba[4 * p + 2]) > 0.1 * fabs(dec.rgba[4 * p + 3] - img.rgba[4 * p + 3]) + 1e-6;
    }
    CHECK_EQ_INT(off, 0);
    unsigned char *bytes = NULL;
    size_t n = 0;
    CHECK_EQ_INT(cu_texenc_pack(&e, &bytes, &n, &err), 0);
    CHECK_EQ_INT(cu_texenc_unpack(bytes, n, &u, &err), 0);
    CHECK(u.decode[3] == 2.0f && u.decode[1] == e.decode[1] && u.bytes == e.bytes && !memcmp(u.data, e.data, e.bytes));
    CHECK_EQ_INT(cu_texenc_encode(&img, CU_TEXENC_BC3 | CU_TEXENC_SPLIT, &b, &err), 0);
    cu_texenc plain;
    CHECK_EQ_INT(cu_texenc_encode(&img, CU_TEXENC_BC3, &plain, &err), 0);
    CHECK(b.format == CU_TEXENC_BC3 && b.bytes == plain.bytes && !memcmp(b.data, plain.data, b.bytes));
    free(bytes);
    cu_texenc_free(&plain);
    cu_texenc_free(&b);
    cu_texenc_free(&u);
    cu_texenc_free(&e);
    cu_image_free(&dec);
    cu_image_free(&img);
}
