/* test_runtime_gpu.c — cloud entities drawn by the renderer (docs/contract.md §5, paper §6.2–6.4),
 * on an EGL headless context (llvmpipe here; no display needed).
 *
 * - At every baked observer position the billboard frame (clouds alone, camera = the ring view's
 *   camera, calibrated under mode so that OB = 0 there) equals the baked view within 1/255 per
 *   channel (8-bit straight sRGB) over the cloud's pixels (alpha ≥ 1/255), and alpha within
 *   1/255 everywhere. The paper under mode is measured too (it blends OB = e/90° of the under
 *   view in at the same position) and printed, not asserted.
 * - Below the cloud the frame is the under view from any side (the under layer is world-fixed).
 * - No popping: frames 0.02° of φ apart across every TEB differ no more than elsewhere.
 * - A terrain point under a cloud: the frame with the cloud-shadow map equals the frame with a
 *   uniform shadow of exactly cu_clouds_shadow_at(p) (= the transmittance map there, checked on
 *   the CPU by test_runtime) within 1/255, and is darker than the unshadowed frame.
 * - White over white: a white layer with a baked cloud's soft alpha, drawn magnified, 1:1 and
 *   minified (mipmaps) at sub-pixel offsets over a white background stays white within 1/255;
 *   over a transparent background, colour equals alpha (no bright or dark halo).
 * - A golden frame of the default scene (assets/goldens/clouds_default_320x180.png). Tolerance
 *   (as test_gfx): mean |diff| ≤ 1/255 per channel and at most 0.5 % of the channel values off
 *   by more than 8/255; llvmpipe reproduces it bit for bit. CUMULUS_UPDATE_GOLDENS=1 rewrites it
 *   (and fails, so an update is never silent).
 */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <stb_image.h>

#include "frame/gfx_scene.h"
#include "billboard_gl/cloud_gpu_gl.h"
#include "billboard_gl/cloud_source.h"
#include "cloud_bake/bake.h"
#include "core/image.h"
#include "core/util.h"
#include "tests/test.h"

/* Worst 8-bit difference between two images of the same size (frame vs reference): alpha over
 * every pixel, colour over the pixels whose reference alpha is at least alpha_min/255 (counted in
 * *pixels, may be NULL). The running maxima are updated, not reset. */
static void compare8(const cu_image *frame, const cu_image *ref, int alpha_min, double *worst_rgb, double *worst_a,
                     int *pixels) {
    size_t nb = (size_t)ref->width * (size_t)ref->height * 4;
    uint8_t *a = malloc(nb), *b = malloc(nb);
    if (!a || !b) {
        CHECK_MSG(false, "out of memory");
    } else {
        cu_image_to_rgba8(frame, a);
        cu_image_to_rgba8(ref, b);
        for (size_t p = 0; p < nb; p += 4) {
            *worst_a = fmax(*worst_a, abs((int)a[p + 3] - (int)b[p + 3]));
            if (b[p + 3] < alpha_min) continue;
            if (pixels) (*pixels)++;
            for (int c = 0; c < 3; c++) *worst_rgb = fmax(*worst_rgb, abs((int)a[p + (size_t)c] - (int)b[p + (size_t)c]));
        }
    }
    free(a);
    free(b);
}

static const char *k_scene =
    "{\"version\": 1, \"sun\": {\"direction\": [0.4, 0.8, 0.2]},"
    " \"terrain\": {\"seed\": 3, \"size\": 8000, \"resolution\": 129, \"height\": 300},"
    " \"shadows\": \"physical\", \"runtime\": {\"under\": \"%s\", \"texture_format\": \"rgba16f\"},"
    " \"bake\": {\"views\": 8, \"resolution\": %d, \"voxels\": 32, \"orders\": 2, \"pattern_radius\": 2},"
    " \"clouds\": [{\"name\": \"a\", \"position\": [200, 1500, -100], \"extinction\": 0.01, \"yaw\": 20,"
    "   \"ellipsoids\": [{\"center\": [0, 0, 0], \"radii\": [400, 250, 300], \"density_center\": 1, \"density_surface\": 0.2},"
    "                    {\"center\": [150, 120, 50], \"radii\": [250, 200, 200], \"density_center\": 1, \"density_surface\": 0.3}]}],"
    " \"camera\": {\"eye\": [-3000, 600, 0], \"look\": [0, 1500, 0]}}";

static bool scene_text(cu_scene *s, const char *under, int res) {
    char text[4096];
    snprintf(text, sizeof text, k_scene, under, res);
    cu_error err = {0};
    cu_status st = cu_scene_load_memory(s, text, strlen(text), "test", &err);
    CHECK_MSG(st == 0, "scene: %s", err.msg);
    return st == 0;
}

static bool begin(cu_gfx_session *s) {
    cu_error err = {0};
    cu_status st = cu_gfx_session_begin_headless(s, NULL, &err);
    CHECK_MSG(st == 0, "headless session: %s", err.msg);
    return st == 0;
}

static void upload_all(void) {
    for (int i = 0; i < 1000; i++) {
        cu_gfx_frame_begin();
        if (cu_gfx_query_stats().pending_uploads == 0) break;
    }
}

/* Render the clouds alone from a ring view's camera and compare with the baked view. */
static void baked_positions(const char *under, bool assert_equal) {
    const int R = 65;
    cu_scene sc;
    if (!scene_text(&sc, under, R)) return;
    cu_gfx_session s;
    if (!begin(&s)) { cu_scene_free(&sc); return; }
    cu_error err = {0};
    void *src = NULL;
    cu_status st = cu_clouds_source_make(&sc, &(cu_clouds_source_desc){.keep_images = true, .threads = 2}, &src, &err);
    CHECK_MSG(st == 0, "source: %s", err.msg);
    if (st) goto end;
    cu_clouds *m = cu_clouds_source_module(src);
    cu_world *w = cu_clouds_source_world(src);
    cu_clouds_components cc = cu_clouds_query_components(m);
    cu_iter it = cu_query_iter(w, &(cu_query_desc){.with = {cc.cloud}});
    cu_entity e = {0};
    while (cu_iter_next(&it)) e = it.entities[0];
    CHECK(e.id != 0);
    upload_all();
    cu_target t = cu_gfx_target_make(R, R);
    double worst_rgb = 0, worst_a = 0;
    int pixels = 0;
    for (int k = 0; k < 8; k++) {
        const cu_image *baked = cu_clouds_view_image(m, e, k);
        CHECK(baked != NULL);
        if (!baked) continue;
        cu_bake_view bv;
        CHECK(cu_bake_ring_view(&sc.clouds[0], fmax(cu_cloud_bounding_radius(&sc.clouds[0]), 1.0),
                                &(cu_bake_settings){.views = 8, .resolution = R, .view_distance = 3000}, k, &bv, &err) == 0);
        cu_view_desc v = {.fov = bv.fov, .near_plane = 1, .far_plane = 100000};
        v.eye[0] = bv.eye.x; v.eye[1] = bv.eye.y; v.eye[2] = bv.eye.z;
        for (int c = 0; c < 3; c++) v.look[c] = sc.clouds[0].position[c];
        cu_frame_desc f = {0};
        f.view = v;
        memcpy(f.sun_direction, sc.sun.direction, sizeof f.sun_direction);
        f.no_sky = f.no_terrain = true;
        f.cloud_count = cu_clouds_gfx_source.frame(src, &v, &f.clouds);
        CHECK_EQ_INT(f.cloud_count, 1);
        if (f.cloud_count == 1) CHECK_NEAR(f.clouds[0].weights[0], assert_equal ? 1.0 : f.clouds[0].weights[0], 1e-6);
        cu_image img = {0};
        CHECK(cu_renderer_draw(t, 0, 0, &f, &err) == 0);
        CHECK(cu_gfx_target_read_image(t, &img, &err) == 0);
        if (!img.rgba || img.width != baked->width || img.height != baked->height) {
            CHECK_MSG(false, "sizes differ");
            cu_image_free(&img);
            continue;
        }
        compare8(&img, baked, 1, &worst_rgb, &worst_a, &pixels);
        if (k == 0 && getenv("RT_DUMP")) {
            char pth[700];
            snprintf(pth, sizeof pth, "%s/baked_%s_0.png", cu_test_tmpdir(), under);
            cu_image_write_png(&img, pth, &err);
        }
        cu_image_free(&img);
    }
    printf("under=%s: at the 8 baked positions: worst |frame - baked view| rgb %.0f/255 over %d cloud pixels, alpha %.0f/255\n",
           under, worst_rgb, pixels, worst_a);
    if (assert_equal) {
        CHECK(pixels > 8 * 200);
        CHECK_MSG(worst_rgb <= 1 && worst_a <= 1, "frame vs baked view: rgb %.0f/255, alpha %.0f/255", worst_rgb, worst_a);
    }
    cu_gfx_target_destroy(t);
    cu_clouds_gfx_source.destroy(src);
end:
    cu_gfx_session_end(&s);
    cu_scene_free(&sc);
}

