/* scene_types.c — the reflection tables of the scene structs (docs/contract.md §7; limits: docs/scene.md "Limits").
 *
 * Every key of a scene file is declared here exactly once: its JSON name, C type, offset, count,
 * default, accepted range, units and a one-line doc. engine/doc walks these tables to load,
 * validate and save scenes, `cumulus scene schema` prints them (docs/scene.md), and the editor
 * builds its property panels from them, so the three never drift apart.
 *
 * Ranges are inclusive. Where the model wants an open bound (radii > 0, g in (−1, 1),
 * roughness in (0, 1]) the table uses the nearest meaningful closed bound (1 mm, ±0.999, 0.001).
 * Table order is the canonical key order of saved files, and it matters for loading too: the
 * scene's "bake" is read before "clouds", so a cloud's own "bake" can inherit from it.
 */
#include <stddef.h>

#include "scene/scene.h"
#include "scene/scene_internal.h"

/* Coordinates and lengths: finite and within a planet-sized box, so squares never overflow. */
#define BIG 1e7

static const cu_enum_item phase_models[] = {
    {"cornette-shanks", CU_PHASE_CORNETTE_SHANKS},
    {"henyey-greenstein", CU_PHASE_HENYEY_GREENSTEIN},
    {"isotropic", CU_PHASE_ISOTROPIC},
    {NULL, 0},
};
static const cu_enum_item shadow_modes[] = {
    {"physical", CU_SHADOWS_PHYSICAL}, {"paper", CU_SHADOWS_PAPER}, {"off", CU_SHADOWS_OFF}, {NULL, 0}};
static const cu_enum_item blend_modes[] = {{"paper", CU_BLEND_PAPER}, {"linear", CU_BLEND_LINEAR}, {NULL, 0}};
static const cu_enum_item under_modes[] = {{"paper", CU_UNDER_PAPER}, {"calibrated", CU_UNDER_CALIBRATED}, {NULL, 0}};
static const cu_enum_item texture_formats[] = {
    {"la-rgtc", CU_TEXTURE_LA_RGTC}, {"bc3", CU_TEXTURE_BC3}, {"rgba16f", CU_TEXTURE_RGBA16F}, {NULL, 0}};
static const cu_enum_item absorption_modes[] = {{"upstream", CU_ABSORB_UPSTREAM}, {"exact", CU_ABSORB_EXACT}, {NULL, 0}};
static const cu_enum_item ambient_layouts[] = {{"mixed", CU_AMBIENT_MIXED}, {"split", CU_AMBIENT_SPLIT}, {NULL, 0}};
static const cu_enum_item ms_phase_modes[] = {
    {"isotropic", CU_MS_ISOTROPIC}, {"lobes", CU_MS_LOBES}, {"flux", CU_MS_FLUX}, {"views", CU_MS_VIEWS}, {NULL, 0}};
static const cu_enum_item ms_peak_modes[] = {
    {"none", CU_MS_PEAK_NONE}, {"delta-m", CU_MS_PEAK_DELTA_M}, {"truncated", CU_MS_PEAK_TRUNCATED}, {NULL, 0}};

static const cu_field phase_fields[] = {
    CU_FIELD_ENUM(cu_phase_desc, "model", model, phase_models, CU_PHASE_CORNETTE_SHANKS, 0,
         "phase function (docs/contract.md §3.3; Cornette–Shanks is the paper's)"),
    CU_FIELD_NUM(cu_phase_desc, "g", CU_F_F64, g, 1, 0.85, -0.999, 0.999, "", 0,
        "asymmetry parameter (ignored by isotropic)"),
    CU_FIELD_NUM(cu_phase_desc, "table_size", CU_F_I32, table_size, 1, 0, 0, 65536, "entries", 0,
        "0 = exact evaluation, else entries of the paper's cosine lookup table over 0–180°"),
};
CU_TYPE(cu_type_phase, cu_phase_desc, "phase", phase_fields);

