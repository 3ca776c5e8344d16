/* glfw_input.c — the editor's window events from GLFW (docs/editor.md). engine/platform's cu_input is
 * the free-fly viewer's (a few held keys, mouse look); the editor needs every press with its
 * modifiers, the cursor and the buttons, so this file installs its own callbacks on the window
 * whose context is current (the one cu_gfx_session_begin_window made) and queues
 * controller.h events. With platform_glfw.c, the only files that include GLFW.
 */
#include <string.h>

#include <GLFW/glfw3.h>

#include "editor/controller.h"
#include "editor/glfw_input.h"

#define QMAX 512
static cu_ed_event g_q[QMAX];
static int g_n;
static GLFWwindow *g_win;

static void push(const cu_ed_event *e) {
    if (g_n < QMAX) g_q[g_n++] = *e;
}

static int mods_of(int m) {
    return (m & GLFW_MOD_SHIFT ? CU_ED_MOD_SHIFT : 0) | (m & GLFW_MOD_CONTROL ? CU_ED_MOD_CTRL : 0) |
           (m & GLFW_MOD_ALT ? CU_ED_MOD_ALT : 0);
}

static int key_of(int k) {
    if ((k >= GLFW_KEY_A && k <= GLFW_KEY_Z) || (k >= GLFW_KEY_0 && k <= GLFW_KEY_9)) return k; /* ASCII */
    switch (k) {
    case GLFW_KEY_ESCAPE: return CU_ED_KEY_ESCAPE;
    case GLFW_KEY_DELETE: case GLFW_KEY_BACKSPACE: return CU_ED_KEY_DELETE;
    case GLFW_KEY_TAB: return CU_ED_KEY_TAB;
    case GLFW_KEY_ENTER: case GLFW_KEY_KP_ENTER: return CU_ED_KEY_ENTER;
    case GLFW_KEY_LEFT_SHIFT: case GLFW_KEY_RIGHT_SHIFT: return CU_ED_KEY_SHIFT;
    case GLFW_KEY_LEFT_CONTROL: case GLFW_KEY_RIGHT_CONTROL: return CU_ED_KEY_CTRL;
    case GLFW_KEY_LEFT_ALT: case GLFW_KEY_RIGHT_ALT: return CU_ED_KEY_ALT;
    case GLFW_KEY_SPACE: return CU_ED_KEY_SPACE;
    case GLFW_KEY_LEFT_BRACKET: return '[';
    case GLFW_KEY_RIGHT_BRACKET: return ']';
    default: return -1;
    }
}

static void on_key(GLFWwindow *w, int key, int scancode, int action, int mods) {
    (void)w;
    (void)scancode;
    int k = key_of(key);
    if (k < 0 || action == GLFW_REPEAT) return;
    push(&(cu_ed_event){.type = action == GLFW_PRESS ? CU_ED_KEY_DOWN : CU_ED_KEY_UP, .key = k, .mods = mods_of(mods)});
}

static void on_button(GLFWwindow *w, int button, int action, int mods) {
    double x, y;
    glfwGetCursorPos(w, &x, &y);
    int b = button == GLFW_MOUSE_BUTTON_LEFT ? 0 : button == GLFW_MOUSE_BUTTON_RIGHT ? 1 : 2;
    push(&(cu_ed_event){.type = action == GLFW_PRESS ? CU_ED_MOUSE_DOWN : CU_ED_MOUSE_UP, .button = b, .x = x, .y = y,
                        .mods = mods_of(mods)});
}

static int cur_mods(GLFWwindow *w) {
    int m = 0;
    if (glfwGetKey(w, GLFW_KEY_LEFT_SHIFT) == GLFW_PRESS || glfwGetKey(w, GLFW_KEY_RIGHT_SHIFT) == GLFW_PRESS) m |= CU_ED_MOD_SHIFT;
    if (glfwGetKey(w, GLFW_KEY_LEFT_CONTROL) == GLFW_PRESS || glfwGetKey(w, GLFW_KEY_RIGHT_CONTROL) == GLFW_PRESS) m |= CU_ED_MOD_CTRL;
    if (glfwGetKey(w, GLFW_KEY_LEFT_ALT) == GLFW_PRESS || glfwGetKey(w, GLFW_KEY_RIGHT_ALT) == GLFW_PRESS) m |= CU_ED_MOD_ALT;
    return m;
}

static void on_cursor(GLFWwindow *w, double x, double y) {
    push(&(cu_ed_event){.type = CU_ED_MOUSE_MOVE, .x = x, .y = y, .mods = cur_mods(w)});
}

static void on_scroll(GLFWwindow *w, double dx, double dy) {
    (void)dx;
    push(&(cu_ed_event){.type = CU_ED_SCROLL, .y = dy, .mods = cur_mods(w)});
}

/* Text for the panel's number fields (the key callback cannot tell '-' on a German keyboard). */
static void on_char(GLFWwindow *w, unsigned int codepoint) {
    (void)w;
    push(&(cu_ed_event){.type = CU_ED_CHAR, .key = (int)codepoint});
}

static void on_close(GLFWwindow *w) {
    glfwSetWindowShouldClose(w, GLFW_FALSE); /* the controller asks first when there are unsaved changes */
    push(&(cu_ed_event){.type = CU_ED_CLOSE});
}

bool cu_ed_glfw_attach(void) {
    g_win = glfwGetCurrentContext();
    if (!g_win) return false;
    glfwSetKeyCallback(g_win, on_key);
    glfwSetMouseButtonCallback(g_win, on_button);
    glfwSetCursorPosCallback(g_win, on_cursor);
    glfwSetScrollCallback(g_win, on_scroll);
    glfwSetCharCallback(g_win, on_char);
    glfwSetWindowCloseCallback(g_win, on_close);
    g_n = 0;
    return true;
}

int cu_ed_glfw_poll(cu_ed_event *out, int max) {
    glfwPollEvents();
    int n = g_n < max ? g_n : max;
    memcpy(out, g_q, sizeof *out * (size_t)n);
    memmove(g_q, g_q + n, sizeof *g_q * (size_t)(g_n - n));
    g_n -= n;
    return n;
}