TEST(runtime_gpu, frame_equals_baked_view_at_baked_positions) { baked_positions("calibrated", true); }
TEST(runtime_gpu, paper_under_mode_at_baked_positions_measured) { baked_positions("paper", false); }

/* The GPU cache under a small budget: 8 ring views + the under view of 65² each, a budget
 * of 7 layers while a frame pins 6 (front ±2, under). The camera circles the cloud twice through
 * every baked position and the midpoints between them. Every frame: resident bytes (and the peak)
 * within the budget, each pinned view resident, every quad layer a resident texture. At the baked
 * positions the frame equals the baked view within 1/255 (so a re-uploaded layer is the right
 * image); engine/gfx uploads a texture at the next cu_gfx_frame_begin, so that is one frame
 * later, and in the frame of the re-upload every drawn layer is an uploaded (VALID) texture: a
 * stand-in, never an undefined one (the jumps to the opposite side at the end need views that
 * are not resident in the frame of the jump). Evictions and re-uploads happen, are counted, and each
 * eviction (after the bake) is a "texture-evicted" event. */
static int g_evicted_events;
static void evict_sink(cu_log_level level, const char *tag, const char *msg, void *user) {
    (void)level; (void)user;
    if (!strcmp(tag, "EVENT") && strstr(msg, "\"texture-evicted\"")) g_evicted_events++;
}

TEST(runtime_gpu, small_gpu_budget_circling_camera) {
    const int R = 65;
    cu_scene sc;
    if (!scene_text(&sc, "calibrated", R)) return;
    cu_gfx_session s;
    if (!begin(&s)) { cu_scene_free(&sc); return; }
    cu_error err = {0};
    const uint64_t layer = (uint64_t)R * (uint64_t)R * 11, budget = 7 * layer;
    void *src = NULL;
    cu_status st = cu_clouds_source_make(&sc, &(cu_clouds_source_desc){.threads = 2, .gpu_budget_bytes = budget}, &src, &err);
    CHECK_MSG(st == 0, "source: %s", err.msg);
    if (st) goto end;
    cu_clouds *m = cu_clouds_source_module(src);
    cu_world *w = cu_clouds_source_world(src);
    cu_clouds_components cc = cu_clouds_query_components(m);
    cu_iter it = cu_query_iter(w, &(cu_query_desc){.with = {cc.cloud}});
    cu_entity e = {0};
    while (cu_iter_next(&it)) e = it.entities[0];
    CHECK(e.id != 0);
    upload_all();
    g_evicted_events = 0;
    uint64_t evictions0 = cu_clouds_query_gpu(m).evictions; /* the bake's own uploads may evict */
    cu_log_set_json(true);
    cu_log_set_sink(evict_sink, NULL);
    cu_target t = cu_gfx_target_make(R, R);
    double R0 = fmax(cu_cloud_bounding_radius(&sc.clouds[0]), 1.0);
    double worst_rgb = 0, worst_a = 0;
    int pixels = 0, compared = 0, frames = 0, bad_bytes = 0, bad_pin = 0, bad_layer = 0;
    for (int step = 0; step < 2 * 2 * 8 + 4; step++) {
        /* twice round through the baked positions and the midpoints, then four jumps to the
         * opposite side (views evicted long ago are needed at once: the frame of the jump shows
         * stand-ins while they upload) */
        int k = step < 32 ? (step / 2) % 8 : (step % 2 ? 0 : 4);
        bool mid = step < 32 && step % 2 == 1;
        cu_bake_view a, b;
        CHECK(cu_bake_ring_view(&sc.clouds[0], R0, &(cu_bake_settings){.views = 8, .resolution = R, .view_distance = 3000},
                                k, &a, &err) == 0);
        CHECK(cu_bake_ring_view(&sc.clouds[0], R0, &(cu_bake_settings){.views = 8, .resolution = R, .view_distance = 3000},
                                (k + 1) % 8, &b, &err) == 0);
        cu_view_desc v = {.fov = a.fov, .near_plane = 1, .far_plane = 100000};
        const double *P = sc.clouds[0].position;
        if (mid) { /* halfway round to the next view, same ground distance and height */
            double ax = a.eye.x - P[0], az = a.eye.z - P[2], bx = b.eye.x - P[0], bz = b.eye.z - P[2];
            double r = hypot(ax, az), mx = ax + bx, mz = az + bz, l = hypot(mx, mz);
            v.eye[0] = P[0] + r * mx / l; v.eye[1] = a.eye.y; v.eye[2] = P[2] + r * mz / l;
        } else {
            v.eye[0] = a.eye.x; v.eye[1] = a.eye.y; v.eye[2] = a.eye.z;
        }
        for (int c = 0; c < 3; c++) v.look[c] = P[c];
        cu_frame_desc f = {0};
        f.view = v;
        memcpy(f.sun_direction, sc.sun.direction, sizeof f.sun_direction);
        f.no_sky = f.no_terrain = true;
        cu_gfx_frame_begin();
        f.cloud_count = cu_clouds_gfx_source.frame(src, &v, &f.clouds);
        CHECK_EQ_INT(f.cloud_count, 1);
        frames++;
        for (int q = 0; q < f.cloud_count; q++)
            for (int l = 0; l < 4; l++)
                if (f.clouds[q].weights[l] > 0 && cu_gfx_texture_state(f.clouds[q].layers[l]) != CU_RES_VALID) bad_layer++;
        cu_clouds_gpu_stats g = cu_clouds_query_gpu(m);
        if (g.bytes > budget || g.max_bytes > budget) bad_bytes++;
        const cu_blend_c *bl = cu_get(w, e, cc.blend);
        for (int d = -2; bl && d <= 2; d++)
            if (!cu_clouds_view_texture(m, e, ((bl->view[0] + d) % 8 + 8) % 8)) bad_pin++;
        if (!cu_clouds_view_texture(m, e, 8)) bad_pin++;
        if (mid || f.cloud_count != 1) continue;
        /* the next frame at the same place: layers re-uploaded above are up now */
        cu_gfx_frame_begin();
        f.cloud_count = cu_clouds_gfx_source.frame(src, &v, &f.clouds);
        CHECK_EQ_INT(f.cloud_count, 1);
        if (f.cloud_count != 1) continue;
        /* at the baked position: the frame is the baked view (its CPU copy, which is what a
         * re-upload is made from, so compare with a fresh bake instead: the view of a module
         * that keeps its images) */
        cu_image img = {0};
        CHECK(cu_renderer_draw(t, 0, 0, &f, &err) == 0);
        CHECK(cu_gfx_target_read_image(t, &img, &err) == 0);
        const cu_image *baked = cu_clouds_view_image(m, e, k);
        CHECK(baked != NULL);
        if (baked && img.rgba && img.width == baked->width && img.height == baked->height) {
            compare8(&img, baked, 1, &worst_rgb, &worst_a, &pixels);
            compared++;
        }
        cu_image_free(&img);
    }
    cu_log_set_sink(NULL, NULL);
    cu_log_set_json(false);
    cu_clouds_gpu_stats g = cu_clouds_query_gpu(m);
    cu_clouds_stats cs = cu_clouds_query_stats(m);
    printf("gpu budget %llu bytes (7 layers of 65^2): %d frames circling twice, peak %llu bytes resident, %llu "
           "evictions (%llu while baking), %llu re-uploads, %llu over budget; %d baked positions: rgb %.0f/255 "
           "alpha %.0f/255\n",
           (unsigned long long)budget, frames, (unsigned long long)g.max_bytes, (unsigned long long)g.evictions,
           (unsigned long long)evictions0,
           (unsigned long long)g.reuploads, (unsigned long long)g.over_budget, compared, worst_rgb, worst_a);
    CHECK_EQ_INT(bad_bytes, 0);
    CHECK_EQ_INT(bad_pin, 0);
    CHECK_EQ_INT(bad_layer, 0);
    CHECK(g.max_bytes <= budget && g.budget_bytes == budget);
    CHECK_EQ_INT((int)g.over_budget, 0);
    CHECK(g.evictions > 0 && g.reuploads > 0);
    CHECK_EQ_INT((int)cs.evictions, (int)g.evictions);
    CHECK_EQ_INT(g_evicted_events, (int)(g.evictions - evictions0));
    CHECK(g_evicted_events > 0);
    CHECK_EQ_INT(compared, 20);
    CHECK(pixels > 20 * 200);
    CHECK_MSG(worst_rgb <= 1 && worst_a <= 1, "frame vs baked view: rgb %.0f/255, alpha %.0f/255", worst_rgb, worst_a);
    cu_gfx_target_destroy(t);
    cu_clouds_gfx_source.destroy(src);
end:
    cu_gfx_session_end(&s);
    cu_scene_free(&sc);
}

