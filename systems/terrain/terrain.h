/* terrain.h — the random height-field terrain (paper §6, docs/contract.md §5.7).
 *
 * Heights come from a seeded diamond-square on an integer hash (cu_rng.h), so a seed gives the
 * same heights on every machine and compiler. The field is n×n samples (n = resolution, rounded
 * up to 2^k+1 for diamond-square) over a square of side `size` centred on the origin:
 * sample (ix, iz) sits at x = −size/2 + ix·size/(n−1), z = −size/2 + iz·size/(n−1), and
 * h[ix + n·iz] is its height in metres (0 … height).
 */
#ifndef CU_TERRAIN_H
#define CU_TERRAIN_H

#include "core/cmath.h"
#include "core/log.h"
#include "scene/scene.h"

typedef struct cu_heightfield {
    int n;
    double size;
    float *h;       /* n*n heights; owned (cu_heightfield_free) */
    float *normal;  /* n*n*3 unit normals; owned */
} cu_heightfield;

cu_status cu_terrain_generate(const cu_terrain_desc *d, cu_heightfield *hf, cu_error *err);
void cu_heightfield_free(cu_heightfield *hf);
/* Bilinear height at a world (x, z); clamped to the border outside. */
double cu_heightfield_height(const cu_heightfield *hf, double x, double z);

/* A triangle mesh of the field: positions and normals (3 floats each), 32-bit indices. */
typedef struct cu_terrain_mesh {
    int vertex_count, index_count;
    float *positions, *normals;
    unsigned *indices;
} cu_terrain_mesh;

cu_status cu_terrain_build_mesh(const cu_heightfield *hf, cu_terrain_mesh *m, cu_error *err);
void cu_terrain_mesh_free(cu_terrain_mesh *m);

/* Added by the terrain module (implementation notes in terrain.c). */
#define CU_TERRAIN_MAX_RESOLUTION 8193 /* 2^13+1 */
/* The sample count per side that `resolution` becomes (smallest 2^k+1 >= it, k >= 0). */
int cu_terrain_rounded_resolution(int resolution);
/* Check a description: resolution in [2, 8193], size finite > 0, height finite >= 0,
 * roughness in (0, 1]. Returns 0 or CU_EXIT_INPUT with err->msg naming the key. */
cu_status cu_terrain_validate(const cu_terrain_desc *d, cu_error *err);
/* Bilinearly interpolated, renormalised unit normal at a world (x, z); clamped like the height. */
cu_v3 cu_heightfield_normal_at(const cu_heightfield *hf, double x, double z);

#endif
