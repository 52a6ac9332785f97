/*
 * no_malloc.c: the controller in storage the caller provides, as on a
 * microcontroller: no malloc in this program; every handle is built in a
 * static buffer whose size is checked against pneuctl_*_size() and whose
 * alignment is pneuctl_align()'s. The loop feeds the position loop and the
 * sliding-mode controller measured states along the Fig. 4 reference (a
 * stand-in for the sensors of a real bench) and prints the valve areas as
 * C99 hex floats, one sample a line: "t area_a area_b".
 *
 * The library itself still allocates when a handle is created (the
 * parameter set's flow table and error text; the C library is built with
 * the core's std feature, and the core's no_std control path needs a
 * global allocator for the same reason); the step calls never do.
 *
 *   cc -std=c11 -O2 no_malloc.c -I$INC -L$LIB -lpneuctl -Wl,-rpath,$LIB -o no_malloc && ./no_malloc 1000
 */
#include <stdalign.h>
#include <stdio.h>
#include <stdlib.h>

#include "pneuctl.h"

/* Room for each handle: generous for this build, checked at start-up. */
static alignas(16) unsigned char params_mem[1024];
static alignas(16) unsigned char smc_mem[2048];
static alignas(16) unsigned char position_mem[1024];
static alignas(16) unsigned char x_ref_mem[512];
static alignas(16) unsigned char k_ref_mem[512];

static int fail(const char *what) {
    fprintf(stderr, "no_malloc: %s: %s\n", what, pneuctl_last_error_message());
    return 1;
}

int main(int argc, char **argv) {
    const long n = argc > 1 ? atol(argv[1]) : 1000;
    const struct {
        const char *name;
        size_t need, have;
    } rooms[] = {
        {"params", pneuctl_params_size(), sizeof params_mem},
        {"smc", pneuctl_smc_size(), sizeof smc_mem},
        {"position", pneuctl_position_size(), sizeof position_mem},
        {"reference", pneuctl_reference_size(), sizeof x_ref_mem},
    };
    for (size_t i = 0; i < sizeof rooms / sizeof rooms[0]; i++) {
        if (rooms[i].need > rooms[i].have || pneuctl_align() > 16) {
            fprintf(stderr, "no_malloc: %s needs %zu bytes aligned to %zu, the buffer has %zu aligned to 16\n",
                    rooms[i].name, rooms[i].need, pneuctl_align(), rooms[i].have);
            return 1;
        }
    }
    PneuctlParams *params;
    PneuctlSmc *ctrl;
    PneuctlPosition *outer;
    PneuctlReference *x_ref, *k_ref;
    if (pneuctl_params_new(NULL, NULL, 0, params_mem, sizeof params_mem, &params) != PNEUCTL_STATUS_OK)
        return fail("params");
    if (pneuctl_smc_new(params, NULL, NULL, PNEUCTL_MODE_TRACK, smc_mem, sizeof smc_mem, &ctrl) != PNEUCTL_STATUS_OK)
        return fail("controller");
    if (pneuctl_position_new(params, 20.0, position_mem, sizeof position_mem, &outer) != PNEUCTL_STATUS_OK)
        return fail("position loop");
    if (pneuctl_reference_sine(0.04, 0.5, 0.0, 0.0, x_ref_mem, sizeof x_ref_mem, &x_ref) != PNEUCTL_STATUS_OK ||
        pneuctl_reference_sine(3000.0, 0.5, 8000.0, 0.0, k_ref_mem, sizeof k_ref_mem, &k_ref) != PNEUCTL_STATUS_OK)
        return fail("references");

    for (long i = 0; i < n; i++) {
        const double t = (double)i * 1e-3;
        double r[4], kr[4], f_d, df_d, area[2];
        if (pneuctl_reference_eval(x_ref, t, r) != PNEUCTL_STATUS_OK ||
            pneuctl_reference_eval(k_ref, t, kr) != PNEUCTL_STATUS_OK)
            return fail("reference");
        /* a measured state a little behind the reference, pressures near rest */
        const PneuctlState m = {0.9 * r[0], 0.9 * r[1], 3.8e5 + 2e4 * r[0] / 0.04, 3.4e5 - 2e4 * r[0] / 0.04};
        if (pneuctl_position_step(outer, &m, r, &f_d, &df_d) != PNEUCTL_STATUS_OK) return fail("position loop");
        if (pneuctl_smc_step(ctrl, &m, f_d, df_d, kr[0], kr[1], area) != PNEUCTL_STATUS_OK) return fail("controller");
        printf("%a %a %a\n", t, area[0], area[1]);
    }
    /* the storage stays ours: destroying runs the destructors only */
    pneuctl_reference_destroy(k_ref);
    pneuctl_reference_destroy(x_ref);
    pneuctl_position_destroy(outer);
    pneuctl_smc_destroy(ctrl);
    pneuctl_params_destroy(params);
    return 0;
}
