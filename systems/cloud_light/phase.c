/* phase.c — phase functions, their sampling and the paper's cosine table (paper §5.2). */
#include "cloud_light/phase.h"

#include <stdlib.h>

double cu_phase_eval_exact(int model, double g, double mu) {
    if (mu > 1.0) mu = 1.0;
    if (mu < -1.0) mu = -1.0;
    switch (model) {
    case CU_PHASE_ISOTROPIC:
        return 1.0;
    case CU_PHASE_HENYEY_GREENSTEIN: {
        double d = 1.0 + g * g - 2.0 * g * mu;
        if (d < 1e-300) d = 1e-300;
        return (1.0 - g * g) / (d * sqrt(d));
    }
    default: {
        double d = 1.0 + g * g - 2.0 * g * mu;
        if (d < 1e-300) d = 1e-300;
        return 3.0 * (1.0 - g * g) / (2.0 * (2.0 + g * g)) * (1.0 + mu * mu) / (d * sqrt(d));
    }
    }
}

double cu_phase_mean_cosine(int model, double g) {
    switch (model) {
    case CU_PHASE_ISOTROPIC: return 0.0;
    case CU_PHASE_HENYEY_GREENSTEIN: return g;
    default: return 3.0 * g * (4.0 + g * g) / (5.0 * (2.0 + g * g));
    }
}

double cu_phase_peak_fraction(int model, double g) {
    double g1 = cu_phase_mean_cosine(model, g), f;
    if (!(g1 > 0)) return 0.0;
    switch (model) {
    case CU_PHASE_HENYEY_GREENSTEIN: f = g * g; break;
    case CU_PHASE_CORNETTE_SHANKS: {
        double g2 = g * g;
        f = ((18.0 / 35.0) * g2 * g2 + (16.0 / 7.0) * g2 + 0.2) / (2.0 + g2);
        break;
    }
    default: return 0.0;
    }
    return f < g1 ? f : g1;
}

double cu_phase_truncation(int model, double g, double cut, double *peak_cos, double *rest_cos) {
    double g1 = cu_phase_mean_cosine(model, g);
    *peak_cos = 1.0;
    *rest_cos = g1;
    if (model == CU_PHASE_ISOTROPIC || !(cut > -1.0 && cut < 1.0)) return 0.0;
    const int n = 20000;
    const double pc = cu_phase_eval_exact(model, g, cut);
    double f = 0, fm = 0;
    for (int i = 0; i < n; i++) {
        double th = CU_PI * (i + 0.5) / n, mu = cos(th), w = 0.5 * sin(th) * CU_PI / n;
        if (mu <= cut) continue;
        double e = cu_phase_eval_exact(model, g, mu) - pc;
        if (e > 0) f += w * e, fm += w * e * mu;
    }
    if (f > 0) *peak_cos = fm / f;
    if (f < 1) *rest_cos = (g1 - fm) / (1.0 - f);
    return f;
}

cu_status cu_phase_init(cu_phase *p, const cu_phase_desc *d, cu_error *err) {
    p->model = d->model;
    p->g = d->model == CU_PHASE_ISOTROPIC ? 0.0 : d->g;
    p->table_size = 0;
    p->table = NULL;
    if (!(d->g > -1.0 && d->g < 1.0)) {
        cu_error_set(err, CU_EXIT_INPUT, "phase: g = %g must lie in (-1, 1)", d->g);
        return CU_EXIT_INPUT;
    }
    if (d->model < 0 || d->model > CU_PHASE_ISOTROPIC) {
        cu_error_set(err, CU_EXIT_INPUT, "phase: unknown model %d", d->model);
        return CU_EXIT_INPUT;
    }
    if (d->table_size == 0) return 0;
    if (d->table_size < 2 || d->table_size > 1000000) {
        cu_error_set(err, CU_EXIT_INPUT, "phase: table_size %d must be 0 (exact) or 2..1000000", d->table_size);
        return CU_EXIT_INPUT;
    }
    p->table = malloc((size_t)d->table_size * sizeof(double));
    if (!p->table) {
        cu_error_set(err, CU_EXIT_IO, "phase: out of memory");
        return CU_EXIT_IO;
    }
    p->table_size = d->table_size;
    for (int k = 0; k < p->table_size; k++) {
        double th = CU_PI * k / (p->table_size - 1);
        p->table[k] = cu_phase_eval_exact(p->model, p->g, cos(th));
    }
    return 0;
}

void cu_phase_fini(cu_phase *p) {
    free(p->table);
    p->table = NULL;
    p->table_size = 0;
}

double cu_phase_eval(const cu_phase *p, double mu) {
    if (!p->table) return cu_phase_eval_exact(p->model, p->g, mu);
    mu = cu_clamp(mu, -1.0, 1.0);
    double x = acos(mu) / CU_PI * (p->table_size - 1);
    int k = (int)x;
    if (k >= p->table_size - 1) return p->table[p->table_size - 1];
    double f = x - k;
    return p->table[k] * (1.0 - f) + p->table[k + 1] * f;
}

