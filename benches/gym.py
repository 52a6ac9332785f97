"""Benchmark pneuctl's gymnasium environments against gymnasium's own vectorisation.

    python benches/gym.py            # full run: writes its section of BENCHMARKS.md
    python benches/gym.py --smoke    # tiny sizes (a few seconds); the gates still run
    python benches/gym.py --out DIR  # write the section into DIR/gym.md instead

Peers, side by side in one run, all on "pneuctl/Cylinder-v0" (position
tracking of the Fig. 4 sine, 1 kHz control, 10 RK4 substeps, episodes of
2000 steps, autoreset "next step"):

- ``CylinderVectorEnv(N)``: one Rust call steps all N (GIL released, rayon),
  the plants of groups of environments side by side in SIMD lanes (the
  widest path this CPU has); and the same with ``simd="scalar"`` (one
  environment at a time), where N >= 1024;
- ``SyncVectorEnv`` over N ``CylinderEnv`` (gymnasium's Python loop);
- ``AsyncVectorEnv`` over N ``CylinderEnv`` (one worker process each: run
  only where N processes fit the machine);
- a hand-written ``gymnasium.Env`` around ``Plant`` (what a user writes
  without this package), single env only.

Correctness gate first: the Rust vector env must equal SyncVectorEnv over the
single envs bitwise (observations, rewards, flags) over steps that cross
episode ends, and its SIMD path the scalar one, else the script exits 1
before timing. Timings: env steps per
second, best of k rounds with the candidates interleaved round by round (a
shared machine drifts); single-env latencies are medians of timeit repeats.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import os
import platform
import statistics
import subprocess
import sys
import time
import timeit
from pathlib import Path
from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AsyncVectorEnv, SyncVectorEnv

import pneuctl as pc
import pneuctl.gym as pg

ROOT = Path(__file__).resolve().parent.parent
START, END = "<!-- benches/gym.py:start -->", "<!-- benches/gym.py:end -->"

FULL = {"sizes": [1, 64, 1024, 4096], "async_sizes": [1, 64], "fs_sizes": [1024, 4096], "seconds": 0.4,
        "hand_sizes": [1, 1024],
        "rounds": 5, "gate_n": 64,
        "gate_steps": 2100, "latency_number": 20_000, "latency_repeat": 7}
SMOKE = {"sizes": [1, 64], "async_sizes": [2], "fs_sizes": [64], "hand_sizes": [1, 64], "seconds": 0.02,
         "rounds": 1, "gate_n": 40,
         "gate_steps": 60,
         "latency_number": 500, "latency_repeat": 3}
TARGETS = {"sync_ratio_1024": 50.0, "steps_4096": 1e6, "single_overhead": 3.0}


class HandWrittenEnv(gymnasium.Env[np.ndarray, np.ndarray]):
    """What a user writes around ``Plant`` without pneuctl.gym: the same task
    (Fig. 4 sine, 1 kHz, 10 substeps), numpy observation, Python reward."""

    def __init__(self) -> None:
        self.params = pc.ActuatorParams()
        self.plant = pc.Plant(self.params, dt=1e-4)
        self.ref = pc.Reference.sine(0.04, 0.5)
        self.observation_space = spaces.Box(-10.0, 10.0, shape=(7,), dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self.a_max = self.params.valve_area_max
        self.h = 0.5 * self.params.stroke
        self.p_s = self.params.p_supply
        self.steps = 0

    def _obs(self) -> np.ndarray:
        x, v, p_a, p_b = self.plant.state
        r, dr, _, _ = self.ref(self.plant.t)
        o = np.array([x / self.h, v / 0.5, p_a / self.p_s, p_b / self.p_s, 0.0, r / self.h, dr / 0.5])
        return np.clip(o, -10.0, 10.0).astype(np.float32)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        self.plant.reset()
        self.steps = 0
        return self._obs(), {}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        a = np.clip(action, -1.0, 1.0)
        x, *_ = self.plant.step(float(a[0]) * self.a_max, float(a[1]) * self.a_max, n=10)
        self.steps += 1
        e = (x - self.ref(self.plant.t)[0]) / 0.01
        reward = -e * e - 1e-3 * 0.5 * float(a @ a)
        terminated = abs(x) >= self.h
        return self._obs(), reward - 100.0 * terminated, terminated, self.steps >= 2000 and not terminated, {}


def actions_for(n: int, steps: int, seed: int = 0) -> np.ndarray:
    """Small random valve commands (the Fig. 4 task stays inside the stroke)."""
    return (0.2 * np.random.default_rng(seed).uniform(-1, 1, size=(steps, n, 2))).astype(np.float32)


def gate(cfg: dict[str, Any]) -> tuple[bool, str]:
    n, steps = cfg["gate_n"], cfg["gate_steps"]
    ours = pg.CylinderVectorEnv(n, max_episode_steps=50)
    scalar = pg.CylinderVectorEnv(n, max_episode_steps=50, simd="scalar")
    sync = SyncVectorEnv([lambda: pg.CylinderEnv(max_episode_steps=50) for _ in range(n)])
    ok = np.array_equal(ours.reset(seed=1)[0], sync.reset(seed=1)[0])
    scalar.reset(seed=1)
    for a in actions_for(n, steps, seed=2) * 5:
        r1, r2, r3 = ours.step(a), sync.step(a), scalar.step(a)
        ok = ok and all(np.array_equal(x, y) and np.array_equal(x, z)
                        for x, y, z in zip(r1[:4], r2[:4], r3[:4], strict=True))
    sync.close()
    return ok, (f"CylinderVectorEnv({n}) (simd {ours.batch.simd!r}) vs SyncVectorEnv over {n} CylinderEnv and vs "
                f"CylinderVectorEnv({n}, simd='scalar'), {steps} steps, episodes of 50")


def steps_per_second(make: Any, n: int, cfg: dict[str, Any], rounds: int) -> list[float]:
    """Each round: env steps / s over about cfg['seconds'] of stepping."""
    env = make(n)
    env.reset(seed=0)
    acts = actions_for(n, 64)
    # Calibrate the number of steps per round on a short run.
    t0 = time.perf_counter()
    k = 0
    while time.perf_counter() - t0 < 0.05 * cfg["seconds"] + 1e-3:
        env.step(acts[k % 64])
        k += 1
    per_step = (time.perf_counter() - t0) / k
    count = max(3, int(cfg["seconds"] / per_step))
    out = []
    for _ in range(rounds):
        t0 = time.perf_counter()
        for j in range(count):
            env.step(acts[j % 64])
        out.append(n * count / (time.perf_counter() - t0))
    env.close()
    return out


def measure(cfg: dict[str, Any]) -> dict[str, Any]:
    peers = {
        "rust": lambda n: pg.CylinderVectorEnv(n),
        "rust_scalar": lambda n: pg.CylinderVectorEnv(n, simd="scalar"),
        "sync": lambda n: SyncVectorEnv([pg.CylinderEnv for _ in range(n)]),
        "async": lambda n: AsyncVectorEnv([pg.CylinderEnv for _ in range(n)]),
        "hand_sync": lambda n: SyncVectorEnv([HandWrittenEnv for _ in range(n)]),
        "fs_rust": lambda n: pg.ForceStiffnessVectorEnv(n),
        "fs_rust_scalar": lambda n: pg.ForceStiffnessVectorEnv(n, simd="scalar"),
        "fs_sync": lambda n: SyncVectorEnv([pg.ForceStiffnessEnv for _ in range(n)]),
    }
    res: dict[str, dict[int, float]] = {k: {} for k in peers}
    sizes = sorted(set(cfg["sizes"]) | set(cfg["async_sizes"]) | set(cfg["fs_sizes"]))
    for n in sizes:
        names = ["rust", "sync"] if n in cfg["sizes"] else []
        names += ["rust_scalar"] if n in cfg["fs_sizes"] else []
        names += ["async"] if n in cfg["async_sizes"] else []
        names += ["hand_sync"] if n in cfg["hand_sizes"] else []
        names += ["fs_rust", "fs_rust_scalar", "fs_sync"] if n in cfg["fs_sizes"] else []
        best = dict.fromkeys(names, 0.0)
        # Interleave the peers round by round; keep each one's best round.
        for _ in range(cfg["rounds"]):
            for k in names:
                best[k] = max(best[k], max(steps_per_second(peers[k], n, cfg, 1)))
        for k in names:
            res[k][n] = best[k]
        print(f"  N={n}: " + ", ".join(f"{k} {v:.3g}/s" for k, v in best.items()), flush=True)
    return res


def latencies(cfg: dict[str, Any]) -> dict[str, float]:
    """Median ns per call: Plant.step(n=10), CylinderEnv.step, the hand-written env's step."""
    p = pc.ActuatorParams()
    plant = pc.Plant(p, dt=1e-4)
    env = pg.CylinderEnv(max_episode_steps=10**9)
    env.reset(seed=0)
    hand = HandWrittenEnv()
    hand.reset(seed=0)
    # Valves shut: the same physics in every peer (RK4 of a resting piston,
    # no flow to evaluate: the cheapest plant step, so the wrappers' overhead
    # shows at its largest), and no episode ever ends.
    a = np.zeros(2, np.float32)
    g = {"plant": plant, "env": env, "hand": hand, "a": a}
    out = {}
    for name, stmt in (("plant", "plant.step(0.0, 0.0, n=10)"), ("env", "env.step(a)"), ("hand", "hand.step(a)")):
        r = timeit.repeat(stmt, globals=g, number=cfg["latency_number"], repeat=cfg["latency_repeat"])
        out[name] = statistics.median(t / cfg["latency_number"] * 1e9 for t in r)
    return out


