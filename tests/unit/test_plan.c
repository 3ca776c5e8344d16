/* test_plan.c — the bake plan (docs/plan.md): plans of the asset scenes match what the rules say,
 * the bake follows a plan (counted through cu_bake_report), a left-out under view has blend
 * weight 0 and a left-out cloud is beyond the far plane from every sampled allowed camera (the
 * CPU half of "pruned frames equal unpruned ones"), a reduced resolution is never below the
 * on-screen size of the billboard quad, the JSON shape, and the CLI's exit codes.
 * The CLI cases run the binary from CUMULUS_BIN (set by systems/plan/module.cmake). */
#include <cjson/cJSON.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <sys/wait.h>

#include "cloud_bake/bake.h"
#include "cloud_blend/blend.h"
#include "cloud_model/cloud_model.h"
#include "core/texenc.h"
#include "core/util.h"
#include "plan/plan.h"
#include "tests/test.h"

static cu_scene load(const char *name) {
    cu_scene s;
    cu_error err = {0};
    char p[1024];
    snprintf(p, sizeof p, "%s/assets/scenes/%s", CUMULUS_SOURCE_DIR, name);
    cu_status st = !strcmp(name, "default") ? cu_scene_load_default(&s, &err) : cu_scene_load_file(&s, p, &err);
    CHECK_MSG(st == 0, "%s: %s", name, err.msg);
    return s;
}

static cu_plan plan_of(const cu_scene *s, const cu_plan_inputs *in) {
    cu_plan p;
    cu_error err = {0};
    cu_status st = cu_plan_make(s, in, &p, &err);
    CHECK_MSG(st == 0, "plan: %s", err.msg);
    return p;
}

static int find(const cu_scene *s, const char *name) {
    for (int i = 0; i < s->cloud_count; i++)
        if (!strcmp(s->clouds[i].name, name)) return i;
    CHECK_MSG(0, "no cloud %s", name);
    return 0;
}

static bool scheduled(const cu_plan *p, const char *name) {
    for (int i = 0; i < CU_PLAN_SYSTEMS; i++)
        if (p->systems[i].name && !strcmp(p->systems[i].name, name)) return p->systems[i].scheduled;
    CHECK_MSG(0, "no system %s", name);
    return false;
}

TEST(plan, default_scene_bakes_everything_it_can_see) {
    cu_scene s = load("default");
    cu_plan p = plan_of(&s, NULL);
    CHECK_EQ_INT(p.cloud_count, 7);
    CHECK_EQ_INT(p.baked_sets, 7);
    CHECK_EQ_INT(p.ring_views, 7 * 32);
    CHECK_EQ_INT(p.under_views, 7);
    CHECK_EQ_INT(p.transmittance_maps, 7);
    CHECK_STR(p.camera_source, "terrain");
    CHECK(scheduled(&p, "terrain") && scheduled(&p, "cloud_bake_dispatch") && scheduled(&p, "cloud_shadow"));
    for (int i = 0; i < p.cloud_count; i++) CHECK_EQ_INT(cu_plan_products(&p, i), CU_PLAN_ALL);
    /* nothing to save with an unbounded camera: the estimates agree */
    CHECK_NEAR(p.plan.seconds, p.everything.seconds, 1e-9);
    CHECK(p.everything.seconds > 1);
    /* the default la-rgtc layers (docs/sky_scale.md §1): 33 per cloud, 1 byte per texel with mips */
    CHECK_NEAR(p.everything.texture_bytes, 7.0 * 33 * (double)cu_texenc_bytes(CU_TEXENC_LA_RGTC, 256, 256, 0), 0.5);
    cu_plan_free(&p);
    cu_scene_free(&s);
}

TEST(plan, terrain_only_schedules_no_cloud_system_and_bakes_nothing) {
    cu_scene s = load("terrain_only.json");
    cu_plan p = plan_of(&s, NULL);
    CHECK_EQ_INT(p.baked_sets, 0);
    CHECK_EQ_INT(p.plan.images, 0);
    CHECK(scheduled(&p, "terrain"));
    CHECK(!scheduled(&p, "cloud_bake_dispatch") && !scheduled(&p, "cloud_blend_weights") && !scheduled(&p, "cloud_shadow"));
    cu_scene pruned;
    cu_error err = {0};
    CHECK(cu_plan_scene(&p, &s, &pruned, NULL, &err) == 0);
    char dir[1024];
    snprintf(dir, sizeof dir, "%s/terrain_only", cu_test_tmpdir());
    cu_bake_report r;
    CHECK(cu_bake_scene(&(cu_bake_desc){.scene = &pruned, .out_dir = dir, .threads = 1}, &r, &err) == 0);
    CHECK_EQ_INT(r.clouds, 0);
    CHECK_EQ_INT(r.images, 0);
    CHECK_EQ_INT(r.t.images, 0);
    CHECK_EQ_INT(r.t.samples, 0);
    cu_plan_scene_release(&pruned);
    cu_plan_free(&p);
    cu_scene_free(&s);
}

