/* test_gfx.c — the renderer on an EGL headless context (no display needed; llvmpipe here).
 *
 * Each case makes and ends its own session. What is checked: handles (a destroyed or stale
 * texture handle is rejected), the per-frame upload budget, premultiplied compositing of the
 * cloud pass against closed-form "over" values (layer blend, back-to-front order, white over
 * white without a dark fringe), shader hot reload keeping the last good program, and the
 * terrain-only frame against a golden PNG (assets/goldens/terrain_only_320x180.png).
 *
 * Golden tolerance: mean |diff| ≤ 1/255 per channel and at most 0.5 % of the channel values off
 * by more than 8/255. On llvmpipe the frame is reproducible bit for bit; another driver
 * rasterises silhouette pixels (terrain against sky) and evaluates pow/exp/acos slightly
 * differently, which moves a few edge pixels a lot and the rest by a unit or so.
 * CUMULUS_UPDATE_GOLDENS=1 rewrites the golden instead of comparing (and the case fails, so an
 * update is never silent).
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <dirent.h>
#include <sys/stat.h>

#include <stb_image.h>

#include "frame/gfx_scene.h"
#include "gfx/gl_internal.h" /* cu_gl_target: whether the context allows direct frames */
#include "core/image.h"
#include "core/cmath.h"
#include "core/rng.h"
#include "core/texenc.h"
#include "core/util.h"
#include "terrain/sky.h"
#include "terrain/terrain.h"
#include "tests/test.h"

static bool begin(cu_gfx_session *s, const cu_gfx_desc *d) {
    cu_error err = {0};
    cu_status st = cu_gfx_session_begin_headless(s, d, &err);
    CHECK_MSG(st == 0, "headless session: %s", err.msg);
    return st == 0;
}

static cu_texture uniform_layer(int w, int h, float r, float g, float b, float a) {
    float *px = malloc((size_t)w * (size_t)h * 4 * sizeof(float));
    for (int i = 0; i < w * h; i++) {
        px[4 * i + 0] = r; px[4 * i + 1] = g; px[4 * i + 2] = b; px[4 * i + 3] = a;
    }
    cu_texture t = cu_gfx_texture_make(&(cu_texture_desc){.width = w, .height = h, .format = CU_PIXEL_RGBA16F,
                                                          .mipmaps = true, .data = px});
    free(px);
    return t;
}

/* A soft white disc, premultiplied (rgb = alpha), transparent at the border. */
static cu_texture soft_disc(int n) {
    cu_image img;
    cu_image_alloc(&img, n, n);
    for (int y = 0; y < n; y++)
        for (int x = 0; x < n; x++) {
            double dx = (x + 0.5) / n * 2 - 1, dy = (y + 0.5) / n * 2 - 1;
            double r = sqrt(dx * dx + dy * dy);
            float a = r >= 1 ? 0.0f : (float)(1 - r * r) * (float)(1 - r * r);
            float *p = img.rgba + 4 * ((size_t)y * (size_t)n + (size_t)x);
            p[0] = p[1] = p[2] = p[3] = a;
        }
    cu_texture t = cu_gfx_texture_make_layer(&img);
    cu_image_free(&img);
    return t;
}

/* assets/scenes/terrain_only.json loaded, a headless session begun and its GPU side made; false
 * (after a failed CHECK, with nothing left to free) when any step fails. */
static bool open_terrain_only(cu_scene *sc, cu_gfx_session *s, cu_gfx_scene *gs) {
    cu_error err = {0};
    char path[600];
    snprintf(path, sizeof path, "%s/assets/scenes/terrain_only.json", CUMULUS_SOURCE_DIR);
    if (cu_scene_load_file(sc, path, &err)) {
        CHECK_MSG(false, "%s", err.msg);
        return false;
    }
    if (!begin(s, NULL)) { cu_scene_free(sc); return false; }
    if (cu_gfx_scene_make(gs, sc, NULL, &err)) {
        CHECK_MSG(false, "%s", err.msg);
        cu_gfx_session_end(s);
        cu_scene_free(sc);
        return false;
    }
    return true;
}

/* What open_terrain_only opened, closed. */
static void close_terrain_only(cu_scene *sc, cu_gfx_session *s, cu_gfx_scene *gs) {
    cu_gfx_scene_destroy(gs);
    cu_gfx_session_end(s);
    cu_scene_free(sc);
}

static void upload_all(void) {
    for (int i = 0; i < 100 && cu_gfx_query_stats().pending_uploads; i++) cu_gfx_frame_begin();
}

/* A camera on the +x axis looking at the origin; a quad facing it (yaw 0) fills the middle. */
static cu_frame_desc flat_frame(const float bg[4]) {
    cu_frame_desc f;
    memset(&f, 0, sizeof f);
    f.view = (cu_view_desc){.eye = {1000, 0, 0}, .look = {0, 0, 0}, .fov = 60};
    f.sun_direction[1] = 1;
    f.use_background = true;
    memcpy(f.background, bg, sizeof f.background);
    return f;
}

static const float *px_at(const cu_image *img, int x, int y) { return img->rgba + 4 * ((size_t)y * (size_t)img->width + (size_t)x); }

TEST(gfx, headless_context_without_display) {
    unsetenv("DISPLAY");
    unsetenv("WAYLAND_DISPLAY");
    cu_gfx_session s;
    if (!begin(&s, NULL)) return;
    CHECK(strlen(cu_gfx_query_renderer()) > 0);
    CHECK(strcmp(cu_context_platform_name(s.ctx), "") != 0);
    cu_gfx_session_end(&s);
    /* and a second time in the same process */
    if (!begin(&s, NULL)) return;
    cu_gfx_session_end(&s);
}

TEST(gfx, destroyed_texture_handle_is_rejected) {
    cu_gfx_session s;
    if (!begin(&s, NULL)) return;
    cu_texture a = uniform_layer(4, 4, 1, 1, 1, 1);
    CHECK(a.id != 0);
    CHECK_EQ_INT(cu_gfx_texture_state(a), CU_RES_PENDING);
    upload_all();
    CHECK_EQ_INT(cu_gfx_texture_state(a), CU_RES_VALID);
    cu_gfx_texture_destroy(a);
    CHECK_EQ_INT(cu_gfx_texture_state(a), CU_RES_INVALID);
    CHECK(!cu_gfx_texture_update(a, (float[64]){0}));
    CHECK_EQ_INT(cu_gfx_texture_bytes(a), 0);
    /* the slot is reused by the next make, under a new generation: the old handle stays dead */
    cu_texture b = uniform_layer(4, 4, 1, 1, 1, 1);
    CHECK(b.id != a.id);
    CHECK_EQ_INT(b.id & 0xffffu, a.id & 0xffffu);
    CHECK_EQ_INT(cu_gfx_texture_state(a), CU_RES_INVALID);
    CHECK_EQ_INT(cu_gfx_texture_state(b), CU_RES_PENDING);
    cu_gfx_texture_destroy(a); /* destroying a stale handle must not touch b */
    CHECK_EQ_INT(cu_gfx_texture_state(b), CU_RES_PENDING);
    CHECK_EQ_INT(cu_gfx_texture_state((cu_texture){0}), CU_RES_INVALID);
    /* a frame that names the destroyed texture as a layer draws it as transparent */
    upload_all();
    cu_target t = cu_gfx_target_make(32, 32);
    float bg[4] = {0.2f, 0.4f, 0.6f, 1};
    cu_frame_desc f = flat_frame(bg);
    cu_cloud_quad q = {.half_size = {2000, 2000}, .layers = {a}, .weights = {1}};
    f.clouds = &q;
    f.cloud_count = 1;
    cu_error err = {0};
    CHECK(cu_renderer_draw(t, 0, 0, &f, &err) == 0);
    cu_image img = {0};
    CHECK(cu_gfx_target_read_image(t, &img, &err) == 0);
    CHECK_NEAR(px_at(&img, 16, 16)[0], 0.2, 1e-3);
    cu_image_free(&img);
    cu_gfx_target_destroy(t);
    cu_gfx_session_end(&s);
}

TEST(gfx, upload_budget_is_respected) {
    cu_gfx_session s;
    if (!begin(&s, &(cu_gfx_desc){.upload_budget = 1u << 20})) return;
    CHECK_EQ_INT(cu_gfx_query_desc().upload_budget, 1u << 20);
    cu_texture t[6];
    for (int i = 0; i < 5; i++) /* 256 KiB each */
        t[i] = cu_gfx_texture_make(&(cu_texture_desc){.width = 256, .height = 256, .format = CU_PIXEL_RGBA8});
    t[5] = cu_gfx_texture_make(&(cu_texture_desc){.width = 1024, .height = 1024, .format = CU_PIXEL_RGBA8}); /* 4 MiB */
    CHECK_EQ_INT(cu_gfx_query_stats().pending_uploads, 6);
    cu_gfx_frame_begin();
    cu_gfx_stats st = cu_gfx_query_stats();
    CHECK_EQ_INT(st.frame_uploads, 4);
    CHECK_EQ_INT(st.frame_upload_bytes, 4u << 18);
    CHECK(st.frame_upload_bytes <= (1u << 20));
    for (int i = 0; i < 4; i++) CHECK_EQ_INT(cu_gfx_texture_state(t[i]), CU_RES_VALID);
    CHECK_EQ_INT(cu_gfx_texture_state(t[4]), CU_RES_PENDING);
    cu_gfx_frame_begin(); /* the fifth fits, the 4 MiB one must wait (FIFO, budget) */
    st = cu_gfx_query_stats();
    CHECK_EQ_INT(st.frame_uploads, 1);
    CHECK_EQ_INT(cu_gfx_texture_state(t[4]), CU_RES_VALID);
    CHECK_EQ_INT(cu_gfx_texture_state(t[5]), CU_RES_PENDING);
    cu_gfx_frame_begin(); /* larger than the whole budget: goes alone */
    st = cu_gfx_query_stats();
    CHECK_EQ_INT(st.frame_uploads, 1);
    CHECK_EQ_INT(st.frame_upload_bytes, 4u << 20);
    CHECK_EQ_INT(cu_gfx_texture_state(t[5]), CU_RES_VALID);
    CHECK_EQ_INT(st.pending_uploads, 0);
    /* a destroyed pending texture leaves the queue */
    cu_texture d = cu_gfx_texture_make(&(cu_texture_desc){.width = 8, .height = 8});
    cu_gfx_texture_destroy(d);
    CHECK_EQ_INT(cu_gfx_query_stats().pending_uploads, 0);
    cu_gfx_session_end(&s);
}

