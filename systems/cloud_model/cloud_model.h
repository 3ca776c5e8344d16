/* cloud_model.h — the voxel cloud model (paper §4, docs/contract.md §2).
 *
 * A cloud is a set of ellipsoids in object space (relative to the cloud's position). The
 * generator samples ρ(p) = min(1, Σ ρ_i(p)) with ρ_i = ρc + (ρs − ρc)·r_i (r_i ≤ 1) at voxel
 * centres of a cubic grid: the longest side of the bounding box (plus a one-voxel margin on each
 * side) gets `voxels` cells, the other sides as many as fit (at least 1).
 */
#ifndef CU_CLOUD_MODEL_H
#define CU_CLOUD_MODEL_H

#include <stddef.h>

#include "core/log.h"
#include "scene/scene.h"

typedef struct cu_grid {
    int nx, ny, nz;
    double voxel;       /* cell side in metres */
    double origin[3];   /* object-space position of the grid's min corner (cloud centre = 0) */
    float *density;     /* nx*ny*nz, index x + nx*(y + ny*z); owned (cu_grid_free) */
} cu_grid;

static inline size_t cu_grid_index(const cu_grid *g, int x, int y, int z) {
    return (size_t)x + (size_t)g->nx * ((size_t)y + (size_t)g->ny * (size_t)z);
}

/* Voxelise a cloud's ellipsoids on `voxels` cells along the longest side. Deterministic and
 * thread-count independent. `threads` <= 0: all cores. */
cu_status cu_cloud_voxelize(const cu_cloud_desc *c, int voxels, int threads, cu_grid *g, cu_error *err);
/* An empty grid of the given size (density zero). */
cu_status cu_grid_alloc(cu_grid *g, int nx, int ny, int nz, double voxel, const double origin[3]);
void cu_grid_free(cu_grid *g);
/* Density at an object-space point by trilinear interpolation of voxel centres (0 outside). */
float cu_grid_sample(const cu_grid *g, double x, double y, double z);
/* Radius of the bounding sphere about the cloud centre (object origin) of the ellipsoids. */
double cu_cloud_bounding_radius(const cu_cloud_desc *c);
/* Bytes the grid for these settings would need (for memory budgets, before allocating). */
size_t cu_cloud_grid_bytes(const cu_cloud_desc *c, int voxels);
/* The grid's cells a side and voxel size (metres) for these settings, as cu_cloud_voxelize makes
 * them, without allocating; false (n and voxel untouched) for input it would reject. */
bool cu_cloud_grid_shape(const cu_cloud_desc *c, int voxels, int n[3], double *voxel);

#endif
