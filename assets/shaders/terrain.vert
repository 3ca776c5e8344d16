#version 330 core
// Terrain: world-space positions, drawn relative to the eye (float precision at kilometre scale).
// All the lighting is per vertex, because a software rasteriser pays for every varying and
// every operation per pixel, and the quantities vary slowly over the ground (vertices are 62 m
// apart on the default field): the albedo comes precomputed with the mesh, the Lambert term
// max(0, n·L) uses the full-resolution field's normal at the vertex (at every level of detail),
// the ambient sky irradiance is the 9-term SH of sky.h, and the aerial-perspective haze is one
// sky-LUT lookup. The fragment shader keeps only the cloud-shadow lookup, whose texture
// coordinates are linear in the world position and so interpolate exactly.
#include "sky.glsl"
layout(location = 0) in vec3 a_pos;
layout(location = 1) in vec3 a_normal;
layout(location = 2) in vec3 a_albedo;   // linear albedo (systems/terrain colours it)
uniform mat4 u_view_proj; // rotation + projection; translation is done here
uniform vec3 u_eye;
uniform vec3 u_sun;
uniform vec3 u_irradiance;
uniform vec2 u_shadow_origin;
uniform vec2 u_shadow_extent;
uniform float u_exposure; // the display exposure on a direct frame, 1 into the HDR target
// The pixel is mix(sunlit·shadow + skylit, haze, h)·exposure = v_shadowed·shadow + v_rest, so
// two varyings carry it (fewer values to interpolate per pixel).
out vec2 v_shadow_uv;     // where the vertex lies in the cloud-shadow map
out vec3 v_shadowed;      // albedo/π · I0 · max(0, n·L) · (1 − h) · exposure: what the shadow scales
out vec3 v_rest;          // (albedo/π · ambient sky irradiance · I0 · (1 − h) + haze · h) · exposure
void main() {
    vec3 n = normalize(a_normal);
    vec3 albedo_pi = a_albedo / 3.14159265;
    vec3 sunlit = albedo_pi * u_irradiance * max(dot(n, u_sun), 0.0);
    vec3 skylit = albedo_pi * cu_sky_ambient(n, u_sun) * u_irradiance;
    vec3 v = a_pos - u_eye;
    float dist = length(v);
    vec3 vd = v / max(dist, 1e-3);
    vec3 haze = cu_sky_fast(normalize(vec3(vd.x, max(vd.y, 0.0) + 0.02, vd.z))) * u_irradiance;
    float h = 1.0 - exp(-dist / 40000.0);
    v_shadowed = sunlit * ((1.0 - h) * u_exposure);
    v_rest = (skylit * (1.0 - h) + haze * h) * u_exposure;
    v_shadow_uv = (a_pos.xz - u_shadow_origin) / u_shadow_extent;
    gl_Position = u_view_proj * vec4(v, 1.0);
}