TEST(gfx, cloud_pass_composites_premultiplied_over) {
    cu_gfx_session s;
    if (!begin(&s, NULL)) return;
    cu_target t = cu_gfx_target_make(64, 64);
    float bg[4] = {0.2f, 0.4f, 0.6f, 1};
    cu_texture la = uniform_layer(8, 8, 0.25f, 0.25f, 0.25f, 0.5f);
    cu_texture lb = uniform_layer(8, 8, 0.0f, 0.3f, 0.0f, 0.3f);
    upload_all();
    cu_error err = {0};
    cu_image img = {0};

    /* one quad, the convex combination 0.25·A + 0.75·B, over the background */
    cu_frame_desc f = flat_frame(bg);
    cu_cloud_quad q = {.half_size = {2000, 2000}, .layers = {la, lb}, .weights = {0.25f, 0.75f}};
    f.clouds = &q;
    f.cloud_count = 1;
    CHECK(cu_renderer_draw(t, 0, 0, &f, &err) == 0);
    CHECK(cu_gfx_target_read_image(t, &img, &err) == 0);
    double c[4] = {0.25 * 0.25, 0.25 * 0.25 + 0.75 * 0.3, 0.25 * 0.25, 0.25 * 0.5 + 0.75 * 0.3};
    for (int k = 0; k < 3; k++) CHECK_NEAR(px_at(&img, 32, 32)[k], c[k] + (1 - c[3]) * bg[k], 2e-3);
    CHECK_NEAR(px_at(&img, 32, 32)[3], 1.0, 1e-3);
    cu_image_free(&img);

    /* two quads on the view axis, given near-first: drawn back to front whatever the order */
    cu_cloud_quad two[2] = {
        {.center = {500, 0, 0}, .half_size = {1000, 1000}, .layers = {lb}, .weights = {1}}, /* near */
        {.center = {-500, 0, 0}, .half_size = {3000, 3000}, .layers = {la}, .weights = {1}}, /* far */
    };
    f.clouds = two;
    f.cloud_count = 2;
    /* the same view again: without the far-cloud cache, which would draw them once into its texture */
    cu_renderer_set_cloud_cache(&(cu_cloud_cache_desc){.off = true});
    CHECK(cu_renderer_draw(t, 0, 0, &f, &err) == 0);
    CHECK(cu_gfx_target_read_image(t, &img, &err) == 0);
    for (int k = 0; k < 3; k++) {
        double far = 0.25 + 0.5 * bg[k];
        double nearc = (k == 1 ? 0.3 : 0.0) + 0.7 * far;
        CHECK_NEAR(px_at(&img, 32, 32)[k], nearc, 2e-3);
    }
    CHECK_EQ_INT(cu_gfx_query_stats().draw_calls, 3); /* two cloud batches (different layers) + present */
    cu_image_free(&img);
    cu_gfx_target_destroy(t);
    cu_gfx_session_end(&s);
}

/* The cross-fade of a relit layer (renderer.h cu_cloud_quad.prev/fade, docs/time_of_day.md): layer
 * k draws (1 − fade)·layers[k] + fade·prev[k] inside the convex blend; fade 0 is the plain quad. */
TEST(gfx, cloud_layer_cross_fade_is_linear) {
    cu_gfx_session s;
    if (!begin(&s, NULL)) return;
    cu_target t = cu_gfx_target_make(64, 64);
    float bg[4] = {0.2f, 0.4f, 0.6f, 1};
    cu_texture la = uniform_layer(8, 8, 0.25f, 0.25f, 0.25f, 0.5f);
    cu_texture lb = uniform_layer(8, 8, 0.0f, 0.3f, 0.0f, 0.3f);
    cu_texture pa = uniform_layer(8, 8, 0.5f, 0.1f, 0.0f, 0.5f); /* the old image of layer 0 */
    upload_all();
    cu_error err = {0};
    cu_frame_desc f = flat_frame(bg);
    for (int pass = 0; pass < 3; pass++) {
        float fade = pass == 0 ? 0.0f : pass == 1 ? 0.4f : 1.0f;
        cu_cloud_quad q = {.half_size = {2000, 2000}, .layers = {la, lb}, .weights = {0.25f, 0.75f},
                           .prev = {pa}, .fade = {fade}};
        f.clouds = &q;
        f.cloud_count = 1;
        cu_image img = {0};
        CHECK(cu_renderer_draw(t, 0, 0, &f, &err) == 0);
        CHECK(cu_gfx_target_read_image(t, &img, &err) == 0);
        const float a[4] = {0.25f, 0.25f, 0.25f, 0.5f}, p0[4] = {0.5f, 0.1f, 0.0f, 0.5f}, b[4] = {0.0f, 0.3f, 0.0f, 0.3f};
        double c[4];
        for (int k = 0; k < 4; k++) c[k] = 0.25 * ((1 - fade) * a[k] + fade * p0[k]) + 0.75 * b[k];
        for (int k = 0; k < 3; k++) CHECK_NEAR(px_at(&img, 32, 32)[k], c[k] + (1 - c[3]) * bg[k], 2e-3);
        cu_image_free(&img);
    }
    cu_gfx_target_destroy(t);
    cu_gfx_session_end(&s);
}

TEST(gfx, white_over_white_has_no_dark_fringe) {
    cu_gfx_session s;
    if (!begin(&s, NULL)) return;
    cu_texture disc = soft_disc(128);
    upload_all();
    float white[4] = {1, 1, 1, 1};
    cu_error err = {0};
    /* magnified (quad larger than its texels) and minified (mipmaps in use) */
    const float halves[2] = {600, 8};
    for (int m = 0; m < 2; m++) {
        cu_target t = cu_gfx_target_make(96, 96);
        cu_frame_desc f = flat_frame(white);
        cu_cloud_quad q = {.half_size = {halves[m], halves[m]}, .yaw = 0.1f, .tilt = 0.2f, .layers = {disc},
                           .weights = {1}};
        f.clouds = &q;
        f.cloud_count = 1;
        CHECK(cu_renderer_draw(t, 0, 0, &f, &err) == 0);
        uint8_t *px = malloc(96 * 96 * 4);
        CHECK(cu_gfx_target_read_rgba8(t, px, &err) == 0);
        int lo = 255;
        for (int i = 0; i < 96 * 96 * 4; i++)
            if (i % 4 != 3 && px[i] < lo) lo = px[i];
        CHECK_MSG(lo >= 254, "darkest channel %d/255 with half size %g (a dark fringe)", lo, halves[m]);
        free(px);
        cu_gfx_target_destroy(t);
    }
    /* the same disc over a dark background does show up (the test sees the cloud at all) */
    cu_target t = cu_gfx_target_make(96, 96);
    cu_frame_desc f = flat_frame((float[4]){0, 0, 0, 1});
    cu_cloud_quad q = {.half_size = {600, 600}, .layers = {disc}, .weights = {1}};
    f.clouds = &q;
    f.cloud_count = 1;
    CHECK(cu_renderer_draw(t, 0, 0, &f, &err) == 0);
    uint8_t *px = malloc(96 * 96 * 4);
    CHECK(cu_gfx_target_read_rgba8(t, px, &err) == 0);
    CHECK(px[4 * (48 * 96 + 48)] > 200);
    CHECK(px[0] < 5);
    free(px);
    cu_gfx_target_destroy(t);
    cu_gfx_session_end(&s);
}

static void write_text(const char *path, const char *text) {
    FILE *f = fopen(path, "w");
    if (f) { fputs(text, f); fclose(f); }
}

static void copy_file(const char *from, const char *to) {
    cu_error err = {0};
    size_t n;
    char *buf = cu_read_file(from, &n, 1u << 20, &err);
    CHECK_MSG(buf != NULL, "%s", err.msg);
    if (buf) { cu_write_file_atomic(to, buf, n, &err); free(buf); }
}

TEST(gfx, shader_reload_keeps_last_good_program) {
    char dir[512], sh[600], path[1200], src[1200];
    snprintf(dir, sizeof dir, "%s/assets_reload", cu_test_tmpdir());
    snprintf(sh, sizeof sh, "%s/shaders", dir);
    cu_error err = {0};
    cu_mkdirs(sh, &err);
    char srcdir[600];
    snprintf(srcdir, sizeof srcdir, "%s/assets/shaders", CUMULUS_SOURCE_DIR);
    DIR *dp = opendir(srcdir);
    CHECK(dp != NULL);
    for (struct dirent *e; dp && (e = readdir(dp)) != NULL;) {
        if (e->d_name[0] == '.') continue;
        snprintf(src, sizeof src, "%s/%s", srcdir, e->d_name);
        snprintf(path, sizeof path, "%s/%s", sh, e->d_name);
        copy_file(src, path);
    }
    if (dp) closedir(dp);
    write_text((snprintf(path, sizeof path, "%s/t.vert", sh), path),
               "#version 330 core\nvoid main() { gl_Position = vec4(0.0); }\n");
    write_text((snprintf(path, sizeof path, "%s/t.frag", sh), path),
               "#version 330 core\nout vec4 o;\nvoid main() { o = vec4(1.0); }\n");
    cu_gfx_session s;
    if (!begin(&s, &(cu_gfx_desc){.assets_dir = dir})) return;
    cu_shader t = cu_gfx_shader_load("t", &err);
    CHECK_MSG(t.id != 0, "%s", err.msg);
    CHECK_EQ_INT(cu_gfx_shader_version(t), 1);
    CHECK_EQ_INT(cu_gfx_shader_reload_all(), 0); /* nothing changed */
    write_text(path, "#version 330 core\nout vec4 o;\nvoid main() { o = vec4(0.5); }\n");
    CHECK_EQ_INT(cu_gfx_shader_reload_all(), 1);
    CHECK_EQ_INT(cu_gfx_shader_version(t), 2);
    cu_test_capture_begin();
    write_text(path, "#version 330 core\nout vec4 o;\nvoid main() { o = vec4(0.5) }\n"); /* syntax error */
    CHECK_EQ_INT(cu_gfx_shader_reload_all(), 0);
    CHECK(strstr(cu_test_capture_text(), "keeping the last good program") != NULL);
    cu_test_capture_end();
    CHECK_EQ_INT(cu_gfx_shader_version(t), 2);
    cu_gfx_shader_destroy(t);
    CHECK_EQ_INT(cu_gfx_shader_version(t), 0);
    cu_shader missing = cu_gfx_shader_load("no_such_shader", &err);
    CHECK(missing.id == 0);
    cu_gfx_session_end(&s);
}

/* Compare an 8-bit frame with assets/goldens/NAME (tolerance in the file comment); with
 * CUMULUS_UPDATE_GOLDENS=1 rewrite it instead (and fail, so an update is never silent). */

/* assets/scenes/terrain_only.json (the terrain system's scene, sky and sun), from its own camera
 * and from above the valley rim, at 320×180. */
TEST(gfx, terrain_only_frame_matches_golden) {
    cu_scene sc;
    cu_error err = {0};
    cu_gfx_session s;
    cu_gfx_scene gs;
    if (!open_terrain_only(&sc, &s, &gs)) return;
    const int W = 320, H = 180;
    cu_target t = cu_gfx_target_make(W, H);
    uint8_t *px = malloc((size_t)W * (size_t)H * 4);
    cu_view_desc views[2] = {
        {.fov = sc.camera.fov, .near_plane = sc.camera.near_plane, .far_plane = sc.camera.far_plane},
        {.eye = {-6500, 2800, -5000}, .look = {0, 0, 0}, .fov = 60}, /* 1.9 km above the rim */
    };
    memcpy(views[0].eye, sc.camera.eye, sizeof views[0].eye);
    memcpy(views[0].look, sc.camera.look, sizeof views[0].look);
    const char *names[2] = {"terrain_only_camera_320x180.png", "terrain_only_aerial_320x180.png"};
    for (int k = 0; k < 2; k++) {
        cu_frame_desc f = cu_gfx_scene_frame(&gs, &views[k]);
        CHECK(cu_renderer_draw(t, 0, 0, &f, &err) == 0);
        CHECK(cu_gfx_target_read_rgba8(t, px, &err) == 0);
        /* row 0 is the top: sky (blue above red) at the top, terrain (green above blue) at the bottom */
        const uint8_t *top = px + 4 * (W / 2), *bot = px + 4 * ((size_t)(H - 1) * (size_t)W + (size_t)(W / 2));
        CHECK_MSG(top[2] > top[0], "%s: top pixel %d,%d,%d is not sky", names[k], top[0], top[1], top[2]);
        CHECK_MSG(bot[1] > bot[2], "%s: bottom pixel %d,%d,%d is not terrain", names[k], bot[0], bot[1], bot[2]);
        cu_test_check_golden(names[k], px, W, H);
    }
    free(px);
    cu_gfx_target_destroy(t);
    close_terrain_only(&sc, &s, &gs);
}

