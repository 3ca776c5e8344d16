/* test_light_photons.c — multiple scattering by photon tracing (systems/cloud_light/photons.h,
 * bake.ms_photons): exact expectations where they exist, determinism, and stiff cases.
 *   - A point source deep inside a uniform medium: every flight ends in a collision, so order n
 *     scatters P·ω^(n−1) and the track-length tally integrates to P·Σ ω^j / σt (the mean free path
 *     per flight), checked within 2 % (the Monte Carlo noise is about 0.3 % here).
 *   - An optically thin medium: almost every photon escapes; the order-2 power lies between the
 *     bounds set by the shortest and longest ways out of the cube.
 *   - The same bytes for 1, 2 and 3 threads; nothing (and no error) for a cloud without light;
 *     finite values at σt·h = 10^4 and g = 0.999; bad counts are refused with CU_EXIT_INPUT. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "cloud_light/light.h"
#include "cloud_light/photons.h"
#include "tests/test.h"

enum { N3 = 31 };

typedef struct world {
    cu_grid g;
    float *direct;
    float *ms;
} world;

static world make_world(double rho, bool sphere) {
    world w = {{.nx = N3, .ny = N3, .nz = N3, .voxel = 10.0}, NULL, NULL};
    size_t n = (size_t)N3 * N3 * N3;
    w.g.density = calloc(n, sizeof(float));
    w.direct = calloc(n, sizeof(float));
    w.ms = calloc(n, sizeof(float));
    for (int z = 0; z < N3; z++)
        for (int y = 0; y < N3; y++)
            for (int x = 0; x < N3; x++) {
                size_t i = cu_grid_index(&w.g, x, y, z);
                double r = sqrt((x - 15.0) * (x - 15.0) + (y - 15.0) * (y - 15.0) + (z - 15.0) * (z - 15.0));
                w.g.density[i] = sphere ? (r < 13 ? (float)(rho * (1.0 - r / 14.0)) : 0.0f) : (float)rho;
                w.direct[i] = sphere ? (float)exp(-0.2 * (30 - y)) : 0.0f; /* lit from +y */
            }
    if (!sphere) w.direct[cu_grid_index(&w.g, 15, 15, 15)] = 1.0f; /* a point source at the centre */
    return w;
}

/* The default scene's phase function: Cornette–Shanks, g = 0.85. */
static cu_phase cs085(void) {
    cu_phase ph;
    cu_phase_desc pd = {CU_PHASE_CORNETTE_SHANKS, 0.85, 0};
    CHECK_EQ_INT(cu_phase_init(&ph, &pd, NULL), 0);
    return ph;
}

static void free_world(world *w) {
    free(w->g.density);
    free(w->direct);
    free(w->ms);
}

static cu_status run_flux(world *w, const cu_phase *ph, double beta, double albedo, int M, int photons, int threads,
                          float *flux, double *power) {
    cu_photons_desc d = {.grid = &w->g, .direct = w->direct, .sun_dir = cu_v3_make(0, 1, 0), .phase = ph,
                         .extinction = beta, .albedo = albedo, .orders = M, .photons = photons, .threads = threads};
    cu_error err = {0};
    cu_status st = cu_photons_ms(&d, w->ms, flux, power, &err);
    if (st) printf("photons: %s\n", err.msg);
    return st;
}

static cu_status run(world *w, const cu_phase *ph, double beta, double albedo, int M, int photons, int threads,
                     double *power) {
    return run_flux(w, ph, beta, albedo, M, photons, threads, NULL, power);
}

