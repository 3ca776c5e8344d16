/* cloud_quads.c — what the renderer draws (cu_clouds_quads): one quad per visible cloud entity,
 * farthest first, its three ring layers and the under layer resolved for this frame through the
 * GPU cache (a missing view shows its nearest baked neighbour), and the per-entity view queries.
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "billboard/billboard_internal.h"
#include "core/util.h"

/* Slot k holds its own full-resolution image (not a preview, not missing). */
static bool slot_full(const cu_view_set *vs, int k) {
    return k >= 0 && k < vs->n + 2 && vs->slots[k].state == SLOT_READY && vs->slots[k].level >= 2;
}

/* The slot the ground shadow map is made of when it is on screen (a terrain to fall on): the
 * transmittance map (physical) or the under view (paper); -1 when no shadow is drawn. */
int cu_clouds_shadow_slot(const cu_clouds *m, const cu_view_set *vs) {
    if (!m->has_ground || !m->c.shadow.id) return -1;
    return m->shadows == CU_SHADOWS_PHYSICAL ? vs->n + 1 : m->shadows == CU_SHADOWS_PAPER ? vs->n : -1;
}

/* Texture of ring view k, or of the nearest ring view whose texture can be drawn now (k not baked
 * yet, evicted and uploaded again this frame, or an upload that failed: never an undefined
 * texture). With none drawable, the first one that exists (the renderer skips it while it is
 * pending). 0 without GPU callbacks. */
static uint32_t ring_tex(cu_clouds *m, cu_view_set *vs, int k, uint64_t qf) {
    if (!m->gcache) return 0;
    bool ready = false;
    uint32_t id = k >= 0 && k < vs->n ? cu_clouds_layer_tex(m, vs, k, qf, &ready) : 0, first = id;
    for (int d = 1; !ready && d <= vs->n / 2; d++) {
        int a = ((k + d) % vs->n + vs->n) % vs->n, b = ((k - d) % vs->n + vs->n) % vs->n;
        id = cu_clouds_layer_tex(m, vs, b, qf, &ready);
        if (!first) first = id;
        if (!ready) id = cu_clouds_layer_tex(m, vs, a, qf, &ready);
        if (!first) first = id;
    }
    return ready ? id : first;
}

/* Slot k is drawn from its own full-resolution image this frame (resolved by cu_clouds_layer_tex). */
static bool drawn_full(const cu_clouds *m, const cu_view_set *vs, int k, uint64_t qf) {
    if (!slot_full(vs, k)) return false;
    return !m->gcache || (vs->slots[k].res_frame == qf && vs->slots[k].res_ready);
}

/* Keep slot k resident this frame (the GPU cache's pin; once per frame per slot). */
static void pin_slot(cu_clouds *m, cu_view_set *vs, int k, uint64_t qf) {
    cu_view_slot *sl = &vs->slots[k];
    if (sl->pin_frame == qf) return;
    sl->pin_frame = qf;
    cu_gpu_cache_pin(m->gcache, cu_clouds_layer_key(vs, k));
}

/* The cross-fade of slot k for this frame when the quad draws its own texture tex: the old
 * layer's texture (*prev) and its share; 0 when none (no fade, or the old layer is gone). */
static float slot_fade(cu_clouds *m, cu_view_set *vs, int k, uint32_t tex, uint64_t qf, uint32_t *prev) {
    *prev = 0;
    cu_view_slot *sl = &vs->slots[k];
    if (!sl->fading || !m->gcache || !tex || sl->res_frame != qf || sl->res_tex != tex) return 0;
    double f = m->fade_time > 0 ? 1.0 - (m->time - sl->fade_t0) / m->fade_time : 0;
    if (sl->prev_res_frame != qf) {
        cu_view_key key = cu_clouds_layer_key_parity(vs, k, sl->lpar ^ 1);
        cu_gpu_cache_pin(m->gcache, key);
        sl->prev_tex = cu_gpu_cache_find(m->gcache, key);
        sl->prev_res_frame = qf;
    }
    if (!(f > 0) || !sl->prev_tex) {
        cu_clouds_slot_fade_end(m, vs, k);
        return 0;
    }
    *prev = sl->prev_tex;
    return (float)fmin(f, 1.0);
}

