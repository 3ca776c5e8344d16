/* cmd_report.c — `cumulus report [SCENE] --out DIR [--quick]` (docs/contract.md §6): the sweeps of
 * error against run time (systems/report/report.h). SCENE defaults to the embedded scene ("default"
 * or "-" name it too); one cloud is measured (--cloud I, default 0). After the run, every CSV is
 * checked for shape and the plots for existence, so `--quick` in ctest fails when they are not.
 * `--sun-lag` writes the error of views lit for a lagging sun (docs/time_of_day.md §3) to sun_lag.md.
 * `--light-sweep` runs the light-model sweep instead (docs/accuracy.md "Light models"): SCENE's
 * cloud I and sun, and the single cloud of --single-scene (default assets/scenes/single_cloud.json).
 */
#include <stdio.h>
#include <string.h>

#include <stdlib.h>

#include "app/bench.h"
#include "app/cli.h"
#include "core/util.h"
#include "report/report.h"
#include "scene/scene.h"

/* The light-model sweep: its own flags were checked by the caller; prints the per-model figures. */
static int light_sweep(const cu_scene *s, int cloud, const char *single_path, const cu_report_light_desc *base) {
    cu_scene single;
    cu_error err = {0};
    char def[1100];
    if (!single_path) {
        cu_path_join(def, sizeof def, cu_assets_dir(cu_app.assets_dir), "scenes/single_cloud.json");
        single_path = def;
    }
    cu_status st = cu_scene_load_file(&single, single_path, &err);
    if (st) {
        cu_cli_error("report", "--single-scene: %s", err.msg);
        return st;
    }
    if (single.cloud_count < 1) {
        cu_cli_error("report", "--single-scene: %s: the scene has no cloud", single_path);
        cu_scene_free(&single);
        return CU_EXIT_INPUT;
    }
    cu_report_light_desc d = *base;
    d.scene_cloud = &s->clouds[cloud];
    d.scene_clouds = s->clouds;
    d.scene_cloud_count = s->cloud_count;
    d.single_cloud = &single.clouds[0];
    d.sun = &s->sun;
    cu_report_light_result res;
    double t0 = cu_wall_seconds();
    st = cu_report_light_run(&d, &res, &err);
    cu_scene_free(&single);
    if (st) {
        cu_cli_error("report", "%s", err.msg);
        return st;
    }
    /* self-check: the CSV is well formed and holds every row */
    static const char *const cols[] = {"ref_mean", "bake_mean", "ratio", "abslog", "block_rmse", "net_rmse", "met", "bake_s"};
    char f[1100];
    cu_path_join(f, sizeof f, d.out_dir, "light_sweep.csv");
    st = cu_report_csv_check(f, res.nrows, cols, 8, &err);
    if (st) cu_cli_error("report", "check: %s", err.msg);
    for (int m = 0; m < res.nmodels && !st; m++) {
        double ml = 0;
        int n = 0;
        for (int i = 0; i < res.nrows; i++)
            if (!strcmp(res.rows[i].model, res.models[m])) ml += res.rows[i].abslog, n++;
        printf("light sweep: %-8s mean |log| %.3f, %d/%d views within both targets%s\n", res.models[m], n ? ml / n : 0.0, res.met[m], n,
               res.front[m] ? " (Pareto front)" : "");
    }
    if (!st) printf("report: %s/light_sweep.md (%.1f s)\n", d.out_dir, cu_wall_seconds() - t0);
    cu_report_light_result_free(&res);
    return st;
}

/* --sun-lag: the table of `cumulus bench day --error-table` for this scene, to OUT/sun_lag.md (the
 * relight angle of docs/time_of_day.md §3 is chosen from it) and to stdout. */
