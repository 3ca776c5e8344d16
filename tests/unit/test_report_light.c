/* test_report_light.c — the light-model sweep of `cumulus report --light-sweep` (systems/report/report_light.c,
 * docs/accuracy.md "Light models"): the figures' structure, the same error figures on 1 and 2
 * threads, the known cases (the isotropic side view within its bound, the paper model's backlit
 * Henyey–Greenstein view missed), bad lists refused; and `--light-sweep --quick` end to end
 * (case quick_cli, run by ctest as test_report_light_quick with CUMULUS_BIN); the case big and the
 * reference cache (--ref-cache).
 */
#include <dirent.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/wait.h>

#include "core/util.h"
#include "report/report.h"
#include "tests/test.h"

typedef struct scenes {
    cu_scene def, single;
    bool ok;
} scenes;

static void load(scenes *s) {
    cu_error err = {0};
    s->ok = cu_scene_load_default(&s->def, &err) == 0;
    CHECK_MSG(s->ok, "%s", err.msg);
    if (s->ok) s->ok = cu_scene_load_file(&s->single, CUMULUS_SOURCE_DIR "/assets/scenes/single_cloud.json", &err) == 0;
    CHECK_MSG(s->ok, "%s", err.msg);
}

static void unload(scenes *s) {
    cu_scene_free(&s->def);
    cu_scene_free(&s->single);
}

static cu_report_light_desc desc(const scenes *s, const char *out) {
    return (cu_report_light_desc){.scene_cloud = &s->def.clouds[0], .single_cloud = &s->single.clouds[0], .sun = &s->def.sun,
                                  .out_dir = out, .quick = true, .threads = 1, .seed = 1};
}

static const cu_report_light_row *find(const cu_report_light_result *r, const char *cloud, const char *phase, const char *view,
                                       const char *model) {
    for (int i = 0; i < r->nrows; i++)
        if (!strcmp(r->rows[i].cloud, cloud) && !strcmp(r->rows[i].phase, phase) && !strcmp(r->rows[i].view, view) &&
            !strcmp(r->rows[i].model, model))
            return &r->rows[i];
    return NULL;
}

