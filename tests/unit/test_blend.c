/* test_blend.c — view selection, triple-layer blend, under layer, billboard adjustment (docs/contract.md §5).
 *
 * Expected values are computed here independently of blend.c: φ from acos instead of atan2,
 * the front view by searching all n views for the one whose validity range holds φ, weights
 * accumulated per view (so coinciding neighbours merge by construction), elevations from asin /
 * atan2 the other way round. Nothing is pinned.
 */
#include <cjson/cJSON.h>
#include <stdlib.h>
#include <string.h>
#include <sys/wait.h>

#include "cloud_bake/bake.h"
#include "cloud_blend/blend.h"
#include "cloud_blend/blend_system.h"
#include "core/rng.h"
#include "tests/test.h"

static double urand(cu_rng *r, double lo, double hi) { return lo + (hi - lo) * cu_rng_f64(r); }

/* Wrap into (−180, 180]. */
static double wrap180(double x) {
    x = fmod(x, 360.0);
    if (x <= -180.0) x += 360.0;
    if (x > 180.0) x -= 360.0;
    return x;
}

typedef struct expect {
    double phi, r, t, ob, tilt;
    int front, near, far;
    double *w; /* n per-view weights */
} expect;

static void expected(const cu_blend_input *in, int n, expect *x) {
    double dx = in->eye.x - in->center.x, dz = in->eye.z - in->center.z;
    double r = sqrt(dx * dx + dz * dz);
    double phi = 0;
    if (r > 0) {
        phi = acos(fmax(-1.0, fmin(1.0, dx / r))) * 180.0 / CU_PI;
        if (dz < 0) phi = 360.0 - phi;
        if (phi >= 360.0) phi = 0;
    }
    x->phi = phi;
    x->r = r;
    double d = 360.0 / n, pr = phi - in->ring_phi0;
    int front = -1;
    double a = 0;
    for (int k = 0; k < n; k++) {
        double dk = wrap180(pr - k * d);
        if (n == 1) dk = wrap180(pr); /* one view: its range is everything, (−180, 180] */
        if (dk > -0.5 * d && dk <= 0.5 * d) {
            front = k;
            a = dk;
            break;
        }
    }
    if (front < 0) { /* rounding right at a border: take the nearest */
        double best = 1e9;
        for (int k = 0; k < n; k++) {
            double dk = wrap180(pr - k * d);
            if (fabs(dk) < best) best = fabs(dk), front = k, a = dk;
        }
    }
    int s = a >= 0 ? 1 : -1;
    x->front = front;
    x->near = ((front + s) % n + n) % n;
    x->far = ((front - s) % n + n) % n;
    double t = fabs(a) / d;
    x->t = t;
    double o0 = 1 - t, o1, o2;
    if (in->blend == CU_BLEND_LINEAR) o1 = t, o2 = 0;
    else o1 = t * (0.5 + t), o2 = t * (0.5 - t);
    double dy = in->center.y - in->eye.y;
    double dist = sqrt(r * r + dy * dy);
    double elev_c = dist > 0 ? asin(dy / dist) * 180.0 / CU_PI : 0.0;
    if (in->under == CU_UNDER_CALIBRATED) {
        double vd = in->view_distance > 0 ? in->view_distance : 3000.0;
        double hb = in->center.y - in->ring_eye_y;
        double eb = acos(vd / sqrt(vd * vd + hb * hb)) * 180.0 / CU_PI * (hb < 0 ? -1 : 1);
        if (eb < 0) eb = 0;
        if (eb > 89.9) eb = 89.9;
        double ob = (elev_c - eb) / (90.0 - eb);
        x->ob = ob < 0 ? 0 : (ob > 1 ? 1 : ob);
    } else {
        double h = sqrt(in->view_dir.x * in->view_dir.x + in->view_dir.z * in->view_dir.z);
        double e = (h > 0 || in->view_dir.y != 0) ? atan2(in->view_dir.y, h) * 180.0 / CU_PI : 0.0;
        x->ob = (e < 0 ? 0 : (e > 90 ? 90 : e)) / 90.0;
    }
    x->tilt = elev_c < 0 ? 0 : elev_c;
    for (int k = 0; k < n; k++) x->w[k] = 0;
    x->w[x->front] += (1 - x->ob) * o0;
    x->w[x->near] += (1 - x->ob) * o1;
    x->w[x->far] += (1 - x->ob) * o2;
}

