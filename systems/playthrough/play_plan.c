/* play_plan.c — a playthrough script as inputs of the bake plan (play_plan.h). */
#include "playthrough/play_plan.h"

#include <stdlib.h>

cu_status cu_play_plan_inputs(const cu_play_script *sc, const cu_scene *scene, const char *name, cu_play_plan_paths *buf,
                              cu_plan_inputs *in, cu_error *err) {
    int n = sc->frames > 0 ? sc->frames : 1;
    if (!buf->eye) {
        buf->eye = malloc((size_t)n * sizeof *buf->eye);
        buf->look = malloc((size_t)n * sizeof *buf->look);
        buf->edited = malloc((size_t)(sc->step_count + 1) * sizeof *buf->edited);
        if (!buf->eye || !buf->look || !buf->edited) {
            cu_play_plan_paths_free(buf);
            cu_error_set(err, CU_EXIT_IO, "plan: out of memory for the script's camera path (%d frames)", n);
            return CU_EXIT_IO;
        }
    }
    for (int f = 0; f < n; f++) cu_play_camera_at(sc, scene, f * sc->step, buf->eye[f], buf->look[f]);
    int ne = 0;
    for (int k = 0; k < sc->step_count; k++) {
        const cu_play_step *ps = &sc->steps[k];
        if (ps->kind == CU_PLAY_MOVE_CLOUD || ps->kind == CU_PLAY_EDIT_CLOUD || ps->kind == CU_PLAY_REMOVE_CLOUD) {
            int ci = cu_play_find_cloud(scene, ps->cloud);
            if (ci >= 0) buf->edited[ne++] = ci;
        } else if (ps->kind == CU_PLAY_SUN) {
            in->script_edits_sun = true;
        } else if (ps->kind == CU_PLAY_BAKE_SETTING) {
            in->script_edits_bake = true;
        }
    }
    in->script_eye = (const double(*)[3])buf->eye;
    in->script_look = (const double(*)[3])buf->look;
    in->script_frames = n;
    in->script_name = name;
    in->script_edited = buf->edited;
    in->script_edited_count = ne;
    in->width = sc->width;
    in->height = sc->height;
    if (sc->fov > 0) in->fov = sc->fov;
    return 0;
}

void cu_play_plan_paths_free(cu_play_plan_paths *buf) {
    free(buf->eye);
    free(buf->look);
    free(buf->edited);
    buf->eye = buf->look = NULL;
    buf->edited = NULL;
}
