/* The constrained sine of scenarios/paper_sim_sine_constrained.toml as a sampled loop in
   C: the reference eq (45) 0.1 sin(t/4), y0 = 50 mm, the controller (ctl.c, float or
   double) sampled with a zero-order hold at h = min(1e-4, h_stable / 2) s, the plant
   (the twins, double, RODAS3 tolerance 1e-5, h_int 1e-2) over each sample, 25 s.
   Usage: loop STOP GAP...; runs to STOP s (the scenario: 25) and prints per gap: gap, min(y_max - y), min(y - y_min), max |e| over
   the last 20 % of the run, samples, and "inside", "outside" (y reached a bound), "refused" (the
   controller saw y on or past a bound) or "stalled" (h_stable below 20 ns). */
#include <stdio.h>
#include <stdlib.h>

#include "integrator.h"
#include "trajectory.h"

int ctl(double gap, double y, double y_dot, double y_ref, double y_ref_dot,
        double y_ref_ddot, double *v, double *h_stable);

int main(int argc, char **argv)
{
    const pmlm_plant_params p = {1.4, 5.0, 0.01, 5.6, 1.0, 60.0, 5.0, 8.0, 5.0, 0.5, 3.0, 2.0,
                                 1.0, 209.43951023931953, 0.0001};
    const pmlm_trajectory tr = {PMLM_SINE, 0.1, 0.25, 0.0, 0.0, 0.1};
    int a;
    double stop = argc > 1 ? strtod(argv[1], NULL) : 25.0;
    for (a = 2; a < argc; a++) {
        double gap = strtod(argv[a], NULL), y_max = 0.1 + gap, y_min = -(0.1 + gap);
        double t = 0.0, y = 0.05, yd = 0.0, near_hi = 1.0, near_lo = 1.0, e_max = 0.0;
        double h0 = 1e-4, out[3], ref[3], v, hs;
        long n = 0;
        const char *verdict = "inside";
        int has_next;
        pmlm_error err;
        while (t < stop) {
            double h;
            pmlm_trajectory_evaluate(&tr, t, ref);
            if (ctl(gap, y, yd, ref[0], ref[1], ref[2], &v, &hs)) {
                verdict = "refused";
                break;
            }
            h = 0.5 * hs < 1e-4 ? 0.5 * hs : 1e-4;
            if (!(h > 1e-8) || n >= 20000000L) {
                verdict = "stalled"; /* h_stable below 20 ns, or 2e7 samples */
                break;
            }
            if (pmlm_plant_step_values(&p, t, y, yd, v, 0.0, h, 1e-2, PMLM_RODAS3, 1e-5, &h0,
                                       0.0, 0.0, out, &has_next, &err) != PMLM_OK) {
                fprintf(stderr, "%s\n", err.message);
                return 1;
            }
            t += h;
            y = out[0];
            yd = out[1];
            h0 = out[2];
            n++;
            if (y_max - y < near_hi)
                near_hi = y_max - y;
            if (y - y_min < near_lo)
                near_lo = y - y_min;
            if (t >= 0.8 * stop) {
                pmlm_trajectory_evaluate(&tr, t, ref);
                if (fabs(y - ref[0]) > e_max)
                    e_max = fabs(y - ref[0]);
            }
            if (!(y_min < y && y < y_max)) {
                verdict = "outside";
                break;
            }
        }
        printf("%.0e %.3e %.3e %.3e %ld %s\n", gap, near_hi, near_lo, e_max, n, verdict);
    }
    return 0;
}
