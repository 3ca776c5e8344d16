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
static inline __attribute__((always_inline)) int MARCH_NAME(march_body)(const cu_volume *v, const march *m, int k0,
                                                                       const bool lit, const bool amb, float P, float A,
                                                                       float *L_io, float *T_io, float *tau_io,
                                                                       int *samples_io) {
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
                if (amb) J += s[3] * A; /* the ambient channel, only with an ms shape (cu_volume) */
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

/* The body specialised three ways (depth only; lit; lit with the ambient channel), so the loop
 * carries neither test: the same arithmetic, the same bytes. */
static int MARCH_NAME(run_march)(const cu_volume *v, const march *m, int k0, bool lit, float P, float A, float *L_io,
                     float *T_io, float *tau_io, int *samples_io) {
    if (!lit) return MARCH_NAME(march_body)(v, m, k0, false, false, P, A, L_io, T_io, tau_io, samples_io);
    if (A != 0.0f) return MARCH_NAME(march_body)(v, m, k0, true, true, P, A, L_io, T_io, tau_io, samples_io);
    return MARCH_NAME(march_body)(v, m, k0, true, false, P, A, L_io, T_io, tau_io, samples_io);
}


#ifdef MARCH_GROUP
/* MARCH_RAYS rays marched side by side (the lit march of run_march, each ray's arithmetic exactly
 * as there, so the same bytes): the sample chain of one ray (cell load → trilinear → exp → T) is
 * long and serial, and independent chains keep the core busier (A/B on the paper cloud, one
 * thread: 1 ray 0.83–0.85 s of ray casting, 2 rays 0.73–0.77 s, 4 rays 0.72–0.74 s). The state of
 * one ray between samples: */
typedef struct MARCH_NAME(ray2) {
    const march *m;
    int k, kend, samples;
    float sx, sy, sz; /* d·dt, rounded once as run_march does */
    float ux, uy, uz, L, T, tau;
    bool live;
} MARCH_NAME(ray2);

/* One step of ray r: start its next brick run when it is at the end of one (skipping empty
 * bricks one per step), else take one sample. Clears r->live when the ray is through or T fell
 * below t_min. */
static inline __attribute__((always_inline)) void MARCH_NAME(step2)(const cu_volume *v, MARCH_NAME(ray2) *r,
                                                                   const bool amb, float P, float A) {
    const march *m = r->m;
    const float dt = m->dt;
    if (r->k >= r->kend) {
        if (r->k >= m->nsteps) { r->live = false; return; }
        int k = r->k;
        float t = ((float)k + 0.5f) * dt;
        int bx = MARCH_NAME(clampi)((int)(m->o[0] + m->d[0] * t), 0, v->px - 1) / CU_VOLUME_BRICK;
        int by = MARCH_NAME(clampi)((int)(m->o[1] + m->d[1] * t), 0, v->py - 1) / CU_VOLUME_BRICK;
        int bz = MARCH_NAME(clampi)((int)(m->o[2] + m->d[2] * t), 0, v->pz - 1) / CU_VOLUME_BRICK;
        float te = MARCH_NAME(brick_exit)(m, bx, by, bz);
        float kf = te / dt - 0.5f;
        int kend = kf >= (float)m->nsteps ? m->nsteps : (int)ceilf(kf);
        if (kend <= k) kend = k + 1;
        if (!v->brick_occupied[(size_t)bx + (size_t)v->bx * ((size_t)by + (size_t)v->by * (size_t)bz)]) {
            r->k = r->kend = kend;
            return;
        }
        r->samples += kend - k;
        r->kend = kend;
        t = ((float)k + 0.5f) * dt;
        r->ux = m->o[0] + m->d[0] * t;
        r->uy = m->o[1] + m->d[1] * t;
        r->uz = m->o[2] + m->d[2] * t;
    }
    const float ux = r->ux, uy = r->uy, uz = r->uz;
    r->k++;
    r->ux = ux + r->sx;
    r->uy = uy + r->sy;
    r->uz = uz + r->sz;
    int ix = (int)ux, iy = (int)uy, iz = (int)uz;
    const size_t px = (size_t)v->px, pxy = (size_t)v->px * (size_t)v->py;
    unsigned ci = (unsigned)ix + (unsigned)v->px * (unsigned)iy + (unsigned)(v->px * v->py) * (unsigned)iz;
    if (!v->cell_occupied[ci]) return;
    float fx = ux - (float)ix, fy = uy - (float)iy, fz = uz - (float)iz;
    const v4f *c = (const v4f *)v->cells + ci;
    v4f c00 = c[0] + (c[1] - c[0]) * fx;
    v4f c10 = c[px] + (c[px + 1] - c[px]) * fx;
    v4f c01 = c[pxy] + (c[pxy + 1] - c[pxy]) * fx;
    v4f c11 = c[pxy + px] + (c[pxy + px + 1] - c[pxy + px]) * fx;
    v4f c0 = c00 + (c10 - c00) * fy;
    v4f c1 = c01 + (c11 - c01) * fy;
    v4f s = c0 + (c1 - c0) * fz;
    float x = m->kx * s[0];
    if (!(x > 0)) return;
    r->tau += x;
    float a = MARCH_NAME(one_minus_exp_neg)(x);
    float Ta = r->T * a;
    float J = s[1] * P + s[2];
    if (amb) J += s[3] * A;
    r->L += Ta * J;
    r->T -= Ta;
    if (r->T < v->t_min) {
        r->samples -= r->kend - r->k; /* = kend − k − 1 of run_march, counted before its k++ */
        r->live = false;
    }
}

static inline __attribute__((always_inline)) void MARCH_NAME(pair_body)(const cu_volume *v, MARCH_NAME(ray2) *rays,
                                                                       const bool amb, const float *P, const float *A) {
    /* local copies: the states cannot alias, so they can live in registers */
    MARCH_NAME(ray2) r0 = rays[0], r1 = rays[1], r2 = rays[2], r3 = rays[3];
    while (r0.live && r1.live && r2.live && r3.live) {
        MARCH_NAME(step2)(v, &r0, amb, P[0], A[0]);
        MARCH_NAME(step2)(v, &r1, amb, P[1], A[1]);
        MARCH_NAME(step2)(v, &r2, amb, P[2], A[2]);
        MARCH_NAME(step2)(v, &r3, amb, P[3], A[3]);
    }
    while (r0.live || r1.live || r2.live || r3.live) {
        if (r0.live) MARCH_NAME(step2)(v, &r0, amb, P[0], A[0]);
        if (r1.live) MARCH_NAME(step2)(v, &r1, amb, P[1], A[1]);
        if (r2.live) MARCH_NAME(step2)(v, &r2, amb, P[2], A[2]);
        if (r3.live) MARCH_NAME(step2)(v, &r3, amb, P[3], A[3]);
    }
    rays[0] = r0; rays[1] = r1; rays[2] = r2; rays[3] = r3;
}

static void MARCH_NAME(run_march_pair)(const cu_volume *v, MARCH_NAME(ray2) *rays, const float *P, const float *A) {
    bool amb = false;
    for (int i = 0; i < MARCH_RAYS; i++) amb |= A[i] != 0.0f;
    if (amb) MARCH_NAME(pair_body)(v, rays, true, P, A);
    else MARCH_NAME(pair_body)(v, rays, false, P, A);
}
#endif /* MARCH_GROUP */