static int views_of(const cu_blend_input *in) { return in->views == 0 ? 32 : (in->views < 0 ? 1 : in->views); }

static double slot_sum(const cu_blend_result *o) { return o->weight[0] + o->weight[1] + o->weight[2] + o->under_weight; }

TEST(blend, matches_spec_formulas_at_random_observers) {
    static const int NS[] = {1, 2, 3, 4, 5, 7, 8, 12, 32, 0, 64, 1024};
    cu_rng r = cu_rng_seed(2024, 6);
    double *got = calloc(1024, sizeof(double)), *want = calloc(1024, sizeof(double));
    int fails = 0;
    double worst_w = 0, worst_sum = 0;
    for (int it = 0; it < 10000; it++) {
        cu_blend_input in = {0};
        in.center = cu_v3_make(urand(&r, -5000, 5000), urand(&r, 500, 3000), urand(&r, -5000, 5000));
        in.eye = cu_v3_make(urand(&r, -20000, 20000), urand(&r, 0, 4000), urand(&r, -20000, 20000));
        in.view_dir = cu_v3_make(urand(&r, -1, 1), urand(&r, -1, 1), urand(&r, -1, 1));
        in.views = NS[cu_rng_u32(&r) % 12];
        in.blend = (int)(cu_rng_u32(&r) % 2);
        in.under = (int)(cu_rng_u32(&r) % 2);
        in.view_distance = (it % 3) ? urand(&r, 500, 6000) : 0;
        in.ring_eye_y = (it % 5) ? 0 : urand(&r, 0, 300);
        in.ring_phi0 = (it % 4) ? 0 : urand(&r, -360, 360);
        in.radius = urand(&r, 100, 800);
        int n = views_of(&in);
        expect x = {.w = want};
        expected(&in, n, &x);
        cu_blend_result o;
        cu_blend_compute(&in, &o);
        memset(got, 0, sizeof(double) * (size_t)n);
        for (int j = 0; j < 3; j++) {
            if (o.view[j] < 0 || o.view[j] >= n) {
                fails++;
                continue;
            }
            got[o.view[j]] += o.weight[j];
        }
        for (int k = 0; k < n; k++) worst_w = fmax(worst_w, fabs(got[k] - want[k]));
        worst_sum = fmax(worst_sum, fabs(slot_sum(&o) - 1));
        if (fabs(o.phi - x.phi) > 1e-9 && fabs(fabs(o.phi - x.phi) - 360) > 1e-9) fails++;
        if (fabs(o.r - x.r) > 1e-9 * (1 + x.r)) fails++;
        if (fabs(fabs(o.a) / (360.0 / n) - x.t) > 1e-9) fails++;
        if (fabs(o.under_weight - x.ob) > 1e-9) fails++;
        if (fabs(o.tilt - x.tilt) > 1e-9 || fabs(o.yaw - o.phi) > 0) fails++;
        if (fabs(x.t - 0.5) > 1e-9 && (o.view[0] != x.front || (x.t > 1e-9 && n > 2 && (o.view[1] != x.near || o.view[2] != x.far))))
            fails++;
        /* The quad faces the observer whenever the eye is at or below the centre. */
        cu_v3 to_eye = cu_v3_norm(cu_v3_sub(in.eye, in.center));
        if (in.eye.y <= in.center.y && fabs(cu_v3_dot(o.normal, to_eye) - 1) > 1e-9) fails++;
        if (fabs(cu_v3_dot(o.right, o.normal)) > 1e-12 || fabs(cu_v3_len(o.up) - 1) > 1e-12 || o.up.y < -1e-12) fails++;
        if (o.half_size != in.radius) fails++;
    }
    CHECK_EQ_INT(fails, 0);
    CHECK_MSG(worst_w < 1e-9, "largest per-view weight error %.3g", worst_w);
    CHECK_MSG(worst_sum < 1e-6, "largest |sum - 1| %.3g", worst_sum);
    free(got);
    free(want);
}

