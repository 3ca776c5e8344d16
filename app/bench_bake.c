/* bench_bake.c — `cumulus bench bake [--threads T] [--repeat N]`: the paper's configuration
 * (§7.1: 100³ voxels, 256² pixels) for one 12-ellipsoid cumulus, 32 ring views + under view +
 * sun transmittance map, 2 threads by default, stage by stage against the targets:
 * whole bake ≤ 0.5 s, one view ≤ 20 ms, generator ≤ 20 ms.
 *
 * Each figure is the best of N runs (default 3) because the machine is shared and noisy; the
 * whole bake is timed end to end through cu_bake_scene, PNG files included, into a temporary
 * folder that is removed afterwards.
 */
#include <dirent.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "app/bench.h"
#include "app/cli.h"
#include "cloud_bake/bake.h"
#include "core/rng.h"
#include "core/util.h"

/* A seeded cumulus: a flat base ellipsoid and 11 turrets on top, deterministic everywhere. */
static void bench_cloud(cu_ellipsoid *e, cu_cloud_desc *c) {
    memset(c, 0, sizeof *c);
    strcpy(c->name, "bench");
    c->position[1] = 1500;
    c->extinction = 0.01;
    c->albedo = 1;
    e[0] = (cu_ellipsoid){{0, 0, 0}, {550, 180, 450}, 0.9, 0.2};
    cu_rng r = cu_rng_seed(2002, 1);
    for (int i = 1; i < 12; i++) {
        double ang = cu_rng_f64(&r) * 2 * CU_PI, rad = cu_rng_f64(&r) * 320;
        double s = 150 + cu_rng_f64(&r) * 130;
        e[i] = (cu_ellipsoid){{rad * cos(ang), 80 + cu_rng_f64(&r) * 160, rad * sin(ang)},
                              {s * 1.1, s, s * 1.05},
                              0.85 + 0.1 * cu_rng_f64(&r),
                              0.15 + 0.1 * cu_rng_f64(&r)};
    }
    c->ellipsoids = e;
    c->ellipsoid_count = 12;
}

static void remove_out(const char *dir) {
    char p[1024];
    snprintf(p, sizeof p, "%s/cloud_0_bench", dir);
    DIR *dh = opendir(p);
    if (dh) {
        struct dirent *e;
        char f[1400];
        while ((e = readdir(dh))) {
            if (e->d_name[0] == '.') continue;
            snprintf(f, sizeof f, "%s/%s", p, e->d_name);
            unlink(f);
        }
        closedir(dh);
        rmdir(p);
    }
    snprintf(p, sizeof p, "%s/manifest.json", dir);
    unlink(p);
    rmdir(dir);
}

static const char *verdict(double v, double target) { return v <= target ? "ok" : "MISSED"; }