/* Direct frames (renderer.h): an opaque frame drawn straight into the 8-bit sRGB target equals the
 * same frame through the HDR target + present pass within 1/255 per channel (they round
 * differently: once on write vs half floats then once in the present pass; a cloud's blend
 * decodes and re-encodes the 8-bit background). terrain_only.json's camera with one soft cloud
 * quad in front of it, so the sky, the terrain and the linear blend are all compared. After a
 * direct frame there is no float colour to read, and read_image says so. */
TEST(gfx, direct_frame_equals_hdr_frame) {
    cu_scene sc;
    cu_error err = {0};
    cu_gfx_session s;
    cu_gfx_scene gs;
    if (!open_terrain_only(&sc, &s, &gs)) return;
    cu_texture disc = soft_disc(64);
    upload_all();
    const int W = 160, H = 90;
    cu_target t = cu_gfx_target_make(W, H);
    uint8_t *a = malloc((size_t)W * (size_t)H * 4), *b = malloc((size_t)W * (size_t)H * 4),
            *c = malloc((size_t)W * (size_t)H * 4);
    cu_view_desc v = {.fov = sc.camera.fov, .near_plane = sc.camera.near_plane, .far_plane = sc.camera.far_plane};
    memcpy(v.eye, sc.camera.eye, sizeof v.eye);
    memcpy(v.look, sc.camera.look, sizeof v.look);
    cu_frame_desc f = cu_gfx_scene_frame(&gs, &v);
    CHECK(cu_renderer_draw(t, 0, 0, &f, &err) == 0 && cu_gfx_target_read_rgba8(t, c, &err) == 0); /* no cloud */
    cu_cloud_quad q = {.center = {-1500, 800, 0}, .half_size = {500, 500}, .yaw = 3.14159265f, .layers = {disc},
                       .weights = {1}};
    f.clouds = &q;
    f.cloud_count = 1;
    CHECK(cu_renderer_draw(t, 0, 0, &f, &err) == 0 && cu_gfx_target_read_rgba8(t, a, &err) == 0);
    cu_gl_target_info ti;
    CHECK(cu_gl_target(t, &ti));
    cu_image img = {0};
    if (ti.direct) {
        cu_error e2 = {0};
        CHECK_EQ_INT(cu_gfx_target_read_image(t, &img, &e2), CU_EXIT_IO);
        CHECK_MSG(strstr(e2.msg, "8-bit target") != NULL, "%s", e2.msg);
    } else {
        printf("NOTE: direct frames are off (no texture views, or CUMULUS_GFX_DIRECT=0): all frames are HDR\n");
    }
    f.hdr = true;
    CHECK(cu_renderer_draw(t, 0, 0, &f, &err) == 0 && cu_gfx_target_read_rgba8(t, b, &err) == 0);
    CHECK(cu_gfx_target_read_image(t, &img, &err) == 0);
    cu_image_free(&img);
    int worst = 0, cloud_px = 0;
    for (int i = 0; i < W * H; i++) {
        for (int k = 0; k < 4; k++) worst = abs(a[4 * i + k] - b[4 * i + k]) > worst ? abs(a[4 * i + k] - b[4 * i + k]) : worst;
        cloud_px += abs(a[4 * i] - c[4 * i]) > 8;
    }
    printf("direct vs HDR frame: largest difference %d/255; %d pixels show the cloud\n", worst, cloud_px);
    CHECK_MSG(worst <= 1, "direct and HDR frames differ by %d/255", worst);
    CHECK_MSG(cloud_px > 100, "the cloud covers only %d pixels", cloud_px);
    free(a);
    free(b);
    free(c);
    cu_gfx_texture_destroy(disc);
    cu_gfx_target_destroy(t);
    close_terrain_only(&sc, &s, &gs);
}

/* Reversed-Z at kilometre scale: two planes facing the eye 20 km away and 1 m apart, the far one
 * (green) drawn first. With too little depth precision the near one (red) would tie and lose.
 * The frame of both must equal the frame of the near plane alone (and differ from the far one's). */
static void draw_planes(int first, int count, uint8_t *px) {
    float pos[8 * 3], nrm[8 * 3], col[8 * 3];
    const float xs[2] = {20001.0f, 20000.0f}; /* far first */
    for (int p = 0; p < 2; p++)
        for (int k = 0; k < 4; k++) {
            int v = p * 4 + k;
            pos[3 * v + 0] = xs[p];
            pos[3 * v + 1] = (k & 1) ? 40000.0f : -40000.0f;
            pos[3 * v + 2] = (k & 2) ? 40000.0f : -40000.0f;
            nrm[3 * v + 0] = -1; nrm[3 * v + 1] = 0; nrm[3 * v + 2] = 0;
            col[3 * v + 0] = p ? 0.9f : 0.0f; col[3 * v + 1] = p ? 0.0f : 0.9f; col[3 * v + 2] = 0;
        }
    uint32_t idx[12] = {0, 1, 2, 1, 3, 2, 4, 5, 6, 5, 7, 6};
    cu_mesh m = cu_gfx_mesh_make(&(cu_mesh_desc){.positions = pos, .normals = nrm, .colors = col, .vertex_count = 8,
                                                 .indices = idx + first, .index_count = count});
    CHECK(m.id != 0);
    cu_target t = cu_gfx_target_make(128, 72);
    cu_frame_desc f = flat_frame((float[4]){0, 0, 1, 1});
    f.view = (cu_view_desc){.eye = {0, 0, 0}, .look = {1, 0, 0}, .fov = 60};
    f.sun_direction[0] = -1;
    f.sun_direction[1] = 0.3;
    f.terrain = m;
    cu_error err = {0};
    CHECK(cu_renderer_draw(t, 0, 0, &f, &err) == 0);
    CHECK(cu_gfx_target_read_rgba8(t, px, &err) == 0);
    cu_gfx_target_destroy(t);
    cu_gfx_mesh_destroy(m);
    CHECK_EQ_INT(cu_gfx_mesh_state(m), CU_RES_INVALID);
}

TEST(gfx, reversed_z_separates_planes_one_metre_apart_at_20_km) {
    cu_gfx_session s;
    if (!begin(&s, NULL)) return;
    CHECK(cu_gfx_query_reversed_z());
    static uint8_t both[128 * 72 * 4], near_only[128 * 72 * 4], far_only[128 * 72 * 4];
    draw_planes(0, 12, both);
    draw_planes(6, 6, near_only);
    draw_planes(0, 6, far_only);
    int wrong = 0, differ = 0;
    for (int i = 0; i < 128 * 72 * 4; i++) {
        wrong += both[i] != near_only[i];
        differ += near_only[i] != far_only[i];
    }
    CHECK_MSG(wrong == 0, "%d values of the two-plane frame differ from the near plane's", wrong);
    CHECK_MSG(differ > 128 * 72, "the near and far planes are not told apart (%d values differ)", differ);
    cu_gfx_session_end(&s);
}

/* The sky's stated error: the frame's sky (the LUT looked up per vertex of the screen grid and
 * interpolated, sky.vert) against the exact CPU sky (sky.h's cu_sky_radiance for the pixel's own
 * ray, encoded with cu_srgb_encode), over every pixel of sky-only frames: four sun elevations
 * (60°, 15°, 2°, −3°) × four views (toward the sun's azimuth, away from it, 40° up, the zenith).
 * Only rays above the horizon count (the terrain covers the rest in a frame). Measured on llvmpipe
 * (64×36 cells of 1.7°, the horizon row snapped): largest 6/255, next to a sun 2° high (the
 * circumsolar peak is sharper than a cell), mean ≤ 0.076/255; without the snapped row 12/255 at
 * 0.2° above the horizon, and with 32×18 cells 18/255. Bounds: largest ≤ 8/255, mean ≤ 0.12/255. */
TEST(gfx, sky_grid_matches_exact_sky) {
    cu_gfx_session s;
    if (!begin(&s, NULL)) return;
    const int W = 320, H = 180;
    cu_target t = cu_gfx_target_make(W, H);
    uint8_t *px = malloc((size_t)W * (size_t)H * 4);
    const double elev[4] = {60, 15, 2, -3};
    int worst_all = 0;
    double mean_all = 0;
    for (int e = 0; e < 4; e++) {
        double el = elev[e] * CU_DEG, az = 0.7;
        cu_v3 sun = cu_v3_make(cos(el) * cos(az), sin(el), cos(el) * sin(az));
        cu_sky sky;
        cu_sky_setup(&sky, NULL, sun);
        cu_frame_desc f;
        memset(&f, 0, sizeof f);
        f.sun_direction[0] = sun.x; f.sun_direction[1] = sun.y; f.sun_direction[2] = sun.z;
        f.sun_irradiance[0] = f.sun_irradiance[1] = f.sun_irradiance[2] = 1;
        cu_gfx_sky_params(sun, &f.sky);
        cu_sky_desc sd = cu_sky_desc_resolve(NULL);
        f.exposure = sd.exposure / CU_SKY_PHYSICAL_SCALE;
        f.no_terrain = true;
        double looks[4][3] = {{cos(az), 0.02, sin(az)}, {-cos(az), 0.02, -sin(az)},
                              {cos(az + 1), 0.84, sin(az + 1)}, {0, 1, 0}};
        for (int v = 0; v < 4; v++) {
            f.view = (cu_view_desc){.eye = {0, 300, 0}, .fov = 60};
            for (int k = 0; k < 3; k++) f.view.look[k] = f.view.eye[k] + 1000 * looks[v][k];
            cu_error err = {0};
            CHECK(cu_renderer_draw(t, 0, 0, &f, &err) == 0 && cu_gfx_target_read_rgba8(t, px, &err) == 0);
            cu_camera cam = cu_camera_look(cu_v3_from(f.view.eye), cu_v3_from(f.view.look), 60, W, H);
            int worst = 0;
            double sum = 0, n_px = 0, worst_el = 0;
            for (int y = 0; y < H; y++)
                for (int x = 0; x < W; x++) {
                    double rgb[3];
                    cu_v3 dir = cu_camera_ray(&cam, x + 0.5, y + 0.5);
                    if (dir.y < 0) continue; /* below the horizon: the terrain's (see above) */
                    n_px++;
                    cu_sky_radiance(&sky, dir, rgb);
                    for (int c = 0; c < 3; c++) {
                        int want = (int)lrint(255.0 * cu_srgb_encode((float)rgb[c]));
                        int d = abs(px[4 * ((size_t)y * W + (size_t)x) + (size_t)c] - want);
                        if (d > worst) { worst = d; worst_el = asin(dir.y) / CU_DEG; }
                        sum += d;
                    }
                }
            double mean = n_px > 0 ? sum / (3.0 * n_px) : 0;
            printf("sky: sun %+5.1f°, view %d: largest %d/255 (at elevation %.2f°), mean %.3f/255\n", elev[e], v, worst,
                   worst_el, mean);
            if (worst > worst_all) worst_all = worst;
            if (mean > mean_all) mean_all = mean;
        }
    }
    printf("sky grid vs exact sky over 16 frames: largest %d/255, worst mean %.3f/255\n", worst_all, mean_all);
    CHECK_MSG(worst_all <= 8, "the sky is %d/255 off the exact sky", worst_all);
    CHECK_MSG(mean_all <= 0.12, "the sky is %.3f/255 off the exact sky on average", mean_all);
    free(px);
    cu_gfx_target_destroy(t);
    cu_gfx_session_end(&s);
}