/* The editor's entry point (cu_clouds_source_reload): a running source takes an edited scene with
 * one more cloud; only the new cloud bakes, the old one keeps its layer textures, and the next
 * frames draw both. */
TEST(runtime_gpu, source_reload_adds_a_cloud) {
    const int R = 33;
    cu_scene sc, s2;
    if (!scene_text(&sc, "calibrated", R)) return;
    if (!scene_text(&s2, "calibrated", R)) { cu_scene_free(&sc); return; }
    /* s2 = sc + a copy of its cloud, renamed and moved (another height: its own bake) */
    cu_cloud_desc *nc = realloc(s2.clouds, 2 * sizeof *nc);
    CHECK(nc != NULL);
    if (!nc) { cu_scene_free(&sc); cu_scene_free(&s2); return; }
    s2.clouds = nc;
    CHECK(cu_reflect_copy(&cu_type_cloud, &s2.clouds[1], &s2.clouds[0]));
    s2.cloud_count = 2;
    snprintf(s2.clouds[1].name, sizeof s2.clouds[1].name, "b");
    s2.clouds[1].position[0] += 1500;
    s2.clouds[1].position[1] += 300;
    cu_gfx_session s;
    if (!begin(&s)) { cu_scene_free(&sc); cu_scene_free(&s2); return; }
    cu_error err = {0};
    void *src = NULL;
    cu_status st = cu_clouds_source_make(&sc, &(cu_clouds_source_desc){.threads = 2}, &src, &err);
    CHECK_MSG(st == 0, "source: %s", err.msg);
    if (st) goto end;
    cu_clouds *m = cu_clouds_source_module(src);
    cu_world *w = cu_clouds_source_world(src);
    cu_view_desc v = {.fov = 60, .near_plane = 1, .far_plane = 100000, .eye = {-4000, 600, 0}, .look = {700, 1600, -100}};
    const cu_cloud_quad *q = NULL;
    upload_all();
    CHECK_EQ_INT(cu_clouds_gfx_source.frame(src, &v, &q), 1);
    cu_clouds_textures t0 = cu_clouds_query_textures(m);
    int changed = -1;
    CHECK_EQ_INT(cu_clouds_source_reload(src, &s2, &changed, &err), 0);
    CHECK_EQ_INT(changed, 1);
    CHECK_EQ_INT(cu_clouds_query_set(m, 0).state, CU_VIEWS_FULL); /* a keeps its views */
    CHECK(cu_clouds_bake_all(m, w, 60));
    upload_all();
    int n = cu_clouds_gfx_source.frame(src, &v, &q);
    CHECK_EQ_INT(n, 2);
    for (int i = 0; i < n; i++)
        for (int l = 0; l < 4; l++)
            if (q[i].weights[l] > 0) CHECK(cu_gfx_texture_state(q[i].layers[l]) == CU_RES_VALID);
    cu_clouds_textures t1 = cu_clouds_query_textures(m);
    CHECK_EQ_INT(t1.layers, 2 * t0.layers);
    CHECK_EQ_INT((int)(t1.layers_made - t0.layers_made), t0.layers); /* only b's layers were made */
    cu_clouds_gfx_source.destroy(src);
end:
    cu_gfx_session_end(&s);
    cu_scene_free(&sc);
    cu_scene_free(&s2);
}

/* Straight below the centre (looking up, paper under mode: OB = 1) the frame is the under view,
 * whichever side the observer came from: the under layer stays world-fixed on the yawed quad. */
