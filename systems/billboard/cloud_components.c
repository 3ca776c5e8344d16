/* cloud_components.c — the reflection tables of the module's components (cloud_runtime.h): Cloud,
 * Billboard, CloudViews, Blend, ShadowCaster. The editor, `inspect` and the JSON dumps read them;
 * every field is run-time state (CU_FIELD_NOSAVE), never written to a scene, with no default,
 * range (min 1 > max 0) or units.
 */
#include <stddef.h>

#include "billboard/cloud_runtime.h"

/* One run-time number: n scalars of type ft, no default, no range, no units, never saved. */
#define RUN_NUM(T, name, ft, member, n, doc) CU_FIELD_NUM(T, name, ft, member, n, 0, 1, 0, NULL, CU_FIELD_NOSAVE, doc)

static const cu_field cloud_fields[] = {
    RUN_NUM(cu_cloud_c, "scene_index", CU_F_I32, scene_index, 1, "index of the scene cloud"),
    RUN_NUM(cu_cloud_c, "center", CU_F_F64, center, 3, "world centre (m)"),
    RUN_NUM(cu_cloud_c, "radius", CU_F_F64, radius, 1, "bounding radius (m)"),
    RUN_NUM(cu_cloud_c, "views", CU_F_I32, views, 1, "ring views n"),
    RUN_NUM(cu_cloud_c, "view_distance", CU_F_F64, view_distance, 1, "ring radius of the bake (m)"),
    RUN_NUM(cu_cloud_c, "bake_elevation", CU_F_F64, bake_elevation, 1, "elevation of the ring observers (deg)"),
};
CU_TYPE(cu_type_cloud_c, cu_cloud_c, "Cloud", cloud_fields);

static const cu_field billboard_fields[] = {
    RUN_NUM(cu_billboard_c, "center", CU_F_F64, center, 3, "quad centre (m)"),
    RUN_NUM(cu_billboard_c, "half_size", CU_F_F64, half_size, 1, "half side (m)"),
    RUN_NUM(cu_billboard_c, "yaw", CU_F_F64, yaw, 1, "rotation about y toward the observer (deg)"),
    RUN_NUM(cu_billboard_c, "tilt", CU_F_F64, tilt, 1, "tilt toward an observer below, 0..90 (deg)"),
};
CU_TYPE(cu_type_billboard_c, cu_billboard_c, "Billboard", billboard_fields);

static const cu_enum_item views_states[] = {
    {"pending", CU_VIEWS_PENDING}, {"preview", CU_VIEWS_PREVIEW}, {"full", CU_VIEWS_FULL}, {"failed", CU_VIEWS_FAILED}, {NULL, 0}};
static const cu_field views_fields[] = {
    RUN_NUM(cu_cloud_views_c, "set", CU_F_U32, set, 1, "view set in the cache"),
    CU_FIELD_ENUM(cu_cloud_views_c, "state", state, views_states, 0, CU_FIELD_NOSAVE,
        "pending, preview (some views), full"),
    RUN_NUM(cu_cloud_views_c, "ready", CU_F_I32, ready, 1, "ring views baked"),
    RUN_NUM(cu_cloud_views_c, "total", CU_F_I32, total, 1, "ring views"),
};
CU_TYPE(cu_type_cloud_views_c, cu_cloud_views_c, "CloudViews", views_fields);

static const cu_field blend_fields[] = {
    RUN_NUM(cu_blend_c, "view", CU_F_I32, view, 3, "front, near, far view"),
    RUN_NUM(cu_blend_c, "visible", CU_F_I32, visible, 1, "in the view this frame"),
    RUN_NUM(cu_blend_c, "weight", CU_F_F64, weight, 3, "their weights"),
    RUN_NUM(cu_blend_c, "under_weight", CU_F_F64, under_weight, 1, "under-view weight OB"),
    RUN_NUM(cu_blend_c, "phi", CU_F_F64, phi, 1, "observer angle (deg)"),
    RUN_NUM(cu_blend_c, "r", CU_F_F64, r, 1, "ground distance (m)"),
    RUN_NUM(cu_blend_c, "a", CU_F_F64, a, 1, "offset from the front view (deg)"),
    RUN_NUM(cu_blend_c, "e", CU_F_F64, e, 1, "elevation behind OB (deg)"),
};
CU_TYPE(cu_type_blend_c, cu_blend_c, "Blend", blend_fields);

static const cu_field shadow_fields[] = {
    RUN_NUM(cu_shadow_caster_c, "min", CU_F_F64, min, 2, "footprint min (x, z)"),
    RUN_NUM(cu_shadow_caster_c, "max", CU_F_F64, max, 2, "footprint max (x, z)"),
};
CU_TYPE(cu_type_shadow_caster_c, cu_shadow_caster_c, "ShadowCaster", shadow_fields);
