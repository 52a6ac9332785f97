/*
 * loop.c: a 1 kHz closed loop through the C API, the paper's Fig. 4 task
 * through a bench's sensors: x_d = 0.04 sin(pi t) m, K_d = 8000 + 3000
 * sin(pi t) N/m, the sliding-mode controller under the PD position loop
 * (lambda = 20 1/s), sensors with noise, quantization, an encoder and a
 * one-sample command delay, valves with a 1.6 ms lag, 10 RK4 plant steps per
 * controller sample. Its trace equals pneuctl.simulate's of the same setup
 * bit for bit (tests/test_capi.py compares them).
 *
 *   cc -std=c11 -O2 -ffp-contract=off loop.c -I$(python -c "import pneuctl; print(pneuctl.get_include())") \
 *      -L$LIB -lpneuctl -Wl,-rpath,$LIB -o loop     (LIB: pneuctl.get_library_dir())
 *   ./loop trace.bin [duration_s] [controller.snapshot]
 *
 * trace.bin: one row of 19 doubles per controller sample (native byte
 * order): t x v p_a p_b x_d F F_d K K_d K_min K_max area_a area_b mdot_a
 * mdot_b x_meas v_meas f_meas, the columns of pneuctl.simulate's result.
 * With a third argument the controller is loaded from snapshot bytes (a
 * Python pickle's: SlidingModeController.__reduce__()[1][1]) instead of
 * built with the default gains.
 *
 * -ffp-contract=off keeps the caller's own arithmetic (the start state
 * below) unfused, as Python computes it; the library's arithmetic is Rust's
 * whatever flags this file is compiled with.
 */
#include <stdio.h>
#include <stdlib.h>

#include "pneuctl.h"

#define COLS 19

/* On failure: say what, from the library's own message, and stop. */
static void check(PneuctlStatus st, const char *what) {
    if (st != PNEUCTL_STATUS_OK) {
        fprintf(stderr, "loop: %s failed (status %d): %s\n", what, (int)st, pneuctl_last_error_message());
        exit(1);
    }
}

static double param(const PneuctlParams *p, const char *name) {
    double v;
    check(pneuctl_params_get(p, name, &v), name);
    return v;
}

static unsigned char *read_file(const char *path, size_t *len) {
    FILE *f = fopen(path, "rb");
    if (!f) {
        perror(path);
        exit(1);
    }
    fseek(f, 0, SEEK_END);
    long n = ftell(f);
    fseek(f, 0, SEEK_SET);
    unsigned char *buf = malloc((size_t)n);
    if (!buf || fread(buf, 1, (size_t)n, f) != (size_t)n) {
        fprintf(stderr, "loop: cannot read %s\n", path);
        exit(1);
    }
    fclose(f);
    *len = (size_t)n;
    return buf;
}

