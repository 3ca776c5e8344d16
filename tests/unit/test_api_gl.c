/* test_api_gl.c — cumulus_render of the embedding API (docs/embedding.md) in a headless EGL context: every
 * piece of GL state the header lists is the same after the call as before (set to unusual values
 * first), the game's geometry stays in front (depth-tested composite), the clouds-only mode leaves
 * transparent pixels where there is no cloud, and a world driven for 200 frames with moving clouds,
 * a sun change and resizes renders without a GL error and frees everything (ASan/LSan build).
 */
#include <epoxy/gl.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "cumulus/cumulus.h"
#include "gfx/renderer.h"
#include "platform/platform.h"
#include "tests/test.h"

static const char *k_scene =
    "{\"version\": 1, \"sun\": {\"direction\": [0.4, 0.8, 0.2]}, \"shadows\": \"off\","
    " \"bake\": {\"views\": 4, \"resolution\": 32, \"voxels\": 20, \"orders\": 2, \"pattern_radius\": 2},"
    " \"clouds\": [{\"name\": \"a\", \"position\": [0, 1500, 0], \"extinction\": 0.01,"
    "   \"ellipsoids\": [{\"center\": [0, 0, 0], \"radii\": [600, 400, 500], \"density_center\": 1, \"density_surface\": 0.3}]}],"
    " \"camera\": {\"eye\": [-3000, 50, 0], \"look\": [0, 1500, 0]}}";

typedef struct fx {
    cu_context ctx;
    GLuint fbo, color, depth;
    int w, h;
    cumulus_world sky;
} fx;

static bool fx_begin_scene(fx *f, int w, int h, bool sync, const char *scene) {
    memset(f, 0, sizeof *f);
    cu_error err = {0};
    f->ctx = cu_context_make_headless(NULL, &err);
    CHECK_MSG(f->ctx.id != 0, "EGL: %s", err.msg);
    if (!f->ctx.id) return false;
    f->w = w;
    f->h = h;
    glGenFramebuffers(1, &f->fbo);
    glBindFramebuffer(GL_FRAMEBUFFER, f->fbo);
    glGenRenderbuffers(1, &f->color);
    glBindRenderbuffer(GL_RENDERBUFFER, f->color);
    glRenderbufferStorage(GL_RENDERBUFFER, GL_RGBA8, w, h);
    glFramebufferRenderbuffer(GL_FRAMEBUFFER, GL_COLOR_ATTACHMENT0, GL_RENDERBUFFER, f->color);
    glGenRenderbuffers(1, &f->depth);
    glBindRenderbuffer(GL_RENDERBUFFER, f->depth);
    glRenderbufferStorage(GL_RENDERBUFFER, GL_DEPTH_COMPONENT24, w, h);
    glFramebufferRenderbuffer(GL_FRAMEBUFFER, GL_DEPTH_ATTACHMENT, GL_RENDERBUFFER, f->depth);
    CHECK(glCheckFramebufferStatus(GL_FRAMEBUFFER) == GL_FRAMEBUFFER_COMPLETE);
    f->sky = cumulus_world_make(&(cumulus_world_desc){.gl = true, .threads = 2, .sync_bake = sync});
    CHECK(f->sky.id != 0);
    if (!f->sky.id) return false;
    CHECK_MSG(cumulus_load_memory(f->sky, scene, strlen(scene), "gl-test") == CUMULUS_OK, "load: %s",
              cumulus_last_error(f->sky));
    return true;
}

static bool fx_begin(fx *f, int w, int h, bool sync) { return fx_begin_scene(f, w, h, sync, k_scene); }

static void fx_end(fx *f) {
    cumulus_world_destroy(f->sky);
    glDeleteFramebuffers(1, &f->fbo);
    GLuint rb[2] = {f->color, f->depth};
    glDeleteRenderbuffers(2, rb);
    cu_context_destroy(f->ctx);
}

