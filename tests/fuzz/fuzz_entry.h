/* fuzz_entry.h — the entry points the fuzz targets drive (docs/reliability.md "Fuzz targets").
 *
 * Each cu_fuzz_<target>() feeds one input to one parser exactly the way the program would, then
 * releases what the parser returned. The libFuzzer targets (tests/fuzz/fuzz_target.c) and the
 * regression replay (tests/unit/test_fuzz_regressions.c) both call these, so a crash file found
 * by the fuzzer reproduces under the ordinary ASan test build through the very same code.
 * Every function returns the parser's status (0 accepted, else the cu_status it reported); a
 * crash, leak or sanitizer report is the only failure.
 */
#ifndef CU_FUZZ_ENTRY_H
#define CU_FUZZ_ENTRY_H

#include <stddef.h>
#include <stdint.h>

int cu_fuzz_scene(const uint8_t *data, size_t size);        /* cu_scene_load_memory (+ save, reload) */
int cu_fuzz_pfm(const uint8_t *data, size_t size);          /* cu_pfm_parse */
int cu_fuzz_png(const uint8_t *data, size_t size);          /* stbi_load_from_memory + cu_image_from_rgba8 */
int cu_fuzz_cache_record(const uint8_t *data, size_t size); /* cu_disk_cache_parse_record */
int cu_fuzz_texenc(const uint8_t *data, size_t size);       /* cu_texenc_unpack (a stored layer) */
int cu_fuzz_script(const uint8_t *data, size_t size);       /* cu_play_script_load_memory */
int cu_fuzz_edit_script(const uint8_t *data, size_t size);  /* cu_ed_script_parse (editor input script) */

/* The entry point of a libFuzzer executable fuzz_<target> (defined by the file fuzz.cmake
 * writes for it: cu_fuzz_<target>). */
extern int (*const cu_fuzz_target_entry)(const uint8_t *data, size_t size);

#endif
