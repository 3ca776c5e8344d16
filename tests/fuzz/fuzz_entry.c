/* fuzz_entry.c — see fuzz_entry.h. Compiled into every fuzz target and into the regression test. */
#include "tests/fuzz/fuzz_entry.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "assets/disk_cache.h"
#include "core/image.h"
#include "core/log.h"
#include "core/texenc.h"
#include "editor/input_script.h"
#include "scene/scene.h"

#ifdef CU_FUZZ_HAVE_SCRIPT
#include "playthrough/script.h"
#endif

/* Largest decoded PNG the harness accepts (pixels). Headers claiming more are refused (after
 * stbi_info) before stb allocates and inflates: otherwise most executions are spent filling
 * multi-megapixel buffers and the fuzzer runs at a few hundred inputs a second. 256² still covers
 * every decoder path (filters, interlacing, bit depths, palettes). */
#define CU_FUZZ_PNG_MAX_PIXELS ((size_t)256 * 256)

/* The parsers take (text, len) and must not read past len: hand them an exact-size heap copy
 * (no terminating NUL) so ASan sees any over-read. */
static char *exact_copy(const uint8_t *data, size_t size) {
    char *t = malloc(size ? size : 1);
    if (t && size) memcpy(t, data, size);
    return t;
}

int cu_fuzz_scene(const uint8_t *data, size_t size) {
    char *text = exact_copy(data, size);
    if (!text) return 0;
    cu_scene s;
    cu_error err = {0};
    int st = cu_scene_load_memory(&s, text, size, "fuzz.json", &err);
    if (st == 0) {
        /* An accepted scene must survive the round trip (docs/scene.md "Canonical form"): what
         * is saved loads again, and saving that gives the same bytes. A break is a bug: abort,
         * so the fuzzer keeps the input. */
        char *json = cu_scene_to_json(&s);
        if (json) {
            cu_scene s2;
            cu_error err2 = {0};
            if (cu_scene_load_memory(&s2, json, strlen(json), "fuzz-saved.json", &err2) != 0) {
                fprintf(stderr, "fuzz_scene: the saved scene does not load: %s\n", err2.msg);
                abort();
            }
            char *json2 = cu_scene_to_json(&s2);
            if (json2 && strcmp(json, json2) != 0) {
                fprintf(stderr, "fuzz_scene: load -> save is not a fixed point\n");
                abort();
            }
            free(json2);
            cu_scene_free(&s2);
            free(json);
        }
        cu_scene_free(&s);
    }
    free(text);
    return st;
}

int cu_fuzz_pfm(const uint8_t *data, size_t size) {
    uint8_t *buf = (uint8_t *)exact_copy(data, size);
    if (!buf) return 0;
    int w = 0, h = 0, ch = 0;
    float *px = NULL;
    cu_error err = {0};
    int st = cu_pfm_parse(buf, size, &w, &h, &ch, &px, &err);
    if (st == 0) {
        volatile float sum = 0; /* touch every sample: the size must match the allocation */
        for (size_t i = 0; i < (size_t)w * (size_t)h * (size_t)ch; i++) sum += px[i];
        (void)sum;
    }
    free(px);
    free(buf);
    return st;
}

int cu_fuzz_cache_record(const uint8_t *data, size_t size) {
    char *text = exact_copy(data, size);
    if (!text) return 0;
    cu_cache_entry e;
    char dir[256];
    cu_error err = {0};
    int st = cu_disk_cache_parse_record(text, size, &e, dir, sizeof dir, &err);
    if (st == 0) {
        if (strlen(dir) >= sizeof dir) abort();
        cu_cache_entry_free(&e);
    }
    free(text);
    return st;
}

int cu_fuzz_texenc(const uint8_t *data, size_t size) {
    cu_texenc e;
    cu_error err = {0};
    int st = cu_texenc_unpack(data, size, &e, &err);
    if (st == 0) { /* every level must be inside the data and decode */
        for (int l = 0; l < e.levels; l++) {
            if (e.offset[l] + e.size[l] > e.bytes) abort();
            cu_image img;
            if (cu_texenc_decode(&e, l, &img, &err) == 0) cu_image_free(&img);
        }
        cu_texenc_free(&e);
    }
    return st;
}