typedef struct snap {
    GLint ints[40];
    GLfloat floats[8];
    GLboolean bools[12];
} snap;

static void take(snap *s) {
    memset(s, 0, sizeof *s);
    GLint *i = s->ints;
    glGetIntegerv(GL_DRAW_FRAMEBUFFER_BINDING, i++);
    glGetIntegerv(GL_READ_FRAMEBUFFER_BINDING, i++);
    glGetIntegerv(GL_VIEWPORT, i);
    i += 4;
    glGetIntegerv(GL_SCISSOR_BOX, i);
    i += 4;
    glGetIntegerv(GL_CURRENT_PROGRAM, i++);
    glGetIntegerv(GL_VERTEX_ARRAY_BINDING, i++);
    glGetIntegerv(GL_ARRAY_BUFFER_BINDING, i++);
    glGetIntegerv(GL_ACTIVE_TEXTURE, i++);
    GLint active = s->ints[13];
    for (int u = 0; u < 4; u++) {
        glActiveTexture((GLenum)(GL_TEXTURE0 + u));
        glGetIntegerv(GL_TEXTURE_BINDING_2D, i++);
    }
    glActiveTexture((GLenum)active);
    glGetIntegerv(GL_BLEND_SRC_RGB, i++);
    glGetIntegerv(GL_BLEND_DST_RGB, i++);
    glGetIntegerv(GL_BLEND_SRC_ALPHA, i++);
    glGetIntegerv(GL_BLEND_DST_ALPHA, i++);
    glGetIntegerv(GL_BLEND_EQUATION_RGB, i++);
    glGetIntegerv(GL_BLEND_EQUATION_ALPHA, i++);
    glGetIntegerv(GL_DEPTH_FUNC, i++);
    if (epoxy_gl_version() >= 45 || epoxy_has_gl_extension("GL_ARB_clip_control")) {
        glGetIntegerv(GL_CLIP_ORIGIN, i++);
        glGetIntegerv(GL_CLIP_DEPTH_MODE, i++);
    }
    glGetFloatv(GL_COLOR_CLEAR_VALUE, s->floats);
    glGetFloatv(GL_DEPTH_CLEAR_VALUE, s->floats + 4);
    GLboolean *b = s->bools;
    *b++ = glIsEnabled(GL_BLEND);
    *b++ = glIsEnabled(GL_DEPTH_TEST);
    *b++ = glIsEnabled(GL_CULL_FACE);
    *b++ = glIsEnabled(GL_STENCIL_TEST);
    *b++ = glIsEnabled(GL_SCISSOR_TEST);
    *b++ = glIsEnabled(GL_FRAMEBUFFER_SRGB);
    glGetBooleanv(GL_DEPTH_WRITEMASK, b++);
    glGetBooleanv(GL_COLOR_WRITEMASK, b);
}

