"""pneuctl.gym: the registered environments pass gymnasium's checker, seed
reproducibly, vectorise bitwise, follow gymnasium's autoreset modes, pickle,
render, and refuse bad input with the project's errors."""

from __future__ import annotations

import copy
import pickle
import warnings
from typing import Any

import numpy as np
import pytest

gymnasium = pytest.importorskip("gymnasium")

from gymnasium.utils.env_checker import check_env, data_equivalence  # noqa: E402
from gymnasium.vector import AutoresetMode, SyncVectorEnv  # noqa: E402

import pneuctl as pc  # noqa: E402
import pneuctl.gym as pg  # noqa: E402

IDS = list(pg.ENV_IDS)
KINDS = [(pg.CylinderEnv, pg.CylinderVectorEnv), (pg.ForceStiffnessEnv, pg.ForceStiffnessVectorEnv)]
# Options that exercise every per-episode draw: a random reference, sensors
# with noise and delay, a valve lag range and randomised parameters.
RICH: dict[str, Any] = {
    "reference": "random",
    "sensors": pc.Sensors(pressure_noise=200.0, delay=True),
    "randomize": {"mass": (9.0, 12.0), "discharge_coeff": (0.6, 0.9), "valve_time_constant": (1e-3, 3e-3)},
    "initial_x": (-0.01, 0.01),
    "max_episode_steps": 25,
}
CONTACT: dict[str, Any] = {"task": "contact", "randomize": {"k_env": (1e4, 1e6), "damping": (10.0, 20.0)},
                           "f_c": (30.0, 60.0), "max_episode_steps": 25}


def actions(n: int, steps: int, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).uniform(-1, 1, size=(steps, n, 2)).astype(np.float32)


@pytest.mark.parametrize("env_id", IDS)
@pytest.mark.parametrize("options", [{}, RICH, CONTACT], ids=["default", "rich", "contact"])
def test_check_env_passes_without_a_warning(env_id: str, options: dict[str, Any]) -> None:
    env = gymnasium.make(env_id, **options)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped)
    assert [str(w.message) for w in caught] == []
    env.close()


@pytest.mark.parametrize(("single", "vector"), KINDS)
def test_seeded_episodes_reproduce_and_seeds_differ(single: type, vector: type) -> None:
    def run(seed: int) -> list[Any]:
        env = single(**RICH)
        out = [env.reset(seed=seed)[0]]
        for a in actions(1, 60)[:, 0]:
            o, r, te, tr, _ = env.step(a)
            out += [o, r, te, tr]
            if te or tr:
                out.append(env.reset()[0])
        return out

    a, b, c = run(7), run(7), run(8)
    assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))
    assert not np.array_equal(a[0], c[0])
    # The episode's randomised plant is what the seed drew, and differs per seed.
    e1, e2 = single(**RICH), single(**RICH)
    e1.reset(seed=1)
    e2.reset(seed=2)
    assert e1.batch.episode(0)[0].mass != e2.batch.episode(0)[0].mass
    assert 9.0 <= e1.batch.episode(0)[0].mass <= 12.0


@pytest.mark.parametrize(("single", "vector"), KINDS)
@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP])
@pytest.mark.parametrize("options", [RICH, CONTACT], ids=["rich", "contact"])
def test_vector_env_is_bitwise_the_single_envs(single: type, vector: type, mode: AutoresetMode,
                                               options: dict[str, Any]) -> None:
    n = 40  # above the serial threshold: the batch goes through rayon
    # Valve commands need longer episodes than demands to reach an end stop.
    steps = 70 if single is pg.ForceStiffnessEnv else 300
    options = {**options, "max_episode_steps": 25 if single is pg.ForceStiffnessEnv else 120}
    ours = vector(n, autoreset_mode=mode, **options)
    sync = SyncVectorEnv([lambda: single(**options) for _ in range(n)], autoreset_mode=mode)
    o1, _ = ours.reset(seed=11)
    o2, _ = sync.reset(seed=11)
    assert np.array_equal(o1, o2)
    ended = stops = 0
    # Random commands, biased to push half the pistons each way: some hit an
    # end stop (terminated, info "end_stop").
    bias = np.where(np.arange(n)[:, None] % 2 == 0, [0.6, -0.6], [-0.6, 0.6]).astype(np.float32)
    for a in np.clip(actions(n, steps) + (bias if single is pg.CylinderEnv else 0), -1, 1):
        r1 = ours.step(a)
        r2 = sync.step(a)
        for x, y in zip(r1[:4], r2[:4], strict=True):
            assert np.array_equal(x, y)
        assert data_equivalence(r1[4], r2[4], exact=True), (r1[4], r2[4])
        ended += int(np.sum(r1[2] | r1[3]))
        stops += int(np.sum(r1[2]))
    assert ended >= n, "every episode ended at least once and restarted"
    assert stops > 0, "some episodes ended on an end stop"
    sync.close()


