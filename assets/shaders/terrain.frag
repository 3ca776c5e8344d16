#version 330 core
// Terrain shading (SPEC §5), sky.h's convention: ρ/π · (I0·max(0, n·L)·shadow + ambient), then
// aerial perspective toward the horizon sky. u_shadow is the cloud-shadow hook: the fraction of
// sunlight reaching the ground over [origin, origin+extent] in (x, z) (a 1×1 white texture when
// there are no shadows: all lit).
in vec3 v_world;
in vec3 v_normal;
in vec3 v_albedo_pi;
in vec3 v_ambient;
in vec4 v_haze;
uniform vec3 u_sun;
uniform vec3 u_irradiance;
uniform sampler2D u_shadow;
uniform vec2 u_shadow_origin;
uniform vec2 u_shadow_extent;
out vec4 o_color;
void main() {
    vec3 n = normalize(v_normal);
    float lit = texture(u_shadow, (v_world.xz - u_shadow_origin) / u_shadow_extent).r;
    float ndl = max(dot(n, u_sun), 0.0);
    vec3 radiance = v_albedo_pi * (u_irradiance * (ndl * lit) + v_ambient);
    o_color = vec4(mix(radiance, v_haze.rgb, v_haze.a), 1.0);
}