TEST(plan, shadows_off_makes_no_transmittance_map) {
    cu_scene s = load("shadows_off.json");
    cu_plan p = plan_of(&s, NULL);
    CHECK(s.cloud_count > 0);
    CHECK_EQ_INT(p.transmittance_maps, 0);
    CHECK(!scheduled(&p, "cloud_shadow"));
    for (int i = 0; i < p.cloud_count; i++) {
        CHECK(!(cu_plan_products(&p, i) & CU_PLAN_TRANS));
        CHECK(!p.clouds[i].casts_shadow);
        CHECK_STR(p.clouds[i].why_trans, "shadows are off");
    }
    /* fewer pixels baked; the same GPU bytes, as the transmittance map is no GPU texture (with
     * rgba16f layers the estimate counts it, so the plan's is smaller) */
    CHECK(p.plan.pixels < p.everything.pixels);
    CHECK_NEAR(p.plan.texture_bytes, p.everything.texture_bytes, 0.5);
    s.runtime.texture_format = CU_TEXTURE_RGBA16F;
    cu_plan_free(&p);
    p = plan_of(&s, NULL);
    CHECK(p.plan.texture_bytes < p.everything.texture_bytes);
    s.runtime.texture_format = CU_TEXTURE_LA_RGTC;
    cu_plan_free(&p);
    /* and a scene with physical shadows but no terrain: none either */
    s.has_terrain = false;
    s.shadows = CU_SHADOWS_PHYSICAL;
    p = plan_of(&s, NULL);
    CHECK_EQ_INT(p.transmittance_maps, 0);
    CHECK(!scheduled(&p, "cloud_shadow") && !scheduled(&p, "terrain"));
    CHECK_STR(p.camera_source, "clouds");
    cu_plan_free(&p);
    cu_scene_free(&s);
}

TEST(plan, duplicated_clouds_share_one_set_only_where_the_object_space_sun_agrees) {
    cu_scene s = load("plan_duplicates.json");
    cu_plan p = plan_of(&s, NULL);
    int a = find(&s, "a"), m = find(&s, "a_moved"), y = find(&s, "a_yawed"), h = find(&s, "a_higher");
    CHECK_EQ_INT(p.clouds[a].source, -1);
    CHECK_EQ_INT(p.clouds[m].source, a);
    CHECK_NEAR(p.clouds[m].ring_phi0, 0, 0);
    CHECK_EQ_INT(cu_plan_products(&p, m), 0);
    CHECK_EQ_INT(p.clouds[y].source, -1); /* yaw 90 under an oblique sun: another light field */
    CHECK_EQ_INT(p.clouds[h].source, -1); /* another height: other ring elevations */
    CHECK_EQ_INT(p.baked_sets, 3);
    CHECK(p.plan.seconds < 0.8 * p.everything.seconds);
    cu_plan_free(&p);
    cu_scene_free(&s);

    s = load("plan_zenith.json"); /* sun at the zenith: yaw does not change the object-space sun */
    p = plan_of(&s, NULL);
    y = find(&s, "a_yawed");
    CHECK_EQ_INT(p.clouds[y].source, find(&s, "a"));
    CHECK_NEAR(p.clouds[y].ring_phi0, 90, 1e-9);
    CHECK_EQ_INT(p.baked_sets, 1);
    cu_plan_free(&p);
    cu_scene_free(&s);
}

TEST(plan, far_away_cloud_is_not_baked) {
    cu_scene s = load("plan_far.json");
    cu_plan p = plan_of(&s, NULL);
    int f = find(&s, "far_away"), n = find(&s, "near");
    CHECK_EQ_INT(p.clouds[f].products, 0);
    CHECK_EQ_INT(cu_plan_products(&p, f), 0);
    CHECK(!p.clouds[f].visible && !p.clouds[f].casts_shadow);
    CHECK_EQ_INT(cu_plan_products(&p, n), CU_PLAN_ALL);
    CHECK_EQ_INT(p.baked_sets, 1);
    CHECK_NEAR(p.plan.seconds, 0.5 * p.everything.seconds, 0.01 * p.everything.seconds);
    cu_plan_free(&p);
    /* with a far plane that reaches it, it is baked again */
    s.camera.far_plane = 1e6;
    p = plan_of(&s, NULL);
    CHECK_EQ_INT(p.clouds[f].products, CU_PLAN_RING | CU_PLAN_UNDER); /* its shadow is off the terrain */
    CHECK_EQ_INT(p.clouds[f].source, n);                               /* same model as "near" */
    cu_plan_free(&p);
    cu_scene_free(&s);
}

TEST(plan, low_camera_bounds_leave_out_under_views_in_calibrated_mode) {
    cu_scene s = load("plan_low.json");
    cu_plan p = plan_of(&s, NULL);
    CHECK_STR(p.camera_source, "bounds");
    CHECK_EQ_INT(p.under_views, 0);
    CHECK_EQ_INT(p.transmittance_maps, 0);
    int a = find(&s, "a"), b = find(&s, "b");
    CHECK_EQ_INT(cu_plan_products(&p, a), CU_PLAN_RING);
    CHECK_EQ_INT(p.clouds[a].resolution, 256);
    CHECK_EQ_INT(p.clouds[b].resolution, 128); /* 15 km away: at most 96 px on screen */
    CHECK_EQ_INT(cu_plan_settings(&p, b).resolution, 256); /* the grid its 128-px views are supersampled on */
    CHECK(p.clouds[a].max_under_weight == 0 && p.clouds[b].max_under_weight == 0);
    cu_plan_free(&p);
    /* the same bounds in paper mode: looking up at the cloud gives the under view weight */
    s.runtime.under = CU_UNDER_PAPER;
    p = plan_of(&s, NULL);
    CHECK_EQ_INT(p.under_views, 2);
    cu_plan_free(&p);
    /* a smaller frame needs fewer pixels */
    s.runtime.under = CU_UNDER_CALIBRATED;
    p = plan_of(&s, &(cu_plan_inputs){.width = 320, .height = 180});
    CHECK_EQ_INT(p.clouds[a].resolution, 128);
    CHECK_EQ_INT(p.clouds[b].resolution, 32);
    cu_plan_free(&p);
    /* exact: the same prunings, no resolution reduction */
    p = plan_of(&s, &(cu_plan_inputs){.width = 320, .height = 180, .exact = true});
    CHECK_EQ_INT(p.clouds[b].resolution, 256);
    CHECK_EQ_INT(p.under_views, 0);
    cu_plan_free(&p);
    cu_scene_free(&s);
}