CU_BENCH(bench_bake, "bake", "paper configuration: 100^3 voxels, 256^2, 32 views + under + transmittance, 2 threads") {
    int threads = 2, repeat = 3;
    for (int i = 1; i < argc; i++) {
        int r;
        if ((r = cu_flag_int(argc, argv, &i, "--threads", 0, 256, &threads))) { if (r < 0) return 2; continue; }
        if ((r = cu_flag_int(argc, argv, &i, "--repeat", 1, 100, &repeat))) { if (r < 0) return 2; continue; }
        if (!strcmp(argv[i], "--strict")) continue;
        cu_cli_error("bench", "%s: unknown flag (bake takes --threads T, --repeat N, --strict)", argv[i]);
        return 2;
    }
    cu_bench_print_machine();
    int T = threads > 0 ? threads : cu_cpu_count();
    cu_ellipsoid ell[12];
    cu_cloud_desc cloud;
    bench_cloud(ell, &cloud);
    cu_scene scene;
    memset(&scene, 0, sizeof scene);
    cu_scene_defaults(&scene);
    scene.bake.views = 32;
    scene.bake.resolution = 256;
    scene.bake.voxels = 100;
    scene.bake.orders = 3;
    if (!(scene.bake.ray_step > 0)) scene.bake.ray_step = 0.5;
    scene.sun.direction[0] = 0.4;
    scene.sun.direction[1] = 0.8;
    scene.sun.direction[2] = 0.2;
    scene.clouds = &cloud;
    scene.cloud_count = 1;
    cu_bake_settings s = cu_scene_cloud_bake(&scene, 0);
    cu_error err = {0};

    /* generator */
    double gen = 1e9, gen_cpu = 1e9;
    cu_grid g;
    for (int k = 0; k < repeat; k++) {
        /* process CPU: on a shared machine wall time measures the neighbours too; CPU time divided by
         * the threads is what the stage would take on two free cores (if it scales) */
        double c0 = cu_process_cpu_seconds();
        double t0 = cu_wall_seconds();
        if (cu_cloud_voxelize(&cloud, s.voxels, T, &g, &err)) {
            fprintf(stderr, "%s\n", err.msg);
            return 3;
        }
        double t = cu_wall_seconds() - t0, c = cu_process_cpu_seconds() - c0;
        if (t < gen) gen = t;
        if (c < gen_cpu) gen_cpu = c;
        if (k + 1 < repeat) cu_grid_free(&g);
    }
    printf("grid %dx%dx%d (voxel %.2f m), %d threads, best of %d\n", g.nx, g.ny, g.nz, g.voxel, T, repeat);
    cu_grid_free(&g);

    /* light transport + one view */
    cu_bake_timings lt = {0}, best_lt = {0};
    double light_best = 1e9;
    cu_cloud_volume cv;
    for (int k = 0; k < repeat; k++) {
        memset(&lt, 0, sizeof lt);
        double t0 = cu_wall_seconds();
        if (cu_cloud_volume_load(&cv, &cloud, &s, &scene.sun, T, cu_app.generic_loop, &lt, &err)) {
            fprintf(stderr, "%s\n", err.msg);
            return 3;
        }
        double t = cu_wall_seconds() - t0;
        if (t < light_best) {
            light_best = t;
            best_lt = lt;
        }
        if (k + 1 < repeat) cu_cloud_volume_unload(&cv);
    }
    double view_best = 1e9, trans_best = 1e9, view_cpu = 1e9;
    uint64_t samples = 0;
    cu_bake_view v;
    cu_bake_ring_view(&cloud, cv.radius, &s, 5, &v, NULL);
    cu_bake_shadow_map sm;
    cu_bake_shadow_map_place(&cloud, cv.radius, cv.sun_world, s.resolution, &sm);
    for (int k = 0; k < repeat; k++) {
        cu_image img;
        double c0 = cu_process_cpu_seconds();
        double t0 = cu_wall_seconds();
        cu_volume_render(&cv.volume, &v.camera, cv.irradiance, T, &img, &samples, NULL);
        double t = cu_wall_seconds() - t0, c = cu_process_cpu_seconds() - c0;
        if (t < view_best) view_best = t;
        if (c < view_cpu) view_cpu = c;
        cu_image_free(&img);
        t0 = cu_wall_seconds();
        cu_volume_render_transmittance(&cv.volume, cu_v3_make(0, 0, 0), sm.right_obj, sm.up_obj, sm.dir_obj, sm.size,
                                       sm.resolution, T, &img, NULL);
        t = cu_wall_seconds() - t0;
        if (t < trans_best) trans_best = t;
        cu_image_free(&img);
    }
    cu_cloud_volume_unload(&cv);

    /* whole bake, files included */
    char dir[] = "/tmp/cumulus-bench-bake-XXXXXX";
    if (!mkdtemp(dir)) {
        fprintf(stderr, "bench bake: cannot create a temporary folder\n");
        return 3;
    }
    cu_bake_report best = {0};
    best.t.total = 1e9;
    double whole_cpu = 1e9;
    for (int k = 0; k < repeat; k++) {
        cu_bake_desc d = {.scene = &scene, .out_dir = dir, .threads = T, .generic_loop = cu_app.generic_loop};
        cu_bake_report r;
        double c0 = cu_process_cpu_seconds();
        if (cu_bake_scene(&d, &r, &err)) {
            fprintf(stderr, "%s\n", err.msg);
            remove_out(dir);
            return 3;
        }
        double c = cu_process_cpu_seconds() - c0;
        if (c < whole_cpu) whole_cpu = c;
        if (r.t.total < best.t.total) best = r;
    }
    remove_out(dir);

    double whole_compute = best.t.total - best.t.io;
    printf("stage                      wall s     target    paper (K6-II 400 MHz)\n");
    printf("generator (12 ellipsoids)  %8.4f   %8.3f %-6s  %5.0f s (18 s per ellipsoid); CPU %.4f s\n", gen, 0.020,
           verdict(gen, 0.020), 18.0 * 12, gen_cpu);
    printf("reference pattern          %8.4f                    %5.0f s per image\n", best_lt.pattern, 32.0);
    printf("absorption                 %8.4f                    %5.0f s per image\n", best_lt.absorption, 44.0);
    printf("scattering                 %8.4f                    %5.0f s per image\n", best_lt.scattering, 328.0);
    printf("light transport, all       %8.4f                    (once per cloud)\n", light_best - gen);
    printf("one view 256^2             %8.4f   %8.3f %-6s  %5.0f s per image (%.3g samples, %.3g samples/s)\n",
           view_best, 0.020, verdict(view_best, 0.020), 334.0, (double)samples,
           view_best > 0 ? (double)samples / view_best : 0.0);
    printf("  CPU time / %d threads    %8.4f   %8.3f %-6s  (%.1f ns of CPU per sample)\n", T, view_cpu / T, 0.020,
           verdict(view_cpu / T, 0.020), samples ? view_cpu / (double)samples * 1e9 : 0.0);
    printf("transmittance map 256^2    %8.4f\n", trans_best);
    printf("whole bake, 34 images      %8.4f   %8.3f %-6s  %5.0f s (34 x 738 s)\n", best.t.total, 0.5,
           verdict(best.t.total, 0.5), 34 * 738.0);
    printf("  of which ray casting     %8.4f   (%.3g samples, %.3g samples/s)\n", best.t.raycast, (double)best.t.samples,
           best.t.raycast > 0 ? (double)best.t.samples / best.t.raycast : 0.0);
    printf("  of which PNG output      %8.4f\n", best.t.io);
    printf("  without file output      %8.4f   %8.3f %-6s\n", whole_compute, 0.5, verdict(whole_compute, 0.5));
    printf("  CPU time / %d threads    %8.4f   %8.3f %-6s  (whole bake, files included)\n", T, whole_cpu / T, 0.5,
           verdict(whole_cpu / T, 0.5));
    bool missed = gen > 0.020 || view_best > 0.020 || best.t.total > 0.5;
    if (missed) printf("some targets were missed (shared machine: timings are noisy)\n");
    return strict && missed ? 1 : 0;
}
