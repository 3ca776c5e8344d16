#version 330 core
// The sky as a screen-space grid at the far plane (u_far_z: 0 with reversed-Z, 1 otherwise),
// drawn after the terrain with a depth test, so only the pixels the terrain left are shaded.
// The sky radiance is looked up in the sky LUT (sky.glsl) per grid vertex and interpolated:
// a software rasteriser then spends per pixel only the interpolation and the write. The LUT is
// itself bilinear over 1.4° texels, and the grid's cells (u_grid cells, 20 px at 1280×720, 1.7°
// at a 60° field of view) are as fine, so the picture matches a per-pixel lookup within 1/255
// away from the steep below-horizon falloff (which the terrain hides).
#include "sky.glsl"
uniform vec3 u_cam_right; // right · tan(fov/2) · aspect
uniform vec3 u_cam_up;    // up · tan(fov/2)
uniform vec3 u_cam_fwd;
uniform vec3 u_irradiance;
uniform float u_exposure;
uniform float u_far_z;
uniform ivec2 u_grid;     // cells across, down
uniform float u_horizon_y; // NDC y of the horizon (dir.y = 0); outside [-1, 1] when not on screen
uniform int u_encode;     // 1: output sRGB-encoded colour (direct frames, GL_FRAMEBUFFER_SRGB off)
out vec3 v_color;
// cu_srgb_encode of engine/core/image.c, clamped
float cu_enc(float c) {
    c = clamp(c, 0.0, 1.0);
    return c <= 0.0031308 ? 12.92 * c : 1.055 * pow(c, 1.0 / 2.4) - 0.055;
}
void main() {
    int nx = u_grid.x + 1;
    vec2 p = vec2(float(gl_VertexID % nx), float(gl_VertexID / nx)) / vec2(u_grid) * 2.0 - 1.0;
    // The row nearest the horizon (u_horizon_y: its NDC y, the same across the screen without
    // roll) is moved onto it, so no cell straddles the steep change of the sky at the horizon.
    float cell = 2.0 / float(u_grid.y);
    if (abs(p.y - u_horizon_y) <= 0.5 * cell && abs(p.y) < 1.0) p.y = u_horizon_y;
    vec3 dir = normalize(u_cam_fwd + p.x * u_cam_right + p.y * u_cam_up);
    v_color = cu_sky_fast(dir) * u_irradiance * u_exposure;
    // On a direct frame the sky is encoded here, per vertex, and written raw: the encoding of
    // GL_FRAMEBUFFER_SRGB costs llvmpipe ~2 ms per 1280×720 frame, and interpolating encoded
    // instead of linear colour across a 20 px cell of this smooth gradient differs by < 1/255.
    if (u_encode != 0) v_color = vec3(cu_enc(v_color.r), cu_enc(v_color.g), cu_enc(v_color.b));
    gl_Position = vec4(p, u_far_z, 1.0);
}