TEST(api_gl, render_restores_state) {
    fx f;
    if (!fx_begin(&f, 96, 64, true)) return;
    cumulus_update(f.sky, 0.016, &(cumulus_camera){.eye = {-3000, 50, 0}, .look = {0, 1500, 0}, .fov = 60});
    /* unusual game state */
    GLuint vao, buf, tex;
    glGenVertexArrays(1, &vao);
    glBindVertexArray(vao);
    glGenBuffers(1, &buf);
    glBindBuffer(GL_ARRAY_BUFFER, buf);
    glGenTextures(1, &tex);
    glActiveTexture(GL_TEXTURE2);
    glBindTexture(GL_TEXTURE_2D, tex);
    glBindFramebuffer(GL_FRAMEBUFFER, f.fbo);
    glViewport(3, 4, 50, 40);
    glScissor(1, 2, 30, 20);
    glEnable(GL_SCISSOR_TEST);
    glEnable(GL_CULL_FACE);
    glEnable(GL_BLEND);
    glBlendFuncSeparate(GL_DST_COLOR, GL_ZERO, GL_ONE, GL_ONE);
    glBlendEquationSeparate(GL_FUNC_REVERSE_SUBTRACT, GL_MAX);
    glEnable(GL_DEPTH_TEST);
    glDepthFunc(GL_GEQUAL);
    glDepthMask(GL_FALSE);
    glColorMask(GL_TRUE, GL_FALSE, GL_TRUE, GL_FALSE);
    glClearColor(0.25f, 0.5f, 0.75f, 0.125f);
    glClearDepth(0.5);
    glEnable(GL_STENCIL_TEST);
    snap before, after;
    take(&before);
    CHECK(cumulus_render(f.sky, &(cumulus_render_desc){.framebuffer = f.fbo, .width = f.w, .height = f.h}) == CUMULUS_OK);
    take(&after);
    for (int k = 0; k < 40; k++) CHECK_MSG(before.ints[k] == after.ints[k], "int state %d: %d -> %d", k, before.ints[k], after.ints[k]);
    for (int k = 0; k < 8; k++) CHECK_MSG(before.floats[k] == after.floats[k], "float state %d", k);
    for (int k = 0; k < 12; k++) CHECK_MSG(before.bools[k] == after.bools[k], "bool state %d", k);
    CHECK_EQ_INT(glGetError(), GL_NO_ERROR);
    glDeleteTextures(1, &tex);
    glDeleteBuffers(1, &buf);
    glDeleteVertexArrays(1, &vao);
    fx_end(&f);
}

TEST(api_gl, geometry_stays_in_front_and_clouds_only_is_transparent) {
    fx f;
    if (!fx_begin(&f, 64, 48, true)) return;
    cumulus_update(f.sky, 0.016, &(cumulus_camera){.eye = {-3000, 50, 0}, .look = {0, 1500, 0}, .fov = 60});
    glBindFramebuffer(GL_FRAMEBUFFER, f.fbo);
    glViewport(0, 0, f.w, f.h);
    glClearColor(0, 0, 0, 0);
    glClearDepth(1.0);
    glClear(GL_COLOR_BUFFER_BIT | GL_DEPTH_BUFFER_BIT);
    /* the "game" covers the left half: depth 0.5 there, colour (10, 20, 30) */
    glEnable(GL_SCISSOR_TEST);
    glScissor(0, 0, f.w / 2, f.h);
    glClearColor(10 / 255.0f, 20 / 255.0f, 30 / 255.0f, 1);
    glClearDepth(0.5);
    glClear(GL_COLOR_BUFFER_BIT | GL_DEPTH_BUFFER_BIT);
    glDisable(GL_SCISSOR_TEST);
    CHECK(cumulus_render(f.sky, &(cumulus_render_desc){.framebuffer = f.fbo, .width = f.w, .height = f.h}) == CUMULUS_OK);
    unsigned char *px = malloc((size_t)f.w * (size_t)f.h * 4);
    glPixelStorei(GL_PACK_ALIGNMENT, 1);
    glReadPixels(0, 0, f.w, f.h, GL_RGBA, GL_UNSIGNED_BYTE, px);
    int left_bad = 0, right_sky = 0;
    for (int y = 0; y < f.h; y++)
        for (int x = 0; x < f.w; x++) {
            const unsigned char *p = px + 4 * (y * f.w + x);
            if (x < f.w / 2)
                left_bad += p[0] != 10 || p[1] != 20 || p[2] != 30;
            else
                right_sky += p[3] == 255 && (p[2] > p[0]); /* opaque, bluish sky */
        }
    CHECK_EQ_INT(left_bad, 0);
    CHECK_MSG(right_sky > f.w * f.h / 4, "sky pixels on the right: %d", right_sky);
    /* clouds only, over everything, onto transparent black: the corners (no cloud) stay 0 */
    glClearColor(0, 0, 0, 0);
    glClearDepth(1.0);
    glClear(GL_COLOR_BUFFER_BIT | GL_DEPTH_BUFFER_BIT);
    CHECK(cumulus_render(f.sky, &(cumulus_render_desc){.framebuffer = f.fbo, .width = f.w, .height = f.h,
                                                       .no_sky = true, .over_everything = true}) == CUMULUS_OK);
    glReadPixels(0, 0, f.w, f.h, GL_RGBA, GL_UNSIGNED_BYTE, px);
    int covered = 0;
    for (int i = 0; i < f.w * f.h; i++) covered += px[4 * i + 3] > 0;
    CHECK_EQ_INT(px[3], 0);
    CHECK_MSG(covered > 0 && covered < f.w * f.h / 2, "cloud pixels %d of %d", covered, f.w * f.h);
    free(px);
    fx_end(&f);
}

