/* plan.h — the bake plan: what a scene needs baked and scheduled, what is left out and why
 * (paper §6.1 decides *what* a bake makes, this decides *which of it a scene uses*).
 *
 * Usage:
 *     cu_plan p;
 *     cu_plan_make(&scene, &(cu_plan_inputs){0}, &p, &err);   // zero means default
 *     for each cloud i: p.clouds[i].products (CU_PLAN_RING | CU_PLAN_UNDER | CU_PLAN_TRANS),
 *                       .resolution / .trans_resolution, .settings (the bake settings: the grid
 *                       reduced views are supersampled on), .source / .ring_phi0 (shared set)
 *     the bake:     cu_bake_scene_planned (plan/bake_plan.h) fills cu_bake_desc.select;
 *     the run time: cu_clouds_desc.plan = &p (systems/billboard);
 *     cu_plan_free(&p);
 *
 * The allowed camera: `camera.bounds` of the scene when present; else the terrain square
 * (x, z in ±size/2) or, without terrain, the square ±(largest |x|,|z| + radius of any cloud +
 * the ring's view_distance); heights 0 … CU_PLAN_DEFAULT_MAX_HEIGHT (the free-fly editor camera
 * is not clamped, and 10 km is above any cumulus top). With a script (inputs.script_eye/look)
 * the allowed positions are the script's frames only, with their look directions. The view
 * direction is free with bounds; the frame is inputs.width × inputs.height (default 1280×720)
 * with the scene's vertical fov.
 *
 * Rules (docs/plan.md has the derivations):
 *   visible     a cloud whose billboard (content within R·√2 of the centre) is deeper than the
 *               far plane (eye-space depth, θ up to the half diagonal) from every allowed position
 *               gets no ring views (and no under view for drawing);
 *   shadow      a cloud casts a visible shadow when shadows != off, there is terrain, and its
 *               shadow footprint (bounding sphere along −L onto y in [0, terrain.height]) meets
 *               the terrain square within the far plane of an allowed position; physical shadows
 *               need the transmittance map, paper shadows the under view;
 *   under       drawn only where its blend weight can be > 0 with the cloud on screen: paper mode
 *               OB = max(0, view elevation)/90 (> 0 as soon as the camera may look up at the
 *               cloud); calibrated mode OB = 0 while the centre's elevation e <= eb (the ring's);
 *               a left-out under view therefore has weight exactly 0 in every allowed frame;
 *   resolution  the largest on-screen size P of the bounding sphere (2R/d/tan(fov/2)·H/2 pixels,
 *               times 1/cos²θ for a centre θ off axis, θ up to the frame's half diagonal): the views
 *               get the smallest R/2^j >= max(P, 8) (R the bake resolution, 2^j dividing it) and
 *               are supersampled on R's pixel grid (2^j × 2^j rays per pixel, averaged), so a
 *               reduced view is level j of the full view's mip chain;
 *   sharing     clouds with the same model, bake settings, centre height and sun in object space
 *               (yaw may differ only where the object-space sun agrees, to 1e-9) share one baked
 *               set: the first is baked, the others point at it (source) with ring_phi0 = Δyaw;
 *   systems     terrain (has terrain), clouds (bake dispatch + blend: some cloud is drawn),
 *               shadows (some cloud casts a visible shadow); gl / editor from the build.
 *
 * Estimates come from voxel and pixel counts times per-sample costs calibrated from a measured
 * bake on the development machine (CU_PLAN_COST_*, docs/plan.md); cu_plan_calibrate re-measures.
 *
 * Ownership: cu_plan_make fills *p (cu_plan_free releases it); cu_plan_scene's copy shares the
 * scene's ellipsoids and is released with cu_plan_scene_release (never cu_scene_free).
 */
#ifndef CU_PLAN_H
#define CU_PLAN_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "core/log.h"
#include "scene/scene.h"

