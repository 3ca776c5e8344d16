/* bench_frame.c — `cumulus bench frame [--size WxH] [--frames N] [--no-shortcuts] [--strict] [SCENE]`:
 * frame time of the run-time renderer, headless (EGL; llvmpipe on the development machine), and
 * the CPU time of the terrain system (height field + mesh). The target (docs/renderer.md): >= 60 frames per
 * second for terrain + 8 clouds at 1280×720, judged on the scene's own baked clouds drawn by the
 * registered cloud source (a scene with fewer than 8 gets copies, printed). A stress line draws 8
 * synthetic quads instead (soft discs, 256² RGBA16F premultiplied layers, 700 m half size, several
 * mip levels down: more screen and more filtering than the baked clouds). --no-shortcuts turns
 * the renderer's pixel-preserving shortcuts off (cu_renderer_set_shortcuts) to show what they save;
 * --strict exits 1 when the target is missed. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "app/bench.h"
#include "app/cli.h"
#include "app/clouds.h"
#include "core/cmath.h"
#include "core/util.h"
#include "ecs/reflect.h"
#include "scene/scene.h"

static cu_texture disc_layer(int n, double squash) {
    cu_image img;
    if (cu_image_alloc(&img, n, n)) return (cu_texture){0};
    for (int y = 0; y < n; y++)
        for (int x = 0; x < n; x++) {
            double dx = (x + 0.5) / n * 2 - 1, dy = ((y + 0.5) / n * 2 - 1) / squash;
            double r2 = dx * dx + dy * dy;
            float a = r2 >= 1 ? 0.0f : (float)((1 - r2) * (1 - r2));
            float *p = img.rgba + 4 * ((size_t)y * (size_t)n + (size_t)x);
            float shade = (float)(0.75 + 0.25 * (1 - (y + 0.5) / n)); /* lit from above */
            p[0] = p[1] = p[2] = a * shade;
            p[3] = a;
        }
    cu_texture t = cu_gfx_texture_make_layer(&img);
    cu_image_free(&img);
    return t;
}

/* The target counts 8 clouds: a scene with fewer gets copies of its clouds (cycling, named
 * "<name>-bench<j>") until it has 8, placed in the view 6 km ahead and 2.5 km + 0.9 km·j to the
 * left, at the height of the cloud copied; the bench prints what it added. Returns how many. */
static int add_bench_clouds(cu_scene *s) {
    int have = s->cloud_count, added = 0;
    if (have <= 0 || have >= 8) return 0;
    cu_v3 eye = cu_v3_from(s->camera.eye), look = cu_v3_from(s->camera.look);
    cu_v3 fwd = cu_v3_sub(look, eye);
    fwd.y = 0;
    if (cu_v3_len(fwd) < 1e-9) fwd = cu_v3_make(1, 0, 0);
    fwd = cu_v3_norm(fwd);
    cu_v3 left = cu_v3_make(fwd.z, 0, -fwd.x);
    for (int j = 0; s->cloud_count < 8; j++) {
        cu_cloud_desc *n = realloc(s->clouds, sizeof *n * (size_t)(s->cloud_count + 1));
        if (!n) break;
        s->clouds = n;
        const cu_cloud_desc *src = &n[j % have];
        cu_cloud_desc *c = &n[s->cloud_count];
        if (!cu_reflect_copy(&cu_type_cloud, c, src)) break;
        char base[41];
        snprintf(base, sizeof base, "%.40s", src->name);
        snprintf(c->name, sizeof c->name, "%s-bench%d", base, j);
        cu_v3 p = cu_v3_add(eye, cu_v3_add(cu_v3_scale(fwd, 6000), cu_v3_scale(left, 2500 + 900.0 * j)));
        c->position[0] = p.x;
        c->position[2] = p.z; /* position[1]: the copied cloud's height */
        printf("bench frame: added cloud %s (a copy of %s) at %.0f, %.0f, %.0f so the scene has 8\n", c->name,
               base, c->position[0], c->position[1], c->position[2]);
        s->cloud_count++;
        added++;
    }
    return added;
}

