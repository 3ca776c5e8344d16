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

/* ---- the ground map's rebuild, spread over frames (docs/time_of_day.md §8) --------------------
 * When what the map depends on changes (the key below), a build starts: the casters' footprints
 * are written, the texel grid is laid out over their union, and each caster is copied (its
 * placement and a copy of its image: the set may get a new image, be edited or removed while the
 * build runs). Each progress then evaluates rows of the map into a second buffer, at most
 * shadow_budget caster-texels (a row is never split); when the last row is done the buffer is
 * swapped in whole, in that one progress, with the texture update and the version: a frame draws
 * either the old map or the new one, never a mix. The map's bytes do not depend on how the rows
 * were spread (each texel is the same product, in the same caster order, of the same factors as
 * cu_clouds_caster_factor; ctest test_time_of_day: shadow_build_same_bytes). A key that changes
 * while a build runs starts the next build when this one is swapped in (a build is never
 * restarted, so a sky whose casters keep changing still gets new maps). */

typedef struct shadow_caster {
    uint32_t uid;          /* the set's uid and version: an unchanged image is reused by the next build */
    uint64_t version;
    cu_v3 C, mc;           /* cloud centre; physical: the map's centre for this entity */
    cu_bake_shadow_map sm; /* physical: the placement */
    double side;           /* paper: the under view's side, 2R */
    cu_image img;          /* copy of the under view (paper) / transmittance map (physical) */
    int i0, i1, j0, j1;    /* texel rectangle of its footprint */
} shadow_caster;

struct cu_shadow_build {
    bool active;
    int w, h;
    double texel;
    double origin[2], extent[2];
    float *lit;            /* the buffer being filled (swapped with m->lit when done) */
    int lit_cap;
    shadow_caster *cs, *old;
    int n, n_old, cap, cap_old;
    int row;               /* next row to evaluate */
    double *height;        /* one row of terrain heights */
    int height_cap;
    int frames;            /* progress calls this build has taken so far */
};

/* The factor of caster s at ground point p: cu_clouds_caster_factor's arithmetic on the copy. */
static inline double caster_eval(int mode, const shadow_caster *s, cu_v3 p) {
    if (mode == CU_SHADOWS_PAPER) {
        if (!(s->C.y > p.y)) return 1.0;
        double u = (p.x - s->C.x) / s->side + 0.5, v = 0.5 - (p.z - s->C.z) / s->side;
        if (!(u >= 0 && u <= 1 && v >= 0 && v <= 1)) return 1.0;
        return cu_clamp(1.0 - sample(&s->img, u, v, k_luma), 0, 1);
    }
    const cu_bake_shadow_map *sm = &s->sm;
    cu_v3 d = cu_v3_sub(p, s->mc);
    if (!(cu_v3_dot(d, sm->dir) > 0)) return 1.0;
    double u = cu_v3_dot(d, sm->right) / sm->size + 0.5, v = 0.5 - cu_v3_dot(d, sm->up) / sm->size;
    if (!(u >= 0 && u <= 1 && v >= 0 && v <= 1)) return 1.0;
    return cu_clamp(sample(&s->img, u, v, k_avg), 0, 1);
}

static void build_free_casters(shadow_caster *cs, int n) {
    for (int i = 0; i < n; i++) cu_image_free(&cs[i].img);
}

static struct cu_shadow_build *build_of(cu_clouds *m) {
    if (!m->sbuild) m->sbuild = calloc(1, sizeof *m->sbuild);
    return m->sbuild;
}

/* The copy of caster vs's image: the previous build's when the set's image is the same one. */
static bool caster_image(struct cu_shadow_build *b, shadow_caster *s, const cu_image *src) {
    for (int k = 0; k < b->n_old; k++) {
        shadow_caster *o = &b->old[k];
        if (o->img.rgba && o->uid == s->uid && o->version == s->version && o->img.width == src->width &&
            o->img.height == src->height) {
            s->img = o->img;
            memset(&o->img, 0, sizeof o->img);
            return true;
        }
    }
    /* the same set's older image of the same size lends its buffer: a relit map is copied into
     * memory already touched, not into fresh pages (which cost the frame several ms) */
    for (int k = 0; k < b->n_old && !s->img.rgba; k++) {
        shadow_caster *o = &b->old[k];
        if (o->img.rgba && o->uid == s->uid && o->img.width == src->width && o->img.height == src->height) {
            s->img = o->img;
            memset(&o->img, 0, sizeof o->img);
        }
    }
    if (!s->img.rgba && cu_image_alloc(&s->img, src->width, src->height)) return false;
    memcpy(s->img.rgba, src->rgba, sizeof(float) * 4 * (size_t)src->width * (size_t)src->height);
    return true;
}

/* Lay out a build over the union u of the footprints (already written into the ShadowCaster
 * columns) and copy its casters. false: no map (no ground, no caster, out of memory). */