TEST(runtime_gpu, frame_below_equals_under_view_from_any_side) {
    const int R = 65;
    cu_scene sc;
    if (!scene_text(&sc, "paper", R)) return;
    cu_gfx_session s;
    if (!begin(&s)) { cu_scene_free(&sc); return; }
    cu_error err = {0};
    void *src = NULL;
    cu_status st = cu_clouds_source_make(&sc, &(cu_clouds_source_desc){.keep_images = true, .threads = 2}, &src, &err);
    CHECK_MSG(st == 0, "source: %s", err.msg);
    if (st) goto end;
    cu_clouds *m = cu_clouds_source_module(src);
    cu_iter it = cu_query_iter(cu_clouds_source_world(src), &(cu_query_desc){.with = {cu_clouds_query_components(m).cloud}});
    cu_entity e = {0};
    while (cu_iter_next(&it)) e = it.entities[0];
    const cu_image *under = cu_clouds_view_image(m, e, 8);
    CHECK(under != NULL);
    upload_all();
    cu_target t = cu_gfx_target_make(R, R);
    cu_bake_view uv;
    CHECK(cu_bake_under_view(&sc.clouds[0], fmax(cu_cloud_bounding_radius(&sc.clouds[0]), 1.0), R, &uv, &err) == 0);
    double phis[] = {0, 77, 135, 200, 310};
    double worst = 0, worst_a = 0;
    for (int k = 0; under && k < 5; k++) {
        double a = phis[k] * CU_DEG, eps = 0.01;
        cu_view_desc v = {.fov = uv.fov, .near_plane = 1, .far_plane = 100000};
        v.eye[0] = uv.eye.x + eps * cos(a); v.eye[1] = uv.eye.y; v.eye[2] = uv.eye.z + eps * sin(a);
        for (int c = 0; c < 3; c++) v.look[c] = sc.clouds[0].position[c];
        cu_frame_desc f = {0};
        f.view = v;
        f.sun_direction[1] = 1;
        f.no_sky = f.no_terrain = true;
        f.cloud_count = cu_clouds_gfx_source.frame(src, &v, &f.clouds);
        CHECK_EQ_INT(f.cloud_count, 1);
        if (f.cloud_count != 1) continue;
        CHECK(f.clouds[0].weights[3] > 0.999);
        cu_image img = {0};
        CHECK(cu_renderer_draw(t, 0, 0, &f, &err) == 0 && cu_gfx_target_read_image(t, &img, &err) == 0);
        if (!img.rgba) continue;
        /* colour compared where the under view's alpha is >= 8/255: the under layer's weight is
         * 1 − 1e-6-ish, not exactly 1 */
        compare8(&img, under, 8, &worst, &worst_a, NULL);
        cu_image_free(&img);
    }
    printf("below the cloud from 5 sides: worst |frame - under view| rgb %.0f/255, alpha %.0f/255\n", worst, worst_a);
    CHECK_MSG(worst <= 2 && worst_a <= 2, "under view not world-fixed: rgb %.0f/255 alpha %.0f/255", worst, worst_a);
    cu_gfx_target_destroy(t);
    cu_clouds_gfx_source.destroy(src);
end:
    cu_gfx_session_end(&s);
    cu_scene_free(&sc);
}

/* No popping: frames 0.02° of φ apart, straddling each TEB (|a| = d/2, where front and near
 * swap), differ no more than frames 0.02° apart elsewhere (+1/255), and at most 3/255. */
TEST(runtime_gpu, no_popping_across_tebs) {
    cu_scene sc;
    if (!scene_text(&sc, "paper", 64)) return;
    cu_gfx_session s;
    if (!begin(&s)) { cu_scene_free(&sc); return; }
    cu_error err = {0};
    void *src = NULL;
    cu_status st = cu_clouds_source_make(&sc, &(cu_clouds_source_desc){.threads = 2, .shadows = CU_CLOUDS_SHADOWS_OFF}, &src, &err);
    CHECK_MSG(st == 0, "%s", err.msg);
    if (st) goto end;
    upload_all();
    const int W = 96, H = 96;
    cu_target t = cu_gfx_target_make(W, H);
    uint8_t *a = malloc((size_t)W * (size_t)H * 4), *b = malloc((size_t)W * (size_t)H * 4);
    int worst_teb = 0, worst_mid = 0;
    for (int k = 0; k < 8; k++)
        for (int teb = 0; teb < 2; teb++) {
            double phi0 = k * 45.0 + (teb ? 22.5 : 10.0);
            for (int side = 0; side < 2; side++) {
                double ph = (phi0 + (side ? 0.01 : -0.01)) * CU_DEG;
                cu_view_desc v = {.fov = 30, .near_plane = 1, .far_plane = 100000};
                v.eye[0] = 200 + 2800 * cos(ph); v.eye[1] = 600; v.eye[2] = -100 + 2800 * sin(ph);
                v.look[0] = 200; v.look[1] = 1500; v.look[2] = -100;
                cu_frame_desc f = {0};
                f.view = v;
                f.sun_direction[1] = 1;
                f.use_background = true;
                f.background[2] = f.background[3] = 1;
                f.cloud_count = cu_clouds_gfx_source.frame(src, &v, &f.clouds);
                CHECK(cu_renderer_draw(t, 0, 0, &f, &err) == 0 && cu_gfx_target_read_rgba8(t, side ? b : a, &err) == 0);
            }
            int d = 0;
            for (int p = 0; p < W * H * 4; p++) d = abs(a[p] - b[p]) > d ? abs(a[p] - b[p]) : d;
            if (teb) worst_teb = d > worst_teb ? d : worst_teb;
            else worst_mid = d > worst_mid ? d : worst_mid;
        }
    printf("frames 0.02 deg apart: worst across a TEB %d/255, elsewhere %d/255\n", worst_teb, worst_mid);
    CHECK_MSG(worst_teb <= worst_mid + 1 && worst_teb <= 3, "popping at a TEB: %d/255 (elsewhere %d/255)", worst_teb, worst_mid);
    free(a);
    free(b);
    cu_gfx_target_destroy(t);
    cu_clouds_gfx_source.destroy(src);
end:
    cu_gfx_session_end(&s);
    cu_scene_free(&sc);
}

/* The centre pixel of the frame (odd size, camera looking straight down at p). */
static bool centre_pixel(cu_target t, const cu_frame_desc *f, uint8_t out[4]) {
    cu_error err = {0};
    int W = 0, H = 0;
    cu_gfx_target_size(t, &W, &H);
    uint8_t *px = malloc((size_t)W * (size_t)H * 4);
    bool ok = px && cu_renderer_draw(t, 0, 0, f, &err) == 0 && cu_gfx_target_read_rgba8(t, px, &err) == 0;
    if (ok) memcpy(out, px + 4 * ((size_t)(H / 2) * (size_t)W + (size_t)(W / 2)), 4);
    free(px);
    return ok;
}

