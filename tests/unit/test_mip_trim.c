/* test_mip_trim.c — mip trimming of the compact layers by screen size (docs/sky_scale.md §2), on an
 * EGL headless context (llvmpipe).
 *
 * One cloud (8 ring views of 128² in "la-rgtc"), drawn alone at 640×360 from far (40 km: a few
 * pixels wide), near (2.5 km) and far again, by a source that trims and by one that keeps every
 * level (cu_clouds_source_desc.keep_all_mips; the frame height is the source's default: the tallest target):
 * - far: the layers hold fewer levels, and the GPU bytes the module counts are exactly what engine/gfx
 *   holds for the textures resident, which is the full chains' bytes less the levels dropped; it
 *   never trims below the level the cloud's on-screen size asks for (an estimate made here from
 *   the pixels across the cloud, independent of the module's bound);
 * - the frames with and without trimming are the same bytes (the GPU samples only kept levels);
 * - coming near, every level is back in the same frame (the bound: 0 frames), and the frame is
 *   the untrimmed one;
 * - going far again, nothing is dropped for trim_frames − 1 frames (hysteresis), then it is;
 *   near and far in turn every frame remake each layer once, not every frame;
 * - under a GPU budget between the trimmed and the full bytes the far frames settle (nothing
 *   evicts) within the budget, the near frame brings the drawn layers back over it (pinned), and
 *   both frames are the untrimmed ones.
 */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "frame/gfx_scene.h"
#include "billboard_gl/cloud_gpu_gl.h"
#include "billboard_gl/cloud_source.h"
#include "core/texenc.h"
#include "gfx/gfx.h"
#include "tests/test.h"

static const char *k_scene =
    "{\"version\": 1, \"sun\": {\"direction\": [0.4, 0.8, 0.2]},"
    " \"runtime\": {\"texture_format\": \"la-rgtc\"},"
    " \"bake\": {\"views\": 8, \"resolution\": 128, \"voxels\": 32, \"orders\": 2, \"pattern_radius\": 2},"
    " \"clouds\": [{\"name\": \"a\", \"position\": [0, 1500, 0], \"extinction\": 0.01, \"yaw\": 20,"
    "   \"ellipsoids\": [{\"center\": [0, 0, 0], \"radii\": [400, 250, 300], \"density_center\": 1, \"density_surface\": 0.2},"
    "                    {\"center\": [150, 120, 50], \"radii\": [250, 200, 200], \"density_center\": 1, \"density_surface\": 0.3}]}],"
    " \"camera\": {\"eye\": [-3000, 600, 0], \"look\": [0, 1500, 0]}}";

enum { W = 640, H = 360, FRAMES = 30 };

typedef struct shot {
    uint8_t *px;           /* W·H·4, the frame */
    uint64_t bytes, full;  /* the module's GPU bytes, and with every level */
    uint64_t gfx_bytes;    /* engine/gfx's bytes of the textures resident */
    int min_first, max_first; /* over the ring + under layers */
    int resident;             /* of the 9 layers */
} shot;

/* The levels a layer of w×h dropped, from its texture's bytes (la-rgtc chain from level first). */
static int first_of(size_t bytes, int w, int h) {
    for (int f = 0; f < CU_TEXENC_MAX_LEVELS; f++)
        if (cu_texenc_bytes(CU_TEXENC_LA_RGTC, w, h, f) == bytes) return f;
    return -1;
}

