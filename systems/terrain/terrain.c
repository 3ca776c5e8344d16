/* terrain.c — the random height-field terrain of the interactive scene (paper §6, docs/contract.md §5.7).
 *
 * Why integers: the heights must be bit-identical for a seed on every machine and compiler
 * (tests pin them). The whole random part — diamond-square midpoint displacement, the valley
 * and the min/max search — runs in 64-bit integer fixed point on cu_hash3 (no floating point),
 * and each height is converted to float exactly once at the end by one IEEE division and one
 * multiplication (both correctly rounded, with nothing an FMA could fuse), so the floats cannot
 * drift. Normals, the bilinear lookup and the mesh are ordinary float code (not pinned).
 *
 * The field: n = resolution rounded up to 2^k+1 samples per side. Level amplitude starts at
 * CU_TERRAIN_AMP0 = 2^30 fixed-point units and is multiplied by round(roughness·2^16)/2^16 per
 * level (integer, truncating). Random offsets are uniform in [−amp, amp] from
 * cu_hash3(seed, ix, iz) salted per purpose. Averages truncate toward zero (C99 integer
 * division), which is defined on every compiler. Then the field is folded about its mean,
 * v → −|v − mean| (crests along the mean's contour lines, see fold_ridges). The valley:
 * every sample is lowered by AMP0·w, w = (1 − t)² for t = d²/R² < 1, where d is the distance from the field's centre and
 * R half the side (so the centre sinks by AMP0 and the border midpoints not at all). Finally
 * heights are mapped linearly from [min, max] to [0, height].
 */
#include "terrain/terrain.h"

#include "core/rng.h"

#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#define CU_TERRAIN_AMP0 (INT64_C(1) << 30)
#define CU_TERRAIN_SALT UINT64_C(0x7465727261696e31) /* "terrain1" */

int cu_terrain_rounded_resolution(int resolution) {
    if (resolution < 2) return 2;
    int n = 2;
    while (n < resolution && n < CU_TERRAIN_MAX_RESOLUTION) n = (n - 1) * 2 + 1;
    return n;
}

cu_status cu_terrain_validate(const cu_terrain_desc *d, cu_error *err) {
    if (!d) {
        cu_error_set(err, CU_EXIT_INPUT, "terrain: no description");
        return CU_EXIT_INPUT;
    }
    if (d->resolution < 2 || d->resolution > CU_TERRAIN_MAX_RESOLUTION) {
        cu_error_set(err, CU_EXIT_INPUT, "terrain.resolution: %d is not in [2, %d]", d->resolution,
                     CU_TERRAIN_MAX_RESOLUTION);
        return CU_EXIT_INPUT;
    }
    if (!(d->size > 0) || !isfinite(d->size)) {
        cu_error_set(err, CU_EXIT_INPUT, "terrain.size: %g is not a finite number > 0", d->size);
        return CU_EXIT_INPUT;
    }
    if (!(d->height >= 0) || !isfinite(d->height)) {
        cu_error_set(err, CU_EXIT_INPUT, "terrain.height: %g is not a finite number >= 0", d->height);
        return CU_EXIT_INPUT;
    }
    if (!(d->roughness > 0 && d->roughness <= 1)) {
        cu_error_set(err, CU_EXIT_INPUT, "terrain.roughness: %g is not in (0, 1]", d->roughness);
        return CU_EXIT_INPUT;
    }
    return 0;
}

/* Uniform integer offset in [−amp, amp] from the top 32 bits of a hash (multiply-shift: no
 * modulo bias worth mentioning, no floating point). amp ≤ 2^30 so the product fits 63 bits. */
/* Row-major sample index (x + n·z) without sign-conversion noise. */
static inline size_t at(int n, int x, int z) { return (size_t)z * (size_t)n + (size_t)x; }

static int64_t offset(uint64_t seed, int ix, int iz, int64_t amp) {
    if (amp <= 0) return 0;
    uint64_t h = cu_hash3(seed ^ CU_TERRAIN_SALT, (uint64_t)(uint32_t)ix, (uint64_t)(uint32_t)iz);
    uint64_t span = (uint64_t)(2 * amp + 1);
    return (int64_t)(((h >> 32) * span) >> 32) - amp;
}

