/* blend.c — view selection, triple-layer blend, under layer and billboard adjustment
 * (paper §6.2 "Billboard Adjustment", §6.3 "Texture Exchange and Blending", docs/contract.md §5).
 *
 * Why a pure function on a plain struct: the same numbers drive the GL renderer, the CPU
 * billboard renderer, `cumulus inspect` and the tests, so they cannot disagree. The per-frame
 * cost matters (10^4–10^5 clouds): per cloud it is two atan2 (φ and the centre's elevation),
 * two sqrt and three divisions; the tilt's cos/sin come from the geometry, the view direction's
 * elevation is shared by the batch and the calibrated mode's ring elevation can be cached in the
 * input (bake_elevation). The formulas are in blend.h and docs/runtime.md.
 */
#include "cloud_blend/blend.h"

#include <math.h>
#include <string.h>

#define RAD2DEG (180.0 / CU_PI)

static double finite_or_zero(double v) { return isfinite(v) ? v : 0.0; }

static cu_v3 finite_v3(cu_v3 v) {
    return cu_v3_make(finite_or_zero(v.x), finite_or_zero(v.y), finite_or_zero(v.z));
}

static __attribute__((noinline, cold)) double wrap_far(double deg) { return fmod(deg, 360.0); }

/* Wrap degrees into [0, 360); a value that rounds to 360 becomes 0. The common range
 * [−360, 720) is done without fmod (it is on the per-cloud path). */
static inline double wrap360(double deg) {
    double w = deg;
    if (w < -360.0 || w >= 720.0) w = wrap_far(w);
    if (w < 0) w += 360.0;
    if (w >= 360.0) w -= 360.0;
    if (w >= 360.0 || w < 0) w = 0.0;
    return w;
}

static int mod_n(int i, int n) {
    int m = i % n;
    return m < 0 ? m + n : m;
}

/* Elevation of a view direction above the xz-plane, clamped to [0°, 90°] (paper Eq. 4). */
static double view_elevation(cu_v3 v) {
    v = finite_v3(v);
    double l = cu_v3_len(v);
    if (!(l > 0) || !isfinite(l)) return 0.0;
    double e = asin(cu_clamp(v.y / l, -1.0, 1.0)) * RAD2DEG;
    return cu_clamp(e, 0.0, 90.0);
}

