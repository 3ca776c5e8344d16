#version 330 core
// Fills the sky LUT (see sky.glsl): the exact analytic sky at the texel's direction.
#include "sky.glsl"
in vec2 v_uv;
uniform vec3 u_sun;
out vec4 o_color;
void main() { o_color = vec4(cu_sky(cu_sky_lut_dir(v_uv), u_sun), 1.0); }