static void diamond_square(int64_t *v, int n, uint64_t seed, int64_t rough_fx) {
    int64_t amp = CU_TERRAIN_AMP0;
    const int last = n - 1;
    v[0] = offset(seed, 0, 0, amp);
    v[last] = offset(seed, last, 0, amp);
    v[at(n, 0, last)] = offset(seed, 0, last, amp);
    v[at(n, last, last)] = offset(seed, last, last, amp);
    for (int step = last; step > 1; step /= 2) {
        int half = step / 2;
        amp = (amp * rough_fx) >> 16; /* non-negative, so the shift is well defined */
        /* Diamond: square centres from their four corners. */
        for (int z = half; z < n; z += step)
            for (int x = half; x < n; x += step) {
                int64_t s = v[at(n, x - half, z - half)] + v[at(n, x + half, z - half)] +
                            v[at(n, x - half, z + half)] + v[at(n, x + half, z + half)];
                v[at(n, x, z)] = s / 4 + offset(seed, x, z, amp);
            }
        /* Square: edge midpoints from their (3 on the border, else 4) diamond neighbours. */
        for (int z = 0; z < n; z += half)
            for (int x = ((z / half) % 2 == 0) ? half : 0; x < n; x += step) {
                int64_t s = 0;
                int c = 0;
                if (x - half >= 0) s += v[at(n, x - half, z)], c++;
                if (x + half < n) s += v[at(n, x + half, z)], c++;
                if (z - half >= 0) s += v[at(n, x, z - half)], c++;
                if (z + half < n) s += v[at(n, x, z + half)], c++;
                v[at(n, x, z)] = s / c + offset(seed, x, z, amp);
            }
    }
}

/* Fold the field about its mean, v → −|v − mean|: the mean's contour lines become sharp crests
 * (ridges that wind like the noise's level sets) and the rest falls away from them into rounded
 * valleys. Folding halves the range without changing the local slope, so after the final mapping
 * to [0, height] the slopes are twice those of the plain fractal at the same height: real relief
 * (25–40° on the default scene's slopes) without raising the hills above the clouds. Integer,
 * like the rest: the mean is the truncated average (the sum of ≤ 8193² values of magnitude
 * < 2^33 fits 64 bits). */
static void fold_ridges(int64_t *v, size_t count) {
    int64_t sum = 0;
    for (size_t i = 0; i < count; i++) sum += v[i];
    const int64_t mean = sum / (int64_t)count;
    for (size_t i = 0; i < count; i++) v[i] = -(v[i] > mean ? v[i] - mean : mean - v[i]);
}

/* Lower the centre so clouds float over a valley (integer, see the file comment). Coordinates
 * are doubled so the centre is an integer: dx = 2·ix − (n−1), R = n−1 in those units. */
static void carve_valley(int64_t *v, int n) {
    const int64_t r2 = (int64_t)(n - 1) * (n - 1);
    if (r2 == 0) return;
    for (int z = 0; z < n; z++)
        for (int x = 0; x < n; x++) {
            int64_t dx = 2 * (int64_t)x - (n - 1), dz = 2 * (int64_t)z - (n - 1);
            int64_t d2 = dx * dx + dz * dz;
            if (d2 >= r2) continue;
            int64_t num = r2 - d2;                          /* ≤ 2^26 */
            int64_t w16 = ((num * num) / r2) * 65536 / r2;  /* (1 − t)² in 1/65536, ≤ 2^42 mid-way */
            v[at(n, x, z)] -= (CU_TERRAIN_AMP0 * w16) >> 16;
        }
}

/* Unit normal from central differences (one-sided on the border). Why float: only the heights
 * are pinned; normals are for lighting. */
