/* overlay.h — the editor's 2-D overlay as a draw list (docs/editor.md): filled rectangles, lines and
 * stb_easy_font text in window pixels (origin top left), built without GL (panel.c, the
 * selection outline in app/cmd_edit.c) and drawn by gl_overlay.c after the renderer's frame.
 * Vertices: x, y, r, g, b, a (floats, straight alpha), three per triangle.
 */
#ifndef CU_EDITOR_OVERLAY_H
#define CU_EDITOR_OVERLAY_H

#include <stdbool.h>

typedef struct cu_ovl {
    float *v;      /* 6 floats per vertex */
    int n, cap;    /* vertices */
} cu_ovl;

void cu_ovl_clear(cu_ovl *o);
void cu_ovl_free(cu_ovl *o);
void cu_ovl_rect(cu_ovl *o, float x, float y, float w, float h, const float rgba[4]);
void cu_ovl_line(cu_ovl *o, float x0, float y0, float x1, float y1, float width, const float rgba[4]);
/* Text at (x, y) = top left, scale × the font's ~7 px glyphs; returns the width in pixels. */
float cu_ovl_text(cu_ovl *o, float x, float y, float scale, const char *text, const float rgba[4]);
float cu_ovl_text_width(const char *text, float scale);

/* GL side (gl_overlay.c): draw the list over the default framebuffer of size w×h. */
bool cu_ovl_gl_draw(const cu_ovl *o, int w, int h);
void cu_ovl_gl_shutdown(void);
/* Read the default framebuffer's back buffer (after the overlay) into a PNG. */
bool cu_ovl_gl_screenshot(const char *path, int w, int h);

#endif
