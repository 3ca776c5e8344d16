/* test_gfx_window.c — the GLFW window path (needs a display: ctest runs it under xvfb-run).
 *
 * Opens a window with a GL 3.3 core context through platform_glfw.c, draws the terrain-only
 * scene with the same renderer as the headless tests, reads the window's back buffer and checks
 * it holds the frame (sky on top, terrain at the bottom, the same pixels as the offscreen
 * target), polls input, and closes. Without a display it must fail cleanly with a message.
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "frame/gfx_scene.h"
#include "core/image.h"
#include "tests/test.h"

TEST(gfx_window, opens_draws_and_screenshots) {
    CHECK_MSG(cu_platform_has_display(), "no DISPLAY: run this test under xvfb-run");
    if (!cu_platform_has_display()) return;
    cu_gfx_session s;
    cu_error err = {0};
    cu_status st = cu_gfx_session_begin_window(&s, &(cu_window_desc){.width = 320, .height = 180}, NULL, &err);
    CHECK_MSG(st == 0, "window: %s", err.msg);
    if (st) return;
    cu_scene sc;
    char path[600];
    snprintf(path, sizeof path, "%s/assets/scenes/terrain_only.json", CUMULUS_SOURCE_DIR);
    CHECK_MSG(cu_scene_load_file(&sc, path, &err) == 0, "%s", err.msg);
    cu_gfx_scene gs;
    CHECK_MSG(cu_gfx_scene_make(&gs, &sc, NULL, &err) == 0, "%s", err.msg);
    int w = 0, h = 0;
    cu_window_framebuffer_size(s.win, &w, &h);
    CHECK(w > 0 && h > 0);
    cu_view_desc v = {.eye = {-6500, 2800, -5000}, .look = {0, 0, 0}, .fov = 60}; /* above the rim */
    cu_frame_desc f = cu_gfx_scene_frame(&gs, &v);
    uint8_t *win = malloc((size_t)w * (size_t)h * 4), *off = malloc((size_t)w * (size_t)h * 4);
    for (int frame = 0; frame < 3; frame++) {
        cu_input in;
        cu_window_poll(s.win, &in);
        CHECK(!in.close_requested);
        cu_gfx_frame_begin();
        CHECK(cu_renderer_draw((cu_target){0}, w, h, &f, &err) == 0);
        if (frame == 2) {
            char shot[600];
            snprintf(shot, sizeof shot, "%s/window.png", cu_test_tmpdir());
            CHECK_MSG(cu_gfx_screenshot_png((cu_target){0}, w, h, shot, &err) == 0, "%s", err.msg);
        }
        cu_window_swap(s.win);
    }
    cu_window_set_title(s.win, "cumulus test");
    /* the back buffer after a fresh draw equals the offscreen rendering of the same frame */
    CHECK(cu_renderer_draw((cu_target){0}, w, h, &f, &err) == 0);
    cu_target t = cu_gfx_target_make(w, h);
    CHECK(cu_renderer_draw(t, 0, 0, &f, &err) == 0);
    CHECK(cu_gfx_target_read_rgba8(t, off, &err) == 0);
    CHECK(cu_renderer_draw((cu_target){0}, w, h, &f, &err) == 0);
    char shot2[600];
    snprintf(shot2, sizeof shot2, "%s/window2.png", cu_test_tmpdir());
    CHECK(cu_gfx_screenshot_png((cu_target){0}, w, h, shot2, &err) == 0);
    cu_image img = {0};
    CHECK(cu_image_read_png(&img, shot2, &err) == 0);
    if (img.rgba) {
        cu_image_to_rgba8(&img, win);
        int diff = 0;
        for (int i = 0; i < w * h * 4; i++) diff += abs((int)win[i] - (int)off[i]) > 1;
        CHECK_MSG(diff == 0, "%d window values differ from the offscreen frame", diff);
        const uint8_t *top = win + 4 * (w / 2), *bot = win + 4 * ((size_t)(h - 1) * (size_t)w + (size_t)(w / 2));
        CHECK_MSG(top[2] > top[0], "top %d,%d,%d is not sky", top[0], top[1], top[2]);
        CHECK_MSG(bot[1] > bot[2], "bottom %d,%d,%d is not terrain", bot[0], bot[1], bot[2]);
    }
    cu_image_free(&img);
    free(win);
    free(off);
    cu_gfx_target_destroy(t);
    cu_gfx_scene_destroy(&gs);
    cu_scene_free(&sc);
    cu_gfx_session_end(&s);
}

TEST(gfx_window, no_display_fails_cleanly) {
    const char *d = getenv("DISPLAY");
    char saved[256] = "";
    if (d) snprintf(saved, sizeof saved, "%s", d);
    unsetenv("DISPLAY");
    unsetenv("WAYLAND_DISPLAY");
    cu_error err = {0};
    cu_window w = cu_window_make(NULL, &err);
    CHECK(w.id == 0);
    CHECK_EQ_INT(err.status, CU_EXIT_IO);
    CHECK(strstr(err.msg, "no display") != NULL);
    if (saved[0]) setenv("DISPLAY", saved, 1);
}