def test_next_step_autoreset_ignores_the_action_and_restarts() -> None:
    v = pg.CylinderVectorEnv(3, max_episode_steps=5)
    v.reset(seed=0)
    fresh = pg.CylinderEnv(max_episode_steps=5)
    fresh.reset(seed=0)
    for _ in range(5):
        obs, rew, te, tr, _ = v.step(np.zeros((3, 2)))
        fresh.step(np.zeros(2))
    assert tr.all() and not te.any()
    # The next step resets: reward 0, neither flag, the next episode's first observation.
    obs, rew, te, tr, _ = v.step(np.ones((3, 2)))
    assert np.array_equal(rew, np.zeros(3)) and not te.any() and not tr.any()
    first, _ = fresh.reset()
    assert np.array_equal(obs[0], first)
    # And the step after that moves again.
    obs2, rew2, _, _, _ = v.step(np.ones((3, 2)))
    assert not np.array_equal(obs2, obs) and (rew2 != 0).all()


def test_same_step_autoreset_returns_final_obs() -> None:
    v = pg.CylinderVectorEnv(2, autoreset_mode="same_step", max_episode_steps=4)
    v.reset(seed=5)
    for _ in range(3):
        _, _, _, tr, info = v.step(np.zeros((2, 2)))
        assert not tr.any() and "final_obs" not in info
    obs, _, _, tr, info = v.step(np.zeros((2, 2)))
    assert tr.all() and info["_final_obs"].all()
    assert not np.array_equal(info["final_obs"][0], obs[0])
    assert v.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP


def test_disabled_autoreset_needs_a_masked_reset() -> None:
    v = pg.CylinderVectorEnv(2, autoreset_mode=AutoresetMode.DISABLED, max_episode_steps=2)
    v.reset(seed=1)
    v.step(np.zeros((2, 2)))
    _, _, _, tr, _ = v.step(np.zeros((2, 2)))
    assert tr.all()
    with pytest.raises(pc.InputError, match=r"episode of environment 0 has ended .*call reset\(\)"):
        v.step(np.zeros((2, 2)))
    obs, _ = v.reset(options={"reset_mask": np.array([True, False])})
    assert obs.shape == (2, 7)
    with pytest.raises(pc.InputError, match=r"episode of environment 1 has ended .*call reset\(\)"):
        v.step(np.zeros((2, 2)))
    v.reset(options={"reset_mask": np.array([False, True])})
    v.step(np.zeros((2, 2)))
    with pytest.raises(pc.InputError, match="reset_mask"):
        v.reset(options={"reset_mask": np.array([False, False])})


def test_terminations_and_truncation() -> None:
    # Full open a, vent b: the piston runs into the end stop.
    env = pg.CylinderEnv()
    env.reset(seed=0)
    for _ in range(3000):
        _, r, te, tr, info = env.step(np.array([1.0, -1.0], np.float32))
        if te or tr:
            break
    assert te and not tr and info == {"end_stop": True}, info
    assert r < -99.0, "the termination penalty is taken off"
    assert env.batch.plant_state(0)[0] >= 0.05
    with pytest.raises(pc.InputError, match="reset"):
        env.step(np.zeros(2))
    # Truncation at the time limit.
    env = pg.ForceStiffnessEnv(max_episode_steps=3)
    env.reset(seed=0)
    flags = [env.step(np.zeros(2))[2:4] for _ in range(3)]
    assert flags == [(False, False), (False, False), (False, True)]