/* A layer whose content fills only part of the image: a premultiplied soft ellipse centred at
 * (cx, cy) (fractions of the size) with radii (rx, ry); everything outside is exactly zero. */
static cu_texture partial_layer(int w, int h, double cx, double cy, double rx, double ry, float shade) {
    cu_image img;
    cu_image_alloc(&img, w, h);
    for (int y = 0; y < h; y++)
        for (int x = 0; x < w; x++) {
            double dx = ((x + 0.5) / w - cx) / rx, dy = ((y + 0.5) / h - cy) / ry;
            double r2 = dx * dx + dy * dy;
            float a = r2 >= 1 ? 0.0f : (float)((1 - r2) * (1 - r2));
            float *p = img.rgba + 4 * ((size_t)y * (size_t)w + (size_t)x);
            p[0] = a * shade; p[1] = a * shade * 0.95f; p[2] = a * shade * 0.9f; p[3] = a;
        }
    cu_texture t = cu_gfx_texture_make_layer(&img);
    cu_image_free(&img);
    return t;
}

/* The renderer's shortcuts (renderer.h, cu_renderer_set_shortcuts) leave every pixel as the
 * general path draws it: 60 random frames of 7 quads each (near ones magnified, far ones several
 * mip levels down, seen face-on to 80° obliquely, from below with the under view, layers of
 * 32²…256² including non-powers of two, partial content, all-zero layers and zero weights; every
 * sixth view also an edge-on quad with the eye in its plane, one behind the eye, one 5 m ahead
 * filling the screen, one across the near plane, one 1 m wide at 10 km), as
 * a direct 8-bit frame over sky + terrain, the same with a cloud-shadow map (1.0 but for three
 * dark blobs: chunks over all-ones tiles skip the fetch) and as a float frame over a flat
 * background. On llvmpipe the bytes and floats must be identical; elsewhere within 1/255 (a
 * driver whose level-of-detail estimate runs far above ours could blend in level 1 where the
 * shortcut samples level 0). The shortcuts must also have been taken. */
TEST(gfx, cloud_shortcuts_leave_pixels_unchanged) {
    cu_scene sc;
    cu_error err = {0};
    cu_gfx_session s;
    cu_gfx_scene gs;
    if (!open_terrain_only(&sc, &s, &gs)) return;
    cu_renderer_set_cloud_cache(&(cu_cloud_cache_desc){.off = true}); /* not pixel-preserving: far_cloud_cache */
    enum { NT = 9 };
    cu_texture tex[NT] = {
        soft_disc(256), soft_disc(64), partial_layer(256, 256, 0.5, 0.7, 0.45, 0.25, 0.9f),
        partial_layer(96, 96, 0.3, 0.6, 0.2, 0.3, 0.7f), partial_layer(200, 120, 0.5, 0.5, 0.5, 0.5, 1.0f),
        partial_layer(32, 32, 0.8, 0.2, 0.15, 0.15, 0.6f), partial_layer(128, 128, 2.0, 2.0, 0.1, 0.1, 1.0f), /* all zero */
        uniform_layer(16, 16, 0.3f, 0.3f, 0.3f, 0.5f), partial_layer(256, 256, 0.5, 0.95, 0.5, 0.04, 1.0f)};
    /* a cloud-shadow map: 1.0 (all lit) but for three soft dark blobs */
    enum { SW = 300, SH = 200 };
    float *lit = malloc(sizeof(float) * SW * SH);
    for (int y = 0; y < SH; y++)
        for (int x = 0; x < SW; x++) {
            float v = 1.0f;
            const double blob[3][3] = {{60, 50, 20}, {200, 120, 35}, {150, 30, 12}};
            for (int k = 0; k < 3; k++) {
                double d2 = ((x - blob[k][0]) * (x - blob[k][0]) + (y - blob[k][1]) * (y - blob[k][1])) / (blob[k][2] * blob[k][2]);
                if (d2 < 1) v *= (float)(0.2 + 0.8 * d2);
            }
            lit[y * SW + x] = v;
        }
    cu_texture shadow = cu_gfx_texture_make(&(cu_texture_desc){.width = SW, .height = SH, .format = CU_PIXEL_R32F, .data = lit});
    free(lit);
    upload_all();
    bool llvmpipe = strstr(cu_gfx_query_renderer(), "llvmpipe") != NULL;
    const int W = 480, H = 270;
    int lit_chunks = 0, chunks_all = 0;
    cu_target t = cu_gfx_target_make(W, H);
    uint8_t *a = malloc((size_t)W * (size_t)H * 4), *b = malloc((size_t)W * (size_t)H * 4);
    uint8_t *unshadowed = malloc((size_t)W * (size_t)H * 4);
    long shadowed_px = 0;
    cu_rng rng = cu_rng_seed(20261212, 5);
    int worst = 0, worst_frame = -1;
    double worst_f = 0;
    cu_renderer_cloud_stats tot = {0};
    double area = 0;
    for (int fr = 0; fr < 60; fr++) {
        cu_view_desc v = {.eye = {-3000 + 6000 * cu_rng_f64(&rng), 300 + 2500 * cu_rng_f64(&rng), -3000 + 6000 * cu_rng_f64(&rng)},
                          .fov = 40 + 40 * cu_rng_f64(&rng)};
        double yaw0 = 6.2831853 * cu_rng_f64(&rng);
        v.look[0] = v.eye[0] + 1000 * cos(yaw0);
        v.look[1] = v.eye[1] + 600 * (cu_rng_f64(&rng) - 0.3);
        v.look[2] = v.eye[2] + 1000 * sin(yaw0);
        cu_cloud_quad q[7];
        memset(q, 0, sizeof q);
        for (int i = 0; i < 7; i++) {
            double d = 150 * pow(80.0, cu_rng_f64(&rng)); /* 150 m … 12 km ahead */
            double side = (cu_rng_f64(&rng) - 0.5) * 0.9 * d, up = (cu_rng_f64(&rng) - 0.4) * 0.5 * d;
            double p[3] = {v.eye[0] + d * cos(yaw0) - side * sin(yaw0), v.eye[1] + up, v.eye[2] + d * sin(yaw0) + side * cos(yaw0)};
            for (int k = 0; k < 3; k++) q[i].center[k] = (float)p[k];
            q[i].half_size[0] = (float)(100 + 900 * cu_rng_f64(&rng));
            q[i].half_size[1] = (float)(q[i].half_size[0] * (0.4 + 0.8 * cu_rng_f64(&rng)));
            double face = atan2(v.eye[2] - p[2], v.eye[0] - p[0]);
            q[i].yaw = (float)(face + (cu_rng_f64(&rng) - 0.5) * 2.8); /* up to ±80° off facing */
            q[i].tilt = (float)(cu_rng_f64(&rng) < 0.3 ? 1.2 * cu_rng_f64(&rng) : 0);
            double wsum = 0, w[4];
            for (int k = 0; k < 4; k++) {
                q[i].layers[k] = tex[cu_rng_u32(&rng) % NT];
                w[k] = cu_rng_f64(&rng) < 0.2 ? 0 : cu_rng_f64(&rng);
            }
            if (cu_rng_f64(&rng) < 0.6) w[3] = 0; /* most quads have no under view */
            for (int k = 0; k < 4; k++) wsum += w[k];
            for (int k = 0; k < 4; k++) q[i].weights[k] = wsum > 0 ? (float)(w[k] / wsum) : 0.0f;
            q[i].under_rotation = (float)(6.2831853 * cu_rng_f64(&rng));
        }
        if (fr % 6 == 5) { /* extreme quads: the eye in the quad's plane, behind the eye, 5 m ahead
                              filling the screen, across the near plane, 1 m wide at 10 km */
            const double ahead[5] = {900, -800, 5, 0.3, 10000};
            for (int i = 0; i < 5; i++) {
                double p[3] = {v.eye[0] + ahead[i] * cos(yaw0), v.eye[1] + (i == 0 ? 0 : 20), v.eye[2] + ahead[i] * sin(yaw0)};
                for (int k = 0; k < 3; k++) q[i].center[k] = (float)p[k];
                double face = atan2(v.eye[2] - p[2], v.eye[0] - p[0]);
                q[i].yaw = (float)(i == 0 ? face + 1.5707963 : face);
                q[i].tilt = i == 3 ? 0.7f : 0.0f;
                q[i].half_size[0] = q[i].half_size[1] = i == 4 ? 0.5f : 500.0f;
            }
        }
        for (int mode = 0; mode < 3; mode++) {
            cu_frame_desc f = cu_gfx_scene_frame(&gs, &v);
            if (mode == 2) { /* over the terrain with cloud shadows */
                f.shadow = shadow;
                f.shadow_origin[0] = -6000; f.shadow_origin[1] = -4000;
                f.shadow_extent[0] = 9000; f.shadow_extent[1] = 6000;
            }
            if (mode == 1) {
                f.use_background = true;
                f.background[0] = 0.2f; f.background[1] = 0.3f; f.background[2] = 0.5f; f.background[3] = 1.0f;
            }
            f.clouds = q;
            f.cloud_count = 7;
            cu_image ia = {0}, ib = {0};
            cu_renderer_set_shortcuts(true);
            CHECK(cu_renderer_draw(t, 0, 0, &f, &err) == 0 && cu_gfx_target_read_rgba8(t, a, &err) == 0);
            if (mode == 1) CHECK(cu_gfx_target_read_image(t, &ia, &err) == 0);
            cu_renderer_cloud_stats cs = cu_renderer_last_clouds();
            if (mode == 2) {
                int ch = 0;
                cu_renderer_last_terrain(&ch, NULL);
                chunks_all += ch;
                lit_chunks += cu_renderer_last_lit_chunks();
            }
            tot.quads += cs.quads; tot.empty += cs.empty; tot.three_fetch += cs.three_fetch; tot.magnified += cs.magnified;
            tot.scissored += cs.scissored;
            area += cs.area_fraction;
            cu_renderer_set_shortcuts(false);
            CHECK(cu_renderer_draw(t, 0, 0, &f, &err) == 0 && cu_gfx_target_read_rgba8(t, b, &err) == 0);
            if (mode == 1) CHECK(cu_gfx_target_read_image(t, &ib, &err) == 0);
            cu_renderer_set_shortcuts(true);
            if (mode == 0) memcpy(unshadowed, a, (size_t)W * H * 4);
            for (size_t i = 0; mode == 2 && i < (size_t)W * H * 4; i += 4) shadowed_px += a[i + 1] + 4 < unshadowed[i + 1];
            for (size_t i = 0; i < (size_t)W * H * 4; i++) {
                int d = abs(a[i] - b[i]);
                if (d > worst) { worst = d; worst_frame = fr; }
            }
            for (size_t i = 0; ia.rgba && ib.rgba && i < (size_t)W * H * 4; i++) {
                double d = fabs((double)ia.rgba[i] - (double)ib.rgba[i]);
                if (d > worst_f) worst_f = d;
            }
            cu_image_free(&ia);
            cu_image_free(&ib);
        }
    }
    printf("shortcuts vs general path (%s): 180 frames (%d of %d terrain chunks drawn without the shadow fetch), largest difference %d/255 (frame %d), float %.3g; "
           "quads %d: %d with 3 fetches, %d magnified, %d scissored, %d skipped empty, mean shaded area %.0f %%\n",
           cu_gfx_query_renderer(), lit_chunks, chunks_all, worst, worst_frame, worst_f, tot.quads, tot.three_fetch, tot.magnified, tot.scissored,
           tot.empty, 100 * area / 180);
    CHECK_MSG(worst <= (llvmpipe ? 0 : 1), "the shortcuts change a pixel by %d/255 (frame %d)", worst, worst_frame);
    CHECK_MSG(!llvmpipe || worst_f == 0, "the shortcuts change a float pixel by %g", worst_f);
    CHECK_MSG(lit_chunks > 0 && lit_chunks < chunks_all, "%d of %d chunks drawn lit", lit_chunks, chunks_all);
    CHECK_MSG(shadowed_px > 1000, "the shadow map darkens only %ld pixels", shadowed_px);
    CHECK_MSG(tot.three_fetch > 0 && tot.magnified > 0 && tot.empty > 0 && tot.scissored > 0 && area / 180 < 0.95,
              "the shortcuts were not all taken (3-fetch %d, magnified %d, scissored %d, empty %d, area %.2f)",
              tot.three_fetch, tot.magnified, tot.scissored, tot.empty, area / 180);
    printf("shadowed pixels over the 60 frames with the map: %ld\n", shadowed_px);
    free(a);
    free(b);
    free(unshadowed);
    cu_renderer_set_cloud_cache(NULL);
    for (int k = 0; k < NT; k++) cu_gfx_texture_destroy(tex[k]);
    cu_gfx_texture_destroy(shadow);
    cu_gfx_target_destroy(t);
    close_terrain_only(&sc, &s, &gs);
}

