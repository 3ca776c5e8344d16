/* bench_reload.c — `cumulus bench reload`: the background bakes (docs/runtime_systems.md) seen from the frame.
 *
 * 1. Frame time while N clouds (default 50) bake in the background versus the idle frame time of
 *    the same sky once everything is baked (target: ≤ 2×). With GL (headless EGL here): the real
 *    path — the registered cloud source in its background mode, cu_gfx_scene_frame + the cloud
 *    source's frame (watchers, systems, deliveries within 2 ms, uploads) + cu_renderer_draw +
 *    finish, wall time, default WxH 640x360. Without GL: the main thread's CPU side only (update,
 *    systems, deliveries, quads).
 * 2. Edit → screen for a paper-sized cloud (default 100³ voxels, 256², 32 views, orders 3): the
 *    cloud is baked, then edited (cu_clouds_edit: its radii grow by 10 %); frames run at 60 Hz and
 *    we record the end of the frame at which the edit's preview (64², front views) is swapped in
 *    (target ≤ 100 ms), the frame whose quads draw only full-resolution layers (every view the
 *    current blend draws, and the cloud's ground shadow map when one is drawn:
 *    cu_clouds_set_info.t_onscreen_full) and the one at which the whole set — every ring view, the
 *    under view, the transmittance map — is at full resolution; the 1 s target is checked against
 *    both and each is reported as met or missed. Median over --edits edits (default 3).
 * Times are wall clock on a machine that may be shared: the figures say which machine
 * (cu_bench_print_machine) and how many bake workers ran.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "app/bench.h"
#include "app/cli.h"
#include "billboard/cloud_runtime.h"
#include "core/util.h"
#include "jobs/jobs.h"
#ifdef CUMULUS_HAVE_GL
#include "app/clouds.h"
#endif

/* A scene of n clouds on a grid in front of the camera, bake settings as given. */
static char *many_clouds_scene(int n, int views, int res, int voxels, int orders) {
    size_t cap = 4096 + (size_t)n * 400;
    char *t = malloc(cap);
    if (!t) return NULL;
    int len = snprintf(t, cap,
                       "{\"version\": 1, \"sun\": {\"direction\": [-0.89, 0.42, -0.16]},"
                       " \"terrain\": {\"seed\": 7, \"size\": 16000, \"resolution\": 129, \"height\": 300},"
                       " \"shadows\": \"physical\","
                       " \"bake\": {\"views\": %d, \"resolution\": %d, \"voxels\": %d, \"orders\": %d, \"pattern_radius\": 3},"
                       " \"camera\": {\"eye\": [0, 200, 6000], \"look\": [0, 1500, 0], \"fov\": 60},"
                       " \"clouds\": [",
                       views, res, voxels, orders);
    for (int i = 0; i < n; i++) {
        double x = -4000 + 8000.0 * (i % 10) / 9, z = -3000 + 6000.0 * (i / 10) / 4;
        len += snprintf(t + len, cap - (size_t)len,
                        "%s{\"name\": \"c%d\", \"position\": [%.0f, %d, %.0f], \"extinction\": 0.02, \"yaw\": %d,"
                        " \"ellipsoids\": [{\"center\": [0, 0, 0], \"radii\": [%d, 200, 300], \"density_center\": 1,"
                        " \"density_surface\": 0.2}, {\"center\": [120, 100, 0], \"radii\": [200, 180, 200],"
                        " \"density_center\": 0.9, \"density_surface\": 0.2}]}",
                        i ? ", " : "", i, x, 1400 + 37 * (i % 7), z, 13 * i % 360, 350 + 11 * (i % 9));
    }
    snprintf(t + len, cap - (size_t)len, "]}");
    return t;
}

/* ---- 1. frame time while clouds bake ---------------------------------------------------------- */

