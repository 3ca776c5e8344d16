/* scene.h — the scene description (docs/contract.md §7): what a scene file holds, as plain C structs.
 *
 * Every struct here has a reflection table (cu_type_* in scene_types.c) that drives JSON load,
 * save and validation (engine/doc, through scene_io.c) and the editor's panels. Units: metres,
 * degrees in files.
 * A scene is loaded into a cu_scene, instantiated into the ECS world by the systems, and saved
 * back from it. cu_scene_free releases what cu_scene_load allocated.
 */
#ifndef CU_SCENE_H
#define CU_SCENE_H

#include <stdbool.h>
#include <stddef.h>

#include "core/log.h"
#include "ecs/reflect.h"

#define CU_SCENE_VERSION 1
#define CU_NAME_MAX 64

/* Limits; loader rejects values past them with exit 2. */
#define CU_MAX_VOXELS 512
#define CU_MAX_VIEWS 1024
#define CU_MAX_RESOLUTION 4096
#define CU_MAX_ELLIPSOIDS 4096
#define CU_MAX_CLOUDS 100000
#define CU_MAX_SCENE_BYTES (64u << 20)
#define CU_MAX_JSON_DEPTH 64

/* What the light models can do, as the bake settings accept it (the only definition: cloud_light's
 * CU_PATTERN_MAX_ORDERS, CU_PHOTONS_MAX_ORDERS, CU_PHOTONS_MAX_SIDE and CU_PHOTONS_MAX are these). */
#define CU_BAKE_MAX_PATTERN_ORDERS 16   /* orders of the reference pattern */
#define CU_BAKE_MAX_PHOTON_ORDERS 64    /* orders with ms_photons */
#define CU_BAKE_MAX_VIEW_TALLIES 72     /* ms_phase views: ring views + the under view */
/* cells a side of the photons' grid at most: 160³ cells of tallies already take about 200 MB */
#define CU_BAKE_MAX_PHOTON_SIDE 160
#define CU_BAKE_MAX_PHOTONS 10000000    /* about 64 s of one core per cloud at M = 64 */

typedef enum cu_phase_model { CU_PHASE_CORNETTE_SHANKS = 0, CU_PHASE_HENYEY_GREENSTEIN = 1, CU_PHASE_ISOTROPIC = 2 } cu_phase_model;
typedef enum cu_shadow_mode { CU_SHADOWS_PHYSICAL = 0, CU_SHADOWS_PAPER = 1, CU_SHADOWS_OFF = 2 } cu_shadow_mode;
typedef enum cu_blend_mode { CU_BLEND_PAPER = 0, CU_BLEND_LINEAR = 1 } cu_blend_mode;
typedef enum cu_under_mode { CU_UNDER_PAPER = 0, CU_UNDER_CALIBRATED = 1 } cu_under_mode;
/* GPU form of the view layers (docs/sky_scale.md §1): compact luminance + alpha (BC5), BC3, or
 * today's RGBA16F */
typedef enum cu_texture_format { CU_TEXTURE_LA_RGTC = 0, CU_TEXTURE_BC3 = 1, CU_TEXTURE_RGBA16F = 2 } cu_texture_format;
typedef enum cu_absorption_mode { CU_ABSORB_UPSTREAM = 0, CU_ABSORB_EXACT = 1 } cu_absorption_mode;
/* How the ray caster weights multiply scattered light: isotropic (docs/contract.md §3.4), or its angular shape
 * (Henyey–Greenstein lobes per order, cloud_light's cu_light_ms_phase). */
typedef enum cu_ms_phase_mode { CU_MS_ISOTROPIC = 0, CU_MS_LOBES = 1, CU_MS_FLUX = 2, CU_MS_VIEWS = 3 } cu_ms_phase_mode;
/* bake.ms_peak: none (the photons scatter with the phase function itself) or delta-m (its forward
 * peak carried with the unscattered light, docs/light.md §10) or truncated (the peak above
 * bake.ms_peak_angle) */
