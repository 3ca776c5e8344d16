/* scene_fields.c — cloud fields become clouds here, and only here (docs/scene.md "Cloud fields").
 *
 * A field scatters copies of a few template clouds over a rectangle of centres and a band of
 * heights. What an instance may vary is what keeps the bake shareable (docs/plan.md rule 5): its
 * horizontal position freely; its height only among `heights` shared levels per template (the
 * ring's elevation is part of the bake, docs/runtime_systems.md: each level is one more bake per
 * template); its yaw only in `yaws` steps of 360°/yaws (a rotated copy sees the sun from another
 * side: one more bake per step, unless the sun is at the zenith). `cumulus plan` lists the shares
 * that result.
 *
 * Placement is seeded (engine/core rng: integers only, the same on every machine) and sequential:
 * cloud i depends only on the draws before it, so raising `count` keeps the first clouds where
 * they were. Each cloud takes a template, a level and a yaw step, then up to PLACE_TRIES centres
 * until its footprint circle (the template's horizontal bounding radius) meets no earlier cloud's
 * (a grid of buckets keeps this linear); after the last try it keeps that centre. By coverage, the
 * field makes the fewest clouds whose footprint areas (cu_cloud_footprint_area) sum to at least
 * coverage × the area's surface.
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "core/rng.h"
#include "scene/scene.h"

#define PLACE_TRIES 16
#define FOOTPRINT_SAMPLES 96 /* per side of the footprint's sampling grid */
#define GRID_MAX 512         /* buckets per side of the placement grid at most */

int cu_scene_authored_clouds(const cu_scene *s) {
    int n = 0;
    for (int i = 0; i < s->cloud_count; i++) n += s->clouds[i].field == 0;
    return n;
}

const cu_cloud_desc *cu_field_template_cloud(const cu_scene *s, const cu_cloud_field *f, int t) {
    if (t < 0) return NULL;
    if (t < f->template_count) {
        for (int i = 0; i < s->cloud_count; i++)
            if (s->clouds[i].field == 0 && strcmp(s->clouds[i].name, f->templates[t].cloud) == 0) return &s->clouds[i];
        return NULL;
    }
    t -= f->template_count;
    return t < f->cloud_count ? &f->clouds[t] : NULL;
}

static void xz_bounds(const cu_cloud_desc *c, double lo[2], double hi[2]) {
    lo[0] = lo[1] = INFINITY;
    hi[0] = hi[1] = -INFINITY;
    for (int k = 0; k < c->ellipsoid_count; k++) {
        const cu_ellipsoid *e = &c->ellipsoids[k];
        for (int a = 0; a < 2; a++) {
            int ax = a ? 2 : 0;
            if (e->center[ax] - e->radii[ax] < lo[a]) lo[a] = e->center[ax] - e->radii[ax];
            if (e->center[ax] + e->radii[ax] > hi[a]) hi[a] = e->center[ax] + e->radii[ax];
        }
    }
}

double cu_cloud_footprint_area(const cu_cloud_desc *c) {
    if (!c || c->ellipsoid_count < 1) return 0;
    double lo[2], hi[2];
    xz_bounds(c, lo, hi);
    double dx = (hi[0] - lo[0]) / FOOTPRINT_SAMPLES, dz = (hi[1] - lo[1]) / FOOTPRINT_SAMPLES;
    long inside = 0;
    for (int j = 0; j < FOOTPRINT_SAMPLES; j++)
        for (int i = 0; i < FOOTPRINT_SAMPLES; i++) {
            double x = lo[0] + (i + 0.5) * dx, z = lo[1] + (j + 0.5) * dz;
            for (int k = 0; k < c->ellipsoid_count; k++) {
                const cu_ellipsoid *e = &c->ellipsoids[k];
                double u = (x - e->center[0]) / e->radii[0], v = (z - e->center[2]) / e->radii[2];
                if (u * u + v * v <= 1) {
                    inside++;
                    break;
                }
            }
        }
    return (double)inside * dx * dz;
}

/* Radius about the centre that holds the footprint whatever the yaw. */
static double horizontal_radius(const cu_cloud_desc *c) {
    double r = 0;
    for (int k = 0; k < c->ellipsoid_count; k++) {
        const cu_ellipsoid *e = &c->ellipsoids[k];
        double q = hypot(e->center[0], e->center[2]) + fmax(e->radii[0], e->radii[2]);
        if (q > r) r = q;
    }
    return r;
}

__attribute__((format(printf, 4, 5))) static const char *fail(char *msg, size_t cap, const char *key, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(msg, cap, fmt, ap);
    va_end(ap);
    return key;
}

/* The bucket grid of placed centres (a linked list per bucket). */
typedef struct grid {
    int nx, nz, *head, *next;
    double x0, z0, cell;
    const double *cx, *cz, *r;
} grid;

static int bucket(const grid *g, double x, double z, int *bx, int *bz) {
    int i = (int)((x - g->x0) / g->cell), j = (int)((z - g->z0) / g->cell);
    if (i < 0) i = 0;
    if (i >= g->nx) i = g->nx - 1;
    if (j < 0) j = 0;
    if (j >= g->nz) j = g->nz - 1;
    *bx = i;
    *bz = j;
    return j * g->nx + i;
}