TEST(light_photons, deep_point_source_conserves_power_and_track_length) {
    cu_phase cs = cs085();
    const cu_phase *phases[2] = {NULL, &cs};
    const double albedos[2] = {1.0, 0.7};
    for (int a = 0; a < 2; a++)
        for (int k = 0; k < 2; k++) {
            world w = make_world(1.0, false);
            const double beta = 0.2, h = w.g.voxel; /* σt·h = 2: the walls are 30 optical depths away */
            const int M = 4;
            double power[3];
            CHECK_EQ_INT(run(&w, phases[k], beta, albedos[a], M, 50000, 2, power), 0);
            const double om = albedos[a], P = beta * om * h * h * h;
            double flights = 0;
            for (int j = 0; j < M - 1; j++) {
                double want = P * pow(om, j + 1); /* order j + 2 */
                printf("photons: albedo %.1f, %s: order %d power %.4f, expected %.4f (%+.2f%%)\n", om,
                       k ? "CS 0.85" : "isotropic", j + 2, power[j], want, 100 * (power[j] / want - 1));
                CHECK_NEAR(power[j] / want, 1.0, 0.02);
                flights += pow(om, j);
            }
            double track = 0; /* Σ ms·V·4π = Σ w·ℓ */
            for (size_t i = 0; i < (size_t)N3 * N3 * N3; i++) track += (double)w.ms[i] * h * h * h * 4 * CU_PI;
            double want = P * flights / beta;
            printf("photons: track length %.2f, expected %.2f (%+.2f%%)\n", track, want, 100 * (track / want - 1));
            CHECK_NEAR(track / want, 1.0, 0.02);
            free_world(&w);
        }
    cu_phase_fini(&cs);
}

TEST(light_photons, thin_medium_lets_the_photons_escape) {
    world w = make_world(1.0, false);
    const double beta = 1e-5, h = w.g.voxel; /* σt·h = 1e-4 */
    double power[1];
    CHECK_EQ_INT(run(&w, NULL, beta, 1.0, 2, 50000, 2, power), 0);
    const double P = beta * h * h * h;
    /* from the centre cell the way out is 15–16 cells along an axis, at most 16·√3 on a diagonal */
    double lo = beta * h * 14.5, hi = beta * h * 16 * sqrt(3.0);
    printf("photons: thin medium, order-2 power / P = %.3e (bounds %.3e .. %.3e)\n", power[0] / P, lo, hi);
    CHECK(power[0] / P > lo && power[0] / P < hi);
    free_world(&w);
}

TEST(light_photons, same_bytes_for_any_thread_count) {
    cu_phase cs = cs085();
    world w = make_world(1.0, true);
    size_t n = (size_t)N3 * N3 * N3;
    float *first = malloc(n * sizeof(float));
    double p1[7], pk[7];
    CHECK_EQ_INT(run(&w, &cs, 0.02, 1.0, 8, 20000, 1, p1), 0);
    memcpy(first, w.ms, n * sizeof(float));
    double sum = 0;
    for (size_t i = 0; i < n; i++) sum += w.ms[i];
    CHECK(sum > 0);
    for (int t = 2; t <= 3; t++) {
        CHECK_EQ_INT(run(&w, &cs, 0.02, 1.0, 8, 20000, t, pk), 0);
        CHECK_MSG(memcmp(first, w.ms, n * sizeof(float)) == 0, "ms differs with %d threads", t);
        CHECK_MSG(memcmp(p1, pk, sizeof p1) == 0, "order powers differ with %d threads", t);
    }
    /* the flux tallies too */
    float *f1 = malloc(3 * n * sizeof(float)), *fk = malloc(3 * n * sizeof(float));
    CHECK_EQ_INT(run_flux(&w, &cs, 0.02, 1.0, 8, 20000, 1, f1, NULL), 0);
    CHECK_EQ_INT(run_flux(&w, &cs, 0.02, 1.0, 8, 20000, 2, fk, NULL), 0);
    CHECK(memcmp(f1, fk, 3 * n * sizeof(float)) == 0);
    CHECK(memcmp(first, w.ms, n * sizeof(float)) == 0); /* asking for the flux leaves ms as it was */
    free(f1);
    free(fk);
    free(first);
    free_world(&w);
    cu_phase_fini(&cs);
}

/* The net flux of light spreading from a point source points away from it, and |F| <= φ (here
 * ms·4π = φ and the flux tally is F/(4π), so |flux| <= ms). */
