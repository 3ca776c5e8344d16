/* shadow.c — cloud shadows on the terrain (paper §6.4, docs/contract.md §5.6): the "cloud_shadow" system and
 * the CPU function it evaluates.
 *
 * Two modes. Paper: the under view (observer straight below, image right = +x, up = +z, side 2R
 * at the cloud centre) is projected straight down and inverted: lit = 1 − luminance of its
 * premultiplied linear colour, clamped to [0, 1]. Physical: the sun transmittance map (exp(−τ)
 * through the whole cloud along −L, placed by cloud_bake's cu_bake_shadow_map_place) is looked
 * up where the line from the ground point toward the sun crosses the map plane; since the map is
 * orthographic along −L, that is just the point's coordinates along the map's right/up axes. In
 * both modes overlapping clouds multiply, and a cloud whose centre is not above the point (toward
 * the sun) casts nothing there.
 *
 * Why a CPU-made ground map and not a projective texture per cloud in the terrain shader: the
 * renderer's hook (renderer.h: cu_frame_desc.shadow) is one single-channel texture over a world
 * rectangle in (x, z); the terrain is static, so evaluating each texel at the terrain surface
 * height once (again only when a caster's map arrives or it moves) makes the per-frame cost zero
 * and puts every cloud's shadow into one texture. With shadows "off" none of this exists: no
 * component, no system, no map.
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "billboard/billboard_internal.h"

/* Bilinear sample of channel mix w (premultiplied linear) at (u, v) in [0,1]², v = 0 on top. */
static double sample(const cu_image *img, double u, double v, const double w[3]) {
    double x = u * img->width - 0.5, y = v * img->height - 0.5;
    x = cu_clamp(x, 0, img->width - 1);
    y = cu_clamp(y, 0, img->height - 1);
    int x0 = (int)x, y0 = (int)y;
    int x1 = x0 + 1 < img->width ? x0 + 1 : x0, y1 = y0 + 1 < img->height ? y0 + 1 : y0;
    double fx = x - x0, fy = y - y0;
    const float *p00 = img->rgba + 4 * ((size_t)y0 * (size_t)img->width + (size_t)x0), *p10 = img->rgba + 4 * ((size_t)y0 * (size_t)img->width + (size_t)x1);
    const float *p01 = img->rgba + 4 * ((size_t)y1 * (size_t)img->width + (size_t)x0), *p11 = img->rgba + 4 * ((size_t)y1 * (size_t)img->width + (size_t)x1);
    double s = 0;
    for (int c = 0; c < 3; c++) {
        double a = p00[c] + (p10[c] - p00[c]) * fx, b = p01[c] + (p11[c] - p01[c]) * fx;
        s += w[c] * (a + (b - a) * fy);
    }
    return s;
}

static const double k_avg[3] = {1.0 / 3, 1.0 / 3, 1.0 / 3};
static const double k_luma[3] = {0.2126, 0.7152, 0.0722};

double cu_clouds_caster_factor(const cu_clouds *m, const cu_view_set *vs, const cu_cloud_c *c, cu_v3 p) {
    if (m->shadows == CU_SHADOWS_OFF) return 1.0;
    cu_v3 C = cu_v3_from(c->center);
    if (m->shadows == CU_SHADOWS_PAPER) {
        const cu_view_slot *sl = &vs->slots[vs->n];
        if (sl->state != SLOT_READY || !sl->img.rgba || !(C.y > p.y)) return 1.0;
        double side = 2.0 * vs->radius;
        double u = (p.x - C.x) / side + 0.5, v = 0.5 - (p.z - C.z) / side;
        if (!(u >= 0 && u <= 1 && v >= 0 && v <= 1)) return 1.0;
        return cu_clamp(1.0 - sample(&sl->img, u, v, k_luma), 0, 1);
    }
    const cu_view_slot *sl = &vs->slots[vs->n + 1];
    if (sl->state != SLOT_READY || !sl->img.rgba || !vs->has_sm) return 1.0;
    const cu_bake_shadow_map *sm = &vs->sm;
    /* the map is placed about the scene cloud's position; an entity elsewhere moves it along */
    cu_v3 mc = cu_v3_add(sm->center, cu_v3_sub(C, cu_v3_from(vs->desc.position)));
    cu_v3 d = cu_v3_sub(p, mc);
    if (!(cu_v3_dot(d, sm->dir) > 0)) return 1.0; /* p is not downstream of the centre (−L) */
    double u = cu_v3_dot(d, sm->right) / sm->size + 0.5, v = 0.5 - cu_v3_dot(d, sm->up) / sm->size;
    if (!(u >= 0 && u <= 1 && v >= 0 && v <= 1)) return 1.0;
    return cu_clamp(sample(&sl->img, u, v, k_avg), 0, 1);
}