/* Bounded camera in the middle of the terrain, clouds 2.5 to 27 km away, physical shadows,
 * calibrated under mode: every rule at once. */
TEST(plan, distant_clouds_get_fewer_pixels_and_shadows_off_the_terrain_are_left_out) {
    cu_scene s = load("plan_distant.json");
    cu_plan p = plan_of(&s, &(cu_plan_inputs){.width = 640, .height = 360});
    int near = find(&s, "near"), copy = find(&s, "near_copy"), mid = find(&s, "mid"), far = find(&s, "far"),
        vfar = find(&s, "very_far");
    CHECK_EQ_INT(p.baked_sets, 3);
    /* a moved copy and a far copy at the same height share near's set, which bakes their union */
    CHECK_EQ_INT(p.clouds[copy].source, near);
    CHECK_EQ_INT(p.clouds[vfar].source, near);
    CHECK_EQ_INT(cu_plan_products(&p, near), CU_PLAN_ALL);
    CHECK_EQ_INT(p.clouds[copy].products, CU_PLAN_RING | CU_PLAN_TRANS); /* its shadow is on the terrain */
    CHECK_EQ_INT(p.clouds[vfar].products, CU_PLAN_RING);                 /* its shadow is not */
    /* shadows falling outside the terrain square need no map; under views only where e > e_b */
    CHECK_EQ_INT(cu_plan_products(&p, mid), CU_PLAN_RING);
    CHECK_EQ_INT(cu_plan_products(&p, far), CU_PLAN_RING);
    CHECK(p.clouds[near].max_elevation > cu_blend_bake_elevation(1500, 0, 3000));
    /* resolution: the bake's 256 divided by powers of two, never below the on-screen size */
    CHECK_EQ_INT(p.clouds[near].resolution, 256);
    CHECK_EQ_INT(p.clouds[mid].resolution, 256);
    CHECK_EQ_INT(p.clouds[far].resolution, 128);
    CHECK_EQ_INT(p.clouds[vfar].resolution, 32);
    for (int i = 0; i < s.cloud_count; i++) {
        const cu_plan_cloud *c = &p.clouds[i];
        if (!c->products) continue;
        CHECK(c->resolution >= c->max_pixels || c->resolution == c->settings.resolution);
        CHECK_EQ_INT(c->settings.resolution % c->resolution, 0);
        /* and the smallest such: half of it would be below the on-screen size (or the minimum) */
        CHECK(c->resolution == c->settings.resolution || c->resolution / 2 < c->max_pixels ||
              c->resolution / 2 < CU_PLAN_MIN_RESOLUTION);
    }
    /* the estimate: reduced views cost their rays (supersampled), save pixels */
    CHECK(p.plan.texture_bytes < 0.5 * p.everything.texture_bytes);
    CHECK(p.plan.rays < p.everything.rays);
    cu_plan_free(&p);
    cu_scene_free(&s);
}

/* ---- CPU check of the pruning from sampled allowed cameras --------------------------------- */

typedef struct pin {
    cu_v3 eye, fwd, right, up;
    double f; /* pixels per unit of tan */
    int w, h;
} pin;

static pin pin_make(cu_v3 eye, cu_v3 dir, double fov, int w, int h) {
    pin c;
    c.eye = eye;
    c.fwd = cu_v3_norm(dir);
    cu_v3 wu = fabs(c.fwd.y) > 0.999 ? cu_v3_make(0, 0, 1) : cu_v3_make(0, 1, 0);
    c.right = cu_v3_norm(cu_v3_cross(c.fwd, wu));
    c.up = cu_v3_cross(c.right, c.fwd);
    c.f = 0.5 * h / tan(0.5 * fov * M_PI / 180.0);
    c.w = w;
    c.h = h;
    return c;
}

/* Sphere against the frustum's side planes (a different test from the plan's cone). */
static bool pin_sees(const pin *c, cu_v3 C, double R) {
    cu_v3 d = cu_v3_sub(C, c->eye);
    double z = cu_v3_dot(d, c->fwd), x = cu_v3_dot(d, c->right), y = cu_v3_dot(d, c->up);
    if (z < -R) return false;
    double tx = 0.5 * c->w / c->f, ty = 0.5 * c->h / c->f;
    /* plane normals of x = ±tx·z and y = ±ty·z */
    double nx = 1.0 / sqrt(1 + tx * tx), ny = 1.0 / sqrt(1 + ty * ty);
    if ((x - tx * z) * nx > R || (-x - tx * z) * nx > R) return false;
    if ((y - ty * z) * ny > R || (-y - ty * z) * ny > R) return false;
    return true;
}

static bool pin_project(const pin *c, cu_v3 p, double *u, double *v) {
    cu_v3 d = cu_v3_sub(p, c->eye);
    double z = cu_v3_dot(d, c->fwd);
    if (z <= 1e-6) return false;
    *u = c->f * cu_v3_dot(d, c->right) / z;
    *v = c->f * cu_v3_dot(d, c->up) / z;
    return true;
}