TEST(api_gl, frames_200_async_moves_resizes) {
    fx f;
    if (!fx_begin(&f, 80, 60, false)) return;
    cumulus_cloud extra = cumulus_cloud_add(f.sky, &(cumulus_cloud_desc){.template_name = "a", .position = {800, 1700, 400}});
    CHECK(extra.id != 0);
    for (int i = 0; i < 200; i++) {
        double t = i * 0.02;
        cumulus_camera cam = {.eye = {-3000 * cos(t), 60, -3000 * sin(t)}, .look = {0, 1500, 0}, .fov = 60, .aspect = 4.0 / 3};
        CHECK(cumulus_update(f.sky, 0.016, &cam) == CUMULUS_OK);
        cumulus_cloud_move(f.sky, extra, (double[3]){800 + i, 1700, 400});
        if (i == 120) CHECK(cumulus_set_sun(f.sky, (double[3]){-0.3, 0.9, 0.2}, (double[3]){1.2, 1.1, 1.0}));
        int w = i < 100 ? 80 : 64, h = i < 100 ? 60 : 40;
        CHECK(cumulus_render(f.sky, &(cumulus_render_desc){.framebuffer = f.fbo, .width = w, .height = h}) == CUMULUS_OK);
        cumulus_event ev;
        while (cumulus_poll_event(f.sky, &ev)) CHECK(ev.type != CUMULUS_EVENT_BAKE_FAILED);
    }
    CHECK_EQ_INT(glGetError(), GL_NO_ERROR);
    CHECK(cumulus_cloud_remove(f.sky, extra));
    fx_end(&f);
}

TEST(api_gl, render_needs_gl_world) {
    cumulus_world w = cumulus_world_make(&(cumulus_world_desc){.threads = 1});
    CHECK(cumulus_render(w, &(cumulus_render_desc){.width = 8, .height = 8}) == CUMULUS_ERROR_INPUT);
    CHECK(strstr(cumulus_last_error(w), ".gl = true") != NULL);
    cumulus_world_destroy(w);
}

/* A sunset tint through cumulus_set_sun changes the drawn clouds' colour in the next frame, per
 * channel, without a bake (the layers are per unit I0; docs/time_of_day.md "Colour and intensity"):
 * clouds alone over transparent black, read back as straight sRGB, decoded to linear: red stays,
 * green is × 0.5 and blue × 0.25 within the 8-bit rounding, alpha is unchanged. */
static double srgb_dec(unsigned char v) {
    double c = v / 255.0;
    return c <= 0.04045 ? c / 12.92 : pow((c + 0.055) / 1.055, 2.4);
}