static const cu_field bake_fields[] = {
    CU_FIELD_NUM(cu_bake_settings, "views", CU_F_I32, views, 1, 32, 1, CU_MAX_VIEWS, "views", 0,
        "ring views n around the cloud (docs/contract.md §4.1)"),
    CU_FIELD_NUM(cu_bake_settings, "resolution", CU_F_I32, resolution, 1, 256, 1, CU_MAX_RESOLUTION, "px", 0,
        "pixels per side of every baked view"),
    CU_FIELD_NUM(cu_bake_settings, "voxels", CU_F_I32, voxels, 1, 100, 1, CU_MAX_VOXELS, "voxels", 0,
        "cells on the longest side of the cloud's bounding box (docs/contract.md §2.2)"),
    CU_FIELD_NUM(cu_bake_settings, "orders", CU_F_I32, orders, 1, 3, 1, CU_BAKE_MAX_PHOTON_ORDERS, "", 0,
        "scattering orders M (1 = single scattering only; at most 16 with the reference pattern, 64 with ms_photons)"),
    CU_FIELD_NUM(cu_bake_settings, "pattern_radius", CU_F_I32, pattern_radius, 1, 4, 0, 32, "voxels", 0,
        "radius R of the reference-pattern kernel (docs/contract.md §3.4)"),
    CU_FIELD_NUM(cu_bake_settings, "view_distance", CU_F_F64, view_distance, 1, 3000, 1, BIG, "m", 0,
        "radius of the ring of observers around the cloud centre"),
    CU_FIELD_ENUM(cu_bake_settings, "absorption", absorption, absorption_modes, CU_ABSORB_UPSTREAM, 0,
         "upstream = the paper's recursive absorption, exact = per-voxel march (reference)"),
    CU_FIELD_NUM(cu_bake_settings, "ray_step", CU_F_F64, ray_step, 1, 1.0, 0.01, 16, "voxels", 0,
        "ray-cast step length"),
    CU_FIELD_SUB(cu_bake_settings, "phase", phase, cu_type_phase, 0, 0, "phase function used by the bake"),
    CU_FIELD_NUM(cu_bake_settings, "pattern_far_radius", CU_F_I32, pattern_far_radius, 1, 0, 0, 16, "voxels", CU_FIELD_SKIP_DEFAULT,
        "0 = off (docs/contract.md §3.4); else multiple scattering also from up to this radius, on blocks of "
        "voxels"),
    CU_FIELD_ENUM(cu_bake_settings, "ms_phase", ms_phase, ms_phase_modes, CU_MS_ISOTROPIC, CU_FIELD_SKIP_DEFAULT,
                  "isotropic = the multiple scattering of docs/contract.md §3.4; lobes = its forward-peaked angular shape; flux = its "
                  "first-order angular shape from the photons' net flux per cell; views = tallied per baked view with the "
                  "phase function toward it (both need ms_photons)"),
    CU_FIELD_NUM(cu_bake_settings, "ms_voxels", CU_F_I32, ms_voxels, 1, 0, 0, CU_MAX_VOXELS, "voxels", CU_FIELD_SKIP_DEFAULT,
        "0 = off (docs/contract.md §3.4); else multiple scattering on a coarser grid of this many cells a side "
        "(reaches farther)"),
    CU_FIELD_NUM(cu_bake_settings, "ms_cell", CU_F_F64, ms_cell, 1, 0, 0, 1e6, "m", CU_FIELD_SKIP_DEFAULT,
        "0 = off; else the ms cells are at most this many metres where ms_voxels would make them larger (a large "
        "cloud gets more cells, the photons per cell kept; needs ms_voxels and ms_photons)"),
    CU_FIELD_NUM(cu_bake_settings, "ms_photons", CU_F_I32, ms_photons, 1, 0, 0, CU_BAKE_MAX_PHOTONS, "", CU_FIELD_SKIP_DEFAULT,
        "0 = the reference pattern (docs/contract.md §3.4); else multiple scattering by tracing this many photons through the cloud"),
    CU_FIELD_ENUM(cu_bake_settings, "ms_peak", ms_peak, ms_peak_modes, CU_MS_PEAK_NONE, CU_FIELD_SKIP_DEFAULT,
                  "none; delta-m = the phase function's forward peak travels with the unscattered light; truncated = "
                  "the peak within ms_peak_angle does (need ms_photons)"),
    CU_FIELD_NUM(cu_bake_settings, "ms_peak_angle", CU_F_F64, ms_peak_angle, 1, 20, 1, 90, "deg", CU_FIELD_SKIP_DEFAULT,
        "ms_peak truncated: the forward peak's half-angle"),
};
CU_TYPE(cu_type_bake, cu_bake_settings, "bake", bake_fields);

