/* cmd_inspect.c — `cumulus inspect SCENE --eye X,Y,Z --look X,Y,Z` (docs/contract.md §6): prints, as JSON,
 * what the run-time systems decide for every cloud seen from one camera (docs/contract.md §5, paper
 * §6.2–6.3): polar coordinates, the front/near/far views and their weights (the (1 − OB) factor
 * included, so the three weights and under_weight sum to 1), the under weight and the billboard
 * angles, all in degrees. The numbers come from cu_blend_compute, the same function the renderer
 * uses, so a script can check a frame's decisions without a GPU.
 *
 * --eye/--look default to the scene's camera; --blend and --under override the scene's
 * runtime modes. SCENE may be "default" or "-" for the embedded default scene.
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "app/cli.h"
#include "cloud_blend/blend.h"
#include "scene/scene.h"

static void print_json_string(const char *s) {
    putchar('"');
    for (; *s; s++) {
        unsigned char c = (unsigned char)*s;
        if (c == '"' || c == '\\') printf("\\%c", c);
        else if (c < 0x20) printf("\\u%04x", c);
        else putchar(c);
    }
    putchar('"');
}

CU_COMMAND(cmd_inspect, "inspect", "SCENE [--eye X,Y,Z] [--look X,Y,Z] [--blend paper|linear] [--under paper|calibrated]",
           "print per-cloud view selection, blend weights and billboard angles as JSON") {
    const char *path = NULL, *blend = NULL, *under = NULL;
    double eye[3], look[3];
    bool has_eye = false, has_look = false;
    for (int i = 1; i < argc; i++) {
        int r;
        if ((r = cu_flag_vec3(argc, argv, &i, "--eye", eye))) {
            if (r < 0) return CU_EXIT_INPUT;
            has_eye = true;
            continue;
        }
        if ((r = cu_flag_vec3(argc, argv, &i, "--look", look))) {
            if (r < 0) return CU_EXIT_INPUT;
            has_look = true;
            continue;
        }
        if ((r = cu_flag_str(argc, argv, &i, "--blend", &blend))) {
            if (r < 0) return CU_EXIT_INPUT;
            if (strcmp(blend, "paper") && strcmp(blend, "linear")) {
                cu_cli_error("inspect", "--blend: '%s' is not paper or linear", blend);
                return CU_EXIT_INPUT;
            }
            continue;
        }
        if ((r = cu_flag_str(argc, argv, &i, "--under", &under))) {
            if (r < 0) return CU_EXIT_INPUT;
            if (strcmp(under, "paper") && strcmp(under, "calibrated")) {
                cu_cli_error("inspect", "--under: '%s' is not paper or calibrated", under);
                return CU_EXIT_INPUT;
            }
            continue;
        }
        if (argv[i][0] == '-' && argv[i][1]) {
            cu_cli_error("inspect", "%s: unknown flag", argv[i]);
            return CU_EXIT_INPUT;
        }
        if (path) {
            cu_cli_error("inspect", "%s: only one scene may be given", argv[i]);
            return CU_EXIT_INPUT;
        }
        path = argv[i];
    }
    if (!path) {
        cu_cli_error("inspect", "SCENE: missing (a scene file, or 'default')");
        return CU_EXIT_INPUT;
    }
    cu_scene s;
    cu_error err = {0};
    cu_status st = (!strcmp(path, "-") || !strcmp(path, "default")) ? cu_scene_load_default(&s, &err)
                                                                    : cu_scene_load_file(&s, path, &err);
    if (st) {
        fprintf(stderr, "%s\n", err.msg);
        return st;
    }
    if (!has_eye) memcpy(eye, s.camera.eye, sizeof eye);
    if (!has_look) memcpy(look, s.camera.look, sizeof look);
    if (eye[0] == look[0] && eye[1] == look[1] && eye[2] == look[2]) {
        cu_cli_error("inspect", "--look: the look-at point equals the eye (no view direction)");
        cu_scene_free(&s);
        return CU_EXIT_INPUT;
    }
    if (blend) s.runtime.blend = strcmp(blend, "linear") ? CU_BLEND_PAPER : CU_BLEND_LINEAR;
    if (under) s.runtime.under = strcmp(under, "calibrated") ? CU_UNDER_PAPER : CU_UNDER_CALIBRATED;

    const cu_v3 e = cu_v3_from(eye), l = cu_v3_from(look);
    printf("{\"eye\": [%.17g, %.17g, %.17g], \"look\": [%.17g, %.17g, %.17g], \"blend\": \"%s\", \"under\": \"%s\",\n"
           " \"clouds\": [",
           eye[0], eye[1], eye[2], look[0], look[1], look[2], s.runtime.blend == CU_BLEND_LINEAR ? "linear" : "paper",
           s.runtime.under == CU_UNDER_CALIBRATED ? "calibrated" : "paper");
    for (int i = 0; i < s.cloud_count; i++) {
        cu_blend_input in = cu_blend_input_for_cloud(&s, i, e, l);
        cu_blend_result o;
        cu_blend_compute(&in, &o);
        int n = in.views > 0 ? in.views : (in.views == 0 ? CU_BLEND_DEFAULT_VIEWS : 1);
        printf("%s\n  {\"name\": ", i ? "," : "");
        print_json_string(s.clouds[i].name);
        printf(", \"phi\": %.17g, \"r\": %.17g, \"a\": %.17g, \"e\": %.17g,\n   \"views\": [", o.phi, o.r, o.a, o.e);
        for (int k = 0; k < 3; k++)
            printf("%s{\"index\": %d, \"weight\": %.17g}", k ? ", " : "", o.view[k], o.weight[k]);
        printf("],\n   \"under_weight\": %.17g, \"yaw\": %.17g, \"tilt\": %.17g, \"half_size\": %.17g, \"n\": %d,"
               " \"distance\": %.17g, \"inside\": %s}",
               o.under_weight, o.yaw, o.tilt, o.half_size, n, o.distance, o.inside ? "true" : "false");
    }
    printf("%s]}\n", s.cloud_count ? "\n " : "");
    cu_scene_free(&s);
    return 0;
}