TEST(api_gl, tint_recolours_clouds_without_a_bake) {
    fx f;
    if (!fx_begin(&f, 64, 48, true)) return;
    cumulus_camera cam = {.eye = {-3000, 50, 0}, .look = {0, 1500, 0}, .fov = 60};
    cumulus_update(f.sky, 0.016, &cam);
    size_t n = (size_t)f.w * (size_t)f.h * 4;
    unsigned char *a = malloc(n), *b = malloc(n);
    glPixelStorei(GL_PACK_ALIGNMENT, 1);
    for (int pass = 0; pass < 2; pass++) {
        if (pass == 1) {
            CHECK(cumulus_set_sun(f.sky, (double[3]){0.4, 0.8, 0.2}, (double[3]){1.0, 0.5, 0.25}));
            CHECK(cumulus_update(f.sky, 0.016, &cam) == CUMULUS_OK);
            CHECK_EQ_INT(cumulus_query_bakes_pending(f.sky), 0);
        }
        glBindFramebuffer(GL_FRAMEBUFFER, f.fbo);
        glViewport(0, 0, f.w, f.h);
        glClearColor(0, 0, 0, 0);
        glClearDepth(1.0);
        glClear(GL_COLOR_BUFFER_BIT | GL_DEPTH_BUFFER_BIT);
        CHECK(cumulus_render(f.sky, &(cumulus_render_desc){.framebuffer = f.fbo, .width = f.w, .height = f.h,
                                                           .no_sky = true, .over_everything = true}) == CUMULUS_OK);
        glReadPixels(0, 0, f.w, f.h, GL_RGBA, GL_UNSIGNED_BYTE, pass ? b : a);
    }
    int used = 0, alpha_bad = 0, red_bad = 0;
    double g_ratio = 0, b_ratio = 0;
    for (size_t i = 0; i < n; i += 4) {
        if (a[i + 3] != b[i + 3]) alpha_bad++;
        if (a[i + 3] < 128) continue; /* thin edges: premultiplied rounding dominates */
        double ra = srgb_dec(a[i]), ga = srgb_dec(a[i + 1]), ba = srgb_dec(a[i + 2]);
        if (!(ga > 0.1 && ba > 0.1) || a[i] == 255) continue;
        used++;
        if (abs((int)a[i] - (int)b[i]) > 1) red_bad++;
        (void)ra;
        g_ratio += srgb_dec(b[i + 1]) / ga;
        b_ratio += srgb_dec(b[i + 2]) / ba;
    }
    CHECK_MSG(used > 20, "cloud pixels compared: %d", used);
    if (used > 0) {
        g_ratio /= used;
        b_ratio /= used;
    }
    fprintf(stderr, "tint: %d pixels, green ratio %.4f, blue ratio %.4f\n", used, g_ratio, b_ratio);
    CHECK_EQ_INT(alpha_bad, 0);
    CHECK_EQ_INT(red_bad, 0);
    CHECK_MSG(fabs(g_ratio - 0.5) < 0.03, "green ratio %.4f over %d pixels", g_ratio, used);
    CHECK_MSG(fabs(b_ratio - 0.25) < 0.03, "blue ratio %.4f over %d pixels", b_ratio, used);
    free(a);
    free(b);
    fx_end(&f);
}

/* docs/time_of_day.md §7: a scene that bakes its ambient light split by source (sun.ambient_layout
 * "split") takes a new sky and ground radiance from cumulus_set_ambient with no bake, and its
 * clouds then look as a fresh mixed bake at that ambient light, channel by channel: sky (0.3,
 * 0.04, 0.3) over ground (0.1, 0.02, 0.1) gives the red and blue of a bake at sun.ambient (0.3,
 * 0.1) and the green of one at (0.04, 0.02). rgba16f layers; the scene is lit by the pattern
 * (no photon noise), so only rounding separates them. */
static const char *k_amb_scene =
    "{\"version\": 1, \"sun\": {\"direction\": [0.4, 0.8, 0.2], \"ambient\": [%g, %g]%s}, \"shadows\": \"off\","
    " \"runtime\": {\"texture_format\": \"rgba16f\"},"
    " \"bake\": {\"views\": 4, \"resolution\": 32, \"voxels\": 20, \"orders\": 2, \"pattern_radius\": 2},"
    " \"clouds\": [{\"name\": \"a\", \"position\": [0, 1500, 0], \"extinction\": 0.01,"
    "   \"ellipsoids\": [{\"center\": [0, 0, 0], \"radii\": [600, 400, 500], \"density_center\": 1, \"density_surface\": 0.3}]}],"
    " \"camera\": {\"eye\": [-3000, 50, 0], \"look\": [0, 1500, 0]}}";