int cu_fuzz_script(const uint8_t *data, size_t size) {
#ifdef CU_FUZZ_HAVE_SCRIPT
    char *text = exact_copy(data, size);
    if (!text) return 0;
    cu_play_script s;
    cu_error err = {0};
    int st = cu_play_script_load_memory(&s, text, size, "fuzz-script.json", ".", NULL, &err);
    if (st == 0) {
        /* What `cumulus play` does next without a renderer: apply every action to the default
         * scene and evaluate the camera path, so the validated values are also used. */
        cu_scene scene;
        cu_error e2 = {0};
        if (cu_scene_load_default(&scene, &e2) == 0) {
            for (int i = 0; i < s.step_count; i++) {
                cu_error e3 = {0};
                cu_play_apply_action(&scene, &s, &s.steps[i], &e3);
            }
            double eye[3], look[3];
            double d = s.duration > 0 ? s.duration : 0;
            for (int k = 0; k <= 4; k++) cu_play_camera_at(&s, &scene, d * k / 4.0, eye, look);
            cu_play_camera_at(&s, &scene, -1.0, eye, look);
            cu_play_camera_at(&s, &scene, d + 1.0, eye, look);
            cu_scene_free(&scene);
        }
        cu_play_script_free(&s);
    }
    free(text);
    return st;
#else
    (void)data;
    (void)size;
    return 0;
#endif
}

/* PNG: the harness decodes with the same call the runtime uses (stb), then converts the pixels
 * the way cu_image_read_png does. In the fuzz build (CU_FUZZ_STB_STATIC) stb comes from
 * fuzz_stb.c, compiled into the target so the decoder itself is instrumented; elsewhere (the
 * regression replay) from Debian's libstb, as in the program. */
#ifdef CU_FUZZ_STB_STATIC
#include "tests/fuzz/fuzz_stb.h"
#define png_info cu_fuzz_stbi_info
#define png_load cu_fuzz_stbi_load
#define png_free cu_fuzz_stbi_free
#else
#include <stb_image.h>
#define png_info stbi_info_from_memory
#define png_load stbi_load_from_memory
#define png_free stbi_image_free
#endif

/* The runtime's own guard (core/image.h, cu_png_check) runs first, as in cu_image_read_png, so
 * the fuzzer exercises it too: stb_image 2.27 grows its IDAT buffer to what a chunk header claims
 * and inflates without a limit (a 60-byte file claiming a 2 GiB chunk, or a 261 kB one inflating
 * to 256 MiB for an 8x2 image, tests/fuzz/regressions/png/). */
int cu_fuzz_png(const uint8_t *data, size_t size) {
    if (size > (size_t)INT32_MAX) return 0;
    int w, h, n;
    char why[256];
    if (cu_png_check(data, size, &w, &h, NULL, why, sizeof why)) return CU_EXIT_INPUT;
    uint8_t *buf = (uint8_t *)exact_copy(data, size);
    if (!buf) return 0;
    int st = CU_EXIT_INPUT;
    if (png_info(buf, (int)size, &w, &h, &n) && w > 0 && h > 0 &&
        (size_t)w * (size_t)h <= CU_FUZZ_PNG_MAX_PIXELS) {
        unsigned char *px = png_load(buf, (int)size, &w, &h, &n, 4);
        if (px) {
            /* The float conversion is plain loops over w*h: run it on small images only, the
             * page faults of a fresh calloc per input would otherwise dominate (ASan quarantine). */
            cu_image img;
            if ((size_t)w * (size_t)h > 4096) {
                st = 0;
            } else if (cu_image_alloc(&img, w, h) == 0) {
                cu_image_from_rgba8(&img, px);
                cu_image_free(&img);
                st = 0;
            }
            png_free(px);
        }
    }
    free(buf);
    return st;
}

/* Editor input script (editor/input_script.c, what `cumulus edit --script` reads): the parser takes
 * NUL-terminated text, so the input gets a NUL after an exact-size copy of its bytes. An accepted
 * script must hold what the editor relies on: frames in order, known kinds, named screenshots. */
int cu_fuzz_edit_script(const uint8_t *data, size_t size) {
    char *text = malloc(size + 1);
    if (!text) return 0;
    memcpy(text, data, size);
    text[size] = 0;
    cu_ed_script s;
    cu_error err = {0};
    int st = cu_ed_script_parse(&s, text, "fuzz-edit.json", NULL, &err);
    if (st == 0) {
        for (int i = 0; i < s.count; i++) {
            const cu_ed_script_item *it = &s.items[i];
            if (it->frame < 0 || (i > 0 && it->frame < s.items[i - 1].frame) || it->frame > s.last_frame ||
                it->kind < CU_SCRIPT_EVENT ||
                (it->kind == CU_SCRIPT_SCREENSHOT && !it->file[0]))
                abort();
        }
        cu_ed_script_free(&s);
    } else if (!err.msg[0]) {
        abort(); /* a refusal always says why */
    }
    free(text);
    return st;
}