typedef struct frame_times { double median_ms, mean_ms, cpu_ms; } frame_times;

/* Median and mean wall ms of `frames` frames (each ended by glFinish), and the process CPU time per
 * frame (all of llvmpipe's threads; less sensitive than wall time to other work on the machine). */
static frame_times time_frames(cu_target t, const cu_frame_desc *f, int frames) {
    double *ms = malloc((size_t)frames * sizeof(double)), sum = 0;
    frame_times o = {0};
    if (!ms) return o;
    cu_error err = {0};
    for (int i = 0; i < 3; i++) cu_renderer_draw(t, 0, 0, f, &err); /* warm-up */
    cu_gfx_finish();
    double c0 = cu_process_cpu_seconds();
    for (int i = 0; i < frames; i++) {
        double t0 = cu_wall_seconds();
        cu_gfx_frame_begin();
        cu_renderer_draw(t, 0, 0, f, &err);
        cu_gfx_finish();
        ms[i] = (cu_wall_seconds() - t0) * 1000.0;
        sum += ms[i];
    }
    o.cpu_ms = (cu_process_cpu_seconds() - c0) * 1000.0 / frames;
    qsort(ms, (size_t)frames, sizeof *ms, cu_bench_cmp_double);
    o.median_ms = ms[frames / 2];
    o.mean_ms = sum / frames;
    free(ms);
    return o;
}

static void print_line(const char *what, frame_times ft) {
    printf("  %-44s median %7.2f ms (%5.1f fps)  mean %7.2f ms  cpu %7.2f ms/frame\n", what, ft.median_ms,
           1000.0 / ft.median_ms, ft.mean_ms, ft.cpu_ms);
}

static void print_clouds(cu_renderer_cloud_stats s) {
    printf("    [cloud pass: %d quads, %d drawn with 3 fetches (no under view), %d at level 0 only (magnified), "
           "%d scissored to their content, %d skipped (empty); %.0f %% of the quads' screen boxes shaded]\n",
           s.quads, s.three_fetch, s.magnified, s.scissored, s.empty, 100.0 * s.area_fraction);
}

