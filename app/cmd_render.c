/* cmd_render.c — `cumulus render SCENE --eye X,Y,Z --look X,Y,Z [...] --out FILE.png` (docs/contract.md §6).
 * Parses the shared flags and hands over to the registered mode (volume, reference, billboard). */
#include <stdio.h>
#include <string.h>

#include "app/cli.h"
#include "app/render.h"
#include "scene/scene.h"
#ifdef CUMULUS_HAVE_GL
#include "app/clouds.h"
#endif

typedef struct render_mode { const char *name; cu_render_mode_fn fn; } render_mode;
static render_mode g_modes[8];
static int g_nmodes;

void cu_render_mode_register(const char *name, cu_render_mode_fn fn) {
    if (g_nmodes < 8) g_modes[g_nmodes++] = (render_mode){name, fn};
}

CU_COMMAND(cmd_render, "render",
           "SCENE --eye X,Y,Z --look X,Y,Z [--fov DEG] [--size WxH] [--mode billboard|volume|reference] [--spp N]\n"
           "       [--seed S] [--max-order K] [--target-error E] [--threads T] [--orders M] [--voxels N]\n"
           "       [--cache DIR] [--json] [--no-plan] [--gpu-budget MIB] --out FILE.png [--float PREFIX]\n"
           "  SCENE may be '-' or 'default' for the embedded default scene; billboards follow the bake\n"
           "  plan of the scene (`cumulus plan`: only what a frame from the allowed camera can show is baked);\n"
           "  --no-plan bakes every product of every cloud (comparisons); --gpu-budget bounds the cloud\n"
           "  layers' GPU memory (MiB, 0 = no limit; default $CUMULUS_GPU_BUDGET_MB)",
           "render one frame (billboards, ray-cast volume, or the reference path tracer)") {
    cu_render_args a;
    memset(&a, 0, sizeof a);
    a.fov = -1;
    a.width = 640;
    a.height = 360;
    a.spp = 64;
    a.seed = 1;
    const char *mode = "billboard";
    bool no_plan = false;
    double gpu_budget = -1; /* --gpu-budget MiB; < 0: $CUMULUS_GPU_BUDGET_MB */
    int r;
    for (int i = 1; i < argc; i++) {
        const char *s;
        if ((r = cu_flag_vec3(argc, argv, &i, "--eye", a.eye))) { if (r < 0) return 2; a.has_eye = true; continue; }
        if ((r = cu_flag_vec3(argc, argv, &i, "--look", a.look))) { if (r < 0) return 2; a.has_look = true; continue; }
        if ((r = cu_flag_double(argc, argv, &i, "--fov", 0.01, 179.0, &a.fov))) { if (r < 0) return 2; continue; }
        if ((r = cu_flag_size(argc, argv, &i, "--size", &a.width, &a.height))) { if (r < 0) return 2; continue; }
        if ((r = cu_flag_str(argc, argv, &i, "--mode", &mode))) { if (r < 0) return 2; continue; }
        if ((r = cu_flag_int(argc, argv, &i, "--spp", 1, 1 << 24, &a.spp))) { if (r < 0) return 2; continue; }
        if ((r = cu_flag_int(argc, argv, &i, "--max-order", 0, 1000, &a.max_order))) { if (r < 0) return 2; continue; }
        if ((r = cu_flag_double(argc, argv, &i, "--target-error", 0.0, 1.0, &a.target_error))) { if (r < 0) return 2; continue; }
        if ((r = cu_flag_int(argc, argv, &i, "--threads", 0, 256, &a.threads))) { if (r < 0) return 2; continue; }
        if ((r = cu_flag_int(argc, argv, &i, "--orders", 1, 64, &a.orders))) { if (r < 0) return 2; continue; }
        if ((r = cu_flag_int(argc, argv, &i, "--voxels", 1, CU_MAX_VOXELS, &a.voxels))) { if (r < 0) return 2; continue; }
        if ((r = cu_flag_str(argc, argv, &i, "--out", &a.out))) { if (r < 0) return 2; continue; }
        if ((r = cu_flag_str(argc, argv, &i, "--float", &a.float_prefix))) { if (r < 0) return 2; continue; }
        if ((r = cu_flag_str(argc, argv, &i, "--cache", &a.cache_dir))) { if (r < 0) return 2; continue; }
        if ((r = cu_flag_bool(argv, &i, "--json", &a.json))) continue;
        if ((r = cu_flag_bool(argv, &i, "--no-plan", &no_plan))) continue;
        if ((r = cu_flag_double(argc, argv, &i, "--gpu-budget", 0, 1e7, &gpu_budget))) { if (r < 0) return 2; continue; }
        int seed_i;
        if ((r = cu_flag_int(argc, argv, &i, "--seed", 0, 2147483647, &seed_i))) { if (r < 0) return 2; a.seed = (unsigned)seed_i; continue; }
        if (argv[i][0] == '-' && argv[i][1] != 0) {
            cu_cli_error("render", "%s: unknown flag", argv[i]);
            return 2;
        }
        if (a.scene_path) {
            cu_cli_error("render", "%s: only one scene may be given", argv[i]);
            return 2;
        }
        a.scene_path = argv[i];
        (void)s;
    }
    if (!a.out) {
        cu_cli_error("render", "--out: missing (the PNG to write)");
        return 2;
    }
    /* a bad output path is bad input, found before the frame is rendered */
    if (cu_cli_check_out("render", "--out", a.out, CU_OUT_FILE)) return 2;
    if (a.float_prefix && cu_cli_check_out("render", "--float", a.float_prefix, CU_OUT_FILE)) return 2;
    render_mode *m = NULL;
    for (int i = 0; i < g_nmodes; i++)
        if (!strcmp(g_modes[i].name, mode)) m = &g_modes[i];
    if (!m) {
        cu_cli_error("render", "--mode: '%s' is not one of billboard, volume, reference%s", mode,
                     g_nmodes ? "" : " (this build has no render modes)");
        return 2;
    }
    cu_scene scene;
    cu_error err = {0};
    cu_status st;
    if (!a.scene_path || !strcmp(a.scene_path, "-") || !strcmp(a.scene_path, "default"))
        st = cu_scene_load_default(&scene, &err);
    else
        st = cu_scene_load_file(&scene, a.scene_path, &err);
    if (st) {
        fprintf(stderr, "%s\n", err.msg);
        return st;
    }
    if (!a.has_eye) memcpy(a.eye, scene.camera.eye, sizeof a.eye);
    if (!a.has_look) memcpy(a.look, scene.camera.look, sizeof a.look);
    if (a.fov < 0) a.fov = scene.camera.fov;
    if (a.eye[0] == a.look[0] && a.eye[1] == a.look[1] && a.eye[2] == a.look[2]) {
        cu_cli_error("render", "--look: must differ from --eye");
        cu_scene_free(&scene);
        return 2;
    }
    a.scene = &scene;
#ifdef CUMULUS_HAVE_GL
    cu_app_clouds_set_plan(!no_plan); /* the billboards' cloud source follows the plan (docs/plan.md) */
    cu_app_clouds_set_gpu_budget(gpu_budget); /* < 0: $CUMULUS_GPU_BUDGET_MB (docs/caches.md) */
#else
    (void)no_plan; /* no cloud source in this build */
#endif
    int rc = m->fn(&a);
    cu_scene_free(&scene);
    return rc;
}
