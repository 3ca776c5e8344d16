/* cmd_plan.c — `cumulus plan SCENE [--script SCRIPT] [--json]` (docs/contract.md §6): what will be
 * baked and scheduled for a scene, what is left out and why, the estimated time and memory and
 * the saving against baking everything. The decisions are cu_plan_make's (systems/plan).
 *
 * SCENE may be left out with --script: the script's own scene is planned.
 * --script: the allowed camera is the script's path (every frame at its fixed step), its frame
 * size and fov; steps that edit the scene keep what they touch in full. --size WxH and --fov set
 * the frame of an unscripted plan; --exact keeps every resolution (only the prunings that leave
 * frames identical); --max-height the top of an unbounded camera; --calibrate
 * measures the per-sample costs on this machine with a small bake first, --calibrate-scene with a
 * bake of SCENE itself (into --calibrate-dir DIR, default ./cumulus-plan-calibration). --bake DIR
 * then bakes what the plan keeps (cu_bake_scene_planned: the same inputs, so the same plan; per
 * cloud its products, resolutions and sharing) and prints the measured time next to the estimate.
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "app/cli.h"
#include "cloud_bake/bake.h"
#include "plan/bake_plan.h"
#include "core/util.h"
#include "plan/plan.h"
#include "playthrough/play_plan.h"
#include "playthrough/script.h"
#include "scene/scene.h"

CU_COMMAND(cmd_plan, "plan",
           "[SCENE] [--script SCRIPT] [--json] [--exact] [--size WxH] [--fov DEG] [--max-height M] [--calibrate|--calibrate-scene] [--calibrate-dir DIR] [--bake DIR]",
           "print what a scene needs baked and scheduled, what is left out and why, and the estimated saving") {
    const char *path = NULL, *script_path = NULL, *cal_dir = NULL, *bake_dir = NULL;
    bool json = false, calibrate = false, calibrate_scene = false, exact = false;
    int w = 0, h = 0;
    double fov = 0, max_height = 0;
    for (int i = 1; i < argc; i++) {
        int r;
        if ((r = cu_flag_str(argc, argv, &i, "--script", &script_path))) {
            if (r < 0) return CU_EXIT_INPUT;
            continue;
        }
        if ((r = cu_flag_str(argc, argv, &i, "--bake", &bake_dir))) {
            if (r < 0) return CU_EXIT_INPUT;
            continue;
        }
        if ((r = cu_flag_str(argc, argv, &i, "--calibrate-dir", &cal_dir))) {
            if (r < 0) return CU_EXIT_INPUT;
            continue;
        }
        if ((r = cu_flag_size(argc, argv, &i, "--size", &w, &h))) {
            if (r < 0) return CU_EXIT_INPUT;
            continue;
        }
        if ((r = cu_flag_double(argc, argv, &i, "--fov", 0.01, 179, &fov))) {
            if (r < 0) return CU_EXIT_INPUT;
            continue;
        }
        if ((r = cu_flag_double(argc, argv, &i, "--max-height", 1, 1e7, &max_height))) {
            if (r < 0) return CU_EXIT_INPUT;
            continue;
        }
        if (cu_flag_bool(argv, &i, "--json", &json)) continue;
        if (cu_flag_bool(argv, &i, "--calibrate", &calibrate)) continue;
        if (cu_flag_bool(argv, &i, "--exact", &exact)) continue;
        if (cu_flag_bool(argv, &i, "--calibrate-scene", &calibrate_scene)) {
            calibrate = true;
            continue;
        }
        if (argv[i][0] == '-' && argv[i][1]) {
            cu_cli_error("plan", "%s: unknown flag", argv[i]);
            return CU_EXIT_INPUT;
        }
        if (path) {
            cu_cli_error("plan", "%s: only one scene may be given", argv[i]);
            return CU_EXIT_INPUT;
        }
        path = argv[i];
    }
    if (!path && !script_path) {
        cu_cli_error("plan", "SCENE: missing (a scene file, or 'default'; or --script SCRIPT for the script's scene)");
        return CU_EXIT_INPUT;
    }
    cu_scene s;
    cu_error err = {0};
    cu_status st = 0;
    cu_play_script sc;
    bool have_script = false;
    if (script_path) {
        cu_path_policy paths = cu_app_paths();
        st = cu_play_script_load_file(&sc, script_path, &paths, &err);
        if (st) {
            fprintf(stderr, "%s\n", err.msg);
            return st;
        }
        have_script = true;
    }
    if (path) st = (!strcmp(path, "-") || !strcmp(path, "default")) ? cu_scene_load_default(&s, &err)
                                                                    : cu_scene_load_file(&s, path, &err);
    else st = cu_play_script_load_scene(&sc, &s, &err);
    if (st) {
        fprintf(stderr, "%s\n", err.msg);
        if (have_script) cu_play_script_free(&sc);
        return st;
    }

    cu_plan_inputs in = {.width = w, .height = h, .fov = fov, .max_height = max_height, .exact = exact};
    cu_play_plan_paths buf = {0};
    if (have_script) {
        if ((st = cu_play_plan_inputs(&sc, &s, script_path, &buf, &in, &err))) {
            cu_cli_error("plan", "%s", err.msg);
            goto done;
        }
        /* --size / --fov on the command line win over the script's */
        if (w) in.width = w;
        if (h) in.height = h;
        if (fov > 0) in.fov = fov;
    }
    cu_plan_costs costs;
    if (calibrate) {
        char dir[1024];
        snprintf(dir, sizeof dir, "%s", cal_dir ? cal_dir : "cumulus-plan-calibration");
        st = cu_plan_calibrate(calibrate_scene ? &s : NULL, dir, 0, calibrate_scene ? 0 : 128, 0, cu_app.generic_loop,
                               &costs, &err);
        if (st) {
            fprintf(stderr, "cumulus plan: --calibrate: %s\n", err.msg);
            goto done;
        }
        in.costs = &costs;
    }
    cu_plan p;
    st = cu_plan_make(&s, &in, &p, &err);
    if (st) {
        fprintf(stderr, "cumulus plan: %s\n", err.msg);
        goto done;
    }
    if (json) {
        char *t = cu_plan_to_json(&p, &s);
        if (t) {
            fputs(t, stdout);
            fputc('\n', stdout);
            free(t);
        } else {
            st = CU_EXIT_IO;
        }
    } else {
        if (have_script) printf("script %s: %d frames\n", script_path, in.script_frames);
        cu_plan_print(&p, &s, stdout);
    }
    if (bake_dir) {
        cu_bake_report r;
        cu_plan pb;
        cu_bake_desc bd = {.scene = &s, .out_dir = bake_dir, .generic_loop = cu_app.generic_loop};
        st = cu_bake_scene_planned(&bd, &in, &pb, &r, &err);
        if (st) fprintf(stderr, "cumulus plan: --bake: %s\n", err.msg);
        else
            fprintf(json ? stderr : stdout,
                    "baked following the plan into %s: %d baked sets, %d images, %.2f s measured (estimate %.2f s), "
                    "%d threads\n",
                    bake_dir, pb.baked_sets, r.t.images, r.t.total, p.plan.seconds, r.threads);
        cu_plan_free(&pb);
    }
    cu_plan_free(&p);
done:
    cu_play_plan_paths_free(&buf);
    if (have_script) cu_play_script_free(&sc);
    cu_scene_free(&s);
    return st;
}
