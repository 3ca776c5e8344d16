/* blend.h — view selection, the triple-layer blend, the under layer and the billboard
 * adjustment at run time (paper §6.2–6.3, docs/contract.md §5).
 *
 * A pure function of one observer and one cloud: cu_blend_compute fills a plain result that the
 * renderer (gfx), the CPU billboard renderer and `cumulus inspect` all read. No GL, no world.
 * Every formula, the continuity bound and the edge cases are written out in docs/runtime.md;
 * the short version:
 *
 * Polar coordinates (world, degrees): δ = eye − centre in the xz-plane, r = |δ|,
 *   φ = atan2(δz, δx) in [0°, 360°), and φ := 0 when r = 0 (observer exactly below/above).
 * Ring frame: φr = φ − ring_phi0 wrapped into [0°, 360°) (ring_phi0 = world φ of view 0).
 * View selection: d = 360°/n, k = round(φr/d), a = φr − k·d wrapped into (−d/2, d/2]
 *   (a = −d/2 becomes +d/2 with k − 1), i0 = k mod n, s = +1 if a >= 0 else −1, t = |a|/d.
 *   Front i0, near (i0 + s) mod n, far (i0 − s) mod n.
 * Paper blend:  O0 = 1 − t,  O1 = (1 − O0)(1/2 + t) = t/2 + t²,  O2 = 1 − O0 − O1 = t/2 − t².
 * Linear blend: O0 = 1 − t,  O1 = t,  O2 = 0 (the two nearest views).
 * Under layer:  paper:      e = elevation of the view direction, asin(v̂.y), clamped to
 *                           [0°, 90°]; OB = e/90°.
 *               calibrated: e = elevation of the centre seen from the eye,
 *                           atan2(centre.y − eye.y, r), eb = atan2(centre.y − ring_eye_y,
 *                           view_distance) clamped to [0°, 89.9°] (the ring's own elevation;
 *                           in->bake_elevation caches it when > 0);
 *                           OB = clamp((e − eb)/(90° − eb), 0, 1).
 * Final: weight[j] = (1 − OB)·O_j, under_weight = OB; they sum to 1 (within 1e-12 here).
 * Coinciding indices (n = 1: all three; n = 2: near = far) are merged by summing their weights
 *   into the first slot with that index (front, then near); the later slot keeps the same index
 *   with weight 0. So each distinct view's weight is the sum over slots of that index.
 * Billboard (§6.2): yaw = φ (world; the angle from +x to the centre→observer vector about +y).
 *   tilt = elevation of the cloud centre seen from the eye, clamped to [0°, 90°]: the angle
 *   between the yawed (horizontal) quad normal and the line of sight observer→centre; with it the
 *   quad normal points exactly at the observer whenever the eye is at or below the centre, so the
 *   quad is never seen edge-on from below (r = 0: tilt = 90°, the quad is horizontal). "View
 *   direction" for the tilt is the line of sight to the centre, not the camera's forward vector
 *   (which would make the quad swing as the camera turns and go edge-on when one looks past it).
 *   Quad frame (world, unit): normal = (cos φ cos τ, −sin τ, sin φ cos τ) toward the observer,
 *   right = (sin φ, 0, −cos φ), up = right × (−normal) — the same right/up as cu_camera_look
 *   gives a camera at the observer looking at the centre, i.e. as the ring views were baked.
 *   half_size = the cloud's bounding radius (the projection plane's half side, docs/contract.md §4.1).
 *   The under view was baked with image right = +x, up = +z; to keep it world-fixed on the quad,
 *   sample it at (u, v) = (uq·sin φ + vq·cos φ, −uq·cos φ + vq·sin φ) for quad coordinates
 *   (uq, vq) along (right, up) (exact when τ = 90°).
 * Inputs that are not finite are replaced by 0 (a zero view direction counts as horizontal), so
 *   every output is finite for every input.
 */
#ifndef CU_BLEND_H
#define CU_BLEND_H

#include <stdbool.h>