/* Largest change of any view's weight between φ and φ + 0.01° over the full circle. */
static double max_step_change(int n, int mode, double *where) {
    double worst = 0;
    cu_blend_result prev = {0}, cur; /* prev is read from the second step on */
    const double R = 3000;
    for (int j = 0; j <= 36000; j++) {
        double p = (j % 36000) * 0.01 * CU_PI / 180.0;
        cu_blend_input in = {0};
        in.center = cu_v3_make(0, 1500, 0);
        in.eye = cu_v3_make(R * cos(p), 0, R * sin(p));
        in.view_dir = cu_v3_make(-cos(p), 0, -sin(p)); /* horizontal: OB = 0, the worst case */
        in.views = n;
        in.blend = mode;
        cu_blend_compute(&in, &cur);
        if (j > 0) {
            /* Compare the union of the views either result names. */
            int ids[6];
            for (int s = 0; s < 3; s++) ids[s] = prev.view[s], ids[3 + s] = cur.view[s];
            for (int q = 0; q < 6; q++) {
                double wa = 0, wb = 0;
                for (int s = 0; s < 3; s++) {
                    if (prev.view[s] == ids[q]) wa += prev.weight[s];
                    if (cur.view[s] == ids[q]) wb += cur.weight[s];
                }
                if (fabs(wa - wb) > worst) worst = fabs(wa - wb), *where = j * 0.01;
            }
        }
        prev = cur;
    }
    return worst;
}

TEST(blend, weight_change_per_hundredth_degree_is_bounded) {
    /* Bound (docs/runtime.md): with t = |a|/d the paper weights are 1 − t, t/2 + t², t/2 − t²;
     * their slopes in t are at most 3/2 (near view at the TEB), dt/dφ = 1/d, and the weights are
     * continuous across TEBs and across a = 0, so |Δw| ≤ (3/2)·Δφ/d·(1 − OB) ≤ 0.015/d for
     * Δφ = 0.01°, i.e. n/24000. Linear mode: 0.01/d. The bound is attained for n ≥ 3 (paper). */
    static const int NS[] = {1, 2, 3, 4, 32, 1024};
    for (int k = 0; k < 6; k++)
        for (int mode = 0; mode < 2; mode++) {
            int n = NS[k];
            double d = 360.0 / n;
            double bound = (mode == CU_BLEND_PAPER ? 1.5 : 1.0) * 0.01 / d;
            double where = 0;
            double m = max_step_change(n, mode, &where);
            printf("     n %4d %-6s max |dw| per 0.01 deg %.6g (at %.2f deg), bound %.6g\n", n,
                   mode == CU_BLEND_PAPER ? "paper" : "linear", m, where, bound);
            CHECK_MSG(m <= bound * (1 + 1e-6) + 1e-12, "n %d mode %d: max change %.6g at %.2f deg > bound %.6g", n, mode, m,
                      where, bound);
            if (mode == CU_BLEND_PAPER && n >= 3)
                CHECK_MSG(m >= 0.95 * bound, "n %d: max change %.6g, bound %.6g not attained", n, m, bound);
            if (n == 1) CHECK_MSG(m < 1e-12, "n 1: the single view must keep weight 1 (change %.3g)", m);
        }
}

TEST(blend, continuous_across_every_teb) {
    const int NS[] = {1, 2, 3, 4, 7, 32};
    for (int k = 0; k < 6; k++) {
        int n = NS[k];
        double d = 360.0 / n;
        for (int b = 0; b < n; b++) {
            for (int mode = 0; mode < 2; mode++) {
                double w[2][1024] = {{0}};
                for (int side = 0; side < 2; side++) {
                    cu_blend_input in = {0};
                    in.center = cu_v3_make(0, 1000, 0);
                    in.eye = cu_v3_make(2000, 0, 0);  /* φ = 0 exactly */
                    in.view_dir = cu_v3_make(-1, 0, 0);
                    in.views = n;
                    in.blend = mode;
                    in.ring_phi0 = -(b + 0.5) * d + (side ? 1e-9 : -1e-9); /* φr just either side of TEB b */
                    cu_blend_result o;
                    cu_blend_compute(&in, &o);
                    for (int s = 0; s < 3; s++) w[side][o.view[s]] += o.weight[s];
                }
                double worst = 0;
                for (int v = 0; v < n; v++) worst = fmax(worst, fabs(w[0][v] - w[1][v]));
                CHECK_MSG(worst < 1e-9, "n %d TEB %d mode %d: jump %.3g", n, b, mode, worst);
            }
        }
    }
}

