// update_loop.cpp: the controller in the shape of a ros2_control controller
// (controller_interface::ControllerInterface: on_configure, on_activate,
// update(time, period) reading state interfaces and writing command
// interfaces), without ROS: a fake hardware interface around pneuctl's plant
// and sensors stands in for the bench, and main() is the controller
// manager's 1 kHz loop. The task is examples/c/loop.c's (Fig. 4 through a
// bench's sensors), and so is the trace file, bit for bit.
//
//   cmake -S examples/cpp -B build -DCMAKE_PREFIX_PATH="$(python -c 'import pneuctl; print(pneuctl.get_cmake_dir())')"
//   cmake --build build && build/update_loop trace.bin [duration_s] [controller.snapshot]
#include <cstdio>
#include <fstream>
#include <iterator>
#include <string>

#include "pneuctl.hpp"

namespace {

// ros2_control's controller_interface::return_type.
enum class return_type { OK, ERROR };

// The loaned interfaces' values (in ROS: hardware_interface::LoanedStateInterface / LoanedCommandInterface).
struct StateInterfaces {
    double position = 0, velocity = 0, pressure_a = 0, pressure_b = 0;
};
struct CommandInterfaces {
    double valve_area_a = 0, valve_area_b = 0;
};

// The controller plugin: built in on_configure (from parameters, or from a
// controller tuned in Python and pickled), stepped in update(), which neither
// allocates nor throws: an error is logged and becomes return_type::ERROR.
class ForceStiffnessController {
public:
    return_type on_configure(const std::string &snapshot_path) {
        try {
            if (snapshot_path.empty()) {
                smc_ = pneuctl::SlidingModeController(model_);
            } else {
                std::ifstream f(snapshot_path, std::ios::binary);
                pneuctl::Bytes b((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
                smc_ = pneuctl::SlidingModeController::load(b);
            }
            return return_type::OK;
        } catch (const pneuctl::Error &e) {
            std::fprintf(stderr, "on_configure: %s\n", e.what());
            return return_type::ERROR;
        }
    }

    return_type update(double time, double /*period*/, const StateInterfaces &in, CommandInterfaces &out) noexcept {
        try {
            const pneuctl::State measured{in.position, in.velocity, in.pressure_a, in.pressure_b};
            x_d_ = x_ref_(time);
            const auto f = outer_.step(measured, x_d_);
            k_d_ = k_ref_(time);
            const auto area = smc_.step(measured, f.first, f.second, k_d_[0], k_d_[1]);
            f_d_ = f.first;
            diag_ = smc_.diagnostics();
            out.valve_area_a = area[0];
            out.valve_area_b = area[1];
            return return_type::OK;
        } catch (const pneuctl::Error &e) {
            std::fprintf(stderr, "update at t = %g s: %s\n", time, e.what());
            out.valve_area_a = out.valve_area_b = 0.0;  // valves closed
            return return_type::ERROR;
        }
    }

    const pneuctl::Params &model() const { return model_; }
    // What a real plugin would publish on a diagnostics topic.
    double x_d() const { return x_d_[0]; }
    double f_d() const { return f_d_; }
    double k_d() const { return k_d_[0]; }
    const pneuctl::Diagnostics &diagnostics() const { return diag_; }

private:
    pneuctl::Params model_;
    pneuctl::SlidingModeController smc_{model_};
    pneuctl::PositionController outer_{model_, 20.0};
    pneuctl::Reference x_ref_ = pneuctl::Reference::sine(0.04, 0.5);
    pneuctl::Reference k_ref_ = pneuctl::Reference::sine(3000.0, 0.5, 8000.0);
    std::array<double, 4> x_d_{}, k_d_{};
    double f_d_ = 0;
    pneuctl::Diagnostics diag_{};
};

pneuctl::SensorSpec bench_sensors() {
    pneuctl::SensorSpec s = pneuctl::Sensors::defaults();
    s.pressure_noise = 200.0;
    s.pressure_resolution = 50.0;
    s.encoder_resolution = 1e-6;
    s.velocity_cutoff = 200.0;
    s.delay = 1;
    s.seed = 1;
    return s;
}

// Fig. 4's start, as examples/c/loop.c computes it.
pneuctl::State fig4_start(const pneuctl::Params &p) {
    const auto r = pneuctl::Reference::sine(0.04, 0.5)(0.0);
    const double k0 = pneuctl::Reference::sine(3000.0, 0.5, 8000.0)(0.0)[0];
    const double f0 = p["mass"] * r[2] + p["damping"] * r[1];
    p.stiffness_band(r[0], f0);
    const double l_a = p["x_mid_a"] + r[0], l_b = p["x_mid_b"] - r[0];
    const double fp = f0 + p["p_atm"] * p["area_rod"];
    const double y = (k0 / p["polytropic_n"] - fp / l_a) / (1.0 / l_a + 1.0 / l_b);
    return {r[0], r[1], (fp + y) / p["area_a"], y / p["area_b"]};
}

}  // namespace

int main(int argc, char **argv) {
    if (argc < 2) {
        std::fprintf(stderr, "usage: %s trace.bin [duration_s] [controller.snapshot]\n", argv[0]);
        return 2;
    }
    const double duration = argc > 2 ? std::stod(argv[2]) : 10.0;
    const double dt = 1e-3;
    const unsigned substeps = 10;
    try {
        ForceStiffnessController ctrl;
        if (ctrl.on_configure(argc > 3 ? argv[3] : "") != return_type::OK) return 1;
        // The fake hardware: the plant behind a bench's sensors and lagging valves.
        const pneuctl::Params &p = ctrl.model();
        pneuctl::Plant plant(p, dt / substeps, fig4_start(p));
        plant.set_valve_lag(1.6e-3);
        pneuctl::Sensors sensors(bench_sensors(), dt);
        StateInterfaces in;
        CommandInterfaces out;
        std::FILE *trace = std::fopen(argv[1], "wb");
        if (!trace) return 1;
        const long n = static_cast<long>(duration / dt + 0.5);
        for (long i = 0; i < n; i++) {
            const double t = static_cast<double>(i) * dt;
            // read(): the hardware's state interfaces
            const pneuctl::State s = plant.state();
            const auto m = sensors.measure(s);
            in = {m.first.x, m.first.v, m.first.p_a, m.first.p_b};
            if (ctrl.update(t, dt, in, out) != return_type::OK) return 1;
            // write(): the command interfaces to the valves (a computation delay on this bench)
            const auto applied = sensors.delay_command({out.valve_area_a, out.valve_area_b});
            const auto &d = ctrl.diagnostics();
            const double row[19] = {t,         s.x,        s.v,        s.p_a,      s.p_b,     ctrl.x_d(), p.force(s),
                                    ctrl.f_d(), p.stiffness(s), ctrl.k_d(), d.band[0], d.band[1], applied[0], applied[1],
                                    d.mdot[0], d.mdot[1],  m.first.x,  m.first.v,  m.second};
            std::fwrite(row, sizeof row, 1, trace);
            plant.step(applied[0], applied[1], 0.0, substeps);
        }
        std::fclose(trace);
    } catch (const pneuctl::Error &e) {
        std::fprintf(stderr, "update_loop: %s (status %d)\n", e.what(), static_cast<int>(e.status()));
        return 1;
    }
    return 0;
}
