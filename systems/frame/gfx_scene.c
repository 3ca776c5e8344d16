/* gfx_scene.c — scene → renderer glue (see gfx_scene.h): sessions, terrain mesh, sky uniforms. */
#include "frame/gfx_scene.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "core/rng.h"
#include "core/util.h"
#include "terrain/sky.h"

const cu_cloud_source *cu_gfx_scene_clouds(const cu_gfx_scene *gs) { return gs->has_clouds ? &gs->clouds : NULL; }

static cu_status finish_setup(cu_gfx_session *s, const cu_gfx_desc *gd, cu_error *err) {
    cu_status st = cu_gfx_setup(gd, err);
    if (st) return st;
    s->gfx = true;
    st = cu_renderer_setup(err);
    if (st) return st;
    s->renderer = true;
    return 0;
}

cu_status cu_gfx_session_begin_headless(cu_gfx_session *s, const cu_gfx_desc *gd, cu_error *err) {
    memset(s, 0, sizeof *s);
    s->ctx = cu_context_make_headless(NULL, err);
    if (!s->ctx.id) return CU_EXIT_IO;
    cu_status st = finish_setup(s, gd, err);
    if (st) cu_gfx_session_end(s);
    return st;
}

cu_status cu_gfx_session_begin_window(cu_gfx_session *s, const cu_window_desc *wd, const cu_gfx_desc *gd,
                                      cu_error *err) {
    memset(s, 0, sizeof *s);
    s->win = cu_window_make(wd, err);
    if (!s->win.id) return CU_EXIT_IO;
    cu_status st = finish_setup(s, gd, err);
    if (st) cu_gfx_session_end(s);
    return st;
}

void cu_gfx_session_end(cu_gfx_session *s) {
    if (s->renderer) cu_renderer_shutdown();
    if (s->gfx) cu_gfx_shutdown();
    if (s->ctx.id) cu_context_destroy(s->ctx);
    if (s->win.id) cu_window_destroy(s->win);
    memset(s, 0, sizeof *s);
}

void cu_gfx_sky_params(cu_v3 sun, cu_sky_params *o) {
    cu_sky sky;
    cu_sky_setup(&sky, NULL, sun);
    memset(o, 0, sizeof *o);
    o->valid = true;
    for (int c = 0; c < 3; c++) {
        for (int k = 0; k < 5; k++) o->perez[c][k] = (float)sky.perez[c][k];
        o->zenith[c] = (float)sky.zenith[c];
        o->norm[c] = (float)sky.norm[c];
    }
    o->sun_eval[0] = (float)sky.sun_eval.x;
    o->sun_eval[1] = (float)sky.sun_eval.y;
    o->sun_eval[2] = (float)sky.sun_eval.z;
    /* The sky is drawn in physical units like the terrain and the clouds; the present pass then
     * multiplies everything by the display exposure (cu_gfx_scene_frame), so the displayed sky
     * is unchanged and clouds keep their physical brightness relative to it (sky.h). */
    o->scale = (float)(sky.exposure * sky.night / CU_SKY_DISPLAY_EXPOSURE(&sky));
    for (int k = 0; k < 9; k++)
        for (int c = 0; c < 3; c++) o->sh[k][c] = (float)sky.sh[k][c];
    o->ambient_scale = (float)(CU_SKY_PHYSICAL_SCALE / sky.exposure);
}

/* Smooth value noise in [0, 1] on the integer hash of core/rng.h (the same on every machine). */
static double vnoise(double x, double z, uint64_t salt) {
    double fx = floor(x), fz = floor(z);
    long long ix = (long long)fx, iz = (long long)fz;
    double u = x - fx, v = z - fz;
    u = u * u * (3 - 2 * u);
    v = v * v * (3 - 2 * v);
    double c[4];
    for (int k = 0; k < 4; k++)
        c[k] = (double)(cu_hash3(salt, (uint64_t)(ix + (k & 1)), (uint64_t)(iz + (k >> 1))) >> 11) / 9007199254740992.0;
    return (c[0] * (1 - u) + c[1] * u) * (1 - v) + (c[2] * (1 - u) + c[3] * u) * v;
}

static double smooth01(double e0, double e1, double x) {
    double t = cu_clamp((x - e0) / (e1 - e0), 0, 1);
    return t * t * (3 - 2 * t);
}

