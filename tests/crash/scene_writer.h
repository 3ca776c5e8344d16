/* scene_writer.h — the versions the editor-save kill -9 test writes (tests/crash/scene_writer.c,
 * tests/unit/test_save_crash.c), defined once so the test can rebuild any version byte for byte. */
#ifndef CU_SCENE_WRITER_H
#define CU_SCENE_WRITER_H

#include <stdlib.h>

#include "scene/scene.h"

/* Version v of the scene: the embedded default scene with its first cloud moved to x = SW_X0 + v
 * (whole metres: exact in a double, so the version can be read back from the file) and, so that
 * versions differ in length too, the sun's irradiance scaled by a factor with v-dependent digits. */
#define SW_X0 100000.0

static inline void sw_apply(cu_scene *s, long v) {
    if (s->cloud_count > 0) s->clouds[0].position[0] = SW_X0 + (double)v;
    for (int k = 0; k < 3; k++) s->sun.irradiance[k] = 1.0 + (double)(v % 97) / 1024.0;
}

/* The version a saved scene holds, or -1 when it is none of them. */
static inline long sw_version_of(const cu_scene *s) {
    if (s->cloud_count < 1) return -1;
    double d = s->clouds[0].position[0] - SW_X0;
    if (!(d >= 0 && d < 1e9) || d != (double)(long)d) return -1;
    return (long)d;
}

/* The exact text cu_scene_save_file writes for version v (malloc'd), NULL on failure. */
static inline char *sw_text(long v) {
    cu_scene s;
    cu_error err = {0};
    if (cu_scene_load_default(&s, &err)) return NULL;
    sw_apply(&s, v);
    char *t = cu_scene_to_json(&s);
    cu_scene_free(&s);
    return t;
}

#endif