static bool build_start(cu_clouds *m, struct cu_shadow_build *b, const double u[4], int casters) {
    if (!m->has_ground || casters == 0 || !(u[2] > u[0]) || !(u[3] > u[1])) return false;
    int res = m->d.shadow_resolution > 0 ? m->d.shadow_resolution : 1024;
    if (res > 8192) res = 8192;
    double ex = u[2] - u[0], ez = u[3] - u[1];
    double texel = fmax(ex, ez) / res;
    if (!(texel > 0.01)) texel = 0.01;
    int w = (int)ceil(ex / texel) + 2, h = (int)ceil(ez / texel) + 2;
    if (w < 3) w = 3;
    if (h < 3) h = 3;
    size_t nt = (size_t)w * (size_t)h;
    if ((int)nt > b->lit_cap) {
        float *nl = realloc(b->lit, nt * sizeof *nl);
        if (!nl) return false;
        b->lit = nl;
        b->lit_cap = (int)nt;
    }
    if (w > b->height_cap) {
        double *nh = realloc(b->height, (size_t)w * sizeof *nh);
        if (!nh) return false;
        b->height = nh;
        b->height_cap = w;
    }
    /* the previous casters become the pool their unchanged images are taken from */
    shadow_caster *t = b->old;
    int tc = b->cap_old;
    build_free_casters(b->old, b->n_old);
    b->old = b->cs;
    b->n_old = b->n;
    b->cap_old = b->cap;
    b->cs = t;
    b->cap = tc;
    b->n = 0;
    if (casters > b->cap) {
        shadow_caster *nc = realloc(b->cs, (size_t)casters * sizeof *nc);
        if (!nc) return false;
        b->cs = nc;
        b->cap = casters;
    }
    b->w = w;
    b->h = h;
    b->texel = texel;
    b->origin[0] = u[0] - texel;
    b->origin[1] = u[1] - texel;
    b->extent[0] = w * texel;
    b->extent[1] = h * texel;
    cu_iter it = cu_query_iter(m->world, &(cu_query_desc){.with = {m->c.cloud, m->c.views, m->c.shadow}});
    while (cu_iter_next(&it)) {
        const cu_cloud_c *c = cu_iter_column(&it, 0);
        const cu_cloud_views_c *v = cu_iter_column(&it, 1);
        const cu_shadow_caster_c *f = cu_iter_column(&it, 2);
        for (int i = 0; i < it.count; i++) {
            const cu_view_set *vs = set_for(m, &v[i]);
            if (!vs || !(f[i].max[0] > f[i].min[0]) || b->n >= b->cap) continue;
            /* what cu_clouds_caster_factor reads; a caster it would give 1 everywhere is left out */
            const cu_view_slot *sl = &vs->slots[m->shadows == CU_SHADOWS_PAPER ? vs->n : vs->n + 1];
            if (sl->state != SLOT_READY || !sl->img.rgba || (m->shadows != CU_SHADOWS_PAPER && !vs->has_sm)) continue;
            shadow_caster *s = &b->cs[b->n];
            memset(s, 0, sizeof *s);
            s->uid = vs->uid;
            s->version = vs->version;
            s->C = cu_v3_from(c[i].center);
            s->side = 2.0 * vs->radius;
            s->sm = vs->sm;
            s->mc = cu_v3_add(vs->sm.center, cu_v3_sub(s->C, cu_v3_from(vs->desc.position)));
            int i0 = (int)floor((f[i].min[0] - b->origin[0]) / texel), i1 = (int)ceil((f[i].max[0] - b->origin[0]) / texel);
            int j0 = (int)floor((f[i].min[1] - b->origin[1]) / texel), j1 = (int)ceil((f[i].max[1] - b->origin[1]) / texel);
            s->i0 = i0 < 1 ? 1 : i0;
            s->j0 = j0 < 1 ? 1 : j0;
            s->i1 = i1 > w - 1 ? w - 1 : i1;
            s->j1 = j1 > h - 1 ? h - 1 : j1;
            if (!caster_image(b, s, &sl->img)) continue;
            b->n++;
        }
    }
    build_free_casters(b->old, b->n_old); /* images no caster took */
    b->n_old = 0;
    b->row = 0;
    b->frames = 0;
    b->active = true;
    return true;
}

/* Evaluate rows until budget caster-texels (< 0: no limit) are spent; true when the map is done. */
static bool build_step(cu_clouds *m, struct cu_shadow_build *b, long budget) {
    long spent = 0;
    const int w = b->w, mode = m->shadows;
    const double texel = b->texel;
    b->frames++;
    while (b->row < b->h && (budget < 0 || spent < budget)) {
        int j = b->row++;
        float *row = b->lit + (size_t)j * (size_t)w;
        for (int i = 0; i < w; i++) row[i] = 1.0f;
        int lo = w, hi = 0;
        for (int k = 0; k < b->n; k++) {
            const shadow_caster *s = &b->cs[k];
            if (j < s->j0 || j >= s->j1 || s->i1 <= s->i0) continue;
            if (s->i0 < lo) lo = s->i0;
            if (s->i1 > hi) hi = s->i1;
        }
        spent += w / 8 + 1;
        if (lo >= hi) continue;
        double z = b->origin[1] + (j + 0.5) * texel;
        for (int ii = lo; ii < hi; ii++) {
            double x = b->origin[0] + (ii + 0.5) * texel;
            b->height[ii] = cu_clouds_ground_height(m, x, z);
        }
        spent += hi - lo;
        for (int k = 0; k < b->n; k++) {
            const shadow_caster *s = &b->cs[k];
            if (j < s->j0 || j >= s->j1) continue;
            for (int ii = s->i0; ii < s->i1; ii++) {
                double x = b->origin[0] + (ii + 0.5) * texel;
                double f = caster_eval(mode, s, cu_v3_make(x, b->height[ii], z));
                if (f != 1.0) row[ii] *= (float)f; /* × 1 changes no float */
            }
            spent += s->i1 > s->i0 ? s->i1 - s->i0 : 0;
        }
    }
    return b->row >= b->h;
}

