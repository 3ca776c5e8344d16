/* cmd_slab.c — `cumulus slab`: the reference renderer's homogeneous-slab validation (docs/reference.md).
 * Prints total reflectance R and transmittance T (including the unscattered exp(−τ)) of a
 * plane-parallel slab at normal incidence, with standard errors, so anyone can compare the
 * transport against van de Hulst's tables or another code. Exit 2 names a bad flag. */
#include <stdio.h>
#include <string.h>

#include "app/cli.h"
#include "reference/reference.h"

CU_COMMAND(cmd_slab, "slab",
           "--tau T [--albedo W] [--phase isotropic|hg|cs] [--g G] [--samples N] [--seed S] [--threads T] [--json]\n"
           "  defaults: albedo 1, phase isotropic, g 0.85 (hg, cs), 1000000 photons, seed 1",
           "reflectance and transmittance of a homogeneous slab (validation of the path tracer)") {
    cu_slab_desc d = {.albedo = 1.0, .phase = {CU_PHASE_ISOTROPIC, 0.85, 0}, .samples = 1000000, .seed = 1};
    bool has_tau = false, json = false;
    const char *phase = "isotropic";
    int r;
    for (int i = 1; i < argc; i++) {
        int iv;
        if ((r = cu_flag_double(argc, argv, &i, "--tau", 1e-9, 1e4, &d.tau))) { if (r < 0) return 2; has_tau = true; continue; }
        if ((r = cu_flag_double(argc, argv, &i, "--albedo", 0.0, 1.0, &d.albedo))) { if (r < 0) return 2; continue; }
        if ((r = cu_flag_double(argc, argv, &i, "--g", -0.999, 0.999, &d.phase.g))) { if (r < 0) return 2; continue; }
        if ((r = cu_flag_str(argc, argv, &i, "--phase", &phase))) { if (r < 0) return 2; continue; }
        if ((r = cu_flag_int(argc, argv, &i, "--samples", 2, 2000000000, &iv))) { if (r < 0) return 2; d.samples = iv; continue; }
        if ((r = cu_flag_int(argc, argv, &i, "--seed", 0, 2147483647, &iv))) { if (r < 0) return 2; d.seed = (uint64_t)iv; continue; }
        if ((r = cu_flag_int(argc, argv, &i, "--threads", 0, 256, &d.threads))) { if (r < 0) return 2; continue; }
        if ((r = cu_flag_bool(argv, &i, "--json", &json))) continue;
        cu_cli_error("slab", "%s: unknown argument", argv[i]);
        return 2;
    }
    if (!has_tau) {
        cu_cli_error("slab", "--tau: missing (the optical thickness)");
        return 2;
    }
    if (!strcmp(phase, "isotropic")) d.phase.model = CU_PHASE_ISOTROPIC;
    else if (!strcmp(phase, "hg") || !strcmp(phase, "henyey-greenstein")) d.phase.model = CU_PHASE_HENYEY_GREENSTEIN;
    else if (!strcmp(phase, "cs") || !strcmp(phase, "cornette-shanks")) d.phase.model = CU_PHASE_CORNETTE_SHANKS;
    else {
        cu_cli_error("slab", "--phase: '%s' is not one of isotropic, hg, cs", phase);
        return 2;
    }
    cu_slab_result res;
    cu_error err = {0};
    cu_status st = cu_slab_run(&d, &res, &err);
    if (st) {
        cu_cli_error("slab", "%s", err.msg);
        return st;
    }
    double g = d.phase.model == CU_PHASE_ISOTROPIC ? 0.0 : d.phase.g;
    if (json)
        printf("{\"tau\": %.17g, \"albedo\": %.17g, \"phase\": \"%s\", \"g\": %.17g, \"samples\": %lld, "
               "\"R\": %.7f, \"R_se\": %.7f, \"T\": %.7f, \"T_se\": %.7f, \"A\": %.7f, \"A_se\": %.7f, "
               "\"T_direct\": %.7f, \"seconds\": %.3f}\n",
               d.tau, d.albedo, phase, g, res.samples, res.R, res.R_se, res.T, res.T_se, res.A, res.A_se, res.T_direct,
               res.seconds);
    else
        printf("slab tau %g albedo %g phase %s g %g, %lld photons in %.2f s\n"
               "R = %.5f ± %.5f\nT = %.5f ± %.5f  (unscattered %.5f)\nA = %.5f ± %.5f\n",
               d.tau, d.albedo, phase, g, res.samples, res.seconds, res.R, res.R_se, res.T, res.T_se, res.T_direct,
               res.A, res.A_se);
    return 0;
}