TEST(blend, exactly_on_a_teb) {
    /* φ = 0 exactly and ring_phi0 = −45° puts the observer exactly on the TEB between views 0
     * and 1 of n = 4: a = +d/2 (the range is (−d/2, d/2]), weights 1/2, 1/2, 0. */
    cu_blend_input in = {0};
    in.center = cu_v3_make(0, 1000, 0);
    in.eye = cu_v3_make(2000, 0, 0);
    in.view_dir = cu_v3_make(-1, 0, 0);
    in.views = 4;
    in.ring_phi0 = -45;
    cu_blend_result o;
    cu_blend_compute(&in, &o);
    CHECK_EQ_INT(o.view[0], 0);
    CHECK_EQ_INT(o.view[1], 1);
    CHECK_EQ_INT(o.view[2], 3);
    CHECK(o.a == 45.0);
    CHECK_NEAR(o.weight[0], 0.5, 1e-15);
    CHECK_NEAR(o.weight[1], 0.5, 1e-15);
    CHECK_NEAR(o.weight[2], 0.0, 1e-15);
    CHECK(o.weight[2] >= 0);
}

TEST(blend, small_n_merge) {
    cu_blend_input in = {0};
    in.center = cu_v3_make(0, 1000, 0);
    in.view_dir = cu_v3_make(1, 0, 0);
    for (int j = 0; j < 360; j += 7) {
        double p = j * CU_PI / 180;
        in.eye = cu_v3_make(3000 * cos(p), 0, 3000 * sin(p));
        cu_blend_result o;
        in.views = 1;
        cu_blend_compute(&in, &o);
        CHECK(o.view[0] == 0 && o.view[1] == 0 && o.view[2] == 0);
        CHECK_NEAR(o.weight[0], 1.0, 1e-12);
        CHECK(o.weight[1] == 0 && o.weight[2] == 0);
        in.views = 2;
        cu_blend_compute(&in, &o);
        CHECK(o.view[1] == 1 - o.view[0] && o.view[2] == o.view[1] && o.weight[2] == 0);
        CHECK_NEAR(o.weight[1], fabs(o.a) / 180.0, 1e-12); /* merged near + far = t */
        in.views = 3;
        cu_blend_compute(&in, &o);
        CHECK(o.view[0] != o.view[1] && o.view[1] != o.view[2] && o.view[0] != o.view[2]);
        CHECK_NEAR(slot_sum(&o), 1.0, 1e-12);
    }
}

static int all_finite(const cu_blend_result *o) {
    const double v[] = {o->phi, o->r, o->a, o->e, o->weight[0], o->weight[1], o->weight[2], o->under_weight, o->yaw,
                        o->tilt, o->half_size, o->normal.x, o->normal.y, o->normal.z, o->right.x, o->right.y,
                        o->right.z, o->up.x, o->up.y, o->up.z, o->distance};
    for (size_t i = 0; i < sizeof v / sizeof v[0]; i++)
        if (!isfinite(v[i])) return 0;
    return o->weight[0] >= 0 && o->weight[1] >= 0 && o->weight[2] >= 0 && fabs(slot_sum(o) - 1) < 1e-12;
}

TEST(blend, observer_exactly_below) {
    for (int under = 0; under < 2; under++) {
        cu_blend_input in = {0};
        in.center = cu_v3_make(100, 1500, -200);
        in.eye = cu_v3_make(100, 0, -200);
        in.view_dir = cu_v3_make(0, 1, 0);
        in.radius = 400;
        in.under = under;
        cu_blend_result o;
        cu_blend_compute(&in, &o);
        CHECK(all_finite(&o));
        CHECK(o.phi == 0 && o.r == 0 && o.a == 0);
        CHECK(o.view[0] == 0 && o.view[1] == 1 && o.view[2] == 31);
        CHECK_NEAR(o.under_weight, 1.0, 1e-12); /* looking straight up / centre at 90° */
        CHECK_NEAR(o.tilt, 90.0, 1e-12);
        CHECK_NEAR(o.normal.y, -1.0, 1e-12); /* the quad faces straight down at the observer */
        in.view_dir = cu_v3_make(1, 0, 0);       /* looking at the horizon */
        cu_blend_compute(&in, &o);
        CHECK(all_finite(&o));
        CHECK_NEAR(o.under_weight, under == CU_UNDER_PAPER ? 0.0 : 1.0, 1e-12);
        CHECK_NEAR(o.tilt, 90.0, 1e-12);
    }
}

