/* cloud_components.c — the reflection tables of the module's components (cloud_runtime.h): Cloud,
 * Billboard, CloudViews, Blend, ShadowCaster. The editor, `inspect` and the JSON dumps read them;
 * every field is run-time state (CU_FIELD_NOSAVE), never written to a scene.
 */
#include <stddef.h>

#include "billboard/cloud_runtime.h"

#define F64(T, m, n, doc_) {.name = #m, .type = CU_F_F64, .offset = offsetof(T, m), .count = (n), .min = 1, .max = 0, .doc = doc_, .flags = CU_FIELD_NOSAVE}
#define I32(T, m, n, doc_) {.name = #m, .type = CU_F_I32, .offset = offsetof(T, m), .count = (n), .min = 1, .max = 0, .doc = doc_, .flags = CU_FIELD_NOSAVE}
#define U32(T, m, doc_) {.name = #m, .type = CU_F_U32, .offset = offsetof(T, m), .count = 1, .min = 1, .max = 0, .doc = doc_, .flags = CU_FIELD_NOSAVE}

static const cu_field cloud_fields[] = {
    I32(cu_cloud_c, scene_index, 1, "index of the scene cloud"),
    F64(cu_cloud_c, center, 3, "world centre (m)"),
    F64(cu_cloud_c, radius, 1, "bounding radius (m)"),
    I32(cu_cloud_c, views, 1, "ring views n"),
    F64(cu_cloud_c, view_distance, 1, "ring radius of the bake (m)"),
    F64(cu_cloud_c, bake_elevation, 1, "elevation of the ring observers (deg)"),
};
const cu_type cu_type_cloud_c = {"Cloud", sizeof(cu_cloud_c), cloud_fields, sizeof cloud_fields / sizeof *cloud_fields};

static const cu_field billboard_fields[] = {
    F64(cu_billboard_c, center, 3, "quad centre (m)"),
    F64(cu_billboard_c, half_size, 1, "half side (m)"),
    F64(cu_billboard_c, yaw, 1, "rotation about y toward the observer (deg)"),
    F64(cu_billboard_c, tilt, 1, "tilt toward an observer below, 0..90 (deg)"),
};
const cu_type cu_type_billboard_c = {"Billboard", sizeof(cu_billboard_c), billboard_fields,
                                     sizeof billboard_fields / sizeof *billboard_fields};

static const cu_enum_item views_states[] = {
    {"pending", CU_VIEWS_PENDING}, {"preview", CU_VIEWS_PREVIEW}, {"full", CU_VIEWS_FULL}, {"failed", CU_VIEWS_FAILED}, {NULL, 0}};
static const cu_field views_fields[] = {
    U32(cu_cloud_views_c, set, "view set in the cache"),
    {.name = "state", .type = CU_F_ENUM, .offset = offsetof(cu_cloud_views_c, state), .count = 1, .enums = views_states,
     .doc = "pending, preview (some views), full", .flags = CU_FIELD_NOSAVE},
    I32(cu_cloud_views_c, ready, 1, "ring views baked"),
    I32(cu_cloud_views_c, total, 1, "ring views"),
};
const cu_type cu_type_cloud_views_c = {"CloudViews", sizeof(cu_cloud_views_c), views_fields,
                                       sizeof views_fields / sizeof *views_fields};

static const cu_field blend_fields[] = {
    I32(cu_blend_c, view, 3, "front, near, far view"),
    I32(cu_blend_c, visible, 1, "in the view this frame"),
    F64(cu_blend_c, weight, 3, "their weights"),
    F64(cu_blend_c, under_weight, 1, "under-view weight OB"),
    F64(cu_blend_c, phi, 1, "observer angle (deg)"),
    F64(cu_blend_c, r, 1, "ground distance (m)"),
    F64(cu_blend_c, a, 1, "offset from the front view (deg)"),
    F64(cu_blend_c, e, 1, "elevation behind OB (deg)"),
};
const cu_type cu_type_blend_c = {"Blend", sizeof(cu_blend_c), blend_fields, sizeof blend_fields / sizeof *blend_fields};

static const cu_field shadow_fields[] = {
    F64(cu_shadow_caster_c, min, 2, "footprint min (x, z)"),
    F64(cu_shadow_caster_c, max, 2, "footprint max (x, z)"),
};
const cu_type cu_type_shadow_caster_c = {"ShadowCaster", sizeof(cu_shadow_caster_c), shadow_fields,
                                         sizeof shadow_fields / sizeof *shadow_fields};