#ifdef CUMULUS_HAVE_GL
static int frames_gl(const cu_scene *sc, int W, int H, int idle_frames, double *busy_ms, double *idle_ms, int *busy_n,
                     double *bake_s, double *busy_same_ms, int *busy_same_n) {
    cu_error err = {0};
    cu_gfx_session s;
    if (cu_gfx_session_begin_headless(&s, cu_app_gfx_desc(), &err)) {
        printf("reload bench: no GL (%s): CPU frames only\n", err.msg);
        return 1;
    }
    cu_app_clouds_set_async(true);
    cu_gfx_scene gs;
    double t0 = cu_wall_seconds();
    if (cu_gfx_scene_make(&gs, sc, cu_app_clouds(), &err)) {
        printf("reload bench: %s\n", err.msg);
        cu_gfx_session_end(&s);
        return -1;
    }
    for (int i = 0; i < 1000; i++) {
        cu_gfx_frame_begin();
        if (cu_gfx_query_stats().pending_uploads == 0) break;
    }
    cu_target t = cu_gfx_target_make(W, H);
    const cu_cloud_source *src = cu_app_clouds();
    int cap = 1 << 16, nb = 0, ni = 0;
    double *busy = malloc(sizeof(double) * (size_t)cap), *idle = malloc(sizeof(double) * (size_t)idle_frames);
    cu_view_desc v = {.fov = sc->camera.fov, .near_plane = sc->camera.near_plane, .far_plane = sc->camera.far_plane};
    for (int c = 0; c < 3; c++) {
        v.eye[c] = sc->camera.eye[c];
        v.look[c] = sc->camera.look[c];
    }
    double t_baked = 0;
    int *busy_clouds = malloc(sizeof(int) * (size_t)cap), idle_clouds = 0;
    for (int k = 0; busy && idle && busy_clouds && ni < idle_frames; k++) {
        int pending = src && src->pending ? src->pending(gs.clouds_user) : 0;
        cu_gfx_frame_begin();
        double f0 = cu_wall_seconds();
        cu_frame_desc f = cu_gfx_scene_frame(&gs, &v);
        if (src && src->frame) f.cloud_count = src->frame(gs.clouds_user, &v, &f.clouds);
        cu_renderer_draw(t, 0, 0, &f, &err);
        cu_gfx_finish();
        double dt = cu_wall_seconds() - f0;
        if (pending > 0 && nb < cap) {
            busy_clouds[nb] = f.cloud_count;
            busy[nb++] = dt;
        } else if (pending == 0) {
            if (t_baked == 0) t_baked = cu_wall_seconds() - t0;
            idle_clouds = f.cloud_count;
            idle[ni++] = dt;
        }
        if (cu_wall_seconds() - t0 > 600) break;
    }
    /* the busy frames that drew the same sky as the idle ones (every cloud, some at preview):
     * llvmpipe's fill cost grows with the clouds drawn, so this is the fair comparison */
    double *same = malloc(sizeof(double) * (size_t)(nb > 0 ? nb : 1));
    int ns = 0;
    for (int k = 0; same && k < nb; k++)
        if (busy_clouds[k] >= idle_clouds) same[ns++] = busy[k];
    *busy_same_ms = ns ? 1e3 * cu_bench_median(same, ns) : NAN;
    *busy_same_n = ns;
    free(same);
    free(busy_clouds);
    *busy_ms = 1e3 * cu_bench_median(busy, nb);
    *idle_ms = 1e3 * cu_bench_median(idle, ni);
    *busy_n = nb;
    *bake_s = t_baked;
    printf("frames on %s\n", cu_gfx_query_renderer());
    free(busy);
    free(idle);
    cu_gfx_target_destroy(t);
    cu_gfx_scene_destroy(&gs);
    cu_gfx_session_end(&s);
    cu_app_clouds_set_async(false);
    return 0;
}
#endif

/* Without GL: the main thread's side of a frame (the CPU a renderer would add is not here). */
static int frames_cpu(const cu_scene *sc, int idle_frames, double *busy_ms, double *idle_ms, int *busy_n, double *bake_s) {
    cu_world *w = cu_world_make(NULL);
    cu_clouds *m = cu_clouds_import(w, &(cu_clouds_desc){.scene = sc, .progressive = true,
                                                          .generic_loop = cu_app.generic_loop});
    if (!m) return -1;
    cu_clouds_spawn(m);
    int cap = 1 << 16, nb = 0, ni = 0;
    double *busy = malloc(sizeof(double) * (size_t)cap), *idle = malloc(sizeof(double) * (size_t)idle_frames);
    double t0 = cu_wall_seconds(), t_baked = 0;
    while (busy && idle && ni < idle_frames && cu_wall_seconds() - t0 < 600) {
        int pending = cu_clouds_incomplete(m);
        double f0 = cu_wall_seconds();
        cu_clouds_set_view(m, cu_v3_from(sc->camera.eye), cu_v3_from(sc->camera.look), 60, 16.0 / 9);
        cu_clouds_update(m);
        cu_world_progress(w, 1.0 / 60);
        cu_jobs_dowork(0, 0.002);
        const cu_cloud_quad *q;
        cu_clouds_quads(m, &q);
        double dt = cu_wall_seconds() - f0;
        if (pending > 0 && nb < cap) busy[nb++] = dt;
        else if (pending == 0) {
            if (t_baked == 0) t_baked = cu_wall_seconds() - t0;
            idle[ni++] = dt;
        }
        cu_bench_sleep(1.0 / 60 - dt);
    }
    *busy_ms = 1e3 * cu_bench_median(busy, nb);
    *idle_ms = 1e3 * cu_bench_median(idle, ni);
    *busy_n = nb;
    *bake_s = t_baked;
    free(busy);
    free(idle);
    cu_clouds_destroy(m);
    cu_world_destroy(w);
    return 0;
}