/* Everything but the view-direction elevation, which the batch computes once. */
static void compute_one(const cu_blend_input *in, double e_view, cu_blend_result *o) {
    memset(o, 0, sizeof *o);
    const cu_v3 eye = finite_v3(in->eye), c = finite_v3(in->center);
    const int n = in->views == 0 ? CU_BLEND_DEFAULT_VIEWS : (in->views < 0 ? 1 : in->views);
    const double radius = in->radius > 0 && isfinite(in->radius) ? in->radius : 0.0;

    /* Polar coordinates about the centre (ground plane). */
    const double dx = eye.x - c.x, dz = eye.z - c.z, dy = c.y - eye.y; /* dy > 0: centre above */
    const double r = sqrt(dx * dx + dz * dz);
    double phi = 0.0, cphi = 1.0, sphi = 0.0;
    if (r > 0 && isfinite(r)) {
        phi = wrap360(atan2(dz, dx) * RAD2DEG);
        const double inv_r = 1.0 / r;
        cphi = dx * inv_r;
        sphi = dz * inv_r;
    }
    o->phi = phi;
    o->r = isfinite(r) ? r : 0.0;

    /* View selection in the ring frame. */
    const double d = 360.0 / n, inv_d = n * (1.0 / 360.0);
    const double pr = wrap360(phi - finite_or_zero(in->ring_phi0));
    double k = floor(pr * inv_d + 0.5);
    double a = pr - k * d;
    if (a <= -0.5 * d) a += d, k -= 1;
    if (a > 0.5 * d) a -= d, k += 1;
    const int i0 = mod_n((int)k, n); /* 0 <= k <= n here */
    const int s = a >= 0 ? 1 : -1;
    const double t = cu_clamp(fabs(a) * inv_d, 0.0, 0.5);
    double w0 = 1.0 - t, w1, w2;
    if (in->blend == CU_BLEND_LINEAR) {
        w1 = t;
        w2 = 0.0;
    } else {
        w1 = (1.0 - w0) * (0.5 + t);
        w2 = 1.0 - w0 - w1;
        if (w2 < 0) w2 = 0; /* rounding at t = 1/2 */
    }
    o->a = a;

    /* Elevation of the centre seen from the eye: the tilt, and e in calibrated mode. */
    double elev = atan2(dy, o->r) * RAD2DEG; /* [−90°, 90°]; r = 0 gives ±90° (or 0 if dy = 0) */
    double ob;
    if (in->under == CU_UNDER_CALIBRATED) {
        double eb = in->bake_elevation > 0 && isfinite(in->bake_elevation)
                        ? cu_clamp(in->bake_elevation, 0.0, CU_BLEND_MAX_BAKE_ELEVATION)
                        : cu_blend_bake_elevation(c.y, in->ring_eye_y, in->view_distance);
        o->e = elev;
        ob = cu_clamp((elev - eb) / (90.0 - eb), 0.0, 1.0);
    } else {
        o->e = e_view;
        ob = e_view / 90.0;
    }
    o->under_weight = ob;

    int v[3] = {i0, mod_n(i0 + s, n), mod_n(i0 - s, n)};
    double w[3] = {(1.0 - ob) * w0, (1.0 - ob) * w1, (1.0 - ob) * w2};
    /* Merge coinciding indices into the first slot that holds them. */
    if (v[1] == v[0]) w[0] += w[1], w[1] = 0;
    if (v[2] == v[0]) w[0] += w[2], w[2] = 0;
    else if (v[2] == v[1]) w[1] += w[2], w[2] = 0;
    for (int j = 0; j < 3; j++) o->view[j] = v[j], o->weight[j] = w[j];

    /* Billboard adjustment. */
    const double tilt = cu_clamp(elev, 0.0, 90.0);
    const double dist = sqrt(o->r * o->r + dy * dy);
    /* cos/sin of the tilt straight from the geometry (no trig on the per-cloud path). */
    double ct = 1.0, st = 0.0;
    if (dy > 0 && dist > 0 && isfinite(dist)) {
        const double inv = 1.0 / dist;
        ct = o->r * inv, st = dy * inv;
    }
    o->yaw = phi;
    o->tilt = tilt;
    o->half_size = radius;
    o->normal = cu_v3_make(cphi * ct, -st, sphi * ct);
    o->right = cu_v3_make(sphi, 0.0, -cphi);
    o->up = cu_v3_cross(o->right, cu_v3_scale(o->normal, -1.0));
    o->distance = isfinite(dist) ? dist : 0.0;
    o->inside = o->distance < radius;
}

void cu_blend_compute(const cu_blend_input *in, cu_blend_result *out) {
    compute_one(in, view_elevation(in->view_dir), out);
}

double cu_blend_view_elevation(cu_v3 view_dir) { return view_elevation(view_dir); }

double cu_blend_bake_elevation(double center_y, double ring_eye_y, double view_distance) {
    double vd = view_distance > 0 && isfinite(view_distance) ? view_distance : CU_BLEND_DEFAULT_VIEW_DISTANCE;
    double eb = atan2(finite_or_zero(center_y) - finite_or_zero(ring_eye_y), vd) * RAD2DEG;
    return cu_clamp(eb, 0.0, CU_BLEND_MAX_BAKE_ELEVATION);
}

void cu_blend_compute_with_elevation(const cu_blend_input *in, double view_elevation_deg, cu_blend_result *out) {
    double e = isfinite(view_elevation_deg) ? cu_clamp(view_elevation_deg, 0.0, 90.0) : 0.0;
    compute_one(in, e, out);
}

void cu_blend_compute_batch(const cu_blend_input *in, int count, cu_blend_result *out) {
    if (count <= 0) return;
    /* The view direction is usually the camera's for every cloud: compute its elevation once. */
    cu_v3 last = in[0].view_dir;
    double e = view_elevation(last);
    for (int i = 0; i < count; i++) {
        if (memcmp(&in[i].view_dir, &last, sizeof last) != 0) {
            last = in[i].view_dir;
            e = view_elevation(last);
        }
        compute_one(&in[i], e, &out[i]);
    }
}
