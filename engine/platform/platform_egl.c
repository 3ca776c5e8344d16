/* platform_egl.c — headless OpenGL contexts through EGL (the only file that includes EGL).
 *
 * Why EGL: `cumulus render`, playthroughs and tests must draw with no display at all. Mesa's
 * EGL_PLATFORM_SURFACELESS_MESA gives a full desktop-GL context with no window system; where it
 * is missing (other drivers) the EGL device platform or the default display with a 1×1 pbuffer
 * are tried next. The context needs no default framebuffer: the renderer draws into its own
 * framebuffer objects. libepoxy resolves GL entry points for EGL and GLX contexts alike, so the
 * drawing code is the same as in the GLFW window.
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <EGL/egl.h>
#include <EGL/eglext.h>

#include "platform/platform.h"

typedef struct egl_state {
    uint32_t generation;
    bool live;
    EGLDisplay dpy;
    EGLContext ctx;
    EGLSurface surf;
    const char *platform;
} egl_state;

static egl_state g_egl;

bool cu_platform_has_display(void) {
    const char *d = getenv("DISPLAY"), *w = getenv("WAYLAND_DISPLAY");
    return (d && *d) || (w && *w);
}

static bool has_ext(const char *list, const char *name) {
    if (!list) return false;
    size_t n = strlen(name);
    for (const char *p = list; (p = strstr(p, name)) != NULL; p += n)
        if ((p == list || p[-1] == ' ') && (p[n] == ' ' || p[n] == 0)) return true;
    return false;
}

/* Try one display; on success g_egl holds a current context. */
static bool try_display(EGLDisplay dpy, const char *name, bool need_pbuffer, const cu_context_desc *d,
                        char *why, size_t cap) {
    if (dpy == EGL_NO_DISPLAY) {
        snprintf(why + strlen(why), cap - strlen(why), " %s: no display;", name);
        return false;
    }
    EGLint maj, min;
    if (!eglInitialize(dpy, &maj, &min)) {
        snprintf(why + strlen(why), cap - strlen(why), " %s: eglInitialize failed (0x%x);", name, (unsigned)eglGetError());
        return false;
    }
    const char *exts = eglQueryString(dpy, EGL_EXTENSIONS);
    if (!need_pbuffer && !has_ext(exts, "EGL_KHR_surfaceless_context")) need_pbuffer = true;
    if (!eglBindAPI(EGL_OPENGL_API)) {
        snprintf(why + strlen(why), cap - strlen(why), " %s: no desktop OpenGL API;", name);
        eglTerminate(dpy);
        return false;
    }
    EGLint cfg_attr[] = {EGL_SURFACE_TYPE, need_pbuffer ? EGL_PBUFFER_BIT : 0,
                         EGL_RENDERABLE_TYPE, EGL_OPENGL_BIT,
                         EGL_RED_SIZE, 8, EGL_GREEN_SIZE, 8, EGL_BLUE_SIZE, 8, EGL_ALPHA_SIZE, 8,
                         EGL_NONE};
    EGLConfig cfg = NULL;
    EGLint ncfg = 0;
    if (!eglChooseConfig(dpy, cfg_attr, &cfg, 1, &ncfg) || ncfg < 1) {
        /* Surfaceless configs may report no colour sizes: ask for anything GL-renderable. */
        EGLint any[] = {EGL_RENDERABLE_TYPE, EGL_OPENGL_BIT, EGL_NONE};
        if (!eglChooseConfig(dpy, any, &cfg, 1, &ncfg) || ncfg < 1) {
            snprintf(why + strlen(why), cap - strlen(why), " %s: no OpenGL config;", name);
            eglTerminate(dpy);
            return false;
        }
    }
    EGLint ctx_attr[] = {EGL_CONTEXT_MAJOR_VERSION, d->gl_major, EGL_CONTEXT_MINOR_VERSION, d->gl_minor,
                         EGL_CONTEXT_OPENGL_PROFILE_MASK, EGL_CONTEXT_OPENGL_CORE_PROFILE_BIT,
                         EGL_CONTEXT_OPENGL_DEBUG, d->debug ? EGL_TRUE : EGL_FALSE, EGL_NONE};
    EGLContext ctx = eglCreateContext(dpy, cfg, EGL_NO_CONTEXT, ctx_attr);
    if (ctx == EGL_NO_CONTEXT) {
        snprintf(why + strlen(why), cap - strlen(why), " %s: no GL %d.%d core context (0x%x);", name,
                 d->gl_major, d->gl_minor, (unsigned)eglGetError());
        eglTerminate(dpy);
        return false;
    }
    EGLSurface surf = EGL_NO_SURFACE;
    if (need_pbuffer) {
        EGLint pb[] = {EGL_WIDTH, 1, EGL_HEIGHT, 1, EGL_NONE};
        surf = eglCreatePbufferSurface(dpy, cfg, pb);
        if (surf == EGL_NO_SURFACE) {
            snprintf(why + strlen(why), cap - strlen(why), " %s: no pbuffer;", name);
            eglDestroyContext(dpy, ctx);
            eglTerminate(dpy);
            return false;
        }
    }
    if (!eglMakeCurrent(dpy, surf, surf, ctx)) {
        snprintf(why + strlen(why), cap - strlen(why), " %s: eglMakeCurrent failed (0x%x);", name, (unsigned)eglGetError());
        if (surf != EGL_NO_SURFACE) eglDestroySurface(dpy, surf);
        eglDestroyContext(dpy, ctx);
        eglTerminate(dpy);
        return false;
    }
    g_egl.dpy = dpy;
    g_egl.ctx = ctx;
    g_egl.surf = surf;
    g_egl.platform = name;
    return true;
}

