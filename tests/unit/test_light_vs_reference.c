/* test_light_vs_reference.c — the light field (paper §5.1–5.2) against the project's reference
 * path tracer (systems/reference, docs/contract.md §3), through a small ray marcher of its own (so the test does
 * not depend on the bake's ray caster): L = ∫ T·σs·[direct·p(μ)/(4π) + ms·q(μ)] ds per unit I0,
 * q = 1 (the paper's isotropic ms) or q = cu_light_ms_phase (the optional lobes).
 *
 * Asserted: single scattering (M = 1) matches the reference limited to one scattering, per view
 * (6%); order 2 alone carries the right energy (sum over the six axis views, 15%). Printed: the mean radiance of every view
 * and configuration against all orders (the table in docs/light.md). CUMULUS_BENCH=1 runs it on
 * a finer grid and image. */
#include <stdlib.h>
#include <string.h>

#include "cloud_light/light.h"
#include "cloud_model/cloud_model.h"
#include "core/util.h"
#include "reference/reference.h"
#include "tests/test.h"

typedef struct lit {
    const cu_grid *g;
    cu_grid direct, ms; /* views of the light field as grids (borrowed arrays) */
    double beta, omega;
    cu_v3 sun;
    const cu_phase *ph;
    double msq;         /* the ms factor for this view (1: isotropic) */
} lit;

/* Radiance along one ray, midpoint rule with quarter-voxel steps (fine enough: the error of the
 * quadrature is far below the reference's noise here). */
static double march(const lit *s, cu_v3 o, cu_v3 d) {
    const cu_grid *g = s->g;
    double t0 = 0, t1 = INFINITY;
    const double oo[3] = {o.x, o.y, o.z}, dd[3] = {d.x, d.y, d.z}, n[3] = {g->nx, g->ny, g->nz};
    for (int k = 0; k < 3; k++) {
        double lo = g->origin[k], hi = g->origin[k] + n[k] * g->voxel;
        if (fabs(dd[k]) < 1e-12) {
            if (oo[k] < lo || oo[k] > hi) return 0;
            continue;
        }
        double a = (lo - oo[k]) / dd[k], b = (hi - oo[k]) / dd[k];
        if (a > b) {
            double x = a;
            a = b;
            b = x;
        }
        if (a > t0) t0 = a;
        if (b < t1) t1 = b;
    }
    if (!(t1 > t0)) return 0;
    const double ds = 0.25 * g->voxel;
    const double P = cu_phase_eval(s->ph, cu_clamp(cu_v3_dot(s->sun, d), -1, 1)) / (4 * CU_PI);
    double L = 0, T = 1;
    for (double t = t0 + 0.5 * ds; t < t1; t += ds) {
        double x = o.x + d.x * t, y = o.y + d.y * t, z = o.z + d.z * t;
        double rho = cu_grid_sample(g, x, y, z);
        if (!(rho > 0)) continue;
        double st = s->beta * rho;
        double src = cu_grid_sample(&s->direct, x, y, z) * P + cu_grid_sample(&s->ms, x, y, z) * s->msq;
        L += T * s->omega * st * src * ds;
        T *= exp(-st * ds);
        if (T < 1e-6) break;
    }
    return L;
}

static double mean_image(const lit *s, cu_v3 eye, double fov, int W) {
    cu_camera cam = cu_camera_look(eye, cu_v3_make(0, 0, 0), fov, W, W);
    double sum = 0;
    for (int y = 0; y < W; y++)
        for (int x = 0; x < W; x++) sum += march(s, eye, cu_camera_ray(&cam, x + 0.5, y + 0.5));
    return sum / (W * W);
}

static double mean_reference(const cu_ref_scene *rs, cu_v3 eye, double fov, int W, double target) {
    cu_ref_render_desc rr;
    memset(&rr, 0, sizeof rr);
    rr.eye[0] = eye.x;
    rr.eye[1] = eye.y;
    rr.eye[2] = eye.z;
    rr.fov = fov;
    rr.width = rr.height = W;
    rr.spp = 4096;
    rr.target_error = target;
    rr.seed = 7;
    rr.threads = 2;
    rr.quiet = true;
    cu_ref_image im;
    cu_error err = {0};
    if (cu_ref_render(rs, &rr, &im, &err)) {
        CHECK_MSG(0, "reference: %s", err.msg);
        return 0;
    }
    double sum = 0;
    for (int i = 0; i < W * W; i++) sum += im.radiance[3 * i];
    cu_ref_image_free(&im);
    return sum / (W * W);
}

