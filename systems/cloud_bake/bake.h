/* bake.h — the cloud bake: views, images, manifest and cache (paper §6.1, docs/contract.md §4 and §6).
 *
 * The paper renders each cloud once per observer position in a pre-processing step and maps the
 * images onto billboards at run time. A bake of one cloud is: the generator (cloud_model), the
 * light transport (cloud_light), then the projection (raycast.h) for
 *   - n ring views: observer i on the ground (y = 0) at φ_i = i·360°/n on a circle of radius
 *     view_distance about the centre's ground projection, looking at the cloud centre; the
 *     projection plane passes through the centre, perpendicular to the view direction, square,
 *     of side 2R (R = bounding radius): a perspective camera with tan(fov/2) = R/d, d = |eye − C|;
 *   - the under view: observer on the ground straight below the centre, looking up (+y), image
 *     up = +z, sized the same way;
 *   - the sun transmittance map: orthographic along −L over a 2R square about the centre,
 *     perpendicular to L, storing exp(−τ) of the whole cloud (RGB, alpha 1); the manifest gives
 *     its world mapping so shadows can project it onto any terrain point.
 * The cloud's yaw rotates object space about y (raycast.h: cu_yaw_to_object); observers and the
 * sun are rotated into object space, so the baked images are in world orientation.
 *
 * Files: DIR/manifest.json (docs/contract.md §6.5 shape plus placement keys) and per cloud a folder
 * cloud_<i>_<name>/ with view_<k>.png, under.png, transmittance.png (+ .pfm/_alpha.pfm with
 * --float). Every file is written atomically. The cloud's hash is a 64-bit FNV-1a over everything
 * that changes its images (see cu_bake_hash, and cu_bake_hash_select with a selection); --cache is
 * the general disk cache (engine/assets/disk_cache.h): one entry per hash whose record holds every
 * file's size and checksum, reused only when every file this bake needs is there and verifies.
 *
 * Selection: cu_bake_desc.select says per cloud which products to make (ring views,
 * under view, transmittance map) and at which resolutions — what a plan keeps (bake_plan.h fills
 * it from cu_plan_make). A product left out is neither cast nor written; its manifest key is null
 * ("under": null, "transmittance": null, "views": []), so the docs/contract.md §6.5 keys are always present.
 */
#ifndef CU_BAKE_H
#define CU_BAKE_H

#include <stdbool.h>
#include <stdint.h>

#include "cloud_bake/raycast.h"
#include "cloud_light/light.h"
#include "cloud_light/phase.h"
#include "cloud_model/cloud_model.h"
#include "core/cmath.h"
#include "core/image.h"
#include "scene/scene.h"

#define CU_BAKE_FORMAT_VERSION 1

/* Seconds per stage (the paper's Table 1 rows), summed over the clouds that were baked. */
typedef struct cu_bake_timings {
    double generator, pattern, absorption, scattering, raycast, io, total;
    uint64_t samples;    /* ray-cast samples taken */
    int ellipsoids;      /* ellipsoids voxelised */
    int images;          /* images ray cast (views + under + transmittance) */
} cu_bake_timings;

/* A cloud made ready for ray casting: its grid, light field, phase and sample volume, plus its
 * placement in the world. */
typedef struct cu_cloud_volume {
    cu_grid grid;
    cu_light_field light;
    cu_phase phase;
    cu_volume volume;
    cu_v3 position;        /* world centre */
    double yaw;            /* degrees */
    double radius;         /* bounding sphere about the centre, >= 1 m */
    cu_v3 sun_world, sun_object;
    bool sun_visible;      /* sun.y >= 0 */
    double irradiance[3];  /* what its images are rendered at: always 1, 1, 1 (views are per unit I0,
                              the sun's RGB irradiance multiplies them at draw time) */
} cu_cloud_volume;

/* Voxelise, light and prepare one cloud (timings are added to *t when not NULL) on `threads`
 * threads (<= 0: all cores); generic_loop: the ray caster's generic inner loop
 * (cu_volume_desc.generic_loop). Release with cu_cloud_volume_unload. */
cu_status cu_cloud_volume_load(cu_cloud_volume *cv, const cu_cloud_desc *c, const cu_bake_settings *s,
                               const cu_sun *sun, int threads, bool generic_loop, cu_bake_timings *t,
                               cu_error *err);
/* The same, with the per-view tallies of bake.ms_phase "views" toward these world-space eyes
 * (neyes at most CU_BAKE_MAX_VIEW_TALLIES) instead of the bake's ring and under views. */
