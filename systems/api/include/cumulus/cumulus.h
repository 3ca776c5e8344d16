/* cumulus.h — the in-game sky system: the public C API for embedding cumulus in a game (docs/embedding.md).
 *
 * cumulus renders cumulus clouds the way Heinzleiter, Kurka and Volkert (WSCG 2002) do: every
 * cloud is baked once into a ring of views plus an under view (paper §6.1), and at run time each
 * cloud is a billboard blending three ring views and the under view (paper §6.2–6.3). This header
 * is the whole public surface; it includes only <stdbool.h>, <stddef.h> and <stdint.h>, compiles as
 * C99, C11 and C++, and exposes no engine type.
 *
 * Quick start (see docs/embedding.md):
 *     cumulus_world w = cumulus_world_make(&(cumulus_world_desc){.gl = true});
 *     cumulus_load_file(w, "valley.json");                  // bakes start in the background
 *     each frame:
 *         cumulus_update(w, dt, &(cumulus_camera){.eye = {..}, .look = {..}, .fov = 60});
 *         for (cumulus_event ev; cumulus_poll_event(w, &ev);) { ... }
 *         ... draw your scene into your framebuffer ...
 *         cumulus_render(w, &(cumulus_render_desc){.framebuffer = fbo, .width = W, .height = H});
 *     cumulus_world_destroy(w);
 *
 * Conventions: right-handed world, y up, metres, angles in degrees. Zero in any desc means the
 * default; cumulus_query_world_desc returns the resolved values.
 *
 * Handles: cumulus_world and cumulus_cloud are one-field structs (pool slot + generation; id 0 is
 * invalid). A destroyed or stale handle is detected: functions taking it return false / 0 / an
 * invalid handle and never touch freed memory.
 *
 * Threads: call every function from one thread (the thread that made the world; with .gl = true
 * the thread whose GL context is current). cumulus starts its own worker threads for bakes
 * (cumulus_world_desc.threads); workers never touch the world or GL — their results are applied
 * inside cumulus_update. Several worlds may exist; they share the workers, and with .gl = true
 * they must all be used with the same GL context (or contexts sharing objects).
 *
 * Ownership: cumulus_world_make → cumulus_world_destroy (frees every cloud, texture, thread
 * reference and event); cumulus_cloud_add → cumulus_cloud_remove (or the world's destroy). Strings
 * passed in are copied; strings handed out (event messages, cumulus_last_error) are owned by the
 * world and valid until the next call on that world.
 *
 * Errors: functions that can fail return a cumulus_result (0 = ok) or an invalid handle, and
 * cumulus_last_error(world) says why ("SCENE: file:line:col: what is wrong"). Nothing aborts on bad
 * input. Log lines go to cumulus_world_desc.log (default: stderr), each with a subsystem tag.
 *
 * Versioning: CUMULUS_VERSION_* below. Within a major version the API and the meaning of every
 * field only grow: new functions, new enum values, new desc fields appended at the end with zero
 * meaning the old behaviour. Code written for 0.x may need changes when 1.0 comes.
 */
#ifndef CUMULUS_H
#define CUMULUS_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

#define CUMULUS_VERSION_MAJOR 0
#define CUMULUS_VERSION_MINOR 1
#define CUMULUS_VERSION_PATCH 0
/* The version of the library actually linked: major * 10000 + minor * 100 + patch. */
int cumulus_version(void);

/* ---- handles and results ------------------------------------------------------------------- */

typedef struct cumulus_world { uint32_t id; } cumulus_world;
typedef struct cumulus_cloud { uint32_t id; } cumulus_cloud;

typedef enum cumulus_result {
    CUMULUS_OK = 0,
    CUMULUS_ERROR_FAILED = 1,  /* a check failed (not used by the API itself) */
    CUMULUS_ERROR_INPUT = 2,   /* bad input: a scene that does not parse, a bad handle or desc */
    CUMULUS_ERROR_IO = 3,      /* I/O, GL or out of memory */
} cumulus_result;

/* ---- the world -------------------------------------------------------------------------------- */