def test_force_stiffness_rates_integrate_and_values_map() -> None:
    env = pg.ForceStiffnessEnv(action="rate", control_per_step=10)
    env.reset(seed=0)
    f0, k0 = env.batch.demand(0)
    env.step(np.array([0.5, -0.2], np.float32))
    f1, k1 = env.batch.demand(0)
    # 10 samples of 1 ms at half the 5 kN/s force rate and a fifth of the 1e5 N/(m s) stiffness rate.
    assert f1 - f0 == pytest.approx(0.5 * 5e3 * 10e-3)
    assert k1 - k0 == pytest.approx(-0.2 * 1e5 * 10e-3, rel=1e-6)
    env = pg.ForceStiffnessEnv(force_range=(-100, 100), stiffness_range=(4000, 10000))
    env.reset(seed=0)
    obs, *_ = env.step(np.array([0.25, -1.0], np.float32))
    assert env.batch.demand(0) == pytest.approx((25.0, 4000.0))
    assert obs[7:] == pytest.approx([0.25, -1.0])


def test_position_tracking_reward_follows_the_error() -> None:
    env = pg.CylinderEnv(action_cost=0.0)
    env.reset(seed=0)
    _, r, *_ = env.step(np.zeros(2))
    _, _, e = env.batch.reference(0)
    assert r == pytest.approx(-((e / 0.01) ** 2))


def test_render_draws_the_cylinder_and_the_traces() -> None:
    env = pg.CylinderEnv(render_mode="rgb_array")
    env.reset(seed=0)
    first = env.render()
    assert first is not None and first.shape == (360, 480, 3) and first.dtype == np.uint8
    for _ in range(50):
        env.step(np.array([0.2, -0.2], np.float32))
    later = env.render()
    assert later is not None and not np.array_equal(first, later)
    assert pg.CylinderEnv().render() is None
    frames = pg.CylinderVectorEnv(2, render_mode="rgb_array")
    frames.reset(seed=0)
    assert frames.render()[0].shape == (360, 480, 3)


SIMD = [p for p in pc.simd_paths()["available"] if p != "scalar"]


@pytest.mark.parametrize(("single", "vector"), KINDS)
@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP])
@pytest.mark.parametrize("options", [RICH, CONTACT], ids=["rich", "contact"])
def test_every_simd_path_steps_the_vector_env_bitwise_as_the_scalar_one(
        single: type, vector: type, mode: AutoresetMode, options: dict[str, Any]) -> None:
    # 37 environments: through rayon, in lane groups and a remainder group
    # (37 is no multiple of 4, 8 or 16); then 3: one group, serially.
    steps = 60 if single is pg.ForceStiffnessEnv else 150
    # Valve commands need longer episodes than demands to reach an end stop.
    options = {**options, "max_episode_steps": 25 if single is pg.ForceStiffnessEnv else 120}
    bias = np.where(np.arange(37)[:, None] % 2 == 0, [0.7, -0.7], [-0.7, 0.7]).astype(np.float32)
    acts = np.clip(actions(37, steps, seed=5) + (bias if single is pg.CylinderEnv else 0), -1, 1)
    for n in (37, 3):
        def run(simd: str, n: int = n) -> tuple[list[Any], list[Any]]:
            env = vector(n, autoreset_mode=mode, simd=simd, **options)
            assert env.batch.simd == simd
            out: list[Any] = [env.reset(seed=21)[0]]
            for a in acts[:, :n]:
                o, r, te, tr, info = env.step(a)
                out += [o, r, te, tr, info.get("final_obs"), info.get("end_stop"), info.get("diverged")]
            return out, [env.batch.plant_state(i) for i in range(n)]

        want, plants = run("scalar")
        if single is pg.CylinderEnv and n == 37:
            assert any(te.any() for te in want[3::7]), "some episodes ended on an end stop"
        for simd in SIMD:
            got, got_plants = run(simd)
            for k, (x, y) in enumerate(zip(want, got, strict=True)):
                assert data_equivalence(x, y, exact=True), (simd, n, k)
            assert got_plants == plants, (simd, n)


