/* clouds.c — the cloud source and the gfx settings of the GL commands (clouds.h). */
#include "app/clouds.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "app/cli.h"

static struct {
    bool async, async_set;
    bool plan_off;
    double gpu_budget_mib; /* < 0: $CUMULUS_GPU_BUDGET_MB */
    cu_clouds_plan_inputs_fn plan_fn;
    void *plan_user;
    char watch[4096];
} g_set = {.gpu_budget_mib = -1};

void cu_app_clouds_set_async(bool async) {
    g_set.async = async;
    g_set.async_set = true;
}

void cu_app_clouds_set_plan(bool follow) { g_set.plan_off = !follow; }

void cu_app_clouds_set_gpu_budget(double mib) { g_set.gpu_budget_mib = mib; }

void cu_app_clouds_set_plan_inputs(cu_clouds_plan_inputs_fn fn, void *user) {
    g_set.plan_fn = fn;
    g_set.plan_user = user;
}

void cu_app_clouds_set_watch(const char *scene_path) {
    snprintf(g_set.watch, sizeof g_set.watch, "%s", scene_path ? scene_path : "");
}

/* The source's settings for a scene: the flags, then the environment. */
static cu_status app_desc(cu_clouds_source_desc *d, cu_error *err) {
    memset(d, 0, sizeof *d);
    const char *b = g_set.gpu_budget_mib >= 0 ? NULL : getenv("CUMULUS_GPU_BUDGET_MB");
    char *end = NULL;
    double mb = b && *b ? strtod(b, &end) : g_set.gpu_budget_mib > 0 ? g_set.gpu_budget_mib : 0;
    if (b && *b && (!end || *end || !(mb >= 0) || mb > 1e7)) {
        cu_error_set(err, CU_EXIT_INPUT, "CUMULUS_GPU_BUDGET_MB=%s: not a number of MiB in [0, 1e7]", b);
        return CU_EXIT_INPUT;
    }
    if (mb > 0) d->gpu_budget_bytes = (uint64_t)(mb * 1048576.0);
    if (g_set.async_set) {
        d->async = g_set.async;
    } else {
        const char *e = getenv("CUMULUS_CLOUDS_ASYNC");
        d->async = e && *e && strcmp(e, "0") != 0;
    }
    d->bake_dir = getenv("CUMULUS_BAKE_DIR");
    d->cache_dir = getenv("CUMULUS_CLOUD_CACHE");
    d->watch_scene = g_set.watch;
    d->no_plan = g_set.plan_off;
    d->plan_inputs = g_set.plan_fn;
    d->plan_inputs_user = g_set.plan_user;
    d->generic_loop = cu_app.generic_loop;
    d->paths = cu_app_paths();
    return 0;
}

static cu_status app_make(void *ctx, const cu_scene *scene, void **user, cu_error *err) {
    (void)ctx;
    *user = NULL;
    cu_clouds_source_desc d;
    cu_status st = app_desc(&d, err);
    return st ? st : cu_clouds_source_make(scene, &d, user, err);
}

const cu_cloud_source *cu_app_clouds(void) {
    static cu_cloud_source src;
    if (!src.make) {
        src = cu_clouds_gfx_source;
        src.make = app_make;
    }
    return &src;
}

const cu_gfx_desc *cu_app_gfx_desc(void) {
    static cu_gfx_desc gd;
    const char *direct = getenv("CUMULUS_GFX_DIRECT");
    gd.hdr_always = direct && !strcmp(direct, "0");
    gd.assets_dir = cu_app.assets_dir;
    return &gd;
}
