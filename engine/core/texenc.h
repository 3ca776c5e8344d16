/* texenc.h — compact encodings of premultiplied linear layers (docs/sky_scale.md §1).
 *
 * A layer (cu_image: premultiplied linear RGBA floats, row 0 on top) becomes a block-compressed
 * mip chain that a GPU samples directly:
 *
 *   CU_TEXENC_LA_RGTC  BC5 (RGTC2, core OpenGL 3.0): red = luminance / scale, green = alpha;
 *                      colour = decode.rgb · red, with decode = scale · the layer's chroma (the
 *                      ratio of its colour sums to its luminance sum; exactly 1 for a grey layer).
 *                      1 byte per texel.
 *   CU_TEXENC_BC3      BC3 (DXT5): BC1 colour / scale (stb_dxt) + BC4 alpha; colour =
 *                      decode.rgb · texel.rgb. 1 byte per texel, three colour channels.
 *
 * decode[3] names the layout (1: luminance + alpha, 0: RGB + alpha). scale = max(1, the largest
 * encoded colour value), so values above 1 survive and a layer within [0, 1] is encoded as it is
 * (a layer whose colour equals its alpha stays exactly so: no halo over a sky of the same colour).
 *
 * Mips are built from the float image before encoding (2×2 box filter of premultiplied values,
 * the last row/column repeated for odd sizes), every level down to 1×1 is encoded. The BC4
 * encoder keeps exact zeros zero and exact ones one (alpha coverage: no bleeding outside a cloud,
 * no sky through its core). Deterministic: the same image gives the same bytes.
 */
#ifndef CU_TEXENC_H
#define CU_TEXENC_H

#include <stddef.h>
#include <stdint.h>

#include "core/image.h"
#include "core/log.h"

enum { CU_TEXENC_LA_RGTC = 1, CU_TEXENC_BC3 = 2 };
/* Or'ed into cu_texenc_encode's format for a layer whose R, G, B are three lights (sun, sky, ground;
 * docs/time_of_day.md §7). LA_RGTC | SPLIT: red = R / scale, green = alpha, and G, B become
 * alpha · k (k per layer, the least-squares ratio ΣG·A / ΣA², and likewise for B); decode =
 * (scale, k_G, k_B, 2). BC3 | SPLIT is BC3 (its three channels carry the three lights). The
 * encoded format stays LA_RGTC or BC3. */
#define CU_TEXENC_SPLIT 0x10
#define CU_TEXENC_MAX_LEVELS 16

typedef struct cu_texenc {
    int format;            /* CU_TEXENC_* */
    int width, height;     /* level 0 */
    int levels;            /* down to 1×1 */
    float decode[4];       /* rgb multiplier; [3] = 1 luminance + alpha, 0 RGB + alpha, 2 split
                              luminance + alpha (CU_TEXENC_SPLIT: G, B = alpha · decode[1], [2]) */
    size_t offset[CU_TEXENC_MAX_LEVELS], size[CU_TEXENC_MAX_LEVELS];
    size_t bytes;          /* all levels */
    unsigned char *data;   /* owned (cu_texenc_free) */
    int box[4];            /* level 0 texels (x0, y0, x1, y1 inclusive) outside which every texel
                              decodes to zero; x0 > x1: all zero */
} cu_texenc;

int cu_texenc_levels(int width, int height);
/* Bytes of level `level` of a width × height level-0 image (4×4 blocks of 16 bytes). */
size_t cu_texenc_level_bytes(int format, int width, int height, int level);
/* Bytes of levels first .. last (the chain from level `first` down to 1×1). */
size_t cu_texenc_bytes(int format, int width, int height, int first);
/* 0, or CU_EXIT_INPUT (bad format/size) / CU_EXIT_IO (out of memory) + err. */
cu_status cu_texenc_encode(const cu_image *img, int format, cu_texenc *out, cu_error *err);
/* What a GPU reads back from level `level` (texel values, no filtering), as premultiplied linear
 * RGBA floats (decode applied) into out (allocated). */
cu_status cu_texenc_decode(const cu_texenc *e, int level, cu_image *out, cu_error *err);
/* The float mip level `level` of img (the box filter the encoder uses) into out (allocated). */
cu_status cu_texenc_mip(const cu_image *img, int level, cu_image *out, cu_error *err);
void cu_texenc_free(cu_texenc *e);

/* The stored form (docs/sky_scale.md §3): "CUTEX" + version, format, size, levels, decode, box,
 * then the blocks; little-endian. Bump CU_TEXENC_VERSION whenever the encoder's output changes
 * (stored entries of another version are not used). */
#define CU_TEXENC_VERSION 1
/* Serialise e into *bytes (malloc'd) of *n bytes; CU_EXIT_IO when out of memory. */
cu_status cu_texenc_pack(const cu_texenc *e, unsigned char **bytes, size_t *n, cu_error *err);
/* Parse what pack wrote (checked: magic, version, format, sizes; any other input is
 * CU_EXIT_INPUT with a reason, never a crash). */
cu_status cu_texenc_unpack(const unsigned char *bytes, size_t n, cu_texenc *out, cu_error *err);
/* Format by name ("la-rgtc", "bc3"); 0 for an unknown name. */
int cu_texenc_format_named(const char *name);

#endif
