/* platform.h — where OpenGL contexts come from: a GLFW window or an EGL headless context.
 *
 * Two backends behind one contract, so the renderer (engine/gfx) never knows which one it runs
 * on: platform_glfw.c (the only file that includes GLFW) opens an interactive window with a
 * GL 3.3 core context; platform_egl.c (the only file that includes EGL) makes a context with no
 * window at all (Mesa's surfaceless platform first, then the EGL device platform, then a 1×1
 * pbuffer on the default display), for `cumulus render`, playthroughs and tests. Headless
 * drawing goes into framebuffer objects the renderer owns (cu_gfx_target_make).
 *
 * Handles: cu_context and cu_window are one-field structs (slot + generation, 0 invalid); there
 * is at most one of each per process, which is all a game-style runtime needs. Both make the
 * context current on the calling thread; GL calls must stay on that thread.
 *
 * Errors: a context that cannot be made returns an invalid handle and fills err with status
 * CU_EXIT_IO (exit 3 in the commands) and a message naming what failed ("EGL: eglInitialize
 * failed on every platform (surfaceless, device, default)" or "GLFW: no display").
 */
#ifndef CU_PLATFORM_H
#define CU_PLATFORM_H

#include <stdbool.h>
#include <stdint.h>

#include "core/log.h"

typedef struct cu_context { uint32_t id; } cu_context;
typedef struct cu_window { uint32_t id; } cu_window;

/* True when a window system is reachable: DISPLAY or WAYLAND_DISPLAY set and non-empty. */
bool cu_platform_has_display(void);

/* ---- EGL headless (platform_egl.c) ---- */
typedef struct cu_context_desc {
    int gl_major, gl_minor; /* 0: 3.3 (core profile) */
    bool debug;             /* request a debug context */
} cu_context_desc;

/* Make an EGL context with no window and make it current. Release with cu_context_destroy. */
cu_context cu_context_make_headless(const cu_context_desc *desc, cu_error *err);
void cu_context_destroy(cu_context ctx);
/* Which EGL platform served the context ("surfaceless", "device", "default"); "" if none. */
const char *cu_context_platform_name(cu_context ctx);

/* ---- GLFW window (platform_glfw.c) ---- */
typedef struct cu_window_desc {
    int width, height;  /* 0: 1280×720 */
    const char *title;  /* NULL: "cumulus" */
    bool vsync;         /* swap interval 1 (default off, so frame times are real) */
    bool hidden;        /* do not show the window (tests) */
} cu_window_desc;

enum cu_key {
    CU_KEY_W, CU_KEY_A, CU_KEY_S, CU_KEY_D, CU_KEY_Q, CU_KEY_E,
    CU_KEY_SHIFT, CU_KEY_CTRL, CU_KEY_SPACE, CU_KEY_ESCAPE, CU_KEY_LEFT_BRACKET, CU_KEY_RIGHT_BRACKET, CU_KEY_COUNT
};

/* What happened since the previous poll. */
typedef struct cu_input {
    bool down[CU_KEY_COUNT];   /* held now, or pressed since the previous poll */
    int presses[CU_KEY_COUNT]; /* presses (and auto-repeats) since the previous poll: one step each */
    int presses_shift[CU_KEY_COUNT]; /* those of them with Shift held at the press (not at the poll) */
    double mouse_dx, mouse_dy; /* pixels moved while the mouse is captured */
    bool captured;             /* mouse look active (left button toggles it) */
    bool close_requested;      /* window close button */
} cu_input;

/* Open a window with a GL 3.3 core context, current on this thread. Release: cu_window_destroy. */
cu_window cu_window_make(const cu_window_desc *desc, cu_error *err);
void cu_window_destroy(cu_window w);
void cu_window_poll(cu_window w, cu_input *in);
void cu_window_swap(cu_window w);
void cu_window_set_title(cu_window w, const char *title);
void cu_window_framebuffer_size(cu_window w, int *width, int *height);

#endif
