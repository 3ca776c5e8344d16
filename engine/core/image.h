/* image.h — float images and their files (docs/contract.md §1.4).
 *
 * In memory: cu_image holds premultiplied linear RGBA floats, row 0 on top.
 * PNG on disk: straight (non-premultiplied) sRGB-encoded colour and linear alpha, 8 bits.
 * PFM on disk: "PF" 3-channel radiance or "Pf" 1-channel alpha, little-endian, rows bottom-to-top.
 * All writes are atomic (temporary name + rename). Readers reject malformed files with a reason.
 */
#ifndef CU_IMAGE_H
#define CU_IMAGE_H

#include <stddef.h>
#include <stdint.h>

#include "core/log.h"

typedef struct cu_image {
    int width, height;
    float *rgba; /* width*height*4, premultiplied linear; owned (cu_image_free) */
} cu_image;

cu_status cu_image_alloc(cu_image *img, int width, int height); /* zeroed */
void cu_image_free(cu_image *img);

float cu_srgb_encode(float linear); /* [0,1] -> [0,1] */
float cu_srgb_decode(float srgb);

/* Premultiplied linear -> straight sRGB 8-bit RGBA (bytes: w*h*4). Deterministic rounding. */
void cu_image_to_rgba8(const cu_image *img, uint8_t *out);
/* Straight sRGB 8-bit RGBA -> premultiplied linear. */
void cu_image_from_rgba8(cu_image *img, const uint8_t *in);

/* Write the image as PNG (straight sRGB + linear alpha). */
cu_status cu_image_write_png(const cu_image *img, const char *path, cu_error *err);
/* Write raw 8-bit RGBA (or RGB when channels = 3) as PNG, atomically. */
cu_status cu_png_write_rgba8(const char *path, int w, int h, int channels, const uint8_t *px, cu_error *err);
/* Read a PNG into premultiplied linear floats. The file is checked before the decoder sees it
 * (cu_png_check): a hostile file is refused with CU_EXIT_INPUT and a message naming it. */
cu_status cu_image_read_png(cu_image *img, const char *path, cu_error *err);

/* Limits of cu_image_read_png: a side, the pixel count (8192², 1 GiB of floats). */
#define CU_PNG_MAX_SIDE 16384
#define CU_PNG_MAX_PIXELS ((uint64_t)8192 * 8192)
/* Check a PNG file's structure before decoding, so the decoder (stb_image) never allocates more
 * than the image needs: the signature, an IHDR within the limits above, every chunk inside the
 * file, an IEND, compressed image data (IDAT) no larger than the unfiltered image plus 1/8 and
 * 4 kB (what any encoder produces: stored deflate blocks cost 5 bytes per 64 kB), and IDAT data
 * that inflates to no more than the unfiltered image plus 4 kB (counted, not kept). stb grows its
 * IDAT buffer to what chunk headers claim and inflates without a limit, so a 60-byte file could
 * make it reserve 2 GiB; after this check it holds about the file and the unfiltered image.
 * Returns 0, or CU_EXIT_INPUT with the reason in why[cap]; *w, *h get the IHDR size. *raw (may be
 * NULL) gets the unfiltered size; the largest file a caller needs to read for it is
 * cu_png_max_file_bytes(raw). */
cu_status cu_png_check(const uint8_t *data, size_t size, int *w, int *h, uint64_t *raw, char *why, size_t cap);
uint64_t cu_png_max_file_bytes(uint64_t raw);

/* PFM: `prefix`.pfm (RGB radiance, premultiplied) and `prefix`_alpha.pfm (alpha). */
cu_status cu_image_write_pfm_pair(const cu_image *img, const char *prefix, cu_error *err);
/* One PFM file from row-0-on-top float data with 1 or 3 channels. */
cu_status cu_pfm_write(const char *path, int w, int h, int channels, const float *data, cu_error *err);
/* Read a PFM (either kind); *data is malloc'd, row 0 on top. Rejects bad headers/sizes. */
cu_status cu_pfm_read(const char *path, int *w, int *h, int *channels, float **data, cu_error *err);
/* Parse a PFM from memory (for fuzzing). */
cu_status cu_pfm_parse(const uint8_t *buf, size_t len, int *w, int *h, int *channels, float **data, cu_error *err);

#endif