/* ---- 2. edit → preview / full ------------------------------------------------------------------ */

/* --default-light: the embedded default scene's light model (docs/light.md §9) instead of the
 * paper's: its multiple-scattering settings, orders and ambient light, read from the scene itself. */
static int take_default_light(cu_scene *sc) {
    const char *text = cu_scene_default_text();
    cu_scene d;
    cu_error err = {0};
    if (cu_scene_load_memory(&d, text, strlen(text), "default", &err)) {
        printf("reload bench: %s\n", err.msg);
        return -1;
    }
    sc->bake.orders = d.bake.orders;
    sc->bake.pattern_radius = d.bake.pattern_radius;
    sc->bake.pattern_far_radius = d.bake.pattern_far_radius;
    sc->bake.ms_phase = d.bake.ms_phase;
    sc->bake.ms_voxels = d.bake.ms_voxels;
    sc->bake.ms_photons = d.bake.ms_photons;
    sc->bake.ms_peak = d.bake.ms_peak;
    sc->bake.ms_peak_angle = d.bake.ms_peak_angle;
    sc->bake.ms_cell = d.bake.ms_cell;
    sc->sun.ambient[0] = d.sun.ambient[0];
    sc->sun.ambient[1] = d.sun.ambient[1];
    cu_scene_free(&d);
    return 0;
}

static int edit_latency(int voxels, int res, int views, int orders, bool default_light, int edits, int job_threads,
                        double *prev_ms, double *screen_ms, double *full_ms) {
    char text[2048];
    snprintf(text, sizeof text,
             "{\"version\": 1, \"sun\": {\"direction\": [-0.89, 0.42, -0.16]}, \"shadows\": \"physical\","
             " \"bake\": {\"views\": %d, \"resolution\": %d, \"voxels\": %d, \"orders\": %d},"
             " \"camera\": {\"eye\": [0, 200, 4000], \"look\": [0, 1500, 0]},"
             " \"clouds\": [{\"name\": \"paper\", \"position\": [0, 1500, 0], \"extinction\": 0.02,"
             "  \"ellipsoids\": [{\"center\": [0, 0, 0], \"radii\": [500, 250, 400], \"density_center\": 1, \"density_surface\": 0.2},"
             "   {\"center\": [150, 180, 60], \"radii\": [300, 220, 280], \"density_center\": 0.95, \"density_surface\": 0.2},"
             "   {\"center\": [-200, 120, -80], \"radii\": [280, 200, 260], \"density_center\": 0.9, \"density_surface\": 0.2}]}]}",
             views, res, voxels, orders);
    cu_scene sc;
    cu_error err = {0};
    if (cu_scene_load_memory(&sc, text, strlen(text), "bench", &err)) {
        printf("reload bench: %s\n", err.msg);
        return -1;
    }
    if (default_light && take_default_light(&sc)) {
        cu_scene_free(&sc);
        return -1;
    }
    cu_world *w = cu_world_make(NULL);
    cu_clouds *m = cu_clouds_import(w, &(cu_clouds_desc){.scene = &sc, .progressive = true, .bake_threads = job_threads,
                                                          .generic_loop = cu_app.generic_loop});
    if (!m) return -1;
    cu_clouds_spawn(m);
    cu_clouds_set_view(m, cu_v3_from(sc.camera.eye), cu_v3_from(sc.camera.look), 60, 16.0 / 9);
    double t0 = cu_wall_seconds();
    cu_clouds_bake_all(m, w, 600);
    printf("paper-sized cloud (%d^3 voxels, %d^2, %d views, orders %d", voxels, res, views, sc.bake.orders);
    if (default_light)
        printf(", the default scene's light: ms_photons %d, ms_voxels %d, ms_phase %s, ambient %g/%g", sc.bake.ms_photons,
               sc.bake.ms_voxels, sc.bake.ms_phase == CU_MS_VIEWS ? "views" : sc.bake.ms_phase == CU_MS_FLUX ? "flux" : sc.bake.ms_phase == CU_MS_LOBES ? "lobes" : "isotropic",
               sc.sun.ambient[0], sc.sun.ambient[1]);
    printf("): first bake %.2f s\n", cu_wall_seconds() - t0);
    double *tp = calloc((size_t)edits, sizeof *tp), *tf = calloc((size_t)edits, sizeof *tf);
    double *ts = calloc((size_t)edits, sizeof *ts);
    cu_cloud_desc d;
    for (int e = 0; e < edits && tp && tf && ts; e++) {
        if (!cu_reflect_copy(&cu_type_cloud, &d, &sc.clouds[0])) break;
        for (int k = 0; k < d.ellipsoid_count; k++)
            for (int c = 0; c < 3; c++) d.ellipsoids[k].radii[c] *= 1.0 + 0.1 * (e + 1);
        double te = cu_wall_seconds();
        cu_clouds_edit(m, 0, &d);
        cu_reflect_free(&cu_type_cloud, &d);
        double seen_preview = 0, seen_full = 0, seen_screen = 0;
        while (cu_wall_seconds() - te < 120) {
            double f0 = cu_wall_seconds();
            cu_clouds_update(m);
            cu_world_progress(w, 1.0 / 60);
            cu_jobs_dowork(0, 0.002);
            const cu_cloud_quad *q;
            int nq = cu_clouds_quads(m, &q);
            cu_clouds_set_info si = cu_clouds_query_set(m, 0);
            double now = cu_wall_seconds();
            if (!seen_preview && nq > 0 && si.state >= CU_VIEWS_PREVIEW) seen_preview = now - te;
            if (!seen_screen && nq > 0 && si.t_onscreen_full > 0) seen_screen = now - te;
            if (si.state == CU_VIEWS_FULL) {
                seen_full = now - te;
                break;
            }
            cu_bench_sleep(1.0 / 60 - (cu_wall_seconds() - f0));
        }
        tp[e] = 1e3 * seen_preview;
        ts[e] = 1e3 * seen_screen;
        tf[e] = 1e3 * seen_full;
        printf("  edit %d: preview on screen after %.1f ms, on-screen views at full resolution after %.1f ms, "
               "whole set at full resolution after %.1f ms\n", e + 1, tp[e], ts[e], tf[e]);
    }
    *prev_ms = cu_bench_median(tp, edits);
    *screen_ms = cu_bench_median(ts, edits);
    *full_ms = cu_bench_median(tf, edits);
    free(tp);
    free(ts);
    free(tf);
    cu_clouds_destroy(m);
    cu_world_destroy(w);
    cu_scene_free(&sc);
    return 0;
}