static int sun_lag_table(const cu_scene *s, const char *out) {
    char *buf = NULL;
    size_t len = 0;
    FILE *f = open_memstream(&buf, &len);
    if (!f) {
        cu_cli_error("report", "--sun-lag: out of memory");
        return CU_EXIT_IO;
    }
    fprintf(f, "# The error of a lagging sun\n\n`cumulus report --sun-lag` (docs/time_of_day.md §3)\n\n");
    int rc = cu_day_lag_table(s, f);
    fclose(f);
    if (rc) {
        fputs(buf ? buf : "", stderr);
        free(buf);
        cu_cli_error("report", "--sun-lag: a cloud could not be lit");
        return CU_EXIT_IO;
    }
    char path[1100];
    cu_path_join(path, sizeof path, out, "sun_lag.md");
    cu_error err = {0};
    cu_status st = cu_mkdirs(out, &err);
    if (!st) st = cu_write_file_atomic(path, buf, len, &err);
    fputs(buf, stdout);
    free(buf);
    if (st) {
        cu_cli_error("report", "%s", err.msg);
        return st;
    }
    printf("report: %s\n", path);
    return 0;
}

CU_COMMAND(cmd_report, "report", "[SCENE] --out DIR [--quick] [--cloud I] [--resolution PX] [--spp N] [--ref-voxels N] [--threads T] [--seed S] [--no-progress] "
           "| --light-sweep [--models LIST] [--cases LIST] [--views LIST] [--single-scene FILE] [--bake-resolution PX] [--ref-cache DIR] "
           "| --sun-lag",
           "error-against-run-time sweeps: CSV, SVG plots, index.html; --light-sweep: light models vs the path tracer; "
           "--sun-lag: the error of views lit for a lagging sun") {
    const char *path = NULL, *out = NULL, *light_only = NULL, *single_path = NULL;
    bool light = false, sun_lag = false;
    cu_report_light_desc ld = {.progress = true};
    cu_report_desc d = {.progress = true, .seed = 1, .generic_loop = cu_app.generic_loop};
    int seed = 1;
    for (int i = 1; i < argc; i++) {
        int r;
        bool b;
        if ((r = cu_flag_str(argc, argv, &i, "--out", &out))) { if (r < 0) return CU_EXIT_INPUT; continue; }
        if ((r = cu_flag_int(argc, argv, &i, "--cloud", 0, CU_MAX_CLOUDS, &d.cloud))) { if (r < 0) return CU_EXIT_INPUT; continue; }
        if ((r = cu_flag_int(argc, argv, &i, "--resolution", 8, 1024, &d.resolution))) { if (r < 0) return CU_EXIT_INPUT; continue; }
        if ((r = cu_flag_int(argc, argv, &i, "--spp", 1, 1 << 20, &d.ref_spp))) { if (r < 0) return CU_EXIT_INPUT; continue; }
        if ((r = cu_flag_int(argc, argv, &i, "--ref-voxels", 4, CU_MAX_VOXELS, &d.ref_voxels))) { if (r < 0) return CU_EXIT_INPUT; continue; }
        if ((r = cu_flag_int(argc, argv, &i, "--threads", 0, 1024, &d.threads))) { if (r < 0) return CU_EXIT_INPUT; continue; }
        if ((r = cu_flag_int(argc, argv, &i, "--seed", 1, 1 << 30, &seed))) { if (r < 0) return CU_EXIT_INPUT; continue; }
        if (cu_flag_bool(argv, &i, "--quick", &b)) { d.quick = true; continue; }
        if (cu_flag_bool(argv, &i, "--light-sweep", &b)) { light = true; continue; }
        if (cu_flag_bool(argv, &i, "--sun-lag", &b)) { sun_lag = true; continue; }
        const char *flag = argv[i];
        if ((r = cu_flag_str(argc, argv, &i, "--models", &ld.models)) || (r = cu_flag_str(argc, argv, &i, "--cases", &ld.cases)) ||
            (r = cu_flag_str(argc, argv, &i, "--views", &ld.views)) ||
            (r = cu_flag_str(argc, argv, &i, "--single-scene", &single_path)) ||
            (r = cu_flag_str(argc, argv, &i, "--ref-cache", &ld.ref_cache)) ||
            (r = cu_flag_int(argc, argv, &i, "--bake-resolution", 8, 4096, &ld.bake_resolution))) {
            if (r < 0) return CU_EXIT_INPUT;
            light_only = flag;
            continue;
        }
        if (cu_flag_bool(argv, &i, "--no-progress", &b)) { d.progress = false; continue; }
        if (argv[i][0] == '-' && argv[i][1]) {
            cu_cli_error("report", "%s: unknown flag", argv[i]);
            return CU_EXIT_INPUT;
        }
        if (path) {
            cu_cli_error("report", "%s: only one scene may be given", argv[i]);
            return CU_EXIT_INPUT;
        }
        path = argv[i];
    }
    if (!out) {
        cu_cli_error("report", "--out: missing (the output folder)");
        return CU_EXIT_INPUT;
    }
    if (light && sun_lag) {
        cu_cli_error("report", "--sun-lag: not with --light-sweep (one at a time)");
        return CU_EXIT_INPUT;
    }
    if (light_only && !light) {
        cu_cli_error("report", "%s: only with --light-sweep", light_only);
        return CU_EXIT_INPUT;
    }
    if (cu_cli_check_out("report", "--out", out, CU_OUT_FOLDER)) return CU_EXIT_INPUT;
    d.seed = (unsigned long long)seed;
    cu_scene s;
    cu_error err = {0};
    cu_status st = (!path || !strcmp(path, "-") || !strcmp(path, "default")) ? cu_scene_load_default(&s, &err)
                                                                             : cu_scene_load_file(&s, path, &err);
    if (st) {
        fprintf(stderr, "%s\n", err.msg);
        return st;
    }
    if (d.cloud >= s.cloud_count) {
        cu_cli_error("report", "--cloud: %d: the scene has %d clouds", d.cloud, s.cloud_count);
        cu_scene_free(&s);
        return CU_EXIT_INPUT;
    }
    if (sun_lag) {
        int rc = sun_lag_table(&s, out);
        cu_scene_free(&s);
        return rc;
    }
    if (light) {
        ld.out_dir = out;
        ld.quick = d.quick;
        ld.width = d.resolution;
        ld.ref_spp = d.ref_spp;
        ld.ref_voxels = d.ref_voxels;
        ld.threads = d.threads;
        ld.progress = d.progress;
        ld.seed = (unsigned long long)seed;
        ld.generic_loop = cu_app.generic_loop;
        int rc = light_sweep(&s, d.cloud, single_path, &ld);
        cu_scene_free(&s);
        return rc;
    }
    d.scene = &s;
    d.out_dir = out;
    double t0 = cu_wall_seconds();
    st = cu_report_run(&d, &err);
    if (st) {
        cu_cli_error("report", "%s", err.msg);
        cu_scene_free(&s);
        return st;
    }
    /* self-check: CSVs well formed, plots present */
    static const char *const cols[] = {"rel_rmse", "rmse_alpha", "ssim", "bake_s", "mem_bytes"};
    static const char *const tau_cols[] = {"tau", "ref_mean", "bake_mean", "ref_share", "bake_share"};
    for (int i = 0; cu_report_sweeps[i] && !st; i++) {
        char f[1100], name[64];
        snprintf(name, sizeof name, "%s.csv", cu_report_sweeps[i]);
        cu_path_join(f, sizeof f, out, name);
        bool tau = !strcmp(cu_report_sweeps[i], "orders_tau");
        st = cu_report_csv_check(f, 2, tau ? tau_cols : cols, 5, &err);
        if (!tau && !st) {
            snprintf(name, sizeof name, "%s.svg", cu_report_sweeps[i]);
            cu_path_join(f, sizeof f, out, name);
            if (!cu_file_exists(f)) {
                cu_error_set(&err, CU_EXIT_CHECK, "%s: missing", f);
                st = CU_EXIT_CHECK;
            }
        }
    }
    if (st) cu_cli_error("report", "check: %s", err.msg);
    else printf("report: %s/index.html (%.1f s)\n", out, cu_wall_seconds() - t0);
    cu_scene_free(&s);
    return st;
}