/* The finished build becomes the map (one progress: buffer, placement, version and texture). */
static void build_swap(cu_clouds *m, struct cu_shadow_build *b) {
    float *t = m->lit;
    int tc = m->lit_cap;
    m->lit = b->lit;
    m->lit_cap = b->lit_cap;
    b->lit = t;
    b->lit_cap = tc;
    int w = b->w, h = b->h;
    m->lit_w = w;
    m->lit_h = h;
    memcpy(m->lit_origin, b->origin, sizeof m->lit_origin);
    memcpy(m->lit_extent, b->extent, sizeof m->lit_extent);
    b->active = false;
    m->stats.shadow_builds++;
    if ((uint64_t)b->frames > m->stats.shadow_frames_max) m->stats.shadow_frames_max = (uint64_t)b->frames;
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

/* The hash of what the map depends on (each caster's set, the version of its under view /
 * transmittance map, its centre). */
static uint64_t shadow_key_of(cu_clouds *m, cu_iter *it) {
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
    return mix(key, (uint64_t)n);
}

/* Footprints into the ShadowCaster columns, their union into u; returns the casters. */
static int write_footprints(cu_clouds *m, double u[4]) {
    u[0] = u[1] = 1e300;
    u[2] = u[3] = -1e300;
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
    return casters;
}

/* One progress of the shadow map: a build starts when the key changed and none runs, and the
 * running one goes on by budget caster-texels (< 0: to its end). A static sky costs one pass
 * over the casters (the key) and no projection. */
static void shadow_advance(cu_clouds *m, uint64_t key, long budget) {
    struct cu_shadow_build *b = build_of(m);
    if (!b) return;
    if (!b->active && key != m->shadow_key) {
        m->shadow_key = key;
        double u[4];
        int casters = write_footprints(m, u);
        if (!build_start(m, b, u, casters)) {
            m->shadow_valid = false; /* nothing casts a shadow now (or out of memory): no map */
            return;
        }
    }
    if (b->active && build_step(m, b, budget)) build_swap(m, b);
}

static long shadow_budget(const cu_clouds *m) {
    return m->d.shadow_budget < 0 ? -1 : m->d.shadow_budget > 0 ? m->d.shadow_budget : CU_CLOUDS_SHADOW_BUDGET;
}

static void shadow_run(cu_iter *it) {
    cu_clouds *m = it->user;
    shadow_advance(m, shadow_key_of(m, it), shadow_budget(m));
}

void cu_clouds_shadow_finish(cu_clouds *m) {
    if (!m || m->shadows == CU_SHADOWS_OFF || !m->c.shadow.id || !m->c.shadow_system.id) return;
    for (int pass = 0; pass < 2; pass++) {
        cu_iter it = cu_query_iter(m->world, &(cu_query_desc){.with = {m->c.cloud, m->c.views, m->c.shadow}});
        shadow_advance(m, shadow_key_of(m, &it), -1); /* the build running, then one for the casters now */
    }
}

bool cu_clouds_shadow_building(const cu_clouds *m) { return m && m->sbuild && m->sbuild->active; }

void cu_clouds_shadow_register(cu_clouds *m) {
    m->c.shadow_system = cu_system_register(m->world, &(cu_system_desc){
                                                          .name = "cloud_shadow",
                                                          .phase = CU_ON_PRE_RENDER,
                                                          .query = {.with = {m->c.cloud, m->c.views, m->c.shadow}},
                                                          .fn = shadow_run,
                                                          .user = m});
}

void cu_clouds_shadow_free(cu_clouds *m) {
    struct cu_shadow_build *b = m->sbuild;
    if (b) {
        build_free_casters(b->cs, b->n);
        build_free_casters(b->old, b->n_old);
        free(b->cs);
        free(b->old);
        free(b->lit);
        free(b->height);
        free(b);
        m->sbuild = NULL;
    }
    if (m->shadow_tex && m->d.gpu.destroy) m->d.gpu.destroy(m->d.gpu.user, m->shadow_tex);
    m->shadow_tex = 0;
    free(m->lit);
    m->lit = NULL;
    if (m->has_ground) cu_heightfield_free(&m->hf);
    m->has_ground = false;
}