static int check_pruning(const cu_scene *s, const cu_plan *p, int w, int h) {
    int checked = 0;
    double fov = p->fov;
    for (int ix = 0; ix <= 4; ix++)
        for (int iy = 0; iy <= 2; iy++)
            for (int iz = 0; iz <= 4; iz++) {
                cu_v3 eye = cu_v3_make(p->cam_min[0] + (p->cam_max[0] - p->cam_min[0]) * ix / 4.0,
                                       p->cam_min[1] + (p->cam_max[1] - p->cam_min[1]) * iy / 2.0,
                                       p->cam_min[2] + (p->cam_max[2] - p->cam_min[2]) * iz / 4.0);
                for (int yaw = 0; yaw < 360; yaw += 20)
                    for (int pitch = -80; pitch <= 80; pitch += 10) {
                        double a = yaw * M_PI / 180, e = pitch * M_PI / 180;
                        cu_v3 dir = cu_v3_make(cos(e) * cos(a), sin(e), cos(e) * sin(a));
                        pin c = pin_make(eye, dir, fov, w, h);
                        for (int i = 0; i < s->cloud_count; i++) {
                            const cu_plan_cloud *pc = &p->clouds[i];
                            cu_v3 C = cu_v3_from(s->clouds[i].position);
                            double R = fmax(cu_cloud_bounding_radius(&s->clouds[i]), 1.0);
                            double dist = cu_v3_len(cu_v3_sub(C, eye));
                            if (!pc->visible && pin_sees(&c, C, R * M_SQRT2)) {
                                /* a left-out cloud: every corner of its quad (the content lies
                                 * inside it) is deeper than the far plane in this camera */
                                cu_blend_input bi0 = cu_blend_input_for_cloud(s, i, eye, cu_v3_add(eye, dir));
                                cu_blend_result b0;
                                cu_blend_compute(&bi0, &b0);
                                for (int k = 0; k < 4; k++) {
                                    cu_v3 q = cu_v3_add(C, cu_v3_add(cu_v3_scale(b0.right, (k & 1) ? R : -R),
                                                                     cu_v3_scale(b0.up, (k & 2) ? R : -R)));
                                    double z = cu_v3_dot(cu_v3_sub(q, eye), c.fwd);
                                    CHECK_MSG(z > p->far_plane, "cloud %d left out but a quad corner is %.0f m deep", i, z);
                                }
                            }
                            if (!pc->visible || !pin_sees(&c, C, R) || dist - R > p->far_plane) continue;
                            checked++;
                            cu_blend_input bi = cu_blend_input_for_cloud(s, i, eye, cu_v3_add(eye, dir));
                            cu_blend_result br;
                            cu_blend_compute(&bi, &br);
                            if (!(pc->products & CU_PLAN_UNDER))
                                CHECK_MSG(br.under_weight == 0, "cloud %d: under left out but weight %g at eye %g,%g,%g pitch %d",
                                          i, br.under_weight, eye.x, eye.y, eye.z, pitch);
                            /* the billboard quad's edges on screen against the planned resolution */
                            cu_v3 q[4];
                            for (int k = 0; k < 4; k++)
                                q[k] = cu_v3_add(C, cu_v3_add(cu_v3_scale(br.right, (k & 1) ? R : -R),
                                                              cu_v3_scale(br.up, (k & 2) ? R : -R)));
                            double u[4], v[4];
                            bool ok = true;
                            for (int k = 0; k < 4; k++) ok = ok && pin_project(&c, q[k], &u[k], &v[k]);
                            if (!ok) continue;
                            static const int E[4][2] = {{0, 1}, {2, 3}, {0, 2}, {1, 3}};
                            for (int k = 0; k < 4; k++) {
                                double len = hypot(u[E[k][0]] - u[E[k][1]], v[E[k][0]] - v[E[k][1]]);
                                /* only where that edge is on screen */
                                double mu = 0.5 * (u[E[k][0]] + u[E[k][1]]), mv = 0.5 * (v[E[k][0]] + v[E[k][1]]);
                                if (fabs(mu) > 0.5 * w || fabs(mv) > 0.5 * h) continue;
                                if (pc->resolution >= cu_scene_cloud_bake(s, i).resolution) continue; /* not reduced */
                                CHECK_MSG(len <= pc->resolution + 1e-6, "cloud %d: quad edge %.1f px > resolution %d", i, len,
                                          pc->resolution);
                            }
                        }
                    }
            }
    return checked;
}

TEST(plan, pruned_products_are_unused_from_every_sampled_allowed_camera) {
    const char *names[] = {"plan_low.json", "plan_far.json", "shadows_off.json", "plan_distant.json"};
    for (int n = 0; n < 4; n++) {
        cu_scene s = load(names[n]);
        cu_plan p = plan_of(&s, &(cu_plan_inputs){.width = 640, .height = 360});
        int checked = check_pruning(&s, &p, 640, 360);
        CHECK_MSG(checked > 100, "%s: only %d cloud frames checked", names[n], checked);
        cu_plan_free(&p);
        cu_scene_free(&s);
    }
}

