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
uniform vec4 u_decode[4]; // per layer (docs/sky_scale.md §1): colour multiplier; w = 1: luminance + alpha in r, g
#ifdef CU_FADE // the variant for quads with a cross-fade: layer k mixes in prev_k by v_fade[k]
flat in vec4 v_fade;
uniform sampler2D u_prev0;
uniform sampler2D u_prev1;
uniform sampler2D u_prev2;
uniform sampler2D u_prev3;
uniform vec4 u_prev_decode[4]; // the decode of each prev_k, as u_decode
#endif
uniform vec3 u_irradiance;
uniform int u_split;    // 1: layers hold sun, unit sky, unit ground light in r, g, b (docs/time_of_day.md §7)
uniform vec3 u_sky;     // u_split: the sky's and the ground's radiance (linear RGB)
uniform vec3 u_ground;
uniform float u_exposure; // the display exposure on a direct frame (linear sRGB blending), else 1
out vec4 o_color;
vec4 layer(vec4 t, vec4 d) { // rgba16f layers: d = (1, 1, 1, 0), t exactly as sampled
    if (d.w > 1.5) return vec4(t.r * d.x, t.g * d.yz, t.g); // split luminance + alpha: sky, ground = alpha · d.yz
    return d.w > 0.5 ? vec4(t.r * d.xyz, t.g) : vec4(t.rgb * d.xyz, t.a);
}
void main() {
#ifdef CU_FADE
    vec4 c = v_weights.x * mix(layer(texture(u_layer0, v_uv), u_decode[0]), layer(texture(u_prev0, v_uv), u_prev_decode[0]), v_fade.x)
           + v_weights.y * mix(layer(texture(u_layer1, v_uv), u_decode[1]), layer(texture(u_prev1, v_uv), u_prev_decode[1]), v_fade.y)
           + v_weights.z * mix(layer(texture(u_layer2, v_uv), u_decode[2]), layer(texture(u_prev2, v_uv), u_prev_decode[2]), v_fade.z)
           + v_weights.w * mix(layer(texture(u_layer3, v_uv_under), u_decode[3]),
                               layer(texture(u_prev3, v_uv_under), u_prev_decode[3]), v_fade.w);
#else
    vec4 c = v_weights.x * layer(texture(u_layer0, v_uv), u_decode[0])
           + v_weights.y * layer(texture(u_layer1, v_uv), u_decode[1])
           + v_weights.z * layer(texture(u_layer2, v_uv), u_decode[2]);
#ifdef CU_UNDER_VIEW // the renderer's variant for quads whose under-view weight is non-zero
    c += v_weights.w * layer(texture(u_layer3, v_uv_under), u_decode[3]);
#endif
#endif
    if (u_split != 0) o_color = vec4((u_irradiance * c.r + u_sky * c.g + u_ground * c.b) * u_exposure, c.a);
    else o_color = vec4(c.rgb * (u_irradiance * u_exposure), c.a);
}