TEST(light_vs_reference, single_and_double_scattering_and_the_table) {
    const int bench = getenv("CUMULUS_BENCH") != NULL;
    const int vox = bench ? 64 : 32, W = bench ? 48 : 20;
    const double target = bench ? 0.01 : 0.02, beta = 0.01, fov = 25;
    cu_ellipsoid e = {{0, 0, 0}, {400, 250, 300}, 1.0, 0.2}; /* the example cloud of docs/contract.md §7.1 */
    cu_cloud_desc c;
    memset(&c, 0, sizeof c);
    c.ellipsoids = &e;
    c.ellipsoid_count = 1;
    cu_grid g;
    CHECK_EQ_INT(cu_cloud_voxelize(&c, vox, 2, &g, NULL), 0);
    cu_phase_desc pd = {CU_PHASE_CORNETTE_SHANKS, 0.85, 0};
    cu_phase ph;
    CHECK_EQ_INT(cu_phase_init(&ph, &pd, NULL), 0);
    const cu_v3 sun = cu_v3_norm(cu_v3_make(0.4, 0.8, 0.2));
    cu_ref_cloud_desc rc = {&g, {0, 0, 0}, 0, beta, 1.0, pd};
    /* the six axis views sample directions evenly (an energy check); the seventh looks at the sun */
    enum { NV = 7 };
    const cu_v3 eyes[NV] = {{2500, 0, 0.01},    {-2500, 0, 0.01}, {0.01, 2500, 0.02},   {0.01, -2500, 0.02},
                            {0.01, 0.02, 2500}, {0.01, 0.02, -2500}, {-1000, -2000, -500}};
    const char *names[NV] = {"+x", "-x", "above", "below", "+z", "-z", "facing sun"};
    /* reference per view: one scattering, at most two, all orders */
    double ref[3][NV];
    const int max_order[3] = {1, 2, 0};
    for (int o = 0; o < 3; o++) {
        cu_ref_desc rd;
        memset(&rd, 0, sizeof rd);
        rd.clouds = &rc;
        rd.cloud_count = 1;
        rd.sun_dir[0] = sun.x;
        rd.sun_dir[1] = sun.y;
        rd.sun_dir[2] = sun.z;
        rd.irradiance[0] = rd.irradiance[1] = rd.irradiance[2] = 1;
        rd.max_order = max_order[o];
        cu_ref_scene *rs = NULL;
        cu_error err = {0};
        CHECK_MSG(cu_ref_scene_make(&rs, &rd, &err) == 0, "reference scene: %s", err.msg);
        if (!rs) return;
        for (int v = 0; v < NV; v++) ref[o][v] = mean_reference(rs, eyes[v], fov, W, target);
        cu_ref_scene_destroy(rs);
    }
    /* ours: M, R, far radius, lobes */
    const struct { int M, R, far, lobes; } cfg[6] = {{1, 4, 0, 0}, {2, 16, 0, 0}, {3, 4, 0, 0},
                                                     {3, 4, 0, 1}, {6, 4, 16, 0}, {6, 4, 16, 1}};
    double ours[6][NV];
    for (int k = 0; k < 6; k++) {
        cu_light_params p;
        memset(&p, 0, sizeof p);
        p.sun_dir = sun;
        p.sun_visible = true;
        p.extinction = beta;
        p.albedo = 1;
        p.phase = &ph;
        p.orders = cfg[k].M;
        p.pattern_radius = cfg[k].R;
        p.pattern_far_radius = cfg[k].far;
        p.threads = 2;
        cu_light_field f;
        CHECK_EQ_INT(cu_light_compute(&g, &p, &f, NULL, NULL), 0);
        lit s = {&g, g, g, beta, 1.0, sun, &ph, 1.0};
        s.direct.density = f.direct;
        s.ms.density = f.ms;
        for (int v = 0; v < NV; v++) {
            s.msq = cfg[k].lobes ? cu_light_ms_phase(&f, cu_v3_dot(sun, cu_v3_norm(cu_v3_scale(eyes[v], -1)))) : 1.0;
            ours[k][v] = mean_image(&s, eyes[v], fov, W);
        }
        cu_light_field_free(&f);
    }
    /* Single scattering: same absorption and phase, so the reference's one-scattering image. */
    double r1 = 0, o1 = 0, r2 = 0, o2 = 0;
    for (int v = 0; v < NV; v++) {
        double rel = (ours[0][v] - ref[0][v]) / ref[0][v];
        CHECK_MSG(fabs(rel) < 0.06, "%s: single scattering %.5g vs reference %.5g (%+.1f%%)", names[v], ours[0][v],
                  ref[0][v], rel * 100);
        if (v < 6) {
            r1 += ref[0][v];
            o1 += ours[0][v];
            r2 += ref[1][v] - ref[0][v];
            o2 += ours[1][v] - ours[0][v];
        }
    }
    /* Order 2 alone, summed over the six axis views: the pattern's energy (per view the isotropic
     * ms is far off, see the table). */
    CHECK_MSG(fabs(o2 - r2) < 0.15 * r2, "order 2 over six axis views: %.5g vs reference %.5g", o2, r2);
    printf("light_vs_reference: %d cells, %dx%d px, beta %g, CS g 0.85, sun (0.4,0.8,0.2); mean radiance per unit I0\n",
           vox, W, W, beta);
    printf("  view        ref(1)   M1     | ref(<=2) M2R16  | ref(all) M3R4  M3R4+lobes M6R4far16 M6R4far16+lobes\n");
    double mae[6] = {0};
    for (int v = 0; v < NV; v++) {
        printf("  %-10s %.5f %+5.1f%% | %.5f %+6.0f%% | %.5f", names[v], ref[0][v], 100 * (ours[0][v] / ref[0][v] - 1),
               ref[1][v], 100 * (ours[1][v] / ref[1][v] - 1), ref[2][v]);
        for (int k = 2; k < 6; k++) {
            printf(" %+6.0f%%", 100 * (ours[k][v] / ref[2][v] - 1));
            mae[k] += fabs(ours[k][v] / ref[2][v] - 1) / NV;
        }
        printf("\n");
    }
    printf("  six axis views: single scattering %+.1f%%, order 2 alone %+.1f%%; mean |error| over the %d views vs all "
           "orders: M3R4 %.0f%%, +lobes %.0f%%, M6R4far16 %.0f%%, +lobes %.0f%%\n",
           100 * (o1 / r1 - 1), 100 * (o2 / r2 - 1), NV, 100 * mae[2], 100 * mae[3], 100 * mae[4], 100 * mae[5]);
    cu_phase_fini(&ph);
    cu_grid_free(&g);
}
