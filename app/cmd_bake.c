/* cmd_bake.c — `cumulus bake SCENE --out DIR [...]` (SPEC §6): the paper's pre-processing step
 * (§6.1) for every cloud of a scene, with its timings beside the paper's Table 1 (§7.1).
 *
 * Plain output compares each stage with the paper's K6-II figures; --json prints the stage
 * seconds in the SPEC §6 shape for scripts. The progress bar goes to stderr and only when stderr
 * is a terminal, so logs and pipes stay clean.
 */
#include <stdio.h>
#include <string.h>
#include <unistd.h>

#include "app/cli.h"
#include "cloud_bake/bake.h"
#include "scene/scene.h"

static void progress_bar(void *user, int done, int total) {
    (void)user;
    int width = 40, filled = total > 0 ? done * width / total : width;
    fprintf(stderr, "\r[");
    for (int i = 0; i < width; i++) fputc(i < filled ? '#' : ' ', stderr);
    fprintf(stderr, "] %d/%d images", done, total);
    if (done >= total) fputc('\n', stderr);
    fflush(stderr);
}

/* The paper's Table 1 (AMD K6-II 400 MHz, 100³ voxels, 256² pixels), seconds per image, and its
 * generator figure of 18 s per ellipsoid. */
static void print_table(const cu_bake_report *r) {
    const cu_bake_timings *t = &r->t;
    int imgs = t->images > 0 ? t->images : 1;
    printf("stage               this run (s)   per image (s)   paper per image (s)\n");
    printf("generator           %12.4f   %13s   %8.0f per ellipsoid (here %.4f s per ellipsoid, %d)\n", t->generator, "-",
           18.0, t->ellipsoids ? t->generator / t->ellipsoids : 0.0, t->ellipsoids);
    printf("reference pattern   %12.4f   %13.5f   %8.0f\n", t->pattern, t->pattern / imgs, 32.0);
    printf("absorption          %12.4f   %13.5f   %8.0f\n", t->absorption, t->absorption / imgs, 44.0);
    printf("scattering          %12.4f   %13.5f   %8.0f\n", t->scattering, t->scattering / imgs, 328.0);
    printf("ray casting         %12.4f   %13.5f   %8.0f\n", t->raycast, t->raycast / imgs, 334.0);
    printf("file output         %12.4f   %13.5f   %8s\n", t->io, t->io / imgs, "-");
    double per = (t->pattern + t->absorption + t->scattering + t->raycast) / imgs;
    printf("total               %12.4f   %13.5f   %8.0f   (%.0fx faster per image)\n", t->total, per, 738.0,
           per > 0 ? 738.0 / per : 0.0);
    printf("(light transport runs once per cloud and is shared by its %d images; \"per image\" divides by them)\n",
           imgs);
    printf("images %d (%d cast), clouds %d, threads %d, cache hits %d misses %d, %.3g ray samples\n", r->images,
           t->images, r->clouds, r->threads, r->cache_hits, r->cache_misses, (double)t->samples);
}

static void print_json(const cu_bake_report *r) {
    const cu_bake_timings *t = &r->t;
    printf("{\"stages\": {\"generator\": %.6f, \"pattern\": %.6f, \"absorption\": %.6f, \"scattering\": %.6f, "
           "\"raycast\": %.6f, \"io\": %.6f, \"total\": %.6f}, \"images\": %d, \"images_cast\": %d, \"threads\": %d, "
           "\"clouds\": %d, \"ellipsoids\": %d, \"samples\": %llu, \"cache\": {\"hits\": %d, \"misses\": %d}}\n",
           t->generator, t->pattern, t->absorption, t->scattering, t->raycast, t->io, t->total, r->images, t->images,
           r->threads, r->clouds, t->ellipsoids, (unsigned long long)t->samples, r->cache_hits, r->cache_misses);
}

CU_COMMAND(cmd_bake, "bake",
           "SCENE --out DIR [--views N] [--resolution PX] [--voxels N] [--orders M] [--threads T]\n"
           "       [--cache DIR] [--float] [--json]\n"
           "  SCENE may be '-' or 'default' for the embedded default scene; --threads 0 = all cores",
           "bake every cloud's views, under view and sun transmittance map (writes DIR/manifest.json)") {
    const char *scene_path = NULL, *out = NULL, *cache = NULL;
    int views = 0, resolution = 0, voxels = 0, orders = 0, threads = 0;
    bool flt = false, json = false;
    int r;
    for (int i = 1; i < argc; i++) {
        if ((r = cu_flag_str(argc, argv, &i, "--out", &out))) { if (r < 0) return 2; continue; }
        if ((r = cu_flag_str(argc, argv, &i, "--cache", &cache))) { if (r < 0) return 2; continue; }
        if ((r = cu_flag_int(argc, argv, &i, "--views", 1, CU_MAX_VIEWS, &views))) { if (r < 0) return 2; continue; }
        if ((r = cu_flag_int(argc, argv, &i, "--resolution", 1, CU_MAX_RESOLUTION, &resolution))) { if (r < 0) return 2; continue; }
        if ((r = cu_flag_int(argc, argv, &i, "--voxels", 1, CU_MAX_VOXELS, &voxels))) { if (r < 0) return 2; continue; }
        if ((r = cu_flag_int(argc, argv, &i, "--orders", 1, 16, &orders))) { if (r < 0) return 2; continue; }
        if ((r = cu_flag_int(argc, argv, &i, "--threads", 0, 256, &threads))) { if (r < 0) return 2; continue; }
        if ((r = cu_flag_bool(argv, &i, "--float", &flt))) continue;
        if ((r = cu_flag_bool(argv, &i, "--json", &json))) continue;
        if (argv[i][0] == '-' && argv[i][1] != 0) {
            cu_cli_error("bake", "%s: unknown flag", argv[i]);
            return 2;
        }
        if (scene_path) {
            cu_cli_error("bake", "%s: only one scene may be given", argv[i]);
            return 2;
        }
        scene_path = argv[i];
    }
    if (!scene_path) {
        cu_cli_error("bake", "SCENE: missing (a scene file, or 'default')");
        return 2;
    }
    if (!out || !*out) {
        cu_cli_error("bake", "--out: missing (the folder to write)");
        return 2;
    }
    if (cache && !*cache) {
        cu_cli_error("bake", "--cache: empty folder name");
        return 2;
    }
    cu_scene scene;
    cu_error err = {0};
    cu_status st;
    if (!strcmp(scene_path, "-") || !strcmp(scene_path, "default")) st = cu_scene_load_default(&scene, &err);
    else st = cu_scene_load_file(&scene, scene_path, &err);
    if (st) {
        fprintf(stderr, "%s\n", err.msg);
        return st;
    }
    cu_bake_desc d = {.scene = &scene,
                      .out_dir = out,
                      .cache_dir = cache,
                      .write_float = flt,
                      .threads = threads,
                      .views = views,
                      .resolution = resolution,
                      .voxels = voxels,
                      .orders = orders,
                      .progress = isatty(2) ? progress_bar : NULL};
    cu_bake_report rep;
    st = cu_bake_scene(&d, &rep, &err);
    cu_scene_free(&scene);
    if (st) {
        cu_cli_error("bake", "%s", err.msg);
        return st;
    }
    if (json) print_json(&rep);
    else print_table(&rep);
    return 0;
}