typedef enum cumulus_log_level {
    CUMULUS_LOG_DEBUG = 0,
    CUMULUS_LOG_INFO = 1,
    CUMULUS_LOG_WARN = 2,
    CUMULUS_LOG_ERROR = 3,
} cumulus_log_level;

/* Log hook: tag is the upper-case subsystem ("SCENE", "CLOUDS", "API", ...). Called on the API
 * thread and, for a few worker messages, on worker threads (make it thread-safe). The log hook is
 * process-wide: the last world made with one installs it; destroying that world restores stderr. */
typedef void (*cumulus_log_fn)(cumulus_log_level level, const char *tag, const char *message, void *user);

/* Allocator hook for the API layer's own memory (world state, handle pools, event queue, copies of
 * strings). The engine and systems below allocate with malloc/free; their memory is bounded by the
 * budgets below and released by cumulus_world_destroy. Set alloc and free together (one without
 * the other makes cumulus_world_make fail); both NULL: malloc/free. The API never resizes a
 * block, so realloc is never called: it is reserved and may be left NULL. */
typedef struct cumulus_allocator {
    void *(*alloc)(size_t size, void *user);
    void *(*realloc)(void *ptr, size_t size, void *user);
    void (*free)(void *ptr, void *user);
    void *user;
} cumulus_allocator;

typedef struct cumulus_world_desc {
    int threads;                 /* bake workers; 0 = cores − 1 (at least 1). Shared by all worlds:
                                    the first world to start them decides. On Linux they run 10
                                    nice steps below the thread that starts them, so bakes take
                                    the CPU the game leaves. */
    size_t upload_budget_bytes;  /* texture bytes uploaded to GL per cumulus_render; 0 = 16 MiB.
                                    GL state is shared: the first .gl world decides */
    size_t cache_budget_bytes;   /* view cache size kept by cumulus_bake: after each bake the least
                                    recently used entries are evicted until the cache fits (the
                                    scene just baked is the most recent); 0 = 2 GiB */
    const char *cache_dir;       /* disk cache of baked views (cumulus_bake); NULL = the default
                                    ($XDG_CACHE_HOME/cumulus or ~/.cache/cumulus) */
    const char *assets_dir;      /* folder holding shaders/ (GL only); NULL = $CUMULUS_ASSETS, else
                                    the build's source tree; an installed package passes
                                    CUMULUS_INSTALL_ASSETS_DIR (set by find_package(cumulus)) */
    bool gl;                     /* a GL 3.3 core context is current on this thread at make and at
                                    every later call: textures are made and cumulus_render works.
                                    false: headless (load, bake, update, query; no GL is touched) */
    bool hot_reload;             /* re-read the scene file when it changes (checked in update);
                                    a file that fails to parse keeps the last good scene */
    bool sync_bake;              /* loads wait until every view is baked (tests, servers);
                                    false: bakes run in the background, clouds appear as they arrive */
    int views, resolution, voxels, orders; /* bake overrides for every cloud; 0 = the scene's */
    int max_clouds;              /* cloud handles; 0 = 4096 */
    int max_events;              /* queued events before the oldest are dropped; 0 = 1024 */
    cumulus_log_fn log;          /* NULL: stderr */
    void *log_user;
    cumulus_log_level log_level; /* with a log hook: messages below this level are not passed to
                                    it; 0 = debug and up (the stderr sink has its own level) */
    cumulus_allocator allocator;
} cumulus_world_desc;

/* Returns an invalid handle (id 0) when the desc is bad, GL setup fails (.gl) or memory runs out;
 * the reason is logged with tag "API". NULL desc = all defaults. */
cumulus_world cumulus_world_make(const cumulus_world_desc *desc);
/* Cancels this world's bakes, frees every cloud, texture and event; stops the workers when this
 * was the last world. With .gl the same context must be current. Invalid handles are ignored. */
void cumulus_world_destroy(cumulus_world world);
bool cumulus_world_valid(cumulus_world world);
/* The desc with its zeros resolved to the values in use (strings owned by the world). */
cumulus_world_desc cumulus_query_world_desc(cumulus_world world);
/* Why the last failing call on this world failed ("" when none). Owned by the world. */
const char *cumulus_last_error(cumulus_world world);