/* Load the ambient scene into a new world of f (the old one destroyed) and draw its clouds alone. */
static bool amb_world(fx *f, double sky, double ground, bool split) {
    cumulus_world_destroy(f->sky);
    char text[2048];
    snprintf(text, sizeof text, k_amb_scene, sky, ground, split ? ", \"ambient_layout\": \"split\"" : "");
    f->sky = cumulus_world_make(&(cumulus_world_desc){.gl = true, .threads = 2, .sync_bake = true});
    bool ok = cumulus_load_memory(f->sky, text, strlen(text), "amb-test") == CUMULUS_OK;
    CHECK_MSG(ok, "load: %s", cumulus_last_error(f->sky));
    return ok;
}

static void amb_draw(fx *f, unsigned char *px) {
    cumulus_camera cam = {.eye = {-3000, 50, 0}, .look = {0, 1500, 0}, .fov = 60};
    CHECK(cumulus_update(f->sky, 0.016, &cam) == CUMULUS_OK);
    glBindFramebuffer(GL_FRAMEBUFFER, f->fbo);
    glViewport(0, 0, f->w, f->h);
    glClearColor(0, 0, 0, 0);
    glClearDepth(1.0);
    glClear(GL_COLOR_BUFFER_BIT | GL_DEPTH_BUFFER_BIT);
    CHECK(cumulus_render(f->sky, &(cumulus_render_desc){.framebuffer = f->fbo, .width = f->w, .height = f->h,
                                                         .no_sky = true, .over_everything = true}) == CUMULUS_OK);
    glPixelStorei(GL_PACK_ALIGNMENT, 1);
    glReadPixels(0, 0, f->w, f->h, GL_RGBA, GL_UNSIGNED_BYTE, px);
}

TEST(api_gl, ambient_recolours_clouds_without_a_bake) {
    fx f;
    if (!fx_begin(&f, 64, 48, true)) return;
    size_t n = (size_t)f.w * (size_t)f.h * 4;
    unsigned char *split0 = malloc(n), *split1 = malloc(n), *mixed_a = malloc(n), *mixed_b = malloc(n);
    const double sky[3] = {0.3, 0.04, 0.3}, ground[3] = {0.1, 0.02, 0.1};
    if (amb_world(&f, 0.04, 0.02, false)) {
        amb_draw(&f, mixed_a);
        CHECK(!cumulus_set_ambient(f.sky, sky, ground)); /* baked in: nothing changes */
    }
    if (amb_world(&f, 0.3, 0.1, false)) amb_draw(&f, mixed_b);
    if (amb_world(&f, 0.04, 0.02, true)) {
        amb_draw(&f, split0);
        cumulus_event ev;
        while (cumulus_poll_event(f.sky, &ev)) {}
        CHECK(cumulus_set_ambient(f.sky, sky, ground));
        int pending = 0, bake_events = 0;
        for (int i = 0; i < 20; i++) {
            CHECK(cumulus_update(f.sky, 0.016, NULL) == CUMULUS_OK);
            pending += cumulus_query_bakes_pending(f.sky);
            while (cumulus_poll_event(f.sky, &ev))
                bake_events += ev.type == CUMULUS_EVENT_BAKE_PROGRESS || ev.type == CUMULUS_EVENT_BAKE_DONE ||
                               ev.type == CUMULUS_EVENT_BAKE_FAILED;
        }
        CHECK_EQ_INT(pending, 0);
        CHECK_EQ_INT(bake_events, 0);
        amb_draw(&f, split1);
    }
    int cloud = 0, bad = 0, worst = 0, changed = 0;
    for (size_t i = 0; i < n; i += 4) {
        if (mixed_a[i + 3] == 0) continue;
        cloud++;
        int d[5] = {abs(split0[i] - mixed_a[i]), abs(split0[i + 1] - mixed_a[i + 1]), abs(split1[i] - mixed_b[i]),
                    abs(split1[i + 1] - mixed_a[i + 1]), abs(split1[i + 2] - mixed_b[i + 2])};
        for (int k = 0; k < 5; k++) {
            if (d[k] > worst) worst = d[k];
            bad += d[k] > 1;
        }
        bad += split1[i + 3] != mixed_a[i + 3] || split0[i + 3] != mixed_a[i + 3];
        changed += split1[i] != split0[i];
    }
    fprintf(stderr, "ambient: %d cloud pixels, largest difference from the mixed bakes %d/255, %d pixels recoloured\n", cloud,
            worst, changed);
    CHECK_MSG(cloud > 20, "cloud pixels: %d", cloud);
    CHECK_MSG(bad == 0, "%d channel values off the mixed bakes by more than 1/255 (worst %d)", bad, worst);
    CHECK_MSG(changed > cloud / 2, "the new sky changed %d of %d pixels", changed, cloud);
    CHECK(cumulus_set_ambient(f.sky, NULL, NULL)); /* back to I0 · sun.ambient */
    free(split0);
    free(split1);
    free(mixed_a);
    free(mixed_b);
    fx_end(&f);
}