TEST(light_photons, flux_points_away_from_a_point_source) {
    world w = make_world(1.0, false);
    size_t n = (size_t)N3 * N3 * N3;
    float *fl = malloc(3 * n * sizeof(float));
    CHECK_EQ_INT(run_flux(&w, NULL, 0.05, 1.0, 8, 50000, 2, fl, NULL), 0); /* σt·h = 0.5 */
    int outward = 0, tested = 0, over = 0;
    for (int z = 0; z < N3; z++)
        for (int y = 0; y < N3; y++)
            for (int x = 0; x < N3; x++) {
                size_t i = cu_grid_index(&w.g, x, y, z);
                double rx = x - 15, ry = y - 15, rz = z - 15, r = sqrt(rx * rx + ry * ry + rz * rz);
                double fx = fl[3 * i], fy = fl[3 * i + 1], fz = fl[3 * i + 2];
                if (sqrt(fx * fx + fy * fy + fz * fz) > w.ms[i] * (1 + 1e-5)) over++;
                if (r < 2 || r > 8) continue;
                tested++;
                if (fx * rx + fy * ry + fz * rz > 0) outward++;
            }
    printf("photons: %d of %d cells 2..8 cells from the source have outward flux; %d with |F| > phi\n", outward,
           tested, over);
    CHECK(tested > 1000 && outward == tested);
    CHECK_EQ_INT(over, 0);
    free(fl);
    free_world(&w);
}

TEST(light_photons, stiff_and_degenerate_cases) {
    size_t n = (size_t)N3 * N3 * N3;
    /* no light at all: nothing, and no error */
    world w = make_world(1.0, true);
    memset(w.direct, 0, n * sizeof(float));
    double p[3];
    CHECK_EQ_INT(run(&w, NULL, 0.02, 1.0, 4, 1000, 2, p), 0);
    for (size_t i = 0; i < n; i++) CHECK(w.ms[i] == 0.0f);
    CHECK(p[0] == 0 && p[1] == 0 && p[2] == 0);
    free_world(&w);
    /* huge optical depth (σt·h = 1e4) and a nearly singular phase function: finite, >= 0 */
    cu_phase sharp;
    cu_phase_desc pd = {CU_PHASE_HENYEY_GREENSTEIN, 0.999, 0};
    CHECK_EQ_INT(cu_phase_init(&sharp, &pd, NULL), 0);
    const double betas[2] = {1e3, 0.02};
    for (int k = 0; k < 2; k++) {
        world s = make_world(1.0, true);
        CHECK_EQ_INT(run(&s, &sharp, betas[k], 1.0, 16, 5000, 2, NULL), 0);
        int bad = 0;
        double sum = 0;
        for (size_t i = 0; i < n; i++) {
            if (!isfinite(s.ms[i]) || s.ms[i] < 0) bad++;
            sum += s.ms[i];
        }
        CHECK_EQ_INT(bad, 0);
        CHECK(sum > 0);
        free_world(&s);
    }
    cu_phase_fini(&sharp);
    /* refused: no photons, too many orders */
    world b = make_world(1.0, true);
    CHECK_EQ_INT(run(&b, NULL, 0.02, 1.0, 4, 0, 1, NULL), CU_EXIT_INPUT);
    CHECK_EQ_INT(run(&b, NULL, 0.02, 1.0, CU_PHOTONS_MAX_ORDERS + 1, 100, 1, NULL), CU_EXIT_INPUT);
    CHECK_EQ_INT(run(&b, NULL, 0.02, 1.0, 1, 100, 1, NULL), CU_EXIT_INPUT);
    cu_photons_desc nd = {.grid = &b.g, .direct = NULL, .sun_dir = cu_v3_make(0, 1, 0), .extinction = 0.02,
                          .albedo = 1.0, .orders = 4, .photons = 100};
    CHECK_EQ_INT(cu_photons_ms(&nd, b.ms, NULL, NULL, NULL), CU_EXIT_INPUT); /* born from a field that is missing */
    nd.birth = CU_PHOTONS_FROM_SUN; /* from outside, no field is needed */
    CHECK_EQ_INT(cu_photons_ms(&nd, b.ms, NULL, NULL, NULL), 0);
    free_world(&b);
}

/* cu_light_compute with the flux term: ms + ms_dir·ω >= (1 − <μ>)·ms for every direction, i.e.
 * |ms_dir| <= <μ>·ms (the P1 clamp); the term is not trivial; without photons it is refused. */
