/* main.c — the example game (docs/embedding.md): a separate program that uses only the installed public
 * header <cumulus/cumulus.h> and system libraries (EGL, epoxy, stb_image for the check).
 *
 * It opens its own headless GL 3.3 core context through EGL, makes its own framebuffer
 * (RGBA8 colour + 24-bit depth), draws its own ground plane (flat colour, its own shader and
 * matrices), then lets cumulus draw the sky and the clouds behind it (cumulus_render, depth-tested
 * against the game's depth buffer). With a reference image (the PNG of `cumulus render` of the
 * same scene and camera) it checks:
 *   - sky pixels (where the game drew nothing) match the reference within TOL per channel;
 *   - ground pixels still hold exactly the game's colour (cumulus did not draw over them);
 *   - the GL state the game had set (program, VAO, viewport, framebuffer, depth func, blend) is
 *     the same after cumulus_render;
 *   - a view of the same sky at an eighth of the size holds fewer GPU bytes (cumulus_query_gpu:
 *     distant layers keep only the mip levels the frame samples), and the full size gets them back.
 * Usage: embed_game SCENE --eye X,Y,Z --look X,Y,Z --fov DEG --size WxH [--ref REF.png] [--out OUT.ppm]
 * Exit 0: all checks hold; 1: a check failed; 2: bad arguments; 3: setup failed.
 */
#include <epoxy/gl.h>
#include <epoxy/egl.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#define STB_IMAGE_IMPLEMENTATION
#include <stb/stb_image.h>

#include <cumulus/cumulus.h>

#define TOL 1 /* per channel, of 255 */

static const unsigned char k_ground[3] = {61, 92, 38};

static bool egl_context(void) {
    PFNEGLGETPLATFORMDISPLAYEXTPROC gpd = (PFNEGLGETPLATFORMDISPLAYEXTPROC)eglGetProcAddress("eglGetPlatformDisplayEXT");
    EGLDisplay dpy = gpd ? gpd(EGL_PLATFORM_SURFACELESS_MESA, EGL_DEFAULT_DISPLAY, NULL) : EGL_NO_DISPLAY;
    EGLint maj, min;
    if (dpy == EGL_NO_DISPLAY || !eglInitialize(dpy, &maj, &min)) {
        dpy = eglGetDisplay(EGL_DEFAULT_DISPLAY);
        if (dpy == EGL_NO_DISPLAY || !eglInitialize(dpy, &maj, &min)) return false;
    }
    if (!eglBindAPI(EGL_OPENGL_API)) return false;
    /* surfaceless first (EGL_SURFACE_TYPE 0: the default, a window bit, matches nothing there) */
    EGLint cfg_attr[] = {EGL_SURFACE_TYPE, 0, EGL_RENDERABLE_TYPE, EGL_OPENGL_BIT, EGL_NONE};
    EGLConfig cfg;
    EGLint n = 0;
    if (!eglChooseConfig(dpy, cfg_attr, &cfg, 1, &n) || n < 1) return false;
    EGLint ctx_attr[] = {EGL_CONTEXT_MAJOR_VERSION, 3, EGL_CONTEXT_MINOR_VERSION, 3, EGL_CONTEXT_OPENGL_PROFILE_MASK,
                         EGL_CONTEXT_OPENGL_CORE_PROFILE_BIT, EGL_NONE};
    EGLContext ctx = eglCreateContext(dpy, cfg, EGL_NO_CONTEXT, ctx_attr);
    if (ctx == EGL_NO_CONTEXT) return false;
    return eglMakeCurrent(dpy, EGL_NO_SURFACE, EGL_NO_SURFACE, ctx);
}