static const cu_field sun_time_fields[] = {
    CU_FIELD_NUM(cu_sun_time, "hours", CU_F_F64, hours, 1, 12, 0, 24, "h", 0,
        "local mean solar time (clock time on the time zone's central meridian)"),
    CU_FIELD_NUM(cu_sun_time, "latitude", CU_F_F64, latitude, 1, 45, -90, 90, "deg", 0, "latitude, north positive"),
    CU_FIELD_NUM(cu_sun_time, "day", CU_F_I32, day, 1, 172, 1, 366, "", 0, "day of the year (1 = January 1)"),
};
CU_TYPE(cu_type_sun_time, cu_sun_time, "time", sun_time_fields);

static const cu_field sun_fields[] = {
    CU_FIELD_NUM(cu_sun, "direction", CU_F_F64, direction, 3, 0, -BIG, BIG, "", CU_FIELD_UNIT,
        "vector from the scene toward the sun (y > 0 is day; must not be zero); required unless time is given"),
    CU_FIELD_NUM(cu_sun, "irradiance", CU_F_F64, irradiance, 3, 1, 0, 1e6, "", 0,
        "RGB irradiance I0 on a plane perpendicular to the sun"),
    CU_FIELD_NUM(cu_sun, "ambient", CU_F_F64, ambient, 2, 0, 0, 10, "1/sr", CU_FIELD_SKIP_DEFAULT,
        "sky and ground radiance (per unit I0) lighting the clouds besides the sun; 0 = none (docs/contract.md §3.8)"),
    CU_FIELD_ENUM(cu_sun, "ambient_layout", ambient_layout, ambient_layouts, CU_AMBIENT_MIXED, CU_FIELD_SKIP_DEFAULT,
                  "mixed = the ambient light baked in at sun.ambient; split = the sun's, a unit sky's and a unit ground's light "
                  "baked into R, G, B, combined at draw time (docs/time_of_day.md §7)"),
    CU_FIELD_SUB(cu_sun, "time", time, cu_type_sun_time, CU_FIELD_PRESENCE | CU_FIELD_INLINE, offsetof(cu_sun, has_time),
        "optional time of day: sets direction on load (NOAA solar position; +x east, -z north)"),
};
CU_TYPE(cu_type_sun, cu_sun, "sun", sun_fields);

static const cu_field terrain_fields[] = {
    CU_FIELD_NUM(cu_terrain_desc, "seed", CU_F_U32, seed, 1, 1, 0, 4294967295.0, "", 0,
        "height-field seed (same heights on every machine)"),
    CU_FIELD_NUM(cu_terrain_desc, "size", CU_F_F64, size, 1, 8000, 1, BIG, "m", 0,
        "side of the square terrain, centred on the origin"),
    CU_FIELD_NUM(cu_terrain_desc, "resolution", CU_F_I32, resolution, 1, 257, 2, CU_MAX_RESOLUTION + 1, "samples", 0,
        "samples per side (rounded up to 2^k+1 by the terrain)"),
    CU_FIELD_NUM(cu_terrain_desc, "height", CU_F_F64, height, 1, 400, 0, 1e5, "m", 0,
        "height range: heights span 0 … height"),
    CU_FIELD_NUM(cu_terrain_desc, "roughness", CU_F_F64, roughness, 1, 0.5, 0.001, 1, "", 0,
        "diamond-square amplitude factor per level, in (0, 1]"),
};
CU_TYPE(cu_type_terrain, cu_terrain_desc, "terrain", terrain_fields);