cu_status cu_cloud_volume_load_toward(cu_cloud_volume *cv, const cu_cloud_desc *c, const cu_bake_settings *s,
                                      const cu_sun *sun, const cu_v3 *eyes, int neyes, int threads, bool generic_loop,
                                      cu_bake_timings *t, cu_error *err);
void cu_cloud_volume_unload(cu_cloud_volume *cv);
/* Relight: a volume for `sun` whose voxel grid is a copy of shape's (voxelised for the same
 * cloud and settings; its grid, placement and ambient light are read, so shape may be unlit; the
 * ambient light is copied when it was lit for the same medium and ambient radiances), lit as
 * cu_cloud_volume_load lights it: the same bytes as a load for that sun, without voxelising
 * (docs/time_of_day.md). Release with cu_cloud_volume_unload. */
cu_status cu_cloud_volume_relight(cu_cloud_volume *cv, const cu_cloud_volume *shape, const cu_cloud_desc *c,
                                  const cu_bake_settings *s, const cu_sun *sun, int threads, bool generic_loop,
                                  cu_bake_timings *t, cu_error *err);
/* Free what depends on the sun (light field, phase, sample volume); the grid, placement and the
 * ambient light (which no sun changes) stay: what cu_cloud_volume_relight reads. */
void cu_cloud_volume_unlight(cu_cloud_volume *cv);
/* Trace a world-space ray through the cloud. */
/* bake.ms_phase "flux": aim the cloud's ms channel at a world eye (cu_volume_aim) before tracing. */
void cu_cloud_volume_aim(cu_cloud_volume *cv, cu_v3 eye, cu_v3 fwd, int threads);
void cu_cloud_volume_trace(const cu_cloud_volume *cv, cu_v3 eye, cu_v3 dir, cu_ray_result *r);

/* One baked view: where it was taken from (world) and its camera in object space. */
typedef struct cu_bake_view {
    int index;             /* ring index; -1 for the under view */
    double phi;            /* degrees in [0, 360) */
    cu_v3 eye;             /* world */
    double fov;            /* vertical degrees */
    cu_camera camera;      /* object space, at the settings' (full) resolution */
    int supersample;       /* 0 or 1: one ray per pixel; k > 1 (a reduced view): the
                              image is camera.width/k pixels wide, each the mean of k×k rays */
} cu_bake_view;

/* Ring view i of n (docs/contract.md §4.1). Fails with CU_EXIT_INPUT when the observer sits on the centre. */
cu_status cu_bake_ring_view(const cu_cloud_desc *c, double radius, const cu_bake_settings *s, int i,
                            cu_bake_view *v, cu_error *err);
/* The under view; fails with CU_EXIT_INPUT when the centre is not above the ground. */
cu_status cu_bake_under_view(const cu_cloud_desc *c, double radius, int resolution, cu_bake_view *v, cu_error *err);

/* Reduce view v to `resolution` pixels per side (a plan's smaller view of a cloud that
 * is never large on screen). When the camera's resolution is a multiple k of it, the camera is
 * kept and the view is supersampled (k×k rays per pixel on the full-resolution grid, averaged):
 * its image equals the full view box-filtered by k, which is what a mipmapped GPU sample of the
 * full view shows once it is minified by k or more (docs/plan.md). Otherwise (not a divisor) the
 * camera is rebuilt at `resolution`, one ray per pixel. A resolution >= the camera's leaves v as it is. */
void cu_bake_view_reduce(cu_bake_view *v, int resolution);
/* Pixels per side of v's image. */
int cu_bake_view_resolution(const cu_bake_view *v);
/* Cast v through the cloud (cu_volume_render, or cu_volume_render_supersampled for a reduced view). */
cu_status cu_bake_view_render(const cu_cloud_volume *cv, const cu_bake_view *v, int threads, cu_image *img,
                              uint64_t *samples, cu_error *err);

/* The sun transmittance map's placement: texel (x, y) covers the world point
 * center + ((x+½)/res·2−1)·(size/2)·right + (1−(y+½)/res·2)·(size/2)·up, along dir = −L. */
typedef struct cu_bake_shadow_map {
    cu_v3 center, right, up, dir;            /* world */
    cu_v3 right_obj, up_obj, dir_obj;        /* object space */
    double size;
    int resolution;
} cu_bake_shadow_map;

void cu_bake_shadow_map_place(const cu_cloud_desc *c, double radius, cu_v3 sun_world, int resolution,
                              cu_bake_shadow_map *m);

