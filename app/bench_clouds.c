/* bench_clouds.c — `cumulus bench clouds`: CPU time per frame of the cloud systems
 * (cu_clouds_import: bake dispatch, blend weights + billboard, shadow check) plus the renderer's
 * quad array (cu_clouds_quads: layers, weights, back-to-front sort) for 10, 1 000, 10 000 and
 * 100 000 cloud entities on one core (target ≤ 1 ms at 10 000), and the frame time of the default
 * scene on this machine's GL (llvmpipe here) with its real baked clouds.
 *
 * Entities show the default scene's seven clouds (many instances each) at random places over
 * ±20 km; their view sets are baked once, tiny (32 views of 8 px, 16 voxels), so every entity is
 * "full" and the quad path does its whole work — the per-frame CPU cost does not depend on the
 * image size. The camera moves between frames. Times are this thread's CPU time (what the frame
 * costs on its core; a shared machine's preemption does not inflate it), median over samples;
 * wall time beside it. The one-off ground shadow-map rebuild (only when a caster's map arrives or
 * it moves) is reported separately.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "app/bench.h"
#include "app/cli.h"
#include "billboard/cloud_runtime.h"
#include "core/rng.h"
#include "core/util.h"
#include "jobs/jobs.h"
#ifdef CUMULUS_HAVE_GL
#include "app/clouds.h"
#endif

static double median(double *v, int n) {
    qsort(v, (size_t)n, sizeof *v, cu_bench_cmp_double);
    return n ? v[n / 2] : 0;
}

#ifdef CUMULUS_HAVE_GL
/* Frame time of the default scene with its clouds (full default bake) on this GL. */
static int frame_time(const cu_scene *sc, int w, int h, int frames) {
    cu_error err = {0};
    cu_gfx_session s;
    if (cu_gfx_session_begin_headless(&s, cu_app_gfx_desc(), &err)) {
        printf("frame: no GL (%s)\n", err.msg);
        return 0;
    }
    double t0 = cu_wall_seconds();
    cu_gfx_scene gs;
    if (cu_gfx_scene_make(&gs, sc, cu_app_clouds(), &err)) {
        printf("frame: %s\n", err.msg);
        cu_gfx_session_end(&s);
        return CU_EXIT_IO;
    }
    double t_make = cu_wall_seconds() - t0;
    for (int i = 0; i < 1000; i++) {
        cu_gfx_frame_begin();
        if (cu_gfx_query_stats().pending_uploads == 0) break;
    }
    cu_target t = cu_gfx_target_make(w, h);
    const cu_cloud_source *src = cu_app_clouds();
    double *with = malloc(sizeof(double) * (size_t)frames), *without = malloc(sizeof(double) * (size_t)frames);
    int clouds = 0;
    for (int k = 0; k < frames && with && without; k++) {
        double a = 0.01 * k;
        cu_view_desc v = {.fov = sc->camera.fov, .near_plane = sc->camera.near_plane, .far_plane = sc->camera.far_plane};
        for (int c = 0; c < 3; c++) {
            v.eye[c] = sc->camera.eye[c];
            v.look[c] = sc->camera.look[c];
        }
        v.eye[0] += 200 * sin(a);
        v.eye[2] += 200 * cos(a);
        for (int pass = 0; pass < 2; pass++) {
            cu_gfx_frame_begin();
            double f0 = cu_wall_seconds();
            cu_frame_desc f = cu_gfx_scene_frame(&gs, &v);
            if (pass == 0 && src && src->frame) clouds = f.cloud_count = src->frame(gs.clouds_user, &v, &f.clouds);
            if (pass == 1) f.shadow.id = 0;
            cu_renderer_draw(t, 0, 0, &f, &err);
            cu_gfx_finish();
            (pass == 0 ? with : without)[k] = cu_wall_seconds() - f0;
        }
    }
    if (with && without)
        printf("default scene %dx%d on %s: %d clouds, frame median %.2f ms (no clouds, no shadows: %.2f ms) over %d "
               "frames; scene make (terrain + bake of every view) %.2f s\n",
               w, h, cu_gfx_query_renderer(), clouds, 1e3 * median(with, frames), 1e3 * median(without, frames), frames,
               t_make);
    free(with);
    free(without);
    cu_gfx_target_destroy(t);
    cu_gfx_scene_destroy(&gs);
    cu_gfx_session_end(&s);
    return 0;
}
#endif

