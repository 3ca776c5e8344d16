/* cmd_bake.c — `cumulus bake SCENE --out DIR [...]` (docs/contract.md §6): the paper's pre-processing step
 * (§6.1) for every cloud of a scene, with its timings beside the paper's Table 1 (§7.1).
 *
 * Plain output compares each stage with the paper's K6-II figures; --json prints the stage
 * seconds in the docs/contract.md §6.6 shape for scripts. The progress bar goes to stderr and only when stderr
 * is a terminal, so logs and pipes stay clean.
 */
#include <dirent.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "app/cli.h"
#include "cloud_bake/bake.h"
#include "cloud_model/cloud_model.h"
#include "core/util.h"
#include "plan/bake_plan.h"
#include "playthrough/play_plan.h"
#include "playthrough/script.h"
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
    printf("products: %d ring views, %d under views, %d transmittance maps\n", r->ring_views, r->under_views,
           r->transmittance_maps);
}

static void print_json(const cu_bake_report *r) {
    const cu_bake_timings *t = &r->t;
    printf("{\"stages\": {\"generator\": %.6f, \"pattern\": %.6f, \"absorption\": %.6f, \"scattering\": %.6f, "
           "\"raycast\": %.6f, \"io\": %.6f, \"total\": %.6f}, \"images\": %d, \"images_cast\": %d, \"threads\": %d, "
           "\"clouds\": %d, \"ellipsoids\": %d, \"samples\": %llu, \"cache\": {\"hits\": %d, \"misses\": %d}, "
           "\"products\": {\"ring_views\": %d, \"under_views\": %d, \"transmittance_maps\": %d}}\n",
           t->generator, t->pattern, t->absorption, t->scattering, t->raycast, t->io, t->total, r->images, t->images,
           r->threads, r->clouds, t->ellipsoids, (unsigned long long)t->samples, r->cache_hits, r->cache_misses,
           r->ring_views, r->under_views, r->transmittance_maps);
}

/* The bake following the plan (the default; --script S: the plan's inputs from the script's camera
 * path, as `cumulus plan`). */
static cu_status bake_planned(const cu_bake_desc *d, const char *script_path, cu_bake_report *rep, cu_error *err) {
    cu_plan_inputs in = {0};
    cu_play_script sc;
    cu_play_plan_paths buf = {0};
    cu_status st = 0;
    if (script_path) {
        cu_path_policy paths = cu_app_paths();
        if ((st = cu_play_script_load_file(&sc, script_path, &paths, err))) return st;
        if ((st = cu_play_plan_inputs(&sc, d->scene, script_path, &buf, &in, err))) goto done;
    }
    cu_plan p;
    st = cu_bake_scene_planned(d, &in, &p, rep, err);
    if (!st) {
        CU_INFO("BAKE", "following the plan: %d ring views, %d under views, %d transmittance maps (everything: %d images)",
                rep->ring_views, rep->under_views, rep->transmittance_maps, p.everything.images);
    }
    cu_plan_free(&p);
done:
    cu_play_plan_paths_free(&buf);
    if (script_path) cu_play_script_free(&sc);
    return st;
}

/* --memory-limit: the memory a bake needs is estimated before anything is allocated and
 * the bake is refused (exit 2) past the budget; without the flag the budget is the machine's
 * physical memory. Added by the "fuzz" engineer (tests/unit/test_limits.c); the estimate belongs
 * with the bake (a cu_bake_memory_estimate in bake.h) once the bake owns it. */
static bool parse_bytes(const char *v, double *out) {
    char *end;
    double x = strtod(v, &end);
    if (end == v || !(x > 0) || x > 1e18) return false;
    double m = 1;
    switch (*end) {
    case 'k': case 'K': m = 1024.0; end++; break;
    case 'm': case 'M': m = 1024.0 * 1024.0; end++; break;
    case 'g': case 'G': m = 1024.0 * 1024.0 * 1024.0; end++; break;
    case 't': case 'T': m = 1024.0 * 1024.0 * 1024.0 * 1024.0; end++; break;
    default: break;
    }
    if (*end == 'i' && m > 1) end++;
    if (*end == 'B' || *end == 'b') end++;
    if (*end) return false;
    *out = x * m;
    return true;
}