static void draw(void *src, cu_target t, double dist, shot *out) {
    cu_view_desc v = {.fov = 60, .near_plane = 1, .far_plane = 200000};
    v.eye[0] = -dist; v.eye[1] = 1500; v.eye[2] = 0;
    v.look[1] = 1500;
    cu_frame_desc f = {0};
    f.view = v;
    f.sun_direction[1] = 1;
    f.no_sky = f.no_terrain = true;
    f.cloud_count = cu_clouds_gfx_source.frame(src, &v, &f.clouds);
    CHECK_EQ_INT(f.cloud_count, 1);
    cu_error err = {0};
    CHECK(cu_renderer_draw(t, 0, 0, &f, &err) == 0);
    if (!out) return;
    out->px = malloc((size_t)W * H * 4);
    CHECK(out->px && cu_gfx_target_read_rgba8(t, out->px, &err) == 0);
    cu_clouds *m = cu_clouds_source_module(src);
    cu_clouds_gpu_stats gs = cu_clouds_query_gpu(m);
    out->bytes = gs.bytes;
    out->full = gs.full_bytes;
    cu_world *w = cu_clouds_source_world(src);
    cu_iter it = cu_query_iter(w, &(cu_query_desc){.with = {cu_clouds_query_components(m).cloud}});
    cu_entity e = {0};
    while (cu_iter_next(&it)) e = it.entities[0];
    out->gfx_bytes = 0;
    out->min_first = 99;
    out->max_first = -1;
    for (int k = 0; k <= 8; k++) {
        uint32_t id = cu_clouds_view_texture(m, e, k);
        if (!id) continue; /* evicted (under a budget) */
        out->resident++;
        size_t b = cu_gfx_texture_bytes((cu_texture){id});
        out->gfx_bytes += b;
        int fl = first_of(b, 128, 128);
        CHECK_MSG(fl >= 0, "slot %d: %zu bytes is no la-rgtc chain of 128²", k, b);
        if (fl < out->min_first) out->min_first = fl;
        if (fl > out->max_first) out->max_first = fl;
    }
}

static void *make_source_budget(const cu_scene *sc, bool keep_all, uint64_t budget) {
    void *src = NULL;
    cu_error err = {0};
    cu_status st = cu_clouds_source_make(sc, &(cu_clouds_source_desc){.threads = 2, .no_plan = true,
                                                                    .keep_all_mips = keep_all,
                                                                    .gpu_budget_bytes = budget}, &src, &err);
    CHECK_MSG(st == 0, "source: %s", err.msg);
    for (int i = 0; i < 1000 && cu_gfx_query_stats().pending_uploads; i++) cu_gfx_frame_begin();
    return st ? NULL : src;
}

static void *make_source(const cu_scene *sc, bool keep_all) { return make_source_budget(sc, keep_all, 0); }

/* The test scene loaded and a headless session begun; false (checked, nothing left open) when not. */
static bool open_scene(cu_scene *sc, cu_gfx_session *s) {
    cu_error err = {0};
    CHECK_MSG(cu_scene_load_memory(sc, k_scene, strlen(k_scene), "test", &err) == 0, "scene: %s", err.msg);
    if (err.status) return false;
    if (cu_gfx_session_begin_headless(s, NULL, &err)) {
        CHECK_MSG(false, "headless session: %s", err.msg);
        cu_scene_free(sc);
        return false;
    }
    return true;
}

static int diff_px(const shot *a, const shot *b) {
    int n = 0;
    for (size_t i = 0; i < (size_t)W * H * 4; i++) n += a->px[i] != b->px[i];
    return n;
}

