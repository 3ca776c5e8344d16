/* fuzz_stb.c — stb_image's PNG decoder compiled into the fuzz targets (CUMULUS_FUZZ builds only).
 *
 * Debian's libstb is compiled without instrumentation, so a fuzzer linked against it would get no
 * coverage feedback from inside the decoder and ASan would not see its memory accesses. This
 * file compiles the same stb_image.h (2.27, from libstb-dev) as a private copy with STBI_ONLY_PNG,
 * behind three wrappers. fuzz.cmake compiles it with -fno-sanitize=pointer-overflow,nonnull-attribute:
 * for a first IDAT chunk of length 0 stb 2.27 computes `NULL + 0` (stbi__parse_png_file,
 * z->idata + ioff) and calls memcpy(NULL, src, 0) (stbi__getn): undefined in C but harmless, and
 * outside this project's code (fuzz_png found it; see docs/reliability.md).
 */
#define STB_IMAGE_STATIC
#define STB_IMAGE_IMPLEMENTATION
#define STBI_ONLY_PNG
#define STBI_NO_STDIO
#if defined(__GNUC__)
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wunused-function"
#pragma GCC diagnostic ignored "-Wsign-compare"
#pragma GCC diagnostic ignored "-Wunused-parameter"
#endif
#include <stb_image.h>
#if defined(__GNUC__)
#pragma GCC diagnostic pop
#endif

#include "tests/fuzz/fuzz_stb.h"

int cu_fuzz_stbi_info(const unsigned char *buf, int len, int *w, int *h, int *n) {
    return stbi_info_from_memory(buf, len, w, h, n);
}

unsigned char *cu_fuzz_stbi_load(const unsigned char *buf, int len, int *w, int *h, int *n, int req) {
    return stbi_load_from_memory(buf, len, w, h, n, req);
}

void cu_fuzz_stbi_free(void *p) { stbi_image_free(p); }