/* A sun change in a running scene (docs/time_of_day.md "Sky, terrain and shadows"): after
 * cu_gfx_scene_set_sun the very next frame is the frame of a scene made afresh with that sun —
 * the same sky parameters, sun, irradiance and every pixel (sky LUT and terrain light included) —
 * and differs from the frame before the change. A zero direction changes nothing. */
TEST(gfx, sun_change_reaches_the_next_frame) {
    cu_scene sc;
    cu_error err = {0};
    cu_gfx_session s;
    cu_gfx_scene gs;
    if (!open_terrain_only(&sc, &s, &gs)) return;
    const int W = 160, H = 90;
    cu_target t = cu_gfx_target_make(W, H);
    size_t n = (size_t)W * (size_t)H * 4;
    uint8_t *before = malloc(n), *after = malloc(n), *fresh = malloc(n);
    cu_view_desc v = {.fov = sc.camera.fov, .near_plane = sc.camera.near_plane, .far_plane = sc.camera.far_plane};
    memcpy(v.eye, sc.camera.eye, sizeof v.eye);
    memcpy(v.look, sc.camera.look, sizeof v.look);
    cu_frame_desc f = cu_gfx_scene_frame(&gs, &v);
    CHECK(cu_renderer_draw(t, 0, 0, &f, &err) == 0);
    CHECK(cu_gfx_target_read_rgba8(t, before, &err) == 0);
    const double dusk[3] = {-0.9, 0.12, 0.3}, tint[3] = {1.0, 0.6, 0.35};
    CHECK(!cu_gfx_scene_set_sun(&gs, (double[3]){0, 0, 0}, NULL));
    CHECK(cu_gfx_scene_set_sun(&gs, dusk, tint));
    CHECK(!cu_gfx_scene_set_sun(&gs, dusk, tint)); /* the same again: nothing changed */
    f = cu_gfx_scene_frame(&gs, &v);
    CHECK(cu_renderer_draw(t, 0, 0, &f, &err) == 0);
    CHECK(cu_gfx_target_read_rgba8(t, after, &err) == 0);
    /* the scene made afresh with that sun */
    cu_scene s2 = sc;
    double l = sqrt(dusk[0] * dusk[0] + dusk[1] * dusk[1] + dusk[2] * dusk[2]);
    for (int k = 0; k < 3; k++) s2.sun.direction[k] = dusk[k] / l, s2.sun.irradiance[k] = tint[k];
    cu_gfx_scene g2;
    CHECK(cu_gfx_scene_make(&g2, &s2, NULL, &err) == 0);
    cu_frame_desc f2 = cu_gfx_scene_frame(&g2, &v);
    CHECK(memcmp(&f2.sky, &f.sky, sizeof f.sky) == 0);
    CHECK(memcmp(f2.sun_direction, f.sun_direction, sizeof f.sun_direction) == 0);
    CHECK(memcmp(f2.sun_irradiance, f.sun_irradiance, sizeof f.sun_irradiance) == 0);
    CHECK(cu_renderer_draw(t, 0, 0, &f2, &err) == 0);
    CHECK(cu_gfx_target_read_rgba8(t, fresh, &err) == 0);
    int differ = 0, changed = 0;
    for (size_t i = 0; i < n; i++) {
        differ += after[i] != fresh[i];
        changed += abs((int)after[i] - (int)before[i]) > 8;
    }
    CHECK_EQ_INT(differ, 0);
    CHECK_MSG(changed > (int)(n / 4), "only %d of %zu channels changed with the sun", changed, n);
    cu_gfx_scene_destroy(&g2);
    free(before);
    free(after);
    free(fresh);
    cu_gfx_target_destroy(t);
    close_terrain_only(&sc, &s, &gs);
}

/* Difference statistics of two RGBA8 frames over the pixels of `mask` (all when NULL), /255 per
 * RGB channel: mean, 99th percentile, largest. */
typedef struct diff_stats { double mean; int p99, max; long px; } diff_stats;
static diff_stats frame_diff(const uint8_t *a, const uint8_t *b, const uint8_t *mask, size_t npx) {
    long hist[256] = {0}, n = 0;
    double sum = 0;
    diff_stats o = {0};
    for (size_t i = 0; i < npx; i++) {
        if (mask && !mask[i]) continue;
        o.px++;
        for (int c = 0; c < 3; c++) {
            int d = abs(a[4 * i + c] - b[4 * i + c]);
            hist[d]++;
            sum += d;
            n++;
        }
    }
    o.mean = n ? sum / n : 0;
    long acc = 0;
    for (int d = 0; d < 256; d++) {
        if (hist[d]) o.max = d;
        if (acc < 0.99 * n) o.p99 = d;
        acc += hist[d];
    }
    return o;
}

static bool px_differs(const uint8_t *a, const uint8_t *b, size_t i, int tol) {
    for (int c = 0; c < 3; c++)
        if (abs(a[4 * i + c] - b[4 * i + c]) > tol) return true;
    return false;
}

/* The far-cloud cache's checks: a frame drawn with the shortcuts (cached) against the same frame
 * without them (exact), the cloudless frame (empty) and, where the hill is checked, the quads drawn
 * without the terrain (sky_e without them, sky_q with them). */
typedef struct fc_bufs {
    size_t npx;
    uint8_t *cached, *exact, *empty, *sky_q, *sky_e, *mask;
} fc_bufs;

static fc_bufs fc_bufs_make(size_t npx) {
    fc_bufs b = {npx, malloc(npx * 4), malloc(npx * 4), malloc(npx * 4), malloc(npx * 4), malloc(npx * 4), malloc(npx)};
    return b;
}

static void fc_bufs_free(fc_bufs *b) {
    free(b->cached); free(b->exact); free(b->empty); free(b->sky_q); free(b->sky_e); free(b->mask);
}

/* The references of frame f (its cloud_count quads): exact, empty and, with hill, sky_e and sky_q;
 * the shortcuts are off for them and as before after. */
static void fc_draw_refs(cu_target t, cu_frame_desc f, const fc_bufs *b, bool hill, cu_error *err) {
    const int nq = f.cloud_count;
    bool was = cu_renderer_set_shortcuts(false);
    CHECK(cu_renderer_draw(t, 0, 0, &f, err) == 0 && cu_gfx_target_read_rgba8(t, b->exact, err) == 0);
    f.cloud_count = 0;
    CHECK(cu_renderer_draw(t, 0, 0, &f, err) == 0 && cu_gfx_target_read_rgba8(t, b->empty, err) == 0);
    if (hill) {
        f.no_terrain = true;
        CHECK(cu_renderer_draw(t, 0, 0, &f, err) == 0 && cu_gfx_target_read_rgba8(t, b->sky_e, err) == 0);
        f.cloud_count = nq;
        CHECK(cu_renderer_draw(t, 0, 0, &f, err) == 0 && cu_gfx_target_read_rgba8(t, b->sky_q, err) == 0);
    }
    cu_renderer_set_shortcuts(was);
}

/* cached against exact over the cloud pixels (where either differs from empty) into the worst of
 * a (mean, p99, max; pixels summed) and, with hill, the quad pixels the hill hides in the exact frame
 * (occluded) and those of them the cached frame shows off by more than 2/255 (leaks). */
typedef struct fc_acc {
    diff_stats worst;
    long occluded, leaks;
} fc_acc;

static void fc_compare(const fc_bufs *b, bool hill, fc_acc *a) {
    for (size_t i = 0; i < b->npx; i++) b->mask[i] = px_differs(b->exact, b->empty, i, 0) || px_differs(b->cached, b->empty, i, 0);
    diff_stats d = frame_diff(b->cached, b->exact, b->mask, b->npx);
    if (d.mean > a->worst.mean) a->worst.mean = d.mean;
    if (d.p99 > a->worst.p99) a->worst.p99 = d.p99;
    if (d.max > a->worst.max) a->worst.max = d.max;
    a->worst.px += d.px;
    if (!hill) return;
    for (size_t i = 0; i < b->npx; i++) {
        if (!px_differs(b->sky_q, b->sky_e, i, 8) || px_differs(b->exact, b->empty, i, 0)) continue;
        a->occluded++;
        a->leaks += px_differs(b->cached, b->empty, i, 2);
    }
}