TEST(mip_trim, far_clouds_drop_levels_and_frames_stay_the_same) {
    cu_scene sc;
    cu_gfx_session s;
    if (!open_scene(&sc, &s)) return;
    cu_target t = cu_gfx_target_make(W, H);
    const double far = 40000, near = 2500;
    /* the trimming source: far, near (at once), then far for FRAMES frames */
    shot tf = {0}, tn = {0}, tf2 = {0}, tf3 = {0};
    uint64_t d_trims = 99, d_grows = 99;
    void *src = make_source(&sc, false);
    if (src) {
        for (int i = 0; i < 3; i++) draw(src, t, far, NULL);
        draw(src, t, far, &tf);
        draw(src, t, near, &tn);
        for (int i = 0; i < FRAMES - 2; i++) draw(src, t, far, NULL);
        draw(src, t, far, &tf2); /* the 29th frame far: still every level */
        draw(src, t, far, &tf3); /* the 30th: trimmed again */
        /* no thrashing: near and far in turn for 60 frames bring the levels back once (9 layers)
         * and never drop them (the window of far frames holds the near ones too) */
        cu_clouds_gpu_stats g0 = cu_clouds_query_gpu(cu_clouds_source_module(src));
        for (int i = 0; i < 60; i++) draw(src, t, i & 1 ? far : near, NULL);
        cu_clouds_gpu_stats g1 = cu_clouds_query_gpu(cu_clouds_source_module(src));
        d_trims = g1.trims - g0.trims;
        d_grows = g1.grows - g0.grows;
        cu_clouds_gfx_source.destroy(src);
    }
    /* the same frames with every level */
    shot kf = {0}, kn = {0};
    src = make_source(&sc, true);
    if (src) {
        for (int i = 0; i < 3; i++) draw(src, t, far, NULL);
        draw(src, t, far, &kf);
        draw(src, t, near, &kn);
        cu_clouds_gfx_source.destroy(src);
    }
    /* under a budget between the trimmed and the full bytes: far, every layer fits once trimmed;
     * near, the drawn layers come back whole over the budget (pinned) */
    shot bf = {0}, bn = {0};
    const uint64_t budget = 60000;
    src = make_source_budget(&sc, false, budget);
    if (src) {
        for (int i = 0; i < 3; i++) draw(src, t, far, NULL);
        draw(src, t, far, &bf);
        cu_gfx_frame_begin();
        uint64_t ev = cu_clouds_query_gpu(cu_clouds_source_module(src)).evictions;
        for (int i = 0; i < 5; i++) draw(src, t, far, NULL);
        CHECK_EQ_INT(cu_clouds_query_gpu(cu_clouds_source_module(src)).evictions, ev); /* settled: nothing evicts */
        draw(src, t, near, &bn);
        cu_clouds_gfx_source.destroy(src);
    }
    if (bf.px && kf.px && bn.px && kn.px) {
        CHECK(bf.bytes <= budget);
        CHECK_EQ_INT(bf.bytes, bf.gfx_bytes); /* what is resident (the layers the budget let in), trimmed */
        CHECK(bf.resident >= 6 && bf.min_first == tf.min_first && bf.max_first == tf.max_first);
        CHECK_EQ_INT(diff_px(&bf, &kf), 0);
        CHECK(bn.bytes > budget);
        CHECK_EQ_INT(diff_px(&bn, &kn), 0);
    }
    free(bf.px); free(bn.px);
    if (tf.px && kf.px && tn.px && kn.px && tf2.px && tf3.px) {
        /* far: trimmed, counted exactly; the levels dropped are the difference */
        CHECK(tf.resident == 9 && tn.resident == 9 && kf.resident == 9 && tf3.resident == 9);
        CHECK_EQ_INT(kf.bytes, kf.full);
        CHECK_EQ_INT(kf.max_first, 0);
        CHECK(tf.min_first >= 1);
        CHECK_EQ_INT(tf.bytes, tf.gfx_bytes);
        CHECK_EQ_INT(tf.full, kf.bytes);
        uint64_t dropped = 0;
        for (int f = tf.min_first; f <= tf.max_first; f++) (void)f;
        /* every layer is 128²: bytes = 9 layers' chains from their first level */
        dropped = tf.full - tf.bytes;
        CHECK(dropped >= 9 * (cu_texenc_bytes(CU_TEXENC_LA_RGTC, 128, 128, 0) -
                              cu_texenc_bytes(CU_TEXENC_LA_RGTC, 128, 128, tf.min_first)));
        /* never below the level of the cloud's on-screen size: ~ (2·radius px across) */
        double px_across = 2 * 500.0 / far * (0.5 * H / tan(30 * CU_DEG));
        CHECK_MSG(tf.max_first <= (int)floor(log2(128.0 / px_across)), "first %d for %.1f px across", tf.max_first,
                  px_across);
        printf("mip_trim: far (%.0f m, %.1f px across): %llu of %llu bytes resident (first level kept %d..%d), "
               "near: %llu\n", far, px_across, (unsigned long long)tf.bytes, (unsigned long long)tf.full,
               tf.min_first, tf.max_first, (unsigned long long)tn.bytes);
        /* the frames: the same bytes */
        CHECK_EQ_INT(diff_px(&tf, &kf), 0);
        CHECK_EQ_INT(diff_px(&tn, &kn), 0);
        /* near: every level back in the very frame */
        CHECK_EQ_INT(tn.max_first, 0);
        CHECK_EQ_INT(tn.bytes, tn.full);
        CHECK_EQ_INT(tn.bytes, kn.bytes);
        /* far again: kept for FRAMES − 1 frames, dropped at the FRAMES-th */
        CHECK_EQ_INT(tf2.max_first, 0);
        CHECK(tf3.min_first >= 1);
        CHECK_EQ_INT(tf3.bytes, tf.bytes);
        CHECK_EQ_INT(diff_px(&tf3, &kf), 0);
        CHECK_EQ_INT(d_grows, 9);
        CHECK_EQ_INT(d_trims, 0);
    }
    free(tf.px); free(tn.px); free(tf2.px); free(tf3.px); free(kf.px); free(kn.px);
    cu_gfx_target_destroy(t);
    cu_gfx_session_end(&s);
    cu_scene_free(&sc);
}