/* Median per-frame thread CPU time of cu_world_progress (systems) and cu_clouds_quads. */
static void measure(cu_clouds *m, cu_world *w, int n, double min_time, bool cull, double *ms, double *mq, double *mw,
                    int *frames_out, int *visible) {
    double *ts = NULL, *tq = NULL, *tw = NULL;
    int cap = 0, samples = 0, per = n >= 10000 ? 1 : 10000 / n, frame = 0, nq = 0;
    double t_start = cu_wall_seconds();
    while (cu_wall_seconds() - t_start < min_time || samples < 5) {
        if (samples == cap) {
            cap = cap ? 2 * cap : 64;
            double *a1 = realloc(ts, sizeof *ts * (size_t)cap), *a2 = realloc(tq, sizeof *tq * (size_t)cap),
                   *a3 = realloc(tw, sizeof *tw * (size_t)cap);
            if (a1) ts = a1;
            if (a2) tq = a2;
            if (a3) tw = a3;
            if (!a1 || !a2 || !a3) break;
        }
        double a = 0, b = 0, w0 = cu_wall_seconds();
        for (int f = 0; f < per; f++, frame++) {
            double ang = 0.001 * frame;
            cu_v3 eye = cu_v3_make(3000 * cos(ang), 300 + 50 * sin(ang), 3000 * sin(ang)), look = cu_v3_make(0, 1500, 0);
            if (cull) cu_clouds_set_view(m, eye, look, 60, 16.0 / 9.0);
            else cu_clouds_set_observer(m, eye, look);
            double c0 = cu_thread_cpu_seconds();
            cu_world_progress(w, 1.0 / 60);
            double c1 = cu_thread_cpu_seconds();
            const cu_cloud_quad *q;
            nq = cu_clouds_quads(m, &q);
            double c2 = cu_thread_cpu_seconds();
            a += c1 - c0;
            b += c2 - c1;
        }
        ts[samples] = a / per;
        tq[samples] = b / per;
        tw[samples] = (cu_wall_seconds() - w0) / per;
        samples++;
    }
    *ms = 1e3 * median(ts, samples);
    *mq = 1e3 * median(tq, samples);
    *mw = 1e3 * median(tw, samples);
    *frames_out = samples * per;
    if (visible) *visible = nq;
    free(ts);
    free(tq);
    free(tw);
}

