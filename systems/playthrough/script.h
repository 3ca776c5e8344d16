/* script.h — playthrough scripts: the versioned JSON format of docs/playthrough.md, parsed and
 * validated into plain structs (docs/playthrough.md).
 *
 * A script names a scene, a fixed time step, a camera path (keyframes interpolated by a cubic
 * Hermite spline with Catmull–Rom tangents, or an exact orbit) and a list of timed steps:
 * actions (sun, clouds, bake settings, waits), captures and assertions. Every step remembers
 * where it is in the file ("script.json:LINE:COL") and has a name, so a failing assertion or a
 * run-time error (a step naming a cloud the scene does not have) names it.
 *
 * Scene edits are applied to a cu_scene by cu_play_apply_action, shared by every host (the GL
 * host and the CPU test double), so what an action means is defined once. Edits go through the
 * scene's reflection tables (cu_type_cloud, cu_type_bake, ...): any numeric, vector or enum key
 * the scene file accepts can be set, with the same ranges.
 *
 * Ownership: cu_play_script_load fills a cu_play_script; cu_play_script_free releases it.
 */
#ifndef CU_PLAY_SCRIPT_H
#define CU_PLAY_SCRIPT_H

#include <stdbool.h>
#include <stddef.h>

#include "core/log.h"
#include "core/util.h"
#include "doc/doc.h"
#include "scene/scene.h"

#define CU_PLAY_SCRIPT_VERSION 1
#define CU_PLAY_MAX_FRAMES 100000
#define CU_PLAY_MAX_DEPTH 64 /* JSON nesting a script may use */

typedef enum cu_play_step_kind {
    /* actions */
    CU_PLAY_SUN = 0,        /* set the sun (direction, or azimuth/elevation; irradiance) */
    CU_PLAY_MOVE_CLOUD,     /* set a cloud's position (absolute) or move it by an offset */
    CU_PLAY_ADD_CLOUD,      /* add a cloud (scene-file cloud object) */
    CU_PLAY_REMOVE_CLOUD,   /* remove a cloud by name */
    CU_PLAY_EDIT_CLOUD,     /* set cloud keys / one ellipsoid's keys through reflection */
    CU_PLAY_BAKE_SETTING,   /* set bake keys of the scene (or one cloud's override) */
    CU_PLAY_WAIT_BAKES,     /* hold the clock until no bake is pending, or fail after timeout */
    CU_PLAY_SCREENSHOT,     /* write the frame as NAME.png into the output folder */
    /* assertions */
    CU_PLAY_ASSERT_IMAGE,   /* frame against a golden PNG: mae (max), psnr (min) */
    CU_PLAY_ASSERT_NO_POP,  /* largest frame-to-frame change of cloud pixels in [t, until] */
    CU_PLAY_ASSERT_BAKES,   /* no bake pending at time t */
    CU_PLAY_ASSERT_FRAME,   /* frame time (cpu or wall, max or mean) in [t, until] under budget */
    CU_PLAY_ASSERT_METRIC,  /* a named engine metric at time t against a threshold */
    CU_PLAY_STEP_KIND_COUNT
} cu_play_step_kind;

const char *cu_play_step_kind_name(cu_play_step_kind k);
bool cu_play_step_is_assertion(cu_play_step_kind k);

typedef enum cu_play_cmp { CU_CMP_LT, CU_CMP_LE, CU_CMP_GT, CU_CMP_GE, CU_CMP_EQ } cu_play_cmp;
const char *cu_play_cmp_name(cu_play_cmp c);
bool cu_play_cmp_holds(cu_play_cmp c, double measured, double threshold, double eq_tol);

/* A set of reflected keys to write into a struct: stored as the JSON object itself (the
 * script's document stays alive with the script) and applied with cu_play_apply_set. */
typedef struct cu_play_set {
    const cu_doc_node *obj;       /* NULL: nothing */
} cu_play_set;