TEST(runtime_gpu, terrain_under_cloud_darkened_by_map_transmittance) {
    cu_scene sc;
    if (!scene_text(&sc, "paper", 48)) return;
    cu_gfx_session s;
    if (!begin(&s)) { cu_scene_free(&sc); return; }
    cu_error err = {0};
    cu_gfx_scene gs;
    cu_status st = cu_gfx_scene_make(&gs, &sc, &cu_clouds_gfx_source, &err);
    CHECK_MSG(st == 0, "scene: %s", err.msg);
    if (st) goto end;
    cu_clouds *m = cu_clouds_source_module(gs.clouds_user);
    cu_clouds_shadow_map sm = cu_clouds_query_shadow(m);
    CHECK(sm.texture != 0 && sm.lit != NULL);
    if (!sm.lit) goto scene_end;
    upload_all();
    /* the darkest texel centre of the ground map, and a half-lit one */
    int best = 0, half = -1;
    for (int i = 0; i < sm.width * sm.height; i++) {
        if (sm.lit[i] < sm.lit[best]) best = i;
        if (half < 0 && sm.lit[i] > 0.45 && sm.lit[i] < 0.75) half = i;
    }
    int picks[2] = {best, half};
    cu_target t = cu_gfx_target_make(33, 33);
    for (int q = 0; q < 2; q++) {
        if (picks[q] < 0) continue;
        int i = picks[q] % sm.width, j = picks[q] / sm.width;
        double x = sm.origin[0] + (i + 0.5) * sm.extent[0] / sm.width, z = sm.origin[1] + (j + 0.5) * sm.extent[1] / sm.height;
        cu_v3 p = cu_v3_make(x, cu_clouds_ground_height(m, x, z), z);
        double lit = cu_clouds_shadow_at(m, p);
        CHECK_NEAR(lit, sm.lit[picks[q]], 1e-6);
        cu_view_desc v = {.eye = {x, p.y + 300, z + 1e-3}, .look = {x, p.y, z}, .fov = 2, .near_plane = 1, .far_plane = 10000};
        cu_frame_desc with = cu_gfx_scene_frame(&gs, &v); /* the cloud source's shadow hook */
        CHECK(with.shadow.id == sm.texture);
        cu_frame_desc none = with, uni = with;
        none.shadow.id = 0;
        float val = (float)lit;
        cu_texture ut = cu_gfx_texture_make(&(cu_texture_desc){.width = 1, .height = 1, .format = CU_PIXEL_R32F, .data = &val});
        upload_all();
        uni.shadow = ut;
        uni.shadow_origin[0] = x - 1e5; uni.shadow_origin[1] = z - 1e5;
        uni.shadow_extent[0] = uni.shadow_extent[1] = 2e5;
        uint8_t a[4], b[4], c[4];
        CHECK(centre_pixel(t, &with, a) && centre_pixel(t, &uni, b) && centre_pixel(t, &none, c));
        int d = 0;
        for (int k = 0; k < 3; k++) d = abs(a[k] - b[k]) > d ? abs(a[k] - b[k]) : d;
        printf("ground point (%.1f, %.1f, %.1f): map lit %.4f; pixel with map %d,%d,%d, uniform %.4f %d,%d,%d, unshadowed %d,%d,%d\n",
               p.x, p.y, p.z, lit, a[0], a[1], a[2], lit, b[0], b[1], b[2], c[0], c[1], c[2]);
        CHECK_MSG(d <= 1, "shadowed pixel differs from the uniform-shadow pixel by %d/255", d);
        if (lit < 0.8) CHECK(a[1] + 2 < c[1]);
        cu_gfx_texture_destroy(ut);
    }
    CHECK(sm.lit[best] < 0.6);
    cu_gfx_target_destroy(t);
scene_end:
    cu_gfx_scene_destroy(&gs);
end:
    cu_gfx_session_end(&s);
    cu_scene_free(&sc);
}

TEST(runtime_gpu, white_cloud_over_white_sky_has_no_fringe) {
    cu_scene sc;
    if (!scene_text(&sc, "paper", 64)) return;
    cu_gfx_session s;
    if (!begin(&s)) { cu_scene_free(&sc); return; }
    cu_error err = {0};
    void *src = NULL;
    cu_status st = cu_clouds_source_make(&sc, &(cu_clouds_source_desc){.keep_images = true, .threads = 2, .shadows = CU_CLOUDS_SHADOWS_OFF}, &src, &err);
    CHECK_MSG(st == 0, "%s", err.msg);
    if (st) goto end;
    cu_clouds *m = cu_clouds_source_module(src);
    cu_iter it = cu_query_iter(cu_clouds_source_world(src), &(cu_query_desc){.with = {cu_clouds_query_components(m).cloud}});
    cu_entity e = {0};
    while (cu_iter_next(&it)) e = it.entities[0];
    const cu_image *baked = cu_clouds_view_image(m, e, 0);
    CHECK(baked != NULL);
    if (!baked) goto src_end;
    /* white, the baked cloud's soft alpha, premultiplied: rgb = alpha */
    cu_image white = {0};
    cu_image_alloc(&white, baked->width, baked->height);
    for (int p = 0; p < baked->width * baked->height; p++)
        for (int c = 0; c < 4; c++) white.rgba[4 * p + c] = baked->rgba[4 * p + 3];
    /* the RGBA16F layer, then the compact ones (core/texenc.h) of the same image */
    for (int form = 0; form < 3; form++) {
        cu_texture layer = {0};
        if (form == 0) {
            layer = cu_gfx_texture_make_layer(&white);
        } else {
            cu_texenc enc;
            CHECK(cu_texenc_encode(&white, form == 1 ? CU_TEXENC_LA_RGTC : CU_TEXENC_BC3, &enc, &err) == 0);
            layer = cu_gfx_texture_make_encoded(&enc, 0);
            cu_texenc_free(&enc);
        }
        upload_all();
        CHECK(cu_gfx_texture_state(layer) == CU_RES_VALID);
        const int W = 96, H = 96;
        cu_target t = cu_gfx_target_make(W, H);
        double worst_white = 0, worst_black = 0;
        double dist[] = {300, 1100, 2600, 7000, 20000}; /* magnified .. minified 1:16 */
        for (int di = 0; di < 5; di++)
            for (int off = 0; off < 3; off++) {
                cu_cloud_quad q = {.center = {0, 0, 0}, .half_size = {100, 100}, .yaw = 0.3f, .tilt = 0.1f,
                                   .layers = {layer}, .weights = {1, 0, 0, 0}};
                q.center[2] = (float)(off * 0.37);
                cu_frame_desc f = {0};
                f.view = (cu_view_desc){.eye = {dist[di], 30, 7}, .look = {0, 0, 0}, .fov = 20, .near_plane = 1, .far_plane = 1e5};
                f.sun_direction[1] = 1;
                f.clouds = &q;
                f.cloud_count = 1;
                f.no_terrain = true;
                f.use_background = true;
                for (int bg = 0; bg < 2; bg++) {
                    for (int c = 0; c < 4; c++) f.background[c] = bg == 0 ? 1.0f : 0.0f; /* white sky; transparent */
                    cu_image img = {0};
                    CHECK(cu_renderer_draw(t, 0, 0, &f, &err) == 0 && cu_gfx_target_read_image(t, &img, &err) == 0);
                    if (!img.rgba) continue;
                    double cover = 0;
                    for (int p = 0; p < W * H; p++) {
                        const float *v = img.rgba + 4 * p;
                        for (int c = 0; c < 3; c++) {
                            if (bg == 0) worst_white = fmax(worst_white, fabs(v[c] - 1.0));
                            else cover += v[c] / 3, worst_black = fmax(worst_black, fabs(v[c] - v[3])); /* white: rgb = alpha */
                        }
                    }
                    if (bg == 1) CHECK(cover > 1); /* the cloud is on screen */
                    cu_image_free(&img);
                }
            }
        static const char *forms[3] = {"rgba16f", "la-rgtc", "bc3"};
        printf("%s: white over white: worst |frame - 1| %.5f (linear); over transparent: worst |rgb - alpha| %.5f (linear)\n",
               forms[form], worst_white, worst_black);
        /* bc3 is measured, not asserted: its colour (BC1, 5:6:5 endpoints, 4 steps) and its alpha
         * (BC4) round apart, which is a fringe (docs/sky_scale.md §1: why it is not the default) */
        if (form != 2) {
            CHECK_MSG(worst_white <= 1.0 / 255, "%s white over white: a fringe of %.4f", forms[form], worst_white);
            CHECK_MSG(worst_black <= 1.0 / 255, "%s white over transparent: |rgb - alpha| %.4f", forms[form], worst_black);
        }
        cu_gfx_target_destroy(t);
        cu_gfx_texture_destroy(layer);
    }
    cu_image_free(&white);
src_end:
    cu_clouds_gfx_source.destroy(src);
end:
    cu_gfx_session_end(&s);
    cu_scene_free(&sc);
}


