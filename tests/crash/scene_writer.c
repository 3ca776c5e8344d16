/* scene_writer.c — the victim of the editor-save kill -9 test (tests/unit/test_save_crash.c,
 * docs/reliability.md).
 *
 * Usage: cu_scene_writer PATH FIRST
 * Saves versions FIRST, FIRST+1, ... of a scene (tests/crash/scene_writer.h) to PATH in an endless
 * loop until it is killed, through the editor's Ctrl+S (cu_edoc_save) when the editor core is
 * built in, else through cu_scene_save_file, which cu_edoc_save calls. After each save returns it
 * writes the version (a long, binary) to stdout, so the test knows what was saved for sure; the
 * first one also tells it the writer is up. */
#include <stdio.h>
#include <stdlib.h>
#include <unistd.h>

#include "core/util.h"
#include "tests/crash/scene_writer.h"
#ifdef CU_SW_EDITOR
#include "editor/editor.h"
#endif

int main(int argc, char **argv) {
    if (argc < 3) {
        fprintf(stderr, "usage: cu_scene_writer PATH FIRST\n");
        return 2;
    }
    cu_log_set_level(CU_LOG_ERROR);
    const char *path = argv[1];
    long v = strtol(argv[2], NULL, 10);
    cu_error err = {0};
#ifdef CU_SW_EDITOR
    cu_edoc doc;
    if (cu_edoc_open(&doc, NULL, &err)) {
        fprintf(stderr, "%s\n", err.msg);
        return 3;
    }
    cu_scene *s = &doc.scene;
#else
    cu_scene scene;
    if (cu_scene_load_default(&scene, &err)) {
        fprintf(stderr, "%s\n", err.msg);
        return 3;
    }
    cu_scene *s = &scene;
#endif
    for (;; v++) {
        sw_apply(s, v);
#ifdef CU_SW_EDITOR
        cu_status st = cu_edoc_save(&doc, path, &err);
#else
        cu_status st = cu_scene_save_file(s, path, &err);
#endif
        if (st) {
            fprintf(stderr, "save: %s\n", err.msg);
            return st;
        }
        if (write(1, &v, sizeof v) != (ssize_t)sizeof v) return 3;
    }
}