static bool quads_reserve(cu_clouds *m, int need) {
    if (need <= m->quad_cap) return true;
    int cap = m->quad_cap ? m->quad_cap : 64;
    while (cap < need) cap *= 2;
    cu_cloud_quad *nq = realloc(m->quads, (size_t)cap * sizeof *nq);
    if (nq) m->quads = nq;
    struct quad_item *ni = realloc(m->items, (size_t)cap * sizeof *ni);
    if (ni) m->items = ni;
    struct quad_item *nt = realloc(m->items_tmp, (size_t)cap * sizeof *nt);
    if (nt) m->items_tmp = nt;
    if (!nq || !ni || !nt) return false;
    m->quad_cap = cap;
    return true;
}

/* Why a radix sort: at 10^4 clouds a comparison sort is most of the frame's CPU budget. The key
 * is the squared distance's float bits inverted (non-negative floats order like their bits), so
 * an ascending LSD radix sort over 3 digits of 11 bits puts the farthest first; it is stable, so
 * equal distances keep declaration order. */
static void radix_far_first(struct quad_item *a, struct quad_item *tmp, int n) {
    int count[2048];
    for (int pass = 0; pass < 3; pass++) {
        int shift = 11 * pass;
        memset(count, 0, sizeof count);
        for (int i = 0; i < n; i++) count[(a[i].key >> shift) & 2047]++;
        int sum = 0;
        for (int d = 0; d < 2048; d++) {
            int c = count[d];
            count[d] = sum;
            sum += c;
        }
        for (int i = 0; i < n; i++) tmp[count[(a[i].key >> shift) & 2047]++] = a[i];
        struct quad_item *t = a;
        a = tmp;
        tmp = t;
    }
    /* three passes: the result is in the second buffer; copy back */
    memcpy(tmp, a, (size_t)n * sizeof *a);
}

/* Mip trimming (docs/sky_scale.md §2): the metres of the quad under one pixel, at least, over the
 * quad's side (so a layer of w texels has at least r·w texels per pixel). A pixel at angle θ off the
 * view axis spans at least cos²θ / f radians along either screen axis (f = the focal length in
 * pixels, H / 2 / tan(fov/2)), and a span perpendicular to the ray at distance d covers at least
 * its own length on any plane it meets; d is at least the distance to the quad's centre less its
 * half diagonal, θ at most the centre's angle plus the quad's angular radius, capped by the
 * frame's corner. 0 when the eye is within the quad's reach. */
static double quad_ratio(const cu_clouds *m, const cu_billboard_c *q) {
    cu_v3 axis = cu_v3_sub(m->look, m->eye);
    double al = cu_v3_len(axis), hs = q->half_size * sqrt(2.0);
    cu_v3 rel = cu_v3_sub(cu_v3_make(q->center[0], q->center[1], q->center[2]), m->eye);
    double dist = cu_v3_len(rel), dmin = dist - hs;
    if (!(dmin > 0) || !(al > 0) || !(q->half_size > 0)) return 0;
    double c = cu_v3_dot(rel, axis) / (dist * al);
    double th = acos(c > 1 ? 1 : c < -1 ? -1 : c) + asin(hs / dist < 1 ? hs / dist : 1);
    if (th > m->theta_max) th = m->theta_max;
    double f = 0.5 * m->view_h / m->tan_half, ct = cos(th);
    return dmin * ct * ct / f / (2.0 * q->half_size);
}

/* Each drawn set's ratio this frame (its nearest quad), then its layers trimmed for it; with
 * trimming off, every trimmed layer gets its levels back. */
