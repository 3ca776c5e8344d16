/* platform_glfw.c — the interactive window (the only file that includes GLFW).
 *
 * One window with a GL 3.3 core, forward-compatible context, made current on the calling thread.
 * Input is polled once per frame into a cu_input snapshot (keys held, mouse motion while the
 * mouse is captured), so the free-fly camera in app/cmd_view.c reads plain data and the same
 * code can later be fed from a recorded playthrough. Left click captures the mouse (mouse look);
 * a second click releases it. GLFW errors are routed to the log with tag PLATFORM.
 */
#include <stdio.h>
#include <string.h>

#define GLFW_INCLUDE_NONE
#include <GLFW/glfw3.h>

#include "platform/platform.h"

typedef struct glfw_state {
    GLFWwindow *win;
    uint32_t generation;
    bool inited, captured, have_last, mouse_was_down;
    double last_x, last_y;
    char last_error[256];
    bool tapped[CU_KEY_COUNT]; /* pressed since the last poll (a press and release within one poll) */
    int presses[CU_KEY_COUNT];  /* presses and auto-repeats since the last poll */
    int presses_shift[CU_KEY_COUNT]; /* those with Shift held then */
} glfw_state;

static glfw_state g_glfw;

static void on_error(int code, const char *msg) {
    snprintf(g_glfw.last_error, sizeof g_glfw.last_error, "0x%x %s", (unsigned)code, msg ? msg : "");
    CU_WARN("PLATFORM", "GLFW: %s", g_glfw.last_error);
}

static const int g_keymap[CU_KEY_COUNT] = {GLFW_KEY_W, GLFW_KEY_A, GLFW_KEY_S, GLFW_KEY_D, GLFW_KEY_Q,
                                           GLFW_KEY_E, GLFW_KEY_LEFT_SHIFT, GLFW_KEY_LEFT_CONTROL,
                                           GLFW_KEY_SPACE, GLFW_KEY_ESCAPE, GLFW_KEY_LEFT_BRACKET,
                                           GLFW_KEY_RIGHT_BRACKET};

static void on_key(GLFWwindow *win, int key, int scancode, int action, int mods) {
    (void)win; (void)scancode;
    if (action != GLFW_PRESS && action != GLFW_REPEAT) return;
    for (int k = 0; k < CU_KEY_COUNT; k++)
        if (g_keymap[k] == key) {
            if (action == GLFW_PRESS) g_glfw.tapped[k] = true;
            g_glfw.presses[k]++;
            if (mods & GLFW_MOD_SHIFT) g_glfw.presses_shift[k]++;
        }
}

static bool win_live(cu_window w) {
    return w.id != 0 && g_glfw.win && (w.id >> 16) == g_glfw.generation && (w.id & 0xffffu) == 1u;
}

