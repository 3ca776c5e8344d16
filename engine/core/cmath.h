/* cmath.h — small double-precision vector math used by every module (header only).
 * Right-handed, y up (docs/contract.md §1.1). Named cmath to avoid clashing with <math.h>. */
#ifndef CU_CMATH_H
#define CU_CMATH_H

#include <math.h>

#define CU_PI 3.14159265358979323846
#define CU_DEG (CU_PI / 180.0)

typedef struct cu_v3 { double x, y, z; } cu_v3;

static inline cu_v3 cu_v3_make(double x, double y, double z) { cu_v3 r = {x, y, z}; return r; }
static inline cu_v3 cu_v3_from(const double a[3]) { cu_v3 r = {a[0], a[1], a[2]}; return r; }
static inline cu_v3 cu_v3_add(cu_v3 a, cu_v3 b) { return cu_v3_make(a.x + b.x, a.y + b.y, a.z + b.z); }
static inline cu_v3 cu_v3_sub(cu_v3 a, cu_v3 b) { return cu_v3_make(a.x - b.x, a.y - b.y, a.z - b.z); }
static inline cu_v3 cu_v3_scale(cu_v3 a, double s) { return cu_v3_make(a.x * s, a.y * s, a.z * s); }
static inline cu_v3 cu_v3_mul(cu_v3 a, cu_v3 b) { return cu_v3_make(a.x * b.x, a.y * b.y, a.z * b.z); }
static inline double cu_v3_dot(cu_v3 a, cu_v3 b) { return a.x * b.x + a.y * b.y + a.z * b.z; }
static inline cu_v3 cu_v3_cross(cu_v3 a, cu_v3 b) {
    return cu_v3_make(a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x);
}
static inline double cu_v3_len(cu_v3 a) { return sqrt(cu_v3_dot(a, a)); }
/* Normalise; a zero vector stays zero (no NaN). */
static inline cu_v3 cu_v3_norm(cu_v3 a) {
    double l = cu_v3_len(a);
    return l > 0 ? cu_v3_scale(a, 1.0 / l) : cu_v3_make(0, 0, 0);
}
static inline double cu_clamp(double v, double lo, double hi) { return v < lo ? lo : (v > hi ? hi : v); }

/* A pinhole camera: eye, orthonormal basis (right, up, forward), vertical fov, aspect.
 * Pixel centres sit at half-integer positions (docs/contract.md §1.5): pixel (px, py) with row 0 on top maps to
 * the ray through ((px+0.5)/w*2-1, 1-(py+0.5)/h*2) on the image plane at distance 1. */
typedef struct cu_camera {
    cu_v3 eye, right, up, fwd;
    double tan_half_fov, aspect;
    int width, height;
} cu_camera;

static inline cu_camera cu_camera_look(cu_v3 eye, cu_v3 look, double fov_deg, int width, int height) {
    cu_camera c;
    c.eye = eye;
    c.fwd = cu_v3_norm(cu_v3_sub(look, eye));
    cu_v3 world_up = cu_v3_make(0, 1, 0);
    if (fabs(c.fwd.y) > 0.999999) world_up = cu_v3_make(0, 0, c.fwd.y > 0 ? 1 : -1); /* looking straight up: image up = +z */
    c.right = cu_v3_norm(cu_v3_cross(c.fwd, world_up));
    c.up = cu_v3_cross(c.right, c.fwd);
    c.tan_half_fov = tan(0.5 * fov_deg * CU_DEG);
    c.width = width;
    c.height = height;
    c.aspect = (double)width / (double)height;
    return c;
}

/* Unit direction of the ray through image position (sx, sy) in pixels (row 0 on top). */
static inline cu_v3 cu_camera_ray(const cu_camera *c, double sx, double sy) {
    double u = (sx / c->width * 2.0 - 1.0) * c->tan_half_fov * c->aspect;
    double v = (1.0 - sy / c->height * 2.0) * c->tan_half_fov;
    return cu_v3_norm(cu_v3_add(c->fwd, cu_v3_add(cu_v3_scale(c->right, u), cu_v3_scale(c->up, v))));
}

#endif