double cu_clouds_ground_height(const cu_clouds *m, double x, double z) {
    return m->has_ground ? cu_heightfield_height(&m->hf, x, z) : 0.0;
}

bool cu_clouds_caster_footprint(const cu_clouds *m, const cu_view_set *vs, const cu_cloud_c *c, double o[4]) {
    cu_v3 C = cu_v3_from(c->center);
    if (m->shadows == CU_SHADOWS_PAPER) {
        if (vs->slots[vs->n].state != SLOT_READY) return false;
        double R = vs->radius;
        o[0] = C.x - R; o[1] = C.z - R; o[2] = C.x + R; o[3] = C.z + R;
        return true;
    }
    if (m->shadows != CU_SHADOWS_PHYSICAL || vs->slots[vs->n + 1].state != SLOT_READY || !vs->has_sm) return false;
    const cu_bake_shadow_map *sm = &vs->sm;
    if (!(sm->dir.y < -0.02)) return false; /* sun at or below the horizon: no ground shadow */
    cu_v3 mc = cu_v3_add(sm->center, cu_v3_sub(C, cu_v3_from(vs->desc.position)));
    double hmax = m->has_ground ? m->scene->terrain.height : 0.0;
    o[0] = o[1] = 1e300;
    o[2] = o[3] = -1e300;
    for (int k = 0; k < 8; k++) {
        double su = (k & 1) ? 0.5 : -0.5, sv = (k & 2) ? 0.5 : -0.5, h = (k & 4) ? hmax : 0.0;
        cu_v3 X = cu_v3_add(mc, cu_v3_add(cu_v3_scale(sm->right, su * sm->size), cu_v3_scale(sm->up, sv * sm->size)));
        double t = (h - X.y) / sm->dir.y;
        double x = X.x + t * sm->dir.x, z = X.z + t * sm->dir.z;
        o[0] = fmin(o[0], x); o[1] = fmin(o[1], z);
        o[2] = fmax(o[2], x); o[3] = fmax(o[3], z);
    }
    return isfinite(o[0]) && isfinite(o[1]) && isfinite(o[2]) && isfinite(o[3]);
}

static const cu_view_set *set_for(const cu_clouds *m, const cu_cloud_views_c *v) {
    return v->set >= 1 && (int)v->set <= m->set_count ? &m->sets[v->set - 1] : NULL;
}

double cu_clouds_shadow_at(const cu_clouds *m, cu_v3 p) {
    if (!m || m->shadows == CU_SHADOWS_OFF || !m->c.shadow.id) return 1.0;
    double lit = 1.0;
    cu_iter it = cu_query_iter(m->world, &(cu_query_desc){.with = {m->c.cloud, m->c.views, m->c.shadow}});
    while (cu_iter_next(&it)) {
        const cu_cloud_c *c = cu_iter_column(&it, 0);
        const cu_cloud_views_c *v = cu_iter_column(&it, 1);
        for (int i = 0; i < it.count; i++) {
            const cu_view_set *vs = set_for(m, &v[i]);
            if (vs) lit *= cu_clouds_caster_factor(m, vs, &c[i], p);
        }
    }
    return lit;
}

