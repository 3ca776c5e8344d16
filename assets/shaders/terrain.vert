#version 330 core
// Terrain: world-space positions, drawn relative to the eye (float precision at kilometre scale).
// Everything that varies slowly over the ground is evaluated here, per vertex (31 m apart on the
// default field), because per-pixel sky and noise are what a software rasteriser cannot afford:
// albedo (height, slope, patch noise), the ambient sky irradiance (SH), the aerial-perspective
// haze colour and its weight. The fragment shader keeps the per-pixel Lambert term and the shadow.
#include "sky.glsl"
layout(location = 0) in vec3 a_pos;
layout(location = 1) in vec3 a_normal;
uniform mat4 u_view_proj; // rotation + projection; translation is done here
uniform vec3 u_eye;
uniform vec3 u_sun;
uniform vec3 u_irradiance;
uniform float u_height;   // terrain amplitude (m)
out vec3 v_world;
out vec3 v_normal;
out vec3 v_albedo_pi;     // albedo / π
out vec3 v_ambient;       // ambient sky irradiance × I0
out vec4 v_haze;          // haze radiance, weight

float cu_hash(vec2 p) { return fract(sin(dot(p, vec2(12.9898, 78.233))) * 43758.5453); }
float cu_vnoise(vec2 p) { // smooth value noise in [0, 1]
    vec2 i = floor(p), f = fract(p);
    vec2 u = f * f * (3.0 - 2.0 * f);
    return mix(mix(cu_hash(i), cu_hash(i + vec2(1, 0)), u.x), mix(cu_hash(i + vec2(0, 1)), cu_hash(i + vec2(1, 1)), u.x), u.y);
}

void main() {
    vec3 n = normalize(a_normal);
    float h = clamp(a_pos.y / max(u_height, 1.0), 0.0, 1.0);
    float slope = 1.0 - n.y;
    float patches = cu_vnoise(a_pos.xz / 700.0) * 0.6 + cu_vnoise(a_pos.xz / 160.0) * 0.4;
    vec3 meadow = vec3(0.09, 0.20, 0.045);
    vec3 dry = vec3(0.30, 0.27, 0.12);
    vec3 rock = vec3(0.36, 0.33, 0.29);
    vec3 albedo = mix(meadow, dry, smoothstep(0.25, 0.85, h + 0.35 * (patches - 0.5)));
    albedo = mix(albedo, rock, smoothstep(0.010, 0.030, slope));
    albedo *= 0.85 + 0.3 * cu_vnoise(a_pos.xz / 90.0);
    v_albedo_pi = albedo / 3.14159265;
    v_ambient = cu_sky_ambient(n, u_sun) * u_irradiance;
    vec3 v = a_pos - u_eye;
    float dist = length(v);
    vec3 vd = v / max(dist, 1e-3);
    v_haze = vec4(cu_sky(normalize(vec3(vd.x, max(vd.y, 0.0) + 0.02, vd.z)), u_sun) * u_irradiance,
                  1.0 - exp(-dist / 40000.0));
    v_world = a_pos;
    v_normal = a_normal;
    gl_Position = u_view_proj * vec4(v, 1.0);
}