TEST(blend, observer_inside_and_far_and_garbage) {
    cu_blend_input in = {0};
    in.center = cu_v3_make(0, 1500, 0);
    in.radius = 400;
    in.view_dir = cu_v3_make(0, 0, 1);
    const cu_v3 eyes[] = {{0, 1500, 0}, {10, 1490, -5}, {0, 1700, 0}, {1e7, 0, 0}, {-1e7, 2, 1e7}, {0, -1e7, 0}};
    for (int i = 0; i < 6; i++)
        for (int under = 0; under < 2; under++)
            for (int blend = 0; blend < 2; blend++) {
                in.eye = eyes[i];
                in.under = under;
                in.blend = blend;
                cu_blend_result o;
                cu_blend_compute(&in, &o);
                CHECK_MSG(all_finite(&o), "eye %d under %d blend %d", i, under, blend);
                CHECK(o.inside == (i < 3));
                if (i == 3) CHECK(o.phi == 0 && o.view[0] == 0 && fabs(o.r - 1e7) < 1e-6);
                if (i == 4) CHECK_NEAR(o.phi, 135.0, 1e-9);
            }
    /* Not-finite and degenerate inputs. */
    const double bad[] = {NAN, INFINITY, -INFINITY, 1e308, -1e308};
    for (int i = 0; i < 5; i++) {
        cu_blend_input g = {0};
        g.eye = cu_v3_make(bad[i], bad[(i + 1) % 5], bad[(i + 2) % 5]);
        g.center = cu_v3_make(bad[(i + 3) % 5], 1, bad[i]);
        g.view_dir = cu_v3_make(bad[(i + 4) % 5], bad[i], 0);
        g.views = i - 2; /* −2 … 2 */
        g.radius = bad[i];
        g.view_distance = bad[(i + 1) % 5];
        g.ring_eye_y = bad[(i + 2) % 5];
        g.ring_phi0 = bad[(i + 3) % 5];
        g.bake_elevation = bad[(i + 4) % 5];
        g.under = i % 2;
        cu_blend_result o;
        cu_blend_compute(&g, &o);
        CHECK_MSG(all_finite(&o), "garbage case %d", i);
        int n = g.views == 0 ? 32 : (g.views < 0 ? 1 : g.views);
        for (int s = 0; s < 3; s++) CHECK(o.view[s] >= 0 && o.view[s] < n);
    }
    cu_blend_input z = {0};
    cu_blend_result o;
    cu_blend_compute(&z, &o);
    CHECK(all_finite(&o));
}

TEST(blend, calibrated_is_zero_at_the_baked_ring) {
    /* At every baked observer position the under layer is off and the front view is exact. */
    cu_blend_input in = {0};
    in.center = cu_v3_make(300, 1500, -700);
    in.views = 32;
    in.under = CU_UNDER_CALIBRATED;
    in.view_distance = 3000;
    for (int i = 0; i < 32; i++) {
        double p = i * 360.0 / 32 * CU_PI / 180;
        in.eye = cu_v3_make(300 + 3000 * cos(p), 0, -700 + 3000 * sin(p));
        in.view_dir = cu_v3_sub(in.center, in.eye);
        cu_blend_result o;
        cu_blend_compute(&in, &o);
        CHECK_NEAR(o.under_weight, 0.0, 1e-9);
        CHECK_EQ_INT(o.view[0], i);
        CHECK_NEAR(o.weight[0], 1.0, 1e-9);
        CHECK_NEAR(o.tilt, atan2(1500, 3000) * 180 / CU_PI, 1e-9);
    }
    /* Under the centre it is 1; half-way in elevation it is 1/2. */
    in.eye = cu_v3_make(300, 0, -700);
    cu_blend_result o;
    cu_blend_compute(&in, &o);
    CHECK_NEAR(o.under_weight, 1.0, 1e-12);
    double eb = atan2(1500, 3000) * 180 / CU_PI, em = 0.5 * (eb + 90) * CU_PI / 180;
    in.eye = cu_v3_make(300 + 1500 / tan(em), 0, -700);
    cu_blend_compute(&in, &o);
    CHECK_NEAR(o.under_weight, 0.5, 1e-9);
}