/* Mip trimming through the API (docs/sky_scale.md §2, docs/embedding.md "GPU memory"): cumulus_render
 * tells the cloud module the height of the frame it draws, so a distant cloud drawn into a small
 * frame holds fewer GPU bytes than in a large one (cumulus_query_gpu), while every frame stays
 * byte for byte the frame drawn from all levels: the large frame trims nothing; the small frames
 * keep every level for the hysteresis' 29 frames and drop them at the 30th, with the same pixels;
 * the large frame brings them back in that very call, with the same pixels as before. */
static const char *k_far_scene =
    "{\"version\": 1, \"sun\": {\"direction\": [0.4, 0.8, 0.2]}, \"shadows\": \"off\","
    " \"bake\": {\"views\": 4, \"resolution\": 128, \"voxels\": 20, \"orders\": 2, \"pattern_radius\": 2},"
    " \"clouds\": [{\"name\": \"far\", \"position\": [0, 1500, 0], \"extinction\": 0.01,"
    "   \"ellipsoids\": [{\"center\": [0, 0, 0], \"radii\": [600, 400, 500], \"density_center\": 1, \"density_surface\": 0.3}]}],"
    " \"camera\": {\"eye\": [-10000, 900, 0], \"look\": [0, 1500, 0]}}";

static void far_frame(fx *f, int w, int h, unsigned char *px) {
    cumulus_camera cam = {.eye = {-10000, 900, 0}, .look = {0, 1500, 0}, .fov = 60, .aspect = (double)w / h};
    CHECK(cumulus_update(f->sky, 1.0 / 60, &cam) == CUMULUS_OK);
    glBindFramebuffer(GL_FRAMEBUFFER, f->fbo);
    glViewport(0, 0, f->w, f->h);
    glClearColor(0, 0, 0, 0);
    glClearDepth(1.0);
    glClear(GL_COLOR_BUFFER_BIT | GL_DEPTH_BUFFER_BIT);
    CHECK(cumulus_render(f->sky, &(cumulus_render_desc){.framebuffer = f->fbo, .width = w, .height = h}) == CUMULUS_OK);
    glBindFramebuffer(GL_READ_FRAMEBUFFER, f->fbo);
    glPixelStorei(GL_PACK_ALIGNMENT, 1);
    glReadPixels(0, 0, w, h, GL_RGBA, GL_UNSIGNED_BYTE, px);
}

static long px_diff(const unsigned char *a, const unsigned char *b, size_t n) {
    long d = 0;
    for (size_t i = 0; i < n; i++) d += a[i] != b[i];
    return d;
}

