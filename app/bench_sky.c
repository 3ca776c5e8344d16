/* bench_sky.c — `cumulus bench sky [--clouds N] [--json] [--frames F] [--size WxH] [--seed S]
 * [--small-bake] [--no-templates] [--encode-on-main] [--texture-format F] [--cache-slices N] [--cache DIR [--load-async]] [--no-layer-pools] [--near-div N] [--strict]`: a sky at game scale (docs/sky_scale.md).
 *
 * The default scene's clouds become the templates of one cloud field (docs/scene.md "Cloud
 * fields") of N clouds over the terrain (centres over 90 % of the terrain square, one shared
 * height: the middle of the default clouds' heights), drawn headless (EGL) at 1280×720 from the
 * scene's camera. Printed: the median frame with the clouds and without them (the same scene with
 * no clouds, same run), fps, the GPU bytes of the cloud textures (the billboard module's GPU
 * stats, the most resident after any frame), the bake time of the field (the cloud source's make:
 * plan + bake + upload, less the make of the cloudless scene), the shares (sets baked, clouds
 * drawing another's set), and the bake of the templates alone at the same height in the same run
 * (--no-templates skips it). A frame is what a game pays per frame: the source's frame call
 * (cull, blend weights, quads sorted back to front; "cpu") and the draw (glFinish'ed).
 * --small-bake bakes with small settings (8 views, 64 px, 32 voxels, single scattering) for smoke
 * tests: its frames are not the default scene's. Targets (docs/sky_scale.md): 200 clouds >= 60
 * fps, <= 1.6x the cloudless frame, <= 512 MiB of cloud textures, and the field's bake <= 2x its
 * templates'; reported (targets_met), and with --strict a miss exits 1. --json prints one object
 * (keys: clouds, templates, sets, shared, empty_ms, sky_ms, fps, ratio, cpu_ms, draw_ms,
 * shadows_ms (the field's frame with its shadows on the terrain but no quad drawn), quads,
 * gpu_bytes, bake_s, templates_bake_s, small_bake, width, height, frames, targets_met, renderer,
 * gpu_bytes_resident and gpu_bytes_full (the layers after the timed frames, mip-trimmed, and with
 * every level), layers_made and main_layer_ms (main-thread time making layers, the field's bake),
 * and the far-cloud cache's (docs/sky_scale.md §5): direct_ms (every quad drawn directly, static),
 * cached (quads from the cache in the static frame), fly_ms / fly_builds (the eye moving 20 m/s
 * along the view, 60 frames per second of game time, and the frames that drew the cache anew),
 * fly_turn_ms (moving and turning 30°/s), fly_turn_direct_ms (the same directly), fly_turn_empty_ms
 * (the same without clouds), cache_mean / cache_p99 / cache_max (the static cached frame against
 * the direct one, /255 over all RGB values), turn_ms / turn_builds (turning 30°/s in place) and
 * turn_mean / turn_p99 / turn_max (its 12th frame against the direct one), empty_proc_ms /
 * shadows_proc_ms / sky_proc_ms / direct_proc_ms (the median CPU time of all the process's threads
 * per frame), and for the moving cameras (docs/sky_scale.md §5 "A moving camera"): fly_ratio /
 * fly_turn_ratio (against the static and the moving cloudless frame), fly_build_frames /
 * fly_turn_build_frames (frames that drew any slice anew; *_builds count the slices), fly_slices /
 * fly_turn_slices (the most depth slices composited in a frame), fly_cached / fly_turn_cached (quads
 * from the cache per frame), fly_mean / fly_p99 / fly_max and fly_turn_* (frames 4-27 against the
 * direct ones, the worst frame each), fly_proc_ms / fly_turn_proc_ms / fly_turn_empty_proc_ms,
 * moving_targets_met (>= 60 fps and <= 1.6x cloudless for both), cache_slices (--cache-slices N:
 * the most slices, 1-4; default 4) and fly_max_ms / fly_turn_max_ms (the slowest frame: one that
 * made slices), direct_max_ms / fly_turn_direct_max_ms (the slowest frame drawn directly, static
 * and flying + turning), *_max_proc_ms (the most CPU of all threads a frame took, the same five
 * runs), fly_turn_direct_proc_ms, fly_most_builds / fly_turn_most_builds (the most slices made in
 * one frame: at most 1), near_div (--near-div N: the near quads of a moving camera drawn at 1/N
 * of the resolution, 1-4; default 1: off), fly_near / fly_turn_near (such quads a frame),
 * views_loaded / load_main_ms / load_wall_ms (with --cache DIR the field's views come
 * from that runtime cache folder, baked into it first when it does not hold them: the views stored
 * from it, the main thread's CPU and wall ms inside the load; --encode-on-main also decodes and
 * encodes them on the main thread, as before docs/sky_scale.md §3's change), and with --load-async
 * async_frames / async_frame_max_ms / async_frame_median_ms / async_s / async_views / async_submit_ms /
 * async_first_ms / async_max_at (the field started again in the background mode from DIR as a bake
 * folder: frames drawn until every view is in, the source's frame call per frame: the median, the
 * first frame, the largest after it and its index; the main-thread CPU of the load's submit),
 * cloud_draws / cloud_binds (the direct frame's instanced draws and layer binds),
 * layer_pools, pool_arrays, pool_slices, pool_slices_used, pool_bytes, pool_spare_bytes (engine/gfx's
 * layer pools after the frames; --no-layer-pools makes every layer an array of its own)). The 60 fps
 * target is judged on the static camera (sky_ms). */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "app/bench.h"