/* column-major perspective(fov) · lookAt(eye, look), y up */
static void view_proj(const double eye[3], const double look[3], double fov, double aspect, double zn, double zf,
                      float out[16]) {
    double f[3] = {look[0] - eye[0], look[1] - eye[1], look[2] - eye[2]};
    double fl = sqrt(f[0] * f[0] + f[1] * f[1] + f[2] * f[2]);
    for (int i = 0; i < 3; i++) f[i] /= fl;
    double up[3] = {0, 1, 0};
    double s[3] = {f[1] * up[2] - f[2] * up[1], f[2] * up[0] - f[0] * up[2], f[0] * up[1] - f[1] * up[0]};
    double sl = sqrt(s[0] * s[0] + s[1] * s[1] + s[2] * s[2]);
    for (int i = 0; i < 3; i++) s[i] /= sl;
    double u[3] = {s[1] * f[2] - s[2] * f[1], s[2] * f[0] - s[0] * f[2], s[0] * f[1] - s[1] * f[0]};
    double v[16] = {s[0], u[0], -f[0], 0, s[1], u[1], -f[1], 0, s[2], u[2], -f[2], 0,
                    -(s[0] * eye[0] + s[1] * eye[1] + s[2] * eye[2]), -(u[0] * eye[0] + u[1] * eye[1] + u[2] * eye[2]),
                    f[0] * eye[0] + f[1] * eye[1] + f[2] * eye[2], 1};
    double t = 1.0 / tan(fov * M_PI / 360.0);
    double p[16] = {t / aspect, 0, 0, 0, 0, t, 0, 0, 0, 0, (zf + zn) / (zn - zf), -1, 0, 0, 2 * zf * zn / (zn - zf), 0};
    for (int c = 0; c < 4; c++)
        for (int r = 0; r < 4; r++) {
            double acc = 0;
            for (int k = 0; k < 4; k++) acc += p[k * 4 + r] * v[c * 4 + k];
            out[c * 4 + r] = (float)acc;
        }
}

static GLuint program(void) {
    const char *vs = "#version 330 core\nlayout(location = 0) in vec3 p;\nuniform mat4 u_vp;\n"
                     "void main() { gl_Position = u_vp * vec4(p, 1.0); }\n";
    const char *fs = "#version 330 core\nuniform vec3 u_color;\nout vec4 o;\nvoid main() { o = vec4(u_color, 1.0); }\n";
    GLuint v = glCreateShader(GL_VERTEX_SHADER), f = glCreateShader(GL_FRAGMENT_SHADER), p = glCreateProgram();
    glShaderSource(v, 1, &vs, NULL);
    glShaderSource(f, 1, &fs, NULL);
    glCompileShader(v);
    glCompileShader(f);
    glAttachShader(p, v);
    glAttachShader(p, f);
    glLinkProgram(p);
    GLint ok = 0;
    glGetProgramiv(p, GL_LINK_STATUS, &ok);
    return ok ? p : 0;
}

static bool parse3(const char *s, double v[3]) { return s && sscanf(s, "%lf,%lf,%lf", &v[0], &v[1], &v[2]) == 3; }

