// pneuctl.hpp: a header-only C++17 RAII wrapper over the C API (pneuctl.h).
//
// Each class owns one handle (move-only; destroyed with the object); a
// failing call throws pneuctl::Error carrying the status and the library's
// message (the text Python's exception shows). The step calls allocate
// nothing, in the library or here; construction and save() do.
//
// Thread safety is the C handles': Params, PositionController and
// Reference may be shared between threads; SlidingModeController, Plant
// and Sensors take one thread at a time.
#ifndef PNEUCTL_HPP
#define PNEUCTL_HPP

#include <array>
#include <cstdint>
#include <initializer_list>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include "pneuctl.h"

namespace pneuctl {

/// A failed call: its status and the library's message.
class Error : public std::runtime_error {
public:
    Error(PneuctlStatus status, const char *message) : std::runtime_error(message), status_(status) {}
    PneuctlStatus status() const noexcept { return status_; }

private:
    PneuctlStatus status_;
};

/// Throw unless `st` is PNEUCTL_STATUS_OK.
inline void check(PneuctlStatus st) {
    if (st != PNEUCTL_STATUS_OK) throw Error(st, pneuctl_last_error_message());
}

using State = PneuctlState;
using Diagnostics = PneuctlDiagnostics;
using SensorSpec = PneuctlSensorSpec;
using Bytes = std::vector<std::uint8_t>;

namespace detail {
/// A move-only owner of one C handle of type T, destroyed by Destroy.
template <class T, PneuctlStatus (*Destroy)(T *)>
class Handle {
public:
    Handle() = default;
    explicit Handle(T *h) noexcept : h_(h) {}
    Handle(const Handle &) = delete;
    Handle &operator=(const Handle &) = delete;
    Handle(Handle &&o) noexcept : h_(std::exchange(o.h_, nullptr)) {}
    Handle &operator=(Handle &&o) noexcept {
        if (this != &o) {
            reset();
            h_ = std::exchange(o.h_, nullptr);
        }
        return *this;
    }
    ~Handle() { reset(); }
    T *get() const noexcept { return h_; }

protected:
    void reset() noexcept {
        if (h_) Destroy(h_);
        h_ = nullptr;
    }
    T *h_ = nullptr;
};

/// The snapshot bytes a pneuctl_*_save function writes.
template <class T>
Bytes save(const T *h, PneuctlStatus (*fn)(const T *, std::uint8_t *, std::size_t, std::size_t *)) {
    std::size_t len = 0;
    PneuctlStatus st = fn(h, nullptr, 0, &len);
    if (st != PNEUCTL_STATUS_BUFFER_TOO_SMALL) check(st);
    Bytes b(len);
    check(fn(h, b.data(), b.size(), &len));
    return b;
}
}  // namespace detail

/// A validated parameter set (Table 1's defaults with overrides by Python's keyword names).
class Params : public detail::Handle<PneuctlParams, pneuctl_params_destroy> {
public:
    Params() { check(pneuctl_params_new(nullptr, nullptr, 0, nullptr, 0, &h_)); }
    Params(std::initializer_list<std::pair<const char *, double>> overrides) {
        std::vector<const char *> names;
        std::vector<double> values;
        for (const auto &kv : overrides) {
            names.push_back(kv.first);
            values.push_back(kv.second);
        }
        check(pneuctl_params_new(names.data(), values.data(), names.size(), nullptr, 0, &h_));
    }
    double operator[](const char *name) const {
        double v;
        check(pneuctl_params_get(h_, name, &v));
        return v;
    }
    double force(const State &s) const {
        double f;
        check(pneuctl_force(h_, &s, &f));
        return f;
    }
    double stiffness(const State &s) const {
        double k;
        check(pneuctl_stiffness(h_, &s, &k));
        return k;
    }
    std::pair<double, double> stiffness_band(double x, double f) const {
        std::pair<double, double> b;
        check(pneuctl_stiffness_band(h_, x, f, &b.first, &b.second));
        return b;
    }
    Bytes save() const { return detail::save(h_, pneuctl_params_save); }
};

/// A reference r(t) with its first three derivatives.
class Reference : public detail::Handle<PneuctlReference, pneuctl_reference_destroy> {
public:
    static Reference sine(double amplitude, double freq, double offset = 0.0, double phase = 0.0) {
        Reference r;
        check(pneuctl_reference_sine(amplitude, freq, offset, phase, nullptr, 0, &r.h_));
        return r;
    }
    static Reference constant(double value) {
        Reference r;
        check(pneuctl_reference_constant(value, nullptr, 0, &r.h_));
        return r;
    }
    /// (r, dr/dt, d2r/dt2, d3r/dt3) at t.
    std::array<double, 4> operator()(double t) const {
        std::array<double, 4> r;
        check(pneuctl_reference_eval(h_, t, r.data()));
        return r;
    }

private:
    Reference() = default;
};

/// The sliding-mode force/stiffness controller.
class SlidingModeController : public detail::Handle<PneuctlSmc, pneuctl_smc_destroy> {
public:
    explicit SlidingModeController(const Params &model, std::int32_t mode = PNEUCTL_MODE_TRACK) {
        check(pneuctl_smc_new(model.get(), nullptr, nullptr, mode, nullptr, 0, &h_));
    }
    SlidingModeController(const Params &model, std::array<double, 2> kappa, std::array<double, 2> phi,
                          std::int32_t mode = PNEUCTL_MODE_TRACK) {
        check(pneuctl_smc_new(model.get(), kappa.data(), phi.data(), mode, nullptr, 0, &h_));
    }
    /// A controller from snapshot bytes (a Python pickle's: it continues bitwise).
    static SlidingModeController load(const Bytes &b) {
        SlidingModeController c;
        check(pneuctl_smc_load(b.data(), b.size(), nullptr, 0, &c.h_));
        return c;
    }
    /// Signed valve areas (A_v,a, A_v,b), m^2.
    std::array<double, 2> step(const State &measured, double f_d, double df_d, double k_d, double dk_d) {
        std::array<double, 2> a;
        check(pneuctl_smc_step(h_, &measured, f_d, df_d, k_d, dk_d, a.data()));
        return a;
    }
    Diagnostics diagnostics() const {
        Diagnostics d;
        check(pneuctl_smc_diagnostics(h_, &d));
        return d;
    }
    Bytes save() const { return detail::save(h_, pneuctl_smc_save); }

private:
    SlidingModeController() = default;
};

/// The outer PD position loop (F_d, dF_d from a position reference).
class PositionController : public detail::Handle<PneuctlPosition, pneuctl_position_destroy> {
public:
    PositionController(const Params &model, double lam) {
        check(pneuctl_position_new(model.get(), lam, nullptr, 0, &h_));
    }
    std::pair<double, double> step(const State &measured, const std::array<double, 4> &x_ref) const {
        std::pair<double, double> f;
        check(pneuctl_position_step(h_, &measured, x_ref.data(), &f.first, &f.second));
        return f;
    }
};

/// Sampled, noisy sensors and the one-sample command delay.
class Sensors : public detail::Handle<PneuctlSensors, pneuctl_sensors_destroy> {
public:
    static SensorSpec defaults() {
        SensorSpec s;
        check(pneuctl_sensor_spec_default(&s));
        return s;
    }
    Sensors(const SensorSpec &spec, double period) { check(pneuctl_sensors_new(&spec, period, nullptr, 0, &h_)); }
    /// (measured state, load-cell reading N).
    std::pair<State, double> measure(const State &truth, double f_env = 0.0) {
        std::pair<State, double> m;
        check(pneuctl_sensors_measure(h_, &truth, f_env, &m.first, &m.second));
        return m;
    }
    std::array<double, 2> delay_command(const std::array<double, 2> &cmd) {
        std::array<double, 2> a;
        check(pneuctl_sensors_delay_command(h_, cmd.data(), a.data()));
        return a;
    }
};

/// The simulated actuator (RK4 at a fixed step).
class Plant : public detail::Handle<PneuctlPlant, pneuctl_plant_destroy> {
public:
    Plant(const Params &params, double dt) { check(pneuctl_plant_new(params.get(), dt, nullptr, nullptr, 0, &h_)); }
    Plant(const Params &params, double dt, const State &initial) {
        check(pneuctl_plant_new(params.get(), dt, &initial, nullptr, 0, &h_));
    }
    void set_valve_lag(double tau) { check(pneuctl_plant_set_valve_lag(h_, tau)); }
    State step(double area_a, double area_b, double f_ext = 0.0, std::uint64_t n = 1) {
        State s;
        check(pneuctl_plant_step(h_, area_a, area_b, f_ext, n, &s));
        return s;
    }
    State state() const {
        State s;
        check(pneuctl_plant_state(h_, &s, nullptr));
        return s;
    }
};

}  // namespace pneuctl

#endif  // PNEUCTL_HPP