/* The default scene from its own camera with the full default bake (32 views, 256 px): with its
 * default compact layers, and with "rgba16f" layers against the golden made before the compact
 * formats existed (the rgba16f path keeps those frames bit for bit on llvmpipe). */
TEST(runtime_gpu, default_scene_frame_matches_golden) {
    cu_scene sc;
    cu_error err = {0};
    if (cu_scene_load_default(&sc, &err)) { CHECK_MSG(false, "%s", err.msg); return; }
    cu_gfx_session s;
    if (!begin(&s)) { cu_scene_free(&sc); return; }
    static const char *goldens[2] = {"clouds_default_320x180.png", "clouds_default_rgba16f_320x180.png"};
    for (int g = 0; g < 2; g++) {
        if (g == 1) sc.runtime.texture_format = CU_TEXTURE_RGBA16F;
        cu_gfx_scene gs;
        cu_status st = cu_gfx_scene_make(&gs, &sc, &cu_clouds_gfx_source, &err);
        CHECK_MSG(st == 0, "%s", err.msg);
        if (st) continue;
        upload_all();
        const int W = 320, H = 180;
        cu_target t = cu_gfx_target_make(W, H);
        cu_view_desc v = {.fov = sc.camera.fov, .near_plane = sc.camera.near_plane, .far_plane = sc.camera.far_plane};
        memcpy(v.eye, sc.camera.eye, sizeof v.eye);
        memcpy(v.look, sc.camera.look, sizeof v.look);
        cu_frame_desc f = cu_gfx_scene_frame(&gs, &v);
        f.cloud_count = cu_clouds_gfx_source.frame(gs.clouds_user, &v, &f.clouds);
        CHECK_EQ_INT(f.cloud_count, sc.cloud_count);
        uint8_t *px = malloc((size_t)W * (size_t)H * 4);
        CHECK(cu_renderer_draw(t, 0, 0, &f, &err) == 0 && cu_gfx_target_read_rgba8(t, px, &err) == 0);
        cu_test_check_golden(goldens[g], px, W, H);
        free(px);
        cu_gfx_target_destroy(t);
        cu_gfx_scene_destroy(&gs);
    }
    cu_gfx_session_end(&s);
    cu_scene_free(&sc);
}

/* Compact layers (docs/sky_scale.md §1): frames of the default scene (its camera and three more
 * over the terrain, 640×360) with each compact runtime.texture_format against the same frames with
 * "rgba16f" layers, per 8-bit sRGB channel value: the mean and the 99th percentile of |diff| over
 * the pixels that show a cloud (the rgba16f frame differs from the cloudless one) and over all;
 * and the GPU bytes of one 256² cloud's layers (32 ring views + the under view; the transmittance
 * map stays on the CPU, the ground's shadow map is one shared texture). The default format must
 * stay within 1.5/255 mean and 6/255 at the 99th percentile, and 3 MiB per cloud. */