CU_BENCH(bench_frame, "frame", "frame time of the default scene at 1280x720 (headless) and terrain CPU time") {
    int w = 1280, h = 720, frames = 60, r;
    const char *scene_path = NULL;
    bool shortcuts = true;
    for (int i = 1; i < argc; i++) {
        if (!strcmp(argv[i], "--strict")) continue;
        if (!strcmp(argv[i], "--no-shortcuts")) { shortcuts = false; continue; }
        if ((r = cu_flag_size(argc, argv, &i, "--size", &w, &h))) { if (r < 0) return 2; continue; }
        if ((r = cu_flag_int(argc, argv, &i, "--frames", 1, 100000, &frames))) { if (r < 0) return 2; continue; }
        if (argv[i][0] == '-') {
            cu_cli_error("bench", "frame: %s: unknown flag", argv[i]);
            return 2;
        }
        scene_path = argv[i];
    }
    cu_scene scene;
    cu_error err = {0};
    cu_status st = scene_path ? cu_scene_load_file(&scene, scene_path, &err) : cu_scene_load_default(&scene, &err);
    if (st) {
        fprintf(stderr, "%s\n", err.msg);
        return st;
    }
    int added = add_bench_clouds(&scene);
    cu_gfx_session sess;
    if ((st = cu_gfx_session_begin_headless(&sess, cu_app_gfx_desc(), &err))) {
        cu_cli_error("bench", "frame: %s", err.msg);
        cu_scene_free(&scene);
        return CU_EXIT_IO;
    }
    /* terrain system CPU time: best of 3 (generate + mesh), called directly */
    double gen_best = 1e30, mesh_best = 1e30;
    for (int k = 0; k < 3 && scene.has_terrain; k++) {
        cu_heightfield hf;
        cu_terrain_mesh tm;
        double t0 = cu_wall_seconds();
        if (cu_terrain_generate(&scene.terrain, &hf, &err)) break;
        double t1 = cu_wall_seconds();
        if (cu_terrain_build_mesh(&hf, &tm, &err) == 0) cu_terrain_mesh_free(&tm);
        double t2 = cu_wall_seconds();
        cu_heightfield_free(&hf);
        if (t1 - t0 < gen_best) gen_best = t1 - t0;
        if (t2 - t1 < mesh_best) mesh_best = t2 - t1;
    }
    cu_renderer_set_shortcuts(shortcuts);
    cu_gfx_scene gs;
    double tm0 = cu_wall_seconds();
    if ((st = cu_gfx_scene_make(&gs, &scene, cu_app_clouds(), &err))) {
        cu_cli_error("bench", "frame: %s", err.msg);
        cu_gfx_session_end(&sess);
        cu_scene_free(&scene);
        return st;
    }
    double scene_make_s = cu_wall_seconds() - tm0;
    cu_target t = cu_gfx_target_make(w, h);
    cu_view_desc v = {.fov = scene.camera.fov, .near_plane = scene.camera.near_plane,
                      .far_plane = scene.camera.far_plane};
    memcpy(v.eye, scene.camera.eye, sizeof v.eye);
    memcpy(v.look, scene.camera.look, sizeof v.look);
    cu_frame_desc f = cu_gfx_scene_frame(&gs, &v);

    /* 8 synthetic clouds: the scene's clouds first, then more around the look-at point */
    enum { NCLOUD = 8 };
    cu_texture layers[4] = {disc_layer(256, 0.6), disc_layer(256, 0.7), disc_layer(256, 0.8), disc_layer(256, 0.5)};
    for (int i = 0; i < 100 && cu_gfx_query_stats().pending_uploads; i++) cu_gfx_frame_begin();
    cu_cloud_quad q[NCLOUD];
    memset(q, 0, sizeof q);
    for (int i = 0; i < NCLOUD; i++) {
        double p[3];
        if (i < scene.cloud_count) {
            memcpy(p, scene.clouds[i].position, sizeof p);
        } else {
            double a = i * 0.785398, rr = 1500 + 400 * i;
            p[0] = v.look[0] + rr * cos(a);
            p[1] = 1500 + 60 * i;
            p[2] = v.look[2] + rr * sin(a);
        }
        for (int k = 0; k < 3; k++) q[i].center[k] = (float)p[k];
        q[i].half_size[0] = q[i].half_size[1] = 700;
        q[i].yaw = (float)atan2(v.eye[2] - p[2], v.eye[0] - p[0]);
        for (int k = 0; k < 4; k++) q[i].layers[k] = layers[k];
        q[i].weights[0] = 0.5f; q[i].weights[1] = 0.3f; q[i].weights[2] = 0.2f; q[i].weights[3] = 0.0f;
    }
    cu_frame_desc fp = f; /* the HDR path's fixed cost: clear + present over a flat background */
    fp.use_background = true;
    fp.no_terrain = true;
    frame_times t_present = time_frames(t, &fp, frames);
    cu_frame_desc fs = f; /* sky alone */
    fs.no_terrain = true;
    frame_times t_sky = time_frames(t, &fs, frames);
    frame_times t_st = time_frames(t, &f, frames); /* sky + terrain */
    int chunks = 0;
    long tris = 0;
    cu_renderer_last_terrain(&chunks, &tris);
    int lit_chunks = cu_renderer_last_lit_chunks();
    f.clouds = q;
    f.cloud_count = NCLOUD;
    frame_times t_c = time_frames(t, &f, frames);
    cu_renderer_cloud_stats cs_c = cu_renderer_last_clouds();
    cu_frame_desc fh = f; /* the same through the RGBA16F target + present pass */
    fh.hdr = true;
    frame_times t_ch = time_frames(t, &fh, frames);
    /* the registered cloud source (baked billboards), when there is one */
    const cu_cloud_source *src = cu_app_clouds();
    frame_times t_r = {0};
    cu_renderer_cloud_stats cs_r = {0};
    int real_n = 0;
    cu_frame_desc fr = f;
    if (src && src->frame) {
        fr = cu_gfx_scene_frame(&gs, &v);
        for (int i = 0; i < 100 && cu_gfx_query_stats().pending_uploads; i++) cu_gfx_frame_begin();
        real_n = src->frame(gs.clouds_user, &v, &fr.clouds);
        fr.cloud_count = real_n;
        t_r = time_frames(t, &fr, frames);
        cs_r = cu_renderer_last_clouds();
    }
    char shot[64];
    snprintf(shot, sizeof shot, "bench_frame.png");
    cu_renderer_draw(t, 0, 0, &fr, &err); /* the target's frame (the synthetic one without a source) */
    cu_gfx_screenshot_png(t, 0, 0, shot, &err);

    double load[3] = {0, 0, 0};
    FILE *la = fopen("/proc/loadavg", "r");
    if (la) {
        if (fscanf(la, "%lf %lf %lf", &load[0], &load[1], &load[2]) != 3) load[0] = load[1] = load[2] = 0;
        fclose(la);
    }
    const char *lpt = getenv("LP_NUM_THREADS");
    printf("bench frame: %dx%d, %d frames each, headless EGL on %s (%s depth), LP_NUM_THREADS=%s, load average "
           "%.2f %.2f %.2f\n",
           w, h, frames, cu_gfx_query_renderer(), cu_gfx_query_reversed_z() ? "reversed-Z" : "conventional",
           lpt ? lpt : "(unset: one per core)", load[0], load[1], load[2]);
    printf("  terrain system CPU: generate %.2f ms + mesh %.2f ms (best of 3, %d×%d samples); drawn: %d chunk "
           "draws (%d of them wholly lit: no shadow fetch), %ld triangles\n",
           gen_best * 1e3, mesh_best * 1e3, gs.has_terrain ? gs.hf.n : 0, gs.has_terrain ? gs.hf.n : 0, chunks,
           lit_chunks, tris);
    print_line("HDR path fixed cost (clear + present):", t_present);
    print_line("sky:", t_sky);
    print_line("sky + terrain:", t_st);
    print_line("sky + terrain + 8 synthetic clouds:", t_c);
    printf("    [stress case: soft discs, 4 x 256^2 RGBA16F layers each (weights .5 .3 .2 0), 700 m half size]\n");
    print_clouds(cs_c);
    print_line("  the same through the HDR target + present:", t_ch);
    if (src && src->frame) {
        char what[96];
        snprintf(what, sizeof what, "sky + terrain + %d baked clouds:", real_n);
        print_line(what, t_r);
        printf("    [the scene's clouds%s through the registered cloud source; scene set-up incl. bakes %.2f s]\n",
               added ? " and the copies above" : "", scene_make_s);
        print_clouds(cs_r);
    }
    /* the target: the scene's own baked clouds (8 of them) when there is a cloud source, else the
     * synthetic stand-ins */
    bool baked8 = src && src->frame && real_n >= 8;
    frame_times tt = baked8 ? t_r : t_c;
    bool met = 1000.0 / tt.median_ms >= 60.0;
    printf("  target >= 60 fps (sky + terrain + 8 clouds, %s): %s (%.1f fps)%s\n", baked8 ? "baked" : "synthetic",
           met ? "met" : "MISSED", 1000.0 / tt.median_ms, shortcuts ? "" : " [--no-shortcuts]");
    printf("  last frame: %s\n", shot);
    cu_bench_print_machine();
    for (int k = 0; k < 4; k++) cu_gfx_texture_destroy(layers[k]);
    cu_gfx_target_destroy(t);
    cu_gfx_scene_destroy(&gs);
    cu_gfx_session_end(&sess);
    cu_scene_free(&scene);
    return (!met && strict) ? 1 : 0;
}
