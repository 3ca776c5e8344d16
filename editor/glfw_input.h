/* glfw_input.h — window events for the editor (glfw_input.c; GL builds with a window only). */
#ifndef CU_EDITOR_GLFW_INPUT_H
#define CU_EDITOR_GLFW_INPUT_H

#include <stdbool.h>

#include "editor/controller.h"

/* Install the editor's callbacks on the current context's window; false without one. */
bool cu_ed_glfw_attach(void);
/* Poll the window system and move up to max queued events into out. */
int cu_ed_glfw_poll(cu_ed_event *out, int max);

#endif
