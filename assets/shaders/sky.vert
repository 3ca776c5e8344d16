#version 330 core
// One triangle covering the screen at the far plane (u_far_z: 0 with reversed-Z, 1 otherwise), so
// the sky, drawn after the terrain with a depth test, shades only the pixels the terrain left.
out vec2 v_ndc;
uniform float u_far_z;
void main() {
    vec2 p = vec2(float((gl_VertexID << 1) & 2), float(gl_VertexID & 2)) * 2.0 - 1.0;
    v_ndc = p;
    gl_Position = vec4(p, u_far_z, 1.0);
}
