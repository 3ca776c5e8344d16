#version 330 core
// The blended billboard (docs/contract.md §5.4): the convex combination of up to four premultiplied linear
// layers (three ring views + the under view). Output stays premultiplied; the pipeline blends
// with glBlendFunc(GL_ONE, GL_ONE_MINUS_SRC_ALPHA) ("over"). Each layer is slice v_slice[k] of the
// array bound to u_layerK (docs/sky_scale.md "Layer pools").
in vec2 v_uv;
in vec2 v_uv_under; // layer 3, the world-fixed under view
flat in vec4 v_weights;
flat in vec4 v_box;   // the quad's pixels: outside, every fetch is zero (the renderer's content box)
flat in vec4 v_slice;
flat in mat4 v_decode; // per layer (docs/sky_scale.md §1): colour multiplier; w = 1: luminance + alpha in r, g
uniform sampler2DArray u_layer0;
uniform sampler2DArray u_layer1;
uniform sampler2DArray u_layer2;
uniform sampler2DArray u_layer3;
#ifdef CU_FADE // the variant for quads with a cross-fade: layer k mixes in prev_k by v_fade[k]
flat in vec4 v_fade;
flat in vec4 v_prev_slice;
flat in mat4 v_prev_decode; // the decode of each prev_k, as v_decode
uniform sampler2DArray u_prev0;
uniform sampler2DArray u_prev1;
uniform sampler2DArray u_prev2;
uniform sampler2DArray u_prev3;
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
    if (gl_FragCoord.x < v_box.x || gl_FragCoord.y < v_box.y || gl_FragCoord.x > v_box.z || gl_FragCoord.y > v_box.w)
        discard;
#ifdef CU_FADE
    vec4 c = v_weights.x * mix(layer(texture(u_layer0, vec3(v_uv, v_slice.x)), v_decode[0]),
                               layer(texture(u_prev0, vec3(v_uv, v_prev_slice.x)), v_prev_decode[0]), v_fade.x)
           + v_weights.y * mix(layer(texture(u_layer1, vec3(v_uv, v_slice.y)), v_decode[1]),
                               layer(texture(u_prev1, vec3(v_uv, v_prev_slice.y)), v_prev_decode[1]), v_fade.y)
           + v_weights.z * mix(layer(texture(u_layer2, vec3(v_uv, v_slice.z)), v_decode[2]),
                               layer(texture(u_prev2, vec3(v_uv, v_prev_slice.z)), v_prev_decode[2]), v_fade.z)
           + v_weights.w * mix(layer(texture(u_layer3, vec3(v_uv_under, v_slice.w)), v_decode[3]),
                               layer(texture(u_prev3, vec3(v_uv_under, v_prev_slice.w)), v_prev_decode[3]), v_fade.w);
#else
    vec4 c = v_weights.x * layer(texture(u_layer0, vec3(v_uv, v_slice.x)), v_decode[0])
           + v_weights.y * layer(texture(u_layer1, vec3(v_uv, v_slice.y)), v_decode[1])
           + v_weights.z * layer(texture(u_layer2, vec3(v_uv, v_slice.z)), v_decode[2]);
#ifdef CU_UNDER_VIEW // the renderer's variant for quads whose under-view weight is non-zero
    c += v_weights.w * layer(texture(u_layer3, vec3(v_uv_under, v_slice.w)), v_decode[3]);
#endif
#endif
    if (u_split != 0) o_color = vec4((u_irradiance * c.r + u_sky * c.g + u_ground * c.b) * u_exposure, c.a);
    else o_color = vec4(c.rgb * (u_irradiance * u_exposure), c.a);
}