TEST(blend, batch_equals_single) {
    cu_rng r = cu_rng_seed(5, 5);
    enum { N = 257 };
    cu_blend_input in[N];
    cu_blend_result a[N], b;
    for (int i = 0; i < N; i++) {
        memset(&in[i], 0, sizeof in[i]);
        in[i].center = cu_v3_make(urand(&r, -1e4, 1e4), urand(&r, 500, 3000), urand(&r, -1e4, 1e4));
        in[i].eye = cu_v3_make(1, 2, 3);
        in[i].view_dir = (i % 50 == 0) ? cu_v3_make(0, 1, 1) : cu_v3_make(1, 0.3, 0);
        in[i].views = 1 + i % 40;
        in[i].under = i % 2;
    }
    cu_blend_compute_batch(in, N, a);
    for (int i = 0; i < N; i++) {
        cu_blend_compute(&in[i], &b);
        CHECK(memcmp(&a[i], &b, sizeof b) == 0);
    }
}

TEST(blend, input_from_scene) {
    cu_scene s;
    cu_error e;
    CHECK_EQ_INT(cu_scene_load_default(&s, &e), 0);
    CHECK(s.cloud_count > 0);
    for (int i = 0; i < s.cloud_count; i++) {
        cu_blend_input in = cu_blend_input_for_cloud(&s, i, cu_v3_make(-3000, 50, 0), cu_v3_make(0, 1500, 0));
        cu_bake_settings b = cu_scene_cloud_bake(&s, i);
        CHECK(in.center.x == s.clouds[i].position[0] && in.center.y == s.clouds[i].position[1]);
        CHECK(in.views == b.views && in.view_distance == b.view_distance);
        CHECK(in.radius > 0);
        CHECK(in.blend == s.runtime.blend && in.under == s.runtime.under);
        /* The bounding radius covers every ellipsoid's far point along each axis. */
        for (int k = 0; k < s.clouds[i].ellipsoid_count; k++) {
            const cu_ellipsoid *el = &s.clouds[i].ellipsoids[k];
            for (int ax = 0; ax < 3; ax++) {
                double p[3] = {el->center[0], el->center[1], el->center[2]};
                p[ax] += el->radii[ax];
                CHECK(sqrt(p[0] * p[0] + p[1] * p[1] + p[2] * p[2]) <= in.radius * (1 + 1e-12));
            }
        }
    }
    cu_scene_free(&s);
}

/* `cumulus inspect` end to end (run by the ctest entry test_inspect_cli, which sets
 * CUMULUS_BIN; skipped when the variable is absent, e.g. when test_blend runs on its own). */
static int run_status(const char *cmd) {
    int st = system(cmd);
    return (st != -1 && WIFEXITED(st)) ? WEXITSTATUS(st) : -1;
}

