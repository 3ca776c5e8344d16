#version 330 core
// Sky pass: the radiance interpolated from the grid vertices (sky.vert), times the exposure.
in vec3 v_color;
out vec4 o_color;
void main() { o_color = vec4(v_color, 1.0); }