/* How a bake stores the ambient light (sun.ambient_layout, docs/time_of_day.md §7): mixed into the
 * sun's light at the scene's sun.ambient, or split by source into R, G, B (sun, unit sky, unit ground). */
typedef enum cu_ambient_layout { CU_AMBIENT_MIXED = 0, CU_AMBIENT_SPLIT = 1 } cu_ambient_layout;
typedef enum cu_ms_peak_mode { CU_MS_PEAK_NONE = 0, CU_MS_PEAK_DELTA_M = 1, CU_MS_PEAK_TRUNCATED = 2 } cu_ms_peak_mode;

typedef struct cu_phase_desc {
    int model;        /* cu_phase_model; default cornette-shanks */
    double g;         /* asymmetry, default 0.85, in [-0.999, 0.999] */
    int table_size;   /* 0 = exact evaluation, else entries of the paper's cosine table */
} cu_phase_desc;

typedef struct cu_bake_settings {
    int views;            /* ring views n, default 32 */
    int resolution;       /* pixels per side, default 256 */
    int voxels;           /* cells on the longest side, default 100 */
    int orders;           /* scattering orders M, default 3 */
    int pattern_radius;   /* reference-pattern kernel radius R (voxels), default 4 */
    double view_distance; /* ring radius in metres, default 3000 */
    int absorption;       /* cu_absorption_mode, default upstream */
    double ray_step;      /* ray-cast step in voxels, default 0.5 */
    cu_phase_desc phase;
    /* Beyond the paper, docs/contract.md §3.8 (opt-in; 0 = the paper's model). docs/light.md §3 and §7 measure both. */
    int pattern_far_radius; /* 0 = off; > pattern_radius: multiple scattering also from offsets up to
                               this radius, on blocks of voxels (the pattern's far field) */
    int ms_phase;         /* cu_ms_phase_mode: isotropic (the paper's) or lobes (ms keeps its forward peak) */
    int ms_voxels;        /* 0 = off; else orders 2..M on a coarser grid of about this many cells a side */
    int ms_photons;       /* 0 = the reference pattern; else orders 2..M by tracing this many photons
                             through the cloud (on the ms_voxels grid when set; docs/light.md §9) */
    int ms_peak;          /* cu_ms_peak_mode: none, delta-m or truncated (need ms_photons; docs/light.md §10) */
    double ms_peak_angle; /* truncated: the peak's half-angle, degrees (default 20) */
    double ms_cell;       /* 0 = off; else (with ms_voxels and ms_photons) the ms cells of a cloud are at most
                             this many metres where ms_voxels would give larger ones, with the photons per cell
                             kept (docs/light.md §10, "Session 7, large clouds") */
} cu_bake_settings;

/* The bake rules that span fields (what one field's min/max cannot say: orders past
 * CU_BAKE_MAX_PATTERN_ORDERS need ms_photons, ms_phase "flux" needs ms_photons, a photon grid of
 * at most CU_BAKE_MAX_PHOTON_SIDE cells a side), the only place they are written: NULL when the
 * values are fine, else the key to blame ("orders", "ms_voxels", "ms_phase"), with the message in
 * msg. photon_side is the number of cells a side of the grid the photons are traced on (looked at
 * only when ms_photons > 0); each caller knows it its own way: the settings from voxels and
 * ms_voxels (cu_bake_settings_problem), cloud_light from the grid it was given. */
const char *cu_bake_rules_problem(int orders, int ms_photons, bool ms_flux, int photon_side, char *msg, size_t cap);
/* cu_bake_rules_problem of settings b (photon side: ms_voxels when set and below voxels, else
 * voxels), then the rules of the per-view tallies and the forward-peak scaling (ms_phase "views"
 * and ms_peak need ms_photons; views tally at most CU_BAKE_MAX_VIEW_TALLIES; not both). The scene
 * check and the editor's field edits both use it. */