TEST(light_photons, flux_term_is_clamped_and_needs_photons) {
    cu_phase cs = cs085();
    world w = make_world(1.0, true);
    size_t n = (size_t)N3 * N3 * N3;
    cu_light_params lp = {.sun_dir = cu_v3_make(0.4, 0.8, 0.2), .sun_visible = true, .extinction = 0.02,
                          .albedo = 1.0, .phase = &cs, .orders = 16, .pattern_radius = 4, .threads = 2,
                          .ms_voxels = 16, .ms_photons = 20000, .ms_flux = true};
    cu_light_field f;
    cu_error err = {0};
    CHECK_EQ_INT(cu_light_compute(&w.g, &lp, &f, NULL, &err), 0);
    CHECK(f.ms_dir != NULL);
    double g1 = cu_phase_mean_cosine(CU_PHASE_CORNETTE_SHANKS, 0.85);
    int over = 0, strong = 0, lit = 0;
    for (size_t i = 0; f.ms_dir && i < n; i++) {
        double dx = f.ms_dir[i], dy = f.ms_dir[n + i], dz = f.ms_dir[2 * n + i], m = f.ms[i];
        double d = sqrt(dx * dx + dy * dy + dz * dz);
        if (d > g1 * m * (1 + 1e-4) + 1e-30) over++;
        if (m > 0) lit++;
        if (m > 0 && d > 0.3 * g1 * m) strong++;
    }
    printf("photons: flux term: %d of %d voxels with ms > 0 have |ms_dir| > 0.3<mu>ms, %d above the clamp\n", strong,
           lit, over);
    CHECK_EQ_INT(over, 0);
    CHECK(lit > 1000 && strong > lit / 10);
    cu_light_field_free(&f);
    lp.ms_photons = 0;
    CHECK_EQ_INT(cu_light_compute(&w.g, &lp, &f, NULL, &err), CU_EXIT_INPUT);
    free_world(&w);
    cu_phase_fini(&cs);
}

/* Photons from outside (CU_PHOTONS_FROM_SUN / _SKY). With cells thin enough that a uniform birth
 * position within a cell is as good as the exact one, the sun's beam entering from outside gives the
 * same order powers as photons born in proportion to the exact cell-mean `direct` (FIELD); and a
 * uniform sky is the sum of suns over the hemisphere (a 16×16 quadrature in cos θ and φ). The
 * density grows with height, so a sky that came from below would show. */
static void layered_world(world *w, double beta, double *tau_cell) {
    for (int z = 0; z < N3; z++)
        for (int y = 0; y < N3; y++)
            for (int x = 0; x < N3; x++) w->g.density[cu_grid_index(&w->g, x, y, z)] = (float)((y + 1.0) / N3);
    /* exact mean of exp(−τ) over each cell, the sun straight above (+y) */
    for (int y = N3 - 1; y >= 0; y--) {
        double above = 0;
        for (int q = y + 1; q < N3; q++) above += beta * w->g.voxel * (q + 1.0) / N3;
        double t = beta * w->g.voxel * (y + 1.0) / N3, mean = t > 0 ? (1 - exp(-t)) / t * exp(-above) : exp(-above);
        for (int z = 0; z < N3; z++)
            for (int x = 0; x < N3; x++) w->direct[cu_grid_index(&w->g, x, y, z)] = (float)mean;
    }
    *tau_cell = beta * w->g.voxel;
}

static void powers(world *w, int birth, cu_v3 sun, double sky, double beta, int photons, unsigned seed, double out[3]) {
    cu_phase cs = cs085();
    cu_photons_desc d = {.grid = &w->g, .direct = w->direct, .sun_dir = sun, .phase = &cs, .birth = birth,
                         .sky = sky, .extinction = beta, .albedo = 0.9, .orders = 4, .photons = photons,
                         .threads = 2, .seed = seed};
    cu_error err = {0};
    CHECK_EQ_INT(cu_photons_ms(&d, w->ms, NULL, out, &err), 0);
    cu_phase_fini(&cs);
}

