/* gl_api.c — the GL side of the embedding API (cumulus/cumulus.h, issue 12): the baked layers as
 * engine/gfx textures, the scene's sky (and optional terrain) through frame/gfx_scene.h, and
 * cumulus_render: the run-time frame of engine/gfx's renderer (paper §6.2–6.4) drawn into
 * cumulus' own target, then composited into the game's framebuffer with one full-screen
 * triangle. The composite copies the target's sRGB 8-bit image (the very bytes `cumulus render`
 * writes to its PNG) with texelFetch, so where the sky is opaque the game's pixels equal
 * `cumulus render`'s exactly. Every GL state the renderer or the composite changes is saved first
 * and restored last (the list is in cumulus.h).
 */
#include <epoxy/gl.h>
#include <stdlib.h>
#include <string.h>

#include "api/api_internal.h"
#include "frame/gfx_scene.h"
#include "billboard_gl/cloud_gpu_gl.h"
#include "gfx/gl_internal.h"

typedef struct api_gl {
    cu_gfx_scene gs;
    bool has_gs;
    cu_target target;
    int tw, th;
    cu_clouds_gl_layers layers; /* the layers' GPU form (the scene's runtime.texture_format) */
} api_gl;

static int g_refs;
static GLuint g_prog, g_vao;
static GLint g_u_tex, g_u_origin, g_u_depth;

static const char *k_vs = "#version 330 core\n"
                          "void main() {\n"
                          "    vec2 p = vec2(float((gl_VertexID << 1) & 2), float(gl_VertexID & 2));\n"
                          "    gl_Position = vec4(p * 2.0 - 1.0, 0.0, 1.0);\n"
                          "}\n";
static const char *k_fs = "#version 330 core\n"
                          "uniform sampler2D u_tex;\n"
                          "uniform ivec2 u_origin;\n"
                          "uniform float u_depth;\n"
                          "out vec4 o;\n"
                          "void main() {\n"
                          "    o = texelFetch(u_tex, ivec2(gl_FragCoord.xy) - u_origin, 0);\n"
                          "    gl_FragDepth = u_depth;\n"
                          "}\n";

static GLuint compile(GLenum type, const char *src, cu_error *err) {
    GLuint s = glCreateShader(type);
    glShaderSource(s, 1, &src, NULL);
    glCompileShader(s);
    GLint ok = 0;
    glGetShaderiv(s, GL_COMPILE_STATUS, &ok);
    if (!ok) {
        char log[256] = {0};
        glGetShaderInfoLog(s, sizeof log - 1, NULL, log);
        cu_error_set(err, CU_EXIT_IO, "API: composite shader: %s", log);
        glDeleteShader(s);
        return 0;
    }
    return s;
}

/* ---- GL state save / restore ------------------------------------------------------------------- */

typedef struct gl_saved {
    GLint draw_fbo, read_fbo, viewport[4], scissor[4], program, vao, array_buffer, active_texture;
    GLint tex2d[4];
    GLboolean blend, depth_test, depth_mask, cull, stencil, scissor_test, srgb, color_mask[4];
    GLint blend_src_rgb, blend_dst_rgb, blend_src_a, blend_dst_a, blend_eq_rgb, blend_eq_a, depth_func;
    GLfloat clear_color[4];
    GLdouble clear_depth;
    GLint clip_origin, clip_depth;
    bool has_clip;
} gl_saved;

