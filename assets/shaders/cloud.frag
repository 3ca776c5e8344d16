#version 330 core
// The blended billboard (docs/contract.md §5.4): the convex combination of up to four premultiplied linear
// layers (three ring views + the under view). Output stays premultiplied; the pipeline blends
// with glBlendFunc(GL_ONE, GL_ONE_MINUS_SRC_ALPHA) ("over").
in vec2 v_uv;
in vec2 v_uv_under; // layer 3, the world-fixed under view
flat in vec4 v_weights;
uniform sampler2D u_layer0;
uniform sampler2D u_layer1;
uniform sampler2D u_layer2;
uniform sampler2D u_layer3;
#ifdef CU_FADE // the variant for quads with a cross-fade: layer k mixes in prev_k by v_fade[k]
flat in vec4 v_fade;
uniform sampler2D u_prev0;
uniform sampler2D u_prev1;
uniform sampler2D u_prev2;
uniform sampler2D u_prev3;
#endif
uniform vec3 u_irradiance;
uniform float u_exposure; // the display exposure on a direct frame (linear sRGB blending), else 1
out vec4 o_color;
void main() {
#ifdef CU_FADE
    vec4 c = v_weights.x * mix(texture(u_layer0, v_uv), texture(u_prev0, v_uv), v_fade.x)
           + v_weights.y * mix(texture(u_layer1, v_uv), texture(u_prev1, v_uv), v_fade.y)
           + v_weights.z * mix(texture(u_layer2, v_uv), texture(u_prev2, v_uv), v_fade.z)
           + v_weights.w * mix(texture(u_layer3, v_uv_under), texture(u_prev3, v_uv_under), v_fade.w);
#else
    vec4 c = v_weights.x * texture(u_layer0, v_uv) + v_weights.y * texture(u_layer1, v_uv)
           + v_weights.z * texture(u_layer2, v_uv);
#ifdef CU_UNDER_VIEW // the renderer's variant for quads whose under-view weight is non-zero
    c += v_weights.w * texture(u_layer3, v_uv_under);
#endif
#endif
    o_color = vec4(c.rgb * (u_irradiance * u_exposure), c.a);
}