static const cu_field ellipsoid_fields[] = {
    CU_FIELD_NUM(cu_ellipsoid, "center", CU_F_F64, center, 3, 0, -BIG, BIG, "m", 0,
        "centre relative to the cloud's position"),
    CU_FIELD_NUM(cu_ellipsoid, "radii", CU_F_F64, radii, 3, 0, 0.001, BIG, "m", CU_FIELD_REQUIRED,
        "half-axes along x, y, z (> 0)"),
    CU_FIELD_NUM(cu_ellipsoid, "density_center", CU_F_F64, density_center, 1, 1, 0, 1000, "", 0,
        "density ρc at the centre (docs/contract.md §2.1)"),
    CU_FIELD_NUM(cu_ellipsoid, "density_surface", CU_F_F64, density_surface, 1, 0.2, 0, 1000, "", 0,
        "density ρs on the surface (linear in between)"),
};
CU_TYPE(cu_type_ellipsoid, cu_ellipsoid, "ellipsoid", ellipsoid_fields);

static const cu_field cloud_fields[] = {
    CU_FIELD_STR(cu_cloud_desc, "name", name, CU_NAME_MAX, CU_FIELD_REQUIRED,
                 "unique name, 1–63 characters from A–Z a–z 0–9 _ - . (not starting with '.'); names output files"),
    CU_FIELD_NUM(cu_cloud_desc, "position", CU_F_F64, position, 3, 0, -BIG, BIG, "m", CU_FIELD_REQUIRED,
        "the cloud centre in world space (views, billboard and polar coordinates use it)"),
    CU_FIELD_NUM(cu_cloud_desc, "yaw", CU_F_F64, yaw, 1, 0, -360, 360, "deg", 0, "rotation about y toward increasing phi (object +x to world +z at 90)"),
    CU_FIELD_NUM(cu_cloud_desc, "extinction", CU_F_F64, extinction, 1, 0.01, 0, 1000, "1/m", 0,
        "extinction coefficient β (σt = β·ρ)"),
    CU_FIELD_NUM(cu_cloud_desc, "albedo", CU_F_F64, albedo, 1, 1, 0, 1, "", 0, "single-scattering albedo ω"),
    CU_FIELD_ARRAY(cu_cloud_desc, "ellipsoids", ellipsoids, ellipsoid_count, cu_type_ellipsoid, CU_MAX_ELLIPSOIDS,
        CU_FIELD_REQUIRED, "the cloud's ellipsoids (1 … 4096)"),
    CU_FIELD_SUB(cu_cloud_desc, "bake", bake, cu_type_bake, CU_FIELD_PRESENCE, offsetof(cu_cloud_desc, has_bake),
        "optional override of the scene's bake settings; keys not given inherit the scene's"),
    CU_FIELD_SUB(cu_cloud_desc, "phase", phase, cu_type_phase, CU_FIELD_PRESENCE, offsetof(cu_cloud_desc, has_phase),
        "optional override of the phase function; keys not given inherit the cloud's bake phase"),
};
CU_TYPE(cu_type_cloud, cu_cloud_desc, "cloud", cloud_fields);

static const cu_field bounds_fields[] = {
    CU_FIELD_NUM(cu_camera_bounds, "min", CU_F_F64, min, 3, 0, -BIG, BIG, "m", CU_FIELD_REQUIRED, "lowest corner"),
    CU_FIELD_NUM(cu_camera_bounds, "max", CU_F_F64, max, 3, 0, -BIG, BIG, "m", CU_FIELD_REQUIRED,
        "highest corner (each component >= min)"),
};
CU_TYPE(cu_type_camera_bounds, cu_camera_bounds, "bounds", bounds_fields);