FLOOR_CODE = """
import time, numpy as np, pneuctl.gym as pg
n = 4096
v = pg.CylinderVectorEnv(n, simd=SIMD); v.reset(seed=0)
a = (0.2 * np.random.default_rng(0).uniform(-1, 1, size=(64, n, 2))).astype(np.float32)
best = float("inf")
for _ in range(ROUNDS):
    t0 = time.perf_counter(); k = 0
    while time.perf_counter() - t0 < SECONDS:
        v.step(a[k % 64]); k += 1
    best = min(best, (time.perf_counter() - t0) / (k * n))
print(best * 1e9)
"""


def serial_floor(cfg: dict[str, Any], simd: str | None = None) -> float:
    """ns per environment step of CylinderVectorEnv(4096, simd=simd) on ONE
    rayon thread (RAYON_NUM_THREADS=1, a fresh interpreter): the Rust work
    itself, the floor no vectorisation over processes goes under on one core."""
    code = (FLOOR_CODE.replace("ROUNDS", str(cfg["rounds"])).replace("SECONDS", str(cfg["seconds"]))
            .replace("SIMD", repr(simd)))
    r = subprocess.run([sys.executable, "-c", code], env={**os.environ, "RAYON_NUM_THREADS": "1"},
                       capture_output=True, text=True, check=True)
    return float(r.stdout.strip().splitlines()[-1])


