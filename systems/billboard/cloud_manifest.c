/* cloud_manifest.c — filling the view cache from a bake folder (manifest.json of SPEC §6, written
 * by cloud_bake/manifest.c), so a run can show clouds baked earlier by `cumulus bake` instead of
 * baking them again (paper §6.1: the images are made in a pre-processing step).
 *
 * A manifest cloud is used only when its hash equals the hash this run would bake under
 * (cu_bake_hash of the scene cloud with the run's settings): a stale folder is ignored cloud by
 * cloud, never shown. PNGs hold straight sRGB; cu_image_read_png gives premultiplied linear.
 */
#include <cjson/cJSON.h>
#include <inttypes.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "billboard/billboard_internal.h"
#include "core/util.h"

static const char *str_of(const cJSON *o, const char *key) {
    const cJSON *v = cJSON_GetObjectItemCaseSensitive(o, key);
    return cJSON_IsString(v) ? v->valuestring : NULL;
}

static bool load_slot(cu_clouds *m, cu_view_set *vs, int k, const char *dir, const char *file, cu_error *err) {
    if (!file) return false;
    char path[2048];
    snprintf(path, sizeof path, "%s/%s", dir, file);
    cu_image img = {0};
    if (cu_image_read_png(&img, path, err)) return false;
    cu_clouds_slot_store(m, vs, k, &img);
    return true;
}

cu_status cu_clouds_load_manifest(cu_clouds *m, const char *dir, int *loaded, cu_error *err) {
    if (loaded) *loaded = 0;
    char path[2048];
    snprintf(path, sizeof path, "%s/manifest.json", dir);
    size_t len = 0;
    char *text = cu_read_file(path, &len, 64u << 20, err);
    if (!text) return CU_EXIT_IO;
    cJSON *root = cJSON_ParseWithLength(text, len);
    free(text);
    const cJSON *clouds = root ? cJSON_GetObjectItemCaseSensitive(root, "clouds") : NULL;
    if (!cJSON_IsArray(clouds)) {
        cJSON_Delete(root);
        cu_error_set(err, CU_EXIT_INPUT, "%s: not a bake manifest (no \"clouds\" array)", path);
        return CU_EXIT_INPUT;
    }
    const cJSON *c;
    cJSON_ArrayForEach(c, clouds) {
        const char *hash = str_of(c, "hash");
        if (!hash) continue;
        for (int i = 0; i < m->set_count; i++) {
            cu_view_set *vs = &m->sets[i];
            char hex[17];
            snprintf(hex, sizeof hex, "%016" PRIx64, vs->hash);
            if (strcmp(hex, hash) != 0 || vs->state == CU_VIEWS_FULL || vs->inflight > 0) continue;
            const cJSON *views = cJSON_GetObjectItemCaseSensitive(c, "views"), *v;
            if (!cJSON_IsArray(views) || cJSON_GetArraySize(views) != vs->n) continue;
            bool ok = true;
            cJSON_ArrayForEach(v, views) {
                const cJSON *idx = cJSON_GetObjectItemCaseSensitive(v, "index");
                int k = cJSON_IsNumber(idx) ? idx->valueint : -1;
                if (k < 0 || k >= vs->n || !load_slot(m, vs, k, dir, str_of(v, "file"), err)) ok = false;
            }
            const cJSON *u = cJSON_GetObjectItemCaseSensitive(c, "under");
            const cJSON *t = cJSON_GetObjectItemCaseSensitive(c, "transmittance");
            if (u && !load_slot(m, vs, vs->n, dir, str_of(u, "file"), err)) ok = false;
            if (t && !load_slot(m, vs, vs->n + 1, dir, str_of(t, "file"), err)) ok = false;
            if (!ok) {
                CU_WARN("CLOUDS", "%s: cloud '%s': incomplete bake (%s); missing views are baked", path, vs->desc.name,
                        err && err->msg[0] ? err->msg : "?");
                for (int k = 0; k < vs->n + 2; k++)
                    if (vs->slots[k].state == SLOT_FAILED) vs->slots[k].state = SLOT_EMPTY;
                cu_clouds_set_refresh(vs);
                continue;
            }
            if (loaded) (*loaded)++;
        }
    }
    cJSON_Delete(root);
    return 0;
}