static void compute_normals(cu_heightfield *hf) {
    const int n = hf->n;
    const double s = hf->size / (n - 1);
    for (int z = 0; z < n; z++)
        for (int x = 0; x < n; x++) {
            int x0 = x > 0 ? x - 1 : x, x1 = x < n - 1 ? x + 1 : x;
            int z0 = z > 0 ? z - 1 : z, z1 = z < n - 1 ? z + 1 : z;
            double dhdx = ((double)hf->h[at(n, x1, z)] - hf->h[at(n, x0, z)]) / ((x1 - x0) * s);
            double dhdz = ((double)hf->h[at(n, x, z1)] - hf->h[at(n, x, z0)]) / ((z1 - z0) * s);
            double nx = -dhdx, ny = 1.0, nz = -dhdz;
            double l = sqrt(nx * nx + ny * ny + nz * nz);
            float *o = hf->normal + 3 * at(n, x, z);
            o[0] = (float)(nx / l);
            o[1] = (float)(ny / l);
            o[2] = (float)(nz / l);
        }
}

cu_status cu_terrain_generate(const cu_terrain_desc *d, cu_heightfield *hf, cu_error *err) {
    if (!hf) {
        cu_error_set(err, CU_EXIT_INPUT, "terrain: no output");
        return CU_EXIT_INPUT;
    }
    memset(hf, 0, sizeof *hf);
    cu_status st = cu_terrain_validate(d, err);
    if (st) return st;
    const int n = cu_terrain_rounded_resolution(d->resolution);
    const size_t count = (size_t)n * (size_t)n;
    int64_t *v = malloc(count * sizeof *v);
    float *h = malloc(count * sizeof *h);
    float *nrm = malloc(count * 3 * sizeof *nrm);
    if (!v || !h || !nrm) {
        free(v), free(h), free(nrm);
        cu_error_set(err, CU_EXIT_IO, "terrain: out of memory for %d x %d samples", n, n);
        return CU_EXIT_IO;
    }
    /* roughness·2^16 is exact in double (power-of-two scale); rounding it is deterministic. */
    int64_t rough_fx = (int64_t)llround(d->roughness * 65536.0);
    if (rough_fx < 1) rough_fx = 1;
    diamond_square(v, n, (uint64_t)d->seed, rough_fx);
    fold_ridges(v, count);
    carve_valley(v, n);
    int64_t lo = v[0], hi = v[0];
    for (size_t i = 1; i < count; i++) {
        if (v[i] < lo) lo = v[i];
        if (v[i] > hi) hi = v[i];
    }
    /* The one float conversion: (v − lo) and (hi − lo) are < 2^53, so exact in double; then one
     * correctly rounded division, one multiplication, one rounding to float. */
    const double range = (double)(hi - lo);
    for (size_t i = 0; i < count; i++) {
        double q = range > 0 ? (double)(v[i] - lo) / range : 0.0;
        h[i] = (float)(q * d->height);
    }
    free(v);
    hf->n = n;
    hf->size = d->size;
    hf->h = h;
    hf->normal = nrm;
    compute_normals(hf);
    return 0;
}

void cu_heightfield_free(cu_heightfield *hf) {
    if (!hf) return;
    free(hf->h);
    free(hf->normal);
    memset(hf, 0, sizeof *hf);
}

/* Continuous grid coordinates of a world position, clamped to the field (NaN → 0). */
static void grid_coords(const cu_heightfield *hf, double x, double z, int *ix, int *iz, double *fx, double *fz) {
    const double s = hf->size / (hf->n - 1);
    double gx = (x + 0.5 * hf->size) / s, gz = (z + 0.5 * hf->size) / s;
    const double m = (double)(hf->n - 1);
    if (!(gx >= 0)) gx = 0;
    if (!(gz >= 0)) gz = 0;
    if (gx > m) gx = m;
    if (gz > m) gz = m;
    int i = (int)gx, k = (int)gz;
    if (i > hf->n - 2) i = hf->n - 2;
    if (k > hf->n - 2) k = hf->n - 2;
    *ix = i;
    *iz = k;
    *fx = gx - i;
    *fz = gz - k;
}