static const cu_field camera_fields[] = {
    CU_FIELD_NUM(cu_camera_desc, "eye", CU_F_F64, eye, 3, 0, -BIG, BIG, "m", CU_FIELD_REQUIRED, "observer position"),
    CU_FIELD_NUM(cu_camera_desc, "look", CU_F_F64, look, 3, 0, -BIG, BIG, "m", CU_FIELD_REQUIRED,
        "point looked at (differs from eye)"),
    CU_FIELD_NUM(cu_camera_desc, "fov", CU_F_F64, fov, 1, 60, 0.01, 179, "deg", 0, "vertical field of view"),
    CU_FIELD_NUM(cu_camera_desc, "near", CU_F_F64, near_plane, 1, 1, 0.0001, 1e6, "m", 0, "near clipping distance"),
    CU_FIELD_NUM(cu_camera_desc, "far", CU_F_F64, far_plane, 1, 100000, 0.001, 1e8, "m", 0,
        "far clipping distance (> near)"),
    CU_FIELD_SUB(cu_camera_desc, "bounds", bounds, cu_type_camera_bounds, CU_FIELD_PRESENCE,
        offsetof(cu_camera_desc, has_bounds), "optional box the eye is kept in (editor, playthroughs)"),
};
CU_TYPE(cu_type_camera, cu_camera_desc, "camera", camera_fields);

static const cu_field runtime_fields[] = {
    CU_FIELD_ENUM(cu_runtime_desc, "blend", blend, blend_modes, CU_BLEND_PAPER, 0,
         "ring-view blend: paper = triple-layer weights of §6.3, linear = two nearest views"),
    CU_FIELD_ENUM(cu_runtime_desc, "under", under, under_modes, CU_UNDER_PAPER, 0,
         "under-view weight: paper = e/90° of the view direction, calibrated = from the cloud's elevation"),
    CU_FIELD_ENUM(cu_runtime_desc, "texture_format", texture_format, texture_formats, CU_TEXTURE_LA_RGTC, 0,
         "GPU form of the view layers: la-rgtc = luminance + alpha BC5 (1 B/texel), bc3 = BC1 colour + BC4 alpha (1 B/texel), rgba16f = half floats (8 B/texel)"),
};
CU_TYPE(cu_type_runtime, cu_runtime_desc, "runtime", runtime_fields);

static const cu_field field_template_fields[] = {
    CU_FIELD_STR(cu_field_template, "cloud", cloud, CU_NAME_MAX, CU_FIELD_REQUIRED, "name of a cloud of the scene used as a template"),
};
CU_TYPE(cu_type_field_template, cu_field_template, "field template", field_template_fields);

static const cu_field field_area_fields[] = {
    CU_FIELD_NUM(cu_field_area, "min", CU_F_F64, min, 2, 0, -BIG, BIG, "m", CU_FIELD_REQUIRED, "corner x, z with the smallest coordinates"),
    CU_FIELD_NUM(cu_field_area, "max", CU_F_F64, max, 2, 0, -BIG, BIG, "m", CU_FIELD_REQUIRED, "corner x, z with the largest (each > min)"),
};
CU_TYPE(cu_type_field_area, cu_field_area, "field area", field_area_fields);

