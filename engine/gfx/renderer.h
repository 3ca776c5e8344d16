/* renderer.h — one frame of the run-time picture: sky, sunlit terrain, cloud billboards.
 *
 * Passes (gl_renderer.c). A frame with a sky (and no flat background, no `hdr`) is *direct*: drawn
 * straight into the target's 8-bit sRGB copy with GL_FRAMEBUFFER_SRGB (linear blending, encoding
 * on write), each shader applying the exposure; other frames go into the HDR target
 * (premultiplied linear RGBA16F + float depth) and through the present pass.
 *   0. sky LUT the analytic sky (assets/shaders/sky.glsl, mirroring systems/terrain/sky.h) into a
 *              256×128 lat-long texture, only when the sky or the sun changed;
 *   1. terrain Lambert sun term × cloud-shadow factor + ambient sky term (sky.h's convention
 *              ρ/π·(I0·max(0,n·L)·shadow + ambient)), aerial perspective toward the horizon sky,
 *              all per vertex but the shadow; grid meshes drawn in chunks near to far with
 *              frustum culling and distance level of detail (strides 1, 2, 4);
 *   2. sky     a screen grid at the far plane, depth-tested, so only pixels the terrain left are
 *              shaded: the view ray looked up in the sky LUT per grid vertex (and sRGB-encoded
 *              there on a direct frame);
 *   3. clouds  one quad per cloud (paper §6.2–6.3, docs/contract.md §5), sorted back to front by distance of
 *              its centre from the eye, drawn as instanced quads (consecutive clouds sharing the
 *              same four layer textures go in one draw) with premultiplied "over"
 *              (glBlendFunc(GL_ONE, GL_ONE_MINUS_SRC_ALPHA)); the fragment shader forms the convex
 *              combination Σ w_k·layer_k of the premultiplied layers. Depth-tested, not written.
 *              While the view holds, the farthest of them come from the far-cloud cache instead
 *              (cu_renderer_set_cloud_cache below): one composite pass, then the rest directly;
 *   4. present (HDR frames) clamp, un-premultiply, sRGB-encode (the formula of core/image.h) into
 *              the target's 8-bit copy. For a window the 8-bit copy is then blitted into the
 *              default framebuffer.
 *
 * Depth: reversed-Z (glClipControl(GL_LOWER_LEFT, GL_ZERO_TO_ONE), 32-bit float depth, clear 0,
 * GL_GREATER): float precision is densest near 0, which reversed-Z maps to the far plane, so the
 * near 0.5 m … far 200 km range of a kilometre-scale landscape has no z-fighting. Without
 * glClipControl (GL < 4.5 and no ARB_clip_control) a conventional depth range is used.
 *
 * Quad orientation (yaw, tilt, docs/contract.md §5.5): the quad's normal is
 *   n = (cos tilt·cos yaw, −sin tilt, cos tilt·sin yaw),
 * i.e. yaw is the ground-plane angle φ = atan2(z, x) of the centre→observer direction and tilt
 * turns the quad to face an observer below; image up is u = (sin tilt·cos yaw, cos tilt,
 * sin tilt·sin yaw) and image right is r = u × n (the right of an observer looking along −n).
 * Layer texture t = 0 is the image's top row (cu_texture_desc.data row 0).
 */
#ifndef CU_RENDERER_H
#define CU_RENDERER_H

#include "gfx/gfx.h"

#define CU_CLOUD_LAYERS 4

typedef struct cu_cloud_quad {
    float center[3];    /* world metres */
    float half_size[2]; /* half width, half height (metres) */
    float yaw, tilt;    /* radians, see above */
    cu_texture layers[CU_CLOUD_LAYERS]; /* 0 or not VALID: that layer contributes nothing */
    float weights[CU_CLOUD_LAYERS];     /* convex weights (sum 1) */
    float under_rotation; /* layer 3 (the world-fixed under view) is sampled at the
                             quad coordinates rotated by this angle (radians) about the centre;
                             0 = the same uv as the other layers */
    /* cross-fade (a relit layer replacing an older one, docs/time_of_day.md): layer k draws
     * (1 − fade[k])·layers[k] + fade[k]·prev[k] with its weight; fade 0 (or no prev): none */
    cu_texture prev[CU_CLOUD_LAYERS];
    float fade[CU_CLOUD_LAYERS];
} cu_cloud_quad;

/* The view-independent part of the analytic sky (systems/terrain/sky.h's cu_sky, copied by the
 * caller so engine/ does not depend on systems/); the GLSL in assets/shaders/sky.glsl evaluates
 * the per-direction part. valid = false: a built-in gradient that follows the sun. */
typedef struct cu_sky_params {
    bool valid;
    float perez[3][5];  /* A..E for Y, x, y */
    float zenith[3];    /* Yz, xz, yz */
    float norm[3];      /* 1 / F(0, θs) */
    float sun_eval[3];  /* the sun used by the Perez terms */
    float scale;        /* exposure × night */
    float sh[9][3];     /* irradiance SH coefficients */
    float ambient_scale;/* CU_SKY_PHYSICAL_SCALE / exposure */
} cu_sky_params;

typedef struct cu_view_desc {
    double eye[3], look[3];
    double fov;        /* vertical degrees; 0: 60 */
    double near_plane; /* 0: 0.5 m */
    double far_plane;  /* 0: 200 km */
} cu_view_desc;