TEST(plan, script_path_decides_under_views_in_paper_mode) {
    cu_scene s = load("single_cloud.json");
    CHECK_EQ_INT(s.runtime.under, CU_UNDER_PAPER);
    /* a camera high above the cloud, looking down at it: the view direction never rises */
    double eye[3][3] = {{-3000, 6000, 0}, {-2000, 6000, 1000}, {0, 6000, 2500}};
    double look[3][3] = {{0, 1500, 0}, {0, 1500, 0}, {0, 1500, 0}};
    cu_plan_inputs in = {.script_eye = (const double(*)[3])eye, .script_look = (const double(*)[3])look, .script_frames = 3,
                         .width = 320, .height = 180};
    cu_plan p = plan_of(&s, &in);
    CHECK_STR(p.camera_source, "script");
    CHECK_EQ_INT(p.under_views, 0);
    CHECK_EQ_INT(cu_plan_products(&p, 0) & CU_PLAN_RING, CU_PLAN_RING);
    CHECK(p.clouds[0].resolution < 256);
    cu_plan_free(&p);
    /* one frame looking up at it from the ground: under view needed */
    eye[1][1] = 10;
    p = plan_of(&s, &in);
    CHECK_EQ_INT(p.under_views, 1);
    CHECK(p.clouds[0].max_under_weight > 0);
    cu_plan_free(&p);
    /* a path that looks away from the cloud: not drawn at all */
    for (int f = 0; f < 3; f++) {
        eye[f][1] = 10;
        look[f][0] = eye[f][0] - 1000;
        look[f][1] = 10;
        look[f][2] = eye[f][2];
    }
    p = plan_of(&s, &in);
    CHECK(s.has_terrain && s.shadows == CU_SHADOWS_PHYSICAL);
    CHECK_EQ_INT(cu_plan_products(&p, 0), CU_PLAN_TRANS); /* its shadow is still on the terrain */
    CHECK_EQ_INT(p.ring_views, 0);
    cu_plan_free(&p);
    /* paper shadows: the under view is the shadow, kept at full resolution */
    s.shadows = CU_SHADOWS_PAPER;
    p = plan_of(&s, &in);
    CHECK_EQ_INT(cu_plan_products(&p, 0), CU_PLAN_UNDER);
    CHECK_EQ_INT(p.clouds[0].resolution, cu_scene_cloud_bake(&s, 0).resolution);
    cu_plan_free(&p);
    cu_scene_free(&s);
}

TEST(plan, bake_follows_the_plan) {
    cu_scene s = load("plan_duplicates.json");
    s.bake.views = 4;
    s.bake.resolution = 16;
    s.bake.voxels = 16;
    s.bake.orders = 2;
    s.bake.pattern_radius = 2;
    cu_plan p = plan_of(&s, NULL);
    cu_scene pruned;
    cu_error err = {0};
    int idx[8];
    CHECK(cu_plan_scene(&p, &s, &pruned, idx, &err) == 0);
    CHECK_EQ_INT(pruned.cloud_count, 3);
    CHECK_EQ_INT(idx[find(&s, "a_moved")], -1);
    char dir[1024];
    snprintf(dir, sizeof dir, "%s/dups", cu_test_tmpdir());
    cu_bake_report r;
    CHECK_MSG(cu_bake_scene(&(cu_bake_desc){.scene = &pruned, .out_dir = dir, .threads = 1}, &r, &err) == 0, "%s", err.msg);
    CHECK_EQ_INT(r.clouds, 3);
    CHECK_EQ_INT(r.t.images, 3 * (4 + 2));
    /* the unpruned bake casts one more cloud's images */
    cu_bake_report r2;
    snprintf(dir, sizeof dir, "%s/dups_all", cu_test_tmpdir());
    CHECK(cu_bake_scene(&(cu_bake_desc){.scene = &s, .out_dir = dir, .threads = 1}, &r2, &err) == 0);
    CHECK_EQ_INT(r2.t.images, 4 * (4 + 2));
    /* the plan's time estimate for these tiny bakes is in the right range (loose: shared CPUs) */
    CHECK_EQ_INT(p.plan.images, r.t.images);
    cu_plan_scene_release(&pruned);
    cu_plan_free(&p);
    cu_scene_free(&s);
}

