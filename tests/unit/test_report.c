/* test_report.c — the report's metrics, Pareto front, writers (docs/accuracy.md), and `cumulus report
 * --quick` end to end (case report_quick_cli, run by ctest as test_report_quick with CUMULUS_BIN).
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "core/util.h"
#include "report/report.h"
#include "tests/test.h"

static void fill(cu_image *img, int w, int h, float v, float a) {
    cu_image_alloc(img, w, h);
    for (int i = 0; i < w * h; i++) {
        for (int k = 0; k < 3; k++) img->rgba[4 * i + k] = v * (float)((i * 7) % 13) / 13.0f;
        img->rgba[4 * i + 3] = a;
    }
}

TEST(report, metrics_identical_and_known) {
    const int w = 16, h = 16, n = w * h;
    cu_image t;
    fill(&t, w, h, 0.5f, 0.8f);
    float *rad = malloc(sizeof(float) * 3 * (size_t)n), *al = malloc(sizeof(float) * (size_t)n), *se = calloc(3 * (size_t)n, sizeof(float));
    for (int i = 0; i < n; i++) {
        for (int k = 0; k < 3; k++) rad[3 * i + k] = t.rgba[4 * i + k];
        al[i] = 0.8f;
    }
    cu_report_metrics m;
    cu_report_compare(&t, rad, al, se, &m);
    CHECK(m.finite);
    CHECK_NEAR(m.rmse_rad, 0, 1e-12);
    CHECK_NEAR(m.rmse_alpha, 0, 1e-12);
    CHECK_NEAR(m.rel_mean, 0, 1e-12);
    CHECK_NEAR(m.ssim, 1, 1e-9);
    /* a constant offset of 0.1 in every channel and 0.2 in alpha */
    for (int i = 0; i < n; i++) {
        for (int k = 0; k < 3; k++) t.rgba[4 * i + k] += 0.1f;
        t.rgba[4 * i + 3] = 1.0f;
    }
    cu_report_compare(&t, rad, al, se, &m);
    CHECK_NEAR(m.rmse_rad, 0.1, 1e-6);
    CHECK_NEAR(m.rmse_alpha, 0.2, 1e-6);
    CHECK(m.rel_mean > 0);
    CHECK(m.ssim < 1 && m.ssim > 0);
    /* reference noise is taken out: se = 0.1 everywhere explains the whole error */
    for (int i = 0; i < 3 * n; i++) se[i] = 0.1f;
    cu_report_compare(&t, rad, al, se, &m);
    CHECK_NEAR(m.rmse_rad_nc, 0, 2e-4);
    /* NaN in the test image is flagged */
    t.rgba[5] = NAN;
    cu_report_compare(&t, rad, al, NULL, &m);
    CHECK(!m.finite);
    cu_image_free(&t);
    free(rad);
    free(al);
    free(se);
}

TEST(report, ssim_structure) {
    const int w = 32, h = 32;
    float *a = malloc(sizeof(float) * (size_t)w * (size_t)h), *b = malloc(sizeof(float) * (size_t)w * (size_t)h), *c = malloc(sizeof(float) * (size_t)w * (size_t)h);
    for (int y = 0; y < h; y++)
        for (int x = 0; x < w; x++) {
            a[y * w + x] = (x / 4 + y / 4) % 2 ? 1.0f : 0.0f; /* checkerboard */
            b[y * w + x] = a[y * w + x] * 0.9f + 0.05f;        /* same structure, contrast changed */
            c[y * w + x] = 0.5f;                               /* same mean, no structure */
        }
    double sab = cu_report_ssim(a, b, w, h), sac = cu_report_ssim(a, c, w, h);
    CHECK_NEAR(cu_report_ssim(a, a, w, h), 1, 1e-12);
    CHECK(sab > 0.9);
    CHECK(sac < 0.1);
    free(a);
    free(b);
    free(c);
}

TEST(report, pareto_front) {
    const double x[] = {1, 2, 3, 4, 2, 5, NAN};
    const double y[] = {5, 3, 4, 1, 3, 0.5, 0.1};
    bool on[7];
    int k = cu_report_pareto(x, y, 7, on);
    /* (1,5) (2,3) (4,1) (5,0.5) are non-dominated; (3,4) is dominated by (2,3); the duplicate (2,3)
     * is not counted twice; NaN is never on the front */
    CHECK_EQ_INT(k, 4);
    CHECK(on[0] && on[1] && !on[2] && on[3] && !on[4] && on[5] && !on[6]);
}