cu_window cu_window_make(const cu_window_desc *desc, cu_error *err) {
    cu_window none = {0};
    cu_window_desc d = desc ? *desc : (cu_window_desc){0};
    if (d.width <= 0) d.width = 1280;
    if (d.height <= 0) d.height = 720;
    if (!d.title) d.title = "cumulus";
    if (g_glfw.win) {
        cu_error_set(err, CU_EXIT_IO, "GLFW: a window is already open (one per process)");
        return none;
    }
    if (!cu_platform_has_display()) {
        cu_error_set(err, CU_EXIT_IO, "GLFW: no display (DISPLAY and WAYLAND_DISPLAY are unset); "
                                      "use `cumulus render` for headless frames");
        return none;
    }
    glfwSetErrorCallback(on_error);
    if (!g_glfw.inited) {
        if (!glfwInit()) {
            cu_error_set(err, CU_EXIT_IO, "GLFW: glfwInit failed: %s", g_glfw.last_error);
            return none;
        }
        g_glfw.inited = true;
    }
    glfwDefaultWindowHints();
    glfwWindowHint(GLFW_CLIENT_API, GLFW_OPENGL_API);
    glfwWindowHint(GLFW_CONTEXT_VERSION_MAJOR, 3);
    glfwWindowHint(GLFW_CONTEXT_VERSION_MINOR, 3);
    glfwWindowHint(GLFW_OPENGL_PROFILE, GLFW_OPENGL_CORE_PROFILE);
    glfwWindowHint(GLFW_OPENGL_FORWARD_COMPAT, GLFW_TRUE);
    glfwWindowHint(GLFW_VISIBLE, d.hidden ? GLFW_FALSE : GLFW_TRUE);
    glfwWindowHint(GLFW_DEPTH_BITS, 0); /* the renderer draws into its own framebuffer objects */
    g_glfw.win = glfwCreateWindow(d.width, d.height, d.title, NULL, NULL);
    if (!g_glfw.win) {
        cu_error_set(err, CU_EXIT_IO, "GLFW: cannot open a %dx%d window with GL 3.3 core: %s", d.width, d.height,
                     g_glfw.last_error);
        glfwTerminate();
        g_glfw.inited = false;
        return none;
    }
    glfwMakeContextCurrent(g_glfw.win);
    glfwSetKeyCallback(g_glfw.win, on_key);
    memset(g_glfw.tapped, 0, sizeof g_glfw.tapped);
    memset(g_glfw.presses, 0, sizeof g_glfw.presses);
    memset(g_glfw.presses_shift, 0, sizeof g_glfw.presses_shift);
    glfwSwapInterval(d.vsync ? 1 : 0);
    g_glfw.generation = (g_glfw.generation + 1) & 0xffffu;
    if (!g_glfw.generation) g_glfw.generation = 1;
    g_glfw.captured = false;
    g_glfw.have_last = false;
    g_glfw.mouse_was_down = false;
    return (cu_window){(g_glfw.generation << 16) | 1u};
}

void cu_window_destroy(cu_window w) {
    if (!win_live(w)) return;
    glfwDestroyWindow(g_glfw.win);
    g_glfw.win = NULL;
    /* GLFW stays initialised (the next window reuses it; the process exit closes the display).
     * glfwTerminate would close the X display, which makes Mesa unload its GL driver, and the
     * driver's own small leaks could then no longer be attributed and suppressed under LSan. */
}

void cu_window_poll(cu_window w, cu_input *in) {
    memset(in, 0, sizeof *in);
    if (!win_live(w)) {
        in->close_requested = true;
        return;
    }
    glfwPollEvents();
    GLFWwindow *win = g_glfw.win;
    for (int k = 0; k < CU_KEY_COUNT; k++) {
        in->down[k] = glfwGetKey(win, g_keymap[k]) == GLFW_PRESS || g_glfw.tapped[k];
        in->presses[k] = g_glfw.presses[k];
        in->presses_shift[k] = g_glfw.presses_shift[k];
        g_glfw.presses_shift[k] = 0;
        g_glfw.tapped[k] = false;
        g_glfw.presses[k] = 0;
    }
    if (glfwGetKey(win, GLFW_KEY_RIGHT_SHIFT) == GLFW_PRESS) in->down[CU_KEY_SHIFT] = true;
    bool mouse = glfwGetMouseButton(win, GLFW_MOUSE_BUTTON_LEFT) == GLFW_PRESS;
    if (mouse && !g_glfw.mouse_was_down) {
        g_glfw.captured = !g_glfw.captured;
        glfwSetInputMode(win, GLFW_CURSOR, g_glfw.captured ? GLFW_CURSOR_DISABLED : GLFW_CURSOR_NORMAL);
        g_glfw.have_last = false;
    }
    g_glfw.mouse_was_down = mouse;
    double x, y;
    glfwGetCursorPos(win, &x, &y);
    if (g_glfw.captured && g_glfw.have_last) {
        in->mouse_dx = x - g_glfw.last_x;
        in->mouse_dy = y - g_glfw.last_y;
    }
    g_glfw.last_x = x;
    g_glfw.last_y = y;
    g_glfw.have_last = true;
    in->captured = g_glfw.captured;
    in->close_requested = glfwWindowShouldClose(win) != 0;
}

void cu_window_swap(cu_window w) {
    if (win_live(w)) glfwSwapBuffers(g_glfw.win);
}

void cu_window_set_title(cu_window w, const char *title) {
    if (win_live(w)) glfwSetWindowTitle(g_glfw.win, title);
}

void cu_window_framebuffer_size(cu_window w, int *width, int *height) {
    *width = *height = 0;
    if (win_live(w)) glfwGetFramebufferSize(g_glfw.win, width, height);
}