static void state_save(gl_saved *s) {
    glGetIntegerv(GL_DRAW_FRAMEBUFFER_BINDING, &s->draw_fbo);
    glGetIntegerv(GL_READ_FRAMEBUFFER_BINDING, &s->read_fbo);
    glGetIntegerv(GL_VIEWPORT, s->viewport);
    glGetIntegerv(GL_SCISSOR_BOX, s->scissor);
    glGetIntegerv(GL_CURRENT_PROGRAM, &s->program);
    glGetIntegerv(GL_VERTEX_ARRAY_BINDING, &s->vao);
    glGetIntegerv(GL_ARRAY_BUFFER_BINDING, &s->array_buffer);
    glGetIntegerv(GL_ACTIVE_TEXTURE, &s->active_texture);
    for (int i = 0; i < 4; i++) {
        glActiveTexture((GLenum)(GL_TEXTURE0 + i));
        glGetIntegerv(GL_TEXTURE_BINDING_2D, &s->tex2d[i]);
    }
    glActiveTexture((GLenum)s->active_texture);
    s->blend = glIsEnabled(GL_BLEND);
    s->depth_test = glIsEnabled(GL_DEPTH_TEST);
    s->cull = glIsEnabled(GL_CULL_FACE);
    s->stencil = glIsEnabled(GL_STENCIL_TEST);
    s->scissor_test = glIsEnabled(GL_SCISSOR_TEST);
    s->srgb = glIsEnabled(GL_FRAMEBUFFER_SRGB);
    glGetBooleanv(GL_DEPTH_WRITEMASK, &s->depth_mask);
    glGetBooleanv(GL_COLOR_WRITEMASK, s->color_mask);
    glGetIntegerv(GL_BLEND_SRC_RGB, &s->blend_src_rgb);
    glGetIntegerv(GL_BLEND_DST_RGB, &s->blend_dst_rgb);
    glGetIntegerv(GL_BLEND_SRC_ALPHA, &s->blend_src_a);
    glGetIntegerv(GL_BLEND_DST_ALPHA, &s->blend_dst_a);
    glGetIntegerv(GL_BLEND_EQUATION_RGB, &s->blend_eq_rgb);
    glGetIntegerv(GL_BLEND_EQUATION_ALPHA, &s->blend_eq_a);
    glGetIntegerv(GL_DEPTH_FUNC, &s->depth_func);
    glGetFloatv(GL_COLOR_CLEAR_VALUE, s->clear_color);
    glGetDoublev(GL_DEPTH_CLEAR_VALUE, &s->clear_depth);
    s->has_clip = epoxy_gl_version() >= 45 || epoxy_has_gl_extension("GL_ARB_clip_control");
    if (s->has_clip) {
        glGetIntegerv(GL_CLIP_ORIGIN, &s->clip_origin);
        glGetIntegerv(GL_CLIP_DEPTH_MODE, &s->clip_depth);
    }
}

static void enable(GLenum cap, GLboolean on) {
    if (on)
        glEnable(cap);
    else
        glDisable(cap);
}

static void state_restore(const gl_saved *s) {
    glBindFramebuffer(GL_DRAW_FRAMEBUFFER, (GLuint)s->draw_fbo);
    glBindFramebuffer(GL_READ_FRAMEBUFFER, (GLuint)s->read_fbo);
    glViewport(s->viewport[0], s->viewport[1], s->viewport[2], s->viewport[3]);
    glScissor(s->scissor[0], s->scissor[1], s->scissor[2], s->scissor[3]);
    glUseProgram((GLuint)s->program);
    glBindVertexArray((GLuint)s->vao);
    glBindBuffer(GL_ARRAY_BUFFER, (GLuint)s->array_buffer);
    for (int i = 0; i < 4; i++) {
        glActiveTexture((GLenum)(GL_TEXTURE0 + i));
        glBindTexture(GL_TEXTURE_2D, (GLuint)s->tex2d[i]);
    }
    glActiveTexture((GLenum)s->active_texture);
    enable(GL_BLEND, s->blend);
    enable(GL_DEPTH_TEST, s->depth_test);
    enable(GL_CULL_FACE, s->cull);
    enable(GL_STENCIL_TEST, s->stencil);
    enable(GL_SCISSOR_TEST, s->scissor_test);
    enable(GL_FRAMEBUFFER_SRGB, s->srgb);
    glDepthMask(s->depth_mask);
    glColorMask(s->color_mask[0], s->color_mask[1], s->color_mask[2], s->color_mask[3]);
    glBlendFuncSeparate((GLenum)s->blend_src_rgb, (GLenum)s->blend_dst_rgb, (GLenum)s->blend_src_a,
                        (GLenum)s->blend_dst_a);
    glBlendEquationSeparate((GLenum)s->blend_eq_rgb, (GLenum)s->blend_eq_a);
    glDepthFunc((GLenum)s->depth_func);
    glClearColor(s->clear_color[0], s->clear_color[1], s->clear_color[2], s->clear_color[3]);
    glClearDepth(s->clear_depth);
    if (s->has_clip) glClipControl((GLenum)s->clip_origin, (GLenum)s->clip_depth);
}

/* ---- setup ------------------------------------------------------------------------------------- */