typedef struct cu_play_step {
    cu_play_step_kind kind;
    int index;              /* position in "steps" */
    char name[96];          /* "name" or "<kind>#<index>" */
    char where[600];        /* "script.json:LINE:COL" of the step object */
    double t;               /* when (seconds of script time) */
    double until;           /* interval end (no_popping, frame_time, a metric's every frame, a sun
                               path); = t otherwise */

    /* targets */
    char cloud[CU_NAME_MAX];
    /* sun */
    bool has_direction, has_irradiance;
    double direction[3], irradiance[3];
    bool sun_path;          /* "until" + "to_azimuth"/"to_elevation": the sun moves every frame in
                               (t, until], azimuth and elevation linear in time (docs/time_of_day.md) */
    double azimuth[2], elevation[2];
    /* move_cloud */
    bool relative;          /* "by" instead of "to" */
    double vec[3];
    /* add_cloud: the scene loader parses the cloud object (see script.c) */
    cu_cloud_desc add;      /* owned; freed by cu_play_script_free */
    bool has_add;
    /* edit_cloud / bake_setting */
    cu_play_set set;        /* cloud keys or bake keys */
    int ellipsoid;          /* edit_cloud: index of the ellipsoid "ellipsoid_set" applies to, -1 none */
    cu_play_set ellipsoid_set;
    /* wait_bakes */
    double timeout;         /* wall seconds */
    /* screenshot / image */
    char file[256];         /* screenshot name (no extension) or golden path (relative to the script) */
    char golden[1024];      /* resolved golden path */
    char metric[64];        /* image: "mae" or "psnr"; metric: the engine metric's name */
    double tolerance;       /* image: mae <= tol, psnr >= tol; metric: threshold */
    cu_play_cmp cmp;        /* metric */
    double eq_tol;          /* metric with "==" */
    bool every_frame;       /* metric with "until": it must hold in every frame of [t, until] */
    /* no_popping */
    double max_change;      /* mean |Δ| of cloud pixels per frame pair (0..1), <= 0: unchecked */
    double max_ratio;       /* largest change / median change, <= 0: unchecked */
    bool whole_frame;       /* "pixels": "frame" instead of "clouds" */
    /* frame_time */
    double budget_ms;
    bool wall;              /* "clock": "wall" instead of "cpu" */
    bool mean;              /* "stat": "mean" instead of "max" */
} cu_play_step;

typedef struct cu_play_key {
    double t;
    double eye[3], look[3];
} cu_play_key;

typedef enum cu_play_camera_kind { CU_PLAY_CAMERA_SCENE, CU_PLAY_CAMERA_KEYS, CU_PLAY_CAMERA_ORBIT } cu_play_camera_kind;

typedef struct cu_play_orbit {
    double center[3];       /* circle centre (its y is ignored: the eye's height is `height`) */
    char cloud[CU_NAME_MAX];/* or: around this cloud's ground projection (resolved at load) */
    double radius, height;
    double from_deg, to_deg;/* φ = atan2(z, x) of the eye about the centre at t0 and t1 */
    double t0, t1;
    double look[3];         /* looked-at point; default the cloud centre / centre */
    bool has_look;
} cu_play_orbit;

typedef struct cu_play_script {
    int version;
    char path[1024];        /* the script file ("" for memory) */
    char dir[1024];         /* its folder: relative paths resolve against it */
    char name[128];
    char scene[1024];       /* resolved scene path, or "default" */
    double step;            /* fixed time step (s) */
    double duration;        /* last frame time */
    int frames;             /* duration/step + 1 */
    int width, height;
    double fov;             /* 0: the scene camera's */
    bool realtime;          /* "realtime": script time never runs ahead of the wall clock (the runner
                               waits; background work such as relighting sees time pass) */
    cu_play_camera_kind camera;
    cu_play_key *keys;
    int key_count;
    cu_play_orbit orbit;
    cu_play_step *steps;
    int step_count;
    cu_doc doc;          /* kept: cu_play_set nodes point into it */
} cu_play_script;

/* Parse and validate. Bad input: CU_EXIT_INPUT and err = "file:line:col: what". paths: where the
 * "scene" and "golden" names may lead (core/util.h cu_path_policy: whether they stay inside the
 * asset root, and the shipped assets tree whose scripts may name files up to its top; NULL: the
 * zero policy, any name). */
cu_status cu_play_script_load_file(cu_play_script *s, const char *path, const cu_path_policy *paths, cu_error *err);
cu_status cu_play_script_load_memory(cu_play_script *s, const char *text, size_t len, const char *name,
                                     const char *dir, const cu_path_policy *paths, cu_error *err);
void cu_play_script_free(cu_play_script *s);

/* Load the scene the script names ("default": the embedded one). */
cu_status cu_play_script_load_scene(const cu_play_script *s, cu_scene *scene, cu_error *err);

/* The camera at script time t (Hermite/Catmull–Rom through the keys, clamped at the ends; or the
 * orbit). `scene` supplies the default camera and the orbit's cloud. */
void cu_play_camera_at(const cu_play_script *s, const cu_scene *scene, double t, double eye[3], double look[3]);

/* Apply an action step to a scene (sun, move/add/remove/edit cloud, bake setting). Unknown cloud
 * names and out-of-range values fail with CU_EXIT_INPUT and the step's position. Other kinds are
 * a no-op. */
cu_status cu_play_apply_action(cu_scene *scene, const cu_play_script *s, const cu_play_step *st, cu_error *err);

/* Write the keys of a JSON object into obj through the reflection table t (numbers, vectors,
 * enums by name, bools, nested structs). Validates ranges; normalises unit vectors. */
cu_status cu_play_apply_set(const cu_doc *doc, const cu_doc_node *set, const cu_type *t, void *obj, cu_error *err);

/* Index of the cloud named `name`, -1 if none. */
int cu_play_find_cloud(const cu_scene *scene, const char *name);

#endif
