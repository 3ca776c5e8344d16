/* raycast_march.inc — the inner loop of the ray caster (raycast.c), included twice: once for the
 * baseline x86-64 / any target, once compiled for AVX2 + FMA with floating-point contraction, and
 * picked at run time (cu_volume_init), because fused multiply-adds make the trilinear lerps and
 * the exp polynomial about a third cheaper. The choice is made once per process, so every thread
 * computes the same bytes; the two variants differ in the last bits (fused rounding).
 * Needs: v4f, march, cu_volume; defines MARCH_NAME(run_march). */
/* The parameter (in voxels from the march origin) where the ray leaves brick (bx,by,bz). */
static inline float MARCH_NAME(brick_exit)(const march *m, int bx, int by, int bz) {
    const float B = (float)CU_VOLUME_BRICK;
    float te = INFINITY;
    int bi[3] = {bx, by, bz};
    for (int k = 0; k < 3; k++) {
        if (m->d[k] > 0) {
            float t = ((float)(bi[k] + 1) * B - m->o[k]) * m->tb_inv[k];
            if (t < te) te = t;
        } else if (m->d[k] < 0) {
            float t = ((float)bi[k] * B - m->o[k]) * m->tb_inv[k];
            if (t < te) te = t;
        }
    }
    return te;
}

static inline int MARCH_NAME(clampi)(int x, int lo, int hi) { return x < lo ? lo : (x > hi ? hi : x); }

/* e^{−x} for x >= 0 without a libm call (the march takes one per sample): 2^y with y = −x·log2 e
 * split into a nearest integer and f ∈ [−½, ½], 2^f by its degree-6 Taylor polynomial (relative
 * error below 2e-7, about float precision). Pure arithmetic, so it is the same on every thread. */
static inline float MARCH_NAME(exp_neg)(float x) {
    if (!(x < 87.0f)) return 0.0f;
    float y = -x * 1.44269504088896341f;
    int i = (int)(y - 0.5f);
    float f = y - (float)i;
    float p = 1.0f + f * (0.693147181f + f * (0.240226507f + f * (0.0555041087f +
              f * (0.00961812911f + f * (0.00133335581f + f * 0.000154035304f)))));
    union { uint32_t u; float f; } sc;
    sc.u = (uint32_t)(i + 127) << 23;
    return p * sc.f;
}

/* 1 − e^{−x} for x >= 0, accurate for thin steps too: a series below 1/8 (relative error below
 * 5e-8; 1 − exp in float would cancel catastrophically there, and it is also the common case:
 * a typical cloud step has x ≈ 0.05), else 1 − e^{−x}. */
static inline float MARCH_NAME(one_minus_exp_neg)(float x) {
    if (x < 0.125f)
        return x * (1.0f - x * (0.5f - x * (0.166666667f - x * (0.0416666667f - x * 0.00833333333f))));
    return 1.0f - MARCH_NAME(exp_neg)(x);
}

/* Run the march from sample k0 on. `lit`: accumulate radiance with the per-ray phase value P
 * (= p(μ)/4π) and ambient weight A (0: no ambient channel) until T < t_min; otherwise optical
 * depth only. Returns the sample index where it
 * stopped (nsteps when it ran through). Positions need no clamping: setup_march clipped the line
 * to U ∈ [0.5, n + 0.5], half a cell inside the zero padding on either side. */
static int MARCH_NAME(run_march)(const cu_volume *v, const march *m, int k0, bool lit, float P, float A, float *L_io,
                     float *T_io, float *tau_io, int *samples_io) {
    const v4f *cells = (const v4f *)v->cells;
    const uint8_t *occ = v->cell_occupied;
    const size_t px = (size_t)v->px, pxy = (size_t)v->px * (size_t)v->py;
    const float tmin = v->t_min, kx = m->kx, dt = m->dt;
    const float ox = m->o[0], oy = m->o[1], oz = m->o[2], dx = m->d[0], dy = m->d[1], dz = m->d[2];
    const float sx = dx * dt, sy = dy * dt, sz = dz * dt;
    const unsigned ipx = (unsigned)v->px, ipxy = (unsigned)(v->px * v->py);
    float L = *L_io, T = *T_io, tau = *tau_io;
    int samples = *samples_io;
    int k = k0;
    while (k < m->nsteps) {
        float t = ((float)k + 0.5f) * dt;
        int bx = MARCH_NAME(clampi)((int)(ox + dx * t), 0, v->px - 1) / CU_VOLUME_BRICK;
        int by = MARCH_NAME(clampi)((int)(oy + dy * t), 0, v->py - 1) / CU_VOLUME_BRICK;
        int bz = MARCH_NAME(clampi)((int)(oz + dz * t), 0, v->pz - 1) / CU_VOLUME_BRICK;
        float te = MARCH_NAME(brick_exit)(m, bx, by, bz);
        /* First sample at or past the brick exit. */
        float kf = te / dt - 0.5f;
        int kend = kf >= (float)m->nsteps ? m->nsteps : (int)ceilf(kf);
        if (kend <= k) kend = k + 1;
        if (!v->brick_occupied[(size_t)bx + (size_t)v->bx * ((size_t)by + (size_t)v->by * (size_t)bz)]) {
            k = kend;
            continue;
        }
        samples += kend - k;
        /* Positions advance incrementally inside a brick run (restarted exactly at each run, so
         * rounding cannot drift more than a few ulps of a ~100-cell coordinate). */
        t = ((float)k + 0.5f) * dt;
        float ux = ox + dx * t, uy = oy + dy * t, uz = oz + dz * t;
        for (; k < kend; k++, ux += sx, uy += sy, uz += sz) {
            int ix = (int)ux, iy = (int)uy, iz = (int)uz;
            unsigned ci = (unsigned)ix + ipx * (unsigned)iy + ipxy * (unsigned)iz;
            if (!occ[ci]) continue;
            float fx = ux - (float)ix, fy = uy - (float)iy, fz = uz - (float)iz;
            const v4f *c = cells + ci;
            v4f c00 = c[0] + (c[1] - c[0]) * fx;
            v4f c10 = c[px] + (c[px + 1] - c[px]) * fx;
            v4f c01 = c[pxy] + (c[pxy + 1] - c[pxy]) * fx;
            v4f c11 = c[pxy + px] + (c[pxy + px + 1] - c[pxy + px]) * fx;
            v4f c0 = c00 + (c10 - c00) * fy;
            v4f c1 = c01 + (c11 - c01) * fy;
            v4f s = c0 + (c1 - c0) * fz;
            float x = kx * s[0];
            if (!(x > 0)) continue;
            tau += x;
            if (lit) {
                /* T·(1 − e^{−x})·ω·J, with ω folded into P and the stored ms (cu_volume_init) */
                float a = MARCH_NAME(one_minus_exp_neg)(x);
                float Ta = T * a;
                float J = s[1] * P + s[2];
                if (A != 0.0f) J += s[3] * A; /* the ambient channel, only with an ms shape (cu_volume) */
                L += Ta * J;
                T -= Ta;
                if (T < tmin) {
                    samples -= kend - k - 1;
                    k++;
                    goto MARCH_NAME(stop);
                }
            }
        }
    }
MARCH_NAME(stop):
    *L_io = L;
    *T_io = T;
    *tau_io = tau;
    *samples_io = samples;
    return k;
}

