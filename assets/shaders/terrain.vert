#version 330 core
// Terrain: world-space positions, drawn relative to the eye (float precision at kilometre scale).
// Work is per vertex where the quantity varies slowly over the ground (vertices are 31 m apart on
// the default field), because a software rasteriser cannot afford per-pixel sky: the albedo comes
// precomputed with the mesh, the ambient sky irradiance is the 9-term SH of sky.h, and the
// aerial-perspective haze is one sky-LUT lookup. The fragment shader keeps the per-pixel Lambert
// term and the cloud shadow.
#include "sky.glsl"
layout(location = 0) in vec3 a_pos;
layout(location = 1) in vec3 a_normal;
layout(location = 2) in vec3 a_albedo;   // linear albedo (systems/terrain colours it)
uniform mat4 u_view_proj; // rotation + projection; translation is done here
uniform vec3 u_eye;
uniform vec3 u_sun;
uniform vec3 u_irradiance;
out vec3 v_world;
out vec3 v_normal;
out vec3 v_albedo_pi;     // albedo / π
out vec3 v_ambient;       // ambient sky irradiance × I0
out vec4 v_haze;          // haze radiance, weight
void main() {
    vec3 n = normalize(a_normal);
    v_albedo_pi = a_albedo / 3.14159265;
    v_ambient = cu_sky_ambient(n, u_sun) * u_irradiance;
    vec3 v = a_pos - u_eye;
    float dist = length(v);
    vec3 vd = v / max(dist, 1e-3);
    v_haze = vec4(cu_sky_fast(normalize(vec3(vd.x, max(vd.y, 0.0) + 0.02, vd.z))) * u_irradiance,
                  1.0 - exp(-dist / 40000.0));
    v_world = a_pos;
    v_normal = a_normal;
    gl_Position = u_view_proj * vec4(v, 1.0);
}
