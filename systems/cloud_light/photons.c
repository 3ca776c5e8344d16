/* photons.c — multiple scattering by photon tracing through the cloud (photons.h has the method). */
#include "cloud_light/photons.h"

#include <stdlib.h>
#include <string.h>

#include "core/rng.h"
#include "core/util.h"

#define PH_DEFAULT_SEED 0x9E3779B9u
#define PH_MAX_CHUNKS 64
#define PH_CHUNK_PHOTONS 2048
#define PH_TALLY_BUDGET ((size_t)64 << 20) /* bytes of per-chunk tallies at most */

typedef struct ph_ctx {
    const cu_photons_desc *d;
    int nx, ny, nz;
    size_t ncell;
    const double *cdf;   /* ncell + 1 entries, cdf[0] = 0, cdf[ncell] = 1 */
    const float *sig;    /* σt·h per cell (optical depth of one cell side) */
    double w0;           /* P / N */
    int chunks;
    double **tally;      /* per chunk: Σ w·ℓ (in cells) per cell */
    double **ftally;     /* per chunk: Σ w·ℓ·dir per cell (3 per cell), or NULL */
    double *opow;        /* per chunk: (M − 1) order powers */
} ph_ctx;

static cu_v3 iso_dir(cu_rng *r) {
    double z = 1.0 - 2.0 * cu_rng_f64(r), phi = 2.0 * CU_PI * cu_rng_f64(r);
    double s = sqrt(fmax(0.0, 1.0 - z * z));
    return cu_v3_make(s * cos(phi), s * sin(phi), z);
}

static cu_v3 scatter_dir(const cu_phase *ph, cu_v3 in, cu_rng *r) {
    return ph ? cu_phase_sample(ph, in, r) : iso_dir(r);
}

/* Distance (in cell units) from u along d to the next boundary of cell i on one axis. */
static double to_boundary(double u, double d, int i) {
    if (d > 0) return ((double)(i + 1) - u) / d;
    if (d < 0) return ((double)i - u) / d;
    return INFINITY;
}

static void ph_chunk(void *vctx, int chunk, int thread) {
    (void)thread;
    ph_ctx *c = vctx;
    const cu_photons_desc *d = c->d;
    const int M = d->orders;
    const int nx = c->nx, ny = c->ny, nz = c->nz;
    const double albedo = d->albedo;
    double *tally = c->tally[chunk];
    double *ft = c->ftally ? c->ftally[chunk] : NULL;
    double *opow = c->opow + (size_t)chunk * (size_t)(M - 1);
    const long long N = d->photons;
    long long k0 = N * chunk / c->chunks, k1 = N * (chunk + 1) / c->chunks;
    const unsigned seed = d->seed ? d->seed : PH_DEFAULT_SEED;
    const cu_v3 down = cu_v3_scale(d->sun_dir, -1.0); /* the sunlight's propagation direction */
    for (long long k = k0; k < k1; k++) {
        cu_rng rng = cu_rng_seed(cu_hash3(seed, 0x5054u, (uint64_t)k), (uint64_t)k);
        /* birth cell: stratified over k, then binary search of the power CDF */
        double u = ((double)k + cu_rng_f64(&rng)) / (double)N;
        size_t lo = 0, hi = c->ncell; /* cdf[lo] <= u < cdf[hi] */
        while (hi - lo > 1) {
            size_t mid = lo + (hi - lo) / 2;
            if (c->cdf[mid] <= u) lo = mid;
            else hi = mid;
        }
        if (!(c->sig[lo] > 0)) continue; /* only a zero-power cell at the CDF's end: no photon */
        int ix = (int)(lo % (size_t)nx), iy = (int)((lo / (size_t)nx) % (size_t)ny), iz = (int)(lo / ((size_t)nx * ny));
        double px = ix + cu_rng_f64(&rng), py = iy + cu_rng_f64(&rng), pz = iz + cu_rng_f64(&rng);
        cu_v3 dir = d->isotropic_birth ? iso_dir(&rng) : scatter_dir(d->phase, down, &rng);
        double w = c->w0;
        int m = 1; /* scatterings so far: the flight feeds order m + 1 */
        for (;;) {
            double tau = -log(1.0 - cu_rng_f64(&rng));
            bool escaped = false;
            for (;;) {
                double tx = to_boundary(px, dir.x, ix), ty = to_boundary(py, dir.y, iy), tz = to_boundary(pz, dir.z, iz);
                if (tx < 0) tx = 0;
                if (ty < 0) ty = 0;
                if (tz < 0) tz = 0;
                double t = tx;
                int axis = 0;
                if (ty < t) t = ty, axis = 1;
                if (tz < t) t = tz, axis = 2;
                size_t ci = (size_t)ix + (size_t)nx * ((size_t)iy + (size_t)ny * (size_t)iz);
                double s = c->sig[ci];
                if (s * t >= tau) { /* collision inside this cell */
                    double l = tau / s;
                    tally[ci] += w * l;
                    if (ft) ft[3 * ci] += w * l * dir.x, ft[3 * ci + 1] += w * l * dir.y, ft[3 * ci + 2] += w * l * dir.z;
                    opow[m - 1] += w * l * s * albedo;
                    px += dir.x * l;
                    py += dir.y * l;
                    pz += dir.z * l;
                    break;
                }
                tally[ci] += w * t;
                if (ft) ft[3 * ci] += w * t * dir.x, ft[3 * ci + 1] += w * t * dir.y, ft[3 * ci + 2] += w * t * dir.z;
                opow[m - 1] += w * t * s * albedo;
                tau -= s * t;
                px += dir.x * t;
                py += dir.y * t;
                pz += dir.z * t;
                if (axis == 0) {
                    ix += dir.x > 0 ? 1 : -1;
                    if (ix < 0 || ix >= nx) escaped = true;
                } else if (axis == 1) {
                    iy += dir.y > 0 ? 1 : -1;
                    if (iy < 0 || iy >= ny) escaped = true;
                } else {
                    iz += dir.z > 0 ? 1 : -1;
                    if (iz < 0 || iz >= nz) escaped = true;
                }
                if (escaped || !isfinite(t)) break;
            }
            if (escaped) break;
            if (++m >= M) break; /* the next flight would feed order m + 1 > M */
            w *= albedo;
            if (!(w > 0)) break;
            dir = scatter_dir(d->phase, dir, &rng);
        }
    }
}