#include "core/cmath.h"
#include "scene/scene.h"

#define CU_BLEND_DEFAULT_VIEWS 32
#define CU_BLEND_DEFAULT_VIEW_DISTANCE 3000.0
#define CU_BLEND_MAX_BAKE_ELEVATION 89.9

/* One observer and one cloud. Zero means default where a default is named. */
typedef struct cu_blend_input {
    cu_v3 eye;            /* observer position, world */
    cu_v3 view_dir;       /* observer's view direction (camera forward; need not be unit) */
    cu_v3 center;         /* cloud centre, world (the cloud's position, docs/contract.md §2.3) */
    double radius;        /* bounding-sphere radius about the centre, metres (half_size) */
    int views;            /* ring views n; 0 = 32; < 0 counts as 1 */
    int blend;            /* cu_blend_mode: CU_BLEND_PAPER (0) or CU_BLEND_LINEAR */
    int under;            /* cu_under_mode: CU_UNDER_PAPER (0) or CU_UNDER_CALIBRATED */
    double view_distance; /* ring radius used by the bake; 0 = 3000 (calibrated mode only) */
    double ring_eye_y;    /* height of the ring observers (calibrated mode only), default 0 */
    double ring_phi0;     /* world φ of ring view 0 in degrees, default 0 (the bake's ring is
                             in world orientation; a ring baked in a rotated frame sets it) */
    double bake_elevation; /* cache of eb in degrees (cu_blend_bake_elevation), so a per-frame
                              loop skips one atan2 per cloud; 0 = compute it here */
} cu_blend_input;

/* What the systems decided for one cloud. Angles in degrees. */
typedef struct cu_blend_result {
    double phi;           /* world φ of the observer about the centre, [0, 360) */
    double r;             /* ground distance, metres */
    double a;             /* angular offset from the front view, (−d/2, d/2] */
    double e;             /* the elevation that set under_weight (mode-dependent, see above) */
    int view[3];          /* front, near, far view indices in [0, n) */
    double weight[3];     /* their weights, (1 − OB) included */
    double under_weight;  /* OB */
    double yaw, tilt;     /* billboard angles */
    double half_size;     /* billboard half side, metres */
    cu_v3 normal, right, up; /* quad frame (unit), see above */
    double distance;      /* |eye − centre| */
    bool inside;          /* the eye is inside the bounding sphere */
} cu_blend_result;

/* The pure function of docs/contract.md §5 for one cloud. */
void cu_blend_compute(const cu_blend_input *in, cu_blend_result *out);
/* The same for `count` clouds (in[i] → out[i]); what the per-frame system runs. */
void cu_blend_compute_batch(const cu_blend_input *in, int count, cu_blend_result *out);
/* The two halves of cu_blend_compute, for loops that share one observer: the elevation of a
 * view direction in degrees, clamped to [0°, 90°] (0 for a zero or non-finite vector), and the
 * computation given it (in->view_dir is then ignored). */
double cu_blend_view_elevation(cu_v3 view_dir);
/* eb of the calibrated mode: atan2(center_y − ring_eye_y, view_distance) in degrees, clamped to
 * [0°, 89.9°] (view_distance <= 0 or not finite: 3000). */
double cu_blend_bake_elevation(double center_y, double ring_eye_y, double view_distance);
void cu_blend_compute_with_elevation(const cu_blend_input *in, double view_elevation_deg, cu_blend_result *out);

/* The input for cloud i of a scene seen from eye looking at look: centre, bounding radius
 * (cu_cloud_bounding_radius), the cloud's bake settings (views, view_distance), the scene's
 * runtime modes; ring_phi0 = 0 and ring_eye_y = 0, since the bake (cloud_bake/bake.h) puts
 * ring observer i at world φ_i = i·360°/n on the ground y = 0 and applies the cloud's yaw inside
 * the images. Defined in blend_scene.c. */
cu_blend_input cu_blend_input_for_cloud(const cu_scene *s, int i, cu_v3 eye, cu_v3 look);

#endif
