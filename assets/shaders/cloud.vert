#version 330 core
// Cloud billboards (paper §6.2, docs/contract.md §5.5): one instanced unit quad per cloud, oriented by yaw
// (ground-plane angle of the centre→observer direction) and tilt (toward an observer below).
// n = (cos t cos y, −sin t, cos t sin y), up = (sin t cos y, cos t, sin t sin y), right = up × n.
// Every layer is a slice of a 2D array (docs/sky_scale.md "Layer pools"): its slice and decode are
// instance attributes, so quads whose layers share their arrays draw in one call.
layout(location = 0) in vec2 a_corner;       // (±1, ±1)
layout(location = 1) in vec4 i_center_rot;   // centre, the under view's rotation on the quad
layout(location = 2) in vec4 i_size_yaw_tilt; // half width, half height, yaw, tilt
layout(location = 3) in vec4 i_weights;
layout(location = 4) in vec4 i_box;         // pixels shaded: x0, y0, x1, y1 in window coordinates
layout(location = 5) in vec4 i_fade;        // cross-fade of each layer (cloud.frag's CU_FADE)
layout(location = 6) in vec4 i_slice;       // each layer's slice in its array
layout(location = 7) in vec4 i_prev_slice;  // the same for the layers faded out
layout(location = 8) in mat4 i_decode;      // column k: layer k's decode (cloud.frag's layer())
layout(location = 12) in mat4 i_prev_decode;
uniform mat4 u_view_proj;
uniform vec3 u_eye;
out vec2 v_uv;
out vec2 v_uv_under;
flat out vec4 v_weights;
flat out vec4 v_fade;
flat out vec4 v_box;
flat out vec4 v_slice;
flat out vec4 v_prev_slice;
flat out mat4 v_decode;
flat out mat4 v_prev_decode;
void main() {
    float cy = cos(i_size_yaw_tilt.z), sy = sin(i_size_yaw_tilt.z);
    float ct = cos(i_size_yaw_tilt.w), st = sin(i_size_yaw_tilt.w);
    vec3 n = vec3(ct * cy, -st, ct * sy);
    vec3 up = vec3(st * cy, ct, st * sy);
    vec3 right = cross(up, n);
    vec3 p = i_center_rot.xyz + right * (a_corner.x * i_size_yaw_tilt.x) + up * (a_corner.y * i_size_yaw_tilt.y);
    v_uv = vec2(0.5 + 0.5 * a_corner.x, 0.5 - 0.5 * a_corner.y); // t = 0 is the image's top row
    float cr = cos(i_center_rot.w), sr = sin(i_center_rot.w);
    vec2 ru = vec2(cr * a_corner.x - sr * a_corner.y, sr * a_corner.x + cr * a_corner.y);
    v_uv_under = vec2(0.5 + 0.5 * ru.x, 0.5 - 0.5 * ru.y);
    v_weights = i_weights;
    v_fade = i_fade;
    v_box = i_box;
    v_slice = i_slice;
    v_prev_slice = i_prev_slice;
    v_decode = i_decode;
    v_prev_decode = i_prev_decode;
    gl_Position = u_view_proj * vec4(p - u_eye, 1.0);
}
