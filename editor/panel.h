/* panel.h — the property panel (issue 9), generated from the reflection tables: with one cloud
 * selected, every numeric/bool/enum field of cu_type_cloud (nested "bake" and "phase" sections
 * included, as dotted paths) is a row with [-] and [+] buttons, and each ellipsoid a row with
 * radius [-]/[+] and [x] remove, plus an "add ellipsoid" row; with none selected, the scene's
 * fields (cu_type_scene: sun direction as azimuth/elevation, shadows, scene bake settings). Rows
 * are rebuilt from the document every frame (cu_panel_build), drawn into an overlay draw list
 * (cu_panel_draw), and a click is a document command (cu_panel_click). No GL.
 */
#ifndef CU_EDITOR_PANEL_H
#define CU_EDITOR_PANEL_H

#include <stdbool.h>

#include "editor/editor.h"
#include "editor/overlay.h"

#define CU_PANEL_MAX_ROWS 96

typedef enum cu_panel_action {
    CU_PA_NONE = 0,
    CU_PA_FIELD,       /* path/elem of cloud `cloud` (-1: scene) stepped by dir */
    CU_PA_ELL_RADIUS,  /* ellipsoid `elem` of `cloud`: radii × 1.1^dir */
    CU_PA_ELL_REMOVE,
    CU_PA_ELL_ADD,
    CU_PA_SUN_AZIMUTH, /* ±5° */
    CU_PA_SUN_ELEVATION,
    CU_PA_HEADER,
} cu_panel_action;

typedef struct cu_panel_row {
    char text[112];
    int action;        /* cu_panel_action */
    char path[64];
    int cloud, elem;
    bool one_button;   /* only [x] (remove) or [+] (add) */
} cu_panel_row;

typedef struct cu_panel {
    float x, y, width, row_h, scale;
    cu_panel_row rows[CU_PANEL_MAX_ROWS];
    int row_count;
} cu_panel;

void cu_panel_build(cu_panel *p, const cu_edoc *d);
/* Inside the panel's rectangle (clicks there never reach the 3-D view). */
bool cu_panel_contains(const cu_panel *p, double x, double y);
/* Apply the button under (x, y); true when a button was hit (the edit may still be refused). */
bool cu_panel_click(cu_panel *p, cu_edoc *d, double x, double y);
/* Button rectangles of row r: minus (k = 0) and plus (k = 1); false when the row has none. */
bool cu_panel_button(const cu_panel *p, int r, int k, float *x, float *y, float *w, float *h);
void cu_panel_draw(const cu_panel *p, cu_ovl *o);

#endif