/* Linear albedo of a ground point: meadow in the valleys, dry grass higher up (with patches),
 * rock on the steeper slopes, a little field-scale variation. Only the look, not physics. */
static void ground_albedo(double x, double y, double z, double ny, double height, float out[3]) {
    static const double meadow[3] = {0.09, 0.20, 0.045}, dry[3] = {0.30, 0.27, 0.12}, rock[3] = {0.36, 0.33, 0.29};
    double h = cu_clamp(y / (height > 1 ? height : 1), 0, 1);
    double patches = vnoise(x / 700, z / 700, 11) * 0.6 + vnoise(x / 160, z / 160, 12) * 0.4;
    double a = smooth01(0.25, 0.85, h + 0.35 * (patches - 0.5)), b = smooth01(0.06, 0.18, 1 - ny);
    double var = 0.85 + 0.3 * vnoise(x / 90, z / 90, 13);
    for (int c = 0; c < 3; c++) {
        double m = meadow[c] + (dry[c] - meadow[c]) * a;
        out[c] = (float)((m + (rock[c] - m) * b) * var);
    }
}

/* The height field ends at its square; beyond it a skirt continues the ground to the far distance,
 * so the horizon is land, not the sky's below-horizon colour. It is one ring of quads from a
 * copy of the border vertices out to CU_SKIRT_M, where the ground is flat at the border's mean
 * height; the whole ring has the border's mean albedo and an upward normal (the border's own
 * colours and normals, carried out to 60 km, fanned into radial stripes). The inner copy sits CU_SKIRT_TUCK_M below the border: the renderer draws border
 * chunks at coarser strides than the full-resolution border, and its chunk skirts (hanging
 * below each chunk edge) then cover the step instead of letting the sky show through T-junction
 * cracks. Vertex (ix, iz) of the terrain mesh is ix + n·iz. */
#define CU_SKIRT_M 60000.0
#define CU_SKIRT_TUCK_M 40.0

static cu_status add_skirt(const cu_heightfield *hf, const cu_terrain_mesh *m, double height, float **pos,
                           float **nrm, float **col, uint32_t **idx, int *nv, int *ni) {
    int n = hf->n, per = 4 * (n - 1);
    if (m->vertex_count != n * n) return CU_EXIT_IO;
    *nv = m->vertex_count + 2 * per;
    *ni = m->index_count + per * 6;
    *pos = malloc((size_t)*nv * 3 * sizeof(float));
    *col = malloc((size_t)*nv * 3 * sizeof(float));
    *nrm = malloc((size_t)*nv * 3 * sizeof(float));
    *idx = malloc((size_t)*ni * sizeof(uint32_t));
    uint32_t *ring = malloc((size_t)per * sizeof(uint32_t));
    if (!*pos || !*nrm || !*idx || !*col || !ring) {
        free(*pos); free(*nrm); free(*idx); free(*col); free(ring);
        return CU_EXIT_IO;
    }
    memcpy(*pos, m->positions, (size_t)m->vertex_count * 3 * sizeof(float));
    memcpy(*nrm, m->normals, (size_t)m->vertex_count * 3 * sizeof(float));
    memcpy(*idx, m->indices, (size_t)m->index_count * sizeof(uint32_t));
    for (int i = 0; i < m->vertex_count; i++) {
        const float *p = *pos + 3 * (size_t)i;
        ground_albedo(p[0], p[1], p[2], (*nrm)[3 * (size_t)i + 1], height, *col + 3 * (size_t)i);
    }
    /* the border, counter-clockwise seen from above: bottom row, right column, top row, left column */
    int k = 0;
    for (int i = 0; i < n - 1; i++) ring[k++] = (uint32_t)i;
    for (int i = 0; i < n - 1; i++) ring[k++] = (uint32_t)((n - 1) + n * i);
    for (int i = n - 1; i > 0; i--) ring[k++] = (uint32_t)(i + n * (n - 1));
    for (int i = n - 1; i > 0; i--) ring[k++] = (uint32_t)(n * i);
    double mean_y = 0, mean_c[3] = {0, 0, 0};
    for (int i = 0; i < per; i++) {
        mean_y += m->positions[3 * (size_t)ring[i] + 1];
        for (int c = 0; c < 3; c++) mean_c[c] += (*col)[3 * (size_t)ring[i] + (size_t)c];
    }
    mean_y /= per;
    double scale = (CU_SKIRT_M + hf->size * 0.5) / (hf->size * 0.5);
    uint32_t in0 = (uint32_t)m->vertex_count, out0 = (uint32_t)(m->vertex_count + per);
    for (int i = 0; i < per; i++) {
        const float *b = m->positions + 3 * (size_t)ring[i];
        float *pi = *pos + 3 * (size_t)(in0 + (uint32_t)i), *po = *pos + 3 * (size_t)(out0 + (uint32_t)i);
        pi[0] = b[0];
        pi[1] = (float)(b[1] - CU_SKIRT_TUCK_M);
        pi[2] = b[2];
        po[0] = (float)(b[0] * scale);
        po[1] = (float)mean_y;
        po[2] = (float)(b[2] * scale);
        for (uint32_t v = in0 + (uint32_t)i; v <= out0 + (uint32_t)i; v += (uint32_t)per) {
            float *q = *nrm + 3 * (size_t)v, *qc = *col + 3 * (size_t)v;
            q[0] = 0; q[1] = 1; q[2] = 0;
            for (int c = 0; c < 3; c++) qc[c] = (float)(mean_c[c] / per);
        }
    }
    uint32_t *t = *idx + m->index_count;
    for (int i = 0; i < per; i++) {
        uint32_t j = (uint32_t)((i + 1) % per);
        uint32_t b0 = in0 + (uint32_t)i, b1 = in0 + j, o0 = out0 + (uint32_t)i, o1 = out0 + j;
        *t++ = b0; *t++ = o0; *t++ = b1;
        *t++ = b1; *t++ = o0; *t++ = o1;
    }
    free(ring);
    return 0;
}

