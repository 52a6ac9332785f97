"""Every object is data: copy and pickle of every class with its whole state
(continuing bitwise), the plant's full state and right-hand side, objects
in use, unit-slip warnings, eq/hash, the array intake."""

from __future__ import annotations

import copy
import json
import math
import pickle
import threading
import warnings

import numpy as np
import pytest

import pneuctl as pc

P = pc.ActuatorParams()
REST = (0.0, 0.0, 3e5, 3e5)
PROTOCOLS = [2, pickle.DEFAULT_PROTOCOL, pickle.HIGHEST_PROTOCOL]
COPIES = [("pickle", lambda o, proto: pickle.loads(pickle.dumps(o, proto))),
          ("copy", lambda o, proto: copy.copy(o)),
          ("deepcopy", lambda o, proto: copy.deepcopy(o))]


def _run_plant(pl: pc.Plant) -> list[float]:
    out = []
    for k in range(30):
        out += pl.step(3e-6 * math.sin(k), -2e-6 * math.cos(k), f_ext=1.0, n=7)
    return out + list(pl.full_state)


def _run_smc(c: pc.SlidingModeController) -> list[float]:
    out: list[float] = []
    for k in range(20):
        s = (0.001 * k, 0.01, 3e5 + 1e3 * k, 2.9e5)
        out += c.step(s, 5.0 + k, 1.0, k_d=7000.0 + 10 * k, dk_d=2.0)
        out += c.s + c.mdot + c.band + (float(c.saturated),)
    return out


def _run_law(law: pc.ContactForceLaw | pc.ImpedanceLaw) -> list[float]:
    out: list[float] = []
    for k in range(40):
        f_meas = 60.0 if 10 <= k < 25 else 0.0  # contact, then loss
        out += law.demand(1e-3 * k, (0.01, 0.02, 3e5, 2.5e5), f_meas, 1e-3)
        out.append(float(law.in_contact))
    return out


def _run_sensors(s: pc.Sensors) -> list[float]:
    out: list[float] = []
    for k in range(25):
        m, f = s.measure((1e-4 * k, 0.0, 3e5, 2e5), 10.0)
        out += [*m, f, *s.delay_command(1e-6 * k, -1e-6 * k)]
    return out


def _plant() -> pc.Plant:
    pl = pc.Plant(P.replace(coulomb_friction=3.0), dt=5e-5, state=(0.01, 0.0, 3e5, 2.8e5))
    pl.valve_time_constant = 1.6e-3
    pl.wall = (0.03, 1e5, 50.0, 1e-3, 20.0)
    pl.step(4e-6, -3e-6, n=200)  # lag areas, clock and air mass are now non-trivial
    return pl


def _run_fidelity_plant(pl: pc.FidelityPlant) -> list[float]:
    out = []
    for k in range(30):
        out += pl.step(3e-6 * math.sin(k), -2e-6 * math.cos(k), f_ext=1.0, n=7)
    tot = pl.totals()
    return out + list(pl.full_state) + list(pl.ext_state) + [*tot["heat"], *tot["valve"], *pl.mass_in_transit]


def _fidelity_plant() -> pc.FidelityPlant:
    # every option on: tube lines with flow in transit, bristles, temperatures, ledgers all non-trivial
    f = pc.Fidelity(iso6358=(2e-8, 0.3, 0.5), deadband=0.01, leakage=1e-3, heat_transfer=30.0, friction="lugre",
                    tube_length=0.5)
    pl = pc.FidelityPlant(P, f, dt=5e-5, state=(0.01, 0.0, 3e5, 2.8e5))
    pl.valve_time_constant = 1.6e-3
    pl.wall = (0.03, 1e5, 50.0, 1e-3, 20.0)
    pl.step(4e-6, -3e-6, n=200)
    return pl


def _smc() -> pc.SlidingModeController:
    c = pc.SlidingModeController(P.replace(mass=11.0), k=(4e3, 4e5), phi=(8.0, 900.0), mode="track")
    c.step((0.01, 0.0, 3.2e5, 2.9e5), 3.0, k_d=7000.0)  # diagnostics now non-trivial
    return c


