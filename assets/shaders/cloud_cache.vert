#version 330 core
// The far-cloud cache (docs/sky_scale.md §5): one triangle covering the screen at the depth u_ndc_z,
// the plane in front of every cached quad, so that terrain nearer than it hides the cache.
uniform float u_ndc_z;
void main() {
    vec2 p = vec2(float((gl_VertexID << 1) & 2), float(gl_VertexID & 2)) * 2.0 - 1.0;
    gl_Position = vec4(p, u_ndc_z, 1.0);
}