CU_BENCH(bench_reload, "reload",
         "frame time while 50 clouds bake vs idle (target <= 2x); edit -> preview (<= 100 ms) / full (<= 1 s)") {
    int W = 640, H = 360, clouds = 50, idle_frames = 60, edits = 3, threads = 0, job_threads = 0;
    int voxels = 100, res = 256, views = 32, orders = 3;
    int sky_views = 16, sky_res = 64, sky_voxels = 24;
    bool cpu_only = false, skip_frames = false, skip_edit = false, default_light = false;
    for (int i = 1; i < argc; i++) {
        int r;
        if ((r = cu_flag_size(argc, argv, &i, "--size", &W, &H))) { if (r < 0) return CU_EXIT_INPUT; continue; }
        if ((r = cu_flag_int(argc, argv, &i, "--clouds", 1, 10000, &clouds))) { if (r < 0) return CU_EXIT_INPUT; continue; }
        if ((r = cu_flag_int(argc, argv, &i, "--idle-frames", 1, 100000, &idle_frames))) { if (r < 0) return CU_EXIT_INPUT; continue; }
        if ((r = cu_flag_int(argc, argv, &i, "--edits", 1, 100, &edits))) { if (r < 0) return CU_EXIT_INPUT; continue; }
        if ((r = cu_flag_int(argc, argv, &i, "--threads", 0, 64, &threads))) { if (r < 0) return CU_EXIT_INPUT; continue; }
        if ((r = cu_flag_int(argc, argv, &i, "--job-threads", 0, 64, &job_threads))) { if (r < 0) return CU_EXIT_INPUT; continue; }
        if ((r = cu_flag_int(argc, argv, &i, "--voxels", 8, 400, &voxels))) { if (r < 0) return CU_EXIT_INPUT; continue; }
        if ((r = cu_flag_int(argc, argv, &i, "--resolution", 16, 2048, &res))) { if (r < 0) return CU_EXIT_INPUT; continue; }
        if ((r = cu_flag_int(argc, argv, &i, "--views", 1, 256, &views))) { if (r < 0) return CU_EXIT_INPUT; continue; }
        if ((r = cu_flag_int(argc, argv, &i, "--orders", 1, 8, &orders))) { if (r < 0) return CU_EXIT_INPUT; continue; }
        if ((r = cu_flag_int(argc, argv, &i, "--sky-views", 1, 256, &sky_views))) { if (r < 0) return CU_EXIT_INPUT; continue; }
        if ((r = cu_flag_int(argc, argv, &i, "--sky-resolution", 16, 1024, &sky_res))) { if (r < 0) return CU_EXIT_INPUT; continue; }
        if ((r = cu_flag_int(argc, argv, &i, "--sky-voxels", 8, 200, &sky_voxels))) { if (r < 0) return CU_EXIT_INPUT; continue; }
        if (!strcmp(argv[i], "--cpu")) { cpu_only = true; continue; }
        if (!strcmp(argv[i], "--default-light")) { default_light = true; continue; }
        if (!strcmp(argv[i], "--no-frames")) { skip_frames = true; continue; }
        if (!strcmp(argv[i], "--no-edit")) { skip_edit = true; continue; }
        if (!strcmp(argv[i], "--strict")) continue;
        cu_cli_error("bench reload", "%s: unknown flag (--size WxH, --clouds N, --idle-frames N, --edits N, --threads T, "
                                     "--job-threads T, --voxels N, --resolution PX, --views N, --orders M, --sky-views N, "
                                     "--sky-resolution PX, --sky-voxels N, --cpu, --no-frames, --no-edit, --default-light, "
                                     "--strict)",
                     argv[i]);
        return CU_EXIT_INPUT;
    }
    cu_bench_print_machine();
    bool own = !cu_jobs_valid();
    if (own && cu_jobs_setup(&(cu_jobs_desc){.threads = threads})) return CU_EXIT_IO;
    printf("bake workers: %d\n", cu_jobs_threads());
    bool ok = true;
    if (!skip_frames) {
        char *text = many_clouds_scene(clouds, sky_views, sky_res, sky_voxels, 2);
        cu_scene sc;
        cu_error err = {0};
        if (!text || cu_scene_load_memory(&sc, text, strlen(text), "bench", &err)) {
            printf("reload bench: %s\n", err.msg);
            free(text);
            return CU_EXIT_IO;
        }
        free(text);
        double busy = NAN, idle = NAN, bake_s = 0, same = NAN;
        int nb = 0, r = 1, ns = 0;
#ifdef CUMULUS_HAVE_GL
        if (!cpu_only) r = frames_gl(&sc, W, H, idle_frames, &busy, &idle, &nb, &bake_s, &same, &ns);
#endif
        (void)cpu_only; /* without GL every run is CPU-only */
        const char *kind = "GL frame (scene + clouds + draw + finish), wall";
        if (r > 0) {
            kind = "main-thread frame (update + systems + deliveries + quads), wall, 60 Hz pacing";
            r = frames_cpu(&sc, idle_frames, &busy, &idle, &nb, &bake_s);
        }
        cu_scene_free(&sc);
        if (r < 0) return CU_EXIT_IO;
        double ratio = busy / idle;
        bool met = ratio <= 2.0;
        ok &= met;
        printf("%d clouds (%d views, %d^2, %d voxels) baking, %s at %dx%d: median %.3f ms over %d frames while "
               "baking, %.3f ms idle (%d frames): %.2fx (target <= 2x: %s); everything baked after %.2f s\n",
               clouds, sky_views, sky_res, sky_voxels, kind, W, H, busy, nb, idle, idle_frames, ratio,
               met ? "met" : "MISSED", bake_s);
        if (ns > 0)
            printf("  of those, the %d frames that drew every cloud (as idle): median %.3f ms = %.2fx idle\n", ns, same,
                   same / idle);
    }
    if (!skip_edit) {
        double p = NAN, sc = NAN, f = NAN;
        if (edit_latency(voxels, res, views, orders, default_light, edits, job_threads, &p, &sc, &f)) return CU_EXIT_IO;
        bool pm = p <= 100, sm = sc > 0 && sc <= 1000, fm = f > 0 && f <= 1000;
        ok &= pm && sm && fm;
        printf("edit -> preview on screen: median %.1f ms (target <= 100 ms: %s)\n", p, pm ? "met" : "MISSED");
        printf("edit -> on-screen views at full resolution: median %.1f ms (target <= 1 s: %s)\n", sc,
               sm ? "met" : "MISSED");
        printf("edit -> whole set at full resolution: median %.1f ms (target <= 1 s: %s); %d edits, %d bake worker(s)\n",
               f, fm ? "met" : "MISSED", edits, cu_jobs_threads());
    }
    if (own) cu_jobs_shutdown();
    return (strict && !ok) ? CU_EXIT_CHECK : 0;
}