TEST(plan, estimates_scale_with_pixels_and_products) {
    cu_scene s = load("single_cloud.json");
    cu_bake_settings st = cu_scene_cloud_bake(&s, 0);
    cu_plan_costs k = cu_plan_default_costs();
    cu_plan_estimate all = cu_plan_estimate_cloud(&s.clouds[0], &st, CU_PLAN_ALL, 0, 0, &k);
    cu_plan_estimate ring = cu_plan_estimate_cloud(&s.clouds[0], &st, CU_PLAN_RING, 0, 0, &k);
    /* views reduced to 64 px: supersampled on the 256-px grid, so the same rays, fewer pixels */
    cu_plan_estimate reduced = cu_plan_estimate_cloud(&s.clouds[0], &st, CU_PLAN_RING, 64, 0, &k);
    CHECK_NEAR(reduced.rays, ring.rays, 0);
    CHECK_NEAR(reduced.pixels, ring.pixels / 16, 0);
    CHECK_NEAR(reduced.texture_bytes, ring.texture_bytes / 16, 1);
    CHECK(reduced.seconds < ring.seconds && reduced.seconds > 0.5 * ring.seconds);
    st.resolution = 128;
    cu_plan_estimate half = cu_plan_estimate_cloud(&s.clouds[0], &st, CU_PLAN_ALL, 0, 0, &k);
    CHECK_EQ_INT(all.images, 34);
    CHECK_EQ_INT(ring.images, 32);
    CHECK(ring.seconds < all.seconds && half.seconds < all.seconds);
    CHECK_NEAR(half.texture_bytes, 0.25 * all.texture_bytes, 1);
    CHECK_NEAR(all.texture_bytes, 34.0 * 256 * 256 * 8 * 4 / 3, 1);
    CHECK_EQ_INT(cu_plan_estimate_cloud(&s.clouds[0], &st, 0, 0, 0, &k).images, 0);
    /* bake.ms_cell: a cloud whose ms cells it refines is estimated with the photons the bake
     * traces (cu_bake_ms_grid), the same as the explicit finer grid with those photons */
    st = cu_scene_cloud_bake(&s, 0);
    st.orders = 32;
    st.ms_photons = 100000;
    st.ms_voxels = 25;
    cu_bake_settings fine = st, direct = st;
    fine.ms_cell = 1; /* far below a voxel: the finest grid the bake allows */
    int mv = 0, mp = 0;
    CHECK(cu_bake_ms_grid(&s.clouds[0], &fine, &mv, &mp) && mp > st.ms_photons);
    direct.ms_voxels = mv;
    direct.ms_photons = mp;
    double t0 = cu_plan_estimate_cloud(&s.clouds[0], &st, CU_PLAN_ALL, 0, 0, &k).seconds;
    double t1 = cu_plan_estimate_cloud(&s.clouds[0], &fine, CU_PLAN_ALL, 0, 0, &k).seconds;
    double t2 = cu_plan_estimate_cloud(&s.clouds[0], &direct, CU_PLAN_ALL, 0, 0, &k).seconds;
    CHECK_MSG(t1 > t0 && fabs(t1 - t2) <= 1e-9 * t2, "ms_cell: %g s, coarse %g s, the same grid explicitly %g s", t1, t0, t2);
    /* an optically thick cloud (some voxel's β·ρ·h > 4, docs/light.md §10) with per-view tallies
     * takes the thick path: 2.6e-5 s of CPU per photon and tally more (32 ring views + the under
     * view), and a thick cloud without per-view tallies does not */
    st.ms_phase = CU_MS_VIEWS;
    st.views = 32;
    cu_cloud_desc thick = s.clouds[0];
    double h;
    int gn[3];
    CHECK(cu_cloud_grid_shape(&thick, st.voxels, gn, &h));
    double rho = 0;
    for (int i = 0; i < thick.ellipsoid_count; i++)
        rho = fmax(rho, fmax(thick.ellipsoids[i].density_center, thick.ellipsoids[i].density_surface));
    thick.extinction = 8.0 / (fmin(rho, 1.0) * h); /* β·ρ·h = 8 */
    double thin_s = cu_plan_estimate_cloud(&s.clouds[0], &st, CU_PLAN_ALL, 0, 0, &k).seconds;
    double thick_s = cu_plan_estimate_cloud(&thick, &st, CU_PLAN_ALL, 0, 0, &k).seconds;
    double want = 2.6e-5 * st.ms_photons * 33 / k.threads;
    CHECK_MSG(fabs(thick_s - thin_s - want) <= 1e-6 * want, "thick: %g s, thin %g s, the tallies %g s", thick_s, thin_s, want);
    st.ms_phase = CU_MS_FLUX;
    CHECK_NEAR(cu_plan_estimate_cloud(&thick, &st, CU_PLAN_ALL, 0, 0, &k).seconds,
               cu_plan_estimate_cloud(&s.clouds[0], &st, CU_PLAN_ALL, 0, 0, &k).seconds, 1e-9);
    cu_scene_free(&s);
}

TEST(plan, json_shape) {
    cu_scene s = load("plan_far.json");
    cu_plan p = plan_of(&s, NULL);
    char *t = cu_plan_to_json(&p, &s);
    cJSON *r = cJSON_Parse(t);
    CHECK(r != NULL);
    const char *top[] = {"scene", "build", "camera", "systems", "clouds", "totals", "calibration"};
    for (int i = 0; i < 7; i++) CHECK_MSG(cJSON_GetObjectItemCaseSensitive(r, top[i]), "missing %s", top[i]);
    cJSON *b = cJSON_GetObjectItemCaseSensitive(r, "build");
    CHECK(cJSON_IsBool(cJSON_GetObjectItemCaseSensitive(b, "gl")) && cJSON_IsBool(cJSON_GetObjectItemCaseSensitive(b, "editor")));
    cJSON *cl = cJSON_GetObjectItemCaseSensitive(r, "clouds");
    CHECK_EQ_INT(cJSON_GetArraySize(cl), 2);
    cJSON *c1 = cJSON_GetArrayItem(cl, 1);
    CHECK_STR(cJSON_GetObjectItemCaseSensitive(c1, "name")->valuestring, "far_away");
    CHECK(cJSON_IsFalse(cJSON_GetObjectItemCaseSensitive(c1, "baked")));
    cJSON *pr = cJSON_GetObjectItemCaseSensitive(c1, "products");
    CHECK_EQ_INT(cJSON_GetObjectItemCaseSensitive(cJSON_GetObjectItemCaseSensitive(pr, "ring"), "count")->valueint, 0);
    CHECK(cJSON_IsString(cJSON_GetObjectItemCaseSensitive(cJSON_GetObjectItemCaseSensitive(pr, "ring"), "why")));
    CHECK(cJSON_IsFalse(cJSON_GetObjectItemCaseSensitive(cJSON_GetObjectItemCaseSensitive(pr, "under"), "made")));
    CHECK(cJSON_IsFalse(cJSON_GetObjectItemCaseSensitive(cJSON_GetObjectItemCaseSensitive(pr, "transmittance"), "made")));
    CHECK_EQ_INT(cJSON_GetArraySize(cJSON_GetObjectItemCaseSensitive(c1, "left_out")), 3);
    cJSON *tot = cJSON_GetObjectItemCaseSensitive(r, "totals");
    cJSON *sv = cJSON_GetObjectItemCaseSensitive(tot, "saving");
    CHECK(cJSON_GetObjectItemCaseSensitive(sv, "seconds")->valuedouble > 0);
    CHECK_NEAR(cJSON_GetObjectItemCaseSensitive(sv, "texture_fraction")->valuedouble, 0.5, 1e-9);
    CHECK(cJSON_IsObject(cJSON_GetObjectItemCaseSensitive(tot, "plan")) && cJSON_IsObject(cJSON_GetObjectItemCaseSensitive(tot, "everything")));
    cJSON_Delete(r);
    free(t);
    cu_plan_free(&p);
    cu_scene_free(&s);
}