TEST(light_photons, photons_from_outside_agree_with_born_ones) {
    world w = make_world(1.0, false);
    const double beta = 0.004; /* σt·h <= 0.04: the cube is about 0.6 deep */
    double tc;
    layered_world(&w, beta, &tc);
    double field[3], sun[3];
    powers(&w, CU_PHOTONS_FROM_FIELD, cu_v3_make(0, 1, 0), 0, beta, 200000, 0, field);
    powers(&w, CU_PHOTONS_FROM_SUN, cu_v3_make(0, 1, 0), 0, beta, 200000, 0, sun);
    for (int j = 0; j < 3; j++) {
        printf("photons: sun from outside vs born from direct, order %d: %.4f vs %.4f (%+.2f%%)\n", j + 2, sun[j],
               field[j], 100 * (sun[j] / field[j] - 1));
        CHECK_NEAR(sun[j] / field[j], 1.0, 0.03);
    }
    /* the sky: L = 0.05 over the upper hemisphere = Σ suns of irradiance L·Δω */
    const int nq = 16;
    double quad[3] = {0, 0, 0}, skyp[3], gnd[3];
    for (int i = 0; i < nq; i++)
        for (int k = 0; k < nq; k++) {
            double mu = (i + 0.5) / nq, ph = 2 * CU_PI * (k + 0.5) / nq, sn = sqrt(1 - mu * mu), p[3];
            /* a stream of its own per direction, so the directions' noise averages out */
            powers(&w, CU_PHOTONS_FROM_SUN, cu_v3_make(sn * cos(ph), mu, sn * sin(ph)), 0, beta, 4000,
                   (unsigned)(1 + i * nq + k), p);
            for (int j = 0; j < 3; j++) quad[j] += p[j] * 0.05 * 2 * CU_PI / (nq * nq);
        }
    powers(&w, CU_PHOTONS_FROM_SKY, cu_v3_make(0, 1, 0), 0.05, beta, 1000000, 0, skyp);
    for (int j = 0; j < 3; j++) {
        printf("photons: sky from outside vs a quadrature of suns, order %d: %.4f vs %.4f (%+.2f%%)\n", j + 2, skyp[j],
               quad[j], 100 * (skyp[j] / quad[j] - 1));
        CHECK_NEAR(skyp[j] / quad[j], 1.0, 0.03);
    }
    /* light from the sky travels down, from the ground up: the scattered light's net flux says so */
    size_t n = (size_t)N3 * N3 * N3;
    float *fl = malloc(3 * n * sizeof(float));
    cu_phase cs = cs085();
    for (int from_ground = 0; from_ground < 2; from_ground++) {
        cu_photons_desc d = {.grid = &w.g, .direct = w.direct, .sun_dir = cu_v3_make(0, 1, 0), .phase = &cs,
                             .birth = CU_PHOTONS_FROM_SKY, .sky = from_ground ? 0 : 0.05, .ground = from_ground ? 0.05 : 0,
                             .extinction = beta, .albedo = 0.9, .orders = 4, .photons = 100000, .threads = 2};
        cu_error err = {0};
        CHECK_EQ_INT(cu_photons_ms(&d, w.ms, fl, gnd, &err), 0);
        double fy = 0, phi = 0;
        for (size_t i = 0; i < n; i++) fy += fl[3 * i + 1], phi += w.ms[i];
        printf("photons: from the %s: net flux along y / fluence = %+.3f\n", from_ground ? "ground" : "sky", fy / phi);
        CHECK(from_ground ? fy > 0.2 * phi : fy < -0.2 * phi);
    }
    cu_phase_fini(&cs);
    free(fl);
    free_world(&w);
}

/* The skin's cell integral (photons.h view_skin, photons.c ph_skin_item) against a quadrature of
 * its definition: a box of 8³ voxels of density 1 (β·h = 10: thick), seen along +x. The trilinear
 * density is ρx(x)·ρy(y)·ρz(z), each 1 between the outer voxel centres and a ramp to 0.5 at the
 * box's faces, and the transmittance toward the view from (x, y, z) is exp(−s·τx(x)), s = ρy·ρz,
 * τx(x) = β∫_x^8 ρx. So Σ_(j,k) view_skin[i, j, k] = ∫∫ dy dz ∫_i^(i+1) s·ρx·exp(−s·τx) dx, by
 * midpoint sums here (800 points a voxel in x, 160 across y and z), where the voxel-centre T
 * interpolated (T̃, a function of x alone here: every centre has s = 1) exceeds 1e-4, as the
 * weight's definition says. Checked for the two layers of cells nearest the view, within 2 %.
 * With the photons' medium set, the per-view tally then has the same weight: its ratio to
 * view_skin is finite and >= 0 in every cell the view sees. */
static double slab_rho(double x, int n) { return x < 0.5 ? x + 0.5 : (x > n - 0.5 ? n + 0.5 - x : 1.0); }