/* "12.3 MiB", "512 KiB": sizes in messages. */
static void fmt_size(double b, char *buf, size_t cap) {
    if (b >= 1073741824.0) snprintf(buf, cap, "%.1f GiB", b / 1073741824.0);
    else if (b >= 1048576.0) snprintf(buf, cap, "%.1f MiB", b / 1048576.0);
    else snprintf(buf, cap, "%.0f KiB", b / 1024.0);
}

/* Peak bytes of baking cloud i (clouds are baked one after another): the density grid and the
 * light fields on it (density, direct, multiple scattering, the scattering source, byte-sized
 * occupancy: about 5 float grids) plus the images a batch holds (up to max(16, 8 x threads) float
 * RGBA images before they are written, and an 8-bit copy per thread while encoding). */
static double bake_bytes_needed(const cu_bake_desc *d, int i, int threads) {
    cu_bake_settings s = cu_bake_settings_for(d, i);
    double grid = (double)cu_cloud_grid_bytes(&d->scene->clouds[i], s.voxels);
    double px = (double)s.resolution * (double)s.resolution;
    int images = s.views + 2, batch = 8 * threads < 16 ? 16 : 8 * threads;
    if (images > batch) images = batch;
    return 5.0 * grid + (double)images * px * 16.0 + (double)threads * px * 8.0;
}

/* A bake refused after it started (a cloud's settings are checked as it comes up) must
 * not leave empty folders behind. Removes the empty cloud_* folders of out, then each level of out
 * that did not exist before the bake (created_from: the first such level, NULL: none), deepest
 * first. rmdir removes empty folders only, so finished views of earlier clouds are kept. */
static void remove_empty_folders(const char *out, const char *created_from) {
    DIR *d = opendir(out);
    struct dirent *de;
    while (d && (de = readdir(d))) {
        if (strncmp(de->d_name, "cloud_", 6) != 0) continue;
        char p[4200];
        snprintf(p, sizeof p, "%s/%s", out, de->d_name);
        rmdir(p);
    }
    if (d) closedir(d);
    if (!created_from) return;
    char p[4096];
    snprintf(p, sizeof p, "%s", out);
    size_t stop = strlen(created_from);
    for (;;) {
        size_t l = strlen(p);
        while (l > 1 && p[l - 1] == '/') p[--l] = 0;
        if (l < stop || rmdir(p) != 0) return;
        char *slash = strrchr(p, '/');
        if (!slash || l == stop) return;
        *slash = 0;
    }
}

/* The first level of path that does not exist yet ("" when all do) into first[cap]. */
static void first_missing_level(const char *path, char *first, size_t cap) {
    first[0] = 0;
    char p[4096];
    snprintf(p, sizeof p, "%s", path);
    struct stat st;
    while (p[0] && stat(p, &st) != 0) {
        snprintf(first, cap, "%s", p);
        char *slash = strrchr(p, '/');
        if (!slash) break;
        *slash = 0;
    }
}

