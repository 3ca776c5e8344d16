/* cmd_view.c — `cumulus view [SCENE]`: the interactive window (docs/renderer.md).
 *
 * A free-fly camera over the scene: left click captures the mouse for mouse look, WASD moves,
 * Q/E (or Ctrl/Space) go down/up, Shift is ten times faster; ESC or the close button quits; [ and ]
 * move the time of day by 15 min (Shift: 1 h; docs/time_of_day.md): the sky, the terrain light and
 * the shadows' sun follow at once, the clouds are lit again in the background. The title shows the
 * frame time and the time of day. Shaders are re-read once a second (hot reload: edit
 * assets/shaders/NAME.frag and watch). For tests: --frames N quits after N frames and --screenshot
 * FILE writes the last one (read back from the window's back buffer). Without a display the same
 * frames are drawn headless through EGL when --frames or --screenshot is given (the window is
 * the only thing that needs a display); otherwise exit 3 with the reason.
 */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "app/cli.h"
#include "app/clouds.h"
#include "core/util.h"
#include "solar/solar.h"

typedef struct fly_camera { cu_v3 eye; double yaw, pitch; } fly_camera; /* radians; yaw = atan2(z, x) */

static cu_v3 fly_forward(const fly_camera *c) {
    return cu_v3_make(cos(c->pitch) * cos(c->yaw), sin(c->pitch), cos(c->pitch) * sin(c->yaw));
}

static void fly_update(fly_camera *c, const cu_input *in, double dt) {
    c->yaw += in->mouse_dx * 0.0025;
    c->pitch = cu_clamp(c->pitch - in->mouse_dy * 0.0025, -1.55, 1.55);
    cu_v3 f = fly_forward(c);
    cu_v3 right = cu_v3_norm(cu_v3_cross(f, cu_v3_make(0, 1, 0)));
    double speed = (in->down[CU_KEY_SHIFT] ? 2500.0 : 250.0) * dt;
    cu_v3 m = cu_v3_make(0, 0, 0);
    if (in->down[CU_KEY_W]) m = cu_v3_add(m, f);
    if (in->down[CU_KEY_S]) m = cu_v3_sub(m, f);
    if (in->down[CU_KEY_D]) m = cu_v3_add(m, right);
    if (in->down[CU_KEY_A]) m = cu_v3_sub(m, right);
    if (in->down[CU_KEY_E] || in->down[CU_KEY_SPACE]) m.y += 1;
    if (in->down[CU_KEY_Q] || in->down[CU_KEY_CTRL]) m.y -= 1;
    c->eye = cu_v3_add(c->eye, cu_v3_scale(m, speed));
}

/* The scene's sun at time of day t (sun.time set, direction from systems/solar). */
static bool sun_to_time(cu_scene *s, const cu_sun_time *t) {
    cu_solar at;
    if (!cu_solar_at(t->hours, t->latitude, t->day, &at)) return false;
    s->sun.has_time = true;
    s->sun.time = *t;
    memcpy(s->sun.direction, at.direction, sizeof at.direction);
    return true;
}

static cu_view_desc fly_view(const fly_camera *c, const cu_scene *s, double fov) {
    cu_view_desc v = {.fov = fov, .near_plane = s->camera.near_plane, .far_plane = s->camera.far_plane};
    cu_v3 look = cu_v3_add(c->eye, cu_v3_scale(fly_forward(c), 1000.0));
    v.eye[0] = c->eye.x; v.eye[1] = c->eye.y; v.eye[2] = c->eye.z;
    v.look[0] = look.x; v.look[1] = look.y; v.look[2] = look.z;
    return v;
}

