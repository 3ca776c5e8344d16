/* cloud_components.c — the reflection tables of the module's components (cloud_runtime.h): Cloud,
 * Billboard, CloudViews, Blend, ShadowCaster. The editor, `inspect` and the JSON dumps read them;
 * every field is run-time state (CU_FIELD_NOSAVE), never written to a scene, with no default,
 * range (min 1 > max 0) or units.
 */
#include <stddef.h>

#include "billboard/cloud_runtime.h"

static const cu_field cloud_fields[] = {
    CU_FIELD_NUM(cu_cloud_c, "scene_index", CU_F_I32, scene_index, 1, 0, 1, 0, NULL, CU_FIELD_NOSAVE,
        "index of the scene cloud"),
    CU_FIELD_NUM(cu_cloud_c, "center", CU_F_F64, center, 3, 0, 1, 0, NULL, CU_FIELD_NOSAVE,
        "world centre (m)"),
    CU_FIELD_NUM(cu_cloud_c, "radius", CU_F_F64, radius, 1, 0, 1, 0, NULL, CU_FIELD_NOSAVE,
        "bounding radius (m)"),
    CU_FIELD_NUM(cu_cloud_c, "views", CU_F_I32, views, 1, 0, 1, 0, NULL, CU_FIELD_NOSAVE,
        "ring views n"),
    CU_FIELD_NUM(cu_cloud_c, "view_distance", CU_F_F64, view_distance, 1, 0, 1, 0, NULL, CU_FIELD_NOSAVE,
        "ring radius of the bake (m)"),
    CU_FIELD_NUM(cu_cloud_c, "bake_elevation", CU_F_F64, bake_elevation, 1, 0, 1, 0, NULL, CU_FIELD_NOSAVE,
        "elevation of the ring observers (deg)"),
};
CU_TYPE(cu_type_cloud_c, cu_cloud_c, "Cloud", cloud_fields);

static const cu_field billboard_fields[] = {
    CU_FIELD_NUM(cu_billboard_c, "center", CU_F_F64, center, 3, 0, 1, 0, NULL, CU_FIELD_NOSAVE,
        "quad centre (m)"),
    CU_FIELD_NUM(cu_billboard_c, "half_size", CU_F_F64, half_size, 1, 0, 1, 0, NULL, CU_FIELD_NOSAVE,
        "half side (m)"),
    CU_FIELD_NUM(cu_billboard_c, "yaw", CU_F_F64, yaw, 1, 0, 1, 0, NULL, CU_FIELD_NOSAVE,
        "rotation about y toward the observer (deg)"),
    CU_FIELD_NUM(cu_billboard_c, "tilt", CU_F_F64, tilt, 1, 0, 1, 0, NULL, CU_FIELD_NOSAVE,
        "tilt toward an observer below, 0..90 (deg)"),
};
CU_TYPE(cu_type_billboard_c, cu_billboard_c, "Billboard", billboard_fields);

static const cu_enum_item views_states[] = {
    {"pending", CU_VIEWS_PENDING}, {"preview", CU_VIEWS_PREVIEW}, {"full", CU_VIEWS_FULL}, {"failed", CU_VIEWS_FAILED}, {NULL, 0}};
static const cu_field views_fields[] = {
    CU_FIELD_NUM(cu_cloud_views_c, "set", CU_F_U32, set, 1, 0, 1, 0, NULL, CU_FIELD_NOSAVE,
        "view set in the cache"),
    CU_FIELD_ENUM(cu_cloud_views_c, "state", state, views_states, 0, CU_FIELD_NOSAVE,
        "pending, preview (some views), full"),
    CU_FIELD_NUM(cu_cloud_views_c, "ready", CU_F_I32, ready, 1, 0, 1, 0, NULL, CU_FIELD_NOSAVE,
        "ring views baked"),
    CU_FIELD_NUM(cu_cloud_views_c, "total", CU_F_I32, total, 1, 0, 1, 0, NULL, CU_FIELD_NOSAVE,
        "ring views"),
};
CU_TYPE(cu_type_cloud_views_c, cu_cloud_views_c, "CloudViews", views_fields);

static const cu_field blend_fields[] = {
    CU_FIELD_NUM(cu_blend_c, "view", CU_F_I32, view, 3, 0, 1, 0, NULL, CU_FIELD_NOSAVE,
        "front, near, far view"),
    CU_FIELD_NUM(cu_blend_c, "visible", CU_F_I32, visible, 1, 0, 1, 0, NULL, CU_FIELD_NOSAVE,
        "in the view this frame"),
    CU_FIELD_NUM(cu_blend_c, "weight", CU_F_F64, weight, 3, 0, 1, 0, NULL, CU_FIELD_NOSAVE,
        "their weights"),
    CU_FIELD_NUM(cu_blend_c, "under_weight", CU_F_F64, under_weight, 1, 0, 1, 0, NULL, CU_FIELD_NOSAVE,
        "under-view weight OB"),
    CU_FIELD_NUM(cu_blend_c, "phi", CU_F_F64, phi, 1, 0, 1, 0, NULL, CU_FIELD_NOSAVE,
        "observer angle (deg)"),
    CU_FIELD_NUM(cu_blend_c, "r", CU_F_F64, r, 1, 0, 1, 0, NULL, CU_FIELD_NOSAVE,
        "ground distance (m)"),
    CU_FIELD_NUM(cu_blend_c, "a", CU_F_F64, a, 1, 0, 1, 0, NULL, CU_FIELD_NOSAVE,
        "offset from the front view (deg)"),
    CU_FIELD_NUM(cu_blend_c, "e", CU_F_F64, e, 1, 0, 1, 0, NULL, CU_FIELD_NOSAVE,
        "elevation behind OB (deg)"),
};
CU_TYPE(cu_type_blend_c, cu_blend_c, "Blend", blend_fields);

static const cu_field shadow_fields[] = {
    CU_FIELD_NUM(cu_shadow_caster_c, "min", CU_F_F64, min, 2, 0, 1, 0, NULL, CU_FIELD_NOSAVE,
        "footprint min (x, z)"),
    CU_FIELD_NUM(cu_shadow_caster_c, "max", CU_F_F64, max, 2, 0, 1, 0, NULL, CU_FIELD_NOSAVE,
        "footprint max (x, z)"),
};
CU_TYPE(cu_type_shadow_caster_c, cu_shadow_caster_c, "ShadowCaster", shadow_fields);