cu_clouds_shadow_map cu_clouds_query_shadow(const cu_clouds *m) {
    cu_clouds_shadow_map s = {0};
    if (!m || !m->shadow_valid) return s;
    s.texture = m->shadow_tex;
    s.width = m->lit_w;
    s.height = m->lit_h;
    memcpy(s.origin, m->lit_origin, sizeof s.origin);
    memcpy(s.extent, m->lit_extent, sizeof s.extent);
    s.lit = m->lit;
    s.version = m->shadow_version;
    return s;
}

static uint64_t mix(uint64_t h, uint64_t v) { return (h ^ v) * 0x100000001b3ull; }
static uint64_t mixd(uint64_t h, double d) {
    uint64_t b;
    memcpy(&b, &d, sizeof b);
    return mix(h, b);
}

/* Recompute the ground map from every caster (footprints already written). */
static void rebuild(cu_clouds *m, const double u[4], int casters) {
    m->shadow_valid = false;
    if (!m->has_ground || casters == 0 || !(u[2] > u[0]) || !(u[3] > u[1])) return;
    int res = m->d.shadow_resolution > 0 ? m->d.shadow_resolution : 1024;
    if (res > 8192) res = 8192;
    double ex = u[2] - u[0], ez = u[3] - u[1];
    double texel = fmax(ex, ez) / res;
    if (!(texel > 0.01)) texel = 0.01;
    int w = (int)ceil(ex / texel) + 2, h = (int)ceil(ez / texel) + 2;
    if (w < 3) w = 3;
    if (h < 3) h = 3;
    size_t nt = (size_t)w * (size_t)h;
    if ((int)nt > m->lit_cap) {
        float *nl = realloc(m->lit, nt * sizeof *nl);
        if (!nl) return;
        m->lit = nl;
        m->lit_cap = (int)nt;
    }
    m->lit_w = w;
    m->lit_h = h;
    m->lit_origin[0] = u[0] - texel;
    m->lit_origin[1] = u[1] - texel;
    m->lit_extent[0] = w * texel;
    m->lit_extent[1] = h * texel;
    for (size_t k = 0; k < nt; k++) m->lit[k] = 1.0f;
    cu_iter it = cu_query_iter(m->world, &(cu_query_desc){.with = {m->c.cloud, m->c.views, m->c.shadow}});
    while (cu_iter_next(&it)) {
        const cu_cloud_c *c = cu_iter_column(&it, 0);
        const cu_cloud_views_c *v = cu_iter_column(&it, 1);
        const cu_shadow_caster_c *f = cu_iter_column(&it, 2);
        for (int i = 0; i < it.count; i++) {
            const cu_view_set *vs = set_for(m, &v[i]);
            if (!vs || !(f[i].max[0] > f[i].min[0])) continue;
            int i0 = (int)floor((f[i].min[0] - m->lit_origin[0]) / texel), i1 = (int)ceil((f[i].max[0] - m->lit_origin[0]) / texel);
            int j0 = (int)floor((f[i].min[1] - m->lit_origin[1]) / texel), j1 = (int)ceil((f[i].max[1] - m->lit_origin[1]) / texel);
            if (i0 < 1) i0 = 1;
            if (j0 < 1) j0 = 1;
            if (i1 > w - 1) i1 = w - 1;
            if (j1 > h - 1) j1 = h - 1;
            for (int j = j0; j < j1; j++) {
                double z = m->lit_origin[1] + (j + 0.5) * texel;
                for (int ii = i0; ii < i1; ii++) {
                    double x = m->lit_origin[0] + (ii + 0.5) * texel;
                    cu_v3 p = cu_v3_make(x, cu_clouds_ground_height(m, x, z), z);
                    m->lit[(size_t)j * (size_t)w + (size_t)ii] *= (float)cu_clouds_caster_factor(m, vs, &c[i], p);
                }
            }
        }
    }
    m->shadow_version++;
    m->shadow_valid = true;
    const cu_clouds_gpu *g = &m->d.gpu;
    if (m->shadow_tex && (m->shadow_tex_w != w || m->shadow_tex_h != h || !g->shadow_update ||
                          !g->shadow_update(g->user, m->shadow_tex, m->lit))) {
        if (g->destroy) g->destroy(g->user, m->shadow_tex);
        m->shadow_tex = 0;
    }
    if (!m->shadow_tex && g->shadow_make) {
        m->shadow_tex = g->shadow_make(g->user, m->lit, w, h);
        m->shadow_tex_w = w;
        m->shadow_tex_h = h;
    }
}

