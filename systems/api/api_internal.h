/* api_internal.h — private state of the public embedding API (systems/api/include/cumulus/cumulus.h,
 * docs/embedding.md) shared by api.c (headless: scene, clouds, events, queries, bake) and gl_api.c
 * (GL: textures of the baked views, the sky and the composite into the game's framebuffer).
 */
#ifndef CU_API_INTERNAL_H
#define CU_API_INTERNAL_H

#include <time.h>

#include "billboard/cloud_runtime.h"
#include "cumulus/cumulus.h"
#include "ecs/ecs.h"
#include "scene/scene.h"

typedef struct api_cloud {
    uint32_t gen;          /* bumped on every free; handle = (slot + 1) | gen << 16 */
    bool alive;
    bool from_scene;       /* one of the scene's clouds (re-matched by name on reload) */
    char name[CU_NAME_MAX];
    double pos[3];
    cu_entity e;
    int last_ready, last_state;
} api_cloud;

typedef struct api_world {
    cumulus_world_desc desc;   /* resolved */
    char cache_dir[1024], assets_dir[1024];
    char err[512];

    cu_scene scene;
    bool has_scene;
    bool ambient_set;    /* cumulus_set_ambient: ambient[0] sky, [1] ground (linear RGB) */
    double ambient[2][3];
    uint32_t scene_version;
    char scene_path[1024];     /* "" when loaded from memory */
    struct timespec mtime;
    double reload_wait;        /* seconds until the next mtime check */
    char bake_dir[1100];       /* the last cumulus_bake output, reloaded on rebuilds */

    cu_world *w;
    cu_clouds *m;
    cu_clouds_components comp;

    api_cloud *clouds;
    int max_clouds;

    cumulus_event *ev;         /* ring of max_events */
    char (*ev_msg)[256];
    int ev_head, ev_count;
    char ev_out[256];          /* message of the last polled event */

    cumulus_camera cam;
    bool has_cam;

    void *gl;                  /* gl_api.c state (NULL headless) */
} api_world;

void *api_alloc(const api_world *a, size_t n);
void api_free(const api_world *a, void *p);
void api_error(api_world *a, const char *fmt, ...) __attribute__((format(printf, 2, 3)));

/* gl_api.c (only CUMULUS_HAVE_GL builds; api.c refuses .gl otherwise). */
cu_status api_gl_begin(api_world *a, cu_error *err);        /* gfx + renderer (shared) + state */
void api_gl_end(api_world *a);
cu_clouds_gpu api_gl_gpu(api_world *a);                      /* textures of the baked layers */
cu_status api_gl_scene(api_world *a, cu_error *err);         /* sky/terrain of the current scene */
void api_gl_scene_release(api_world *a);
cumulus_result api_gl_render(api_world *a, const cumulus_render_desc *d);

#endif
