#version 330 core
// Present: premultiplied linear HDR → straight sRGB 8-bit (clamped; the same encoding as
// cu_srgb_encode in engine/core/image.c, so headless frames compare with CPU renders).
in vec2 v_ndc;
uniform sampler2D u_hdr;
uniform float u_exposure;
out vec4 o_color;
float enc(float c) {
    c = clamp(c, 0.0, 1.0);
    return c <= 0.0031308 ? 12.92 * c : 1.055 * pow(c, 1.0 / 2.4) - 0.055;
}
void main() {
    vec4 p = texelFetch(u_hdr, ivec2(gl_FragCoord.xy), 0);
    float a = clamp(p.a, 0.0, 1.0);
    vec3 s = a > 1e-6 ? p.rgb * u_exposure / a : vec3(0.0);
    o_color = vec4(enc(s.r), enc(s.g), enc(s.b), a);
}