TEST(blend, inspect_cli) {
    const char *bin = getenv("CUMULUS_BIN");
    if (!bin) SKIP("CUMULUS_BIN not set");
    char cmd[2048];
    snprintf(cmd, sizeof cmd, "'%s' inspect default --eye -2500,40,300 --look 0,1500,0 --under calibrated", bin);
    FILE *p = popen(cmd, "r");
    CHECK(p != NULL);
    if (!p) return;
    static char buf[1 << 16];
    size_t len = fread(buf, 1, sizeof buf - 1, p);
    buf[len] = 0;
    CHECK_EQ_INT(pclose(p), 0);
    cJSON *root = cJSON_Parse(buf);
    CHECK_MSG(root != NULL, "inspect output is not JSON: %.200s", buf);
    if (!root) return;
    cu_scene s;
    cu_error e;
    CHECK_EQ_INT(cu_scene_load_default(&s, &e), 0);
    s.runtime.under = CU_UNDER_CALIBRATED;
    const cJSON *clouds = cJSON_GetObjectItem(root, "clouds");
    CHECK(cJSON_IsArray(clouds) && cJSON_GetArraySize(clouds) == s.cloud_count);
    for (int i = 0; i < cJSON_GetArraySize(clouds) && i < s.cloud_count; i++) {
        const cJSON *c = cJSON_GetArrayItem(clouds, i);
        const char *keys[] = {"phi", "r", "a", "e", "under_weight", "yaw", "tilt"};
        for (int k = 0; k < 7; k++) CHECK_MSG(cJSON_IsNumber(cJSON_GetObjectItem(c, keys[k])), "cloud %d: no %s", i, keys[k]);
        CHECK_STR(cJSON_GetStringValue(cJSON_GetObjectItem(c, "name")), s.clouds[i].name);
        const cJSON *views = cJSON_GetObjectItem(c, "views");
        CHECK(cJSON_GetArraySize(views) == 3);
        cu_blend_input in = cu_blend_input_for_cloud(&s, i, cu_v3_make(-2500, 40, 300), cu_v3_make(0, 1500, 0));
        cu_blend_result o;
        cu_blend_compute(&in, &o);
        double sum = cJSON_GetObjectItem(c, "under_weight")->valuedouble;
        for (int k = 0; k < 3 && k < cJSON_GetArraySize(views); k++) {
            const cJSON *v = cJSON_GetArrayItem(views, k);
            CHECK_EQ_INT(cJSON_GetObjectItem(v, "index")->valueint, o.view[k]);
            CHECK_NEAR(cJSON_GetObjectItem(v, "weight")->valuedouble, o.weight[k], 1e-15);
            sum += cJSON_GetObjectItem(v, "weight")->valuedouble;
        }
        CHECK_NEAR(sum, 1.0, 1e-6);
        CHECK_NEAR(cJSON_GetObjectItem(c, "phi")->valuedouble, o.phi, 1e-12);
        CHECK_NEAR(cJSON_GetObjectItem(c, "tilt")->valuedouble, o.tilt, 1e-12);
        CHECK_NEAR(cJSON_GetObjectItem(c, "under_weight")->valuedouble, o.under_weight, 1e-15);
    }
    cJSON_Delete(root);
    cu_scene_free(&s);
    /* Bad input: exit 2. */
    const char *bad[] = {"inspect", "inspect default --eye 1,2 --look 0,0,0", "inspect default --look 0,0,x",
                         "inspect default --blend cubic", "inspect default --under nope", "inspect default --frobnicate",
                         "inspect /nonexistent/scene.json", "inspect default --eye 1,1,1 --look 1,1,1",
                         "inspect default --eye"};
    for (size_t k = 0; k < sizeof bad / sizeof bad[0]; k++) {
        snprintf(cmd, sizeof cmd, "'%s' %s >/dev/null 2>&1", bin, bad[k]);
        CHECK_MSG(run_status(cmd) == 2, "'%s' did not exit 2", bad[k]);
    }
}

/* The blend against cloud_bake's own view placement (ctest test_blend_bake runs only this case). */
TEST(blend, reproduces_the_baked_ring_and_under_views) {
    /* At every baked observer position (cloud_bake's own placement) the front view is that view
     * with the whole ring weight, the calibrated under weight is 0, and the quad frame equals the
     * baked camera's (world) right/up/−forward, with half_size = the plane's half side R. */
    cu_scene s;
    cu_error e;
    CHECK_EQ_INT(cu_scene_load_default(&s, &e), 0);
    s.runtime.under = CU_UNDER_CALIBRATED;
    for (int c = 0; c < s.cloud_count; c++) {
        const cu_cloud_desc *cd = &s.clouds[c];
        cu_bake_settings b = cu_scene_cloud_bake(&s, c);
        double radius = cu_cloud_bounding_radius(cd);
        for (int i = 0; i < b.views; i++) {
            cu_bake_view v;
            CHECK_EQ_INT(cu_bake_ring_view(cd, radius, &b, i, &v, &e), 0);
            cu_blend_input in = cu_blend_input_for_cloud(&s, c, v.eye, cu_v3_from(cd->position));
            cu_blend_result o;
            cu_blend_compute(&in, &o);
            CHECK_EQ_INT(o.view[0], i);
            CHECK_NEAR(o.weight[0], 1.0, 1e-9);
            CHECK_NEAR(o.under_weight, 0.0, 1e-9);
            CHECK_NEAR(o.half_size, radius, 1e-9);
            cu_v3 right = cu_yaw_to_world(v.camera.right, cd->yaw), up = cu_yaw_to_world(v.camera.up, cd->yaw);
            cu_v3 fwd = cu_yaw_to_world(v.camera.fwd, cd->yaw);
            CHECK_NEAR(cu_v3_dot(right, o.right), 1.0, 1e-9);
            CHECK_NEAR(cu_v3_dot(up, o.up), 1.0, 1e-9);
            CHECK_NEAR(cu_v3_dot(fwd, o.normal), -1.0, 1e-9);
            CHECK_NEAR(v.camera.tan_half_fov * cu_v3_len(cu_v3_sub(cu_v3_from(cd->position), v.eye)), o.half_size, 1e-6);
        }
        cu_bake_view u;
        CHECK_EQ_INT(cu_bake_under_view(cd, radius, b.resolution, &u, &e), 0);
        cu_blend_input in = cu_blend_input_for_cloud(&s, c, u.eye, cu_v3_from(cd->position));
        cu_blend_result o;
        cu_blend_compute(&in, &o);
        CHECK_NEAR(o.under_weight, 1.0, 1e-12);
        CHECK_NEAR(cu_v3_dot(cu_yaw_to_world(u.camera.fwd, cd->yaw), o.normal), -1.0, 1e-9);
    }
    cu_scene_free(&s);
}