typedef struct cu_frame_desc {
    cu_view_desc view;
    double sun_direction[3];  /* toward the sun (normalised here) */
    double sun_irradiance[3]; /* 0,0,0: 1,1,1 */
    cu_sky_params sky;
    cu_mesh terrain;          /* 0: no terrain */
    double terrain_height;    /* amplitude in metres (albedo by height); 0: 400 */
    /* Cloud-shadow hook: a single-channel texture of the fraction of sunlight reaching the ground,
     * covering the world rectangle [origin, origin+extent] in (x, z). 0: all lit. */
    cu_texture shadow;
    double shadow_origin[2], shadow_extent[2];
    const cu_cloud_quad *clouds;
    int cloud_count;
    /* The clouds' layers hold the sun's light per unit I0, a unit sky's and a unit ground's in R, G, B
     * (docs/time_of_day.md §7): drawn as I0·R + cloud_sky·G + cloud_ground·B (linear RGB radiances).
     * false: grey layers per unit I0, drawn as I0·rgb. */
    bool cloud_split;
    double cloud_sky[3], cloud_ground[3];
    bool no_sky, no_terrain;  /* clouds alone over a transparent background (the --float output) */
    bool use_background;      /* a flat background instead of the sky (tests, editor) */
    float background[4];      /* premultiplied linear RGBA */
    double exposure;          /* multiplies radiance before encoding; 0: 1 */
    bool hdr;                 /* draw through the HDR target + present pass even when the frame is opaque
                                 (so cu_gfx_target_read_image can read it); see "direct frames" above */
} cu_frame_desc;

/* Loads the shaders and makes the fixed buffers. Needs cu_gfx_setup first. */
cu_status cu_renderer_setup(cu_error *err);
void cu_renderer_shutdown(void);
/* Draw a frame into target (its sRGB 8-bit copy, and the HDR colour unless the frame is direct). With
 * a 0 target, draw into an internal target of size w×h and blit it into the default framebuffer
 * (a window). */
cu_status cu_renderer_draw(cu_target target, int w, int h, const cu_frame_desc *frame, cu_error *err);
/* What the last cu_renderer_draw drew of the terrain: chunk draws (the far skirt counts as one)
 * and triangles (skirts included). For benchmarks. */
void cu_renderer_last_terrain(int *chunks, long *triangles);
/* How many of them the shadow map left wholly lit (drawn without the shadow fetch). */
int cu_renderer_last_lit_chunks(void);
/* What the last frame's cloud pass did (gl_renderer.c, plan_quad): quads given, quads skipped as
 * all-zero, quads drawn with three fetches (no under view), quads sampled at level 0 only, quads
 * cut by a scissor box to their content, and the fraction of the quads' screen boxes shaded. */
typedef struct cu_renderer_cloud_stats {
    int quads, empty, three_fetch, magnified, scissored;
    double area_fraction;
    int cached;       /* quads taken from the far-cloud cache (cu_renderer_set_cloud_cache) */
    int cache_builds; /* slices of the cache this frame drew anew (0 when it drew none) */
    int cache_slices; /* slices composited (depth slices of the cached quads, farthest first) */
    int draws;        /* instanced quad draws of the cloud pass (into the frame and the cache) */
    int binds;        /* layer textures bound for them (glBindTexture calls) */
    int split;        /* of the draws, scissored quads drawn alone (their scissor spares many pixels) */
    int near_low;     /* quads drawn at a lower resolution (cu_cloud_cache_desc.near_div) */
} cu_renderer_cloud_stats;
cu_renderer_cloud_stats cu_renderer_last_clouds(void);
/* The renderer's pixel-preserving shortcuts (on by default): the 3-fetch cloud program where the
 * under view's weight is 0, quads scissored to their layers' content, level-0 sampling of wholly
 * magnified quads, the terrain program without the shadow fetch on chunks whose shadow-map
 * texels are all 1.0. Off: every quad
 * and terrain pixel takes the general path (tests compare the two). Returns the previous setting. */
bool cu_renderer_set_shortcuts(bool on);
/* The far-cloud cache (docs/sky_scale.md §5, gl_renderer.c): the farthest quads are drawn once
 * into screen-sized textures (depth slices of the back-to-front order, each reprojected for the
 * camera's turn and translation as a plane at its depth) and composited by one pass each while
 * every cached quad stays within the bound below; near quads are drawn directly on top. Not a
 * pixel-preserving shortcut: a cached frame differs from the direct one by the rounding of its
 * blending (measured in docs/sky_scale.md) and by up to parallax_px of movement. A frame whose
 * orientation differs from the previous frame's is drawn directly (so every first frame of a view
 * is today's), as is every frame with the shortcuts off. Zero fields are the defaults. */
typedef struct cu_cloud_cache_desc {
    bool off;          /* never cache */
    double parallax_px;/* 0: 0.5 — the most a cached quad may have moved on screen since it was cached */
    double weight_tol; /* 0: 1/128 — the most a cached quad's layer weight or fade may have changed */
    int reuse_frames;  /* 0: 8 — a moving eye caches the quads that stay within parallax_px this many
                          frames at its speed of the last frame */
    int slices;        /* 0: 4 — the most depth slices the cached quads are cut into (1: one cache
                          reprojected for the eye's turn and translation as one plane) */
    int near_div;      /* 0 or 1: off — 2…4: on frames of a moving eye that use the cache, runs of quads drawn
                          directly whose texels span half a pixel or more are drawn at 1/near_div
                          of the frame's resolution and composited upsampled in their place
                          (docs/sky_scale.md §5 "Near quads": no measurable gain on llvmpipe yet) */
} cu_cloud_cache_desc;
/* NULL: the defaults. Drops the cache. */
void cu_renderer_set_cloud_cache(const cu_cloud_cache_desc *desc);
/* Column-major 4×4 matrices of the view (for tests and for picking). */
void cu_renderer_view_proj(const cu_view_desc *v, int w, int h, bool reversed_z, float out[16]);

#endif