const char *cu_bake_settings_problem(const cu_bake_settings *b, char *msg, size_t cap);

typedef struct cu_sun_time {
    double hours;    /* local mean solar time 0 … 24 (clock time on the zone's central meridian) */
    double latitude; /* degrees, north positive */
    int day;         /* day of the year 1 … 366 */
} cu_sun_time;

typedef struct cu_sun {
    double direction[3];  /* toward the sun, normalised on load */
    double irradiance[3]; /* RGB, default 1,1,1 */
    /* Beyond the paper, docs/contract.md §3.8 (default 0, 0 = none): uniform ambient radiance per unit I0 of the sky
     * hemisphere and of the ground hemisphere lighting the clouds (bake and reference alike). */
    double ambient[2];
    /* cu_ambient_layout (default mixed): split bakes the sun's, a unit sky's and a unit ground's light
     * into R, G, B of every view, so sun.ambient (and any sky or ground colour) applies at draw time. */
    int ambient_layout; /* cu_ambient_layout */
    /* Optional (docs/scene.md "sun.time"): a time of day that, when present, sets `direction` on load
     * (systems/solar: NOAA/Spencer; +x east, −z north). Absent: direction is as given. */
    bool has_time;
    cu_sun_time time;
} cu_sun;

typedef struct cu_terrain_desc {
    unsigned seed;        /* default 1 */
    double size;          /* side in metres, default 8000 */
    int resolution;       /* samples per side (2^k+1 for diamond-square), default 257 */
    double height;        /* amplitude in metres, default 400 */
    double roughness;     /* in (0,1], default 0.5 */
} cu_terrain_desc;

typedef struct cu_ellipsoid {
    double center[3];     /* relative to the cloud position */
    double radii[3];      /* half-axes, > 0 */
    double density_center;  /* ρc */
    double density_surface; /* ρs */
} cu_ellipsoid;

typedef struct cu_cloud_desc {
    char name[CU_NAME_MAX];
    double position[3];   /* the cloud centre (docs/contract.md §2.3) */
    double yaw;           /* rotation about y in degrees (instances of one model) */
    double extinction;    /* β in 1/m, default 0.01 */
    double albedo;        /* ω, default 1 */
    cu_ellipsoid *ellipsoids;
    int ellipsoid_count;
    bool has_bake;        /* the cloud overrides "bake" */
    cu_bake_settings bake;
    bool has_phase;       /* the cloud overrides "phase" */
    cu_phase_desc phase;
    int field;            /* not a key: 0 = written in the file, k + 1 = made by fields[k] (never saved) */
} cu_cloud_desc;

/* Cloud fields (docs/scene.md "Cloud fields"): many clouds scattered from a few templates. */
#define CU_FIELD_MAX_CLOUDS 10000   /* clouds one field makes at most */
#define CU_FIELD_MAX_TEMPLATES 64
#define CU_FIELD_MAX_HEIGHTS 64
#define CU_FIELD_MAX_ELLIPSOIDS 4000000 /* ellipsoids of all the clouds fields make (about 256 MB) */

typedef struct cu_field_template {
    char cloud[CU_NAME_MAX];  /* name of a cloud of the scene */
} cu_field_template;

typedef struct cu_field_area {
    double min[2], max[2];    /* x, z of the corners */
} cu_field_area;

typedef struct cu_cloud_field {
    char name[CU_NAME_MAX];   /* its clouds are named NAME-0000, NAME-0001, ... */
    cu_field_template *templates; /* scene clouds used as templates (they stay in the scene) */
    int template_count;
    cu_cloud_desc *clouds;    /* templates given inline (not drawn themselves) */
    int cloud_count;
    unsigned seed;            /* same seed, same clouds on every machine */
    int count;                /* clouds to make (0: by coverage) */
    double coverage;          /* else: fraction of the area covered by the clouds' footprints */
    cu_field_area area;       /* where the centres lie (x, z) */
    double altitude[2];       /* band of the centres' heights */
    int heights;              /* shared heights per template in the band (default 1: its middle) */
    int yaws;                 /* yaw steps of 360°/yaws (default 1: the template's yaw) */
} cu_cloud_field;