int main(int argc, char **argv) {
    const char *scene = NULL, *ref = NULL, *out = NULL;
    double eye[3] = {-3000, 50, 0}, look[3] = {0, 1500, 0}, fov = 60;
    int W = 320, H = 240;
    for (int i = 1; i < argc; i++) {
        const char *a = argv[i], *next = i + 1 < argc ? argv[i + 1] : NULL;
        if (!strcmp(a, "--eye") && parse3(next, eye)) i++;
        else if (!strcmp(a, "--look") && parse3(next, look)) i++;
        else if (!strcmp(a, "--fov") && next) fov = atof(argv[++i]);
        else if (!strcmp(a, "--size") && next && sscanf(next, "%dx%d", &W, &H) == 2) i++;
        else if (!strcmp(a, "--ref") && next) ref = argv[++i];
        else if (!strcmp(a, "--out") && next) out = argv[++i];
        else if (a[0] != '-' && !scene) scene = a;
        else {
            fprintf(stderr, "embed_game: bad argument '%s'\n", a);
            return 2;
        }
    }
    if (!scene || W <= 0 || H <= 0) {
        fprintf(stderr, "usage: embed_game SCENE --eye X,Y,Z --look X,Y,Z --fov DEG --size WxH [--ref PNG] [--out PPM]\n");
        return 2;
    }
    if (!egl_context()) {
        fprintf(stderr, "embed_game: no EGL GL 3.3 core context\n");
        return 3;
    }
    /* the game's own framebuffer */
    GLuint fbo, color, depth;
    glGenFramebuffers(1, &fbo);
    glBindFramebuffer(GL_FRAMEBUFFER, fbo);
    glGenRenderbuffers(1, &color);
    glBindRenderbuffer(GL_RENDERBUFFER, color);
    glRenderbufferStorage(GL_RENDERBUFFER, GL_RGBA8, W, H);
    glFramebufferRenderbuffer(GL_FRAMEBUFFER, GL_COLOR_ATTACHMENT0, GL_RENDERBUFFER, color);
    glGenRenderbuffers(1, &depth);
    glBindRenderbuffer(GL_RENDERBUFFER, depth);
    glRenderbufferStorage(GL_RENDERBUFFER, GL_DEPTH_COMPONENT24, W, H);
    glFramebufferRenderbuffer(GL_FRAMEBUFFER, GL_DEPTH_ATTACHMENT, GL_RENDERBUFFER, depth);
    if (glCheckFramebufferStatus(GL_FRAMEBUFFER) != GL_FRAMEBUFFER_COMPLETE) return 3;

    /* cumulus */
    cumulus_world_desc wd = {.gl = true, .sync_bake = true};
#ifdef CUMULUS_INSTALL_ASSETS_DIR
    wd.assets_dir = CUMULUS_INSTALL_ASSETS_DIR;
#endif
    cumulus_world sky = cumulus_world_make(&wd);
    if (!sky.id) {
        fprintf(stderr, "embed_game: cumulus_world_make failed\n");
        return 3;
    }
    if (cumulus_load_file(sky, scene) != CUMULUS_OK) {
        fprintf(stderr, "embed_game: %s\n", cumulus_last_error(sky));
        cumulus_world_destroy(sky);
        return 2;
    }
    cumulus_camera cam = {.fov = fov, .aspect = (double)W / H, .near_plane = 1, .far_plane = 100000};
    memcpy(cam.eye, eye, sizeof eye);
    memcpy(cam.look, look, sizeof look);
    cumulus_update(sky, 1.0 / 60, &cam);

    /* the game's frame: clear, ground plane */
    GLuint prog = program(), vao, vbo;
    if (!prog) return 3;
    float ground[] = {-1e5f, 0, -1e5f, 1e5f, 0, -1e5f, 1e5f, 0, 1e5f, -1e5f, 0, -1e5f, 1e5f, 0, 1e5f, -1e5f, 0, 1e5f};
    glGenVertexArrays(1, &vao);
    glBindVertexArray(vao);
    glGenBuffers(1, &vbo);
    glBindBuffer(GL_ARRAY_BUFFER, vbo);
    glBufferData(GL_ARRAY_BUFFER, sizeof ground, ground, GL_STATIC_DRAW);
    glEnableVertexAttribArray(0);
    glVertexAttribPointer(0, 3, GL_FLOAT, GL_FALSE, 0, NULL);
    glBindFramebuffer(GL_FRAMEBUFFER, fbo);
    glViewport(0, 0, W, H);
    glClearColor(1, 0, 1, 1); /* magenta: any pixel left uncovered shows */
    glClearDepth(1.0);
    glClear(GL_COLOR_BUFFER_BIT | GL_DEPTH_BUFFER_BIT);
    glEnable(GL_DEPTH_TEST);
    glDepthFunc(GL_LESS);
    glUseProgram(prog);
    float vp[16];
    view_proj(eye, look, fov, (double)W / H, 1.0, 100000.0, vp);
    glUniformMatrix4fv(glGetUniformLocation(prog, "u_vp"), 1, GL_FALSE, vp);
    glUniform3f(glGetUniformLocation(prog, "u_color"), k_ground[0] / 255.0f, k_ground[1] / 255.0f, k_ground[2] / 255.0f);
    glDrawArrays(GL_TRIANGLES, 0, 6);

    /* which pixels the game covered (depth < 1) */
    float *zbuf = malloc(sizeof(float) * (size_t)W * H);
    unsigned char *px = malloc((size_t)W * H * 4);
    glReadPixels(0, 0, W, H, GL_DEPTH_COMPONENT, GL_FLOAT, zbuf);

    /* cumulus draws the sky behind the game's geometry */
    GLint before[8], after[8];
    glGetIntegerv(GL_CURRENT_PROGRAM, &before[0]);
    glGetIntegerv(GL_VERTEX_ARRAY_BINDING, &before[1]);
    glGetIntegerv(GL_DRAW_FRAMEBUFFER_BINDING, &before[2]);
    glGetIntegerv(GL_VIEWPORT, &before[3]);
    glGetIntegerv(GL_DEPTH_FUNC, &before[7]);
    cumulus_result r = cumulus_render(sky, &(cumulus_render_desc){.framebuffer = fbo, .width = W, .height = H});
    glGetIntegerv(GL_CURRENT_PROGRAM, &after[0]);
    glGetIntegerv(GL_VERTEX_ARRAY_BINDING, &after[1]);
    glGetIntegerv(GL_DRAW_FRAMEBUFFER_BINDING, &after[2]);
    glGetIntegerv(GL_VIEWPORT, &after[3]);
    glGetIntegerv(GL_DEPTH_FUNC, &after[7]);
    int fails = 0;
    if (r != CUMULUS_OK) {
        fprintf(stderr, "embed_game: cumulus_render: %s\n", cumulus_last_error(sky));
        fails++;
    }
    if (memcmp(before, after, sizeof before) != 0 || !glIsEnabled(GL_DEPTH_TEST) || glIsEnabled(GL_BLEND)) {
        fprintf(stderr, "embed_game: GL state changed by cumulus_render\n");
        fails++;
    }
    glBindFramebuffer(GL_READ_FRAMEBUFFER, fbo);
    glPixelStorei(GL_PACK_ALIGNMENT, 1);
    glReadPixels(0, 0, W, H, GL_RGBA, GL_UNSIGNED_BYTE, px);

    if (out) {
        FILE *f = fopen(out, "wb");
        if (f) {
            fprintf(f, "P6\n%d %d\n255\n", W, H);
            for (int y = H - 1; y >= 0; y--)
                for (int x = 0; x < W; x++) fwrite(px + 4 * ((size_t)y * W + x), 1, 3, f);
            fclose(f);
        }
    }
    long sky_px = 0, ground_px = 0, sky_bad = 0, ground_bad = 0;
    int max_diff = 0;
    unsigned char *refpx = NULL;
    int rw = 0, rh = 0, rn = 0;
    if (ref) {
        refpx = stbi_load(ref, &rw, &rh, &rn, 4);
        if (!refpx || rw != W || rh != H) {
            fprintf(stderr, "embed_game: reference %s: %s\n", ref, refpx ? "size differs" : stbi_failure_reason());
            fails++;
        }
    }
    for (int y = 0; y < H; y++)
        for (int x = 0; x < W; x++) {
            const unsigned char *p = px + 4 * ((size_t)y * W + x);
            if (zbuf[(size_t)y * W + x] < 1.0f) {
                ground_px++;
                if (p[0] != k_ground[0] || p[1] != k_ground[1] || p[2] != k_ground[2]) ground_bad++;
            } else {
                sky_px++;
                if (refpx && rw == W && rh == H) {
                    const unsigned char *q = refpx + 4 * ((size_t)(H - 1 - y) * W + x); /* PNG row 0 = top */
                    int d = 0;
                    for (int c = 0; c < 3; c++) d = abs(p[c] - q[c]) > d ? abs(p[c] - q[c]) : d;
                    if (d > max_diff) max_diff = d;
                    if (d > TOL) sky_bad++;
                }
            }
        }
    /* the clouds alone (no sky) over a transparent framebuffer: they must cover some pixels */
    long cloud_px = 0;
    glBindFramebuffer(GL_FRAMEBUFFER, fbo);
    glClearColor(0, 0, 0, 0);
    glClear(GL_COLOR_BUFFER_BIT | GL_DEPTH_BUFFER_BIT);
    if (cumulus_render(sky, &(cumulus_render_desc){.framebuffer = fbo, .width = W, .height = H, .no_sky = true}))
        fails++;
    glReadPixels(0, 0, W, H, GL_RGBA, GL_UNSIGNED_BYTE, px);
    for (long i = 0; i < (long)W * H; i++) cloud_px += px[4 * i + 3] > 0;
    if (cloud_px == 0) {
        fprintf(stderr, "embed_game: no cloud pixel in the clouds-only frame\n");
        fails++;
    }
    /* cost of one cumulus_render (update + render, mean of 10; glFinish so the GPU work counts) */
    struct timespec t0, t1;
    clock_gettime(CLOCK_MONOTONIC, &t0);
    for (int i = 0; i < 10; i++) {
        cumulus_update(sky, 1.0 / 60, &cam);
        cumulus_render(sky, &(cumulus_render_desc){.framebuffer = fbo, .width = W, .height = H});
    }
    glFinish();
    clock_gettime(CLOCK_MONOTONIC, &t1);
    double frame_ms = ((double)(t1.tv_sec - t0.tv_sec) * 1e3 + (double)(t1.tv_nsec - t0.tv_nsec) / 1e6) / 10;
    /* GPU memory: a small view of the same sky (a minimap, a reflection) at an eighth of the size
     * holds fewer bytes once its frames never needed the finer mip levels (60 frames: past the
     * hysteresis), and the full-size frame brings them back in that very call */
    cumulus_gpu_info g_full = {0}, g_small = {0}, g_back = {0};
    cumulus_query_gpu(sky, &g_full);
    int sw = W / 8 > 0 ? W / 8 : 1, sh = H / 8 > 0 ? H / 8 : 1;
    cumulus_camera small_cam = cam;
    small_cam.aspect = (double)sw / sh;
    for (int i = 0; i < 60; i++) {
        cumulus_update(sky, 1.0 / 60, &small_cam);
        cumulus_render(sky, &(cumulus_render_desc){.framebuffer = fbo, .width = sw, .height = sh});
    }
    cumulus_query_gpu(sky, &g_small);
    cumulus_update(sky, 1.0 / 60, &cam);
    cumulus_render(sky, &(cumulus_render_desc){.framebuffer = fbo, .width = W, .height = H});
    cumulus_query_gpu(sky, &g_back);
    if (!(g_full.bytes > 0 && g_small.bytes < g_full.bytes && g_back.bytes == g_full.bytes &&
          g_full.full_bytes == g_full.bytes)) {
        fprintf(stderr, "embed_game: GPU bytes %llu (%dx%d), %llu (%dx%d), %llu (back), every level %llu\n",
                (unsigned long long)g_full.bytes, W, H, (unsigned long long)g_small.bytes, sw, sh,
                (unsigned long long)g_back.bytes, (unsigned long long)g_full.full_bytes);
        fails++;
    }
    printf("{\"frame_ms\": %.3f, \"renderer\": \"%s\", ", frame_ms, (const char *)glGetString(GL_RENDERER));
    printf("\"cloud_pixels\": %ld, \"gpu_bytes\": %llu, \"gpu_bytes_small\": %llu, ", cloud_px,
           (unsigned long long)g_full.bytes, (unsigned long long)g_small.bytes);
    printf("\"width\": %d, \"height\": %d, \"sky_pixels\": %ld, \"ground_pixels\": %ld, \"sky_mismatch\": %ld, "
           "\"ground_mismatch\": %ld, \"max_diff\": %d, \"tolerance\": %d, \"clouds\": %d}\n",
           W, H, sky_px, ground_px, sky_bad, ground_bad, max_diff, TOL, cumulus_query_cloud_count(sky));
    if (ground_bad || sky_bad || sky_px == 0 || ground_px == 0) fails++;
    stbi_image_free(refpx);
    free(zbuf);
    free(px);
    cumulus_world_destroy(sky);
    return fails ? 1 : 0;
}
