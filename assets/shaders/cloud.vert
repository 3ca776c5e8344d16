#version 330 core
// Cloud billboards (paper §6.2, docs/contract.md §5.5): one instanced unit quad per cloud, oriented by yaw
// (ground-plane angle of the centre→observer direction) and tilt (toward an observer below).
// n = (cos t cos y, −sin t, cos t sin y), up = (sin t cos y, cos t, sin t sin y), right = up × n.
layout(location = 0) in vec2 a_corner;       // (±1, ±1)
layout(location = 1) in vec3 i_center;
layout(location = 2) in vec4 i_size_yaw_tilt; // half width, half height, yaw, tilt
layout(location = 3) in vec4 i_weights;
layout(location = 4) in float i_under_rot;  // the under view's rotation on the quad
layout(location = 5) in vec4 i_fade;        // cross-fade of each layer (cloud.frag's CU_FADE)
uniform mat4 u_view_proj;
uniform vec3 u_eye;
out vec2 v_uv;
out vec2 v_uv_under;
flat out vec4 v_weights;
flat out vec4 v_fade;
void main() {
    float cy = cos(i_size_yaw_tilt.z), sy = sin(i_size_yaw_tilt.z);
    float ct = cos(i_size_yaw_tilt.w), st = sin(i_size_yaw_tilt.w);
    vec3 n = vec3(ct * cy, -st, ct * sy);
    vec3 up = vec3(st * cy, ct, st * sy);
    vec3 right = cross(up, n);
    vec3 p = i_center + right * (a_corner.x * i_size_yaw_tilt.x) + up * (a_corner.y * i_size_yaw_tilt.y);
    v_uv = vec2(0.5 + 0.5 * a_corner.x, 0.5 - 0.5 * a_corner.y); // t = 0 is the image's top row
    float cr = cos(i_under_rot), sr = sin(i_under_rot);
    vec2 ru = vec2(cr * a_corner.x - sr * a_corner.y, sr * a_corner.x + cr * a_corner.y);
    v_uv_under = vec2(0.5 + 0.5 * ru.x, 0.5 - 0.5 * ru.y);
    v_weights = i_weights;
    v_fade = i_fade;
    gl_Position = u_view_proj * vec4(p - u_eye, 1.0);
}