#include "app/cli.h"
#include "app/clouds.h"
#include "core/util.h"
#include "ecs/reflect.h"
#include "scene/scene.h"

/* proc_ms: the median CPU time of the whole process per frame (every llvmpipe thread with the main
 * one): on a loaded machine it moves far less than the wall time */
/* cached, builds, build_frames, slices: the far-cloud cache's quads in the last frame, the slices drawn
 * anew over the timed frames, the frames that drew any, the most slices composited in a frame; cached_mean:
 * the quads from the cache per frame */
typedef struct sky_times {
    double median_ms, cpu_ms, draw_ms, proc_ms, cached_mean, max_ms; /* max_ms: the slowest frame (one that made slices) */
    double max_proc_ms;                                               /* the most CPU of all threads a frame took */
    double near_mean;                                                 /* quads a frame drawn at the lower resolution */
    int quads, cached, builds, build_frames, slices, most_builds;     /* most_builds: the most slices made in a frame */
} sky_times;

/* A camera path: per frame (1/60 s of game time) the eye moves by `step` metres along the initial
 * horizontal view direction and the view turns by `turn` radians about +y. */
typedef struct sky_path { double step, turn; } sky_path;

static cu_view_desc path_view(const cu_view_desc *v, const sky_path *p, int i) {
    cu_view_desc o = *v;
    if (!p) return o;
    double d[3] = {v->look[0] - v->eye[0], v->look[1] - v->eye[1], v->look[2] - v->eye[2]};
    double hl = sqrt(d[0] * d[0] + d[2] * d[2]);
    double fx = hl > 0 ? d[0] / hl : 1, fz = hl > 0 ? d[2] / hl : 0;
    double a = p->turn * i, c = cos(a), s = sin(a);
    o.eye[0] = v->eye[0] + p->step * i * fx;
    o.eye[2] = v->eye[2] + p->step * i * fz;
    o.eye[1] = v->eye[1];
    o.look[0] = o.eye[0] + c * d[0] - s * d[2];
    o.look[1] = o.eye[1] + d[1];
    o.look[2] = o.eye[2] + s * d[0] + c * d[2];
    return o;
}

/* Median wall ms of `frames` whole frames: the source's frame call (when src) and the draw;
 * quads false: the source's frame runs but no quad is drawn (the terrain keeps the clouds' shadows).
 * path: the camera moves (NULL: the view v every frame). cached, builds: the far-cloud cache's
 * quads in the median frame's place (the last frame) and the frames that drew it anew. */
static sky_times time_sky(cu_target t, const cu_gfx_scene *gs, const cu_view_desc *v, int frames, bool quads,
                          const sky_path *path) {
    sky_times o = {0};
    double *ms = malloc((size_t)frames * sizeof *ms), *cpu = malloc((size_t)frames * sizeof *cpu);
    double *proc = malloc((size_t)frames * sizeof *proc);
    if (!ms || !cpu || !proc) {
        free(ms);
        free(cpu);
        free(proc);
        return o;
    }
    const cu_cloud_source *src = cu_gfx_scene_clouds(gs);
    cu_error err = {0};
    for (int i = -3; i < frames; i++) { /* 3 warm-up frames */
        cu_view_desc vi = path_view(v, path, i + 3);
        double p0 = cu_process_cpu_seconds();
        double t0 = cu_wall_seconds();
        cu_gfx_frame_begin();
        cu_frame_desc f = cu_gfx_scene_frame(gs, &vi);
        if (src && src->frame) f.cloud_count = src->frame(gs->clouds_user, &vi, &f.clouds);
        if (!quads) f.cloud_count = 0;
        double t1 = cu_wall_seconds();
        cu_renderer_draw(t, 0, 0, &f, &err);
        cu_gfx_finish();
        double t2 = cu_wall_seconds();
        double p2 = cu_process_cpu_seconds();
        if (i < 0) continue;
        ms[i] = (t2 - t0) * 1000.0;
        proc[i] = (p2 - p0) * 1000.0;
        cpu[i] = (t1 - t0) * 1000.0;
        o.quads = f.cloud_count;
        cu_renderer_cloud_stats cs = cu_renderer_last_clouds();
        o.cached = cs.cached;
        o.builds += cs.cache_builds;
        o.build_frames += cs.cache_builds > 0;
        if (cs.cache_builds > o.most_builds) o.most_builds = cs.cache_builds;
        if (cs.cache_slices > o.slices) o.slices = cs.cache_slices;
        o.cached_mean += (double)cs.cached / frames;
        o.near_mean += (double)cs.near_low / frames;
    }
    qsort(ms, (size_t)frames, sizeof *ms, cu_bench_cmp_double);
    qsort(cpu, (size_t)frames, sizeof *cpu, cu_bench_cmp_double);
    qsort(proc, (size_t)frames, sizeof *proc, cu_bench_cmp_double);
    o.proc_ms = proc[frames / 2];
    o.max_ms = ms[frames - 1];
    o.max_proc_ms = proc[frames - 1];
    o.median_ms = ms[frames / 2];
    o.cpu_ms = cpu[frames / 2];
    o.draw_ms = o.median_ms - o.cpu_ms;
    free(ms);
    free(cpu);
    free(proc);
    return o;
}