TEST(light_photons, skin_integral_matches_a_quadrature_of_the_slab) {
    enum { N = 8, NX = 800, NY = 160 };
    const double beta = 10.0;
    cu_grid g = {.nx = N, .ny = N, .nz = N, .voxel = 1.0};
    const size_t n = (size_t)N * N * N;
    g.density = malloc(n * sizeof(float));
    float *direct = calloc(n, sizeof(float)), *ms = calloc(n, sizeof(float)), *tau = malloc(n * sizeof(float));
    float *vms = calloc(n, sizeof(float)), *vnorm = calloc(n, sizeof(float)), *skin = calloc(n, sizeof(float));
    for (size_t i = 0; i < n; i++) g.density[i] = 1.0f;
    for (int z = 0; z < N; z++) /* T toward +x at the voxel centres, exactly (inside, s = 1) */
        for (int y = 0; y < N; y++)
            for (int x = 0; x < N; x++) tau[cu_grid_index(&g, x, y, z)] = (float)exp(-beta * ((N - 1 - x) + 0.375));
    const cu_v3 view = cu_v3_make(1, 0, 0);
    cu_photons_desc d = {.grid = &g, .medium = &g, .medium_f = 1, .direct = direct, .sun_dir = cu_v3_make(0, 1, 0),
                         .birth = CU_PHOTONS_FROM_SUN, .extinction = beta, .albedo = 0.9, .orders = 4, .photons = 20000,
                         .threads = 2, .views = &view, .nviews = 1, .view_ms = vms, .view_norm = vnorm,
                         .view_tau = tau, .view_skin = skin};
    cu_error err = {0};
    CHECK_MSG(cu_photons_ms(&d, ms, NULL, NULL, &err) == 0, "%s", err.msg);
    /* τx(x) on a fine grid from the face inward */
    double *tx = malloc((N * NX + 1) * sizeof(double));
    tx[N * NX] = 0;
    for (int q = N * NX - 1; q >= 0; q--) tx[q] = tx[q + 1] + beta * slab_rho((q + 0.5) / NX, N) / NX;
    double *seen_t = malloc((size_t)N * NX * sizeof(double)); /* T̃(x) */
    for (int q = 0; q < N * NX; q++) {
        double x = (q + 0.5) / NX, u = x - 0.5, fl = floor(u), a = u - fl;
        int c0 = fl < 0 ? 0 : (fl > N - 1 ? N - 1 : (int)fl), c1 = c0 + 1 > N - 1 ? N - 1 : c0 + 1;
        seen_t[q] = (1 - a) * exp(-beta * ((N - 1 - c0) + 0.375)) + a * exp(-beta * ((N - 1 - c1) + 0.375));
    }
    for (int i = N - 2; i < N; i++) {
        double want = 0, got = 0;
        for (int b = 0; b < NY; b++)
            for (int c = 0; c < NY; c++) {
                double s = slab_rho((b + 0.5) * N / NY, N) * slab_rho((c + 0.5) * N / NY, N), f = 0;
                for (int q = i * NX; q < (i + 1) * NX; q++) {
                    double x = (q + 0.5) / NX;
                    if (!(seen_t[q] > 1e-4)) continue; /* T̃: not seen */
                    f += s * slab_rho(x, N) * exp(-s * 0.5 * (tx[q] + tx[q + 1])) / NX;
                }
                want += f * ((double)N / NY) * ((double)N / NY);
            }
        for (int z = 0; z < N; z++)
            for (int y = 0; y < N; y++) got += skin[cu_grid_index(&g, i, y, z)];
        printf("photons: skin integral of layer %d: %.6g, quadrature %.6g (%+.2f%%)\n", i, got, want, 100 * (got / want - 1));
        CHECK_NEAR(got / want, 1.0, 0.02);
    }
    int seen = 0;
    for (size_t i = 0; i < n; i++)
        if (skin[i] > 0) {
            double r = vms[i] / skin[i];
            CHECK(isfinite(r) && r >= 0);
            seen++;
        }
    CHECK(seen >= 2 * N * N);
    free(tx);
    free(seen_t);
    free(g.density), free(direct), free(ms), free(tau), free(vms), free(vnorm), free(skin);
}