int main(int argc, char **argv) {
    if (argc < 2) {
        fprintf(stderr, "usage: %s trace.bin [duration_s] [controller.snapshot]\n", argv[0]);
        return 2;
    }
    if (pneuctl_abi_version() != PNEUCTL_ABI_VERSION) {
        fprintf(stderr, "loop: libpneuctl has ABI %u, this program was built for %u\n", pneuctl_abi_version(),
                (unsigned)PNEUCTL_ABI_VERSION);
        return 1;
    }
    const double duration = argc > 2 ? atof(argv[2]) : 10.0;
    const double dt_control = 1e-3;
    const unsigned substeps = 10;
    const long n = (long)(duration / dt_control + 0.5);

    PneuctlParams *params;
    check(pneuctl_params_new(NULL, NULL, 0, NULL, 0, &params), "params");
    PneuctlReference *x_ref, *k_ref;
    check(pneuctl_reference_sine(0.04, 0.5, 0.0, 0.0, NULL, 0, &x_ref), "x_ref");
    check(pneuctl_reference_sine(3000.0, 0.5, 8000.0, 0.0, NULL, 0, &k_ref), "k_ref");
    PneuctlSmc *ctrl;
    if (argc > 3) {
        size_t len;
        unsigned char *bytes = read_file(argv[3], &len);
        check(pneuctl_smc_load(bytes, len, NULL, 0, &ctrl), "loading the controller");
        free(bytes);
    } else {
        check(pneuctl_smc_new(params, NULL, NULL, PNEUCTL_MODE_TRACK, NULL, 0, &ctrl), "controller");
    }
    PneuctlPosition *outer;
    check(pneuctl_position_new(params, 20.0, NULL, 0, &outer), "position loop");
    PneuctlSensorSpec spec;
    check(pneuctl_sensor_spec_default(&spec), "sensor spec");
    spec.pressure_noise = 200.0;
    spec.pressure_resolution = 50.0;
    spec.encoder_resolution = 1e-6;
    spec.velocity_cutoff = 200.0;
    spec.delay = 1;
    spec.seed = 1;
    PneuctlSensors *sensors;
    check(pneuctl_sensors_new(&spec, dt_control, NULL, 0, &sensors), "sensors");

    /* The start of pneuctl's Fig. 4 scenario: on x_d(0) at dx_d(0), the
       pressures giving the force the PD loop demands there and K_d(0)
       (Eqs. (1) and (18) solved for p_a, p_b). */
    double r[4], kr[4];
    check(pneuctl_reference_eval(x_ref, 0.0, r), "x_ref(0)");
    check(pneuctl_reference_eval(k_ref, 0.0, kr), "k_ref(0)");
    const double f0 = param(params, "mass") * r[2] + param(params, "damping") * r[1];
    double k_lo, k_hi;
    check(pneuctl_stiffness_band(params, r[0], f0, &k_lo, &k_hi), "stiffness band");
    const double l_a = param(params, "x_mid_a") + r[0], l_b = param(params, "x_mid_b") - r[0];
    const double fp = f0 + param(params, "p_atm") * param(params, "area_rod");
    const double y = (kr[0] / param(params, "polytropic_n") - fp / l_a) / (1.0 / l_a + 1.0 / l_b);
    const PneuctlState s0 = {r[0], r[1], (fp + y) / param(params, "area_a"), y / param(params, "area_b")};

    PneuctlPlant *plant;
    check(pneuctl_plant_new(params, dt_control / substeps, &s0, NULL, 0, &plant), "plant");
    check(pneuctl_plant_set_valve_lag(plant, 1.6e-3), "valve lag");

    FILE *out = fopen(argv[1], "wb");
    if (!out) {
        perror(argv[1]);
        return 1;
    }
    for (long i = 0; i < n; i++) {
        const double t = (double)i * dt_control;
        PneuctlState s, m;
        double f_meas, f_d, df_d, area[2], applied[2], f, k;
        PneuctlDiagnostics d;
        check(pneuctl_plant_state(plant, &s, NULL), "plant state");
        check(pneuctl_sensors_measure(sensors, &s, 0.0, &m, &f_meas), "measure");
        check(pneuctl_reference_eval(x_ref, t, r), "x_ref");
        check(pneuctl_position_step(outer, &m, r, &f_d, &df_d), "position loop");
        check(pneuctl_reference_eval(k_ref, t, kr), "k_ref");
        check(pneuctl_smc_step(ctrl, &m, f_d, df_d, kr[0], kr[1], area), "controller");
        check(pneuctl_smc_diagnostics(ctrl, &d), "diagnostics");
        check(pneuctl_sensors_delay_command(sensors, area, applied), "command delay");
        check(pneuctl_force(params, &s, &f), "force");
        check(pneuctl_stiffness(params, &s, &k), "stiffness");
        const double row[COLS] = {t,       s.x,        s.v,        s.p_a,     s.p_b,     r[0], f,   f_d, k,   kr[0],
                                  d.band[0], d.band[1], applied[0], applied[1], d.mdot[0], d.mdot[1], m.x, m.v, f_meas};
        fwrite(row, sizeof row, 1, out);
        check(pneuctl_plant_step(plant, applied[0], applied[1], 0.0, substeps, NULL), "plant step");
    }
    fclose(out);

    pneuctl_plant_destroy(plant);
    pneuctl_sensors_destroy(sensors);
    pneuctl_position_destroy(outer);
    pneuctl_smc_destroy(ctrl);
    pneuctl_reference_destroy(k_ref);
    pneuctl_reference_destroy(x_ref);
    pneuctl_params_destroy(params);
    return 0;
}
