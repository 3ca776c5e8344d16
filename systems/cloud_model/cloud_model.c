/* cloud_model.c — the voxel generator of the cloud model (paper §4, docs/contract.md §2).
 *
 * The paper models a cumulus as a union of ellipsoids whose density falls off linearly from the
 * centre (ρc) to the surface (ρs) and samples it on a cubic grid; this file is that generator.
 * ρ_i(p) = ρc + (ρs − ρc)·r_i with r_i = |(p − c_i) ⊘ radii_i| for r_i ≤ 1 (else 0) and
 * ρ(p) = min(1, Σ ρ_i(p)), evaluated at voxel centres.
 *
 * Grid layout: the ellipsoids' axis-aligned bounding box, grown by one voxel on each side (so the
 * outermost cells are empty and trilinear sampling falls to zero at the edge), is covered by cubic
 * cells; its longest side gets exactly `voxels` cells (cell side h = longest/(voxels − 2)), the
 * others the fewest cells that cover them plus the margin, centred on the box. With voxels < 3
 * there is no room for a margin: h = longest/voxels and the grid is centred on the box.
 *
 * Speed: every ellipsoid only visits the cells inside its own bounding box, and within a row the
 * x-range where r ≤ 1 is solved in closed form, so the cost is proportional to the ellipsoids'
 * volume in cells. Work is split over z-slabs (one item per z-slice); each voxel's sum is taken
 * over ellipsoids in index order, so the result is the same for any number of threads.
 * Yaw is not applied here: the grid lives in the cloud's object frame.
 */
#include "cloud_model/cloud_model.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "core/util.h"

typedef struct grid_layout {
    int n[3];
    double h;
    double origin[3];
} grid_layout;

/* Rejects what would make the layout meaningless (NaN, non-positive radii, silly sizes) with a
 * message, because cloud descs come from user files and the editor. */
static cu_status validate(const cu_cloud_desc *c, int voxels, cu_error *err) {
    if (voxels < 1 || voxels > CU_MAX_VOXELS) {
        cu_error_set(err, CU_EXIT_INPUT, "cloud '%s': voxels = %d must lie in 1..%d", c ? c->name : "?", voxels,
                     CU_MAX_VOXELS);
        return CU_EXIT_INPUT;
    }
    if (!c) {
        cu_error_set(err, CU_EXIT_INPUT, "cloud: no description");
        return CU_EXIT_INPUT;
    }
    if (c->ellipsoid_count < 0 || (c->ellipsoid_count > 0 && !c->ellipsoids)) {
        cu_error_set(err, CU_EXIT_INPUT, "cloud '%s': bad ellipsoid list", c->name);
        return CU_EXIT_INPUT;
    }
    for (int i = 0; i < c->ellipsoid_count; i++) {
        const cu_ellipsoid *e = &c->ellipsoids[i];
        for (int k = 0; k < 3; k++) {
            if (!isfinite(e->center[k]) || fabs(e->center[k]) > 1e12) {
                cu_error_set(err, CU_EXIT_INPUT, "cloud '%s': ellipsoid %d: centre is not a finite number", c->name, i);
                return CU_EXIT_INPUT;
            }
            if (!isfinite(e->radii[k]) || !(e->radii[k] > 0) || e->radii[k] > 1e12) {
                cu_error_set(err, CU_EXIT_INPUT, "cloud '%s': ellipsoid %d: radii must be finite and > 0", c->name, i);
                return CU_EXIT_INPUT;
            }
        }
        if (!isfinite(e->density_center) || !isfinite(e->density_surface)) {
            cu_error_set(err, CU_EXIT_INPUT, "cloud '%s': ellipsoid %d: densities must be finite", c->name, i);
            return CU_EXIT_INPUT;
        }
    }
    return 0;
}

/* The grid's size and placement; shared by the generator and cu_cloud_grid_bytes so a memory
 * budget computed before a bake matches what the bake allocates. */