TEST(report_light, figures_threads_and_known_cases) {
    scenes s;
    load(&s);
    if (!s.ok) return;
    char out1[512], out2[512];
    cu_path_join(out1, sizeof out1, cu_test_tmpdir(), "light1");
    cu_path_join(out2, sizeof out2, cu_test_tmpdir(), "light2");
    cu_report_light_desc d = desc(&s, out1);
    d.cases = "single-iso,single-hg";
    d.views = "0,90,below";
    d.models = "paper,views";
    cu_report_light_result r1, r2;
    cu_error err = {0};
    cu_status st = cu_report_light_run(&d, &r1, &err);
    CHECK_MSG(st == 0, "%s", err.msg);
    d.out_dir = out2;
    d.threads = 2;
    cu_status st2 = cu_report_light_run(&d, &r2, &err);
    CHECK_MSG(st2 == 0, "%s", err.msg);
    if (st || st2) return;
    /* structure: 2 cases (single-iso, single-hg) × 2 models × 3 views, in that order */
    CHECK_EQ_INT(r1.nrows, 12);
    CHECK_EQ_INT(r1.nmodels, 2);
    CHECK_STR(r1.rows[0].cloud, "single");
    CHECK_STR(r1.rows[0].phase, "iso");
    CHECK_STR(r1.rows[0].model, "paper");
    CHECK_STR(r1.rows[2].view, "below");
    CHECK_STR(r1.rows[11].phase, "hg");
    CHECK_STR(r1.rows[11].model, "views");
    for (int i = 0; i < r1.nrows; i++) {
        const cu_report_light_row *a = &r1.rows[i], *b = &r2.rows[i];
        CHECK_MSG(isfinite(a->ratio) && a->ratio > 0 && isfinite(a->block_rmse) && isfinite(a->net_rmse) && a->pixels > 100 &&
                      a->blocks >= 4 && a->net_rmse <= a->block_rmse && a->bake_s >= a->light_s && a->light_s > 0,
                  "row %d (%s %s %s %s): ratio %g, rmse %g, net %g, %d px, %d blocks", i, a->cloud, a->phase, a->view, a->model,
                  a->ratio, a->block_rmse, a->net_rmse, a->pixels, a->blocks);
        CHECK_NEAR(a->abslog, fabs(log(a->ratio)), 1e-12);
        CHECK(a->met == (a->abslog <= 0.08 && a->net_rmse <= 0.15));
        /* 1 and 2 threads: the same error figures, bit for bit */
        CHECK_MSG(a->ref_mean == b->ref_mean && a->bake_mean == b->bake_mean && a->block_rmse == b->block_rmse &&
                      a->ref_noise == b->ref_noise && a->met == b->met,
                  "row %d differs with 2 threads: %.17g vs %.17g", i, a->bake_mean, b->bake_mean);
    }
    /* known cases (docs/light.md §10): isotropic scattering seen from the side is right with the
     * photons (measured ×1.007, net block RMSE 0.010 at 64×48, 32 spp); bound |log| 0.05, RMSE 0.10 */
    const cu_report_light_row *iso = find(&r1, "single", "iso", "90", "views");
    CHECK(iso && iso->abslog <= 0.05 && iso->net_rmse <= 0.10 && iso->met);
    /* the paper model toward the sun through a Henyey–Greenstein cloud is far too dark (measured ×0.66) */
    const cu_report_light_row *back = find(&r1, "single", "hg", "0", "paper");
    CHECK(back && !back->met && back->ratio < 0.8);
    CHECK_MSG(back && back->abslog > 0.08, "paper, HG, toward the sun: |log| %g", back ? back->abslog : -1);
    /* views meets both targets there (measured ×1.03) */
    const cu_report_light_row *vb = find(&r1, "single", "hg", "0", "views");
    CHECK(vb && vb->met);
    /* the files */
    char f[1024];
    cu_path_join(f, sizeof f, out1, "light_sweep.csv");
    const char *cols[] = {"ref_mean", "bake_mean", "ratio", "abslog", "block_rmse", "ref_noise", "net_rmse", "met", "bake_s"};
    CHECK_MSG(cu_report_csv_check(f, 12, cols, 9, &err) == 0, "%s", err.msg);
    const char *names[] = {"light_sweep.json", "light_sweep.md", "light_sweep.svg"};
    const char *needs[] = {"\"pareto\": ", "**missed**", "</svg>"};
    for (int i = 0; i < 3; i++) {
        cu_path_join(f, sizeof f, out1, names[i]);
        char *t = cu_read_file(f, NULL, 1 << 22, &err);
        CHECK_MSG(t && strstr(t, needs[i]), "%s: no %s", f, needs[i]);
        free(t);
    }
    cu_report_light_result_free(&r1);
    cu_report_light_result_free(&r2);
    /* bad lists: refused before any work, naming the flag */
    const struct { const char *models, *cases, *views, *flag; int width; } bad[] = {
        {"paper,bogus", NULL, NULL, "--models", 0}, {"views,views", NULL, NULL, "--models", 0},
        {"trunc0", NULL, NULL, "--models", 0},      {NULL, "single-xx", NULL, "--cases", 0},
        {NULL, "nowhere-cs", NULL, "--cases", 0},   {NULL, "single-cs,", NULL, "--cases", 0},
        {NULL, NULL, "45", "--views", 0},           {NULL, NULL, "0,0", "--views", 0},
        {NULL, NULL, NULL, "--resolution", 30}};
    for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
        cu_report_light_desc b = desc(&s, out1);
        b.models = bad[i].models;
        b.cases = bad[i].cases;
        b.views = bad[i].views;
        b.width = bad[i].width;
        cu_report_light_result r;
        err = (cu_error){0};
        st = cu_report_light_run(&b, &r, &err);
        CHECK_MSG(st == CU_EXIT_INPUT && strstr(err.msg, bad[i].flag), "bad %zu: status %d, '%s'", i, st, err.msg);
    }
    unload(&s);
}

/* The case big (the single cloud ×3 in size at its own β, from the same eyes: docs/light.md §10
 * session 7) and the reference cache. Measured at 64×48, 32 spp: big, CS, 0° ×0.989 and 90°
 * ×1.001 with the per-view tallies looked up from each stretch's midpoint; ×1.054 and ×1.079 with
 * the look from the stretch's start (session 6): bound |log| 0.04. */
