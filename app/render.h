/* render.h — `cumulus render` (docs/contract.md §6): shared arguments and the registry of render modes.
 *
 * app/cmd_render.c parses the flags into cu_render_args and calls the mode's function; each mode
 * (volume, reference, billboard) lives in its own file and registers with CU_RENDER_MODE. A mode
 * writes args->out (PNG, full frame) and, when args->float_prefix is set, PREFIX.pfm and
 * PREFIX_alpha.pfm of the clouds alone (premultiplied, transparent background).
 */
#ifndef CU_APP_RENDER_H
#define CU_APP_RENDER_H

#include <stdbool.h>

#include "scene/scene.h"

typedef struct cu_render_args {
    const char *scene_path;  /* NULL: the embedded default scene */
    cu_scene *scene;         /* loaded by cmd_render */
    double eye[3], look[3];
    bool has_eye, has_look;  /* otherwise the scene camera */
    double fov;              /* vertical degrees */
    int width, height;
    const char *out;         /* PNG path */
    const char *float_prefix;/* or NULL */
    int spp;                 /* reference: samples per pixel */
    unsigned long long seed; /* reference */
    int max_order;           /* reference: 0 = all orders */
    double target_error;     /* reference: stop at this relative error of the mean (0 = off) */
    int threads;             /* <= 0: all cores */
    int orders;              /* volume: override bake orders (0 = scene) */
    int voxels;              /* volume: override voxels (0 = scene) */
    const char *cache_dir;
    bool json;               /* print timings/stats as JSON on stdout */
} cu_render_args;

typedef int (*cu_render_mode_fn)(cu_render_args *a);
void cu_render_mode_register(const char *name, cu_render_mode_fn fn);

#define CU_RENDER_MODE(ident, name)                                                    \
    static int ident(cu_render_args *a);                                               \
    __attribute__((constructor)) static void ident##_register(void) {                 \
        cu_render_mode_register(name, ident);                                          \
    }                                                                                  \
    static int ident(cu_render_args *a)

#endif