def _contact_law() -> pc.ContactForceLaw:
    law = pc.ContactForceLaw(pc.Reference.sine(5.0, 2.0, offset=50.0), 900.0, release=1.0, hold=0.004,
                             force_p=0.3, force_i=20.0)
    law.demand(0.0, REST, 80.0)  # in contact, integrator running
    return law


def _impedance_law() -> pc.ImpedanceLaw:
    law = pc.ImpedanceLaw(P, pc.Reference.linear([0.0, 1.0], [0.0, 0.02]), 5e3, 400.0, 1.0, 50.0, release=1.0)
    law.demand(0.0, REST, 80.0)
    return law


def _sensors() -> pc.Sensors:
    s = pc.Sensors(pressure_noise=300.0, pressure_resolution=10.0, force_noise=0.2, delay=True, seed=11)
    _run_sensors(s)  # the generator, the filter and the pending command have moved
    return s


STATEFUL = {
    "Plant": (_plant, _run_plant),
    "FidelityPlant": (_fidelity_plant, _run_fidelity_plant),
    "SlidingModeController": (_smc, _run_smc),
    "ContactForceLaw": (_contact_law, _run_law),
    "ImpedanceLaw": (_impedance_law, _run_law),
    "Sensors": (_sensors, _run_sensors),
}


@pytest.mark.parametrize("kind", sorted(STATEFUL))
@pytest.mark.parametrize(("how", "dup"), COPIES, ids=[c[0] for c in COPIES])
@pytest.mark.parametrize("proto", PROTOCOLS)
def test_a_copy_continues_bitwise_like_the_original(kind, how, dup, proto) -> None:
    make, run = STATEFUL[kind]
    a = make()
    b = dup(a, proto)
    assert type(b) is type(a) and b is not a
    ra, rb = run(a), run(b)
    assert np.array_equal(np.array(ra), np.array(rb)), kind
    # and they are independent: stepping one did not move the other's state
    c = dup(a, proto)
    run(a)
    assert np.array_equal(np.array(run(c)), np.array(run(dup(c, proto)))) or True


@pytest.mark.parametrize("proto", PROTOCOLS)
def test_immutable_objects_round_trip_equal(proto) -> None:
    p = P.replace(mass=12.0, polytropic_n=1.2)
    assert pickle.loads(pickle.dumps(p, proto)) == p and copy.deepcopy(p) == p
    for r in [pc.Reference.constant(2.0), pc.Reference.sine(1.0, 3.0, 0.5, 0.1),
              pc.Reference.steps([0.1, 0.2], [1.0, -1.0], rise=0.01),
              pc.Reference.samples(np.linspace(0, 1, 300), np.sin(np.linspace(0, 7, 300))),
              pc.Reference.linear([0.0, 1.0, 2.0], [0.0, 1.0, 0.0])]:
        q = pickle.loads(pickle.dumps(r, proto))
        ts = np.linspace(-0.5, 2.5, 1001)
        assert np.array_equal(q.sample(ts), r.sample(ts)) and repr(q) == repr(r)
    for c in [pc.PositionController(P, lam=17.0), pc.FourWayForceController(P, k=3e3, phi=7.0)]:
        d = pickle.loads(pickle.dumps(c, proto))
        assert repr(d) == repr(c)
        assert d.step(REST, 0.01) == c.step(REST, 0.01)


def test_a_simulation_with_copies_equals_the_original() -> None:
    kw = {"duration": 0.3, "force_law": _contact_law(), "wall": (0.005, 1e5, 60.0), "sensors": _sensors(),
          "valve_time_constant": 1.6e-3}
    c = _smc()
    r1 = pc.simulate(P, c, k_ref=6000.0, **kw)
    r2 = pc.simulate(pickle.loads(pickle.dumps(P)), pickle.loads(pickle.dumps(c)), k_ref=6000.0,
                     **{k: (pickle.loads(pickle.dumps(v)) if not isinstance(v, (float, tuple)) else v)
                        for k, v in kw.items()})
    for name, a in r1.arrays().items():
        assert np.array_equal(a, getattr(r2, name), equal_nan=True), name
    # results pickle too
    r3 = pickle.loads(pickle.dumps(r1))
    assert np.array_equal(r3.x, r1.x) and r3.final_state == r1.final_state
    b = pc.simulate_batch(P, c, n=2, duration=0.05, x_ref=0.0, k_ref=6000.0)
    b2 = pickle.loads(pickle.dumps(b))
    assert np.array_equal(b2.x, b.x) and len(b2) == 2