typedef struct cu_camera_bounds {
    double min[3], max[3]; /* allowed eye positions */
} cu_camera_bounds;

typedef struct cu_camera_desc {
    double eye[3];
    double look[3];
    double fov;            /* vertical, degrees, default 60 */
    double near_plane, far_plane;
    bool has_bounds;
    cu_camera_bounds bounds;
} cu_camera_desc;

typedef struct cu_runtime_desc {
    int blend;             /* cu_blend_mode */
    int under;             /* cu_under_mode */
    int texture_format;    /* cu_texture_format */
} cu_runtime_desc;

typedef struct cu_scene {
    int version;
    cu_sun sun;
    bool has_terrain;
    cu_terrain_desc terrain;
    int shadows;           /* cu_shadow_mode */
    cu_bake_settings bake;
    cu_runtime_desc runtime;
    cu_cloud_desc *clouds;    /* the file's clouds, then those the fields make (cloud.field > 0) */
    int cloud_count;
    cu_cloud_field *fields;
    int field_count;
    cu_camera_desc camera;
    char path[1024];       /* file it was loaded from ("" = embedded/memory); not saved */
} cu_scene;

/* Reflection tables (scene_types.c). */
extern const cu_type cu_type_scene, cu_type_sun, cu_type_sun_time, cu_type_terrain, cu_type_bake, cu_type_phase,
    cu_type_cloud, cu_type_ellipsoid, cu_type_camera, cu_type_runtime, cu_type_cloud_field;

/* Load from a file / from memory (name is used in messages). On failure returns CU_EXIT_INPUT
 * (or CU_EXIT_IO) and err->msg is "file:line:col: what is wrong". Unknown keys are warnings
 * (logged with tag SCENE). The scene is left zeroed on failure. */
cu_status cu_scene_load_file(cu_scene *s, const char *path, cu_error *err);
cu_status cu_scene_load_memory(cu_scene *s, const char *text, size_t len, const char *name, cu_error *err);
/* The embedded default scene (a valley with several clouds, morning sun). */
cu_status cu_scene_load_default(cu_scene *s, cu_error *err);
const char *cu_scene_default_text(void);
/* Serialise (canonical key order, stable number formatting: load→save→load→save is identical). */
char *cu_scene_to_json(const cu_scene *s); /* malloc'd; caller frees */
cu_status cu_scene_save_file(const cu_scene *s, const char *path, cu_error *err); /* atomic */
void cu_scene_free(cu_scene *s);
/* Cloud fields (scene_fields.c, the one place fields become clouds). cu_scene_fields_expand
 * drops the clouds fields made before (cloud.field > 0) and makes them again from s->fields, after
 * the file's clouds; loading calls it. NULL when fine, else the key to blame (of fields[*bad],
 * "" for the field itself; "templates" with *sub the template's index) with the message in msg. */
const char *cu_scene_fields_expand(cu_scene *s, int *bad, int *sub, char *msg, size_t cap);
/* Horizontal area of a cloud's footprint (the union of its ellipsoids' xz ellipses), m². */
double cu_cloud_footprint_area(const cu_cloud_desc *c);
/* The template clouds of field f in order: named ones (scene clouds), then inline ones; NULL for
 * an index past them or a name that is not in the scene. */
const cu_cloud_desc *cu_field_template_cloud(const cu_scene *s, const cu_cloud_field *f, int t);
/* Clouds the file itself holds (cloud.field == 0). */
int cu_scene_authored_clouds(const cu_scene *s);
/* The bake settings that apply to cloud i (the cloud's override or the scene's). */
cu_bake_settings cu_scene_cloud_bake(const cu_scene *s, int i);
/* Default values (resolved through reflection). */
void cu_scene_defaults(cu_scene *s);

#endif
