/* pc_check.c — built by test_embed with nothing but `pkg-config --cflags --libs --static cumulus`
 * against the installed prefix: the pkg-config file alone is enough to compile, link and run a
 * headless cumulus program (load the embedded scene, update, query, destroy). */
#include <cumulus/cumulus.h>
#include <stdio.h>

int main(void) {
    cumulus_world w = cumulus_world_make(&(cumulus_world_desc){.threads = 1, .views = 4, .resolution = 16, .voxels = 12});
    if (!w.id || cumulus_load_default(w) != CUMULUS_OK) return 1;
    cumulus_update(w, 0.016, NULL);
    int n = cumulus_query_cloud_count(w);
    printf("pc_check: cumulus %d, %d clouds, assets %s\n", cumulus_version(), n, CUMULUS_INSTALL_ASSETS_DIR);
    cumulus_world_destroy(w);
    return n > 0 ? 0 : 1;
}