TEST(report_light, big_case_and_reference_cache) {
    scenes s;
    load(&s);
    if (!s.ok) return;
    char out[512], cache[512];
    cu_path_join(out, sizeof out, cu_test_tmpdir(), "light_big");
    cu_path_join(cache, sizeof cache, cu_test_tmpdir(), "light_big_refs");
    cu_report_light_desc d = desc(&s, out);
    d.cases = "single-cs,big-cs";
    d.views = "0,90";
    d.models = "views";
    d.threads = 2;
    d.ref_cache = cache;
    cu_report_light_result r1, r2, r3;
    cu_error err = {0};
    cu_status st = cu_report_light_run(&d, &r1, &err);
    CHECK_MSG(st == 0, "%s", err.msg);
    if (st) return;
    CHECK_EQ_INT(r1.nrows, 4);
    const cu_report_light_row *sg = find(&r1, "single", "cs", "90", "views"), *bg = find(&r1, "big", "cs", "90", "views");
    const cu_report_light_row *b0 = find(&r1, "big", "cs", "0", "views");
    CHECK(sg && bg && b0);
    if (!sg || !bg || !b0) return;
    /* three times larger from the same eye: about 9× the pixels (measured 12×) */
    CHECK_MSG(bg->pixels > 8 * sg->pixels, "big %d px, single %d px", bg->pixels, sg->pixels);
    CHECK_MSG(b0->abslog <= 0.04 && bg->abslog <= 0.04, "big, CS: 0° ×%g, 90° ×%g", b0->ratio, bg->ratio);
    /* the second run reads the references back: the same figures bit for bit */
    st = cu_report_light_run(&d, &r2, &err);
    CHECK_MSG(st == 0, "%s", err.msg);
    /* a cache file that does not match (here: cut short) is rendered again and rewritten */
    char f[1200];
    snprintf(f, sizeof f, "%s", cache);
    int nfiles = 0;
    char first[256] = "";
    DIR *dir = opendir(cache);
    for (struct dirent *e; dir && (e = readdir(dir));)
        if (strstr(e->d_name, ".ref") && !strstr(e->d_name, ".tmp")) {
            if (!nfiles++) snprintf(first, sizeof first, "%s", e->d_name);
        }
    if (dir) closedir(dir);
    CHECK_MSG(nfiles == 4, "%d reference files in %s", nfiles, cache);
    if (nfiles > 0) {
        cu_path_join(f, sizeof f, cache, first);
        CHECK(cu_write_file_atomic(f, "REF1", 4, &err) == 0);
    }
    st = st ? st : cu_report_light_run(&d, &r3, &err);
    CHECK_MSG(st == 0, "%s", err.msg);
    if (!st) {
        size_t size = 0;
        char *t = cu_read_file(f, &size, 1 << 24, &err);
        CHECK_MSG(t && size > 4, "%s: %zu bytes after the rerun", f, size);
        free(t);
        for (int i = 0; i < r1.nrows; i++)
            CHECK_MSG(r1.rows[i].ref_mean == r2.rows[i].ref_mean && r1.rows[i].ref_noise == r2.rows[i].ref_noise &&
                          r1.rows[i].bake_mean == r2.rows[i].bake_mean && r1.rows[i].ref_mean == r3.rows[i].ref_mean &&
                          r1.rows[i].ref_noise == r3.rows[i].ref_noise,
                      "row %d: reference mean %.17g, from the cache %.17g, rendered again %.17g", i, r1.rows[i].ref_mean,
                      r2.rows[i].ref_mean, r3.rows[i].ref_mean);
        cu_report_light_result_free(&r2);
        cu_report_light_result_free(&r3);
    }
    cu_report_light_result_free(&r1);
    unload(&s);
}

/* Column index of name in a CSV header line, or -1. */
static int column(const char *header, const char *name) {
    int k = 0;
    size_t n = strlen(name);
    for (const char *p = header; *p; k++) {
        if (!strncmp(p, name, n) && (p[n] == ',' || p[n] == '\n' || !p[n])) return k;
        p = strchr(p, ',');
        if (!p) break;
        p++;
    }
    return -1;
}

/* Field k of a CSV line into dst. */
static void field(const char *line, int k, char *dst, size_t cap) {
    const char *p = line;
    for (int i = 0; i < k && p; i++) {
        p = strchr(p, ',');
        if (p) p++;
    }
    size_t n = 0;
    while (p && p[n] && p[n] != ',' && p[n] != '\n') n++;
    if (n >= cap) n = cap - 1;
    if (p) memcpy(dst, p, n);
    dst[n] = 0;
}

