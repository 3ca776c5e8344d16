/* pick.c — click selection (docs/editor.md): a view ray against every cloud's ellipsoids, nearest hit.
 *
 * An ellipsoid's centre is relative to the cloud position in *object* space; the cloud's yaw
 * rotates object space about y (systems/cloud_bake/raycast.h: object +x goes to world +z at 90°),
 * so the ray is rotated into object space by −yaw and scaled by 1/radii: there the ellipsoid is
 * the unit sphere and the hit is a quadratic.
 */
#include <math.h>

#include "editor/editor.h"

static void to_object(const double w[3], double yaw_deg, double o[3]) {
    /* inverse of world = (x cos − z sin, y, x sin + z cos) */
    double r = yaw_deg * M_PI / 180.0, c = cos(r), s = sin(r);
    o[0] = w[0] * c + w[2] * s;
    o[1] = w[1];
    o[2] = -w[0] * s + w[2] * c;
}

double cu_edoc_ray_ellipsoid(const cu_cloud_desc *c, int k, const double o[3], const double dir[3]) {
    const cu_ellipsoid *e = &c->ellipsoids[k];
    double rel[3] = {o[0] - c->position[0], o[1] - c->position[1], o[2] - c->position[2]}, po[3], dv[3];
    to_object(rel, c->yaw, po);
    to_object(dir, c->yaw, dv);
    double p[3], q[3];
    for (int a = 0; a < 3; a++) {
        if (!(e->radii[a] > 0)) return -1;
        p[a] = (po[a] - e->center[a]) / e->radii[a];
        q[a] = dv[a] / e->radii[a];
    }
    double A = q[0] * q[0] + q[1] * q[1] + q[2] * q[2];
    double B = 2 * (p[0] * q[0] + p[1] * q[1] + p[2] * q[2]);
    double C = p[0] * p[0] + p[1] * p[1] + p[2] * p[2] - 1;
    if (!(A > 0)) return -1;
    double disc = B * B - 4 * A * C;
    if (disc < 0) return -1;
    double sq = sqrt(disc), t0 = (-B - sq) / (2 * A), t1 = (-B + sq) / (2 * A);
    if (t0 > 0) return t0;
    if (t1 > 0) return 0; /* the origin is inside: hit at once */
    return -1;
}

int cu_edoc_pick(const cu_edoc *d, const double o[3], const double dir[3], double *t_hit) {
    int best = -1;
    double bt = INFINITY;
    for (int i = 0; i < d->scene.cloud_count; i++) {
        const cu_cloud_desc *c = &d->scene.clouds[i];
        if (c->field) continue; /* a field's clouds are picked through their field's panel rows */
        for (int k = 0; k < c->ellipsoid_count; k++) {
            double t = cu_edoc_ray_ellipsoid(c, k, o, dir);
            if (t >= 0 && t < bt) {
                bt = t;
                best = i;
            }
        }
    }
    if (t_hit) *t_hit = best >= 0 ? bt : -1;
    return best;
}

double cu_ray_plane_y(const double o[3], const double dir[3], double h) {
    if (fabs(dir[1]) < 1e-12) return -1;
    double t = (h - o[1]) / dir[1];
    return t > 0 ? t : -1;
}
