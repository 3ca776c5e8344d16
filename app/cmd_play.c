/* cmd_play.c — `cumulus play SCRIPT [--out DIR] [--threads T] [--update-goldens] [--frames]
 * [--junit FILE]` (docs/contract.md §6): run a playthrough script headless and check it.
 *
 * Exit codes: 0 every assertion held; 1 one failed or could not be measured (e.g. clouds not
 * available); 2 bad script or flag (file:line:col or the flag); 3 no GL context or an I/O failure.
 * Writes DIR/junit.xml (one test case per assertion), the screenshots, and with --frames every
 * frame under DIR/frames/. Prints each failure on stderr and one summary line on stdout.
 * The clouds follow the bake plan made for the script's camera path (as `cumulus plan
 * --script SCRIPT`: its frames, frame size and fov; clouds the script moves, edits or removes kept
 * in full); --no-plan bakes every product of every cloud.
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "app/cli.h"
#include "core/util.h"
#include "playthrough/play.h"
#include "playthrough/play_plan.h"
#include "playthrough/script.h"
#ifdef CUMULUS_HAVE_GL
#include "app/clouds.h"
#include "playthrough_gl/play_host_gl.h"

/* the plan inputs of the cloud source (cu_clouds_plan_inputs_fn): the script's camera
 * path over `scene` (the scene as the script has edited it so far), as `cumulus plan --script`. */
typedef struct play_plan {
    const cu_play_script *sc;
    const char *path;
    cu_play_plan_paths buf;
} play_plan;

static cu_status play_plan_inputs(void *user, const cu_scene *scene, cu_plan_inputs *in, cu_error *err) {
    play_plan *pp = user;
    return cu_play_plan_inputs(pp->sc, scene, pp->path, &pp->buf, in, err);
}
#endif

CU_COMMAND(cmd_play, "play", "SCRIPT [--out DIR] [--threads T] [--update-goldens] [--frames] [--junit FILE] [--no-plan]\n"
           "       [--gpu-budget MIB]\n"
           "  the clouds follow the bake plan made for the script's camera path (`cumulus plan --script`);\n"
           "  --no-plan bakes every product of every cloud; --gpu-budget bounds the cloud layers' GPU memory\n"
           "  (MiB, 0 = no limit; default $CUMULUS_GPU_BUDGET_MB)",
           "run a playthrough script headless; exit 0 only when every assertion holds; writes JUnit XML") {
    const char *script_path = NULL, *out = NULL, *junit = NULL;
    int threads = 0;
    bool update = false, frames = false, no_plan = false;
    double gpu_budget = -1; /* --gpu-budget MiB; < 0: $CUMULUS_GPU_BUDGET_MB */
    for (int i = 1; i < argc; i++) {
        int r;
        if ((r = cu_flag_str(argc, argv, &i, "--out", &out)) ||
            (r = cu_flag_int(argc, argv, &i, "--threads", 1, 64, &threads)) ||
            (r = cu_flag_str(argc, argv, &i, "--junit", &junit)) ||
            (r = cu_flag_bool(argv, &i, "--update-goldens", &update)) || (r = cu_flag_bool(argv, &i, "--frames", &frames)) ||
            (r = cu_flag_bool(argv, &i, "--no-plan", &no_plan)) ||
            (r = cu_flag_double(argc, argv, &i, "--gpu-budget", 0, 1e7, &gpu_budget))) {
            if (r < 0) return CU_EXIT_INPUT;
            continue;
        }
        if (argv[i][0] == '-' && argv[i][1]) {
            cu_cli_error("play", "%s: unknown flag", argv[i]);
            return CU_EXIT_INPUT;
        }
        if (script_path) {
            cu_cli_error("play", "%s: only one SCRIPT", argv[i]);
            return CU_EXIT_INPUT;
        }
        script_path = argv[i];
    }
    if (!script_path) {
        cu_cli_error("play", "SCRIPT: missing (usage: cumulus play SCRIPT [--out DIR])");
        return CU_EXIT_INPUT;
    }
    /* bad output paths are bad input, found before the run */
    if (out && cu_cli_check_out("play", "--out", out, CU_OUT_FOLDER)) return CU_EXIT_INPUT;
    if (junit && cu_cli_check_out("play", "--junit", junit, CU_OUT_FILE)) return CU_EXIT_INPUT;
    cu_error err = {0};
    cu_play_script s;
    cu_path_policy paths = cu_app_paths();
    cu_status st = cu_play_script_load_file(&s, script_path, &paths, &err);
    if (st) {
        fprintf(stderr, "%s\n", err.msg);
        return st;
    }
    char out_dir[1024], frames_dir[1100], junit_path[1100];
    if (out) snprintf(out_dir, sizeof out_dir, "%s", out);
    else snprintf(out_dir, sizeof out_dir, "play-out/%s", s.name[0] ? s.name : "playthrough");
    snprintf(frames_dir, sizeof frames_dir, "%s/frames", out_dir);
    if (junit) snprintf(junit_path, sizeof junit_path, "%s", junit);
    else snprintf(junit_path, sizeof junit_path, "%s/junit.xml", out_dir);
#ifdef CUMULUS_HAVE_GL
    cu_play_host host;
    cu_play_gl *gl = NULL;
    cu_play_gl_desc gd = {.threads = threads, .clouds = cu_app_clouds(), .gfx = cu_app_gfx_desc()};
    if ((st = cu_play_gl_make(&gd, &host, &gl, &err))) {
        cu_cli_error("play", "%s", err.msg);
        cu_play_script_free(&s);
        return CU_EXIT_IO;
    }
    /* the registered cloud source plans for the script's camera path, or follows no plan */
    play_plan pp = {.sc = &s, .path = script_path};
    cu_app_clouds_set_plan(!no_plan);
    cu_app_clouds_set_gpu_budget(gpu_budget); /* < 0: $CUMULUS_GPU_BUDGET_MB (docs/caches.md) */
    cu_app_clouds_set_plan_inputs(no_plan ? NULL : play_plan_inputs, &pp);
    cu_play_report r;
    cu_play_desc d = {.script = &s, .host = &host, .out_dir = out_dir, .frames_dir = frames ? frames_dir : NULL,
                      .update_goldens = update};
    st = cu_play_run(&d, &r, &err);
    cu_play_gl_destroy(gl);
    cu_app_clouds_set_plan_inputs(NULL, NULL);
    cu_play_plan_paths_free(&pp.buf);
    int rc;
    if (st) {
        fprintf(stderr, "%s\n", err.msg);
        rc = st;
    } else {
        for (int i = 0; i < r.count; i++)
            if (r.items[i].outcome != CU_PLAY_PASSED) fprintf(stderr, "%s\n", r.items[i].message);
        rc = cu_play_exit_code(&r);
        if (cu_play_write_junit(&r, junit_path, &err)) {
            cu_cli_error("play", "%s", err.msg);
            rc = CU_EXIT_IO;
        }
        char sum[1024];
        cu_play_summary(&r, sum, sizeof sum);
        printf("%s\nplay: results in %s (JUnit: %s)\n", sum, out_dir, junit_path);
    }
    cu_play_report_free(&r);
    cu_play_script_free(&s);
    return rc;
#else
    (void)threads;
    (void)update;
    (void)frames;
    (void)no_plan;
    cu_cli_error("play", "this build has no renderer (CUMULUS_GL=OFF); playthroughs need it");
    cu_play_script_free(&s);
    return CU_EXIT_IO;
#endif
}