static void layout(const cu_cloud_desc *c, int voxels, grid_layout *L) {
    if (c->ellipsoid_count == 0) {
        /* No ellipsoids: one empty cell of 1 m about the origin, so consumers need no special case. */
        L->n[0] = L->n[1] = L->n[2] = 1;
        L->h = 1.0;
        L->origin[0] = L->origin[1] = L->origin[2] = -0.5;
        return;
    }
    double lo[3] = {INFINITY, INFINITY, INFINITY}, hi[3] = {-INFINITY, -INFINITY, -INFINITY};
    for (int i = 0; i < c->ellipsoid_count; i++) {
        const cu_ellipsoid *e = &c->ellipsoids[i];
        for (int k = 0; k < 3; k++) {
            lo[k] = fmin(lo[k], e->center[k] - e->radii[k]);
            hi[k] = fmax(hi[k], e->center[k] + e->radii[k]);
        }
    }
    double ext[3], longest = 0;
    int kl = 0;
    for (int k = 0; k < 3; k++) {
        ext[k] = hi[k] - lo[k];
        if (ext[k] > longest) {
            longest = ext[k];
            kl = k;
        }
    }
    int margin = voxels >= 3 ? 1 : 0;
    L->h = longest / (double)(voxels - 2 * margin);
    for (int k = 0; k < 3; k++) {
        int n;
        if (k == kl) {
            n = voxels;
        } else {
            /* Fewest cells covering the side; the tolerance keeps exact multiples from gaining a cell. */
            double cells = ext[k] / L->h;
            if (!(cells < voxels)) cells = voxels; /* also catches NaN */
            n = (int)ceil(cells - 1e-9) + 2 * margin;
            if (n < 1) n = 1;
            if (n > voxels) n = voxels;
        }
        L->n[k] = n;
        L->origin[k] = 0.5 * (lo[k] + hi[k]) - 0.5 * n * L->h;
    }
}

cu_status cu_grid_alloc(cu_grid *g, int nx, int ny, int nz, double voxel, const double origin[3]) {
    memset(g, 0, sizeof *g);
    if (nx < 1 || ny < 1 || nz < 1 || !(voxel > 0) || !isfinite(voxel)) return CU_EXIT_INPUT;
    size_t n = (size_t)nx * (size_t)ny * (size_t)nz;
    g->density = calloc(n, sizeof(float));
    if (!g->density) return CU_EXIT_IO;
    g->nx = nx;
    g->ny = ny;
    g->nz = nz;
    g->voxel = voxel;
    for (int k = 0; k < 3; k++) g->origin[k] = origin ? origin[k] : 0.0;
    return 0;
}

void cu_grid_free(cu_grid *g) {
    if (!g) return;
    free(g->density);
    g->density = NULL;
    g->nx = g->ny = g->nz = 0;
}

/* A cell index from a real-valued coordinate, clamped in floating point first so extreme inputs
 * (tiny cells, far-away ellipsoids) never overflow the int conversion. */
static int cell_floor(double v, int n) {
    if (!(v > 0.0)) return 0;
    if (v > (double)(n - 1)) return n - 1;
    return (int)floor(v);
}
static int cell_ceil(double v, int n) {
    if (!(v > 0.0)) return 0;
    if (v > (double)(n - 1)) return n - 1;
    return (int)ceil(v);
}

typedef struct vox_ctx {
    const cu_cloud_desc *c;
    cu_grid *g;
} vox_ctx;

/* One z-slice: accumulate every ellipsoid that reaches it (index order), then clamp to 1. */
static void vox_slice(void *vctx, int z, int thread) {
    (void)thread;
    const vox_ctx *ctx = vctx;
    const cu_grid *g = ctx->g;
    const double h = g->voxel;
    float *slice = g->density + (size_t)z * (size_t)g->nx * (size_t)g->ny;
    const double pz = g->origin[2] + (z + 0.5) * h;
    for (int i = 0; i < ctx->c->ellipsoid_count; i++) {
        const cu_ellipsoid *e = &ctx->c->ellipsoids[i];
        double dz = (pz - e->center[2]) / e->radii[2];
        double rz2 = dz * dz;
        if (rz2 > 1.0) continue;
        const double rc = e->density_center, rs = e->density_surface;
        /* Cells whose centre may lie inside: y in [cy − ry, cy + ry]. */
        int y0 = cell_floor((e->center[1] - e->radii[1] - g->origin[1]) / h - 0.5, g->ny);
        int y1 = cell_ceil((e->center[1] + e->radii[1] - g->origin[1]) / h - 0.5, g->ny);
        for (int y = y0; y <= y1; y++) {
            double py = g->origin[1] + (y + 0.5) * h;
            double dy = (py - e->center[1]) / e->radii[1];
            double ryz2 = rz2 + dy * dy;
            if (ryz2 > 1.0) continue;
            double half = e->radii[0] * sqrt(1.0 - ryz2);
            int x0 = cell_floor((e->center[0] - half - g->origin[0]) / h - 0.5, g->nx);
            int x1 = cell_ceil((e->center[0] + half - g->origin[0]) / h - 0.5, g->nx);
            float *row = slice + (size_t)y * (size_t)g->nx;
            for (int x = x0; x <= x1; x++) {
                double px = g->origin[0] + (x + 0.5) * h;
                double dx = (px - e->center[0]) / e->radii[0];
                double r2 = ryz2 + dx * dx;
                if (r2 > 1.0) continue; /* the closed-form range is padded by a cell; this is exact */
                row[x] += (float)(rc + (rs - rc) * sqrt(r2));
            }
        }
    }
    size_t n = (size_t)g->nx * (size_t)g->ny;
    for (size_t k = 0; k < n; k++) {
        /* min(1, Σρ_i); negative sums (a user may give ρs < 0) are kept as the formula says, but
         * NaN never arises because inputs are validated finite. */
        if (slice[k] > 1.0f) slice[k] = 1.0f;
    }
}