/* The far-cloud cache (renderer.h cu_renderer_set_cloud_cache, docs/sky_scale.md §5) against the
 * direct frame: 48 quads 1.5–14 km out (soft, partial and opaque layers, some with the under view)
 * over the terrain-only scene at 480×270, from three static cameras (one low in the valley looking
 * at the rim, so that hills hide parts of the quads), one eye flying at 0.15 m per frame (9 m/s at 60 Hz) for 24
 * frames, one turning 0.5° per frame (30°/s) for 24, and one jumping 17° per frame. Every frame is compared with the same frame drawn with the shortcuts
 * off (the exact path, which never caches and equals the direct path: cloud_shortcuts_leave_pixels_unchanged).
 * Cloud pixels: where either frame differs from the cloudless one. Bounds, static: mean 0.25/255,
 * 99th percentile 2/255; flying: mean 1/255, 99th percentile 6/255; turning (the cached quads were
 * drawn at other places of the screen, so other mip levels and the nearest texel of a rotated
 * grid): mean 1.5/255, 99th percentile 6/255, the bounds docs/sky_scale.md §1 set for the compact
 * layers. The hill: pixels of the quads
 * (seen without terrain) that the direct frame shows as terrain must stay terrain in the cached
 * frame (at most 0.2 % of them off by more than 2/255 when flying, 1 % when turning, none when static). The cache must have been
 * used (static: from the second frame on; flying and turning: more frames reuse it than draw it),
 * and a jumping view must never use it and give the exact bytes. A seventh camera flies at a game's
 * speed, 20 m/s at 60 Hz, 25° off its view for 24 frames: the depth slices reprojected for the
 * translation (docs/sky_scale.md §5 "A moving camera") must keep at least 85 % of the quads cached
 * in all but 2 frames, in at least 2 slices, drawing slices anew in fewer than half the frames that
 * used them, within the flying bounds (mean 1/255, p99 6/255, 0.2 % through the hill); no frame of any camera makes more than one slice. */
TEST(gfx, far_cloud_cache_stays_near_the_direct_frame) {
    cu_scene sc;
    cu_error err = {0};
    cu_gfx_session s;
    cu_gfx_scene gs;
    if (!open_terrain_only(&sc, &s, &gs)) return;
    cu_renderer_set_cloud_cache(NULL);
    enum { NT = 6, NQ = 48 };
    cu_texture tex[NT] = {soft_disc(256), soft_disc(64), partial_layer(256, 256, 0.5, 0.6, 0.4, 0.3, 0.9f),
                          partial_layer(200, 120, 0.5, 0.5, 0.5, 0.5, 1.0f), partial_layer(64, 64, 0.5, 0.5, 0.5, 0.5, 0.8f),
                          partial_layer(128, 128, 0.4, 0.5, 0.35, 0.45, 0.6f)};
    upload_all();
    const int W = 480, H = 270;
    size_t npx = (size_t)W * H;
    cu_target t = cu_gfx_target_make(W, H);
    fc_bufs b = fc_bufs_make(npx);
    double vy = cu_heightfield_height(&gs.hf, 0, 0) + 40;
    /* the quads: ahead of the valley camera (looking along +x) and around */
    cu_cloud_quad q[NQ];
    memset(q, 0, sizeof q);
    cu_rng rng = cu_rng_seed(20261224, 21);
    for (int i = 0; i < NQ; i++) {
        double d = 1500 * pow(14000.0 / 1500, cu_rng_f64(&rng)), a = (cu_rng_f64(&rng) - 0.5) * 1.4;
        q[i].center[0] = (float)(d * cos(a));
        q[i].center[2] = (float)(d * sin(a));
        q[i].center[1] = (float)(vy + 100 + 700 * cu_rng_f64(&rng));
        q[i].half_size[0] = (float)(300 + 700 * cu_rng_f64(&rng));
        q[i].half_size[1] = (float)(q[i].half_size[0] * (0.5 + 0.5 * cu_rng_f64(&rng)));
        q[i].yaw = (float)atan2(-q[i].center[2], -q[i].center[0]);
        double w[4], sum = 0;
        for (int k = 0; k < 4; k++) {
            q[i].layers[k] = tex[cu_rng_u32(&rng) % NT];
            w[k] = cu_rng_f64(&rng);
        }
        if (cu_rng_f64(&rng) < 0.7) w[3] = 0;
        for (int k = 0; k < 4; k++) sum += w[k];
        for (int k = 0; k < 4; k++) q[i].weights[k] = (float)(w[k] / sum);
        q[i].under_rotation = (float)(6.28 * cu_rng_f64(&rng));
    }
    /* cameras: 0 low in the valley toward the rim, 1 higher across the field, 2 looking up; 3 flying
     * (0.15 m per frame along x), 4 turning 0.5° per frame, 5 jumping 0.3 rad per frame, 6 flying at a
     * game's speed, 20 m/s at 60 Hz (1/3 m per frame, 25° off the view: the depth slices) */
    const double eyes[7][3] = {{0, vy, 0}, {-2500, vy + 900, 1200}, {800, vy + 200, -600}, {0, vy + 30, 300},
                               {0, vy + 60, -200}, {-500, vy + 100, 0}, {-300, vy + 40, 100}};
    const double dirs[7][3] = {{1000, 15, 0}, {1000, -40, -150}, {1000, 350, 120}, {1000, 25, 20}, {1000, 30, 0},
                               {1000, 20, 0}, {1000, 25, 0}};
    const int nframes[7] = {4, 4, 4, 24, 24, 6, 24};
    fc_acc acc[4];
    memset(acc, 0, sizeof acc);
    int used[7] = {0}, builds[7] = {0}, build_frames[7] = {0}, jumping_differ = 0, most_slices = 0, most_builds = 0;
    double cached_quads = 0;
    for (int cam = 0; cam < 7; cam++) {
        for (int fr = 0; fr < nframes[cam]; fr++) {
            cu_view_desc v = {.fov = 60};
            double yaw = cam == 4 ? fr * 0.5 * 3.14159265358979 / 180 : cam == 5 ? fr * 0.3 : 0;
            for (int k = 0; k < 3; k++) v.eye[k] = eyes[cam][k];
            if (cam == 3) v.eye[0] += 0.15 * fr;
            if (cam == 6) {
                v.eye[0] += 20.0 / 60 * fr * cos(0.436);
                v.eye[2] += 20.0 / 60 * fr * sin(0.436);
            }
            v.look[0] = v.eye[0] + cos(yaw) * dirs[cam][0] - sin(yaw) * dirs[cam][2];
            v.look[1] = v.eye[1] + dirs[cam][1];
            v.look[2] = v.eye[2] + sin(yaw) * dirs[cam][0] + cos(yaw) * dirs[cam][2];
            cu_frame_desc f = cu_gfx_scene_frame(&gs, &v);
            f.clouds = q;
            f.cloud_count = NQ;
            CHECK(cu_renderer_draw(t, 0, 0, &f, &err) == 0 && cu_gfx_target_read_rgba8(t, b.cached, &err) == 0);
            cu_renderer_cloud_stats cs = cu_renderer_last_clouds();
            used[cam] += cs.cached > 0;
            builds[cam] += cs.cache_builds;
            build_frames[cam] += cs.cache_builds > 0;
            if (cs.cache_builds > most_builds) most_builds = cs.cache_builds;
            if (cam == 6) {
                cached_quads += (double)cs.cached / nframes[cam];
                if (cs.cache_slices > most_slices) most_slices = cs.cache_slices;
            }
            if (cam < 3 && fr >= 1) CHECK_MSG(cs.cached > 0, "camera %d frame %d: the cache was not used", cam, fr);
            const bool hill = cam == 0 || cam == 3 || cam == 4 || cam == 6; /* the quads without the terrain too */
            fc_draw_refs(t, f, &b, hill, &err);
            if (cam == 5) {
                CHECK_MSG(cs.cached == 0, "jumping frame %d used the cache", fr);
                jumping_differ += memcmp(b.cached, b.exact, npx * 4) != 0;
                continue;
            }
            fc_compare(&b, hill, &acc[cam == 3 ? 1 : cam == 4 ? 2 : cam == 6 ? 3 : 0]);
            if (fr == nframes[cam] - 1) { /* to look at: the last cached frame of each camera */
                char path[64];
                snprintf(path, sizeof path, "far_cloud_cache_%d.png", cam);
                cu_png_write_rgba8(path, W, H, 4, b.cached, &err);
            }
        }
    }
    const diff_stats worst[4] = {acc[0].worst, acc[1].worst, acc[2].worst, acc[3].worst};
    const long occluded[4] = {acc[0].occluded, acc[1].occluded, acc[2].occluded, acc[3].occluded};
    const long leaks[4] = {acc[0].leaks, acc[1].leaks, acc[2].leaks, acc[3].leaks};
    printf("far-cloud cache vs direct (%s): static cloud pixels %ld: mean %.3f/255, p99 %d/255, max %d/255; flying "
           "%ld: mean %.3f/255, p99 %d/255, max %d/255; %d of %d flying frames used it, %d drew it; turning %d, %d; "
           "hidden by the hill %ld px, leaking static %ld, flying %ld of %ld\n",
           cu_gfx_query_renderer(), worst[0].px, worst[0].mean, worst[0].p99, worst[0].max, worst[1].px, worst[1].mean,
           worst[1].p99, worst[1].max, used[3], nframes[3], builds[3], used[4], builds[4], occluded[0], leaks[0], leaks[1], occluded[1]);
    printf("turning %ld: mean %.3f/255, p99 %d/255, max %d/255; leaking %ld of %ld\n", worst[2].px, worst[2].mean,
           worst[2].p99, worst[2].max, leaks[2], occluded[2]);
    CHECK_MSG(worst[0].mean <= 0.25 && worst[0].p99 <= 2, "static: mean %.3f, p99 %d", worst[0].mean, worst[0].p99);
    CHECK_MSG(worst[1].mean <= 1.0 && worst[1].p99 <= 6, "flying: mean %.3f, p99 %d", worst[1].mean, worst[1].p99);
    CHECK_MSG(worst[2].mean <= 1.5 && worst[2].p99 <= 6, "turning: mean %.3f, p99 %d", worst[2].mean, worst[2].p99);
    CHECK_MSG(worst[0].px > 20000, "only %ld cloud pixels", worst[0].px);
    CHECK_MSG(occluded[0] > 1000 && occluded[1] > 1000 && occluded[2] > 1000, "the hill hides only %ld, %ld, %ld quad pixels",
              occluded[0], occluded[1], occluded[2]);
    CHECK_MSG(leaks[0] == 0 && leaks[1] <= occluded[1] / 500 && leaks[2] <= occluded[2] / 100,
              "clouds through the hill: static %ld, flying %ld, turning %ld", leaks[0], leaks[1], leaks[2]);
    CHECK_MSG(used[3] > builds[3] && builds[3] >= 1, "flying: %d frames used the cache, %d drew it", used[3], builds[3]);
    CHECK_MSG(used[4] > builds[4] && builds[4] >= 1, "turning: %d frames used the cache, %d drew it", used[4], builds[4]);
    CHECK_EQ_INT(jumping_differ, 0);
    /* 20 m/s: the slices keep most quads cached (drawn anew in few frames), within the flying bounds */
    printf("flying 20 m/s %ld: mean %.3f/255, p99 %d/255, max %d/255; %d of %d frames used the cache, %d drew slices "
           "(%d slices, at most %d in a frame), up to %d slices, %.1f of %d quads a frame from the cache; leaking %ld of "
           "%ld\n",
           worst[3].px, worst[3].mean, worst[3].p99, worst[3].max, used[6], nframes[6], build_frames[6], builds[6],
           most_builds, most_slices, cached_quads, NQ, leaks[3], occluded[3]);
    /* a steady frame: no camera's frame makes more than one slice (the others hold, or their quads
     * are drawn directly in their place until their turn comes) */
    CHECK_MSG(most_builds <= 1, "a frame made %d slices", most_builds);
    CHECK_MSG(worst[3].mean <= 1.0 && worst[3].p99 <= 6, "flying 20 m/s: mean %.3f, p99 %d", worst[3].mean, worst[3].p99);
    CHECK_MSG(used[6] >= nframes[6] - 2 && build_frames[6] < used[6] / 2 && builds[6] >= 1,
              "flying 20 m/s: %d frames used the cache, %d drew it", used[6], build_frames[6]);
    CHECK_MSG(most_slices >= 2 && cached_quads >= 0.85 * NQ, "flying 20 m/s: %d slices, %.1f quads cached a frame",
              most_slices, cached_quads);
    CHECK_MSG(occluded[3] > 1000 && leaks[3] <= occluded[3] / 500, "flying 20 m/s: clouds through the hill %ld of %ld",
              leaks[3], occluded[3]);
    fc_bufs_free(&b);
    for (int k = 0; k < NT; k++) cu_gfx_texture_destroy(tex[k]);
    cu_gfx_target_destroy(t);
    close_terrain_only(&sc, &s, &gs);
}