/* ---- scenes ----------------------------------------------------------------------------------- */

/* Load a scene (the JSON format of docs/contract.md §7) and replace the world's current one. A scene with the
 * same clouds (names, order) as the current one is applied in place: only clouds whose bake
 * inputs (shape, settings, sun, height) changed are baked again. Otherwise the cloud runtime is
 * rebuilt and every cloud not found in the folder of the last cumulus_bake is baked. Every cloud of
 * the scene gets a handle (cumulus_query_clouds lists them), clouds added by the game are
 * re-created from their template when the new scene still has it. Bakes of missing views start
 * (or, with .sync_bake, finish before the call returns). On failure the world keeps its previous
 * scene and the message names the file, line and column. */
cumulus_result cumulus_load_file(cumulus_world world, const char *path);
cumulus_result cumulus_load_memory(cumulus_world world, const char *json, size_t length, const char *name);
/* The embedded default scene (a valley with several clouds, morning sun). */
cumulus_result cumulus_load_default(cumulus_world world);

/* ---- clouds and sun from game code ------------------------------------------------------------ */

typedef struct cumulus_cloud_desc {
    const char *template_name;   /* a cloud of the loaded scene whose shape (and baked views) this
                                    cloud reuses; required */
    double position[3];          /* the new cloud's centre, world metres */
} cumulus_cloud_desc;

/* A new cloud: an instance of a scene cloud at another place. At the template's height it shares
 * the template's baked views (no bake); at another height the ring views are seen from another
 * elevation, so its views are baked in the background (BAKE_* events follow). Invalid handle when
 * no scene is loaded, the template is unknown or the pool is full. */
cumulus_cloud cumulus_cloud_add(cumulus_world world, const cumulus_cloud_desc *desc);
/* A horizontal move only moves the billboard; a change of height changes the elevation the ring
 * views were baked from, so the cloud's views are re-baked (in the background; docs/contract.md §4). */
bool cumulus_cloud_move(cumulus_world world, cumulus_cloud cloud, const double position[3]);
bool cumulus_cloud_remove(cumulus_world world, cumulus_cloud cloud);
bool cumulus_cloud_valid(cumulus_world world, cumulus_cloud cloud);

/* direction: toward the sun (normalised here; y > 0 is day). irradiance: RGB, NULL = unchanged.
 * A new direction relights the clouds in the background from their kept voxel grids; every drawn
 * cloud stays drawn with its last lit views until the relit ones cross-fade in (cumulus_cloud_info
 * .lit_sun; docs/time_of_day.md). Cheap every frame. Applied at the next cumulus_update. */
bool cumulus_set_sun(cumulus_world world, const double direction[3], const double irradiance[3]);

/* The sky's and the ground's radiance lighting the clouds (linear RGB, the units of I0 · the scene's
 * sun.ambient; NULL = unchanged; both NULL = back to I0 · sun.ambient, following the sun), for a
 * scene whose bake splits the ambient light (sun.ambient_layout "split", docs/time_of_day.md §7):
 * no bake, no log line, no allocation; the next cumulus_render draws with it. False (nothing
 * changes) without a scene or when the scene's ambient light is baked in (layout "mixed"). */
bool cumulus_set_ambient(cumulus_world world, const double sky[3], const double ground[3]);

/* The sun from a time of day (NOAA's solar position, Spencer's declination and equation of time;
 * docs/time_of_day.md): hours of local mean solar time 0 … 24 (the clock time on the central
 * meridian of the time zone; elsewhere add (longitude − 15°·zone)/15° h), latitude −90 … 90 degrees
 * (north positive), day of the year 1 … 366. Writes the unit vector toward the sun in the world
 * frame (y up, +x east, −z north; y < 0 when the sun is below the horizon) to out_dir. False, and
 * out_dir untouched, for an argument out of range or not finite. Needs no world: pass the result
 * to cumulus_set_sun. */
bool cumulus_sun_at(double hours, double latitude_deg, int day_of_year, double out_dir[3]);