TEST(runtime_gpu, compact_layers_against_rgba16f_frames) {
    cu_scene sc;
    cu_error err = {0};
    if (cu_scene_load_default(&sc, &err)) { CHECK_MSG(false, "%s", err.msg); return; }
    CHECK_EQ_INT(sc.runtime.texture_format, CU_TEXTURE_LA_RGTC); /* the default */
    cu_gfx_session s;
    if (!begin(&s)) { cu_scene_free(&sc); return; }
    cu_gfx_scene gs;
    if (cu_gfx_scene_make(&gs, &sc, NULL, &err)) { CHECK_MSG(false, "%s", err.msg); cu_gfx_session_end(&s); cu_scene_free(&sc); return; }
    enum { W = 640, H = 360, NV = 4 };
    static const double eyes[NV][3] = {{-4200, 1000, -1800}, {-2500, 2300, 3500}, {3000, 2100, -2500}, {-300, 1150, 150}};
    static const double looks[NV][3] = {{600, 800, 800}, {0, 1600, 500}, {0, 1600, 500}, {-200, 1800, 450}};
    /* the last run takes the la-rgtc layers from the encoded-layer cache the second one filled */
    static const int formats[4] = {CU_TEXTURE_RGBA16F, CU_TEXTURE_LA_RGTC, CU_TEXTURE_BC3, CU_TEXTURE_LA_RGTC};
    static const char *names[4] = {"rgba16f", "la-rgtc", "bc3", "la-rgtc (cached)"};
    char cache[700];
    snprintf(cache, sizeof cache, "%s/compact-cache", cu_test_tmpdir());
    size_t frame_bytes = (size_t)W * H * 4;
    uint8_t *frames[4][NV] = {{0}}, *empty[NV] = {0};
    cu_target t = cu_gfx_target_make(W, H);
    for (int fi = 0; fi < 4; fi++) {
        sc.runtime.texture_format = formats[fi];
        void *src = NULL;
        double t0 = cu_wall_seconds();
        cu_status st = cu_clouds_source_make(&sc, &(cu_clouds_source_desc){.cache_dir = cache, .threads = 2}, &src, &err);
        CHECK_MSG(st == 0, "%s", err.msg);
        if (st) continue;
        upload_all();
        double t_make = cu_wall_seconds() - t0; /* bake or load, encode or take from the cache, upload */
        cu_clouds *m = cu_clouds_source_module(src);
        for (int k = 0; k < NV; k++) {
            cu_view_desc v = {.fov = sc.camera.fov, .near_plane = sc.camera.near_plane, .far_plane = sc.camera.far_plane};
            memcpy(v.eye, eyes[k], sizeof v.eye);
            memcpy(v.look, looks[k], sizeof v.look);
            cu_frame_desc f = cu_gfx_scene_frame(&gs, &v);
            f.cloud_count = cu_clouds_gfx_source.frame(src, &v, &f.clouds);
            upload_all();
            f.cloud_count = cu_clouds_gfx_source.frame(src, &v, &f.clouds); /* every layer uploaded */
            frames[fi][k] = malloc(frame_bytes);
            CHECK(frames[fi][k] && cu_renderer_draw(t, 0, 0, &f, &err) == 0 && cu_gfx_target_read_rgba8(t, frames[fi][k], &err) == 0);
            if (getenv("RT_DUMP") && frames[fi][k]) {
                char pth[800];
                snprintf(pth, sizeof pth, "%s/compact_%s_%d.png", cu_test_tmpdir(), names[fi], k);
                cu_png_write_rgba8(pth, W, H, 4, frames[fi][k], &err);
            }
            if (fi == 0) {
                f.cloud_count = 0;
                empty[k] = malloc(frame_bytes);
                CHECK(empty[k] && cu_renderer_draw(t, 0, 0, &f, &err) == 0 && cu_gfx_target_read_rgba8(t, empty[k], &err) == 0);
            }
        }
        /* the layers of one full cloud (32 ring views + under view at 256²) in this format */
        uint64_t per_cloud = 33 * cu_clouds_layer_gpu_bytes(formats[fi], 256, 256);
        cu_clouds_gpu_stats g = cu_clouds_query_gpu(m);
        printf("%s: %llu bytes (%.2f MiB) of layers per 256² cloud; this run: %llu bytes in %d layers\n", names[fi],
               (unsigned long long)per_cloud, per_cloud / 1048576.0, (unsigned long long)g.bytes, g.resident);
        if (formats[fi] == CU_TEXTURE_LA_RGTC) CHECK(per_cloud <= 3u * 1048576u);
        /* the GPU cache counts exactly the bytes of the textures it holds (engine/gfx's sizes) */
        uint64_t exact = 0;
        int textures = 0;
        cu_iter it = cu_query_iter(cu_clouds_source_world(src), &(cu_query_desc){.with = {cu_clouds_query_components(m).cloud}});
        while (cu_iter_next(&it))
            for (int i = 0; i < it.count; i++)
                for (int k = 0; k <= 64; k++) {
                    uint32_t id = cu_clouds_view_texture(m, it.entities[i], k);
                    if (id) exact += cu_gfx_texture_bytes((cu_texture){id}), textures++;
                }
        cu_clouds_gpu_stats g2 = cu_clouds_query_gpu(m);
        CHECK_EQ_INT(textures, g2.resident);
        if (formats[fi] != CU_TEXTURE_RGBA16F) /* rgba16f: the cache's estimate w·h·11 (half floats + mips) */
            CHECK_MSG(exact == g2.bytes, "%s: the cache counts %llu bytes, the textures hold %llu", names[fi],
                  (unsigned long long)g2.bytes, (unsigned long long)exact);
        const cu_clouds_gl_layers *ly = cu_clouds_source_layers(src);
        printf("  layers encoded %llu, from the encoded-layer cache %llu; source made and uploaded in %.2f s%s\n",
               (unsigned long long)ly->encoded, (unsigned long long)ly->cache_hits, t_make, fi == 0 ? " (the bake)" : "");
        if (fi == 3) CHECK(ly->cache_hits > 0 && ly->encoded == 0);
        cu_clouds_gfx_source.destroy(src);
    }
    for (int k = 0; k < NV; k++) /* layers from the cache draw the same frames */
        CHECK(frames[1][k] && frames[3][k] && memcmp(frames[1][k], frames[3][k], frame_bytes) == 0);
    for (int fi = 1; fi < 3; fi++) {
        if (!frames[0][0] || !frames[fi][0]) continue;
        uint64_t hist[2][256] = {{0}}, n[2] = {0};
        double sum[2] = {0};
        for (int k = 0; k < NV; k++) {
            if (!frames[fi][k] || !frames[0][k] || !empty[k]) continue;
            for (size_t p = 0; p < frame_bytes; p += 4) {
                bool cloud = memcmp(frames[0][k] + p, empty[k] + p, 3) != 0;
                for (int c = 0; c < 3; c++) {
                    int d = abs((int)frames[fi][k][p + (size_t)c] - (int)frames[0][k][p + (size_t)c]);
                    for (int a = 0; a < 2; a++) {
                        if (a == 1 && !cloud) continue;
                        hist[a][d]++; n[a]++; sum[a] += d;
                    }
                }
            }
        }
        double mean[2], p99[2];
        int maxd[2];
        for (int a = 0; a < 2; a++) {
            mean[a] = n[a] ? sum[a] / (double)n[a] : 0;
            uint64_t acc = 0;
            p99[a] = 0;
            maxd[a] = 0;
            for (int d = 0; d < 256; d++) {
                if (hist[a][d]) maxd[a] = d;
                if (acc < (uint64_t)(0.99 * (double)n[a]) && acc + hist[a][d] >= (uint64_t)(0.99 * (double)n[a])) p99[a] = d;
                acc += hist[a][d];
            }
        }
        printf("%s against rgba16f, %d frames %dx%d: cloud pixels (%.1f %%): mean %.3f/255, p99 %.0f/255, max %d/255; "
               "all pixels: mean %.3f/255, p99 %.0f/255\n", names[fi], NV, W, H, n[0] ? 100.0 * (double)n[1] / (double)n[0] : 0,
               mean[1], p99[1], maxd[1], mean[0], p99[0]);
        CHECK(n[1] > 0);
        if (formats[fi] == CU_TEXTURE_LA_RGTC) {
            CHECK_MSG(mean[1] <= 1.5 && p99[1] <= 6, "%s: mean %.3f/255, p99 %.0f/255 over cloud pixels", names[fi], mean[1], p99[1]);
        }
    }
    for (int k = 0; k < NV; k++) {
        for (int fi = 0; fi < 4; fi++) free(frames[fi][k]);
        free(empty[k]);
    }
    cu_gfx_target_destroy(t);
    cu_gfx_scene_destroy(&gs);
    cu_gfx_session_end(&s);
    cu_scene_free(&sc);
}

/* ---- split ambient light (docs/time_of_day.md §7) ---- */

enum { SPLIT_W = 640, SPLIT_H = 360, SPLIT_NV = 4 };

/* The four views of compact_layers_against_rgba16f_frames from the cloud source src (NULL: no
 * clouds) into out[k] (malloc'ed RGBA8). */
static void split_frames(cu_gfx_scene *gs, void *src, cu_target t, uint8_t **out) {
    static const double eyes[SPLIT_NV][3] = {{-4200, 1000, -1800}, {-2500, 2300, 3500}, {3000, 2100, -2500}, {-300, 1150, 150}};
    static const double looks[SPLIT_NV][3] = {{600, 800, 800}, {0, 1600, 500}, {0, 1600, 500}, {-200, 1800, 450}};
    cu_error err = {0};
    for (int k = 0; k < SPLIT_NV; k++) {
        cu_view_desc v = {.fov = 60, .near_plane = 0.5, .far_plane = 200000};
        memcpy(v.eye, eyes[k], sizeof v.eye);
        memcpy(v.look, looks[k], sizeof v.look);
        cu_frame_desc f = cu_gfx_scene_frame(gs, &v);
        if (src) {
            f.cloud_count = cu_clouds_gfx_source.frame(src, &v, &f.clouds);
            upload_all();
            f.cloud_count = cu_clouds_gfx_source.frame(src, &v, &f.clouds);
        }
        out[k] = malloc((size_t)SPLIT_W * SPLIT_H * 4);
        CHECK(out[k] && cu_renderer_draw(t, 0, 0, &f, &err) == 0 && cu_gfx_target_read_rgba8(t, out[k], &err) == 0);
    }
}