TEST(report, svg_and_csv_check) {
    char svg[512], csv[512];
    cu_path_join(svg, sizeof svg, cu_test_tmpdir(), "p.svg");
    cu_path_join(csv, sizeof csv, cu_test_tmpdir(), "p.csv");
    const double x[] = {0.01, 0.1, 1}, y[] = {0.5, 0.1, 0.2};
    const char *labels[] = {"a", "b<c", "d"};
    cu_report_series s = {.name = "s", .x = x, .y = y, .labels = labels, .n = 3};
    cu_error err = {0};
    CHECK_EQ_INT(cu_report_plot_svg(svg, "t", "x", "y", &s, 1, &err), 0);
    char *text = cu_read_file(svg, NULL, 1 << 20, &err);
    CHECK(text && strstr(text, "<svg") && strstr(text, "class=\"pareto\"") && strstr(text, "b&lt;c"));
    /* two of the three points are on the front */
    int rings = 0;
    for (const char *p = text; p && (p = strstr(p, "class=\"front\"")); p++) rings++;
    CHECK_EQ_INT(rings, 2);
    free(text);
    const char *good = "a,b,c\nx,1,2.5\ny,3,-4e-3\n";
    CHECK_EQ_INT(cu_write_file_atomic(csv, good, strlen(good), &err), 0);
    const char *cols[] = {"b", "c"};
    CHECK_EQ_INT(cu_report_csv_check(csv, 2, cols, 2, &err), 0);
    CHECK_EQ_INT(cu_report_csv_check(csv, 3, cols, 2, &err), CU_EXIT_CHECK);
    const char *ragged = "a,b,c\nx,1\n";
    CHECK_EQ_INT(cu_write_file_atomic(csv, ragged, strlen(ragged), &err), 0);
    CHECK_EQ_INT(cu_report_csv_check(csv, 1, cols, 2, &err), CU_EXIT_CHECK);
    CHECK(strstr(err.msg, ":2:") != NULL);
    const char *nan = "a,b,c\nx,nan,1\n";
    CHECK_EQ_INT(cu_write_file_atomic(csv, nan, strlen(nan), &err), 0);
    CHECK_EQ_INT(cu_report_csv_check(csv, 1, cols, 2, &err), CU_EXIT_CHECK);
}

/* End to end: the binary, --quick, then the CSVs and plots checked here independently. */
TEST(report, quick_cli) {
    const char *bin = getenv("CUMULUS_BIN");
    if (!bin) SKIP("CUMULUS_BIN not set");
    char out[512], cmd[2048];
    cu_path_join(out, sizeof out, cu_test_tmpdir(), "quick");
    /* the embedded scene (no SCENE argument): its cloud 0 is lumpy and yawed, so a mirrored or
     * rotated billboard fails the report's own baked-position check */
    snprintf(cmd, sizeof cmd, "'%s' report --out '%s' --quick --threads 2 --no-progress", bin, out);
    int rc = system(cmd);
    CHECK_MSG(rc == 0, "%s: status %d", cmd, rc);
    const char *cols[] = {"rel_rmse", "rmse_rad", "rmse_alpha", "rel_mean", "ssim", "bake_s", "frame_ms", "mem_bytes"};
    for (int i = 0; cu_report_sweeps[i]; i++) {
        char f[1024], name[64];
        cu_error err = {0};
        snprintf(name, sizeof name, "%s.csv", cu_report_sweeps[i]);
        cu_path_join(f, sizeof f, out, name);
        if (strcmp(cu_report_sweeps[i], "orders_tau") == 0) {
            const char *tc[] = {"tau", "ref_mean", "bake_mean", "ref_share", "bake_share", "bake_over_ref"};
            CHECK_MSG(cu_report_csv_check(f, 2, tc, 6, &err) == 0, "%s", err.msg);
            continue;
        }
        CHECK_MSG(cu_report_csv_check(f, 2, cols, 8, &err) == 0, "%s", err.msg);
        snprintf(name, sizeof name, "%s.svg", cu_report_sweeps[i]);
        cu_path_join(f, sizeof f, out, name);
        char *svg = cu_read_file(f, NULL, 1 << 22, &err);
        CHECK_MSG(svg && strstr(svg, "</svg>") && strstr(svg, "<circle"), "%s: not a plot", f);
        free(svg);
    }
    char f[1024];
    cu_error err = {0};
    cu_path_join(f, sizeof f, out, "index.html");
    char *html = cu_read_file(f, NULL, 1 << 20, &err);
    CHECK(html && strstr(html, "pareto.svg") && strstr(html, "n.csv"));
    free(html);
    /* bad input: exit 2 naming the flag */
    snprintf(cmd, sizeof cmd, "'%s' report --quick 2>/dev/null", bin);
    rc = system(cmd);
    CHECK_MSG(WIFEXITED(rc) && WEXITSTATUS(rc) == 2, "no --out: status %d", rc);
    snprintf(cmd, sizeof cmd, "'%s' report --out '%s' --cloud 99 2>/dev/null", bin, out);
    rc = system(cmd);
    CHECK_MSG(WIFEXITED(rc) && WEXITSTATUS(rc) == 2, "--cloud 99: status %d", rc);
}