def test_the_simd_path_is_chosen_checked_and_kept() -> None:
    paths = pc.simd_paths()
    assert pg.CylinderVectorEnv(2).batch.simd == paths["default"]
    for simd in paths["available"]:
        v = pg.ForceStiffnessVectorEnv(20, simd=simd, **RICH)
        v.reset(seed=4)
        w = pickle.loads(pickle.dumps(v))
        assert w.batch.simd == simd and copy.deepcopy(v).batch.simd == simd
        a = actions(20, 1)[0]
        assert np.array_equal(v.step(a)[0], w.step(a)[0])
    with pytest.raises(pc.InputError, match="simd"):
        pg.CylinderVectorEnv(2, simd="neon")
    with pytest.raises(pc.PneuctlTypeError, match="simd"):
        pg.CylinderVectorEnv(2, simd=4)
    for simd in {"sse2", "avx2", "avx512"} - set(paths["available"]):
        with pytest.raises(pc.InputError, match="simd"):
            pg.CylinderVectorEnv(2, simd=simd)


def test_pneuctl_simd_sets_the_default_path_and_a_given_one_wins(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("PNEUCTL_SIMD", "scalar")
    assert pg.CylinderVectorEnv(2).batch.simd == "scalar"
    assert pg.CylinderVectorEnv(2, simd="sse2").batch.simd == "sse2"
    # A bad variable is an error only where it is read: no simd given.
    monkeypatch.setenv("PNEUCTL_SIMD", "neon")
    with pytest.raises(pc.InputError, match="simd"):
        pg.CylinderVectorEnv(2)
    assert pg.CylinderVectorEnv(2, simd="scalar").batch.simd == "scalar"


@pytest.mark.parametrize(("single", "vector"), KINDS)
def test_envs_pickle_and_copy_and_continue_bitwise(single: type, vector: type) -> None:
    env = single(**RICH)
    env.reset(seed=3)
    for a in actions(1, 5)[:, 0]:
        env.step(a)
    # copy.copy too is a whole copy: a shallow one shared the engine, so the
    # original and the copy stepped one plant and diverged at once.
    twins = [pickle.loads(pickle.dumps(env)), copy.deepcopy(env), copy.copy(env), copy.copy(env.batch)]
    assert all(twin.batch is not env.batch for twin in twins[:3])
    for a in actions(1, 10, seed=1)[:, 0]:
        x = env.step(a)
        for twin in twins[:3]:
            y = twin.step(a)
            assert np.array_equal(x[0], y[0]) and x[1:4] == y[1:4]
        assert np.array_equal(x[0], twins[3].step_one(a)[0])
    v = vector(4, **RICH)
    v.reset(seed=0)
    vtwins = [pickle.loads(pickle.dumps(v)), copy.copy(v), copy.deepcopy(v)]
    assert all(w.batch is not v.batch for w in vtwins)
    for a in actions(4, 3, seed=2):
        x = v.step(a)
        for w in vtwins:
            y = w.step(a)
            assert all(np.array_equal(p, q) for p, q in zip(x[:4], y[:4], strict=True))
    with pytest.raises(pc.InputError, match="EnvBatch"):
        pc._core._restore_env_batch(b"PNEU garbage")


def test_async_vector_env_runs_the_single_env() -> None:
    fns = [lambda: pg.CylinderEnv(**RICH) for _ in range(2)]
    env = gymnasium.vector.AsyncVectorEnv(fns)
    try:
        o1, _ = env.reset(seed=4)
        ours = pg.CylinderVectorEnv(2, **RICH)
        o2, _ = ours.reset(seed=4)
        assert np.array_equal(o1, o2)
        for a in actions(2, 30):
            assert np.array_equal(env.step(a)[0], ours.step(a)[0])
    finally:
        env.close()


def test_make_vec_uses_the_rust_vector_env() -> None:
    v = gymnasium.make_vec("pneuctl/ForceStiffness-v0", num_envs=3, vectorization_mode="vector_entry_point",
                           task="contact")
    assert isinstance(v, pg.ForceStiffnessVectorEnv)
    obs, _ = v.reset(seed=0)
    assert obs.shape == (3, 9) and v.batch.episode(0)[2] is not None


def test_bad_input_raises_pneuctl_errors_naming_the_argument() -> None:
    cases = [
        (lambda: pg.CylinderEnv(substeps=0), "substeps"),
        (lambda: pg.CylinderEnv(randomize={"stroke": (0.1, 0.2)}), "stroke"),
        (lambda: pg.CylinderEnv(randomize={"mass": (-1.0, 2.0)}), "mass"),
        (lambda: pg.CylinderEnv(task="wall"), "task"),
        (lambda: pg.CylinderEnv(reference="sine"), "reference"),
        (lambda: pg.CylinderEnv(render_mode="human"), "render_mode"),
        (lambda: pg.CylinderEnv(task="contact", initial_x=0.01), "initial_x"),
        (lambda: pg.ForceStiffnessEnv(action="torque"), "action"),
        (lambda: pg.ForceStiffnessEnv(force_range=(10, -10)), "force_range"),
        (lambda: pg.ForceStiffnessEnv(controller=pc.SlidingModeController(pc.ActuatorParams(), mode="max_stiffness")),
         "controller"),
        (lambda: pg.CylinderEnv().reset(seed=-1), "seed"),
        (lambda: pg.CylinderEnv().reset(options={"foo": 1}), "options"),
        (lambda: pg.CylinderVectorEnv(0), "num_envs"),
        (lambda: pg.CylinderVectorEnv(2, autoreset_mode="later"), "autoreset_mode"),
        (lambda: pg.CylinderVectorEnv(2).reset(seed=[1]), "seed"),
    ]
    for make, name in cases:
        with pytest.raises(pc.PneuctlError, match=name):
            make()
    env = pg.CylinderEnv()
    with pytest.raises(pc.InputError, match="reset"):
        env.step(np.zeros(2))
    env.reset(seed=0)
    with pytest.raises(pc.InputError, match=r"action\[0\]\[0\]"):
        env.step(np.array([np.nan, 0.0]))
    with pytest.raises(pc.PneuctlTypeError, match="action"):
        env.step("up")
    with pytest.raises(pc.InputError, match="action"):
        env.step(np.zeros(3))
    v = pg.CylinderVectorEnv(2)
    v.reset(seed=0)
    with pytest.raises(pc.InputError, match="actions"):
        v.step(np.zeros((3, 2)))
    with pytest.raises(pc.InputError, match=r"action\[1\]\[1\]"):
        v.step(np.array([[0.0, 0.0], [0.0, np.inf]]))


@pytest.mark.parametrize("bad", [np.array([1 + 2j, 0]), np.array([True, False]), "ab", None, [1.0],
                                 np.array([[0.0, 0.0]]), np.array([1e400, 0.0]), [float("nan"), 0.0],
                                 object()])
def test_hostile_actions_give_project_errors(bad: Any) -> None:
    env = pg.ForceStiffnessEnv()
    env.reset(seed=0)
    with pytest.raises(pc.PneuctlError, match="action"):
        env.step(bad)
    # The environment is untouched by a refused step and goes on.
    assert env.step(np.zeros(2))[0].shape == (9,)


def test_any_real_array_layout_is_an_action() -> None:
    v = pg.CylinderVectorEnv(3)
    ref = pg.CylinderVectorEnv(3)
    v.reset(seed=2)
    ref.reset(seed=2)
    a = np.array([[0.1, -0.1], [0.3, 0.2], [-0.5, 0.4]])
    layouts = [a.tolist(), np.asfortranarray(a), a.astype(np.float32), np.repeat(a, 2, axis=1)[:, ::2]]
    for k, layout in enumerate(layouts):
        got = v.step(layout)[0]
        want = ref.step(a.astype(np.float32) if k == 2 else a)[0]
        assert np.array_equal(got, want), k
    single = pg.CylinderEnv()
    single.reset(seed=0)
    twin = pg.CylinderEnv()
    twin.reset(seed=0)
    for act in ([0.2, -0.3], (0.2, -0.3), np.array([0.2, -0.3])[::1], np.array([[0.2, 0.0], [-0.3, 0.0]])[:, 0]):
        assert np.array_equal(single.step(act)[0], twin.step(np.array([0.2, -0.3]))[0])


def test_ctrl_c_stops_a_long_vector_step_and_reset_recovers() -> None:
    """SIGINT 1 s into a vector step of several seconds of work ends it with
    KeyboardInterrupt; the batch then refuses to step until reset, and works
    after (a subprocess: a signal must reach a main thread)."""
    import subprocess
    import sys
    import textwrap

    script = textwrap.dedent("""
        import os, signal, threading, time
        import numpy as np
        import pneuctl as pc
        import pneuctl.gym as pg
        # 1000 substeps x 100 controller samples per env step, 2048 envs: 2e8 RK4 steps (several s).
        v = pg.ForceStiffnessVectorEnv(2048, substeps=1000, control_per_step=100, dt_control=1e-2)
        v.reset(seed=0)
        sent = []
        def fire():
            time.sleep(1.0)
            sent.append(time.perf_counter())
            os.kill(os.getpid(), signal.SIGINT)
        threading.Thread(target=fire, daemon=True).start()
        try:
            v.step(np.zeros((2048, 2)))
            print("FINISHED")
        except KeyboardInterrupt:
            lag = time.perf_counter() - sent[0]
            try:
                v.step(np.zeros((2048, 2)))
                print("STEPPED")
            except pc.InputError as e:
                assert "reset" in str(e), e
            v.reset(seed=1)
            print(f"INTERRUPTED {lag:.3f}")
    """)
    r = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120, check=False)
    assert r.returncode == 0, r.stderr
    words = r.stdout.split()
    assert words[0] == "INTERRUPTED", r.stdout
    assert float(words[1]) < 0.5, "stopped within a few environments' work of the signal"