def machine() -> str:
    cpu = "?"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return (f"{platform.platform()}, {os.cpu_count()} CPUs ({cpu}), Python {platform.python_version()}, "
            f"numpy {np.__version__}, gymnasium {gymnasium.__version__}, pneuctl {pc.__version__}")


def render(cfg: dict[str, Any], res: dict[str, Any], lat: dict[str, float], floors: tuple[float, float],
           gate_msg: str, wall: float, load: tuple[tuple[float, ...], tuple[float, ...]]) -> str:
    floor, floor_scalar = floors
    simd = pc.simd_paths()["default"]
    when = _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    rust, sync, asyn = res["rust"], res["sync"], res["async"]
    lines = [
        START,
        "## Evidence: gymnasium environments (written by `python benches/gym.py`, not regenerated by `run.py`)",
        "",
        f"One run of `python benches/gym.py` on {when}, {wall:.0f} s in total; {machine()}. Load average "
        f"before/after: {' / '.join(f'{v:.2f}' for v in load[0])} → {' / '.join(f'{v:.2f}' for v in load[1])} "
        "(a shared 2-core machine: expect ±10-20 % between runs).",
        "",
        '"pneuctl/Cylinder-v0", position tracking of the Fig. 4 sine, 1 kHz control step, 10 RK4 substeps, '
        "episodes of 2000 steps, next-step autoreset, small random valve commands (±0.2). Env steps per second, "
        f"best of {cfg['rounds']} rounds of about {cfg['seconds']:g} s, the peers interleaved round by round. "
        f"Gate (passed before any timing): {gate_msg}, bitwise.",
        "",
        # The table is a snippet section: docs/interop.md includes it.
        "<!-- --8<-- [start:gym] -->",
        "| num_envs | `CylinderVectorEnv` (one Rust call) | `SyncVectorEnv` of `CylinderEnv` | "
        "`AsyncVectorEnv` of `CylinderEnv` | `SyncVectorEnv` of a hand-written env | × vs Sync | × vs Async | "
        "× vs Sync of hand-written |",
        "|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    hand = res["hand_sync"]

    def cell(d: dict[int, float], n: int, ratio: bool = False) -> str:
        if n not in d:
            return "-"
        return f"{rust[n] / d[n]:,.1f}" if ratio else f"{d[n]:,.0f}"

    for n in cfg["sizes"]:
        lines.append(f"| {n:,} | {rust[n]:,.0f} | {cell(sync, n)} | {cell(asyn, n)} | {cell(hand, n)} | "
                     f"{cell(sync, n, True)} | {cell(asyn, n, True)} | {cell(hand, n, True)} |")
    lines += [
        "<!-- --8<-- [end:gym] -->",
        "",
        f"AsyncVectorEnv starts one worker process per environment; it ran at N = "
        f"{', '.join(str(s) for s in cfg['async_sizes'])} only (1,024 or 4,096 processes do not fit a 2-core, "
        "24 GB machine). The hand-written `gymnasium.Env` around `Plant` (same task, numpy observation, "
        "reward in Python: what a user writes without `pneuctl.gym`) ran at N = "
        f"{', '.join(str(s) for s in cfg['hand_sizes'])}.",
        "",
        '"pneuctl/ForceStiffness-v0" (the sliding-mode controller inside: 10 controller samples and 100 RK4 '
        "steps per env step, a 100 Hz policy), the same method:",
        "",
        "| num_envs | `ForceStiffnessVectorEnv` | `SyncVectorEnv` of `ForceStiffnessEnv` | × vs Sync |",
        "|---:|---:|---:|---:|",
        *[f"| {n:,} | {res['fs_rust'][n]:,.0f} | {res['fs_sync'][n]:,.0f} | "
          f"{res['fs_rust'][n] / res['fs_sync'][n]:,.1f} |" for n in cfg["fs_sizes"]],
        "",
        f"SIMD lanes: the same vector environments with their plants stepped in lanes (`simd={simd!r}`, the "
        f"default here: {pc.simd_paths()['runs'][simd]} environments a group) or one at a time "
        "(`simd=\"scalar\"`), env steps per second, interleaved with the rows above:",
        "",
        "| num_envs | `CylinderVectorEnv` lanes | scalar | × | `ForceStiffnessVectorEnv` lanes | scalar | × |",
        "|---:|---:|---:|---:|---:|---:|---:|",
        *[f"| {n:,} | {rust[n]:,.0f} | {res['rust_scalar'][n]:,.0f} | {rust[n] / res['rust_scalar'][n]:.2f} | "
          f"{res['fs_rust'][n]:,.0f} | {res['fs_rust_scalar'][n]:,.0f} | "
          f"{res['fs_rust'][n] / res['fs_rust_scalar'][n]:.2f} |" for n in cfg["fs_sizes"] if n in rust],
        "",
        f"On one core (`CylinderVectorEnv(4096)`, `RAYON_NUM_THREADS=1`, a fresh interpreter, best of "
        f"{cfg['rounds']}): {floor:,.0f} ns per environment step in lanes against {floor_scalar:,.0f} ns one at a "
        f"time, ×{floor_scalar / floor:.2f}.",
        "",
        "Single environment, median per call (`timeit`, "
        f"{cfg['latency_number']:,} calls × {cfg['latency_repeat']}):",
        "",
        "| call | ns per call | × vs `Plant.step(n=10)` |",
        "|---|---:|---:|",
        f"| `Plant.step(0, 0, n=10)` (the plant's 10 substeps from Python, valves shut) | {lat['plant']:,.0f} | 1.00 |",
        f"| `CylinderEnv.step(action)` (obs, reward, flags, info) | {lat['env']:,.0f} | "
        f"{lat['env'] / lat['plant']:.2f} |",
        f"| hand-written `gymnasium.Env` around `Plant` | {lat['hand']:,.0f} | {lat['hand'] / lat['plant']:.2f} |",
        "",
        "Targets:",
        "",
    ]
    checks = [
        (f"≥ {TARGETS['sync_ratio_1024']:g}× SyncVectorEnv of `CylinderEnv` at 1,024 envs",
         rust[1024] / sync[1024] if 1024 in rust else None, TARGETS["sync_ratio_1024"], "×"),
        (f"(the same against SyncVectorEnv of the hand-written env, ≥ {TARGETS['sync_ratio_1024']:g}×)",
         rust[1024] / hand[1024] if 1024 in hand else None, TARGETS["sync_ratio_1024"], "×"),
        (f"≥ {TARGETS['steps_4096']:.0e} env steps/s at 4,096 envs (2 cores)", rust.get(4096),
         TARGETS["steps_4096"], "/s"),
    ]
    for what, got, want, unit in checks:
        verdict = "not measured in this run" if got is None else (
            f"{got:,.3g}{unit} — {'met' if got >= want else 'MISSED'}")
        lines.append(f"- {what}: {verdict}")
    ratio = lat["env"] / lat["plant"]
    lines.append(f"- single env per-step within {TARGETS['single_overhead']:g}× `Plant.step(n=10)`: "
                 f"{ratio:.2f}× — {'met' if ratio <= TARGETS['single_overhead'] else 'MISSED'}")
    cores = os.cpu_count() or 1
    big = max(cfg["sizes"])
    sync_ns = 1e9 / sync[big]
    lines += [
        "",
        f"Where the ceiling is: one environment step costs {floor:,.0f} ns of Rust on one core "
        "(`CylinderVectorEnv(4096)` with `RAYON_NUM_THREADS=1`: the 10 RK4 substeps, the reward, the "
        f"observation), while `SyncVectorEnv` of `CylinderEnv` takes {sync_ns:,.0f} ns per environment step at "
        f"N = {big:,} (the same Rust step plus gymnasium's Python loop). One Rust call removes the Python part "
        f"and spreads the rest over {cores} cores, so it can be at most about {sync_ns / (floor / cores):,.1f}× "
        "faster than SyncVectorEnv of `CylinderEnv` here, whatever the implementation: a 50× gain needs a "
        "single environment 50× slower than the vector one's per-environment cost, as a hand-written env around "
        "`Plant` is closer to being (the issue timed one at 62 µs per step; the one here, kept lean, "
        f"{lat['hand'] / 1e3:,.1f} µs).",
    ]
    lines += ["", END]
    return "\n".join(lines) + "\n"


def write_section(path: Path, section: str) -> None:
    text = path.read_text() if path.exists() else ""
    if START in text and END in text:
        i, j = text.index(START), text.index(END) + len(END)
        text = text[:i] + section.rstrip("\n") + text[j:]
    else:
        text = text.rstrip("\n") + "\n\n" + section
    path.write_text(text)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--smoke", action="store_true", help="tiny sizes: checks the script and the gate")
    ap.add_argument("--out", type=Path, default=None, help="write the section into DIR/gym.md")
    args = ap.parse_args(argv)
    cfg = SMOKE if args.smoke else FULL
    t_start = time.perf_counter()
    load0 = os.getloadavg()
    ok, msg = gate(cfg)
    print(f"gate: {msg}: {'PASS' if ok else 'FAIL'}", flush=True)
    if not ok:
        return 1
    res = measure(cfg)
    lat = latencies(cfg)
    floor, floor_scalar = serial_floor(cfg), serial_floor(cfg, "scalar")
    print(f"  one env step on one core: {floor:.0f} ns in lanes, {floor_scalar:.0f} ns scalar", flush=True)
    print(f"  Plant.step(n=10) {lat['plant']:.0f} ns, CylinderEnv.step {lat['env']:.0f} ns "
          f"({lat['env'] / lat['plant']:.2f}x), hand-written env {lat['hand']:.0f} ns", flush=True)
    section = render(cfg, res, lat, (floor, floor_scalar), msg, time.perf_counter() - t_start, (load0, os.getloadavg()))
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        write_section(args.out / "gym.md", section)
    elif not args.smoke:
        write_section(ROOT / "BENCHMARKS.md", section)
    else:
        print(section)
    return 0


if __name__ == "__main__":
    sys.exit(main())