static void trim_frame(cu_clouds *m, int n, uint64_t qf) {
    if (!cu_clouds_trim_on(m)) {
        for (int i = 0; i < m->set_count; i++)
            if (m->sets[i].mip_known) {
                m->sets[i].mip_known = false;
                m->sets[i].mip_r = 0;
                m->sets[i].mip_ratio = 0;
                m->sets[i].mip_dirty = true;
                for (int k = 0; k <= m->sets[i].n; k++) {
                    cu_view_key key = cu_clouds_layer_key(&m->sets[i], k);
                    if (cu_gpu_cache_first(m->gcache, key) > 0) cu_gpu_cache_trim(m->gcache, key, 0);
                }
            }
        return;
    }
    for (int j = 0; j < n; j++) {
        cu_view_set *vs = &m->sets[m->items[j].vs - m->sets];
        double r = quad_ratio(m, m->items[j].q);
        if (vs->mip_frame != qf) vs->mip_frame = qf, vs->mip_r = r;
        else if (r < vs->mip_r) vs->mip_r = r;
    }
    for (int i = 0; i < m->set_count; i++)
        if (m->sets[i].mip_frame == qf) cu_clouds_trim_set(m, &m->sets[i]);
}

int cu_clouds_quads(cu_clouds *m, const cu_cloud_quad **out) {
    int n = 0;
    int total = cu_component_count(m->world, m->c.views);
    bool room = quads_reserve(m, total > 0 ? total : 1);
    *out = m->quads;
    if (!room) return 0;
    const double ex = m->eye.x, ey = m->eye.y, ez = m->eye.z;
    cu_iter it = cu_query_iter(m->world, &(cu_query_desc){.with = {m->c.cloud, m->c.blend, m->c.billboard, m->c.views}});
    while (cu_iter_next(&it)) {
        const cu_blend_c *b = cu_iter_column(&it, 1);
        const cu_billboard_c *q = cu_iter_column(&it, 2);
        const cu_cloud_views_c *v = cu_iter_column(&it, 3);
        for (int i = 0; i < it.count && n < m->quad_cap; i++) {
            const cu_view_set *vs = cu_clouds_set_of(m, v[i].set);
            if (!vs || vs->ready_ring == 0 || !b[i].visible) continue;
            double dx = q[i].center[0] - ex, dy = q[i].center[1] - ey, dz = q[i].center[2] - ez;
            float d2 = (float)(dx * dx + dy * dy + dz * dz);
            uint32_t bits;
            memcpy(&bits, &d2, sizeof bits);
            if (!(d2 >= 0) || !isfinite(d2)) bits = 0x7f800000u; /* NaN/inf sort as farthest */
            m->items[n] = (struct quad_item){~bits, &b[i], &q[i], vs};
            n++;
        }
    }
    if (n > 1) radix_far_first(m->items, m->items_tmp, n);
    const uint64_t qf = ++m->quad_frame;
    if (m->gcache) {
        /* first pin everything this frame draws and the ring neighbours (front ±2: near and far
         * and the views the camera reaches next) and the under view, so that no upload below
         * evicts a layer another quad of this frame uses; then make them resident (a neighbour
         * evicted earlier is uploaded again now, a frame before the camera reaches it) */
        cu_gpu_cache_begin_frame(m->gcache);
        for (int pass = 0; pass < 2; pass++) {
            /* after the pins (levels that come back to a layer this frame draws go through as a
             * pinned upload) and before any texture is resolved: trimmed for this frame */
            if (pass == 1 && m->d.gpu.layer_remake) trim_frame(m, n, qf);
            for (int j = 0; j < n; j++) {
                cu_view_set *vs = &m->sets[m->items[j].vs - m->sets];
                int f = m->items[j].b->view[0];
                bool ready;
                for (int d = -2; d <= 2; d++) {
                    int k = ((f + d) % vs->n + vs->n) % vs->n;
                    if (pass == 0) pin_slot(m, vs, k, qf);
                    else cu_clouds_layer_tex(m, vs, k, qf, &ready); /* resident now (uploaded again if evicted) */
                }
                if (pass == 0) pin_slot(m, vs, vs->n, qf);
                else cu_clouds_layer_tex(m, vs, vs->n, qf, &ready);
            }
        }
    }
    int nout = 0;
    for (int j = 0; j < n; j++) {
        const struct quad_item *t = &m->items[j];
        cu_view_set *vs = &m->sets[t->vs - m->sets];
        cu_cloud_quad *o = &m->quads[nout];
        for (int k = 0; k < 3; k++) o->center[k] = (float)t->q->center[k];
        o->half_size[0] = o->half_size[1] = (float)t->q->half_size;
        o->yaw = (float)(t->q->yaw * CU_DEG);
        o->tilt = (float)(t->q->tilt * CU_DEG);
        /* the under view is world-fixed (right +x, up +z): rotate it on the yawed quad
         * (blend.h: (u, v) = (uq·sin φ + vq·cos φ, −uq·cos φ + vq·sin φ), a rotation by φ − 90°) */
        o->under_rotation = (float)((t->q->yaw - 90.0) * CU_DEG);
        for (int k = 0; k < 3; k++) {
            int v = t->b->view[k];
            o->layers[k].id = ring_tex(m, vs, v, qf);
            o->weights[k] = (float)t->b->weight[k];
            o->fade[k] = v >= 0 && v < vs->n && t->b->weight[k] > 0 ? slot_fade(m, vs, v, o->layers[k].id, qf, &o->prev[k].id) : 0;
            if (o->fade[k] == 0) o->prev[k].id = 0;
        }
        o->prev[3].id = 0;
        o->fade[3] = 0;
        bool under_ready = false;
        uint32_t under = m->gcache ? cu_clouds_layer_tex(m, vs, vs->n, qf, &under_ready) : 0;
        if (vs->slots[vs->n].state == SLOT_READY && (under_ready || !m->gcache)) {
            o->layers[3].id = under;
            o->weights[3] = (float)t->b->under_weight;
            if (o->weights[3] > 0) o->fade[3] = slot_fade(m, vs, vs->n, under, qf, &o->prev[3].id);
        } else {
            o->layers[3].id = 0;
            o->weights[3] = 0;
            o->weights[0] += (float)t->b->under_weight;
        }
        /* edit → on-screen full resolution (cu_clouds_set_info.t_onscreen_full): what this quad
         * draws, not the whole set: each layer of weight > 0 is its own slot's full-resolution
         * image, and with GPU callbacks its texture is drawable (not a stand-in) */
        int sk = cu_clouds_shadow_slot(m, vs);
        bool full = sk < 0 || !cu_clouds_slot_planned(m, vs, sk) || slot_full(vs, sk);
        for (int k = 0; k < 3 && full; k++)
            if (t->b->weight[k] > 0) full = drawn_full(m, vs, t->b->view[k], qf);
        if (full && t->b->under_weight > 0) full = drawn_full(m, vs, vs->n, qf);
        if (vs->quad_frame != qf) {
            vs->quad_frame = qf;
            vs->quad_partial = !full;
        } else if (!full) {
            vs->quad_partial = true;
        }
        /* with GPU callbacks and not one layer up (every upload failed): not drawn, rather than
         * drawn from texture 0 */
        if (m->gcache && !o->layers[0].id) continue;
        nout++;
    }
    n = nout;
    double now = 0;
    for (int i = 0; i < m->set_count; i++) {
        cu_view_set *vs = &m->sets[i];
        if (vs->quad_frame == qf && !vs->quad_partial && vs->t_onscreen_full == 0)
            vs->t_onscreen_full = now > 0 ? now : (now = cu_wall_seconds());
    }
    return n;
}

static const cu_view_set *entity_set(const cu_clouds *m, cu_entity e) {
    const cu_cloud_views_c *v = cu_get(m->world, e, m->c.views);
    return v ? cu_clouds_set_of(m, v->set) : NULL;
}

const cu_image *cu_clouds_view_image(const cu_clouds *m, cu_entity e, int slot) {
    const cu_view_set *vs = entity_set(m, e);
    if (!vs || slot < 0 || slot >= vs->n + 2 || vs->slots[slot].state != SLOT_READY || !vs->slots[slot].img.rgba)
        return NULL;
    return &vs->slots[slot].img;
}

uint32_t cu_clouds_view_texture(const cu_clouds *m, cu_entity e, int slot) {
    const cu_view_set *vs = entity_set(m, e);
    if (!vs || !m->gcache || slot < 0 || slot > vs->n || vs->slots[slot].state != SLOT_READY) return 0;
    return cu_gpu_cache_find(m->gcache, cu_clouds_layer_key(vs, slot));
}
