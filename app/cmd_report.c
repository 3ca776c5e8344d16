/* cmd_report.c — `cumulus report [SCENE] --out DIR [--quick]` (docs/contract.md §6): the sweeps of
 * error against run time (systems/report/report.h). SCENE defaults to the embedded scene ("default"
 * or "-" name it too); one cloud is measured (--cloud I, default 0). After the run, every CSV is
 * checked for shape and the plots for existence, so `--quick` in ctest fails when they are not.
 */
#include <stdio.h>
#include <string.h>

#include "app/cli.h"
#include "core/util.h"
#include "report/report.h"
#include "scene/scene.h"

CU_COMMAND(cmd_report, "report", "[SCENE] --out DIR [--quick] [--cloud I] [--resolution PX] [--spp N] [--ref-voxels N] [--threads T] [--seed S] [--no-progress]",
           "error-against-run-time sweeps: CSV, SVG plots, index.html") {
    const char *path = NULL, *out = NULL;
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
