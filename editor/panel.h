/* panel.h — the property panel (docs/editor.md), generated from the reflection tables: with one cloud
 * selected, every numeric/bool/enum field of cu_type_cloud (nested "bake" and "phase" sections
 * included, as dotted paths) is a row with [-] and [+] buttons, and each ellipsoid a row with
 * radius [-]/[+] scaling, a row per scalar of cu_type_ellipsoid (centre, radii, densities) and
 * [x] remove, plus an "add ellipsoid" row; with none selected, the scene's
 * fields (cu_type_scene: sun direction as azimuth/elevation, shadows, scene bake settings). Rows
 * are rebuilt from the document every frame (cu_panel_build), drawn into an overlay draw list
 * (cu_panel_draw), and a click is a document command (cu_panel_click). Numbers can also be typed:
 * a click on a row's text opens it for typing, Enter commits one undoable edit (range-checked
 * against the field's reflected range), Esc cancels. The panel scrolls when its rows do not fit
 * the window (cu_panel_scroll, the wheel over it). No GL.
 */
#ifndef CU_EDITOR_PANEL_H
#define CU_EDITOR_PANEL_H

#include <stdbool.h>

#include "editor/editor.h"
#include "editor/overlay.h"

#define CU_PANEL_MAX_ROWS 512 /* about 42 ellipsoids in full; beyond, a row says how many are not shown */

typedef enum cu_panel_action {
    CU_PA_NONE = 0,
    CU_PA_FIELD,       /* path/elem of cloud `cloud` (-1: scene) stepped by dir */
    CU_PA_ELL_RADIUS,  /* ellipsoid `ell` of `cloud`: radii × 1.1^dir */
    CU_PA_ELL_REMOVE,
    CU_PA_ELL_ADD,
    CU_PA_SUN_AZIMUTH, /* ±5° */
    CU_PA_SUN_ELEVATION,
    CU_PA_SUN_TIME,    /* the time of day: ±15 min (docs/time_of_day.md); typed: hours */
    CU_PA_HEADER,
    CU_PA_ELL_FIELD,   /* field `path` (of cu_type_ellipsoid), scalar `elem`, of ellipsoid `ell` */
    CU_PA_CFIELD,      /* key `path` (of cu_type_cloud_field), scalar `elem`, of cloud field `ell` */
    CU_PA_CFIELD_MOVE, /* cloud field `ell`: its area moved ±500 m along x (elem 0) or z (elem 1) */
    CU_PA_CFIELD_BREAK,/* cloud field `ell` replaced by its clouds */
} cu_panel_action;

typedef struct cu_panel_row {
    char text[128];    /* what is drawn: label = value units */
    char label[64], value[40], units[12];
    int action;        /* cu_panel_action */
    char path[64];
    int cloud, elem, ell;
    bool one_button;   /* only [x] (remove) or [+] (add) */
    bool editable;     /* a number that can be typed (click its value) */
    bool integer;
    double min, max;   /* accepted when min < max */
} cu_panel_row;

typedef struct cu_panel {
    float x, y, width, row_h, scale;
    float view_h;      /* pixels available below y (the window less the status bar); 0 = no limit */
    int scroll;        /* first row shown (the wheel over the panel scrolls) */
    cu_panel_row rows[CU_PANEL_MAX_ROWS];
    int row_count;
    /* text entry: the row being typed into (matched by identity across rebuilds) and its text */
    bool editing;
    cu_panel_row edit;
    char buf[32];
    /* the last refusal or result, for the status line; msg_serial bumps with every new one */
    char msg[160];
    unsigned msg_serial;
} cu_panel;

void cu_panel_build(cu_panel *p, const cu_edoc *d);
/* Rows that fit in view_h (all when view_h is 0). */
int cu_panel_visible_rows(const cu_panel *p);
/* Inside the panel's rectangle (clicks there never reach the 3-D view). */
bool cu_panel_contains(const cu_panel *p, double x, double y);
/* A click at (x, y): a button applies its step (true, the edit may still be refused); a click on
 * an editable row's text starts typing into it (true). A click anywhere while typing first
 * commits what was typed. */
bool cu_panel_click(cu_panel *p, cu_edoc *d, double x, double y);
/* Button rectangles of row r: minus (k = 0) and plus (k = 1); false when the row has none or is
 * scrolled out of view. */
bool cu_panel_button(const cu_panel *p, int r, int k, float *x, float *y, float *w, float *h);
/* Top of row r on screen; false when scrolled out of view. */
bool cu_panel_row_y(const cu_panel *p, int r, float *y);
/* Scroll by `rows` (positive: down), clamped; true when it moved. */
bool cu_panel_scroll(cu_panel *p, int rows);
/* Text entry. Start typing into row r (false when it is not editable); a character typed (digits,
 * '.', '-', '+', 'e'; others ignored, false); Backspace; commit = one undoable edit (false and msg
 * says why when the text is not a number or is out of range; typing then goes on); cancel. */
bool cu_panel_begin_edit(cu_panel *p, int r);
bool cu_panel_char(cu_panel *p, unsigned codepoint);
void cu_panel_backspace(cu_panel *p);
bool cu_panel_commit(cu_panel *p, cu_edoc *d);
void cu_panel_cancel(cu_panel *p);
void cu_panel_draw(const cu_panel *p, cu_ovl *o);

#endif