cu_status cu_gfx_scene_make(cu_gfx_scene *gs, const cu_scene *s, const cu_cloud_source *clouds, cu_error *err) {
    memset(gs, 0, sizeof *gs);
    memcpy(gs->sun, s->sun.direction, sizeof gs->sun);
    memcpy(gs->irradiance, s->sun.irradiance, sizeof gs->irradiance);
    gs->ambient_split = s->sun.ambient_layout == CU_AMBIENT_SPLIT;
    memcpy(gs->ambient_scene, s->sun.ambient, sizeof gs->ambient_scene);
    cu_gfx_sky_params(cu_v3_from(s->sun.direction), &gs->sky);
    if (s->has_terrain) {
        double t0 = cu_wall_seconds();
        cu_status st = cu_terrain_generate(&s->terrain, &gs->hf, err);
        if (st) return st;
        double t1 = cu_wall_seconds();
        cu_terrain_mesh m;
        st = cu_terrain_build_mesh(&gs->hf, &m, err);
        if (st) {
            cu_heightfield_free(&gs->hf);
            return st;
        }
        gs->terrain_generate_s = t1 - t0;
        gs->terrain_mesh_s = cu_wall_seconds() - t1;
        float *pos = NULL, *nrm = NULL, *col = NULL;
        uint32_t *idx = NULL;
        int nv = 0, ni = 0;
        if (add_skirt(&gs->hf, &m, s->terrain.height, &pos, &nrm, &col, &idx, &nv, &ni) == 0) {
            gs->terrain = cu_gfx_mesh_make(&(cu_mesh_desc){.positions = pos, .normals = nrm, .colors = col,
                                                           .vertex_count = nv, .indices = idx, .index_count = ni,
                                                           .grid_n = gs->hf.n, .grid_index_count = m.index_count});
            free(pos); free(nrm); free(col); free(idx);
        } else { /* unexpected mesh layout: the field alone */
            gs->terrain = cu_gfx_mesh_make(&(cu_mesh_desc){.positions = m.positions, .normals = m.normals,
                                                           .vertex_count = m.vertex_count,
                                                           .indices = (const uint32_t *)m.indices,
                                                           .index_count = m.index_count});
        }
        cu_terrain_mesh_free(&m);
        if (!gs->terrain.id) {
            cu_heightfield_free(&gs->hf);
            cu_error_set(err, CU_EXIT_IO, "GFX: cannot make the terrain mesh");
            return CU_EXIT_IO;
        }
        gs->has_terrain = true;
        gs->terrain_height = s->terrain.height;
    }
    if (clouds) {
        gs->has_clouds = true;
        gs->clouds = *clouds;
    }
    const cu_cloud_source *src = cu_gfx_scene_clouds(gs);
    if (src && src->make) {
        cu_status st = src->make(src->ctx, s, &gs->clouds_user, err);
        if (st) {
            cu_gfx_scene_destroy(gs);
            return st;
        }
    }
    return 0;
}