double cu_phase_sample_mu(int model, double g, cu_rng *rng) {
    if (model == CU_PHASE_ISOTROPIC || fabs(g) < 1e-6) {
        if (model != CU_PHASE_CORNETTE_SHANKS) return 1.0 - 2.0 * cu_rng_f64(rng);
    }
    for (;;) {
        double mu;
        if (fabs(g) < 1e-6) {
            mu = 1.0 - 2.0 * cu_rng_f64(rng);
        } else {
            double xi = cu_rng_f64(rng);
            double s = (1.0 - g * g) / (1.0 - g + 2.0 * g * xi);
            mu = (1.0 + g * g - s * s) / (2.0 * g);
            mu = cu_clamp(mu, -1.0, 1.0);
        }
        if (model != CU_PHASE_CORNETTE_SHANKS) return mu;
        /* p_CS ∝ p_HG·(1+μ²): accept with (1+μ²)/2. */
        if (cu_rng_f64(rng) * 2.0 <= 1.0 + mu * mu) return mu;
    }
}

void cu_frame(cu_v3 n, cu_v3 *t, cu_v3 *b) {
    cu_v3 a = fabs(n.x) < 0.9 ? cu_v3_make(1, 0, 0) : cu_v3_make(0, 1, 0);
    *t = cu_v3_norm(cu_v3_cross(a, n));
    *b = cu_v3_cross(n, *t);
}

cu_v3 cu_phase_sample(const cu_phase *p, cu_v3 in, cu_rng *rng) {
    double mu = cu_phase_sample_mu(p->model, p->g, rng);
    double phi = 2.0 * CU_PI * cu_rng_f64(rng);
    double s = sqrt(fmax(0.0, 1.0 - mu * mu));
    cu_v3 t, b;
    cu_frame(in, &t, &b);
    return cu_v3_norm(cu_v3_add(cu_v3_scale(in, mu),
                                cu_v3_add(cu_v3_scale(t, s * cos(phi)), cu_v3_scale(b, s * sin(phi)))));
}

/* Integrand over θ of (1/4π)·p·2π·sinθ = ½ p(cosθ) sinθ; with `moment` multiplied by cosθ. */
typedef struct integ_ctx { int model; double g; int moment; const cu_phase *tab; } integ_ctx;

static double integrand(const integ_ctx *c, double th) {
    double mu = cos(th);
    double p = c->tab ? cu_phase_eval(c->tab, mu) : cu_phase_eval_exact(c->model, c->g, mu);
    return 0.5 * p * sin(th) * (c->moment ? mu : 1.0);
}

static double simpson_rec(const integ_ctx *c, double a, double b, double fa, double fm, double fb, double whole,
                          double tol, int depth) {
    double m = 0.5 * (a + b), lm = 0.5 * (a + m), rm = 0.5 * (m + b);
    double flm = integrand(c, lm), frm = integrand(c, rm);
    double left = (m - a) / 6.0 * (fa + 4 * flm + fm), right = (b - m) / 6.0 * (fm + 4 * frm + fb);
    double diff = left + right - whole;
    if (depth <= 0 || fabs(diff) <= 15.0 * tol) return left + right + diff / 15.0;
    return simpson_rec(c, a, m, fa, flm, fm, left, tol * 0.5, depth - 1) +
           simpson_rec(c, m, b, fm, frm, fb, right, tol * 0.5, depth - 1);
}

static double integrate(const integ_ctx *c, double tol) {
    /* Split [0, π] finely near θ = 0 where a strongly forward peak lives. */
    double edges[] = {0, 1e-4, 1e-3, 1e-2, 0.05, 0.2, 0.6, 1.2, 2.0, CU_PI};
    int ne = (int)(sizeof edges / sizeof edges[0]);
    double sum = 0;
    for (int i = 0; i + 1 < ne; i++) {
        double a = edges[i], b = edges[i + 1], m = 0.5 * (a + b);
        double fa = integrand(c, a), fm = integrand(c, m), fb = integrand(c, b);
        double whole = (b - a) / 6.0 * (fa + 4 * fm + fb);
        sum += simpson_rec(c, a, b, fa, fm, fb, whole, tol / (ne - 1), 40);
    }
    return sum;
}

double cu_phase_integrate(int model, double g, double tol, double *mean_cos) {
    integ_ctx c = {model, g, 0, NULL};
    double n = integrate(&c, tol);
    if (mean_cos) {
        c.moment = 1;
        *mean_cos = integrate(&c, tol);
    }
    return n;
}

void cu_phase_table_error(const cu_phase *p, double *max_rel, double *norm_err) {
    double worst = 0;
    for (int i = 0; i <= 200000; i++) {
        double th = CU_PI * i / 200000.0;
        double mu = cos(th);
        double e = cu_phase_eval_exact(p->model, p->g, mu);
        double t = cu_phase_eval(p, mu);
        double r = fabs(t - e) / e;
        if (r > worst) worst = r;
    }
    if (max_rel) *max_rel = worst;
    if (norm_err) {
        integ_ctx c = {p->model, p->g, 0, p->table ? p : NULL};
        *norm_err = integrate(&c, 1e-7) - 1.0;
    }
}