/* Near quads of a moving camera (docs/sky_scale.md §5 "Near quads"): big quads 400 m - 3 km out
 * with small layers, magnified everywhere at 480x270, seen from low in the valley (hills across
 * them) by a camera flying 20 m/s: from its second frame on they are drawn at half the resolution
 * and composited upsampled, within the flying bounds of the direct frames (cloud pixels: mean
 * 1/255, 99th percentile 6/255; through the hill at most 2 % of the hidden quad pixels: the half
 * resolution's terrain depth misses single pixels of the silhouette); the first frame and a still
 * camera's frames draw none at the low resolution; near_div 1 (the default) draws none. */
TEST(gfx, far_cloud_cache_draws_magnified_near_quads_at_half_resolution) {
    cu_scene sc;
    cu_error err = {0};
    cu_gfx_session s;
    cu_gfx_scene gs;
    if (!open_terrain_only(&sc, &s, &gs)) return;
    cu_renderer_set_cloud_cache(NULL);
    enum { NQ = 12, NF = 12 };
    cu_texture tex[2] = {soft_disc(64), partial_layer(64, 64, 0.4, 0.5, 0.35, 0.45, 0.7f)};
    upload_all();
    const int W = 480, H = 270;
    size_t npx = (size_t)W * H;
    cu_target t = cu_gfx_target_make(W, H);
    fc_bufs b = fc_bufs_make(npx);
    double vy = cu_heightfield_height(&gs.hf, 0, 0) + 40;
    cu_cloud_quad q[NQ];
    memset(q, 0, sizeof q);
    cu_rng rng = cu_rng_seed(20261224, 22);
    for (int i = 0; i < NQ; i++) {
        double d = 400 * pow(3000.0 / 400, cu_rng_f64(&rng)), a = (cu_rng_f64(&rng) - 0.5) * 1.2;
        q[i].center[0] = (float)(d * cos(a));
        q[i].center[2] = (float)(d * sin(a));
        q[i].center[1] = (float)(vy + 50 + 250 * cu_rng_f64(&rng));
        q[i].half_size[0] = (float)(200 + 300 * cu_rng_f64(&rng));
        q[i].half_size[1] = (float)(q[i].half_size[0] * (0.5 + 0.5 * cu_rng_f64(&rng)));
        q[i].yaw = (float)atan2(-q[i].center[2], -q[i].center[0]);
        for (int k = 0; k < 3; k++) q[i].layers[k] = tex[cu_rng_u32(&rng) % 2];
        q[i].weights[0] = 0.5f; q[i].weights[1] = 0.3f; q[i].weights[2] = 0.2f;
    }
    fc_acc acc = {0};
    int low_frames = 0, low_first = -1, low_still = -1, low_div1 = -1;
    for (int pass = 0; pass < 3; pass++) { /* 0: flying, 1: still, 2: flying with near_div 1 */
        cu_renderer_set_cloud_cache(&(cu_cloud_cache_desc){.near_div = pass == 2 ? 1 : 2});
        for (int fr = 0; fr < NF; fr++) {
            cu_view_desc v = {.fov = 60};
            v.eye[0] = 0; v.eye[1] = vy; v.eye[2] = 0;
            if (pass != 1) {
                v.eye[0] += 20.0 / 60 * fr * cos(0.3);
                v.eye[2] += 20.0 / 60 * fr * sin(0.3);
            }
            v.look[0] = v.eye[0] + 1000; v.look[1] = v.eye[1] + 15; v.look[2] = v.eye[2];
            cu_frame_desc f = cu_gfx_scene_frame(&gs, &v);
            f.clouds = q;
            f.cloud_count = NQ;
            CHECK(cu_renderer_draw(t, 0, 0, &f, &err) == 0 && cu_gfx_target_read_rgba8(t, b.cached, &err) == 0);
            cu_renderer_cloud_stats cs = cu_renderer_last_clouds();
            if (pass == 1 && fr > 0 && cs.near_low > low_still) low_still = cs.near_low;
            if (pass == 2 && cs.near_low > low_div1) low_div1 = cs.near_low;
            if (pass != 0) continue;
            if (fr == 0) low_first = cs.near_low;
            low_frames += cs.near_low > 0;
            fc_draw_refs(t, f, &b, true, &err); /* the references after the frame (the renderer follows the eye's speed) */
            fc_compare(&b, true, &acc);
            if (fr == NF - 1) cu_png_write_rgba8("far_cloud_near_low.png", W, H, 4, b.cached, &err);
            if (fr == NF - 1) cu_png_write_rgba8("far_cloud_near_exact.png", W, H, 4, b.exact, &err);
        }
    }
    printf("near quads at half resolution: %d of %d flying frames (first frame %d quads, still %d, near_div 1 %d); "
           "cloud pixels %ld: mean %.3f/255, p99 %d/255, max %d/255; through the hill %ld of %ld\n",
           low_frames, NF, low_first, low_still, low_div1, acc.worst.px, acc.worst.mean, acc.worst.p99, acc.worst.max,
           acc.leaks, acc.occluded);
    CHECK_MSG(low_frames >= NF - 1 && low_first == 0 && low_still == 0 && low_div1 == 0,
              "low-resolution frames: %d flying, first %d, still %d, near_div 1 %d", low_frames, low_first, low_still,
              low_div1);
    CHECK_MSG(acc.worst.mean <= 1.0 && acc.worst.p99 <= 6, "near quads: mean %.3f, p99 %d", acc.worst.mean, acc.worst.p99);
    CHECK_MSG(acc.occluded > 1000 && acc.leaks <= acc.occluded / 50, "near quads through the hill: %ld of %ld", acc.leaks,
              acc.occluded);
    cu_renderer_set_cloud_cache(NULL);
    fc_bufs_free(&b);
    for (int k = 0; k < 2; k++) cu_gfx_texture_destroy(tex[k]);
    cu_gfx_target_destroy(t);
    close_terrain_only(&sc, &s, &gs);
}

/* A sun whose colour and intensity change every frame (a sunset) keeps the far-cloud cache: a
 * scene whose layers mix their light draws it for unit light and scales it in the composite. */
TEST(gfx, far_cloud_cache_survives_a_changing_sun_colour) {
    cu_scene sc;
    cu_error err = {0};
    cu_gfx_session s;
    cu_gfx_scene gs;
    if (!open_terrain_only(&sc, &s, &gs)) return;
    cu_renderer_set_cloud_cache(NULL);
    enum { NQ = 24 };
    cu_texture tex[2] = {soft_disc(128), partial_layer(128, 128, 0.4, 0.5, 0.35, 0.45, 0.7f)};
    upload_all();
    const int W = 320, H = 180;
    size_t npx = (size_t)W * H;
    cu_target t = cu_gfx_target_make(W, H);
    uint8_t *cached = malloc(npx * 4), *exact = malloc(npx * 4), *mask = malloc(npx);
    double vy = cu_heightfield_height(&gs.hf, 0, 0) + 40;
    cu_cloud_quad q[NQ];
    memset(q, 0, sizeof q);
    cu_rng rng = cu_rng_seed(20261224, 22);
    for (int i = 0; i < NQ; i++) {
        double d = 2000 + 10000 * cu_rng_f64(&rng), a = (cu_rng_f64(&rng) - 0.5) * 1.2;
        q[i].center[0] = (float)(d * cos(a));
        q[i].center[2] = (float)(d * sin(a));
        q[i].center[1] = (float)(vy + 300 + 600 * cu_rng_f64(&rng));
        q[i].half_size[0] = q[i].half_size[1] = (float)(400 + 500 * cu_rng_f64(&rng));
        q[i].yaw = (float)atan2(-q[i].center[2], -q[i].center[0]);
        q[i].layers[0] = tex[i % 2];
        q[i].weights[0] = 1;
    }
    cu_view_desc v = {.fov = 60, .eye = {0, vy, 0}, .look = {1000, vy + 15, 0}};
    int used = 0, builds = 0;
    double worst_mean = 0;
    int worst_p99 = 0;
    for (int fr = 0; fr < 8; fr++) {
        cu_frame_desc f = cu_gfx_scene_frame(&gs, &v);
        double k = 1.0 - 0.08 * fr; /* dimmer and redder every frame */
        f.sun_irradiance[0] *= k;
        f.sun_irradiance[1] *= k * k;
        f.sun_irradiance[2] *= k * k * k;
        f.clouds = q;
        f.cloud_count = NQ;
        CHECK(cu_renderer_draw(t, 0, 0, &f, &err) == 0 && cu_gfx_target_read_rgba8(t, cached, &err) == 0);
        cu_renderer_cloud_stats cs = cu_renderer_last_clouds();
        if (fr >= 2) {
            used += cs.cached > 0;
            builds += cs.cache_builds;
        }
        cu_renderer_set_shortcuts(false);
        CHECK(cu_renderer_draw(t, 0, 0, &f, &err) == 0 && cu_gfx_target_read_rgba8(t, exact, &err) == 0);
        cu_renderer_set_shortcuts(true);
        for (size_t i = 0; i < npx; i++) mask[i] = 1;
        diff_stats d = frame_diff(cached, exact, mask, npx);
        if (d.mean > worst_mean) worst_mean = d.mean;
        if (d.p99 > worst_p99) worst_p99 = d.p99;
    }
    printf("changing sun colour: %d of 6 frames from the cache, %d drew it anew; against direct: mean %.3f/255, p99 %d/255\n",
           used, builds, worst_mean, worst_p99);
    CHECK_MSG(used == 6 && builds == 0, "the cache was used in %d of 6 frames and drawn %d times", used, builds);
    CHECK_MSG(worst_mean <= 0.25 && worst_p99 <= 2, "mean %.3f, p99 %d", worst_mean, worst_p99);
    free(cached); free(exact); free(mask);
    for (int k = 0; k < 2; k++) cu_gfx_texture_destroy(tex[k]);
    cu_gfx_target_destroy(t);
    close_terrain_only(&sc, &s, &gs);
}

/* A compact (la-rgtc) layer: an elliptic soft blob of w × h, made from its levels `first`… (a mip-
 * trimmed layer's class); *e keeps the encoding. */