TEST(blend, under_view_sampling_rotation) {
    /* blend.h: under-view coordinates (u, v) along the baked (+x, +z) for quad coordinates
     * (uq, vq) along (right, up): u = uq·sin φ + vq·cos φ, v = −uq·cos φ + vq·sin φ, exact when
     * the quad is horizontal (tilt 90°). Checked by projecting the quad point onto +x and +z. */
    for (int j = 0; j < 72; j++) {
        double p = j * 5.0 * CU_PI / 180;
        cu_blend_input in = {0};
        in.center = cu_v3_make(0, 1500, 0);
        in.eye = cu_v3_make(1e-9 * cos(p), 0, 1e-9 * sin(p));
        in.view_dir = cu_v3_make(0, 1, 0);
        cu_blend_result o;
        cu_blend_compute(&in, &o);
        CHECK_NEAR(o.tilt, 90.0, 1e-9);
        double sp = sin(o.phi * CU_DEG), cp = cos(o.phi * CU_DEG);
        for (int k = 0; k < 4; k++) {
            double uq = (k & 1) ? 0.3 : -0.7, vq = (k & 2) ? 0.9 : -0.2;
            cu_v3 w = cu_v3_add(cu_v3_scale(o.right, uq), cu_v3_scale(o.up, vq));
            CHECK_NEAR(w.x, uq * sp + vq * cp, 1e-9);
            CHECK_NEAR(w.z, -uq * cp + vq * sp, 1e-9);
        }
    }
}

TEST(blend, ecs_system_matches_the_function) {
    cu_world *w = cu_world_make(NULL);
    CHECK(w != NULL);
    if (!w) return;
    static cu_cloud_blend_module m; /* must outlive the world */
    memset(&m, 0, sizeof m);
    CHECK(cu_cloud_blend_import(w, &m));
    cu_scene s;
    cu_error e;
    CHECK_EQ_INT(cu_scene_load_default(&s, &e), 0);
    s.runtime.under = CU_UNDER_CALIBRATED;
    enum { N = 500 };
    cu_entity ents[N];
    cu_rng r = cu_rng_seed(8, 8);
    for (int i = 0; i < N; i++) {
        ents[i] = cu_entity_create(w);
        cu_blend_cloud c = cu_blend_cloud_from_scene(&s, i % s.cloud_count);
        c.center.x += urand(&r, -1e4, 1e4);
        c.center.z += urand(&r, -1e4, 1e4);
        c.views = 1 + i % 33;
        CHECK(cu_blend_attach(w, &m, ents[i], &c));
    }
    cu_entity plain = cu_entity_create(w); /* no blend components: untouched */
    (void)plain;
    for (int frame = 0; frame < 3; frame++) {
        m.observer.eye = cu_v3_make(-3000 + 700 * frame, 50, 100 * frame);
        m.observer.view_dir = cu_v3_make(1, 0.2 + 0.3 * frame, 0);
        cu_world_progress(w, 1.0 / 60);
        int bad = 0;
        for (int i = 0; i < N; i++) {
            const cu_blend_cloud *c = cu_get(w, ents[i], m.cloud);
            const cu_blend_result *got = cu_get(w, ents[i], m.blend);
            cu_blend_input in = {m.observer.eye, m.observer.view_dir, c->center, c->radius, c->views, c->blend, c->under,
                                 c->view_distance, c->ring_eye_y, c->ring_phi0, 0.0}; /* eb computed, not cached */
            cu_blend_result want;
            cu_blend_compute(&in, &want);
            if (memcmp(got, &want, sizeof want) != 0) bad++;
        }
        CHECK_EQ_INT(bad, 0);
    }
    CHECK_EQ_INT(cu_system_get_stats(w, m.system).runs, 3);
    cu_world_destroy(w);
    cu_scene_free(&s);
}
