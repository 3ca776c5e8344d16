/* report_metrics.c — the error metrics of the report (definitions in report.h), the
 * Pareto front and the CSV well-formedness check. Pure functions of their inputs.
 */
#include <errno.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "core/util.h"
#include "report/report.h"

static float lum3(const float *p) { return 0.2126f * p[0] + 0.7152f * p[1] + 0.0722f * p[2]; }

double cu_report_ssim(const float *a, const float *b, int w, int h) {
    const int win = w >= 8 && h >= 8 ? 8 : (w < h ? w : h), stride = win >= 8 ? 4 : 1;
    if (win <= 0) return 1.0;
    double lmax = 0;
    for (int i = 0; i < w * h; i++) {
        if (isfinite(a[i]) && a[i] > lmax) lmax = a[i];
        if (isfinite(b[i]) && b[i] > lmax) lmax = b[i];
    }
    if (!(lmax > 0)) return 1.0; /* both black */
    const double c1 = (0.01 * lmax) * (0.01 * lmax), c2 = (0.03 * lmax) * (0.03 * lmax);
    double sum = 0;
    int count = 0;
    for (int y0 = 0; y0 + win <= h; y0 += stride) {
        for (int x0 = 0; x0 + win <= w; x0 += stride) {
            double ma = 0, mb = 0, saa = 0, sbb = 0, sab = 0;
            for (int y = y0; y < y0 + win; y++) {
                for (int x = x0; x < x0 + win; x++) {
                    double va = a[y * w + x], vb = b[y * w + x];
                    if (!isfinite(va)) va = 0;
                    if (!isfinite(vb)) vb = 0;
                    ma += va; mb += vb; saa += va * va; sbb += vb * vb; sab += va * vb;
                }
            }
            double nn = (double)win * win;
            ma /= nn; mb /= nn;
            double va = fmax(0, saa / nn - ma * ma), vb = fmax(0, sbb / nn - mb * mb), cov = sab / nn - ma * mb;
            sum += ((2 * ma * mb + c1) * (2 * cov + c2)) / ((ma * ma + mb * mb + c1) * (va + vb + c2));
            count++;
        }
    }
    return count ? sum / count : 1.0;
}

void cu_report_compare(const cu_image *test, const float *ref_rad, const float *ref_alpha, const float *ref_se,
                       cu_report_metrics *m) {
    memset(m, 0, sizeof *m);
    const int n = test->width * test->height;
    m->finite = true;
    double se2 = 0, sa2 = 0, mt = 0, mr = 0, noise = 0, mc = 0;
    int cloud = 0;
    float *la = malloc(sizeof(float) * (size_t)(n > 0 ? n : 1));
    float *lb = malloc(sizeof(float) * (size_t)(n > 0 ? n : 1));
    for (int i = 0; i < n; i++) {
        const float *o = test->rgba + 4 * (size_t)i;
        const float *r = ref_rad + 3 * (size_t)i;
        for (int k = 0; k < 4; k++)
            if (!isfinite(o[k])) m->finite = false;
        for (int k = 0; k < 3; k++) {
            double ov = isfinite(o[k]) ? o[k] : 0, d = ov - r[k];
            se2 += d * d;
            mt += ov;
            mr += r[k];
            if (ref_se) noise += (double)ref_se[3 * (size_t)i + (size_t)k] * ref_se[3 * (size_t)i + (size_t)k];
        }
        double da = (isfinite(o[3]) ? o[3] : 0) - ref_alpha[i];
        sa2 += da * da;
        if (ref_alpha[i] >= 0.01f) {
            mc += (r[0] + r[1] + r[2]) / 3.0;
            cloud++;
        }
        if (la && lb) {
            la[i] = lum3(o);
            lb[i] = lum3(r);
        }
    }
    double N = n > 0 ? (double)n : 1.0;
    m->rmse_rad = sqrt(se2 / (3 * N));
    m->rmse_rad_nc = sqrt(fmax(0.0, (se2 - noise) / (3 * N)));
    m->rmse_alpha = sqrt(sa2 / N);
    m->mean_test = mt / (3 * N);
    m->mean_ref = mr / (3 * N);
    m->rel_mean = m->mean_ref > 0 ? (m->mean_test - m->mean_ref) / m->mean_ref : (m->mean_test > 0 ? INFINITY : 0);
    mc = cloud ? mc / cloud : 0;
    m->rel_rmse = mc > 0 ? m->rmse_rad_nc / mc : (m->rmse_rad_nc > 0 ? INFINITY : 0);
    m->ssim = (la && lb) ? cu_report_ssim(la, lb, test->width, test->height) : NAN;
    free(la);
    free(lb);
}