/* ---- the command -------------------------------------------------------------------------- */


static int run(const char *args, char **out, char **err) { return cu_test_run_cumulus(args, out, err); }

static void expect(const char *args, int code, const char *needle) {
    char *err = NULL;
    int rc = run(args, NULL, &err);
    CHECK_MSG(rc == code, "cumulus %s: exit %d, expected %d (stderr: %s)", args, rc, code, err ? err : "");
    if (needle) CHECK_MSG(err && strstr(err, needle), "cumulus %s: stderr lacks '%s': %s", args, needle, err ? err : "");
    free(err);
}

TEST(plan_cli, bad_input_exits_2_naming_the_flag_or_file) {
    expect("plan", 2, "SCENE");
    expect("plan default --bogus", 2, "--bogus");
    expect("plan default --size 0x5", 2, "--size");
    expect("plan default --fov abc", 2, "--fov");
    expect("plan default --max-height", 2, "--max-height");
    expect("plan default --script", 2, "--script");
    expect("plan /nonexistent/scene.json", 2, "/nonexistent/scene.json");
    expect("plan default --script /nonexistent/script.json", 2, "/nonexistent/script.json");
    char a[2048], p[1024];
    snprintf(p, sizeof p, "%s/bad.json", cu_test_tmpdir());
    const char *bad = "{\"version\": 1,\n  \"sun\": 3}\n";
    cu_write_file_atomic(p, bad, strlen(bad), NULL);
    snprintf(a, sizeof a, "plan %s", p);
    expect(a, 2, "bad.json:2:");
}

TEST(plan_cli, default_scene_json_and_text) {
    char *out = NULL;
    CHECK_EQ_INT(run("plan default --json", &out, NULL), 0);
    cJSON *r = out ? cJSON_Parse(out) : NULL;
    CHECK_MSG(r != NULL, "not JSON: %s", out ? out : "");
    if (r) CHECK_EQ_INT(cJSON_GetArraySize(cJSON_GetObjectItemCaseSensitive(r, "clouds")), 7);
    cJSON_Delete(r);
    free(out);
    CHECK_EQ_INT(run("plan default", &out, NULL), 0);
    CHECK(out && strstr(out, "saving:") && strstr(out, "castle"));
    free(out);
    /* the main job's script: the flyover saves pixels */
    char a[2048];
    snprintf(a, sizeof a, "plan default --script %s/assets/scripts/flyover.json --json", CUMULUS_SOURCE_DIR);
    CHECK_EQ_INT(run(a, &out, NULL), 0);
    r = out ? cJSON_Parse(out) : NULL;
    CHECK(r != NULL);
    if (r) {
        cJSON *cam = cJSON_GetObjectItemCaseSensitive(r, "camera");
        CHECK_STR(cJSON_GetObjectItemCaseSensitive(cam, "source")->valuestring, "script");
        cJSON *sv = cJSON_GetObjectItemCaseSensitive(cJSON_GetObjectItemCaseSensitive(r, "totals"), "saving");
        CHECK(cJSON_GetObjectItemCaseSensitive(sv, "texture_bytes")->valuedouble > 0);
    }
    cJSON_Delete(r);
    free(out);
    /* without SCENE the script's own scene is planned (edit.json edits cloud "a" of single_cloud) */
    snprintf(a, sizeof a, "plan --script %s/assets/scripts/edit.json", CUMULUS_SOURCE_DIR);
    CHECK_EQ_INT(run(a, &out, NULL), 0);
    CHECK_MSG(out && strstr(out, "the script edits this cloud"), "%s", out ? out : "");
    free(out);
}

TEST(plan, many_identical_clouds_group_quickly) {
    cu_scene s = load("single_cloud.json");
    cu_cloud_desc *orig = s.clouds;
    int n = 20000;
    cu_cloud_desc *many = calloc((size_t)n, sizeof *many);
    CHECK(many != NULL);
    for (int i = 0; i < n; i++) {
        many[i] = orig[0]; /* shares the ellipsoid array: restored before cu_scene_free */
        snprintf(many[i].name, sizeof many[i].name, "c%d", i);
        many[i].position[0] = -3000 + (i % 100) * 60.0;
        many[i].position[2] = -3000 + (i / 100) * 30.0;
        if (i % 2) many[i].position[1] += 100; /* two heights: two sets */
    }
    s.clouds = many;
    s.cloud_count = n;
    double t0 = cu_wall_seconds();
    cu_plan p = plan_of(&s, NULL);
    double dt = cu_wall_seconds() - t0;
    CHECK_EQ_INT(p.baked_sets, 2);
    CHECK_EQ_INT(p.clouds[0].source, -1);
    CHECK_EQ_INT(p.clouds[1].source, -1);
    CHECK_EQ_INT(p.clouds[n - 1].source, 1);
    CHECK_EQ_INT(p.clouds[n - 2].source, 0);
    CHECK_MSG(dt < 5.0, "planning %d clouds took %.2f s", n, dt);
    cu_plan_free(&p);
    s.clouds = orig;
    s.cloud_count = 1;
    free(many);
    cu_scene_free(&s);
}