/* The bound at its tightest: coming nearer, the layers hold exactly the levels the bound allows
 * (no hysteresis margin), so a sweep from 60 km to 3 km with the cloud in the centre and near the
 * frame's corner (the largest angle off the view axis) must give frames equal byte for byte to
 * those drawn with every level. */
static void draw_at(void *src, cu_target t, const double eye[3], const double look[3], uint8_t *px, uint64_t *bytes) {
    cu_view_desc v = {.fov = 60, .near_plane = 1, .far_plane = 200000};
    memcpy(v.eye, eye, sizeof v.eye);
    memcpy(v.look, look, sizeof v.look);
    cu_frame_desc f = {0};
    f.view = v;
    f.sun_direction[1] = 1;
    f.no_sky = f.no_terrain = true;
    f.cloud_count = cu_clouds_gfx_source.frame(src, &v, &f.clouds);
    cu_error err = {0};
    CHECK(cu_renderer_draw(t, 0, 0, &f, &err) == 0);
    CHECK(cu_gfx_target_read_rgba8(t, px, &err) == 0);
    *bytes = cu_clouds_query_gpu(cu_clouds_source_module(src)).bytes;
}

TEST(mip_trim, sweep_nearer_centre_and_corner_same_frames) {
    cu_scene sc;
    cu_gfx_session s;
    if (!open_scene(&sc, &s)) return;
    cu_target t = cu_gfx_target_make(W, H);
    enum { STEPS = 16 };
    size_t fb = (size_t)W * H * 4;
    uint8_t *a = malloc(2 * STEPS * fb), *b = malloc(2 * STEPS * fb);
    uint64_t ba[2 * STEPS], bb[2 * STEPS];
    for (int pass = 0; pass < 2 && a && b; pass++) {
        void *src = make_source(&sc, pass == 1);
        if (!src) break;
        for (int i = 0; i < 2 * STEPS; i++) {
            int step = i / 2;
            double d = 60000 * pow(3000.0 / 60000, step / (double)(STEPS - 1)); /* 60 km → 3 km */
            double eye[3] = {-d, 1500, 0}, look[3] = {0, 1500, 0};
            if (i & 1) { /* the cloud near the top-right corner: look away from it */
                double off = 0.8 * tan(30 * CU_DEG) * d;
                look[1] = 1500 - off;
                look[2] = -off * 16.0 / 9.0;
            }
            draw_at(src, t, eye, look, (pass ? b : a) + (size_t)i * fb, pass ? &bb[i] : &ba[i]);
        }
        cu_clouds_gfx_source.destroy(src);
    }
    int trimmed = 0, differ = 0;
    for (int i = 0; a && b && i < 2 * STEPS; i++) {
        trimmed += ba[i] < bb[i];
        int n = 0;
        for (size_t p = 0; p < fb; p++) n += a[(size_t)i * fb + p] != b[(size_t)i * fb + p];
        CHECK_MSG(n == 0, "step %d (%s): %d channel values differ", i / 2, i & 1 ? "corner" : "centre", n);
        differ += n > 0;
    }
    CHECK(trimmed >= STEPS / 2); /* most of the sweep is trimmed */
    printf("mip_trim sweep: %d of %d frames drawn from trimmed layers, %d differ\n", trimmed, 2 * STEPS, differ);
    free(a);
    free(b);
    cu_gfx_target_destroy(t);
    cu_gfx_session_end(&s);
    cu_scene_free(&sc);
}
