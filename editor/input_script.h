/* input_script.h — `cumulus edit --script FILE`: frame-stamped input events (docs/editor.md), JSON:
 *
 *   {"events": [
 *     {"frame": 5,  "type": "mouse_move", "x": 640, "y": 360},
 *     {"frame": 6,  "type": "mouse_down", "x": 640, "y": 360, "button": "left", "mods": "shift"},
 *     {"frame": 12, "type": "mouse_up",   "x": 740, "y": 360},
 *     {"frame": 13, "type": "key", "key": "Z", "mods": "ctrl"},      // down + up
 *     {"frame": 14, "type": "key_down", "key": "alt"}, {"frame": 15, "type": "key_up", "key": "alt"},
 *     {"frame": 16, "type": "scroll", "y": -2},
 *     {"frame": 17, "type": "wait_bakes"},                            // hold frames until baked
 *     {"frame": 18, "type": "screenshot", "file": "shot.png"},
 *     {"frame": 19, "type": "text", "text": "1200"},                 // typed (panel field)
 *     {"frame": 20, "type": "wait_reload"}]}                          // hold until the scene file
 *                                                                     // changed on disk and was reloaded
 *
 * Frames count from 0; events of one frame apply in file order before it is drawn. Buttons:
 * left/right/middle; mods: "shift", "ctrl", "alt" joined by '+'. Keys: one letter or digit,
 * escape, delete, tab, enter, shift, ctrl, alt, space. Errors name FILE:LINE:COL of the value they
 * are about and the event index.
 */
#ifndef CU_EDITOR_INPUT_SCRIPT_H
#define CU_EDITOR_INPUT_SCRIPT_H

#include "core/log.h"
#include "core/util.h"
#include "editor/controller.h"

enum { CU_SCRIPT_EVENT = 0, CU_SCRIPT_WAIT_BAKES = 1, CU_SCRIPT_SCREENSHOT = 2, CU_SCRIPT_WAIT_RELOAD = 3 };

typedef struct cu_ed_script_item {
    int frame;
    int kind;          /* CU_SCRIPT_* */
    cu_ed_event ev;
    char file[512];    /* screenshot */
} cu_ed_script_item;

typedef struct cu_ed_script {
    cu_ed_script_item *items;
    int count;
    int last_frame;
} cu_ed_script;

/* paths: where a screenshot "file" may lead (core/util.h cu_path_policy; relative to the current
 * folder; NULL: the zero policy, any name). */
cu_status cu_ed_script_load(cu_ed_script *s, const char *path, const cu_path_policy *paths, cu_error *err);
cu_status cu_ed_script_parse(cu_ed_script *s, const char *text, const char *name, const cu_path_policy *paths,
                             cu_error *err);
void cu_ed_script_free(cu_ed_script *s);
int cu_ed_key_from_name(const char *name); /* -1 if unknown */

#endif