/* ---- frame ------------------------------------------------------------------------------------ */

typedef struct cumulus_camera {
    double eye[3];
    double look[3];              /* a point the camera looks at */
    double fov;                  /* vertical, degrees; 0 = 60 */
    double aspect;               /* width / height, for culling; 0 = no culling */
    double near_plane, far_plane;/* 0 = 0.5 m and 200 km */
} cumulus_camera;

/* Advance the world by dt seconds for this camera: applies finished bakes, hot reloads and sun
 * changes, computes every cloud's blend weights and billboard (paper §6.2–6.3), queues events.
 * camera NULL: the scene's camera. */
cumulus_result cumulus_update(cumulus_world world, double dt, const cumulus_camera *camera);

/* ---- events ----------------------------------------------------------------------------------- */

typedef enum cumulus_event_type {
    CUMULUS_EVENT_NONE = 0,
    CUMULUS_EVENT_BAKE_PROGRESS = 1, /* more views of a cloud arrived: views_ready of views_total */
    CUMULUS_EVENT_BAKE_DONE = 2,     /* every view of a cloud is baked */
    CUMULUS_EVENT_BAKE_FAILED = 3,   /* a cloud's bake failed (message says why) */
    CUMULUS_EVENT_SCENE_LOADED = 4,  /* a load (or a hot reload) replaced the scene */
    CUMULUS_EVENT_RELOAD_FAILED = 5, /* the scene file changed but did not load: the old one stays */
} cumulus_event_type;

typedef struct cumulus_event {
    cumulus_event_type type;
    cumulus_cloud cloud;         /* bake events */
    int views_ready, views_total;/* bake events: ring views baked / ring views */
    uint32_t scene_version;      /* scene events: bumped by every load and reload */
    const char *message;         /* owned by the world; valid until the next poll */
} cumulus_event;

/* Take the oldest queued event; false when none is left. Events are queued by load and update. */
bool cumulus_poll_event(cumulus_world world, cumulus_event *event);

/* ---- queries ---------------------------------------------------------------------------------- */

int cumulus_query_cloud_count(cumulus_world world);
/* Up to max handles of live clouds (scene clouds first, then added ones); returns how many. */
int cumulus_query_clouds(cumulus_world world, cumulus_cloud *out, int max);
/* Fraction of all ring views baked over all clouds, 0..1 (1 when there are no clouds). */
double cumulus_query_bake_progress(cumulus_world world);
/* Clouds whose views are not all baked yet. */
int cumulus_query_bakes_pending(cumulus_world world);

typedef enum cumulus_cloud_state {
    CUMULUS_CLOUD_INVALID = 0,
    CUMULUS_CLOUD_PENDING = 1,   /* no view yet: not drawn */
    CUMULUS_CLOUD_PREVIEW = 2,   /* some views: drawn with the nearest baked views */
    CUMULUS_CLOUD_READY = 3,     /* every view baked */
    CUMULUS_CLOUD_FAILED = 4,
} cumulus_cloud_state;

typedef struct cumulus_cloud_info {
    cumulus_cloud_state state;
    char name[64];               /* the scene cloud (template) name */
    double position[3];
    double radius;               /* bounding radius, metres */
    int views_ready, views_total;
    bool visible;                /* inside the camera's cone at the last update */
    /* The blend of the last update (paper §6.2, docs/contract.md §5): front, near, far ring views and their
     * weights (the (1 − OB) factor included), the under-view weight; they sum to 1. */
    int view[3];
    double weight[3];
    double under_weight;
    double phi, r, a, e;         /* observer polar angle, distance, offset from the front view,
                                    elevation (degrees / metres) */
    /* The unit sun direction of the lighting drawn at the last update (the newer one during a
     * cross-fade; of the drawn views, the one of the largest weight): after cumulus_set_sun the
     * views are relit in the background (docs/time_of_day.md). 0,0,0 when nothing is drawn. */
    double lit_sun[3];
} cumulus_cloud_info;
bool cumulus_query_cloud(cumulus_world world, cumulus_cloud cloud, cumulus_cloud_info *info);