static bool overlaps(const grid *g, double x, double z, double r) {
    int bi, bj;
    bucket(g, x, z, &bi, &bj);
    /* cells are at least 2·rmax wide, so any circle that meets this one is in the 3 × 3 block */
    for (int j = bj - 1; j <= bj + 1; j++)
        for (int i = bi - 1; i <= bi + 1; i++) {
            if (i < 0 || j < 0 || i >= g->nx || j >= g->nz) continue;
            for (int q = g->head[j * g->nx + i]; q >= 0; q = g->next[q]) {
                double dx = g->cx[q] - x, dz = g->cz[q] - z;
                if (dx * dx + dz * dz < (g->r[q] + r) * (g->r[q] + r)) return true;
            }
        }
    return false;
}

/* Make the clouds of field k into out[0..*made) (deep copies of templates). */
static const char *expand_one(const cu_scene *s, int k, cu_cloud_desc **out, int *made, int *sub, long *ellipsoids,
                              char *msg, size_t cap) {
    const cu_cloud_field *f = &s->fields[k];
    *out = NULL;
    *made = 0;
    int T = f->template_count + f->cloud_count;
    if (T < 1) return fail(msg, cap, "", "field \"%s\" needs at least one template (\"templates\" or \"clouds\")", f->name);
    for (int t = 0; t < f->template_count; t++)
        if (!cu_field_template_cloud(s, f, t)) {
            *sub = t;
            return fail(msg, cap, "templates", "unknown template cloud \"%s\" (not a cloud of the scene)", f->templates[t].cloud);
        }
    for (int a = 0; a < 2; a++)
        if (!(f->area.min[a] < f->area.max[a]))
            return fail(msg, cap, "area", "empty area: max %s (%g) must be greater than min (%g)", a ? "z" : "x",
                        f->area.max[a], f->area.min[a]);
    if (!(f->altitude[0] <= f->altitude[1]))
        return fail(msg, cap, "altitude", "altitude [%g, %g]: the first (lowest) must not exceed the second", f->altitude[0],
                    f->altitude[1]);
    if (f->count > 0 && f->coverage > 0) return fail(msg, cap, "coverage", "give count or coverage, not both");
    if (f->count == 0 && !(f->coverage > 0))
        return fail(msg, cap, "", "field \"%s\" needs count > 0 or coverage in (0, 1]", f->name);

    double fp[CU_FIELD_MAX_TEMPLATES * 2], rh[CU_FIELD_MAX_TEMPLATES * 2], rmax = 1;
    for (int t = 0; t < T; t++) {
        const cu_cloud_desc *c = cu_field_template_cloud(s, f, t);
        fp[t] = cu_cloud_footprint_area(c);
        rh[t] = horizontal_radius(c);
        if (rh[t] > rmax) rmax = rh[t];
    }
    double w = f->area.max[0] - f->area.min[0], d = f->area.max[1] - f->area.min[1];
    double target = f->coverage * w * d;
    int cap_n = f->count > 0 ? f->count : CU_FIELD_MAX_CLOUDS;

    grid g = {0};
    g.cell = 2 * rmax;
    if (w / g.cell > GRID_MAX) g.cell = w / GRID_MAX;
    if (d / g.cell > GRID_MAX) g.cell = d / GRID_MAX;
    g.nx = (int)ceil(w / g.cell);
    g.nz = (int)ceil(d / g.cell);
    if (g.nx < 1) g.nx = 1;
    if (g.nz < 1) g.nz = 1;
    g.x0 = f->area.min[0];
    g.z0 = f->area.min[1];
    g.head = malloc(sizeof *g.head * (size_t)g.nx * (size_t)g.nz);
    g.next = malloc(sizeof *g.next * (size_t)cap_n);
    double *cx = malloc(sizeof *cx * (size_t)cap_n), *cz = malloc(sizeof *cz * (size_t)cap_n);
    double *r = malloc(sizeof *r * (size_t)cap_n);
    cu_cloud_desc *v = calloc((size_t)cap_n, sizeof *v);
    const char *bad = NULL;
    int n = 0;
    if (!g.head || !g.next || !cx || !cz || !r || !v) {
        bad = fail(msg, cap, "", "out of memory for the clouds of field \"%s\"", f->name);
        goto done;
    }
    g.cx = cx;
    g.cz = cz;
    g.r = r;
    for (int i = 0; i < g.nx * g.nz; i++) g.head[i] = -1;

    cu_rng rng = cu_rng_seed(f->seed, 0x6669656c64ull /* "field" */);
    double covered = 0;
    while (n < cap_n && (f->count > 0 || covered < target)) {
        int t = (int)(cu_rng_u32(&rng) % (uint32_t)T);
        int level = (int)(cu_rng_u32(&rng) % (uint32_t)f->heights);
        int step = (int)(cu_rng_u32(&rng) % (uint32_t)f->yaws);
        double x = 0, z = 0;
        for (int tr = 0; tr < PLACE_TRIES; tr++) {
            x = f->area.min[0] + cu_rng_f64(&rng) * w;
            z = f->area.min[1] + cu_rng_f64(&rng) * d;
            if (!overlaps(&g, x, z, rh[t])) break;
        }
        const cu_cloud_desc *tc = cu_field_template_cloud(s, f, t);
        *ellipsoids += tc->ellipsoid_count;
        if (*ellipsoids > CU_FIELD_MAX_ELLIPSOIDS) {
            bad = fail(msg, cap, f->count > 0 ? "count" : "coverage",
                       "the fields' clouds would hold more than %d ellipsoids in all (the limit)", CU_FIELD_MAX_ELLIPSOIDS);
            goto done;
        }
        cu_cloud_desc *c = &v[n];
        if (!cu_reflect_copy(&cu_type_cloud, c, tc)) {
            bad = fail(msg, cap, "", "out of memory for the clouds of field \"%s\"", f->name);
            goto done;
        }
        snprintf(c->name, sizeof c->name, "%.55s-%04d", f->name, n % 10000); /* n < CU_FIELD_MAX_CLOUDS */
        c->position[0] = x;
        c->position[2] = z;
        c->position[1] = f->heights == 1 ? 0.5 * (f->altitude[0] + f->altitude[1])
                                         : f->altitude[0] + (f->altitude[1] - f->altitude[0]) * level / (f->heights - 1);
        c->yaw = fmod(tc->yaw + step * (360.0 / f->yaws), 360.0);
        c->field = k + 1;
        cx[n] = x;
        cz[n] = z;
        r[n] = rh[t];
        int bi, bj, b = bucket(&g, x, z, &bi, &bj);
        g.next[n] = g.head[b];
        g.head[b] = n;
        covered += fp[t];
        n++;
    }
    if (f->count == 0 && covered < target)
        bad = fail(msg, cap, "coverage", "coverage %g needs more than %d clouds (the limit of one field)", f->coverage,
                   CU_FIELD_MAX_CLOUDS);
done:
    if (bad) {
        for (int i = 0; i < n; i++) cu_reflect_free(&cu_type_cloud, &v[i]);
        free(v);
        v = NULL;
        n = 0;
    }
    free(g.head);
    free(g.next);
    free(cx);
    free(cz);
    free(r);
    *out = v;
    *made = n;
    return bad;
}