/* 64-bit content hash of everything that changes the cloud's images: format version, ellipsoids,
 * extinction, albedo, bake settings and phase, sun direction in object space (not its irradiance: views are per unit I0), the
 * centre's height above the ground and the yaw (they place the observers in object space). The
 * cloud's x/z position and name do not change the images and are not hashed. */
uint64_t cu_bake_hash(const cu_cloud_desc *c, const cu_bake_settings *s, const cu_sun *sun);
/* The ms grid and photons cloud c is baked with (bake.ms_cell, docs/light.md §10 "Session 7, large
 * clouds"): s->ms_voxels and s->ms_photons, or, where the cells would be larger than s->ms_cell
 * metres, the finer grid and the photons that keep as many per cell (true then). */
bool cu_bake_ms_grid(const cu_cloud_desc *c, const cu_bake_settings *s, int *ms_voxels, int *ms_photons);

/* Products of one cloud's bake (the same values as the plan's CU_PLAN_* bits). */
enum { CU_BAKE_RING = 1u << 0, CU_BAKE_UNDER = 1u << 1, CU_BAKE_TRANS = 1u << 2,
       CU_BAKE_ALL = CU_BAKE_RING | CU_BAKE_UNDER | CU_BAKE_TRANS };

/* What to make of one cloud (a plan's choice, systems/plan): the products and the pixels per
 * side of the ring/under views and of the transmittance map (0 = the settings' resolution). */
typedef struct cu_bake_select {
    unsigned products;           /* CU_BAKE_* bits; 0: nothing (the manifest still lists the cloud) */
    int resolution;              /* ring and under views */
    int trans_resolution;        /* transmittance map */
    int source;                  /* 0: its own set; k + 1: it shows cloud k's set (a plan's sharing):
                                    nothing of its own is made, the manifest names cloud k */
    double ring_phi0;            /* with source: world φ of cloud k's view 0 for this instance */
} cu_bake_select;

/* cu_bake_hash extended by the products and both resolutions (each 0 = s->resolution). The full
 * set at the settings' resolution hashes exactly as cu_bake_hash, so caches of a bake without a
 * selection stay valid; any other selection mixes products and resolutions into the hash. */
uint64_t cu_bake_hash_select(const cu_cloud_desc *c, const cu_bake_settings *s, const cu_sun *sun,
                             const cu_bake_select *sel);

/* FNV-1a 64 of a byte string (used for the cache checksums). */
uint64_t cu_fnv1a64(const void *data, size_t n, uint64_t h);
#define CU_FNV_OFFSET 0xcbf29ce484222325ull

typedef void (*cu_bake_progress_fn)(void *user, int done, int total);

/* What to bake and where; zero means "the scene's value" for the overrides. */
typedef struct cu_bake_desc {
    const cu_scene *scene;
    const char *out_dir;         /* required */
    const char *cache_dir;       /* NULL: no cache */
    bool write_float;            /* PFM pairs beside every PNG */
    int threads;                 /* <= 0: all cores */
    int views, resolution, voxels, orders; /* overrides, 0 = scene */
    cu_bake_progress_fn progress; /* called on the caller's thread between images; may be NULL */
    void *progress_user;
    /* Per scene cloud (scene->cloud_count entries) what to make; NULL = every product at the
     * settings' resolution (as before). A product left out is not cast, not written, and its
     * manifest key ("under", "transmittance") is null; no ring views give "views": []. */
    const cu_bake_select *select;
    bool generic_loop;           /* the ray caster's generic inner loop (cu_volume_desc.generic_loop) */
} cu_bake_desc;

typedef struct cu_bake_report {
    cu_bake_timings t;
    int images;                  /* image files (PNG) written or reused */
    int threads;                 /* resolved thread count */
    int cache_hits, cache_misses;
    int clouds;
    /* Per product, images written or reused (ring views, under views, transmittance maps). */
    int ring_views, under_views, transmittance_maps;
} cu_bake_report;

/* Bake every cloud of the scene into d->out_dir and write manifest.json last. Returns 0,
 * CU_EXIT_INPUT (bad settings; err names the cloud) or CU_EXIT_IO. */
cu_status cu_bake_scene(const cu_bake_desc *d, cu_bake_report *r, cu_error *err);

/* The settings that apply to cloud i with the desc's overrides. */
cu_bake_settings cu_bake_settings_for(const cu_bake_desc *d, int i);

#endif