/* ---- headless bake ---------------------------------------------------------------------------- */

typedef struct cumulus_bake_desc {
    const char *out_dir;         /* where manifest.json and the images go; NULL = a folder per scene
                                    inside the cache directory */
    bool write_float;            /* PFM dumps beside every PNG */
} cumulus_bake_desc;

typedef struct cumulus_bake_result {
    int clouds, images, cache_hits, cache_misses;
    int cache_trimmed;           /* cache entries evicted to stay within cache_budget_bytes */
    uint64_t cache_bytes;        /* size of the view cache after the bake */
    double seconds;
    char out_dir[1024];
} cumulus_bake_result;

/* Bake every cloud of the loaded scene now, on the workers, through the disk cache (a second bake
 * of the same clouds is all cache hits), and use the result for the world's clouds. Blocks. */
cumulus_result cumulus_bake(cumulus_world world, const cumulus_bake_desc *desc, cumulus_bake_result *result);

/* ---- rendering into the game's GL context (worlds made with .gl = true) ------------------------ */

typedef struct cumulus_render_desc {
    uint32_t framebuffer;        /* GL framebuffer object name to draw into; 0 = the default one */
    int x, y, width, height;     /* viewport in that framebuffer; width/height 0 = required */
    const cumulus_camera *camera;/* NULL: the camera of the last cumulus_update. The billboards
                                    and blend weights are those of the last update: pass the
                                    camera you updated with */
    bool no_sky;                 /* clouds only (over whatever the game drew) */
    bool terrain;                /* also draw the scene's own terrain (default: the game's ground) */
    bool over_everything;        /* false (default): sky and clouds fill only pixels whose depth in
                                    the target framebuffer is still the far value (the game's
                                    geometry stays in front). true: drawn over every pixel */
    float far_depth;             /* the depth value of "nothing drawn"; 0 = 1.0 (glClearDepth 1) */
    double exposure;             /* 0 = 1 */
} cumulus_render_desc;

/* Draw the sky and the clouds of the last update into the game's framebuffer.
 * How: the frame is drawn into cumulus' own offscreen target (HDR, then sRGB-encoded exactly as
 * `cumulus render` writes its PNG) and composited into desc.framebuffer with one full-screen
 * triangle at depth far_depth, depth test GL_LEQUAL, depth writes off, straight-alpha blending.
 * The target framebuffer must hold sRGB-encoded 8-bit colour (the usual default framebuffer).
 * GL state: every piece of state cumulus changes is saved and restored before returning —
 * framebuffer bindings (draw and read), viewport, scissor box and test, program, vertex array,
 * array buffer, active texture and the 2D texture of units 0–3, blend enable/func/equation,
 * depth test/func/mask, cull face enable, stencil test, colour mask, clear colour and depth,
 * GL_FRAMEBUFFER_SRGB and, where glClipControl exists, the clip origin and depth mode.
 * Returns CUMULUS_ERROR_INPUT for a world without .gl or a bad desc, CUMULUS_ERROR_IO on GL errors. */
cumulus_result cumulus_render(cumulus_world world, const cumulus_render_desc *desc);

/* GPU memory of the cloud textures (worlds made with .gl = true; zeros when headless). Each
 * cumulus_render trims every cloud's layers to the mip levels that frame's height (desc.height)
 * and the camera of the last update (with .fov and .aspect) let it sample: a distant cloud or a
 * small frame holds fewer bytes, and levels a nearer cloud or a taller frame needs come back in
 * that very cumulus_render (docs/sky_scale.md §2, docs/embedding.md "GPU memory"). */
typedef struct cumulus_gpu_info {
    uint64_t bytes;              /* cloud textures resident now */
    uint64_t full_bytes;         /* what the same textures would hold with every mip level */
    uint64_t peak_bytes;         /* the most resident after any cumulus_render */
    int textures;                /* cloud textures resident now */
} cumulus_gpu_info;
bool cumulus_query_gpu(cumulus_world world, cumulus_gpu_info *info);

#ifdef __cplusplus
}
#endif

#endif
