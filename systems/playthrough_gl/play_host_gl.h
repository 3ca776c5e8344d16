/* play_host_gl.h — the real playthrough host: the run-time renderer, headless (docs/playthrough.md).
 *
 * An EGL headless session (frame/gfx_scene.h) draws each frame — sky, sunlit terrain and the cloud
 * billboards of the cloud source its desc names — into an off-screen target and reads back
 * the presented 8-bit image and, when the runner asks, the clouds alone (no sky, no terrain; the
 * --float picture of docs/contract.md §6.4). Actions edit the host's scene copy (cu_play_apply_action) and then
 * reach the renderer: a new sun updates the sky and terrain lighting; a cloud or bake change hands
 * the edited scene to the cloud source again (destroy + make: what it rebakes, and whether in the
 * background, is the source's business). Bakes pending = the source's own count (its `pending`
 * hook; without one, the jobs outstanding in the job system) + texture uploads still queued +
 * weighted cloud layers that are not VALID yet.
 *
 * Without a cloud source no clouds are drawn and the host says so (clouds_available = false), so
 * cloud assertions are reported UNAVAILABLE, never passed. Built only with CUMULUS_GL.
 */
#ifndef CU_PLAY_HOST_GL_H
#define CU_PLAY_HOST_GL_H

#include "frame/gfx_scene.h"
#include "playthrough/play.h"

typedef struct cu_play_gl cu_play_gl;

typedef struct cu_play_gl_desc {
    int threads;        /* job-system workers when the host starts it (<= 0: cores − 1) */
    const cu_cloud_source *clouds; /* what draws the clouds (copied); NULL: none */
    const cu_gfx_desc *gfx;        /* the session's gfx settings (copied); NULL: the defaults */
} cu_play_gl_desc;

/* Start the headless session and fill *host. Failure: CU_EXIT_IO (no EGL, no GL 3.3). Release
 * with cu_play_gl_destroy. */
cu_status cu_play_gl_make(const cu_play_gl_desc *d, cu_play_host *host, cu_play_gl **out, cu_error *err);
void cu_play_gl_destroy(cu_play_gl *g);
/* GL_RENDERER of the session ("llvmpipe (...)"). */
const char *cu_play_gl_renderer(const cu_play_gl *g);

#endif