CU_COMMAND(cmd_view, "view",
           "[SCENE] [--size WxH] [--eye X,Y,Z] [--look X,Y,Z] [--fov DEG] [--frames N] [--screenshot FILE.png] [--vsync]\n"
           "       [--no-plan] [--gpu-budget MIB] [--time HOURS] [--latitude DEG] [--day N]\n"
           "  mouse: left click toggles mouse look; WASD move, Q/E down/up, Shift fast, ESC quits;\n"
           "  [ and ] move the time of day by 15 min (Shift: 1 h); --time/--latitude/--day set the sun from a\n"
           "  time of day at the start (local mean solar time; default: the scene's sun.time, else 45 N, day 172)\n"
           "  the clouds follow the bake plan of the scene (`cumulus plan`); --no-plan bakes every product;\n"
           "  --gpu-budget bounds the cloud layers' GPU memory (MiB, 0 = no limit; default $CUMULUS_GPU_BUDGET_MB)",
           "open a window on a scene with a free-fly camera") {
    const char *scene_path = NULL, *shot = NULL;
    int w = 1280, h = 720, frames = 0, r;
    double eye[3], look[3], fov = -1;
    bool has_eye = false, has_look = false, vsync = false, no_plan = false;
    double gpu_budget = -1; /* --gpu-budget MiB; < 0: $CUMULUS_GPU_BUDGET_MB */
    double t_hours = -1, t_lat = -100, t_day = -1; /* --time, --latitude, --day (unset: < range) */
    for (int i = 1; i < argc; i++) {
        if ((r = cu_flag_size(argc, argv, &i, "--size", &w, &h))) { if (r < 0) return 2; continue; }
        if ((r = cu_flag_vec3(argc, argv, &i, "--eye", eye))) { if (r < 0) return 2; has_eye = true; continue; }
        if ((r = cu_flag_vec3(argc, argv, &i, "--look", look))) { if (r < 0) return 2; has_look = true; continue; }
        if ((r = cu_flag_double(argc, argv, &i, "--fov", 0.01, 179.0, &fov))) { if (r < 0) return 2; continue; }
        if ((r = cu_flag_int(argc, argv, &i, "--frames", 1, 1000000, &frames))) { if (r < 0) return 2; continue; }
        if ((r = cu_flag_str(argc, argv, &i, "--screenshot", &shot))) { if (r < 0) return 2; continue; }
        if ((r = cu_flag_bool(argv, &i, "--vsync", &vsync))) continue;
        if ((r = cu_flag_bool(argv, &i, "--no-plan", &no_plan))) continue;
        if ((r = cu_flag_double(argc, argv, &i, "--gpu-budget", 0, 1e7, &gpu_budget))) { if (r < 0) return 2; continue; }
        if ((r = cu_flag_double(argc, argv, &i, "--time", 0, 24, &t_hours))) { if (r < 0) return 2; continue; }
        if ((r = cu_flag_double(argc, argv, &i, "--latitude", -90, 90, &t_lat))) { if (r < 0) return 2; continue; }
        if ((r = cu_flag_double(argc, argv, &i, "--day", 1, CU_SOLAR_MAX_DAY, &t_day))) { if (r < 0) return 2; continue; }
        if (argv[i][0] == '-' && argv[i][1]) {
            cu_cli_error("view", "%s: unknown flag", argv[i]);
            return 2;
        }
        if (scene_path) {
            cu_cli_error("view", "%s: only one scene may be given", argv[i]);
            return 2;
        }
        scene_path = argv[i];
    }
    if (shot && !frames) frames = 1;
    cu_scene scene;
    cu_error err = {0};
    cu_status st = (!scene_path || !strcmp(scene_path, "-") || !strcmp(scene_path, "default"))
                       ? cu_scene_load_default(&scene, &err)
                       : cu_scene_load_file(&scene, scene_path, &err);
    if (st) {
        fprintf(stderr, "%s\n", err.msg);
        return st;
    }
    if (!has_eye) memcpy(eye, scene.camera.eye, sizeof eye);
    if (!has_look) memcpy(look, scene.camera.look, sizeof look);
    if (fov < 0) fov = scene.camera.fov > 0 ? scene.camera.fov : 60;
    cu_v3 d = cu_v3_sub(cu_v3_from(look), cu_v3_from(eye));
    if (cu_v3_len(d) == 0) {
        cu_cli_error("view", "--look: must differ from --eye");
        cu_scene_free(&scene);
        return 2;
    }
    d = cu_v3_norm(d);
    /* the time of day the [ ] keys move: the scene's, else the minute whose sun is nearest its direction */
    cu_sun_time tod = scene.sun.time;
    if (!scene.sun.has_time) cu_reflect_defaults(&cu_type_sun_time, &tod);
    if (t_lat >= -90) tod.latitude = t_lat;
    if (t_day >= 1) tod.day = (int)t_day;
    if (!scene.sun.has_time) tod.hours = cu_solar_nearest_hours(scene.sun.direction, tod.latitude, tod.day);
    if (t_hours >= 0) tod.hours = cu_solar_wrap_hours(t_hours);
    if ((t_hours >= 0 || t_lat >= -90 || t_day >= 1) && !sun_to_time(&scene, &tod)) {
        cu_cli_error("view", "--time/--latitude/--day: out of range");
        cu_scene_free(&scene);
        return 2;
    }
    fly_camera cam = {cu_v3_from(eye), atan2(d.z, d.x), asin(cu_clamp(d.y, -1, 1))};

    bool headless = !cu_platform_has_display();
    if (headless && !frames) {
        cu_cli_error("view", "no display (DISPLAY and WAYLAND_DISPLAY are unset): the window needs one; "
                             "use --frames N [--screenshot FILE] or `cumulus render` for headless frames");
        cu_scene_free(&scene);
        return CU_EXIT_IO;
    }
    if (headless) fprintf(stderr, "cumulus view: no display: drawing %d frame(s) headless (EGL)\n", frames);
    cu_gfx_session sess;
    st = headless ? cu_gfx_session_begin_headless(&sess, cu_app_gfx_desc(), &err)
                  : cu_gfx_session_begin_window(&sess, &(cu_window_desc){.width = w, .height = h, .vsync = vsync,
                                                                         .title = "cumulus view"},
                                                cu_app_gfx_desc(), &err);
    if (st) {
        cu_cli_error("view", "%s", err.msg);
        cu_scene_free(&scene);
        return CU_EXIT_IO;
    }
    cu_gfx_scene gs;
    int rc = 0;
    /* in a window, clouds bake in the background (previews first); headless frames wait */
    if (!headless) cu_app_clouds_set_async(true);
    cu_app_clouds_set_plan(!no_plan); /* the bake plan, unless --no-plan (docs/plan.md) */
    cu_app_clouds_set_gpu_budget(gpu_budget); /* < 0: $CUMULUS_GPU_BUDGET_MB (docs/caches.md) */
    /* hot reload of the scene file's clouds (and of $CUMULUS_BAKE_DIR's PNGs) */
    if (scene_path && strcmp(scene_path, "-") && strcmp(scene_path, "default")) cu_app_clouds_set_watch(scene_path);
    if ((st = cu_gfx_scene_make(&gs, &scene, cu_app_clouds(), &err))) {
        cu_cli_error("view", "%s", err.msg);
        cu_gfx_session_end(&sess);
        cu_scene_free(&scene);
        return st;
    }
    cu_target target = headless ? cu_gfx_target_make(w, h) : (cu_target){0};
    const cu_cloud_source *src = cu_app_clouds();
    double t_prev = cu_wall_seconds(), t_title = t_prev, t_reload = t_prev, acc = 0;
    int acc_n = 0;
    for (int frame = 0; frames == 0 || frame < frames; frame++) {
        cu_input in;
        memset(&in, 0, sizeof in);
        if (!headless) {
            cu_window_poll(sess.win, &in);
            if (in.close_requested || in.down[CU_KEY_ESCAPE]) break;
        }
        double now = cu_wall_seconds(), dt = now - t_prev;
        t_prev = now;
        if (dt > 0.25) dt = 0.25;
        fly_update(&cam, &in, dt);
        /* hours: 15 min a press, 1 h with Shift held at the press */
        const int R = CU_KEY_RIGHT_BRACKET, L = CU_KEY_LEFT_BRACKET;
        double tstep = 0.25 * (in.presses[R] - in.presses_shift[R]) + 1.0 * in.presses_shift[R] -
                       0.25 * (in.presses[L] - in.presses_shift[L]) - 1.0 * in.presses_shift[L];
        if (tstep != 0) {
            tod.hours = cu_solar_wrap_hours(tod.hours + tstep);
            if (sun_to_time(&scene, &tod)) {
                /* sky, terrain light and the shadows' sun in this frame; the clouds relight behind */
                cu_gfx_scene_set_sun(&gs, scene.sun.direction, scene.sun.irradiance);
                int changed = 0;
                if (src == cu_app_clouds() && gs.clouds_user &&
                    cu_clouds_source_reload(gs.clouds_user, &scene, &changed, &err))
                    CU_WARN("VIEW", "clouds keep their light: %s", err.msg);
            }
        }
        if (now - t_reload > 1.0) {
            cu_gfx_shader_reload_all();
            t_reload = now;
        }
        int fw = w, fh = h;
        if (!headless) cu_window_framebuffer_size(sess.win, &fw, &fh);
        if (fw <= 0 || fh <= 0) continue; /* minimised */
        cu_gfx_frame_begin();
        cu_view_desc v = fly_view(&cam, &scene, fov);
        cu_frame_desc f = cu_gfx_scene_frame(&gs, &v);
        if (src && src->frame) f.cloud_count = src->frame(gs.clouds_user, &v, &f.clouds);
        if ((st = cu_renderer_draw(target, fw, fh, &f, &err))) {
            cu_cli_error("view", "%s", err.msg);
            rc = st;
            break;
        }
        bool last = frames && frame == frames - 1;
        if (last && shot) {
            if ((st = cu_gfx_screenshot_png(target, fw, fh, shot, &err))) {
                cu_cli_error("view", "--screenshot: %s", err.msg);
                rc = st;
                break;
            }
        }
        if (!headless) cu_window_swap(sess.win);
        acc += cu_wall_seconds() - now;
        acc_n++;
        if (!headless && cu_wall_seconds() - t_title > 0.5) {
            char title[200];
            int tm = (int)lround(tod.hours * 60.0) % (24 * 60);
            snprintf(title, sizeof title, "cumulus view — %.2f ms/frame (%.0f fps) — eye %.0f, %.0f, %.0f — time %02d:%02d (%.0f%c, day %d)",
                     1000.0 * acc / acc_n, acc_n / acc, cam.eye.x, cam.eye.y, cam.eye.z, tm / 60, tm % 60,
                     fabs(tod.latitude), tod.latitude < 0 ? 'S' : 'N', tod.day);
            cu_window_set_title(sess.win, title);
            t_title = cu_wall_seconds();
            acc = 0;
            acc_n = 0;
        }
    }
    cu_gfx_target_destroy(target);
    cu_gfx_scene_destroy(&gs);
    cu_gfx_session_end(&sess);
    cu_scene_free(&scene);
    return rc;
}