cu_status api_gl_begin(api_world *a, cu_error *err) {
    api_gl *g = calloc(1, sizeof *g);
    if (!g) {
        cu_error_set(err, CU_EXIT_IO, "API: out of memory");
        return CU_EXIT_IO;
    }
    if (g_refs == 0) {
        gl_saved s;
        state_save(&s);
        /* the documented fallback of cumulus_world_desc.assets_dir: $CUMULUS_ASSETS */
        const char *assets = a->desc.assets_dir ? a->desc.assets_dir : getenv("CUMULUS_ASSETS");
        cu_gfx_desc gd = {.upload_budget = a->desc.upload_budget_bytes, .assets_dir = assets};
        cu_status st = cu_gfx_setup(&gd, err);
        if (!st && (st = cu_renderer_setup(err))) cu_gfx_shutdown();
        if (!st) {
            GLuint vs = compile(GL_VERTEX_SHADER, k_vs, err), fs = vs ? compile(GL_FRAGMENT_SHADER, k_fs, err) : 0;
            if (!vs || !fs) {
                st = CU_EXIT_IO;
            } else {
                g_prog = glCreateProgram();
                glAttachShader(g_prog, vs);
                glAttachShader(g_prog, fs);
                glLinkProgram(g_prog);
                GLint ok = 0;
                glGetProgramiv(g_prog, GL_LINK_STATUS, &ok);
                if (!ok) {
                    cu_error_set(err, CU_EXIT_IO, "API: composite program does not link");
                    glDeleteProgram(g_prog);
                    g_prog = 0;
                    st = CU_EXIT_IO;
                }
            }
            if (vs) glDeleteShader(vs);
            if (fs) glDeleteShader(fs);
            if (st) {
                cu_renderer_shutdown();
                cu_gfx_shutdown();
            }
        }
        if (!st) {
            g_u_tex = glGetUniformLocation(g_prog, "u_tex");
            g_u_origin = glGetUniformLocation(g_prog, "u_origin");
            g_u_depth = glGetUniformLocation(g_prog, "u_depth");
            glGenVertexArrays(1, &g_vao);
        }
        state_restore(&s);
        if (st) {
            free(g);
            return st;
        }
    }
    g_refs++;
    a->gl = g;
    return 0;
}

void api_gl_end(api_world *a) {
    api_gl *g = a->gl;
    if (!g) return;
    api_gl_scene_release(a);
    if (g->target.id) cu_gfx_target_destroy(g->target);
    free(g);
    a->gl = NULL;
    if (--g_refs == 0) {
        glDeleteProgram(g_prog);
        glDeleteVertexArrays(1, &g_vao);
        g_prog = g_vao = 0;
        cu_renderer_shutdown();
        cu_gfx_shutdown();
    }
}

/* ---- textures of the baked layers: the run-time's shared GL table (billboard_gl/cloud_gpu_gl.h) --- */

cu_clouds_gpu api_gl_gpu(api_world *a) {
    api_gl *g = a->gl;
    /* trim: the encoded levels stay on the CPU so that a distant cloud's textures keep only the
     * levels cumulus_render's frame samples (docs/sky_scale.md §2) */
    g->layers = (cu_clouds_gl_layers){.format = a->scene.runtime.texture_format,
                                      .split = a->scene.sun.ambient_layout == CU_AMBIENT_SPLIT, .trim = true};
    return cu_clouds_gpu_gl_layers(&g->layers);
}

cu_status api_gl_scene(api_world *a, cu_error *err) {
    api_gl *g = a->gl;
    api_gl_scene_release(a);
    g->layers.split = a->scene.sun.ambient_layout == CU_AMBIENT_SPLIT; /* the layers baked from now on */
    cu_status st = cu_gfx_scene_make(&g->gs, &a->scene, NULL, err); /* the API draws its clouds itself */
    g->has_gs = st == 0;
    return st;
}

void api_gl_scene_release(api_world *a) {
    api_gl *g = a->gl;
    if (!g || !g->has_gs) return;
    cu_gfx_scene_destroy(&g->gs);
    g->has_gs = false;
}

/* ---- render ------------------------------------------------------------------------------------ */