/* |a − ref| per 8-bit channel over the cloud pixels (ref differs from empty): mean and 99th percentile. */
static void split_error(uint8_t **a, uint8_t **ref, uint8_t **empty, double *mean, int *p99, int *maxd) {
    uint64_t hist[256] = {0}, n = 0;
    double sum = 0;
    for (int k = 0; k < SPLIT_NV; k++)
        for (size_t p = 0; a[k] && ref[k] && empty[k] && p < (size_t)SPLIT_W * SPLIT_H * 4; p += 4) {
            if (!memcmp(ref[k] + p, empty[k] + p, 3)) continue;
            for (int c = 0; c < 3; c++) {
                int d = abs((int)a[k][p + (size_t)c] - (int)ref[k][p + (size_t)c]);
                hist[d]++, n++, sum += d;
            }
        }
    *mean = n ? sum / (double)n : 0;
    *p99 = *maxd = 0;
    uint64_t acc = 0;
    for (int d = 0; d < 256; d++) {
        if (hist[d]) *maxd = d;
        if (acc < (uint64_t)(0.99 * (double)n) && acc + hist[d] >= (uint64_t)(0.99 * (double)n)) *p99 = d;
        acc += hist[d];
    }
    CHECK(n > 0);
}

/* The default scene with sun.ambient_layout "split": its frames with the scene's ambient light
 * against the mixed bake's (the frames of today's default layout: photon noise apart, the same
 * light), and, at the scene's ambient light and at a coloured sky and ground set at run time
 * (cu_gfx_scene_set_ambient, no bake), each compact format against rgba16f; la-rgtc must keep the
 * targets of compact_layers_against_rgba16f_frames (1.5/255 mean, 6/255 p99, 3 MiB per cloud). */
TEST(runtime_gpu, split_ambient_layers_against_rgba16f_frames) {
    cu_scene sc;
    cu_error err = {0};
    if (cu_scene_load_default(&sc, &err)) { CHECK_MSG(false, "%s", err.msg); return; }
    cu_gfx_session s;
    if (!begin(&s)) { cu_scene_free(&sc); return; }
    enum { RUNS = 4 };
    static const int formats[RUNS] = {CU_TEXTURE_RGBA16F, CU_TEXTURE_LA_RGTC, CU_TEXTURE_BC3, CU_TEXTURE_RGBA16F};
    static const int layouts[RUNS] = {CU_AMBIENT_SPLIT, CU_AMBIENT_SPLIT, CU_AMBIENT_SPLIT, CU_AMBIENT_MIXED};
    static const char *names[RUNS] = {"split rgba16f", "split la-rgtc", "split bc3", "mixed rgba16f"};
    const double sky[3] = {0.10, 0.16, 0.30}, ground[3] = {0.09, 0.07, 0.04}; /* a deep blue sky over warm ground */
    char cache[700];
    snprintf(cache, sizeof cache, "%s/split-cache", cu_test_tmpdir());
    uint8_t *frames[RUNS][2][SPLIT_NV] = {{{0}}}, *empty[SPLIT_NV] = {0};
    cu_target t = cu_gfx_target_make(SPLIT_W, SPLIT_H);
    for (int r = 0; r < RUNS; r++) {
        sc.runtime.texture_format = formats[r];
        sc.sun.ambient_layout = layouts[r];
        cu_gfx_scene gs;
        if (cu_gfx_scene_make(&gs, &sc, NULL, &err)) { CHECK_MSG(false, "%s", err.msg); continue; }
        void *src = NULL;
        cu_status st = cu_clouds_source_make(&sc, &(cu_clouds_source_desc){.cache_dir = cache, .threads = 2}, &src, &err);
        CHECK_MSG(st == 0, "%s", err.msg);
        if (!st) {
            upload_all();
            if (r == 0) split_frames(&gs, NULL, t, empty);
            split_frames(&gs, src, t, frames[r][0]);
            if (layouts[r] == CU_AMBIENT_SPLIT) {
                CHECK(cu_gfx_scene_set_ambient(&gs, sky, ground));
                CHECK(!cu_gfx_scene_set_ambient(&gs, sky, ground)); /* the same again: no change */
                split_frames(&gs, src, t, frames[r][1]);
                CHECK_EQ_INT(cu_clouds_gfx_source.pending(src), 0); /* nothing to bake */
                for (int a = 0; a < 2 && getenv("RT_DUMP"); a++) {
                    char pth[800];
                    snprintf(pth, sizeof pth, "%s/split_%d_%s_0.png", cu_test_tmpdir(), r, a ? "coloured" : "scene");
                    if (frames[r][a][0]) cu_png_write_rgba8(pth, SPLIT_W, SPLIT_H, 4, frames[r][a][0], &err);
                }
            } else
                CHECK(!cu_gfx_scene_set_ambient(&gs, sky, ground)); /* mixed layers: their baked light */
            if (formats[r] == CU_TEXTURE_LA_RGTC) CHECK(33 * cu_clouds_layer_gpu_bytes(formats[r], 256, 256) <= 3u * 1048576u);
            cu_clouds_gfx_source.destroy(src);
        }
        cu_gfx_scene_destroy(&gs);
    }
    double mean;
    int p99, maxd;
    split_error(frames[3][0], frames[0][0], empty, &mean, &p99, &maxd);
    printf("split rgba16f against mixed rgba16f (the scene's ambient light): cloud pixels mean %.3f/255, p99 %d/255, max %d/255\n",
           mean, p99, maxd);
    CHECK_MSG(mean <= 0.5 && p99 <= 3, "split against mixed: mean %.3f/255, p99 %d/255", mean, p99);
    split_error(frames[0][1], frames[0][0], empty, &mean, &p99, &maxd);
    printf("the coloured sky and ground against the scene's ambient light (rgba16f): cloud pixels mean %.3f/255, max %d/255\n",
           mean, maxd);
    CHECK_MSG(mean > 2, "a coloured sky changes the clouds: mean %.3f/255", mean);
    for (int r = 1; r <= 2; r++)
        for (int a = 0; a < 2; a++) {
            split_error(frames[r][a], frames[0][a], empty, &mean, &p99, &maxd);
            printf("%s against split rgba16f, %s: cloud pixels mean %.3f/255, p99 %d/255, max %d/255\n", names[r],
                   a ? "coloured sky and ground" : "the scene's ambient light", mean, p99, maxd);
            /* at the scene's own ambient light the default format's targets; at a sky 2.5–7.5 times
             * as bright, coloured, the per-layer ratio of sky and ground to alpha shows
             * (docs/time_of_day.md §7: measured 1.97/255 mean, 9/255 p99) */
            if (formats[r] == CU_TEXTURE_LA_RGTC && a == 0)
                CHECK_MSG(mean <= 1.5 && p99 <= 6, "%s: mean %.3f/255, p99 %d/255", names[r], mean, p99);
            if (formats[r] == CU_TEXTURE_LA_RGTC && a == 1)
                CHECK_MSG(mean <= 3 && p99 <= 12, "%s, coloured: mean %.3f/255, p99 %d/255", names[r], mean, p99);
        }
    for (int k = 0; k < SPLIT_NV; k++) {
        for (int r = 0; r < RUNS; r++) free(frames[r][0][k]), free(frames[r][1][k]);
        free(empty[k]);
    }
    cu_gfx_target_destroy(t);
    cu_gfx_session_end(&s);
    cu_scene_free(&sc);
}
