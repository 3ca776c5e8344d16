#version 330 core
// The far-cloud cache (docs/sky_scale.md §5), three programs (CU_CACHE_DEPTH_COPY: as the composite):
// CU_CACHE_TERRAIN: the terrain's depth alone, in the cache's camera (its near plane is the cache's
//   plane, so the terrain nearer than it is clipped away);
// otherwise: one triangle covering the screen at the depth u_ndc_z, the composite's plane.
#ifdef CU_CACHE_TERRAIN
layout(location = 0) in vec3 a_pos;
uniform mat4 u_view_proj; // rotation + projection of the cache's camera
uniform vec3 u_eye;
void main() {
    gl_Position = u_view_proj * vec4(a_pos - u_eye, 1.0);
}
#else
uniform float u_ndc_z;
void main() {
    vec2 p = vec2(float((gl_VertexID << 1) & 2), float(gl_VertexID & 2)) * 2.0 - 1.0;
    gl_Position = vec4(p, u_ndc_z, 1.0);
}
#endif