cu_status cu_photons_ms(const cu_photons_desc *d, float *ms, float *flux, double *order_power, cu_error *err) {
    const cu_grid *g = d->grid;
    const size_t n = (size_t)g->nx * (size_t)g->ny * (size_t)g->nz;
    if (d->orders < 2 || d->orders > CU_PHOTONS_MAX_ORDERS || d->photons < 1 || d->photons > CU_PHOTONS_MAX) {
        cu_error_set(err, CU_EXIT_INPUT, "light: photons %d or orders %d out of range (1..%d, 2..%d)", d->photons,
                     d->orders, CU_PHOTONS_MAX, CU_PHOTONS_MAX_ORDERS);
        return CU_EXIT_INPUT;
    }
    memset(ms, 0, n * sizeof(float));
    if (flux) memset(flux, 0, 3 * n * sizeof(float));
    if (order_power) memset(order_power, 0, (size_t)(d->orders - 1) * sizeof(double));
    const double h = g->voxel, vol = h * h * h, ss = d->extinction * d->albedo;
    double *cdf = malloc((n + 1) * sizeof(double));
    float *sig = malloc(n * sizeof(float));
    if (!cdf || !sig) goto oom_early;
    double P = 0;
    cdf[0] = 0;
    for (size_t i = 0; i < n; i++) {
        float r = g->density[i] > 0 ? g->density[i] : 0.0f;
        sig[i] = (float)(d->extinction * r * h);
        double pc = ss * r * (double)d->direct[i] * vol;
        P += pc > 0 ? pc : 0;
        cdf[i + 1] = P;
    }
    if (!(P > 0) || !(d->albedo > 0)) {
        free(cdf);
        free(sig);
        return 0;
    }
    for (size_t i = 1; i <= n; i++) cdf[i] /= P;
    cdf[n] = 1.0;
    /* Chunks from the cell count alone (never the thread count): the same bytes for any threads. */
    size_t per = n * sizeof(double) * (flux ? 4 : 1);
    int chunks = (int)(PH_TALLY_BUDGET / (per ? per : 1));
    if (chunks > PH_MAX_CHUNKS) chunks = PH_MAX_CHUNKS;
    /* at least PH_CHUNK_PHOTONS photons per chunk: each chunk zeroes and sums a whole tally */
    if (chunks > d->photons / PH_CHUNK_PHOTONS) chunks = d->photons / PH_CHUNK_PHOTONS;
    if (chunks < 1) chunks = 1;
    ph_ctx c = {.d = d, .nx = g->nx, .ny = g->ny, .nz = g->nz, .ncell = n, .cdf = cdf, .sig = sig,
                .w0 = P / (double)d->photons, .chunks = chunks};
    c.tally = calloc((size_t)chunks, sizeof(double *));
    if (flux && !(c.ftally = calloc((size_t)chunks, sizeof(double *)))) goto oom;
    c.opow = calloc((size_t)chunks * (size_t)(d->orders - 1), sizeof(double));
    if (!c.tally || !c.opow) goto oom;
    for (int k = 0; k < chunks; k++)
        if (!(c.tally[k] = calloc(n, sizeof(double))) || (flux && !(c.ftally[k] = calloc(3 * n, sizeof(double)))))
            goto oom;
    cu_parallel_for(chunks, d->threads, ph_chunk, &c);
    /* Σ w·ℓ is in cell units: ·h for metres, / V for the fluence, / 4π for the radiance. */
    const double scale = h / vol / (4.0 * CU_PI);
    for (size_t i = 0; i < n; i++) {
        double s = 0;
        for (int k = 0; k < chunks; k++) s += c.tally[k][i];
        float v = (float)(s * scale);
        ms[i] = v < 1e-30f ? 0.0f : v;
        if (flux && v > 0)
            for (int a = 0; a < 3; a++) {
                double fs = 0;
                for (int k = 0; k < chunks; k++) fs += c.ftally[k][3 * i + (size_t)a];
                flux[3 * i + (size_t)a] = (float)(fs * scale);
            }
    }
    if (order_power)
        for (int k = 0; k < chunks; k++)
            for (int j = 0; j < d->orders - 1; j++) order_power[j] += c.opow[(size_t)k * (size_t)(d->orders - 1) + (size_t)j];
    for (int k = 0; k < chunks; k++) {
        free(c.tally[k]);
        if (c.ftally) free(c.ftally[k]);
    }
    free(c.tally);
    free(c.ftally);
    free(c.opow);
    free(cdf);
    free(sig);
    return 0;
oom:
    for (int k = 0; k < chunks; k++) {
        if (c.tally) free(c.tally[k]);
        if (c.ftally) free(c.ftally[k]);
    }
    free(c.tally);
    free(c.ftally);
    free(c.opow);
oom_early:
    free(cdf);
    free(sig);
    cu_error_set(err, CU_EXIT_IO, "light: out of memory for the photon tallies");
    return CU_EXIT_IO;
}