CU_COMMAND(cmd_bake, "bake",
           "SCENE --out DIR [--views N] [--resolution PX] [--voxels N] [--orders M] [--threads T]\n"
           "       [--cache DIR] [--float] [--json] [--no-plan | [--plan] [--script SCRIPT]] [--memory-limit SIZE]\n"
           "  SCENE may be '-' or 'default' for the embedded default scene; --threads 0 = all cores;\n"
           "  bakes only what `cumulus plan` keeps (the default; --plan is accepted and changes nothing;\n"
           "  --script: the plan's camera is the script's path); --no-plan bakes every product of every cloud;\n"
           "  --memory-limit: refuse a bake estimated to need more (bytes, or N with K, M, G, T; default:\n"
           "  the physical memory)",
           "bake what the plan keeps of every cloud's views, under view and sun map (writes DIR/manifest.json)") {
    const char *scene_path = NULL, *out = NULL, *cache = NULL, *script_path = NULL, *mem_limit = NULL;
    int views = 0, resolution = 0, voxels = 0, orders = 0, threads = 0;
    bool flt = false, json = false, plan = false, no_plan = false;
    int r;
    for (int i = 1; i < argc; i++) {
        if ((r = cu_flag_str(argc, argv, &i, "--out", &out))) { if (r < 0) return 2; continue; }
        if ((r = cu_flag_str(argc, argv, &i, "--cache", &cache))) { if (r < 0) return 2; continue; }
        if ((r = cu_flag_str(argc, argv, &i, "--memory-limit", &mem_limit))) { if (r < 0) return 2; continue; }
        if ((r = cu_flag_int(argc, argv, &i, "--views", 1, CU_MAX_VIEWS, &views))) { if (r < 0) return 2; continue; }
        if ((r = cu_flag_int(argc, argv, &i, "--resolution", 1, CU_MAX_RESOLUTION, &resolution))) { if (r < 0) return 2; continue; }
        if ((r = cu_flag_int(argc, argv, &i, "--voxels", 1, CU_MAX_VOXELS, &voxels))) { if (r < 0) return 2; continue; }
        if ((r = cu_flag_int(argc, argv, &i, "--orders", 1, 64, &orders))) { if (r < 0) return 2; continue; }
        if ((r = cu_flag_int(argc, argv, &i, "--threads", 0, 256, &threads))) { if (r < 0) return 2; continue; }
        if ((r = cu_flag_bool(argv, &i, "--float", &flt))) continue;
        if ((r = cu_flag_bool(argv, &i, "--json", &json))) continue;
        if ((r = cu_flag_bool(argv, &i, "--plan", &plan))) continue; /* the default now */
        if ((r = cu_flag_bool(argv, &i, "--no-plan", &no_plan))) continue;
        if ((r = cu_flag_str(argc, argv, &i, "--script", &script_path))) { if (r < 0) return 2; continue; }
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
    if (cu_cli_check_out("bake", "--out", out, CU_OUT_FOLDER)) return 2;
    if (plan && no_plan) {
        cu_cli_error("bake", "--no-plan: not with --plan (following the plan is the default; --no-plan bakes everything)");
        return 2;
    }
    if (script_path && no_plan) {
        cu_cli_error("bake", "--script: not with --no-plan (the script's camera path feeds the plan)");
        return 2;
    }
    if (cache && !*cache) {
        cu_cli_error("bake", "--cache: empty folder name");
        return 2;
    }
    double budget = (double)sysconf(_SC_PHYS_PAGES) * (double)sysconf(_SC_PAGESIZE);
    if (mem_limit && !parse_bytes(mem_limit, &budget)) {
        cu_cli_error("bake", "--memory-limit: '%s' is not a size (bytes, or a number with K, M, G or T)", mem_limit);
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
                      .progress = isatty(2) ? progress_bar : NULL,
                      .generic_loop = cu_app.generic_loop};
    int nthreads = threads > 0 ? threads : cu_cpu_count();
    for (int c = 0; c < scene.cloud_count && budget > 0; c++) {
        double need = bake_bytes_needed(&d, c, nthreads);
        if (need > budget) {
            cu_bake_settings bs = cu_bake_settings_for(&d, c);
            char need_s[32], budget_s[32];
            fmt_size(need, need_s, sizeof need_s);
            fmt_size(budget, budget_s, sizeof budget_s);
            cu_cli_error("bake", "--memory-limit: cloud '%s' needs about %s (%d voxels per side, %d views of %d px, "
                         "%d threads), more than the budget of %s", scene.clouds[c].name, need_s, bs.voxels, bs.views,
                         bs.resolution, nthreads, budget_s);
            cu_scene_free(&scene);
            return 2;
        }
    }
    cu_bake_report rep;
    char created[4096];
    first_missing_level(out, created, sizeof created);
    if (!no_plan) st = bake_planned(&d, script_path, &rep, &err); /* the plan is the default */
    else st = cu_bake_scene(&d, &rep, &err);
    cu_scene_free(&scene);
    if (st) {
        cu_cli_error("bake", "%s", err.msg);
        remove_empty_folders(out, created[0] ? created : NULL);
        return st;
    }
    if (json) print_json(&rep);
    else print_table(&rep);
    return 0;
}