#define CU_PLAN_DEFAULT_WIDTH 1280
#define CU_PLAN_DEFAULT_HEIGHT 720
#define CU_PLAN_DEFAULT_MAX_HEIGHT 10000.0
#define CU_PLAN_MIN_RESOLUTION 8

/* Product bits of one cloud. */
enum { CU_PLAN_RING = 1u << 0, CU_PLAN_UNDER = 1u << 1, CU_PLAN_TRANS = 1u << 2,
       CU_PLAN_ALL = CU_PLAN_RING | CU_PLAN_UNDER | CU_PLAN_TRANS };

/* Per-sample costs (seconds) and bytes per voxel/pixel used by the estimates. */
typedef struct cu_plan_costs {
    double generator;   /* s per voxel per ellipsoid */
    double light;       /* s per voxel (pattern + absorption + scattering at orders 3, R 4) */
    double raycast;     /* s per pixel per voxel-side/ray_step (one image) */
    double io;          /* s per pixel (PNG encode + write) */
    int threads;        /* threads of the calibration bake */
    const char *source; /* what they were measured with */
} cu_plan_costs;

/* What the plan is made for; zero means default. */
typedef struct cu_plan_inputs {
    int width, height;          /* frame in pixels; 0 = 1280×720 (or the script's) */
    double fov;                 /* vertical degrees; 0 = the scene camera's */
    double max_height;          /* unbounded camera: highest eye; 0 = CU_PLAN_DEFAULT_MAX_HEIGHT */
    /* A script's camera path: frames eye[i], look[i] (NULL: use the bounds). */
    const double (*script_eye)[3];
    const double (*script_look)[3];
    int script_frames;
    const char *script_name;
    /* Clouds the script edits (moves, reshapes): kept in full, never shared. Indices. */
    const int *script_edited;
    int script_edited_count;
    bool script_edits_sun;      /* a sun action: no sharing, shadows of every cloud kept */
    bool script_edits_bake;     /* a bake_setting action: no resolution reduction */
    bool exact;                 /* no resolution reduction: every view at the bake's resolution
                                   (a reduced view equals a mip level of the full one, so frames
                                   differ only by the GPU's float16 rounding; docs/plan.md) */
    const cu_plan_costs *costs; /* NULL: the built-in calibration */
} cu_plan_inputs;

typedef struct cu_plan_estimate {
    double seconds;             /* bake time */
    double bake_bytes;          /* peak bake memory of the largest cloud (voxel grids + images in flight) */
    double texture_bytes;       /* run-time textures with mipmaps of everything baked: RGBA16F from
                                   cu_plan_estimate_cloud; a plan's in the scene's texture_format */
    double voxels, pixels;      /* pixels: of the images written (PNG, upload, textures) */
    double rays;                /* rays cast (a reduced view casts as many as the full one) */
    int images, sets;           /* images made, baked sets (clouds voxelised and lit) */
} cu_plan_estimate;

typedef struct cu_plan_cloud {
    unsigned products;          /* CU_PLAN_* */
    int views;                  /* ring views made (0 when no CU_PLAN_RING) */
    int resolution;             /* planned pixels per side of the ring and under views */
    int trans_resolution;       /* of the transmittance map (0: none): the bake's, never reduced */
    cu_bake_settings settings;  /* the bake settings; resolution = the full grid the views are cast
                                   on (with sharing the group's largest), a multiple 2^j of
                                   `resolution`: the views are supersampled 2^j × 2^j */
    int source;                 /* -1: baked itself; else index of the cloud whose set it shares */
    double ring_phi0;           /* degrees: world φ of view 0 of the shared set for this instance */
    uint64_t share_key;         /* content hash of model + settings + height + object-space sun */
    bool visible, casts_shadow;
    double min_distance;        /* closest allowed eye to the centre, m */
    double max_elevation;       /* highest elevation of the centre seen from an allowed eye, deg */
    double max_under_weight;    /* largest under weight with the cloud possibly on screen */
    double max_pixels;          /* largest on-screen size, pixels */
    char why_ring[160], why_under[160], why_trans[160], why_resolution[160], why_shared[160];
    cu_plan_estimate est;       /* this cloud's share of the plan (0 when shared / not baked) */
} cu_plan_cloud;