cu_status cu_cloud_voxelize(const cu_cloud_desc *c, int voxels, int threads, cu_grid *g, cu_error *err) {
    memset(g, 0, sizeof *g);
    cu_status st = validate(c, voxels, err);
    if (st) return st;
    grid_layout L;
    layout(c, voxels, &L);
    st = cu_grid_alloc(g, L.n[0], L.n[1], L.n[2], L.h, L.origin);
    if (st) {
        cu_error_set(err, CU_EXIT_IO, "cloud '%s': out of memory for a %dx%dx%d grid", c->name, L.n[0], L.n[1], L.n[2]);
        return CU_EXIT_IO;
    }
    vox_ctx ctx = {c, g};
    cu_parallel_for(g->nz, threads, vox_slice, &ctx);
    return 0;
}

/* Trilinear weight of cell index i (may be out of range: then the cell counts as zero). */
float cu_grid_sample(const cu_grid *g, double x, double y, double z) {
    if (!g || !g->density) return 0.0f;
    double u = (x - g->origin[0]) / g->voxel - 0.5;
    double v = (y - g->origin[1]) / g->voxel - 0.5;
    double w = (z - g->origin[2]) / g->voxel - 0.5;
    /* Outside the band where any of the 8 neighbours is a real cell the answer is 0; the checks
     * also keep NaN and huge coordinates away from the integer conversion. */
    if (!(u > -1.0 && u < g->nx && v > -1.0 && v < g->ny && w > -1.0 && w < g->nz)) return 0.0f;
    double fu = floor(u), fv = floor(v), fw = floor(w);
    int i = (int)fu, j = (int)fv, k = (int)fw;
    double tx = u - fu, ty = v - fv, tz = w - fw;
    double acc = 0.0;
    for (int c = 0; c < 8; c++) {
        int ii = i + (c & 1), jj = j + ((c >> 1) & 1), kk = k + ((c >> 2) & 1);
        if (ii < 0 || jj < 0 || kk < 0 || ii >= g->nx || jj >= g->ny || kk >= g->nz) continue;
        double wgt = ((c & 1) ? tx : 1.0 - tx) * (((c >> 1) & 1) ? ty : 1.0 - ty) * (((c >> 2) & 1) ? tz : 1.0 - tz);
        acc += wgt * g->density[cu_grid_index(g, ii, jj, kk)];
    }
    return (float)acc;
}

/* The billboard's size comes from this sphere (docs/contract.md §2.3), so it must never be too small: per
 * ellipsoid we take the smaller of two upper bounds on its farthest point from the origin —
 * |c| + max radius, and the farthest corner of its bounding box — which is exact for an
 * ellipsoid centred at the origin and for a sphere anywhere. */
double cu_cloud_bounding_radius(const cu_cloud_desc *c) {
    if (!c) return 0.0;
    double best = 0.0;
    for (int i = 0; i < c->ellipsoid_count; i++) {
        const cu_ellipsoid *e = &c->ellipsoids[i];
        double cl = sqrt(e->center[0] * e->center[0] + e->center[1] * e->center[1] + e->center[2] * e->center[2]);
        double rmax = fmax(e->radii[0], fmax(e->radii[1], e->radii[2]));
        double corner = 0.0;
        for (int k = 0; k < 3; k++) {
            double f = fabs(e->center[k]) + fabs(e->radii[k]);
            corner += f * f;
        }
        double r = fmin(cl + rmax, sqrt(corner));
        if (r > best) best = r;
    }
    return best;
}

bool cu_cloud_grid_shape(const cu_cloud_desc *c, int voxels, int n[3], double *voxel) {
    if (validate(c, voxels, NULL)) return false;
    grid_layout L;
    layout(c, voxels, &L);
    for (int k = 0; k < 3; k++) n[k] = L.n[k];
    *voxel = L.h;
    return true;
}

size_t cu_cloud_grid_bytes(const cu_cloud_desc *c, int voxels) {
    if (validate(c, voxels, NULL)) return 0;
    grid_layout L;
    layout(c, voxels, &L);
    return (size_t)L.n[0] * (size_t)L.n[1] * (size_t)L.n[2] * sizeof(float);
}