CU_BENCH(bench_clouds, "clouds", "cloud systems per frame for 10 .. 100000 clouds (target <= 1 ms at 10000) + default-scene frame") {
    double min_time = 0.3;
    int fw = 1280, fh = 720, frames = 20;
    bool no_frame = false;
    for (int i = 1; i < argc; i++) {
        int r;
        if ((r = cu_flag_double(argc, argv, &i, "--seconds", 0.001, 60, &min_time))) { if (r < 0) return CU_EXIT_INPUT; continue; }
        if ((r = cu_flag_size(argc, argv, &i, "--size", &fw, &fh))) { if (r < 0) return CU_EXIT_INPUT; continue; }
        if ((r = cu_flag_int(argc, argv, &i, "--frames", 1, 100000, &frames))) { if (r < 0) return CU_EXIT_INPUT; continue; }
        if (!strcmp(argv[i], "--no-frame")) { no_frame = true; continue; }
        if (!strcmp(argv[i], "--strict")) continue;
        cu_cli_error("bench clouds", "%s: unknown flag (--seconds S, --size WxH, --frames N, --no-frame, --strict)", argv[i]);
        return CU_EXIT_INPUT;
    }
    cu_scene sc;
    cu_error err = {0};
    if (cu_scene_load_default(&sc, &err)) {
        fprintf(stderr, "%s\n", err.msg);
        return CU_EXIT_IO;
    }
    cu_bench_print_machine();
    bool own_jobs = !cu_jobs_valid();
    if (own_jobs && cu_jobs_setup(NULL)) {
        cu_scene_free(&sc);
        return CU_EXIT_IO;
    }
    printf("clouds: one thread (CPU time of the main thread), default scene's clouds as instances, shadows %s\n",
           sc.shadows == CU_SHADOWS_OFF ? "off" : sc.shadows == CU_SHADOWS_PAPER ? "paper" : "physical");
    printf("view: 60° x 16:9 camera circling at 3 km; culled = clouds outside its cone skipped (what the renderer runs);\n"
           "all = every cloud blended and turned into a quad\n");
    printf("%8s %8s %11s %10s %10s %10s %12s %10s %14s\n", "clouds", "in_view", "systems_ms", "quads_ms", "total_ms",
           "wall_ms", "all_sys_ms", "all_quads", "shadow_map_ms");
    static const int sizes[] = {10, 1000, 10000, 100000};
    bool ok = true;
    int rc = 0;
    for (int k = 0; k < 4; k++) {
        int n = sizes[k];
        cu_world *w = cu_world_make(&(cu_world_desc){.entity_capacity = n + 16});
        cu_clouds *m = w ? cu_clouds_import(w, &(cu_clouds_desc){.scene = &sc, .views = 32, .resolution = 8, .voxels = 16,
                                                                  .orders = 2, .generic_loop = cu_app.generic_loop})
                         : NULL;
        if (!m) {
            rc = CU_EXIT_IO;
            cu_world_destroy(w);
            break;
        }
        cu_rng r = cu_rng_seed(7, (uint64_t)n);
        /* bake with one entity per scene cloud, then add the instances (the shadow map is then
         * rebuilt once, in the first timed frame, not once per arriving map) */
        cu_clouds_set_observer(m, cu_v3_make(0, 300, 0), cu_v3_make(1000, 900, 0));
        for (int i = 0; i < sc.cloud_count && i < n; i++) cu_clouds_spawn_one(m, i, NULL);
        if (!cu_clouds_bake_all(m, w, 300)) printf("(%d clouds: bake incomplete)\n", n);
        for (int i = sc.cloud_count; i < n; i++) {
            double c[3] = {40000 * cu_rng_f64(&r) - 20000, 900 + 1800 * cu_rng_f64(&r), 40000 * cu_rng_f64(&r) - 20000};
            cu_clouds_spawn_one(m, i % sc.cloud_count, c);
        }
        cu_world_progress(w, 1.0 / 60); /* first frame: the shadow map over every caster */
        double ms = 0, mq = 0, mw = 0, ms_all = 0, mq_all = 0, mw_all = 0;
        int frames_done = 0, visible = 0;
        measure(m, w, n, min_time, true, &ms, &mq, &mw, &frames_done, &visible);
        measure(m, w, n, min_time, false, &ms_all, &mq_all, &mw_all, &frames_done, NULL);
        /* the one-off shadow-map rebuild: move one caster */
        double rebuild = 0;
        cu_clouds_components cc = cu_clouds_query_components(m);
        if (cc.shadow.id) {
            cu_iter it = cu_query_iter(w, &(cu_query_desc){.with = {cc.cloud}});
            if (cu_iter_next(&it)) {
                cu_cloud_c *c = cu_get(w, it.entities[0], cc.cloud);
                if (c) c->center[0] += 10;
            }
            double r0 = cu_thread_cpu_seconds();
            cu_world_progress(w, 1.0 / 60);
            cu_clouds_shadow_finish(m); /* the whole map: a progress builds only a slice of it */
            rebuild = cu_thread_cpu_seconds() - r0 - ms / 1e3;
        }
        printf("%8d %8d %11.4f %10.4f %10.4f %10.4f %12.4f %10.4f %14.2f\n", n, visible, ms, mq, ms + mq, mw,
               ms_all, mq_all, 1e3 * rebuild);
        if (n == 10000 && ms + mq > 1.0) ok = false;
        (void)frames_done;
        cu_clouds_destroy(m);
        cu_world_destroy(w);
    }
    printf("target (<= 1 ms per frame at 10000 clouds, systems + quads, CPU, culled as rendered): %s\n", ok ? "met" : "MISSED");
    if (own_jobs) cu_jobs_shutdown();
#ifdef CUMULUS_HAVE_GL
    if (!rc && !no_frame) rc = frame_time(&sc, fw, fh, frames);
#else
    (void)fw; (void)fh; (void)frames; (void)no_frame;
    printf("frame: built without GL\n");
#endif
    cu_scene_free(&sc);
    if (rc) return rc;
    return (strict && !ok) ? CU_EXIT_CHECK : 0;
}
