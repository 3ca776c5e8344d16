#version 330 core
// The far-cloud cache (docs/sky_scale.md §5), three programs:
// CU_CACHE_TERRAIN: depth only;
// CU_CACHE_DEPTH_COPY: the frame's depth copied down to the near quads' lower resolution;
// otherwise: the composite: the cached premultiplied colour seen along this pixel's ray (the cache's
//   camera has this frame's eye; u_reproj maps the window position to the cache's texture
//   coordinates, homogeneous), the nearest texel (the texture's filter), blended "over"; while
//   the orientation is the cache's, the texel is fetched at the pixel's position plus the margin;
//   u_scale: the irradiance times the exposure when the cache was drawn for unit light (a scene
//   whose layers mix their light: the colour is linear in it), else 1.
#ifdef CU_CACHE_TERRAIN
void main() {}
#elif defined(CU_CACHE_DEPTH_COPY)
// the frame's depth at 1/u_div of its size, one sample per pixel (the near quads' target)
uniform sampler2D u_depth;
uniform int u_div;
void main() {
    ivec2 p = min(ivec2(gl_FragCoord.xy) * u_div + u_div / 2, textureSize(u_depth, 0) - 1);
    gl_FragDepth = texelFetch(u_depth, p, 0).r;
}
#else
uniform sampler2D u_cache;
uniform mat3 u_reproj;
uniform ivec2 u_offset; // the cache's orientation is the frame's: the texel is the pixel plus this
uniform int u_aligned;
uniform vec3 u_scale;
out vec4 o_color;
void main() {
    vec4 c;
    if (u_aligned != 0) {
        c = texelFetch(u_cache, ivec2(gl_FragCoord.xy) + u_offset, 0);
    } else {
        vec3 h = u_reproj * vec3(gl_FragCoord.xy, 1.0);
        c = texture(u_cache, h.xy / h.z);
    }
    o_color = vec4(c.rgb * u_scale, c.a);
}
#endif