static const cu_field cloud_field_fields[] = {
    CU_FIELD_STR(cu_cloud_field, "name", name, CU_NAME_MAX - 8, CU_FIELD_REQUIRED, "unique field name; its clouds are named NAME-0000, NAME-0001, ..."),
    CU_FIELD_ARRAY(cu_cloud_field, "templates", templates, template_count, cu_type_field_template, CU_FIELD_MAX_TEMPLATES, CU_FIELD_SKIP_DEFAULT, "scene clouds to scatter (they stay in the scene)"),
    CU_FIELD_ARRAY(cu_cloud_field, "clouds", clouds, cloud_count, cu_type_cloud, CU_FIELD_MAX_TEMPLATES, CU_FIELD_SKIP_DEFAULT, "templates given inline (not drawn themselves; their position is ignored)"),
    CU_FIELD_NUM(cu_cloud_field, "seed", CU_F_U32, seed, 1, 1, 0, 4294967295.0, "", 0, "placement seed (same clouds on every machine)"),
    CU_FIELD_NUM(cu_cloud_field, "count", CU_F_I32, count, 1, 0, 0, CU_FIELD_MAX_CLOUDS, "clouds", CU_FIELD_SKIP_DEFAULT, "clouds to make (give count or coverage)"),
    CU_FIELD_NUM(cu_cloud_field, "coverage", CU_F_F64, coverage, 1, 0, 0, 1, "", CU_FIELD_SKIP_DEFAULT, "fraction of the area covered by the clouds' footprints (give count or coverage)"),
    CU_FIELD_SUB(cu_cloud_field, "area", area, cu_type_field_area, CU_FIELD_REQUIRED, 0, "rectangle of the clouds' centres (x, z)"),
    CU_FIELD_NUM(cu_cloud_field, "altitude", CU_F_F64, altitude, 2, 0, -BIG, BIG, "m", CU_FIELD_REQUIRED, "lowest and highest centre height (lo <= hi)"),
    CU_FIELD_NUM(cu_cloud_field, "heights", CU_F_I32, heights, 1, 1, 1, CU_FIELD_MAX_HEIGHTS, "", 0, "shared heights per template in the band (each one more bake per template; 1 = the band's middle)"),
    CU_FIELD_NUM(cu_cloud_field, "yaws", CU_F_I32, yaws, 1, 1, 1, 360, "", 0, "yaw steps of 360°/yaws added to the template's (each one more bake unless the sun is at the zenith)"),
};
CU_TYPE(cu_type_cloud_field, cu_cloud_field, "cloud field", cloud_field_fields);

static const cu_field scene_fields[] = {
    CU_FIELD_NUM(cu_scene, "version", CU_F_I32, version, 1, CU_SCENE_VERSION, CU_SCENE_VERSION, CU_SCENE_VERSION, "",
        CU_FIELD_REQUIRED, "scene file format version (this build reads 1)"),
    CU_FIELD_SUB(cu_scene, "sun", sun, cu_type_sun, CU_FIELD_REQUIRED, 0, "the sun"),
    CU_FIELD_SUB(cu_scene, "terrain", terrain, cu_type_terrain, CU_FIELD_PRESENCE, offsetof(cu_scene, has_terrain),
        "the height-field terrain; absent means no terrain"),
    CU_FIELD_ENUM(cu_scene, "shadows", shadows, shadow_modes, CU_SHADOWS_PHYSICAL, 0,
         "cloud shadows on the terrain: physical = sun transmittance map, paper = inverted under view, off"),
    CU_FIELD_SUB(cu_scene, "bake", bake, cu_type_bake, 0, 0, "bake settings of every cloud (a cloud may override them)"),
    CU_FIELD_SUB(cu_scene, "runtime", runtime, cu_type_runtime, 0, 0, "run-time blending modes"),
    CU_FIELD_ARRAY(cu_scene, "clouds", clouds, cloud_count, cu_type_cloud, CU_MAX_CLOUDS, 0,
        "the clouds (names unique)"),
    CU_FIELD_ARRAY(cu_scene, "fields", fields, field_count, cu_type_cloud_field, 256, CU_FIELD_SKIP_DEFAULT,
        "cloud fields: many clouds scattered from a few templates (saved as fields, not as clouds)"),
    CU_FIELD_SUB(cu_scene, "camera", camera, cu_type_camera, CU_FIELD_REQUIRED, 0, "the initial camera"),
};
CU_TYPE(cu_type_scene, cu_scene, "scene", scene_fields);