cu_context cu_context_make_headless(const cu_context_desc *desc, cu_error *err) {
    cu_context none = {0};
    if (g_egl.live) {
        cu_error_set(err, CU_EXIT_IO, "EGL: a headless context already exists (one per process)");
        return none;
    }
    cu_context_desc d = desc ? *desc : (cu_context_desc){0};
    if (d.gl_major == 0) { d.gl_major = 3; d.gl_minor = 3; }
    char why[768] = "";
    const char *cexts = eglQueryString(EGL_NO_DISPLAY, EGL_EXTENSIONS); /* client extensions */
    PFNEGLGETPLATFORMDISPLAYEXTPROC get_platform_display =
        (PFNEGLGETPLATFORMDISPLAYEXTPROC)eglGetProcAddress("eglGetPlatformDisplayEXT");
    bool ok = false;
    if (get_platform_display && has_ext(cexts, "EGL_MESA_platform_surfaceless"))
        ok = try_display(get_platform_display(EGL_PLATFORM_SURFACELESS_MESA, EGL_DEFAULT_DISPLAY, NULL),
                         "surfaceless", false, &d, why, sizeof why);
    else
        snprintf(why, sizeof why, " surfaceless: not offered;");
    if (!ok && get_platform_display && has_ext(cexts, "EGL_EXT_platform_device")) {
        PFNEGLQUERYDEVICESEXTPROC query_devices = (PFNEGLQUERYDEVICESEXTPROC)eglGetProcAddress("eglQueryDevicesEXT");
        EGLDeviceEXT dev[4];
        EGLint ndev = 0;
        if (query_devices && query_devices(4, dev, &ndev) && ndev > 0)
            ok = try_display(get_platform_display(EGL_PLATFORM_DEVICE_EXT, dev[0], NULL), "device", false, &d,
                             why, sizeof why);
    }
    if (!ok && !cu_platform_has_display()) {
        snprintf(why + strlen(why), sizeof why - strlen(why), " default: skipped (no display);");
    } else if (!ok) {
        ok = try_display(eglGetDisplay(EGL_DEFAULT_DISPLAY), "default", true, &d, why, sizeof why);
    }
    if (!ok) {
        cu_error_set(err, CU_EXIT_IO, "EGL: no headless OpenGL %d.%d core context:%s", d.gl_major, d.gl_minor, why);
        return none;
    }
    g_egl.live = true;
    g_egl.generation = (g_egl.generation + 1) & 0xffffu;
    if (g_egl.generation == 0) g_egl.generation = 1;
    CU_DEBUG("PLATFORM", "EGL headless context on the %s platform", g_egl.platform);
    return (cu_context){(g_egl.generation << 16) | 1u};
}

static bool ctx_live(cu_context c) {
    return c.id != 0 && g_egl.live && (c.id >> 16) == g_egl.generation && (c.id & 0xffffu) == 1u;
}

void cu_context_destroy(cu_context c) {
    if (!ctx_live(c)) return;
    eglMakeCurrent(g_egl.dpy, EGL_NO_SURFACE, EGL_NO_SURFACE, EGL_NO_CONTEXT);
    if (g_egl.surf != EGL_NO_SURFACE) eglDestroySurface(g_egl.dpy, g_egl.surf);
    eglDestroyContext(g_egl.dpy, g_egl.ctx);
    /* no eglTerminate: Mesa would unload its driver, and leak reports from it could no longer be
     * attributed (and suppressed); the display is a per-process singleton, re-initialised next time */
    (void)0;
    eglReleaseThread();
    g_egl.live = false;
    g_egl.dpy = EGL_NO_DISPLAY;
    g_egl.ctx = EGL_NO_CONTEXT;
    g_egl.surf = EGL_NO_SURFACE;
}

const char *cu_context_platform_name(cu_context c) { return ctx_live(c) ? g_egl.platform : ""; }
