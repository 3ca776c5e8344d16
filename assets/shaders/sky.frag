#version 330 core
// Sky pass: the view ray through the pixel, looked up in the sky LUT (assets/shaders/sky.glsl).
// Drawn first, depth untouched.
#include "sky.glsl"
in vec2 v_ndc;
uniform vec3 u_cam_right; // right · tan(fov/2) · aspect
uniform vec3 u_cam_up;    // up · tan(fov/2)
uniform vec3 u_cam_fwd;
uniform vec3 u_irradiance;
out vec4 o_color;
void main() {
    vec3 dir = normalize(u_cam_fwd + v_ndc.x * u_cam_right + v_ndc.y * u_cam_up);
    o_color = vec4(cu_sky_fast(dir) * u_irradiance, 1.0);
}