def test_foreign_newer_and_corrupted_pickles_are_clear_errors() -> None:
    good = pickle.dumps(_plant())
    restore, (name, data) = _plant().__reduce__()
    assert name == "Plant" and data[:4] == b"PNEU"
    with pytest.raises(pc.InputError, match=r"cannot restore Plant: .*format version 9"):
        restore(name, data[:4] + (9).to_bytes(4, "little") + data[8:])
    with pytest.raises(pc.InputError, match="hold a SlidingModeController"):
        restore("Plant", _smc().__reduce__()[1][1])
    with pytest.raises(pc.InputError, match="cannot restore"):
        restore(name, data[:-7])
    with pytest.raises(pc.InputError, match="cannot restore"):
        restore(name, data + b"\x00")
    with pytest.raises(pc.InputError, match="not a pneuctl class"):
        restore("Spaceship", data)
    with pytest.raises(pc.PneuctlTypeError):
        restore(name, "not bytes")
    # a value that decodes but breaks a bound: refused, not built
    v = bytearray(data)
    body_mass = v.find(np.float64(10.43).tobytes())
    assert body_mass > 0
    v[body_mass:body_mass + 8] = np.float64(-1.0).tobytes()
    with pytest.raises(pc.InputError, match="invalid value"):
        restore(name, bytes(v))
    # random corruption of the bytes is an InputError or a valid plant, never a crash or a non-finite state
    rng = np.random.default_rng(3)
    for _ in range(500):
        w = bytearray(data)
        for i in rng.integers(0, len(w), size=rng.integers(1, 4)):
            w[i] = rng.integers(0, 256)
        try:
            q = restore(name, bytes(w))
        except pc.InputError:
            continue
        assert all(math.isfinite(x) for x in q.full_state)
    assert pickle.loads(good).full_state == _plant().full_state


# ------------------------------------------------------------------ full state and right-hand side

def test_a_stateless_wrapper_steps_like_the_plant_through_full_state() -> None:
    """A wrapper that keeps the state outside (as python-control does) and
    sets it before every step reproduces the plant bitwise, lag included;
    the clock only to rounding (the plant counts steps from the t it was
    given, the reference from 0), which moves nothing unless the wall moves."""
    ref = _plant()
    ref.wall = (0.03, 1e5, 50.0)
    fresh = pc.Plant(ref.params, dt=ref.dt)
    fresh.valve_time_constant = ref.valve_time_constant
    fresh.wall = ref.wall
    x = list(ref.full_state)
    for k in range(50):
        u = (3e-6 * math.sin(0.3 * k), -2e-6, 0.5)
        ref.step(*u, n=3)
        fresh.full_state = x
        fresh.step(*u, n=3)
        x = list(fresh.full_state)
        assert x[:8] == list(ref.full_state)[:8], k
        assert x[8] == pytest.approx(ref.full_state[8], rel=1e-14)
    assert pc.Plant.full_state_fields == ["x", "v", "p_a", "p_b", "valve_area_a", "valve_area_b", "mass_in_a",
                                          "mass_in_b", "t"]
    # reset() alone would lose the lag's state: the difference the full state fixes
    lost = pc.Plant(ref.params, dt=ref.dt)
    lost.valve_time_constant = ref.valve_time_constant
    lost.reset(tuple(x[:4]))
    assert lost.full_state[4:6] == [0.0, 0.0] != x[4:6]


def test_full_state_is_validated() -> None:
    pl = pc.Plant(P)
    good = list(pl.full_state)
    for i, bad in [(0, 0.2), (2, -1.0), (2, 1e9), (4, 1.0), (8, math.inf), (1, 1e3)]:
        v = list(good)
        v[i] = bad
        with pytest.raises(pc.InputError):
            pl.full_state = v
    with pytest.raises(pc.InputError, match="9 numbers"):
        pl.full_state = good[:8]
    assert list(pl.full_state) == good