bool cu_gfx_scene_set_sun(cu_gfx_scene *gs, const double direction[3], const double irradiance[3]) {
    bool changed = false;
    if (direction) {
        double n = sqrt(direction[0] * direction[0] + direction[1] * direction[1] + direction[2] * direction[2]);
        if (n > 0 && isfinite(n)) {
            double d[3] = {direction[0] / n, direction[1] / n, direction[2] / n};
            if (d[0] != gs->sun[0] || d[1] != gs->sun[1] || d[2] != gs->sun[2]) {
                memcpy(gs->sun, d, sizeof gs->sun);
                cu_gfx_sky_params(cu_v3_from(gs->sun), &gs->sky);
                changed = true;
            }
        }
    }
    if (irradiance)
        for (int c = 0; c < 3; c++) {
            double v = irradiance[c] >= 0 && isfinite(irradiance[c]) ? irradiance[c] : 0;
            if (v != gs->irradiance[c]) gs->irradiance[c] = v, changed = true;
        }
    return changed;
}

bool cu_gfx_scene_set_ambient(cu_gfx_scene *gs, const double sky[3], const double ground[3]) {
    if (!sky && !ground) {
        bool was = gs->ambient_set;
        gs->ambient_set = false;
        return was && gs->ambient_split;
    }
    bool changed = !gs->ambient_set;
    if (!gs->ambient_set) /* the one not given keeps what the frames showed */
        for (int c = 0; c < 3; c++) {
            gs->ambient_sky[c] = gs->irradiance[c] * gs->ambient_scene[0];
            gs->ambient_ground[c] = gs->irradiance[c] * gs->ambient_scene[1];
        }
    gs->ambient_set = true;
    for (int c = 0; c < 3; c++) {
        double a = sky ? (sky[c] >= 0 && isfinite(sky[c]) ? sky[c] : 0) : gs->ambient_sky[c];
        double b = ground ? (ground[c] >= 0 && isfinite(ground[c]) ? ground[c] : 0) : gs->ambient_ground[c];
        if (a != gs->ambient_sky[c] || b != gs->ambient_ground[c]) changed = true;
        gs->ambient_sky[c] = a;
        gs->ambient_ground[c] = b;
    }
    return changed && gs->ambient_split;
}

void cu_gfx_scene_destroy(cu_gfx_scene *gs) {
    const cu_cloud_source *src = cu_gfx_scene_clouds(gs);
    if (src && src->destroy && gs->clouds_user) src->destroy(gs->clouds_user);
    if (gs->has_terrain) {
        cu_gfx_mesh_destroy(gs->terrain);
        cu_heightfield_free(&gs->hf);
    }
    memset(gs, 0, sizeof *gs);
}

cu_frame_desc cu_gfx_scene_frame(const cu_gfx_scene *gs, const cu_view_desc *v) {
    cu_frame_desc f;
    memset(&f, 0, sizeof f);
    f.view = *v;
    memcpy(f.sun_direction, gs->sun, sizeof f.sun_direction);
    memcpy(f.sun_irradiance, gs->irradiance, sizeof f.sun_irradiance);
    f.sky = gs->sky;
    f.cloud_split = gs->ambient_split;
    for (int c = 0; c < 3 && gs->ambient_split; c++) {
        f.cloud_sky[c] = gs->ambient_set ? gs->ambient_sky[c] : gs->irradiance[c] * gs->ambient_scene[0];
        f.cloud_ground[c] = gs->ambient_set ? gs->ambient_ground[c] : gs->irradiance[c] * gs->ambient_scene[1];
    }
    f.terrain = gs->terrain;
    f.terrain_height = gs->terrain_height;
    cu_sky_desc sd = cu_sky_desc_resolve(NULL);
    f.exposure = sd.exposure / CU_SKY_PHYSICAL_SCALE; /* = CU_SKY_DISPLAY_EXPOSURE, see sky.h */
    const cu_cloud_source *src = cu_gfx_scene_clouds(gs); /* cloud shadows */
    if (src && src->shadow && gs->clouds_user && gs->has_terrain)
        src->shadow(gs->clouds_user, &f.shadow, f.shadow_origin, f.shadow_extent);
    return f;
}
