/* benches/capi_step.c: a C caller's cost of the controller step and the
 * plant step through libpneuctl (benches/capi_cost.py runs it beside
 * rust/capi/examples/direct_step.rs, the same work on the Rust crate
 * called directly, and compares).
 *
 * Controller: pneuctl_smc_step over N precomputed measured states and
 * demands (Fig. 4 references), R rounds. Plant: pneuctl_plant_step, one
 * RK4 step a call, valves alternating every 500 steps. Prints
 * "smc_ns <ns per call> plant_ns <ns per call> check <sum of areas> <x>"
 * (the checks equal the Rust program's: the same work, bit for bit). */
#define _POSIX_C_SOURCE 199309L /* clock_gettime under -std=c11 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

#include "pneuctl.h"

#define N 2000

static double now(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static void ok(PneuctlStatus st) {
    if (st != PNEUCTL_STATUS_OK) {
        fprintf(stderr, "capi_step: %s\n", pneuctl_last_error_message());
        exit(1);
    }
}

int main(int argc, char **argv) {
    const long rounds = argc > 1 ? atol(argv[1]) : 50;
    const long plant_steps = argc > 2 ? atol(argv[2]) : 200000;
    PneuctlParams *p;
    PneuctlSmc *c;
    PneuctlPlant *plant;
    ok(pneuctl_params_new(NULL, NULL, 0, NULL, 0, &p));
    ok(pneuctl_smc_new(p, NULL, NULL, PNEUCTL_MODE_TRACK, NULL, 0, &c));
    ok(pneuctl_plant_new(p, 1e-4, NULL, NULL, 0, &plant));

    static PneuctlState m[N];
    static double dem[N][4];
    for (int i = 0; i < N; i++) {
        const double t = i * 1e-3, w = 3.141592653589793 * 0.5 * 2.0;
        const double x = 0.04 * sin(w * t), v = 0.04 * w * cos(w * t);
        m[i] = (PneuctlState){0.9 * x, 0.9 * v, 3.8e5 + 5e5 * x, 3.4e5 - 5e5 * x};
        dem[i][0] = 50.0 * sin(w * t);
        dem[i][1] = 50.0 * w * cos(w * t);
        dem[i][2] = 8000.0 + 3000.0 * sin(w * t);
        dem[i][3] = 3000.0 * w * cos(w * t);
    }
    double area[2], check = 0.0;
    const double t0 = now();
    for (long r = 0; r < rounds; r++)
        for (int i = 0; i < N; i++) {
            ok(pneuctl_smc_step(c, &m[i], dem[i][0], dem[i][1], dem[i][2], dem[i][3], area));
            check += area[0] - area[1];
        }
    const double smc_ns = (now() - t0) / ((double)rounds * N) * 1e9;

    const double t1 = now();
    for (long i = 0; i < plant_steps; i++) {
        const double a = (i / 500) % 2 == 0 ? 2e-7 : -2e-7;
        ok(pneuctl_plant_step(plant, a, -a, 0.0, 1, NULL));
    }
    const double plant_ns = (now() - t1) / (double)plant_steps * 1e9;
    PneuctlState s;
    ok(pneuctl_plant_state(plant, &s, NULL));
    printf("smc_ns %.2f plant_ns %.2f check %a %a\n", smc_ns, plant_ns, check, s.x);
    pneuctl_plant_destroy(plant);
    pneuctl_smc_destroy(c);
    pneuctl_params_destroy(p);
    return 0;
}
