/* cmd_clouds.c — registers the cloud module as the renderer's cloud source at start-up (docs/runtime_systems.md),
 * so every GL command that draws a scene (render --mode billboard, view, bench frame) shows its
 * baked clouds. */
#include "billboard/cloud_source.h"

__attribute__((constructor)) static void clouds_source_register(void) { cu_clouds_source_register(); }