/* Mean and 99th percentile of |a − b| over the 8-bit channels (RGB) of two w×h frames, /255. */
static void frame_diff(const uint8_t *a, const uint8_t *b, int w, int h, double *mean, int *p99, int *maxd) {
    long hist[256] = {0}, n = 0;
    double sum = 0;
    for (size_t i = 0; i < (size_t)w * (size_t)h * 4; i++) {
        if (i % 4 == 3) continue;
        int d = abs(a[i] - b[i]);
        hist[d]++;
        sum += d;
        n++;
    }
    *mean = n ? sum / n : 0;
    long acc = 0;
    *p99 = 0;
    *maxd = 0;
    for (int d = 0; d < 256; d++) {
        if (hist[d]) *maxd = d;
        if (acc < 0.99 * n) *p99 = d;
        acc += hist[d];
    }
}

/* The frames from..to of a camera path (NULL: the static view) drawn with the far-cloud cache
 * after the frames before them, each against the same view drawn by the exact path
 * (cu_renderer_set_shortcuts false: never cached, the direct path's pixels): the worst of their
 * differences over the whole frame (mean, 99th percentile and largest, each the worst frame's). */
static bool cache_error(cu_target t, const cu_gfx_scene *gs, const cu_view_desc *v, const sky_path *path, int from,
                        int to, int w, int h, double *mean, int *p99, int *maxd) {
    uint8_t *a = malloc((size_t)w * h * 4), *b = malloc((size_t)w * h * 4);
    const cu_cloud_source *src = cu_gfx_scene_clouds(gs);
    cu_error err = {0};
    bool ok = a && b;
    *mean = 0;
    *p99 = *maxd = 0;
    for (int k = 0; k <= to && ok; k++) {
        cu_view_desc vi = path_view(v, path, k);
        cu_gfx_frame_begin();
        cu_frame_desc f = cu_gfx_scene_frame(gs, &vi);
        f.cloud_count = src->frame(gs->clouds_user, &vi, &f.clouds);
        ok = cu_renderer_draw(t, 0, 0, &f, &err) == 0;
        if (!ok || k < from) continue;
        ok = cu_gfx_target_read_rgba8(t, a, &err) == 0;
        bool was = cu_renderer_set_shortcuts(false);
        ok = ok && cu_renderer_draw(t, 0, 0, &f, &err) == 0 && cu_gfx_target_read_rgba8(t, b, &err) == 0;
        cu_renderer_set_shortcuts(was);
        double m;
        int p, x;
        if (ok) {
            frame_diff(a, b, w, h, &m, &p, &x);
            *mean = fmax(*mean, m);
            *p99 = p > *p99 ? p : *p99;
            *maxd = x > *maxd ? x : *maxd;
        }
    }
    free(a);
    free(b);
    return ok;
}

static void small_bake(cu_bake_settings *b) {
    b->views = 8;
    b->resolution = 64;
    b->voxels = 32;
    b->orders = 1;
    b->ms_photons = 0;
    b->ms_voxels = 0;
    b->ms_phase = CU_MS_ISOTROPIC;
    b->pattern_far_radius = 0;
    b->pattern_radius = 4;
}

/* Make a scene's GPU side with a source that bakes everything itself (no bake folder, no cache)
 * and return its wall seconds. */
static cu_status make_timed(cu_gfx_scene *gs, const cu_scene *s, const cu_cloud_source *src, double *secs, cu_error *err) {
    double t0 = cu_wall_seconds();
    cu_status st = cu_gfx_scene_make(gs, s, src, err);
    *secs = cu_wall_seconds() - t0;
    return st;
}