const char *cu_scene_fields_expand(cu_scene *s, int *bad, int *sub, char *msg, size_t cap) {
    *bad = -1;
    *sub = -1;
    msg[0] = 0;
    /* drop what the fields made before; the file's clouds keep their order */
    int m = 0;
    for (int i = 0; i < s->cloud_count; i++) {
        if (s->clouds[i].field) cu_reflect_free(&cu_type_cloud, &s->clouds[i]);
        else s->clouds[m++] = s->clouds[i];
    }
    s->cloud_count = m;
    if (s->cloud_count == 0 && s->field_count == 0) {
        free(s->clouds);
        s->clouds = NULL;
    }
    for (int k = 0; k < s->field_count; k++) {
        for (int j = 0; j < k; j++)
            if (strcmp(s->fields[j].name, s->fields[k].name) == 0) {
                *bad = k;
                snprintf(msg, cap, "duplicate field name \"%s\" (also fields[%d])", s->fields[k].name, j);
                return "name";
            }
        size_t l = strlen(s->fields[k].name);
        for (int i = 0; i < m; i++) {
            const char *nm = s->clouds[i].name;
            if (strncmp(nm, s->fields[k].name, l) == 0 && nm[l] == '-' && strlen(nm) == l + 5) {
                *bad = k;
                snprintf(msg, cap, "field \"%s\" would name a cloud \"%s\", which the scene already has", s->fields[k].name, nm);
                return "name";
            }
        }
    }
    long ellipsoids = 0;
    for (int k = 0; k < s->field_count; k++) {
        cu_cloud_desc *v;
        int n;
        const char *key = expand_one(s, k, &v, &n, sub, &ellipsoids, msg, cap);
        if (key) {
            *bad = k;
            return key;
        }
        if (s->cloud_count + n > CU_MAX_CLOUDS) {
            for (int i = 0; i < n; i++) cu_reflect_free(&cu_type_cloud, &v[i]);
            free(v);
            *bad = k;
            snprintf(msg, cap, "the scene would hold more than %d clouds", CU_MAX_CLOUDS);
            return "count";
        }
        if (n) {
            cu_cloud_desc *grown = realloc(s->clouds, sizeof *grown * (size_t)(s->cloud_count + n));
            if (!grown) {
                for (int i = 0; i < n; i++) cu_reflect_free(&cu_type_cloud, &v[i]);
                free(v);
                *bad = k;
                snprintf(msg, cap, "out of memory for the clouds of field \"%s\"", s->fields[k].name);
                return "";
            }
            s->clouds = grown;
            memcpy(&s->clouds[s->cloud_count], v, sizeof *v * (size_t)n);
            s->cloud_count += n;
        }
        free(v);
    }
    return NULL;
}