TEST(api_gl, small_frame_trims_a_distant_cloud) {
    enum { LW = 640, LH = 360, SW = 80, SH = 45 };
    fx f;
    if (!fx_begin_scene(&f, LW, LH, true, k_far_scene)) return;
    /* every frame draws its quads directly: the far-cloud cache (docs/sky_scale.md §5) would
     * composite a static camera's later frames from its first one and sample no layer */
    cu_renderer_set_cloud_cache(&(cu_cloud_cache_desc){.off = true});
    unsigned char *large0 = malloc((size_t)LW * LH * 4), *large1 = malloc((size_t)LW * LH * 4);
    unsigned char *small0 = malloc((size_t)SW * SH * 4), *small = malloc((size_t)SW * SH * 4);
    cumulus_gpu_info g0, g;
    far_frame(&f, LW, LH, large0);
    CHECK(cumulus_query_gpu(f.sky, &g0));
    fprintf(stderr, "far cloud at %dx%d: %llu of %llu bytes, %d textures\n", LW, LH, (unsigned long long)g0.bytes,
            (unsigned long long)g0.full_bytes, g0.textures);
    CHECK_MSG(g0.textures == 5, "textures: %d (4 ring views + under view)", g0.textures);
    CHECK_MSG(g0.bytes > 0 && g0.bytes == g0.full_bytes, "the large frame holds %llu of %llu bytes",
              (unsigned long long)g0.bytes, (unsigned long long)g0.full_bytes);
    long cloud = 0;
    for (long i = 0; i < (long)LW * LH; i++) cloud += large0[4 * i + 3] > 0;
    CHECK_MSG(cloud > 50, "cloud pixels in the large frame: %ld", cloud);
    /* small frames: levels are dropped at the end of the first window of 30 frames in which no
     * frame needed them (the window that began with the large frame holds it: 29 + 30 frames) */
    int trimmed_at = -1;
    long differ = 0;
    for (int i = 0; i < 70; i++) {
        far_frame(&f, SW, SH, i == 0 ? small0 : small);
        CHECK(cumulus_query_gpu(f.sky, &g));
        if (g.bytes < g0.bytes && trimmed_at < 0) trimmed_at = i;
        if (i > 0) differ += px_diff(small0, small, (size_t)SW * SH * 4) != 0;
    }
    fprintf(stderr, "far cloud at %dx%d: %llu of %llu bytes (trimmed at small frame %d)\n", SW, SH,
            (unsigned long long)g.bytes, (unsigned long long)g.full_bytes, trimmed_at);
    CHECK_MSG(trimmed_at >= 29 && trimmed_at <= 59, "levels dropped at small frame %d", trimmed_at);
    long small_cloud = 0;
    for (long i = 0; i < (long)SW * SH; i++) small_cloud += small0[4 * i + 3] > 0;
    CHECK_MSG(small_cloud >= 4, "cloud pixels in the small frame: %ld", small_cloud);
    CHECK_MSG(differ == 0, "%ld small frames differ from the first (drawn from every level)", differ);
    CHECK_MSG(g.bytes < g0.bytes / 4, "the small frame holds %llu bytes, the large one %llu", (unsigned long long)g.bytes,
              (unsigned long long)g0.bytes);
    CHECK(g.full_bytes == g0.full_bytes && g.peak_bytes >= g0.bytes && g.textures == g0.textures);
    /* the large frame again: every level back in that very call, the same pixels */
    far_frame(&f, LW, LH, large1);
    CHECK(cumulus_query_gpu(f.sky, &g));
    CHECK_MSG(g.bytes == g0.bytes, "back at %dx%d: %llu bytes, before %llu", LW, LH, (unsigned long long)g.bytes,
              (unsigned long long)g0.bytes);
    CHECK_MSG(px_diff(large0, large1, (size_t)LW * LH * 4) == 0, "the large frame differs after the trim");
    CHECK_EQ_INT(glGetError(), GL_NO_ERROR);
    cu_renderer_set_cloud_cache(NULL);
    free(large0);
    free(large1);
    free(small0);
    free(small);
    fx_end(&f);
}