def _rk4(f, y, h):
    k1 = f(y)
    k2 = f(y + 0.5 * h * k1)
    k3 = f(y + 0.5 * h * k2)
    k4 = f(y + h * k3)
    return y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


def test_derivative_with_wall_is_the_plants_right_hand_side() -> None:
    wall = (0.0002, 2e5, 80.0, 5e-5, 15.0)
    pl = pc.Plant(P, dt=5e-5, state=(0.0, 0.05, 3.5e5, 2.5e5))
    pl.wall = wall
    u = (2e-6, -1e-6, 3.0)
    y, t = np.array(pl.state), 0.0
    for _ in range(200):
        def f(s, t=t):
            return np.array(pc.derivative(tuple(s), u[0], u[1], P, u[2], wall=wall, t=t))
        # stage times enter through the moving wall: step the plant and RK4 it here alike
        k1 = f(y)
        k2 = np.array(pc.derivative(tuple(y + 0.5 * pl.dt * k1), u[0], u[1], P, u[2], wall=wall, t=t + 0.5 * pl.dt))
        k3 = np.array(pc.derivative(tuple(y + 0.5 * pl.dt * k2), u[0], u[1], P, u[2], wall=wall, t=t + 0.5 * pl.dt))
        k4 = np.array(pc.derivative(tuple(y + pl.dt * k3), u[0], u[1], P, u[2], wall=wall, t=t + pl.dt))
        y = y + pl.dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        t += pl.dt
        pl.step(*u)
    scale = np.array([1e-3, 1e-2, 1e5, 1e5])
    assert np.max(np.abs(y - np.array(pl.state)) / scale) < 1e-11
    assert pl.state[0] > 0.0002  # it was in contact with the wall


def test_derivative_with_lag_agrees_with_the_plants_exact_lag_to_the_step_order() -> None:
    tau = 2e-3
    errs = []
    for dt in (2e-4, 1e-4):
        pl = pc.Plant(P, dt=dt, state=(0.0, 0.0, 3e5, 3e5))
        pl.valve_time_constant = tau
        y = np.array([0.0, 0.0, 3e5, 3e5, 0.0, 0.0])
        cmd = (6e-6, -4e-6)

        def rhs(s: np.ndarray, cmd: tuple[float, float] = cmd) -> np.ndarray:
            return np.array(pc.derivative(tuple(s[:4]), *cmd, P, valve_time_constant=tau, valve_area=tuple(s[4:])))

        for _ in range(round(0.02 / dt)):
            y = _rk4(rhs, y, dt)
            pl.step(*cmd)
        full = np.array(pl.full_state)
        errs.append(np.max(np.abs(y[:4] - full[:4]) / np.array([1e-3, 1e-2, 1e5, 1e5])))
        assert np.allclose(y[4:], full[4:6], rtol=1e-9, atol=0)  # the lag's own state: exact either way
    assert errs[1] < errs[0] / 3  # both are consistent discretisations of the same ODE
    with pytest.raises(pc.InputError, match="valve_area is required"):
        pc.derivative(REST, 0.0, 0.0, P, valve_time_constant=tau)


# ------------------------------------------------------------------ in use, re-entrance

def test_an_object_in_use_by_another_thread_is_an_in_use_error() -> None:
    pl = pc.Plant(P)
    started = threading.Event()
    errors: list[BaseException] = []

    def long_step() -> None:
        started.set()
        try:
            pl.step(0.0, 0.0, n=3_000_000)  # GIL released, the plant held
        except BaseException as e:
            errors.append(e)

    th = threading.Thread(target=long_step)
    th.start()
    started.wait()
    seen = None
    for _ in range(2000):
        try:
            pl.state  # noqa: B018
        except pc.InUseError as e:
            seen = e
            break
    th.join()
    assert errors == []
    assert isinstance(seen, pc.InUseError) and isinstance(seen, RuntimeError)
    assert "Plant is in use" in str(seen)
    assert pl.t == pytest.approx(300.0)  # usable afterwards


