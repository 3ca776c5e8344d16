/* cmd_clouds.c — registers the cloud module as the renderer's cloud source at start-up (issue 6),
 * so every GL command that draws a scene (render --mode billboard, view, bench frame) shows its
 * baked clouds. */
#include "billboard_gl/cloud_source.h"

__attribute__((constructor)) static void clouds_source_register(void) { cu_clouds_source_register(); }
