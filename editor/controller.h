/* controller.h — the editor's input handling without GL (docs/editor.md): window events (from GLFW,
 * from an input script, or from a test) → camera, selection, gestures and document commands.
 *
 * Bindings (docs/editor.md):
 *   left click            select the cloud under the cursor (ray vs ellipsoids); Shift toggles it
 *                         in a multi-selection; empty space clears (without Shift)
 *   left drag on a selected cloud   move the selection on the ground plane (the horizontal plane
 *                         through the grabbed point); with Alt or Ctrl held: change height
 *   R / S                 rotate about y / scale uniformly by moving the mouse left-right; left
 *                         click or Enter confirms, right click or Esc cancels
 *   right drag            orbit around the selection (orbit mode) / look around (fly mode);
 *                         WASD (+Q/E down/up, Shift fast) fly while the right button is held
 *   wheel                 zoom (orbit distance); over the panel: scroll its rows
 *   Tab                   orbit ↔ free-fly
 *   F                     frame the selection
 *   Ctrl+D duplicate, Delete/X delete, Shift+A add a cloud (template) under the cursor
 *   Ctrl+Z undo, Ctrl+Shift+Z or Ctrl+Y redo, Ctrl+S save
 *   Esc (or the window's close button) quits; with unsaved changes the first press only asks
 *   (the title says so) and a second press within 3 s quits without saving
 *   Panel (left column): [-]/[+] buttons change a field, generated from the reflection tables;
 *                         a click on a number's text types a new value (Enter sets, Esc cancels;
 *                         while typing, keys go to the field, not to the bindings above)
 */
#ifndef CU_EDITOR_CONTROLLER_H
#define CU_EDITOR_CONTROLLER_H

#include <stdbool.h>

#include "editor/editor.h"
#include "editor/panel.h"

enum { CU_ED_MOD_SHIFT = 1, CU_ED_MOD_CTRL = 2, CU_ED_MOD_ALT = 4 };

/* Keys: 'A'..'Z', '0'..'9' as their ASCII codes; the rest: */
enum {
    CU_ED_KEY_ESCAPE = 256, CU_ED_KEY_DELETE, CU_ED_KEY_TAB, CU_ED_KEY_ENTER, CU_ED_KEY_SHIFT, CU_ED_KEY_CTRL,
    CU_ED_KEY_ALT, CU_ED_KEY_SPACE, CU_ED_KEY_COUNT
};

typedef enum cu_ed_event_type {
    CU_ED_KEY_DOWN = 1, CU_ED_KEY_UP, CU_ED_MOUSE_DOWN, CU_ED_MOUSE_UP, CU_ED_MOUSE_MOVE, CU_ED_SCROLL, CU_ED_CLOSE,
    CU_ED_CHAR /* text typed: key = the Unicode code point (GLFW's char callback) */
} cu_ed_event_type;

typedef struct cu_ed_event {
    int type;        /* cu_ed_event_type */
    int key;         /* KEY_*: the key */
    int button;      /* MOUSE_*: 0 left, 1 right, 2 middle */
    double x, y;     /* cursor in window pixels (top left origin); SCROLL: y = wheel steps */
    int mods;        /* CU_ED_MOD_* held */
} cu_ed_event;

typedef enum cu_ed_tool {
    CU_TOOL_NONE = 0, CU_TOOL_MOVE, CU_TOOL_HEIGHT, CU_TOOL_ROTATE, CU_TOOL_SCALE, CU_TOOL_ORBIT
} cu_ed_tool;

typedef struct cu_edapp {
    cu_edoc *doc;
    int width, height;       /* viewport pixels */
    double fov;              /* vertical degrees */
    /* camera: orbit (target, distance, yaw, pitch) or fly (eye, yaw, pitch); radians */
    bool fly;
    double target[3], dist, yaw, pitch, eye[3];
    /* input state */
    double mx, my;
    bool button[3], key[CU_ED_KEY_COUNT];
    int mods;
    /* gesture */
    int tool;
    double press_x, press_y, plane_y, grab[3];
    bool pressed_on_selection, dragged;
    /* quit */
    bool quit;
    double quit_armed_at;    /* time of the first Esc with unsaved changes; 0 = not armed */
    double now;              /* seconds, advanced by cu_edapp_update */
    /* requests the window handles (file I/O, frames) */
    bool save_requested;
    char status[160];        /* last message for the title/overlay */
    double status_at;
    cu_panel panel;
    int gestures;            /* committed gestures (tests) */
    unsigned panel_msg_seen; /* the panel's message serial last copied to the status line */
} cu_edapp;

void cu_edapp_init(cu_edapp *a, cu_edoc *doc, int width, int height);
/* Camera from the scene's camera (orbit about its look point). */
void cu_edapp_camera_from_scene(cu_edapp *a);
void cu_edapp_event(cu_edapp *a, const cu_ed_event *e);
void cu_edapp_update(cu_edapp *a, double dt);
void cu_edapp_view(const cu_edapp *a, double eye[3], double look[3]);
/* The view ray through pixel (x, y): origin = eye, dir unit. */
void cu_edapp_ray(const cu_edapp *a, double x, double y, double o[3], double dir[3]);
void cu_edapp_frame_selection(cu_edapp *a);
/* Set the status line (printf). */
void cu_edapp_status(cu_edapp *a, const char *fmt, ...) __attribute__((format(printf, 2, 3)));

#endif