typedef struct cu_plan_system {
    const char *name;
    bool scheduled;
    char why[160];
} cu_plan_system;

#define CU_PLAN_SYSTEMS 6

typedef struct cu_plan {
    int cloud_count;
    cu_plan_cloud *clouds;      /* owned */
    /* the allowed camera */
    char camera_source[32];     /* "bounds", "terrain", "clouds", "script" */
    double cam_min[3], cam_max[3];
    double fov, far_plane;
    int width, height;
    bool exact;                 /* made with inputs.exact */
    cu_plan_system systems[CU_PLAN_SYSTEMS]; /* terrain, clouds, blend, shadows, gl, editor */
    cu_plan_estimate plan;       /* following the plan (views and transmittance at their own resolutions) */
    cu_plan_estimate everything; /* every cloud, every product, the scene's resolution */
    int ring_views, under_views, transmittance_maps, baked_sets;
    cu_plan_costs costs;
} cu_plan;

/* Make the plan. Returns CU_EXIT_INPUT for an unusable scene (err says why). */
cu_status cu_plan_make(const cu_scene *s, const cu_plan_inputs *in, cu_plan *p, cu_error *err);
void cu_plan_free(cu_plan *p);

/* The build's features (CUMULUS_HAVE_GL / CUMULUS_HAVE_EDITOR compile definitions). */
void cu_plan_build_features(bool *gl, bool *editor);
/* The built-in calibration. */
cu_plan_costs cu_plan_default_costs(void);

/* The products and settings the bake must use for cloud i (0 products: bake nothing for it —
 * not visible, or it shares cloud `source`'s set). */
unsigned cu_plan_products(const cu_plan *p, int i);
cu_bake_settings cu_plan_settings(const cu_plan *p, int i);

/* A shallow copy of the scene holding only the clouds that are baked themselves (source -1 and
 * products != 0), each with its planned settings as a bake override: the plan's cloud selection
 * and sharing for a plain cu_bake_scene (every product at the full resolution; the products and
 * resolutions go through cu_bake_desc.select, which cu_bake_scene_planned fills). index_out (may be NULL, cloud_count entries) maps scene cloud → copy
 * index (-1 if absent). Release with cu_plan_scene_release. */
cu_status cu_plan_scene(const cu_plan *p, const cu_scene *s, cu_scene *out, int *index_out, cu_error *err);
void cu_plan_scene_release(cu_scene *out);

/* Estimated seconds and bytes of baking cloud c with settings st and these products: the views
 * at view_resolution (0: st->resolution; a smaller one is supersampled on st->resolution's grid,
 * so it costs the same rays and fewer written pixels), the transmittance map at trans_resolution
 * (0: st->resolution). */
cu_plan_estimate cu_plan_estimate_cloud(const cu_cloud_desc *c, const cu_bake_settings *st, unsigned products,
                                        int view_resolution, int trans_resolution, const cu_plan_costs *k);

/* Measure the costs with a bake into tmp_dir: of `scene` (NULL: one built-in two-ellipsoid cloud,
 * 8 views), with the voxels/res overrides (0 = the scene's); generic_loop: cu_bake_desc's. */
cu_status cu_plan_calibrate(const cu_scene *scene, const char *tmp_dir, int voxels, int res, int threads,
                            bool generic_loop, cu_plan_costs *out, cu_error *err);

/* JSON text of the plan (malloc'd; caller frees) and a human-readable report to f. */
char *cu_plan_to_json(const cu_plan *p, const cu_scene *s);
void cu_plan_print(const cu_plan *p, const cu_scene *s, void *file /* FILE* */);

#endif