cumulus_result api_gl_render(api_world *a, const cumulus_render_desc *d) {
    api_gl *g = a->gl;
    if (!g->has_gs || !a->m) return CUMULUS_OK;
    gl_saved saved;
    state_save(&saved);
    cumulus_result rc = CUMULUS_OK;
    if (!g->target.id || g->tw != d->width || g->th != d->height) {
        if (g->target.id) cu_gfx_target_destroy(g->target);
        g->target = cu_gfx_target_make(d->width, d->height);
        g->tw = d->width;
        g->th = d->height;
        if (!g->target.id) {
            api_error(a, "API: cumulus_render: cannot make a %dx%d target", d->width, d->height);
            rc = CUMULUS_ERROR_IO;
            goto done;
        }
    }
    cu_gfx_frame_begin();
    const cumulus_camera *c = d->camera ? d->camera : (a->has_cam ? &a->cam : NULL);
    cu_view_desc v = {.fov = a->scene.camera.fov, .near_plane = a->scene.camera.near_plane,
                      .far_plane = a->scene.camera.far_plane};
    memcpy(v.eye, a->scene.camera.eye, sizeof v.eye);
    memcpy(v.look, a->scene.camera.look, sizeof v.look);
    if (c) {
        memcpy(v.eye, c->eye, sizeof v.eye);
        memcpy(v.look, c->look, sizeof v.look);
        v.fov = c->fov;
        v.near_plane = c->near_plane;
        v.far_plane = c->far_plane;
    }
    /* sky, terrain light and the clouds' I0 follow the true sun in this very frame (a tint or a
     * dimmer sun is only this: the layers are per unit I0; docs/time_of_day.md) */
    cu_gfx_scene_set_sun(&g->gs, a->scene.sun.direction, a->scene.sun.irradiance);
    cu_gfx_scene_set_ambient(&g->gs, a->ambient_set ? a->ambient[0] : NULL, a->ambient_set ? a->ambient[1] : NULL);
    cu_frame_desc f = cu_gfx_scene_frame(&g->gs, &v);
    /* mip trimming for the height of this very frame: cu_clouds_quads brings back any level it needs
     * before a texture is resolved, and drops levels only after frames that did not need them */
    cu_clouds_set_frame_height(a->m, d->height);
    f.cloud_count = cu_clouds_quads(a->m, &f.clouds);
    cu_clouds_shadow_map sm = cu_clouds_query_shadow(a->m);
    if (sm.texture) {
        f.shadow = (cu_texture){sm.texture};
        memcpy(f.shadow_origin, sm.origin, sizeof f.shadow_origin);
        memcpy(f.shadow_extent, sm.extent, sizeof f.shadow_extent);
    }
    f.no_sky = d->no_sky;
    f.no_terrain = !d->terrain;
    if (d->exposure > 0) f.exposure = d->exposure;
    cu_error err = {0};
    if (cu_renderer_draw(g->target, 0, 0, &f, &err)) {
        api_error(a, "API: cumulus_render: %s", err.msg);
        rc = CUMULUS_ERROR_IO;
        goto done;
    }
    cu_gl_target_info ti;
    if (!cu_gl_target(g->target, &ti)) {
        api_error(a, "API: cumulus_render: lost the target");
        rc = CUMULUS_ERROR_IO;
        goto done;
    }
    /* the composite into the game's framebuffer */
    state_restore(&saved); /* the game's clip control and bindings first */
    glBindFramebuffer(GL_DRAW_FRAMEBUFFER, d->framebuffer);
    glViewport(d->x, d->y, d->width, d->height);
    glDisable(GL_SCISSOR_TEST);
    glDisable(GL_CULL_FACE);
    glDisable(GL_STENCIL_TEST);
    glDisable(GL_FRAMEBUFFER_SRGB);
    glColorMask(GL_TRUE, GL_TRUE, GL_TRUE, GL_TRUE);
    glDepthMask(GL_FALSE);
    if (d->over_everything) {
        glDisable(GL_DEPTH_TEST);
    } else {
        glEnable(GL_DEPTH_TEST);
        glDepthFunc(GL_LEQUAL);
    }
    glEnable(GL_BLEND);
    glBlendEquationSeparate(GL_FUNC_ADD, GL_FUNC_ADD);
    glBlendFuncSeparate(GL_SRC_ALPHA, GL_ONE_MINUS_SRC_ALPHA, GL_ONE, GL_ONE_MINUS_SRC_ALPHA);
    glUseProgram(g_prog);
    glBindVertexArray(g_vao);
    glActiveTexture(GL_TEXTURE0);
    glBindTexture(GL_TEXTURE_2D, ti.ldr_color);
    glUniform1i(g_u_tex, 0);
    glUniform2i(g_u_origin, d->x, d->y);
    glUniform1f(g_u_depth, d->far_depth > 0 ? d->far_depth : 1.0f);
    glDrawArrays(GL_TRIANGLES, 0, 3);
    GLenum e = glGetError();
    if (e != GL_NO_ERROR) {
        api_error(a, "API: cumulus_render: GL error 0x%04x", (unsigned)e);
        rc = CUMULUS_ERROR_IO;
    }
done:
    state_restore(&saved);
    return rc;
}