def steps_to_truncation(env: Any, limit: int) -> int:
    """Step ``env`` (single or vector, zero actions: the piston stays at
    rest) until it truncates; the steps taken (or limit + 1 if it did not)."""
    env.reset(seed=0)
    shape = env.action_space.shape
    for i in range(1, limit + 2):
        _, _, te, tr, _ = env.step(np.zeros(shape, np.float32))
        assert not np.any(te)
        if np.any(tr):
            assert np.all(tr)
            return i
    return limit + 1


@pytest.mark.parametrize(("env_id", "default"), [("pneuctl/Cylinder-v0", 2000), ("pneuctl/ForceStiffness-v0", 200)])
def test_the_registered_limit_is_the_one_make_make_vec_and_the_env_keep(env_id: str, default: int) -> None:
    # gymnasium.make(id, max_episode_steps=n) truncated at the env's own 2000 (200): the
    # spec had no limit and the env kept its own. Now the id carries it, and every
    # way of making the env truncates where its spec says.
    assert gymnasium.spec(env_id).max_episode_steps == default
    longer = default + 300
    single = pg.CylinderEnv if "Cylinder" in env_id else pg.ForceStiffnessEnv
    cases: list[tuple[Any, int]] = [
        (gymnasium.make(env_id), default),
        (gymnasium.make(env_id, max_episode_steps=longer), longer),
        (gymnasium.make(env_id, max_episode_steps=7), 7),
        (gymnasium.make_vec(env_id, 2, vectorization_mode="vector_entry_point"), default),
        (gymnasium.make_vec(env_id, 2, vectorization_mode="vector_entry_point", max_episode_steps=longer), longer),
        (gymnasium.make_vec(env_id, 2, vectorization_mode="sync", max_episode_steps=longer), longer),
        (single(), default),
        (single(max_episode_steps=longer), longer),
    ]
    for env, limit in cases:
        if not isinstance(env, gymnasium.vector.VectorEnv):
            assert env.spec is None or env.spec.max_episode_steps == limit
        assert steps_to_truncation(env, longer) == limit, (env, limit)
    # Without a limit of its own (what make's entry point builds) the env runs on.
    assert steps_to_truncation(single(max_episode_steps=None), longer) == longer + 1