static cu_texture encoded_blob(int w, int h, double cx, double cy, double rx, double ry, float shade, int first, cu_texenc *e) {
    cu_image img;
    cu_image_alloc(&img, w, h);
    for (int y = 0; y < h; y++)
        for (int x = 0; x < w; x++) {
            double dx = ((x + 0.5) / w - cx) / rx, dy = ((y + 0.5) / h - cy) / ry;
            double r2 = dx * dx + dy * dy;
            float a = r2 >= 1 ? 0.0f : (float)((1 - r2) * (1 - r2));
            float *p = img.rgba + 4 * ((size_t)y * (size_t)w + (size_t)x);
            p[0] = p[1] = p[2] = a * shade; p[3] = a;
        }
    cu_error err = {0};
    CHECK_MSG(cu_texenc_encode(&img, CU_TEXENC_LA_RGTC, e, &err) == 0, "%s", err.msg);
    cu_image_free(&img);
    return cu_gfx_texture_make_encoded(e, first);
}

/* Layer pools (docs/sky_scale.md "Layer pools"): a field of 64 quads drawing 4 sets of compact
 * layers (3 ring views + the under view each: 3 sets of 64² and one of 32², the class a mip-trimmed
 * 64² layer falls into), some with the under view, most scissored to their content, over
 * terrain_only's camera. With the pools the 16 layers are slices of 2 arrays (the 64² class grew
 * from 8 to 16 slices by copying) and the pass takes at most 1 + (changes of class or program
 * along the back-to-front order) + 2 × (magnified quads) draws — scissored quads cost none — and
 * at most 4 binds per draw; without them (every layer an array of its own, as before pools) it
 * takes one draw per run of quads sharing all their layers. The frames are the same bytes, and
 * the same bytes as the per-texture path drew before pools
 * (assets/goldens/layer_pools_field_480x270.png, written by that renderer: exact on llvmpipe). */
TEST(gfx, layer_pools_draw_a_field_in_few_calls) {
    cu_scene sc;
    cu_error err = {0};
    cu_gfx_session s;
    cu_gfx_scene gs;
    if (!open_terrain_only(&sc, &s, &gs)) return;
    cu_renderer_set_cloud_cache(&(cu_cloud_cache_desc){.off = true});
    enum { SETS = 4, NL = 4 * SETS, NQ = 64 };
    const int W = 480, H = 270;
    size_t nb = (size_t)W * H * 4;
    cu_texenc enc[NL];
    cu_texture tex[NL];
    int first[NL];
    for (int i = 0; i < NL; i++) {
        int set = i / 4, k = i % 4;
        first[i] = set == 3 ? 1 : 0;
        tex[i] = encoded_blob(64, 64, 0.5 + 0.04 * k - 0.05 * set, 0.55 - 0.03 * k, 0.25 + 0.05 * set, 0.2 + 0.04 * k,
                              0.6f + 0.1f * (float)k, first[i], &enc[i]);
    }
    upload_all();
    cu_gfx_stats gst = cu_gfx_query_stats();
    size_t held = 0;
    for (int i = 0; i < NL; i++) held += cu_gfx_texture_bytes(tex[i]);
    printf("layer pools: %d arrays, %d of %d slices in use, %zu bytes (%zu spare); the layers' own bytes %zu\n",
           gst.pool_arrays, gst.pool_slices_used, gst.pool_slices, gst.pool_bytes, gst.pool_spare_bytes, held);
    CHECK_EQ_INT(gst.pool_arrays, 2);
    CHECK_EQ_INT(gst.pool_slices_used, NL);
    CHECK_EQ_INT(gst.pool_slices, 16 + 8);
    CHECK(gst.pool_bytes - gst.pool_spare_bytes == held);
    CHECK(gst.pool_spare_bytes == 4 * (cu_texenc_bytes(CU_TEXENC_LA_RGTC, 64, 64, 0) + cu_texenc_bytes(CU_TEXENC_LA_RGTC, 64, 64, 1)));
    /* a freed slice is reused */
    cu_gfx_texture_destroy(tex[5]);
    tex[5] = cu_gfx_texture_make_encoded(&enc[5], 0);
    upload_all();
    CHECK_EQ_INT(cu_gfx_query_stats().pool_slices, 16 + 8);

    double vy = cu_heightfield_height(&gs.hf, 0, 0) + 40;
    cu_cloud_quad q[NQ];
    memset(q, 0, sizeof q);
    cu_rng rng = cu_rng_seed(20261224, 1939);
    int set_of[NQ];
    for (int i = 0; i < NQ; i++) {
        double d = 1500 * pow(12000.0 / 1500, cu_rng_f64(&rng)), a = (cu_rng_f64(&rng) - 0.5) * 1.2;
        q[i].center[0] = (float)(d * cos(a));
        q[i].center[2] = (float)(d * sin(a));
        q[i].center[1] = (float)(vy + 900 + 900 * cu_rng_f64(&rng));
        q[i].half_size[0] = (float)(250 + 500 * cu_rng_f64(&rng));
        q[i].half_size[1] = (float)(q[i].half_size[0] * (0.6 + 0.4 * cu_rng_f64(&rng)));
        q[i].yaw = (float)atan2(-q[i].center[2], -q[i].center[0]);
        /* sets 0-2 (64²) for most quads, set 3 (32²) for a few */
        int set = cu_rng_f64(&rng) < 0.08 ? 3 : (int)(cu_rng_u32(&rng) % 3);
        set_of[i] = set;
        double w[4], sum = 0;
        for (int k = 0; k < 4; k++) w[k] = 0.1 + cu_rng_f64(&rng);
        if (i % 9 != 4) w[3] = 0; /* the under view on a few */
        for (int k = 0; k < 4; k++) sum += w[k];
        for (int k = 0; k < 4; k++) q[i].weights[k] = (float)(w[k] / sum);
        q[i].under_rotation = (float)(6.28 * cu_rng_f64(&rng));
    }
    /* view 0: terrain_only's camera (the golden); view 1: amid the field, where some quads' scissor
     * spares more than a 64² bin (drawn alone) */
    cu_view_desc v[2] = {{.fov = sc.camera.fov, .near_plane = sc.camera.near_plane, .far_plane = sc.camera.far_plane},
                         {.eye = {1000, vy + 1300, 0}, .look = {5000, vy + 1100, 300}, .fov = sc.camera.fov}};
    memcpy(v[0].eye, sc.camera.eye, sizeof v[0].eye);
    memcpy(v[0].look, sc.camera.look, sizeof v[0].look);
    int changes[2] = {0, 0};
    for (int c = 0; c < 2; c++) { /* changes of (class, program) along the renderer's back-to-front order */
        int order[NQ];
        double d2[NQ];
        for (int i = 0; i < NQ; i++) {
            double dx = q[i].center[0] - v[c].eye[0], dy = q[i].center[1] - v[c].eye[1], dz = q[i].center[2] - v[c].eye[2];
            d2[i] = (float)(dx * dx + dy * dy + dz * dz);
            order[i] = i;
        }
        for (int i = 1; i < NQ; i++) /* insertion sort: far first, ties in declaration order */
            for (int j = i; j > 0 && d2[order[j]] > d2[order[j - 1]]; j--) { int tmp = order[j]; order[j] = order[j - 1]; order[j - 1] = tmp; }
        for (int j = 1; j < NQ; j++) {
            int a = order[j - 1], b = order[j];
            changes[c] += (set_of[a] == 3) != (set_of[b] == 3) || (q[a].weights[3] != 0) != (q[b].weights[3] != 0);
        }
    }
    cu_target t = cu_gfx_target_make(W, H);
    uint8_t *pooled[2] = {malloc(nb), malloc(nb)}, *single[2] = {malloc(nb), malloc(nb)};
    cu_renderer_cloud_stats on[2], off[2];
    for (int pass = 0; pass < 2; pass++) {
        for (int i = 0; i < NQ; i++)
            for (int k = 0; k < 4; k++) q[i].layers[k] = tex[4 * set_of[i] + k];
        for (int c = 0; c < 2; c++) {
            cu_frame_desc f = cu_gfx_scene_frame(&gs, &v[c]);
            f.clouds = q;
            f.cloud_count = NQ;
            CHECK(cu_renderer_draw(t, 0, 0, &f, &err) == 0);
            CHECK(cu_gfx_target_read_rgba8(t, pass ? single[c] : pooled[c], &err) == 0);
            *(pass ? &off[c] : &on[c]) = cu_renderer_last_clouds();
        }
        if (pass == 0) { /* again with every layer an array of its own */
            for (int i = 0; i < NL; i++) cu_gfx_texture_destroy(tex[i]);
            CHECK_EQ_INT(cu_gfx_query_stats().pool_arrays, 0);
            bool was = cu_gfx_set_layer_pools(false);
            for (int i = 0; i < NL; i++) tex[i] = cu_gfx_texture_make_encoded(&enc[i], first[i]);
            upload_all();
            cu_gfx_set_layer_pools(was);
            CHECK_EQ_INT(cu_gfx_query_stats().pool_arrays, NL);
        }
    }
    for (int c = 0; c < 2; c++) {
        const cu_renderer_cloud_stats *o = &on[c];
        int bound = 1 + changes[c] + 2 * o->magnified + 2 * o->split;
        printf("layer pools, view %d: %d quads of %d sets (%d empty, %d scissored, %d of them drawn alone, %d magnified, %d "
               "with the under view): %d draws, %d binds (bound %d draws); without pools %d draws, %d binds\n",
               c, o->quads, SETS, o->empty, o->scissored, o->split, o->magnified, o->quads - o->three_fetch, o->draws,
               o->binds, bound, off[c].draws, off[c].binds);
        CHECK_MSG(o->draws <= bound, "view %d: %d draws, bound %d", c, o->draws, bound);
        CHECK(o->binds <= 4 * o->draws);
        CHECK_MSG(memcmp(pooled[c], single[c], nb) == 0, "view %d: the pooled frame differs from the per-texture one", c);
    }
    CHECK_MSG(on[0].scissored >= NQ / 4 && on[0].quads - on[0].three_fetch >= 4, "%d scissored, %d under", on[0].scissored,
              on[0].quads - on[0].three_fetch);
    CHECK_MSG(off[0].draws >= 2 * on[0].draws, "without pools %d draws, with %d", off[0].draws, on[0].draws);
    CHECK_MSG(on[1].split >= 2 && on[1].quads - on[1].empty >= 20, "view 1: %d quads drawn alone, %d not empty",
              on[1].split, on[1].quads - on[1].empty);
    cu_png_write_rgba8("layer_pools_view1.png", W, H, 4, pooled[1], &err); /* to look at */
    cu_test_check_golden("layer_pools_field_480x270.png", pooled[0], W, H);
    if (strstr(cu_gfx_query_renderer(), "llvmpipe")) {
        char path[600];
        snprintf(path, sizeof path, "%s/assets/goldens/layer_pools_field_480x270.png", CUMULUS_SOURCE_DIR);
        int gw = 0, gh = 0, gn = 0;
        unsigned char *gp = stbi_load(path, &gw, &gh, &gn, 4);
        CHECK_MSG(gp && gw == W && gh == H && memcmp(gp, pooled[0], nb) == 0,
                  "llvmpipe: the pooled frame is not the per-texture renderer's bytes (%s)", path);
        stbi_image_free(gp);
    }
    for (int c = 0; c < 2; c++) {
        free(pooled[c]);
        free(single[c]);
    }
    for (int i = 0; i < NL; i++) {
        cu_gfx_texture_destroy(tex[i]);
        cu_texenc_free(&enc[i]);
    }
    cu_renderer_set_cloud_cache(NULL);
    cu_gfx_target_destroy(t);
    close_terrain_only(&sc, &s, &gs);
}