CU_BENCH(bench_sky, "sky", "a field of N clouds over the terrain at 1280x720: frame with and without clouds, GPU bytes, bake") {
    int n = 200, w = 1280, h = 720, frames = 30, seed = 1, r;
    bool json = false, small = false, templates = true, on_main = false, pools = true;
    const char *cache = NULL; /* --cache DIR: the field's views from / into a runtime cache folder */
    bool load_async = false;  /* --load-async: also start the field in the background mode from DIR */
    int format = -1; /* --texture-format: the scene's runtime.texture_format for every scene of the run */
    int slices = 0;  /* --cache-slices: the far-cloud cache's most depth slices (0: the renderer's default) */
    int near_div = 0; /* --near-div: the near quads' resolution divisor while moving (0: the default, off) */
    for (int i = 1; i < argc; i++) {
        if (!strcmp(argv[i], "--strict")) continue;
        if (!strcmp(argv[i], "--json")) { json = true; continue; }
        if (!strcmp(argv[i], "--small-bake")) { small = true; continue; }
        if (!strcmp(argv[i], "--no-templates")) { templates = false; continue; }
        if (!strcmp(argv[i], "--encode-on-main")) { on_main = true; continue; }
        if (!strcmp(argv[i], "--load-async")) { load_async = true; continue; }
        if (!strcmp(argv[i], "--no-layer-pools")) { pools = false; continue; }
        if (!strcmp(argv[i], "--texture-format")) {
            const char *f = i + 1 < argc ? argv[++i] : "";
            format = !strcmp(f, "la-rgtc") ? CU_TEXTURE_LA_RGTC : !strcmp(f, "bc3") ? CU_TEXTURE_BC3
                   : !strcmp(f, "rgba16f") ? CU_TEXTURE_RGBA16F : -2;
            if (format == -2) {
                cu_cli_error("bench", "sky: --texture-format %s: not la-rgtc, bc3 or rgba16f", f);
                return 2;
            }
            continue;
        }
        if ((r = cu_flag_str(argc, argv, &i, "--cache", &cache))) { if (r < 0) return 2; continue; }
        if ((r = cu_flag_int(argc, argv, &i, "--clouds", 1, CU_FIELD_MAX_CLOUDS, &n))) { if (r < 0) return 2; continue; }
        if ((r = cu_flag_int(argc, argv, &i, "--frames", 1, 100000, &frames))) { if (r < 0) return 2; continue; }
        if ((r = cu_flag_int(argc, argv, &i, "--seed", 0, 2147483647, &seed))) { if (r < 0) return 2; continue; }
        if ((r = cu_flag_int(argc, argv, &i, "--cache-slices", 1, 4, &slices))) { if (r < 0) return 2; continue; }
        if ((r = cu_flag_int(argc, argv, &i, "--near-div", 1, 4, &near_div))) { if (r < 0) return 2; continue; }
        if ((r = cu_flag_size(argc, argv, &i, "--size", &w, &h))) { if (r < 0) return 2; continue; }
        cu_cli_error("bench", "sky: %s: unknown flag", argv[i]);
        return 2;
    }
    cu_error err = {0};
    cu_scene base;
    cu_status st = cu_scene_load_default(&base, &err);
    if (st) {
        fprintf(stderr, "%s\n", err.msg);
        return st;
    }
    if (small) small_bake(&base.bake);
    if (format >= 0) base.runtime.texture_format = (cu_texture_format)format;
    /* the shared height: the middle of the templates' heights */
    double lo = INFINITY, hi = -INFINITY;
    for (int i = 0; i < base.cloud_count; i++) {
        lo = fmin(lo, base.clouds[i].position[1]);
        hi = fmax(hi, base.clouds[i].position[1]);
    }
    double height = round(0.5 * (lo + hi));
    double half = 0.45 * (base.has_terrain ? base.terrain.size : 16000);

    /* the cloudless scene, the templates alone at the field's height, the field */
    cu_scene empty, tpl, sky;
    if (!cu_reflect_copy(&cu_type_scene, &empty, &base) || !cu_reflect_copy(&cu_type_scene, &tpl, &base) ||
        !cu_reflect_copy(&cu_type_scene, &sky, &base)) {
        cu_cli_error("bench", "sky: out of memory");
        return CU_EXIT_IO;
    }
    cu_reflect_array_resize(cu_reflect_field(&cu_type_scene, "clouds"), &empty, 0);
    for (int i = 0; i < tpl.cloud_count; i++) tpl.clouds[i].position[1] = height;
    cu_cloud_field *fl = calloc(1, sizeof *fl);
    if (!fl) return CU_EXIT_IO;
    cu_reflect_defaults(&cu_type_cloud_field, fl);
    snprintf(fl->name, sizeof fl->name, "sky");
    fl->clouds = sky.clouds; /* the default clouds become the field's inline templates */
    fl->cloud_count = sky.cloud_count;
    sky.clouds = NULL;
    sky.cloud_count = 0;
    fl->seed = (unsigned)seed;
    fl->count = n;
    fl->area = (cu_field_area){{-half, -half}, {half, half}};
    fl->altitude[0] = fl->altitude[1] = height;
    sky.fields = fl;
    sky.field_count = 1;
    int bad, sub;
    char msg[300];
    if (cu_scene_fields_expand(&sky, &bad, &sub, msg, sizeof msg)) {
        cu_cli_error("bench", "sky: the field: %s", msg);
        return 2;
    }

    cu_gfx_session sess;
    if ((st = cu_gfx_session_begin_headless(&sess, cu_app_gfx_desc(), &err))) {
        cu_cli_error("bench", "sky: %s", err.msg);
        return CU_EXIT_IO;
    }
    cu_gfx_set_layer_pools(pools); /* --no-layer-pools: every layer an array of its own (as before pools) */
    /* every set baked in this run: no bake folder, no disk cache, synchronous */
    static cu_clouds_source_desc desc;
    memset(&desc, 0, sizeof desc);
    desc.encode_on_main = on_main; /* the former path: layers encoded where they are made */
    cu_cloud_source src = cu_clouds_source(&desc);
    cu_gfx_scene g_empty, g_sky;
    double t_empty = 0, t_sky = 0, t_tpl = 0;
    if ((st = make_timed(&g_empty, &empty, &src, &t_empty, &err))) goto fail;
    if (templates) {
        cu_gfx_scene g_tpl;
        if ((st = make_timed(&g_tpl, &tpl, &src, &t_tpl, &err))) goto fail;
        cu_gfx_scene_destroy(&g_tpl);
    }
    /* --cache: the field loads its views from the folder when it holds them (a warm start: the
     * load's main-thread time is load_main_ms), else bakes into it first (docs/sky_scale.md §3) */
    desc.cache_dir = cache;
    if ((st = make_timed(&g_sky, &sky, &src, &t_sky, &err))) goto fail;
    desc.cache_dir = NULL;

    const cu_plan *plan = cu_clouds_source_plan(g_sky.clouds_user);
    int sets = 0, shared = 0;
    for (int i = 0; plan && i < plan->cloud_count; i++) {
        if (plan->clouds[i].source >= 0) shared++;
        else if (plan->clouds[i].products) sets++;
    }
    cu_target t = cu_gfx_target_make(w, h);
    cu_view_desc v = {.fov = base.camera.fov, .near_plane = base.camera.near_plane, .far_plane = base.camera.far_plane};
    memcpy(v.eye, base.camera.eye, sizeof v.eye);
    memcpy(v.look, base.camera.look, sizeof v.look);
    for (int i = 0; i < 200 && cu_gfx_query_stats().pending_uploads; i++) cu_gfx_frame_begin();
    /* moving: 20 m/s along the view at 60 frames per second of game time, and the same turning
     * 30 degrees per second */
    const sky_path fly = {20.0 / 60, 0}, fly_turn = {20.0 / 60, 30.0 / 60 * 3.14159265358979 / 180},
                   turn = {0, 30.0 / 60 * 3.14159265358979 / 180};
    const cu_cloud_cache_desc cache_on = {.slices = slices, .near_div = near_div};
    cu_renderer_set_cloud_cache(&cache_on);
    sky_times te = time_sky(t, &g_empty, &v, frames, true, NULL);
    sky_times tsh = time_sky(t, &g_sky, &v, frames, false, NULL);
    cu_renderer_set_cloud_cache(&(cu_cloud_cache_desc){.off = true});
    sky_times td = time_sky(t, &g_sky, &v, frames, true, NULL);
    cu_renderer_cloud_stats cs = cu_renderer_last_clouds();
    sky_times tdf = time_sky(t, &g_sky, &v, frames, true, &fly_turn);
    cu_renderer_set_cloud_cache(&cache_on);
    sky_times tf = time_sky(t, &g_sky, &v, frames, true, &fly);
    sky_times tft = time_sky(t, &g_sky, &v, frames, true, &fly_turn);
    sky_times tem = time_sky(t, &g_empty, &v, frames, true, &fly_turn);
    sky_times tt = time_sky(t, &g_sky, &v, frames, true, &turn);
    sky_times ts = time_sky(t, &g_sky, &v, frames, true, NULL);
    double err_mean = -1, turn_mean = -1;
    int err_p99 = -1, err_max = -1, turn_p99 = -1, turn_max = -1;
    cache_error(t, &g_sky, &v, NULL, 3, 3, w, h, &err_mean, &err_p99, &err_max);
    cache_error(t, &g_sky, &v, &turn, 12, 12, w, h, &turn_mean, &turn_p99, &turn_max);
    /* moving: every frame from the 4th to the 27th (several slices made again in them) */
    double fly_mean = -1, fly_turn_mean = -1;
    int fly_p99 = -1, fly_max = -1, fly_turn_p99 = -1, fly_turn_max = -1;
    cache_error(t, &g_sky, &v, &fly, 4, 27, w, h, &fly_mean, &fly_p99, &fly_max);
    cache_error(t, &g_sky, &v, &fly_turn, 4, 27, w, h, &fly_turn_mean, &fly_turn_p99, &fly_turn_max);
    cu_clouds_gpu_stats gpu = cu_clouds_query_gpu(cu_clouds_source_module(g_sky.clouds_user));
    cu_gfx_stats gst = cu_gfx_query_stats(); /* the layer pools (docs/sky_scale.md "Layer pools") */
    /* the layers' bytes after the timed frames (mip trimming, docs/sky_scale.md §2) and the main
     * thread's time making layers during the field's bake (encoding is on the workers) */
    cu_clouds_stats mst = cu_clouds_query_stats(cu_clouds_source_module(g_sky.clouds_user));
    {
        cu_frame_desc f = cu_gfx_scene_frame(&g_sky, &v);
        f.cloud_count = src.frame(g_sky.clouds_user, &v, &f.clouds);
        cu_renderer_draw(t, 0, 0, &f, &err);
        cu_gfx_screenshot_png(t, 0, 0, "bench_sky.png", &err);
    }
    /* --load-async: the field made again in the background mode from the folder DIR holds (as a
     * bake folder: no layer cache, so every layer is decoded and encoded again) and drawn until
     * every view is in: the frames' source call (where the views arriving are stored) is what a
     * start from a bake folder costs the frame (docs/sky_scale.md §3) */
    int async_frames = 0, async_max_at = -1;
    double async_first_ms = 0, async_max_ms = 0, async_med_ms = 0, async_s = 0, async_main_ms = 0;
    uint64_t async_loaded = 0;
    if (cache && load_async) {
        static cu_clouds_source_desc adesc;
        memset(&adesc, 0, sizeof adesc);
        adesc.encode_on_main = on_main;
        adesc.async = true;
        adesc.bake_dir = cache;
        cu_cloud_source asrc = cu_clouds_source(&adesc);
        cu_gfx_scene g_async;
        double t0 = cu_wall_seconds();
        if ((st = cu_gfx_scene_make(&g_async, &sky, &asrc, &err))) goto fail;
        const int cap = 20000;
        double *fms = malloc(cap * sizeof *fms);
        cu_clouds *am = cu_clouds_source_module(g_async.clouds_user);
        while (fms && am && async_frames < cap) {
            cu_gfx_frame_begin();
            cu_frame_desc f = cu_gfx_scene_frame(&g_async, &v);
            double f0 = cu_wall_seconds();
            f.cloud_count = asrc.frame(g_async.clouds_user, &v, &f.clouds);
            fms[async_frames++] = 1000.0 * (cu_wall_seconds() - f0);
            cu_renderer_draw(t, 0, 0, &f, &err);
            cu_gfx_finish();
            if (cu_clouds_incomplete(am) == 0) break;
        }
        async_s = cu_wall_seconds() - t0;
        if (am) {
            cu_clouds_stats as = cu_clouds_query_stats(am);
            async_loaded = as.views_loaded;
            async_main_ms = 1000.0 * as.load_main_cpu_s;
        }
        if (fms && async_frames > 0) {
            async_first_ms = fms[0];
            for (int i = 1; i < async_frames; i++) /* the first frame blends and shades every cloud first */
                if (fms[i] > async_max_ms) async_max_ms = fms[i], async_max_at = i;
            qsort(fms, (size_t)async_frames, sizeof *fms, cu_bench_cmp_double);
            async_med_ms = fms[async_frames / 2];
        }
        free(fms);
        cu_gfx_scene_destroy(&g_async);
    }
    /* differences of two makes: a bake smaller than the cloudless make's noise counts as 0 */
    double bake_s = fmax(0.0, t_sky - t_empty), tpl_s = templates ? fmax(0.0, t_tpl - t_empty) : 0;
    double fps = 1000.0 / ts.median_ms, ratio = ts.median_ms / te.median_ms;
    double mib = gpu.max_bytes / 1048576.0;
    /* the targets of docs/sky_scale.md: the frame and memory at 200 clouds, the field's bake
     * within 2x its templates' (when measured) */
    bool met = (n != 200 || (fps >= 60 && ratio <= 1.6 && mib <= 512)) && (!templates || bake_s <= 2 * tpl_s);
    /* the same frame targets for the moving cameras (flying against the static cloudless frame,
     * flying and turning against its own cloudless frame) */
    double fly_ratio = tf.median_ms / te.median_ms, fly_turn_ratio = tft.median_ms / tem.median_ms;
    bool moving_met = n != 200 || (1000.0 / tf.median_ms >= 60 && fly_ratio <= 1.6 && 1000.0 / tft.median_ms >= 60 &&
                                   fly_turn_ratio <= 1.6);
    if (json) {
        printf("{\"clouds\": %d, \"templates\": %d, \"sets\": %d, \"shared\": %d, \"empty_ms\": %.3f, \"sky_ms\": %.3f, "
               "\"fps\": %.2f, \"ratio\": %.3f, \"cpu_ms\": %.3f, \"draw_ms\": %.3f, \"shadows_ms\": %.3f, \"quads\": %d, \"gpu_bytes\": %llu, "
               "\"bake_s\": %.3f, \"templates_bake_s\": %.3f, \"small_bake\": %s, \"width\": %d, \"height\": %d, "
               "\"frames\": %d, \"targets_met\": %s, \"renderer\": \"%s\", \"gpu_bytes_resident\": %llu, "
               "\"gpu_bytes_full\": %llu, \"layers_made\": %llu, \"main_layer_ms\": %.3f, \"direct_ms\": %.3f, \"cached\": %d, "
               "\"fly_ms\": %.3f, \"fly_builds\": %d, \"fly_turn_ms\": %.3f, \"fly_turn_direct_ms\": %.3f, "
               "\"fly_turn_empty_ms\": %.3f, \"cache_mean\": %.4f, \"cache_p99\": %d, \"cache_max\": %d, "
               "\"empty_proc_ms\": %.3f, \"shadows_proc_ms\": %.3f, \"sky_proc_ms\": %.3f, \"direct_proc_ms\": %.3f, "
               "\"turn_ms\": %.3f, \"turn_builds\": %d, \"turn_mean\": %.4f, \"turn_p99\": %d, \"turn_max\": %d, "
               "\"fly_ratio\": %.3f, \"fly_build_frames\": %d, \"fly_slices\": %d, \"fly_cached\": %.2f, "
               "\"fly_mean\": %.4f, \"fly_p99\": %d, \"fly_max\": %d, \"fly_proc_ms\": %.3f, "
               "\"fly_turn_ratio\": %.3f, \"fly_turn_builds\": %d, \"fly_turn_build_frames\": %d, "
               "\"fly_turn_slices\": %d, \"fly_turn_cached\": %.2f, \"fly_turn_mean\": %.4f, \"fly_turn_p99\": %d, "
               "\"fly_turn_max\": %d, \"fly_turn_proc_ms\": %.3f, \"fly_turn_empty_proc_ms\": %.3f, "
               "\"moving_targets_met\": %s, \"cache_slices\": %d, \"fly_max_ms\": %.3f, \"fly_turn_max_ms\": %.3f, "
               "\"views_loaded\": %llu, \"load_main_ms\": %.3f, \"load_wall_ms\": %.3f, \"async_frames\": %d, "
               "\"async_frame_max_ms\": %.3f, \"async_frame_median_ms\": %.3f, \"async_s\": %.3f, \"async_views\": %llu, "
               "\"async_submit_ms\": %.3f, \"async_first_ms\": %.3f, \"async_max_at\": %d, "
               "\"cloud_draws\": %d, \"cloud_binds\": %d, \"layer_pools\": %s, \"pool_arrays\": %d, \"pool_slices\": %d, "
               "\"pool_slices_used\": %d, \"pool_bytes\": %zu, \"pool_spare_bytes\": %zu, "

               "\"direct_max_ms\": %.3f, \"fly_turn_direct_max_ms\": %.3f, \"fly_max_proc_ms\": %.3f, "
               "\"fly_turn_max_proc_ms\": %.3f, \"direct_max_proc_ms\": %.3f, \"fly_turn_direct_max_proc_ms\": %.3f, "
               "\"fly_turn_direct_proc_ms\": %.3f, \"fly_most_builds\": %d, \"fly_turn_most_builds\": %d, "
               "\"near_div\": %d, \"fly_near\": %.2f, \"fly_turn_near\": %.2f}\n",
               n, fl->cloud_count, sets, shared, te.median_ms, ts.median_ms, fps, ratio, ts.cpu_ms, ts.draw_ms, tsh.median_ms, ts.quads,
               (unsigned long long)gpu.max_bytes, bake_s, tpl_s, small ? "true" : "false", w, h, frames,
               met ? "true" : "false", cu_gfx_query_renderer(), (unsigned long long)gpu.bytes,
               (unsigned long long)gpu.full_bytes, (unsigned long long)mst.textures_made, 1000.0 * mst.layer_make_s,
               td.median_ms, ts.cached, tf.median_ms, tf.builds, tft.median_ms, tdf.median_ms, tem.median_ms, err_mean,
               err_p99, err_max, te.proc_ms, tsh.proc_ms, ts.proc_ms, td.proc_ms, tt.median_ms, tt.builds, turn_mean,
               turn_p99, turn_max, fly_ratio, tf.build_frames, tf.slices, tf.cached_mean, fly_mean, fly_p99, fly_max,
               tf.proc_ms, fly_turn_ratio, tft.builds, tft.build_frames, tft.slices, tft.cached_mean, fly_turn_mean,
               fly_turn_p99, fly_turn_max, tft.proc_ms, tem.proc_ms, moving_met ? "true" : "false", slices ? slices : 4, tf.max_ms, tft.max_ms,
               (unsigned long long)mst.views_loaded, 1000.0 * mst.load_main_cpu_s,
               1000.0 * mst.load_wall_s, async_frames, async_max_ms, async_med_ms, async_s,
               (unsigned long long)async_loaded, async_main_ms, async_first_ms, async_max_at,
               cs.draws, cs.binds, pools ? "true" : "false", gst.pool_arrays, gst.pool_slices,
               gst.pool_slices_used, gst.pool_bytes, gst.pool_spare_bytes,

               td.max_ms, tdf.max_ms, tf.max_proc_ms, tft.max_proc_ms, td.max_proc_ms, tdf.max_proc_ms, tdf.proc_ms,
               tf.most_builds, tft.most_builds, near_div > 1 ? near_div : 1, tf.near_mean, tft.near_mean);
    } else {
        double load[3] = {0, 0, 0};
        FILE *la = fopen("/proc/loadavg", "r");
        if (la) {
            if (fscanf(la, "%lf %lf %lf", &load[0], &load[1], &load[2]) != 3) load[0] = 0;
            fclose(la);
        }
        printf("bench sky: %d clouds from %d templates (field over x, z in ±%.0f m at %.0f m, seed %d)%s, %dx%d, %d "
               "frames, far-cloud cache in at most %d depth slices, headless EGL on %s, load average %.2f %.2f %.2f\n",
               n, fl->cloud_count, half, height, seed, small ? " [--small-bake]" : "", w, h, frames, slices ? slices : 4,
               cu_gfx_query_renderer(), load[0], load[1], load[2]);
        printf("  without clouds   median %7.2f ms (%6.1f fps), CPU of all threads %.2f ms\n", te.median_ms,
               1000.0 / te.median_ms, te.proc_ms);
        printf("  shadows only     median %7.2f ms: the field's shadows on the terrain, no quad drawn; CPU of all threads %.2f ms\n",
               tsh.median_ms, tsh.proc_ms);
        printf("  with clouds      median %7.2f ms (%6.1f fps), %.2fx the cloudless frame; source frame (cull, blend, "
               "sort) %.2f ms, draw %.2f ms, %d quads\n",
               ts.median_ms, fps, ratio, ts.cpu_ms, ts.draw_ms, ts.quads);
        printf("    from the far-cloud cache: %d of the quads (docs/sky_scale.md §5); CPU of all threads %.2f ms (%.2fx "
               "the cloudless); every quad drawn directly: median %.2f ms (%.2fx), CPU %.2f ms; cached against direct "
               "frame: mean %.3f/255, p99 %d/255, max %d/255\n",
               ts.cached, ts.proc_ms, ts.proc_ms / te.proc_ms, td.median_ms, td.median_ms / te.median_ms, td.proc_ms,
               err_mean, err_p99, err_max);
        printf("  moving 20 m/s    median %7.2f ms (%6.1f fps, %.2fx the cloudless), CPU of all threads %.2f ms; "
               "%.1f quads a frame from the cache in up to %d depth slices, %.1f at 1/%d resolution, %d slices drawn anew "
               "in %d of %d frames; at most %d in a frame; slowest frame %.2f ms (CPU %.2f; static direct frames: slowest %.2f ms, CPU %.2f); "
               "frames 4-27 against the direct ones: mean %.3f/255, p99 %d/255, max %d/255 (worst frame each)\n",
               tf.median_ms, 1000.0 / tf.median_ms, fly_ratio, tf.proc_ms, tf.cached_mean, tf.slices, tf.near_mean,
               near_div > 1 ? near_div : 1, tf.builds, tf.build_frames, frames, tf.most_builds, tf.max_ms, tf.max_proc_ms,
               td.max_ms, td.max_proc_ms, fly_mean,
               fly_p99, fly_max);
        printf("  moving, turning 30 deg/s  median %7.2f ms (%6.1f fps, %.2fx its cloudless %.2f ms), CPU %.2f ms "
               "(cloudless %.2f); %.1f quads from the cache in up to %d slices, %d slices drawn anew in %d of %d "
               "frames (slowest %.2f ms, CPU %.2f); directly: %.2f ms, CPU %.2f (slowest %.2f ms, CPU %.2f); frames 4-27 "
               "against the direct ones: mean %.3f/255, p99 %d/255, max %d/255\n",
               tft.median_ms, 1000.0 / tft.median_ms, fly_turn_ratio, tem.median_ms, tft.proc_ms, tem.proc_ms,
               tft.cached_mean, tft.slices, tft.builds, tft.build_frames, frames, tft.max_ms, tft.max_proc_ms,
               tdf.median_ms, tdf.proc_ms, tdf.max_ms, tdf.max_proc_ms, fly_turn_mean, fly_turn_p99, fly_turn_max);
        printf("  turning 30 deg/s in place  median %7.2f ms (%6.1f fps), %d of %d frames drew the cache anew; its 12th "
               "frame against the direct one: mean %.3f/255, p99 %d/255, max %d/255\n",
               tt.median_ms, 1000.0 / tt.median_ms, tt.builds, frames, turn_mean, turn_p99, turn_max);
        printf("    [direct cloud pass: %d quads, %d with 3 fetches, %d magnified, %d scissored, %d empty; %.0f %% of their "
               "boxes shaded; %d draws, %d layer binds]\n",
               cs.quads, cs.three_fetch, cs.magnified, cs.scissored, cs.empty, 100.0 * cs.area_fraction, cs.draws, cs.binds);
        printf("  cloud textures   %.1f MiB on the GPU (most resident), %d textures; after the frames %.1f MiB "
               "resident, %.1f MiB with every mip level (%llu trims, %llu grows)\n",
               mib, gpu.resident, gpu.bytes / 1048576.0, gpu.full_bytes / 1048576.0, (unsigned long long)gpu.trims,
               (unsigned long long)gpu.grows);
        printf("  layer pools      %s: %d arrays, %d of %d slices in use, %.1f MiB allocated (%.1f MiB in slices not in use)\n",
               pools ? "on" : "off (--no-layer-pools)", gst.pool_arrays, gst.pool_slices_used, gst.pool_slices,
               gst.pool_bytes / 1048576.0, gst.pool_spare_bytes / 1048576.0);
        printf("  main thread      %llu layers made in %.1f ms during the field's bake (%.2f ms per set)\n",
               (unsigned long long)mst.textures_made, 1000.0 * mst.layer_make_s,
               sets > 0 ? 1000.0 * mst.layer_make_s / sets : 0.0);
        if (cache)
            printf("  bake folder      %s: %llu views loaded, main thread %.1f ms of CPU in the load (%.1f ms wall)%s\n",
                   cache, (unsigned long long)mst.views_loaded, 1000.0 * mst.load_main_cpu_s, 1000.0 * mst.load_wall_s,
                   on_main ? " [--encode-on-main: decoded and encoded on the main thread]" : "");
        if (cache && load_async)
            printf("  background start from %s: %llu views in %.2f s over %d frames; the source's frame call "
                   "(views stored there) median %.2f ms, first frame %.2f ms, after it at most %.2f ms (frame %d); "
                   "the load's submit %.1f ms of main-thread CPU\n",
                   cache, (unsigned long long)async_loaded, async_s, async_frames, async_med_ms, async_first_ms, async_max_ms,
                   async_max_at, async_main_ms);
        printf("  bake             field %.2f s (%d sets, %d clouds drawing another's set)", bake_s, sets, shared);
        if (templates)
            printf("; the %d templates alone %.2f s (%.2fx, target <= 2x: %s)", fl->cloud_count, tpl_s,
                   tpl_s > 0 ? bake_s / tpl_s : 0, bake_s <= 2 * tpl_s ? "met" : "MISSED");
        printf("\n");
        if (n == 200)
            printf("  targets (200 clouds: >= 60 fps, <= 1.6x cloudless, <= 512 MiB): %s; moving 20 m/s and moving + "
                   "turning (>= 60 fps, <= 1.6x cloudless): %s\n", met ? "met" : "MISSED", moving_met ? "met" : "MISSED");
        printf("  last frame: bench_sky.png\n");
        cu_bench_print_machine();
    }
    cu_gfx_target_destroy(t);
    cu_gfx_scene_destroy(&g_sky);
    cu_gfx_scene_destroy(&g_empty);
    cu_gfx_session_end(&sess);
    cu_scene_free(&sky);
    cu_scene_free(&tpl);
    cu_scene_free(&empty);
    cu_scene_free(&base);
    return (!met && strict) ? 1 : 0;
fail:
    cu_cli_error("bench", "sky: %s", err.msg);
    cu_gfx_session_end(&sess);
    return st;
}