@pytest.mark.parametrize(("single", "vector"), KINDS)
def test_render_fps_is_the_step_rate(single: type, vector: type) -> None:
    # render_fps was 30 while a step is 1 ms: videos played 33x slow. Now one
    # frame per step at the step rate: frame k shows the plant at t = k / fps.
    fs = single is pg.ForceStiffnessEnv
    for options, step in [({}, 1e-2 if fs else 1e-3), ({"dt_control": 2e-3}, 2e-2 if fs else 2e-3),
                          ({"control_per_step": 4} if fs else {"substeps": 4}, 4e-3 if fs else 1e-3)]:
        env = single(render_mode="rgb_array", **options)
        assert env.metadata["render_fps"] == pytest.approx(1.0 / step)
        assert vector(2, **options).metadata["render_fps"] == env.metadata["render_fps"]
        env.reset(seed=0)
        frames = [env.render()]
        for _ in range(5):
            env.step(np.zeros(2, np.float32))
            frames.append(env.render())
        assert len(frames) == 6
        assert env.batch.plant_state(0)[4] == pytest.approx(5 / env.metadata["render_fps"])
    assert single.metadata["render_fps"] == (100.0 if fs else 1000.0), "the class's is the default step's"


def test_stepping_an_ended_episode_says_it_ended_and_reset_is_needed() -> None:
    env = pg.CylinderEnv(max_episode_steps=1)
    with pytest.raises(pc.InputError, match=r"no episode yet: call reset\(\)"):
        env.step(np.zeros(2))
    env.reset(seed=0)
    assert env.step(np.zeros(2))[3]
    with pytest.raises(pc.InputError, match=r"^the episode of the environment has ended \(terminated or truncated"
                                            r"; autoreset is disabled\): call reset\(\)"):
        env.step(np.zeros(2))
    env.reset()
    env.step(np.zeros(2))


