/* gfx_scene.h — glue between a cu_scene and the renderer, shared by `cumulus view`,
 * `cumulus render --mode billboard`, `cumulus bench frame` and the gfx tests.
 *
 * A session is the context + gfx + renderer stack (headless: EGL; or the GLFW window); a
 * cu_gfx_scene holds what the renderer needs from a scene: the terrain height field and its
 * GPU mesh, the sun and the sky parameters (systems/terrain/sky.h's cu_sky copied into
 * cu_sky_params). Clouds come from the cloud source the caller passes to cu_gfx_scene_make
 * (systems/billboard_gl's cu_clouds_source); without one no clouds are drawn — nothing is faked.
 */
#ifndef CU_FRAME_GFX_SCENE_H
#define CU_FRAME_GFX_SCENE_H

#include "core/cmath.h"
#include "gfx/renderer.h"
#include "platform/platform.h"
#include "scene/scene.h"
#include "terrain/terrain.h"

typedef struct cu_gfx_session {
    cu_context ctx;   /* headless */
    cu_window win;    /* window */
    bool gfx, renderer;
} cu_gfx_session;

/* EGL headless context, cu_gfx_setup, cu_renderer_setup. Failure: CU_EXIT_IO + message. */
cu_status cu_gfx_session_begin_headless(cu_gfx_session *s, const cu_gfx_desc *gd, cu_error *err);
/* GLFW window (needs a display), cu_gfx_setup, cu_renderer_setup. */
cu_status cu_gfx_session_begin_window(cu_gfx_session *s, const cu_window_desc *wd, const cu_gfx_desc *gd,
                                      cu_error *err);
void cu_gfx_session_end(cu_gfx_session *s);

/* A cloud source: fills *quads (owned by the source, valid until the next call) for the view;
 * returns the count. `make` prepares per-scene state from the source's settings `ctx` (borrowed:
 * it must outlive every state made from it); `destroy` frees it. */
typedef struct cu_cloud_source {
    void *ctx;
    cu_status (*make)(void *ctx, const cu_scene *s, void **user, cu_error *err);
    int (*frame)(void *user, const cu_view_desc *v, const cu_cloud_quad **quads);
    void (*destroy)(void *user);
    /* For playthroughs' wait_bakes / bakes_done: bakes the source still waits for,
     * 0 when every cloud it draws is final (cu_clouds_incomplete); NULL: it cannot tell. */
    int (*pending)(void *user);
    /* The cloud-shadow texture for the frame's shadow hook (renderer.h
     * cu_frame_desc.shadow); false: none. cu_gfx_scene_frame calls it. NULL: no shadows. */
    bool (*shadow)(void *user, cu_texture *tex, double origin[2], double extent[2]);
    /* Time of day (docs/time_of_day.md): the sun's direction changed; the source relights its
     * clouds (never undrawing one). NULL: the caller makes the state again. */
    void (*set_sun)(void *user, const double dir[3]);
    /* How the clouds are lit now: *undrawn = clouds with nothing to draw (pending or failed),
     * *lag_deg = the largest angle between a visible cloud's drawn lighting and the sun. false:
     * it cannot tell. NULL: neither. */
    bool (*lighting)(void *user, int *undrawn, double *lag_deg);
} cu_cloud_source;

typedef struct cu_gfx_scene {
    bool has_terrain;
    cu_heightfield hf;
    cu_mesh terrain;
    double terrain_height;
    double sun[3], irradiance[3];
    /* The clouds' ambient light when their layers split it (sun.ambient_layout split): the sky's and
     * the ground's radiance, I0 · sun.ambient until cu_gfx_scene_set_ambient (ambient_set). */
    bool ambient_split, ambient_set;
    double ambient_scene[2], ambient_sky[3], ambient_ground[3];
    cu_sky_params sky;
    double terrain_generate_s, terrain_mesh_s; /* CPU seconds of the terrain system */
    bool has_clouds;                            /* a cloud source was given */
    cu_cloud_source clouds;                     /* its copy */
    void *clouds_user;                          /* the cloud source's state */
} cu_gfx_scene;

/* Build the scene's GPU side (needs a session) and, when `clouds` is not NULL, that cloud
 * source's state for the scene (clouds->make). Release with cu_gfx_scene_destroy. */
cu_status cu_gfx_scene_make(cu_gfx_scene *gs, const cu_scene *s, const cu_cloud_source *clouds, cu_error *err);
void cu_gfx_scene_destroy(cu_gfx_scene *gs);
/* The cloud source gs was made with; NULL: none (no clouds are drawn). */
const cu_cloud_source *cu_gfx_scene_clouds(const cu_gfx_scene *gs);
/* The frame for a view (no clouds: the caller sets clouds/cloud_count). */
cu_frame_desc cu_gfx_scene_frame(const cu_gfx_scene *gs, const cu_view_desc *v);
/* A new sun for the frames from now on (docs/time_of_day.md "Sky, terrain and shadows"): the sky
 * parameters, the terrain's sun term and the clouds' u_irradiance follow `direction` (toward the
 * sun, normalised here; zero or not finite: unchanged) and `irradiance` (RGB I0; NULL: unchanged)
 * in the very next cu_gfx_scene_frame. The clouds' baked light is the cloud source's (it may lag
 * the true sun by a relight); this function bakes nothing. False when nothing changed. */
bool cu_gfx_scene_set_sun(cu_gfx_scene *gs, const double direction[3], const double irradiance[3]);
/* The sky's and the ground's radiance lighting the clouds (linear RGB, the units of I0 · sun.ambient;
 * negative or not finite: 0) from the next frame on, for a scene whose bake splits the ambient light
 * (sun.ambient_layout split, docs/time_of_day.md §7): no bake, the frame combines the layers. NULL
 * sky and ground: back to I0 · sun.ambient (following the sun). A scene with mixed layers keeps
 * its baked ambient light (nothing changes). False when the frames do not change. */
bool cu_gfx_scene_set_ambient(cu_gfx_scene *gs, const double sky[3], const double ground[3]);
/* cu_sky → cu_sky_params for a sun direction (Preetham defaults of sky.h). */
void cu_gfx_sky_params(cu_v3 sun, cu_sky_params *out);

#endif