TEST(report_light, quick_cli) {
    const char *bin = getenv("CUMULUS_BIN");
    if (!bin) SKIP("CUMULUS_BIN not set");
    char out[512], cmd[2048];
    cu_path_join(out, sizeof out, cu_test_tmpdir(), "quick");
    snprintf(cmd, sizeof cmd, "'%s' report --light-sweep --quick --out '%s' --threads 2 --no-progress >/dev/null", bin, out);
    int rc = system(cmd);
    CHECK_MSG(rc == 0, "%s: status %d", cmd, rc);
    char f[1024];
    cu_error err = {0};
    cu_path_join(f, sizeof f, out, "light_sweep.csv");
    /* 3 cases (single-iso, single-hg, castle-cs) × 3 models (paper, flux, views) × 8 views */
    const char *cols[] = {"ratio", "abslog", "block_rmse", "net_rmse", "met", "light_s", "bake_s"};
    CHECK_MSG(cu_report_csv_check(f, 72, cols, 7, &err) == 0, "%s", err.msg);
    char *csv = cu_read_file(f, NULL, 1 << 22, &err);
    CHECK(csv);
    if (!csv) return;
    int ccl = column(csv, "cloud"), cph = column(csv, "phase"), cv = column(csv, "view"), cm = column(csv, "model"),
        cl = column(csv, "abslog"), cn = column(csv, "net_rmse"), cmet = column(csv, "met");
    CHECK(ccl >= 0 && cph >= 0 && cv >= 0 && cm >= 0 && cl >= 0 && cn >= 0 && cmet >= 0);
    int rows = 0, seen_iso = 0, seen_back = 0, views_seen[CU_REPORT_LIGHT_VIEWS] = {0};
    for (const char *line = strchr(csv, '\n'); line && line[1]; line = strchr(line + 1, '\n')) {
        const char *l = line + 1;
        char c[32], p[8], v[8], m[16], a[32], n[32], met[4];
        field(l, ccl, c, sizeof c), field(l, cph, p, sizeof p), field(l, cv, v, sizeof v), field(l, cm, m, sizeof m);
        field(l, cl, a, sizeof a), field(l, cn, n, sizeof n), field(l, cmet, met, sizeof met);
        rows++;
        for (int k = 0; k < CU_REPORT_LIGHT_VIEWS; k++)
            if (!strcmp(v, cu_report_light_views[k])) views_seen[k]++;
        if (!strcmp(c, "single") && !strcmp(p, "iso") && !strcmp(v, "90") && strcmp(m, "paper")) {
            seen_iso++;
            CHECK_MSG(atof(a) <= 0.05 && atof(n) <= 0.10 && !strcmp(met, "1"), "isotropic, 90°, %s: |log| %s, net %s, met %s", m, a, n, met);
        }
        if (!strcmp(c, "single") && !strcmp(p, "hg") && !strcmp(v, "0") && !strcmp(m, "paper")) {
            seen_back++;
            CHECK_MSG(!strcmp(met, "0") && atof(a) > 0.08, "paper, HG, toward the sun: |log| %s, met %s", a, met);
        }
    }
    free(csv);
    CHECK_EQ_INT(rows, 72);
    CHECK_EQ_INT(seen_iso, 2);
    CHECK_EQ_INT(seen_back, 1);
    for (int k = 0; k < CU_REPORT_LIGHT_VIEWS; k++) CHECK_EQ_INT(views_seen[k], 9);
    cu_path_join(f, sizeof f, out, "light_sweep.svg");
    char *svg = cu_read_file(f, NULL, 1 << 22, &err);
    CHECK_MSG(svg && strstr(svg, "</svg>") && strstr(svg, "<circle"), "%s: not a plot", f);
    free(svg);
    /* bad flags: exit 2 */
    const char *bad[] = {"--light-sweep --models bogus", "--light-sweep --cases single-xx", "--light-sweep --views 45",
                         "--light-sweep --resolution 30", "--models paper", "--light-sweep --bake-resolution 2"};
    for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
        snprintf(cmd, sizeof cmd, "'%s' report %s --out '%s' 2>/dev/null >/dev/null", bin, bad[i], out);
        rc = system(cmd);
        CHECK_MSG(WIFEXITED(rc) && WEXITSTATUS(rc) == 2, "%s: status %d", bad[i], rc);
    }
}