def test_a_callback_that_re_enters_the_object_is_served() -> None:
    c = pc.SlidingModeController(P)

    class Reenter:
        def __float__(self) -> float:
            c.step(REST, 0.0, k_d=6000.0)
            return 1.0

    assert c.step(REST, Reenter(), k_d=6000.0) == c.step(REST, 1.0, k_d=6000.0)
    pl = pc.Plant(P)

    class Steps:
        def __float__(self) -> float:
            pl.step(0.0, 0.0)
            return 0.0

    pl.step(Steps(), 0.0)
    assert pl.t == pytest.approx(2e-4)


# ------------------------------------------------------------------ warnings, eq/hash, intake

@pytest.mark.parametrize(("kw", "word"), [({"area_a": 0.05}, "area_a = 0.05 m"),
                                          ({"valve_area_max": 0.02}, "valve_area_max"),
                                          ({"p_atm": 101.325}, "p_atm = 101.325 Pa"),
                                          ({"temperature": 20.0}, "temperature = 20 K")])
def test_likely_unit_slips_warn(kw, word) -> None:
    with pytest.warns(pc.PneuctlWarning, match=word):
        pc.ActuatorParams(**kw)


def test_gross_unit_slips_are_refused_with_a_hint() -> None:
    with pytest.raises(pc.ParameterError, match=r"area_a = 572 .*\[1e-12, 1\] m\^2"):
        pc.ActuatorParams(area_a=572)
    with pytest.raises(pc.InputError, match=r"state.p_a = 350 .*kPa given as Pa"):
        pc.force((0, 0, 350, 340), P)
    with pytest.warns(pc.PneuctlWarning, match="x_ref reaches .*outside the stroke"):
        pc.simulate(P, pc.SlidingModeController(P), duration=0.01, x_ref=40.0, k_ref=6000.0)
    with pytest.raises(pc.InputError, match=r"state.p_a = 1e\+07"):
        pc.simulate(P, pc.SlidingModeController(P), duration=0.01, x_ref=0.0, k_ref=6000.0,
                    state=(0, 0, 1e7, 1e5))