int cu_report_pareto(const double *x, const double *y, int n, bool *on) {
    int count = 0;
    for (int i = 0; i < n; i++) {
        on[i] = isfinite(x[i]) && isfinite(y[i]);
        for (int j = 0; j < n && on[i]; j++) {
            if (j == i || !isfinite(x[j]) || !isfinite(y[j])) continue;
            bool le = x[j] <= x[i] && y[j] <= y[i], lt = x[j] < x[i] || y[j] < y[i];
            if (le && (lt || j < i)) on[i] = false;
        }
        count += on[i];
    }
    return count;
}

static int split_csv(char *line, char **fields, int cap) {
    int n = 0;
    char *p = line;
    for (;;) {
        if (n < cap) fields[n] = p;
        n++;
        char *c = strchr(p, ',');
        if (!c) break;
        *c = 0;
        p = c + 1;
    }
    return n;
}

cu_status cu_report_csv_check(const char *path, int min_rows, const char *const *numeric_cols, int ncols,
                              cu_error *err) {
    char *text = cu_read_file(path, NULL, 64u << 20, err);
    if (!text) return CU_EXIT_CHECK;
    cu_status st = 0;
    enum { CAP = 128 };
    char *hdr[CAP], *f[CAP];
    int col_idx[32];
    int line_no = 1, rows = 0, nh = 0;
    char *save = NULL;
    char *line = strtok_r(text, "\n", &save);
    if (!line) {
        cu_error_set(err, CU_EXIT_CHECK, "%s:1: empty file", path);
        st = CU_EXIT_CHECK;
        goto out;
    }
    nh = split_csv(line, hdr, CAP);
    if (nh > CAP) nh = CAP;
    for (int c = 0; c < ncols && c < 32; c++) {
        col_idx[c] = -1;
        for (int k = 0; k < nh; k++)
            if (strcmp(hdr[k], numeric_cols[c]) == 0) col_idx[c] = k;
        if (col_idx[c] < 0) {
            cu_error_set(err, CU_EXIT_CHECK, "%s:1: no column '%s'", path, numeric_cols[c]);
            st = CU_EXIT_CHECK;
            goto out;
        }
    }
    while ((line = strtok_r(NULL, "\n", &save))) {
        line_no++;
        int nf = split_csv(line, f, CAP);
        if (nf != nh) {
            cu_error_set(err, CU_EXIT_CHECK, "%s:%d: %d fields, the header has %d", path, line_no, nf, nh);
            st = CU_EXIT_CHECK;
            goto out;
        }
        for (int c = 0; c < ncols && c < 32; c++) {
            const char *s = f[col_idx[c]];
            char *end;
            errno = 0;
            double v = strtod(s, &end);
            if (end == s || *end || errno == ERANGE || !isfinite(v)) {
                cu_error_set(err, CU_EXIT_CHECK, "%s:%d: column '%s' = '%s' is not a finite number", path, line_no,
                             numeric_cols[c], s);
                st = CU_EXIT_CHECK;
                goto out;
            }
        }
        rows++;
    }
    if (rows < min_rows) {
        cu_error_set(err, CU_EXIT_CHECK, "%s: %d rows, expected at least %d", path, rows, min_rows);
        st = CU_EXIT_CHECK;
    }
out:
    free(text);
    return st;
}