def test_env_batch_is_exported() -> None:
    assert pc.EnvBatch is pc._core.EnvBatch and "EnvBatch" in pc.__all__
    assert isinstance(pg.CylinderEnv().batch, pc.EnvBatch)
    from pneuctl import EnvBatch

    # The class says it lives in pneuctl; it does now, so it pickles by name.
    assert EnvBatch.__module__ == "pneuctl" and pickle.loads(pickle.dumps(EnvBatch)) is EnvBatch


@pytest.mark.parametrize("scale", [1e-300, 5e-324, 1e-10, 0.0, -1.0])
@pytest.mark.parametrize("task", ["position", "contact"])
def test_tiny_error_scales_are_refused(scale: float, task: str) -> None:
    # error_scale=1e-300 gave reward -inf (the error divided by it, squared).
    for make in (lambda: pg.CylinderEnv(task=task, error_scale=scale),
                 lambda: pg.ForceStiffnessVectorEnv(2, task=task, error_scale=scale)):
        with pytest.raises(pc.InputError, match=r"argument error_scale = .* must be finite and within \[1e-09"):
            make()
    env = pg.CylinderEnv(task=task, error_scale=1e-9)
    env.reset(seed=0)
    assert np.isfinite(env.step(np.ones(2, np.float32))[1])


@pytest.mark.parametrize("make", [pg.CylinderEnv, pg.ForceStiffnessEnv,
                                  lambda **o: pg.CylinderVectorEnv(2, **o),
                                  lambda **o: pg.ForceStiffnessVectorEnv(2, **o)])
def test_an_unknown_option_is_named_with_the_env_and_its_options(make: Any) -> None:
    # It named the internal make_batch (a TypeError not the project's).
    with pytest.raises(pc.PneuctlTypeError, match=r"Env\(\) got an unexpected keyword argument 'bogus'; its "
                                                 r"options: params, task") as e:
        make(bogus=1)
    assert "make_batch" not in str(e.value)