/* Per frame only a hash of what the map depends on (each caster's set, the version of its
 * under view / transmittance map, its centre); footprints and the map are recomputed when it
 * changes, so a static sky costs one pass over the casters and no projection. */
static void shadow_run(cu_iter *it) {
    cu_clouds *m = it->user;
    uint64_t key = 0xcbf29ce484222325ull;
    int n = 0;
    while (cu_iter_next(it)) {
        const cu_cloud_c *c = cu_iter_column(it, 0);
        const cu_cloud_views_c *v = cu_iter_column(it, 1);
        for (int i = 0; i < it->count; i++) {
            const cu_view_set *vs = set_for(m, &v[i]);
            key = mix(key, v[i].set);
            key = mix(key, vs ? vs->version : 0);
            for (int k = 0; k < 3; k++) key = mixd(key, c[i].center[k]);
            n++;
        }
    }
    key = mix(key, (uint64_t)n);
    if (key == m->shadow_key) return;
    m->shadow_key = key;
    double u[4] = {1e300, 1e300, -1e300, -1e300};
    int casters = 0;
    cu_iter jt = cu_query_iter(m->world, &(cu_query_desc){.with = {m->c.cloud, m->c.views, m->c.shadow}});
    while (cu_iter_next(&jt)) {
        const cu_cloud_c *c = cu_iter_column(&jt, 0);
        const cu_cloud_views_c *v = cu_iter_column(&jt, 1);
        cu_shadow_caster_c *f = cu_iter_column(&jt, 2);
        for (int i = 0; i < jt.count; i++) {
            const cu_view_set *vs = set_for(m, &v[i]);
            double o[4];
            if (!vs || !cu_clouds_caster_footprint(m, vs, &c[i], o)) {
                memset(&f[i], 0, sizeof f[i]);
                continue;
            }
            if (m->has_ground) {
                /* only the terrain shows the map; a footprint off it must not stretch
                 * (and coarsen) the map, or frames would depend on clouds whose shadow no one sees */
                double hs = 0.5 * m->hf.size;
                o[0] = fmax(o[0], -hs); o[1] = fmax(o[1], -hs);
                o[2] = fmin(o[2], hs); o[3] = fmin(o[3], hs);
                if (!(o[2] > o[0] && o[3] > o[1])) {
                    memset(&f[i], 0, sizeof f[i]);
                    continue;
                }
            }
            f[i].min[0] = o[0]; f[i].min[1] = o[1];
            f[i].max[0] = o[2]; f[i].max[1] = o[3];
            for (int k = 0; k < 2; k++) {
                u[k] = fmin(u[k], o[k]);
                u[k + 2] = fmax(u[k + 2], o[k + 2]);
            }
            casters++;
        }
    }
    rebuild(m, u, casters);
}

void cu_clouds_shadow_register(cu_clouds *m) {
    m->c.shadow_system = cu_system_register(m->world, &(cu_system_desc){
                                                          .name = "cloud_shadow",
                                                          .phase = CU_ON_PRE_RENDER,
                                                          .query = {.with = {m->c.cloud, m->c.views, m->c.shadow}},
                                                          .fn = shadow_run,
                                                          .user = m});
}

void cu_clouds_shadow_free(cu_clouds *m) {
    if (m->shadow_tex && m->d.gpu.destroy) m->d.gpu.destroy(m->d.gpu.user, m->shadow_tex);
    m->shadow_tex = 0;
    free(m->lit);
    m->lit = NULL;
    if (m->has_ground) cu_heightfield_free(&m->hf);
    m->has_ground = false;
}