double cu_heightfield_height(const cu_heightfield *hf, double x, double z) {
    if (!hf || !hf->h || hf->n < 2) return 0.0;
    int ix, iz;
    double fx, fz;
    grid_coords(hf, x, z, &ix, &iz, &fx, &fz);
    const int n = hf->n;
    const float *r0 = hf->h + at(n, ix, iz), *r1 = r0 + (size_t)n;
    double a = r0[0] + (r0[1] - (double)r0[0]) * fx;
    double b = r1[0] + (r1[1] - (double)r1[0]) * fx;
    return a + (b - a) * fz;
}

cu_v3 cu_heightfield_normal_at(const cu_heightfield *hf, double x, double z) {
    if (!hf || !hf->normal || hf->n < 2) return cu_v3_make(0, 1, 0);
    int ix, iz;
    double fx, fz;
    grid_coords(hf, x, z, &ix, &iz, &fx, &fz);
    const int n = hf->n;
    double o[3];
    for (int c = 0; c < 3; c++) {
        const float *r0 = hf->normal + 3 * at(n, ix, iz), *r1 = r0 + 3 * (size_t)n;
        double a = r0[c] + (r0[3 + c] - (double)r0[c]) * fx;
        double b = r1[c] + (r1[3 + c] - (double)r1[c]) * fx;
        o[c] = a + (b - a) * fz;
    }
    cu_v3 v = cu_v3_norm(cu_v3_from(o));
    return v.y > 0 ? v : cu_v3_make(0, 1, 0);
}

cu_status cu_terrain_build_mesh(const cu_heightfield *hf, cu_terrain_mesh *m, cu_error *err) {
    if (!m) {
        cu_error_set(err, CU_EXIT_INPUT, "terrain mesh: no output");
        return CU_EXIT_INPUT;
    }
    memset(m, 0, sizeof *m);
    if (!hf || !hf->h || !hf->normal || hf->n < 2 || hf->n > CU_TERRAIN_MAX_RESOLUTION) {
        cu_error_set(err, CU_EXIT_INPUT, "terrain mesh: no height field");
        return CU_EXIT_INPUT;
    }
    const int n = hf->n;
    const size_t verts = at(n, 0, n), idx = at(n - 1, 0, n - 1) * 6;
    m->positions = malloc(verts * 3 * sizeof(float));
    m->normals = malloc(verts * 3 * sizeof(float));
    m->indices = malloc(idx * sizeof(unsigned));
    if (!m->positions || !m->normals || !m->indices) {
        cu_terrain_mesh_free(m);
        cu_error_set(err, CU_EXIT_IO, "terrain mesh: out of memory");
        return CU_EXIT_IO;
    }
    const double s = hf->size / (n - 1), h0 = -0.5 * hf->size;
    for (int z = 0; z < n; z++)
        for (int x = 0; x < n; x++) {
            size_t i = at(n, x, z);
            m->positions[3 * i + 0] = (float)(h0 + x * s);
            m->positions[3 * i + 1] = hf->h[i];
            m->positions[3 * i + 2] = (float)(h0 + z * s);
        }
    memcpy(m->normals, hf->normal, verts * 3 * sizeof(float));
    /* Two triangles per cell, counter-clockwise seen from above (+y), so the face normal is +y. */
    size_t k = 0;
    for (int z = 0; z + 1 < n; z++)
        for (int x = 0; x + 1 < n; x++) {
            unsigned i00 = (unsigned)at(n, x, z), i10 = i00 + 1;
            unsigned i01 = i00 + (unsigned)n, i11 = i01 + 1;
            m->indices[k++] = i00, m->indices[k++] = i01, m->indices[k++] = i10;
            m->indices[k++] = i10, m->indices[k++] = i01, m->indices[k++] = i11;
        }
    m->vertex_count = (int)verts;
    m->index_count = (int)idx;
    return 0;
}

void cu_terrain_mesh_free(cu_terrain_mesh *m) {
    if (!m) return;
    free(m->positions);
    free(m->normals);
    free(m->indices);
    memset(m, 0, sizeof *m);
}