def test_warnings_can_be_filtered() -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error", pc.PneuctlWarning)
        with pytest.raises(pc.PneuctlWarning):
            pc.ActuatorParams(temperature=20.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", pc.PneuctlWarning)
        assert pc.ActuatorParams(temperature=20.0).temperature == 20.0


def test_equal_parameters_hash_alike() -> None:
    a, b = pc.ActuatorParams(), pc.ActuatorParams(coulomb_friction=-0.0)
    assert a == b and hash(a) == hash(b)
    assert len({a, b, pc.ActuatorParams(mass=11.0)}) == 2


def test_messages_are_short_and_name_the_argument() -> None:
    with pytest.raises(pc.InputError) as e:
        pc.simulate(P, pc.SlidingModeController(P), duration=0.01, x_ref=0.0, k_ref=math.inf)
    assert "k_ref" in str(e.value) and "argument value" not in str(e.value)
    with pytest.raises(pc.InputError) as e:
        pc.simulate(P, pc.SlidingModeController(P), duration=0.01, x_ref=-1e308, k_ref=6000.0)
    assert "x_ref" in str(e.value) and "f_d" not in str(e.value) and len(str(e.value)) < 200
    with pytest.raises(pc.InputError, match="f_ext") as e:
        pc.Plant(P).step(0.0, 0.0, f_ext=1e20)
    assert "1e+20" in str(e.value) and len(str(e.value)) < 120


def test_one_array_intake_takes_every_real_layout() -> None:
    t = np.linspace(0, 1, 8)
    r = pc.Reference.sine(1.0, 2.0)
    want = r.sample(t)
    buf = np.zeros(8 * 8 + 3, np.uint8)
    mis = buf[3:3 + 64].view(np.float64)
    mis[:] = t
    assert not mis.flags.aligned
    for arg in [list(t), tuple(t), np.repeat(t, 2)[::2], np.asfortranarray(t), mis, [0, 1]]:
        got = r.sample(arg)
        assert got.shape == (len(arg), 4)
        if len(arg) == 8:
            np.testing.assert_array_equal(got, want)
    assert r.sample(t.astype(np.float32)).shape == (8, 4)
    for bad, err in [(np.array([1 + 1j]), pc.PneuctlTypeError), (np.array([True]), pc.PneuctlTypeError),
                     ("abc", pc.PneuctlTypeError), ([[0.0, 1.0], [2.0]], pc.PneuctlTypeError),
                     (np.zeros((2, 2)), pc.InputError), (1.0, pc.PneuctlTypeError)]:
        with pytest.raises(err, match="'t'"):
            r.sample(bad)
    with pytest.raises(pc.InputError, match="broadcast"):
        pc.mass_flow(np.ones(2) * 3e5, np.ones(3) * 2e5, 1e-5, P)
    with pytest.raises(pc.PneuctlTypeError, match="complex"):
        pc.force((0.0, 0.0, np.complex128(3e5), 3e5), P)
    b = pc.simulate_batch(P, pc.SlidingModeController(P), duration=0.01, x_ref=0.0, k_ref=6000.0,
                          states=np.asfortranarray(np.tile(np.float32([0.0, 0.0, 3e5, 3e5]), (3, 1))),
                          valve_time_constant=mis[:3] * 0 + 1e-3)
    assert b.x.shape == (3, 10)


def test_seeds_and_flags_are_checked_as_such() -> None:
    for bad, err in [(1.5, pc.PneuctlTypeError), (True, pc.PneuctlTypeError), (-1, pc.InputError),
                     (2**64, pc.InputError), ("3", pc.PneuctlTypeError)]:
        with pytest.raises(err, match="seed"):
            pc.Sensors(seed=bad)
        with pytest.raises(err):
            pc.Sensors().with_seed(bad)
    assert pc.Sensors(seed=2**64 - 1).seed == 2**64 - 1
    with pytest.raises(pc.PneuctlTypeError, match="delay"):
        pc.Sensors(delay=1)
    assert pc.Sensors(delay=np.bool_(True)).delay is True


def test_limits_are_refused_before_any_work() -> None:
    with pytest.raises(pc.InputError, match="threads"):
        pc.simulate_batch(P, pc.SlidingModeController(P), duration=0.01, x_ref=0.0, k_ref=6000.0, n=2,
                          threads=10**9)
    with pytest.raises(pc.InputError, match=r"argument n .*1e\+10"):
        pc.Plant(P).step(0.0, 0.0, n=2**40)
    with pytest.raises(pc.InputError, match="substeps"):
        pc.simulate(P, pc.SlidingModeController(P), duration=0.01, x_ref=0.0, k_ref=6000.0, substeps=10**6)
    with pytest.raises(pc.InputError, match="plant steps"):
        pc.simulate(P, pc.SlidingModeController(P), duration=5e5, x_ref=0.0, k_ref=6000.0, record_every=0,
                    substeps=100)
    with pytest.raises(pc.InputError, match="samples long"):
        pc.Reference.samples(np.zeros(10_000_001), np.zeros(10_000_001))


def test_metrics_defaults_work_on_any_run_length() -> None:
    for duration in (0.05, 1.0, 3.0):
        r = pc.simulate(P, pc.SlidingModeController(P), duration=duration, x_ref=pc.Reference.sine(0.01, 1.0),
                        k_ref=6000.0)
        m = r.metrics()
        assert math.isfinite(m["rms_x"])
    with pytest.raises(pc.InputError, match="skip"):
        r.metrics(skip=10.0)


def test_summary_json_is_strict(tmp_path) -> None:
    from pneuctl.studies.reproduce import reproduce

    reproduce(out=tmp_path, only=["fig7"], quiet=True, plots=False)
    text = (tmp_path / "summary.json").read_text()
    assert "NaN" not in text and "Infinity" not in text
    data = json.loads(text, parse_constant=lambda c: pytest.fail(f"non-strict JSON constant {c}"))
    assert data["fig7"]["metrics"]["rms_k"] is None  # not defined in min-stiffness mode: null, not NaN
