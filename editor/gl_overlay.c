/* gl_overlay.c — draws the editor's 2-D overlay (overlay.h) over the window after the run-time
 * renderer has presented its frame, and reads the window back for --screenshot (the renderer's
 * own screenshot reads its target, which has no overlay). The only GL file of editor/. State:
 * every GL state this pass touches is set here (blend, no depth/cull/scissor, its own program and
 * VAO, framebuffer 0) and the program/VAO/buffer bindings are reset to 0 afterwards.
 */
#include <stdlib.h>

#include <epoxy/gl.h>

#include "core/image.h"
#include "editor/overlay.h"

static GLuint g_prog, g_vao, g_vbo;

static const char *k_vs =
    "#version 330 core\n"
    "layout(location = 0) in vec2 p; layout(location = 1) in vec4 c;\n"
    "uniform vec2 u_size; out vec4 v_c;\n"
    "void main() { v_c = c; gl_Position = vec4(p.x / u_size.x * 2.0 - 1.0, 1.0 - p.y / u_size.y * 2.0, 0.0, 1.0); }\n";
static const char *k_fs =
    "#version 330 core\n"
    "in vec4 v_c; out vec4 o;\n"
    "void main() { o = v_c; }\n";

static GLuint compile(GLenum type, const char *src) {
    GLuint s = glCreateShader(type);
    glShaderSource(s, 1, &src, NULL);
    glCompileShader(s);
    GLint ok = 0;
    glGetShaderiv(s, GL_COMPILE_STATUS, &ok);
    if (!ok) {
        glDeleteShader(s);
        return 0;
    }
    return s;
}

static bool setup(void) {
    if (g_prog) return true;
    GLuint vs = compile(GL_VERTEX_SHADER, k_vs), fs = compile(GL_FRAGMENT_SHADER, k_fs);
    if (!vs || !fs) return false;
    g_prog = glCreateProgram();
    glAttachShader(g_prog, vs);
    glAttachShader(g_prog, fs);
    glLinkProgram(g_prog);
    glDeleteShader(vs);
    glDeleteShader(fs);
    GLint ok = 0;
    glGetProgramiv(g_prog, GL_LINK_STATUS, &ok);
    if (!ok) {
        glDeleteProgram(g_prog);
        g_prog = 0;
        return false;
    }
    glGenVertexArrays(1, &g_vao);
    glGenBuffers(1, &g_vbo);
    glBindVertexArray(g_vao);
    glBindBuffer(GL_ARRAY_BUFFER, g_vbo);
    glEnableVertexAttribArray(0);
    glVertexAttribPointer(0, 2, GL_FLOAT, GL_FALSE, 6 * sizeof(float), (void *)0);
    glEnableVertexAttribArray(1);
    glVertexAttribPointer(1, 4, GL_FLOAT, GL_FALSE, 6 * sizeof(float), (void *)(2 * sizeof(float)));
    glBindVertexArray(0);
    glBindBuffer(GL_ARRAY_BUFFER, 0);
    return true;
}

bool cu_ovl_gl_draw(const cu_ovl *o, int w, int h) {
    if (!setup()) return false;
    if (o->n == 0) return true;
    glBindFramebuffer(GL_FRAMEBUFFER, 0);
    glViewport(0, 0, w, h);
    glDisable(GL_DEPTH_TEST);
    glDisable(GL_CULL_FACE);
    glDisable(GL_SCISSOR_TEST);
    glEnable(GL_BLEND);
    glBlendFuncSeparate(GL_SRC_ALPHA, GL_ONE_MINUS_SRC_ALPHA, GL_ONE, GL_ONE_MINUS_SRC_ALPHA);
    glUseProgram(g_prog);
    glUniform2f(glGetUniformLocation(g_prog, "u_size"), (float)w, (float)h);
    glBindVertexArray(g_vao);
    glBindBuffer(GL_ARRAY_BUFFER, g_vbo);
    glBufferData(GL_ARRAY_BUFFER, (GLsizeiptr)(sizeof(float) * 6 * (size_t)o->n), o->v, GL_STREAM_DRAW);
    glDrawArrays(GL_TRIANGLES, 0, o->n);
    glBindVertexArray(0);
    glBindBuffer(GL_ARRAY_BUFFER, 0);
    glUseProgram(0);
    glDisable(GL_BLEND);
    return true;
}

void cu_ovl_gl_shutdown(void) {
    if (g_vbo) glDeleteBuffers(1, &g_vbo);
    if (g_vao) glDeleteVertexArrays(1, &g_vao);
    if (g_prog) glDeleteProgram(g_prog);
    g_vbo = g_vao = g_prog = 0;
}

bool cu_ovl_gl_screenshot(const char *path, int w, int h) {
    uint8_t *px = malloc((size_t)w * (size_t)h * 4), *flip = malloc((size_t)w * (size_t)h * 4);
    if (!px || !flip) {
        free(px);
        free(flip);
        return false;
    }
    glBindFramebuffer(GL_READ_FRAMEBUFFER, 0);
    glReadBuffer(GL_BACK);
    glPixelStorei(GL_PACK_ALIGNMENT, 1);
    glReadPixels(0, 0, w, h, GL_RGBA, GL_UNSIGNED_BYTE, px);
    for (int y = 0; y < h; y++)
        for (int x = 0; x < w * 4; x++)
            flip[(size_t)y * (size_t)w * 4 + (size_t)x] = (x & 3) == 3 ? 255 : px[(size_t)(h - 1 - y) * (size_t)w * 4 + (size_t)x];
    cu_error err = {0};
    bool ok = cu_png_write_rgba8(path, w, h, 4, flip, &err) == 0;
    free(px);
    free(flip);
    return ok;
}
