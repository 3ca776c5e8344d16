#version 330 core
// The far-cloud cache (docs/sky_scale.md §5), two programs:
// CU_CACHE_DEPTH: the cache's depth from the frame's: terrain nearer than the cache's plane becomes
//   the far plane (it occludes at the composite instead), the rest is kept, so the cached quads are
//   hidden by the far terrain exactly as in the frame;
// otherwise: the composite, the cached premultiplied colour at this pixel, blended "over".
#ifdef CU_CACHE_DEPTH
uniform sampler2D u_depth;
uniform float u_plane;  // window depth of the plane
uniform float u_far;    // window depth of the far plane
uniform int u_reversed; // reversed-Z: nearer is larger
void main() {
    float d = texelFetch(u_depth, ivec2(gl_FragCoord.xy), 0).r;
    bool nearer = u_reversed != 0 ? d > u_plane : d < u_plane;
    gl_FragDepth = nearer ? u_far : d;
}
#else
uniform sampler2D u_cache;
out vec4 o_color;
void main() {
    o_color = texelFetch(u_cache, ivec2(gl_FragCoord.xy), 0);
}
#endif