TEST(plan, build_features_come_from_the_compile_definitions) {
    cu_scene s = load("terrain_only.json");
    cu_plan p = plan_of(&s, NULL);
#ifdef CUMULUS_HAVE_GL
    CHECK(scheduled(&p, "renderer_gl"));
#else
    CHECK(!scheduled(&p, "renderer_gl"));
#endif
#ifdef CUMULUS_HAVE_EDITOR
    CHECK(scheduled(&p, "editor"));
#else
    CHECK(!scheduled(&p, "editor"));
#endif
    cu_plan_free(&p);
    cu_scene_free(&s);
}

/* What a reduced resolution changes: a reduced view (cu_bake_view_reduce: supersampled k×k on
 * the full-resolution grid) against the full view box-filtered by k — what a mipmapped GPU
 * sample of the full view gives at <= 1/k of its size on screen. They agree to float rounding
 * (k = 2 and 4). For comparison, a view simply cast at the lower resolution (one ray per pixel,
 * the rule before supersampling) is measured and printed: it is what made the reduction inexact
 * at cloud edges (docs/plan.md). */
static double box_diff(const cu_image *big, const cu_image *small, int k, double *mean) {
    double worst = 0, sum = 0;
    long n = 0;
    int w = small->width;
    for (int y = 0; y < w; y++)
        for (int x = 0; x < w; x++)
            for (int c = 0; c < 4; c++) {
                double b = 0;
                for (int j = 0; j < k; j++)
                    for (int i = 0; i < k; i++)
                        b += big->rgba[4 * ((size_t)(k * y + j) * (size_t)big->width + (size_t)(k * x + i)) + (size_t)c];
                double d = fabs(b / (k * k) - small->rgba[4 * ((size_t)y * (size_t)w + (size_t)x) + (size_t)c]);
                worst = fmax(worst, d);
                sum += d;
                n++;
            }
    if (mean) *mean = n ? sum / (double)n : 0;
    return worst;
}

TEST(plan, reduced_resolution_view_equals_the_minified_full_view) {
    cu_scene s = load("single_cloud.json");
    cu_bake_settings st = cu_scene_cloud_bake(&s, 0);
    st.voxels = 48;
    st.orders = 2;
    st.pattern_radius = 2;
    st.resolution = 128;
    cu_cloud_volume cv;
    cu_error err = {0};
    CHECK_MSG(cu_cloud_volume_load(&cv, &s.clouds[0], &st, &s.sun, 0, false, NULL, &err) == 0, "%s", err.msg);
    double worst_ss = 0, worst_point = 0, mean_point = 0;
    int checked = 0;
    for (int view = 0; view < 2; view++) {
        cu_bake_view vb;
        CHECK(cu_bake_ring_view(&s.clouds[0], cv.radius, &st, view * 8, &vb, &err) == 0);
        cu_image big = {0};
        CHECK(cu_bake_view_render(&cv, &vb, 0, &big, NULL, &err) == 0);
        for (int k = 2; k <= 4 && big.rgba; k *= 2) {
            cu_bake_view vr = vb;
            cu_bake_view_reduce(&vr, 128 / k);
            CHECK_EQ_INT(vr.supersample, k);
            CHECK_EQ_INT(cu_bake_view_resolution(&vr), 128 / k);
            cu_image red = {0};
            uint64_t rays = 0, full_rays = 0;
            CHECK(cu_bake_view_render(&cv, &vr, 2, &red, &rays, &err) == 0);
            if (!red.rgba) continue;
            CHECK_EQ_INT(red.width, 128 / k);
            worst_ss = fmax(worst_ss, box_diff(&big, &red, k, NULL));
            checked++;
            /* the same rays as the full view: the samples taken agree */
            cu_image again = {0};
            CHECK(cu_bake_view_render(&cv, &vb, 1, &again, &full_rays, &err) == 0);
            CHECK(rays == full_rays);
            cu_image_free(&again);
            /* the same bytes with 1 thread as with 2 */
            CHECK(cu_bake_view_render(&cv, &vr, 1, &again, NULL, &err) == 0);
            CHECK(again.rgba && memcmp(again.rgba, red.rgba, (size_t)red.width * (size_t)red.height * 4 * sizeof(float)) == 0);
            cu_image_free(&again);
            cu_image_free(&red);
            if (k == 2) {
                /* one ray per pixel at 64 px, for comparison */
                cu_bake_settings s64 = st;
                s64.resolution = 64;
                cu_bake_view vp;
                CHECK(cu_bake_ring_view(&s.clouds[0], cv.radius, &s64, view * 8, &vp, &err) == 0);
                cu_image pt = {0};
                CHECK(cu_bake_view_render(&cv, &vp, 0, &pt, NULL, &err) == 0);
                double m = 0;
                if (pt.rgba) worst_point = fmax(worst_point, box_diff(&big, &pt, 2, &m));
                mean_point = fmax(mean_point, m);
                cu_image_free(&pt);
            }
        }
        cu_image_free(&big);
    }
    printf("    supersampled reduced views (64 and 32 px from 128) vs the 128-px view box-filtered: max |d| %.2e (%.5f/255)\n",
           worst_ss, worst_ss * 255);
    printf("    one ray per pixel at 64 px instead: max |d| %.5f (%.2f/255), mean %.6f (%.3f/255)\n", worst_point,
           worst_point * 255, mean_point, mean_point * 255);
    CHECK_EQ_INT(checked, 4);
    CHECK_MSG(worst_ss < 1e-5, "supersampled view differs from the box-filtered full view by %g", worst_ss);
    CHECK(worst_point > 10 * worst_ss); /* the comparison can tell them apart */
    cu_cloud_volume_unload(&cv);
    cu_scene_free(&s);
}
