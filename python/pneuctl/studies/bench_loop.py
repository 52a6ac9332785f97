"""``pneuctl bench-loop``: how well a Python loop keeps its period on this
machine, paced by :class:`pneuctl.rt.Loop` and by ``time.sleep`` (the peer
a user would write), bare and with a body (the Fig. 4 controller, or the
controller and the simulated bench), side by side in one run.

The ``time.sleep`` peer is written as a careful user would write it:
absolute deadlines (``next += period``, sleep for what is left), records
into arrays allocated before the run, late ticks skipped as the runner's
default does. Both measure the wake-up latency the same way: the wake-up
instant (``time.monotonic``) minus the deadline. The loops run in
interleaved slices of at most 1 s (each slice a fresh body), so that all of
them see the same load on a shared machine.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, Literal

import numpy as np

from .. import rt
from .._core import PositionController, SlidingModeController
from .harness import machine

Body = Literal["none", "controller", "controller+plant"]
#: The longest slice a loop runs before the next pacer's, s.
SLICE_S = 1.0
BODIES: tuple[Body, ...] = ("none", "controller", "controller+plant")


def _body(kind: Body, rate_hz: float) -> tuple[Callable[[float], None], rt.SimBench | None]:
    """The loop body: nothing, Fig. 4's controller on a fixed measurement,
    or the controller closing the loop on a SimBench (the bench's clock
    starts at the first read)."""
    from .scenarios import SCENARIOS, initial_state

    sc = SCENARIOS["fig4"]
    plant_p, model_p = sc.params()
    smc = SlidingModeController(model_p)
    pos = PositionController(model_p, lam=20.0)
    x_ref, k_ref = sc.x_ref, sc.k_ref
    assert k_ref is not None
    x0 = initial_state(sc)
    if kind == "none":
        return (lambda t: None), None
    if kind == "controller":
        m = rt.Measurement(*x0, 0.0)

        def control(t: float) -> None:
            f_d, df_d = pos.step(m.state, *x_ref(t))
            k_d, dk_d, _, _ = k_ref(t)
            smc.step(m.state, f_d, df_d, k_d, dk_d)

        return control, None
    bench = rt.SimBench(plant_p, 1e-4, state=x0)

    def closed(t: float) -> None:
        m = bench.read()
        f_d, df_d = pos.step(m.state, *x_ref(t))
        k_d, dk_d, _, _ = k_ref(t)
        bench.write(*smc.step(m.state, f_d, df_d, k_d, dk_d))

    return closed, bench


def run_runner(rate_hz: float, seconds: float, body: Body, **options: Any) -> dict[str, Any]:
    """The body paced by :class:`pneuctl.rt.Loop`: its records and counters."""
    f, _ = _body(body, rate_hz)
    loop = rt.Loop(rate_hz, duration=seconds, **options)
    for _, t in loop:
        f(t)
    return dict(loop._pacer.records())


def run_sleep(rate_hz: float, seconds: float, body: Body, priority: int | None = None) -> dict[str, Any]:
    """The body paced with ``time.sleep`` at absolute deadlines (the peer),
    under the same scheduling as the runner's (``priority``)."""
    restore = rt._schedule(rt._check_priority(priority), None)
    try:
        return _sleep_paced(rate_hz, seconds, body)
    finally:
        restore()


def _sleep_paced(rate_hz: float, seconds: float, body: Body) -> dict[str, Any]:
    f, _ = _body(body, rate_hz)
    period = 1.0 / rate_hz
    n = max(1, round(seconds * rate_hz))
    lat = np.full(n, np.nan)
    comp = np.full(n, np.nan)
    over = np.zeros(n, dtype=bool)
    mono, sleep = time.monotonic, time.sleep
    epoch = mono() + period
    k, i, missed, streak, longest = 0, 0, 0, 0, 0
    while k < n:
        deadline = epoch + k * period
        left = deadline - mono()
        if left > 0:
            sleep(left)
        wake = mono()
        lat[i] = wake - deadline
        f(k * period)
        done = mono()
        comp[i] = done - wake
        k += 1
        if done > epoch + k * period:  # overran the next deadline: skip the ones past
            over[i] = True
            streak += 1
            longest = max(longest, streak)
            nxt = max(k, math.ceil((done - epoch) / period))
            missed += nxt - k
            k = nxt
        else:
            streak = 0
        i += 1
    return {"latency": lat[:i], "compute": comp[:i], "ticks": i, "overruns": int(over[:i].sum()), "missed": missed,
            "longest_streak": longest}


def _merge(parts: list[dict[str, Any]]) -> dict[str, Any]:
    """The records of a pacer's slices as one run's."""
    return {"latency": np.concatenate([p["latency"] for p in parts]),
            "compute": np.concatenate([p["compute"] for p in parts]),
            **{k: sum(int(p[k]) for p in parts) for k in ("ticks", "overruns", "missed")},
            "longest_streak": max(int(p["longest_streak"]) for p in parts)}


def bench_loop(rate_hz: float, seconds: float, body: Body, out: Path | None = None, *, spin_us: float | None = None,
               priority: int | None = None, plots: bool = True,
               say: Callable[[str], None] = print) -> dict[str, Any]:
    """Run the comparison; write ``bench-loop.md``, ``bench-loop.json`` and
    ``bench-loop.png`` (the latency histograms) into ``out`` if given.
    Returns the rows and the machine."""
    bodies: list[Body] = ["none"] if body == "none" else ["none", body]
    configs = [(b, pacer) for b in bodies for pacer in ("pneuctl.rt.Loop", "time.sleep")]
    # Interleaved slices of at most SLICE_S: the pacers see the same load (a shared machine's changes by the second).
    n_slices = max(1, math.ceil(seconds / SLICE_S))
    say(f"{len(configs)} loops ({', '.join(f'{p}, body {b}' for b, p in configs)}) at {rate_hz:g} Hz for "
        f"{seconds:g} s each, in {n_slices} interleaved slices ...")
    before = machine()
    parts: dict[tuple[str, str], list[dict[str, Any]]] = {c: [] for c in configs}
    for _ in range(n_slices):
        for b, pacer in configs:
            if pacer == "time.sleep":
                parts[b, pacer].append(run_sleep(rate_hz, seconds / n_slices, b, priority))
            else:
                parts[b, pacer].append(run_runner(rate_hz, seconds / n_slices, b, spin_us=spin_us, priority=priority))
    rows: list[dict[str, Any]] = []
    lats: dict[str, np.ndarray] = {}
    for b, pacer in configs:
        rec = _merge(parts[b, pacer])
        s = rt._stats_of(rate_hz, rec)
        rows.append({"pacer": pacer, "body": b, **{k: getattr(s, k) for k in s.__dataclass_fields__}})
        lats[f"{pacer}, body {b}"] = rec["latency"]
    after = machine()
    ratio = {b: _row(rows, "time.sleep", b)["latency_p99"] / _row(rows, "pneuctl.rt.Loop", b)["latency_p99"]
             for b in bodies}
    if spin_us is None:
        spin_us = rt._default_spin(rate_hz, priority)
    result = {"rate_hz": rate_hz, "seconds": seconds, "spin_us": spin_us, "priority": priority,
              "machine_before": before, "machine_after": after, "rows": rows, "p99_ratio_sleep_over_loop": ratio}
    md = table(result)
    say(md)
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        (out / "bench-loop.md").write_text(md + "\n")
        (out / "bench-loop.json").write_text(json.dumps(result, indent=1, default=float) + "\n")
        if plots:
            _histograms(lats, rate_hz, out / "bench-loop.png")
    return result


def _row(rows: list[dict[str, Any]], pacer: str, body: str) -> dict[str, Any]:
    return next(r for r in rows if r["pacer"] == pacer and r["body"] == body)


def table(result: dict[str, Any]) -> str:
    """The markdown table of a :func:`bench_loop` result (latencies in us)."""
    m0, m1 = result["machine_before"], result["machine_after"]
    lines = [
        f"# pneuctl bench-loop: {result['rate_hz']:g} Hz for {result['seconds']:g} s per row (interleaved slices "
        f"of at most {SLICE_S:g} s)",
        "",
        f"{m0['cpu']}, {m0['cpus']} cores, kernel {m0['kernel']}, Python {m0['python']}; load average "
        f"{m0['load_avg_1min']:g} before, {m1['load_avg_1min']:g} after; spin {result['spin_us']:g} us, "
        f""
        f"{'SCHED_FIFO priority ' + str(result['priority']) if result['priority'] else 'SCHED_OTHER'} (both pacers).",
        "",
        "| pacer | body | ticks | latency p50 (us) | p99 | p99.9 | max | jitter (us) | body p50 (us) | body p99 "
        "| overruns | longest streak | skipped |",
        "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in result["rows"]:
        us = 1e6
        lines.append(f"| {r['pacer']} | {r['body']} | {r['ticks']} | {r['latency_p50'] * us:.1f} | "
                     f"{r['latency_p99'] * us:.1f} | {r['latency_p999'] * us:.1f} | {r['latency_max'] * us:.1f} | "
                     f"{r['jitter'] * us:.1f} | {r['compute_p50'] * us:.1f} | {r['compute_p99'] * us:.1f} | "
                     f"{r['overruns']} | {r['longest_streak']} | {r['missed']} |")
    lines.append("")
    for b, x in result["p99_ratio_sleep_over_loop"].items():
        lines.append(f"- body {b}: time.sleep's p99 wake-up latency is {x:.1f}x the runner's.")
    return "\n".join(lines)


def _histograms(lats: dict[str, np.ndarray], rate_hz: float, path: Path) -> None:
    from ..plotting import pyplot

    plt = pyplot()
    fig, ax = plt.subplots(figsize=(8, 4))
    hi = max(float(np.nanmax(a)) for a in lats.values()) * 1e6
    bins = np.logspace(-1, math.log10(max(hi, 1.0)) + 0.05, 120)
    for name, lat in lats.items():
        ax.hist(np.clip(lat * 1e6, 0.1, None), bins=bins, histtype="step", log=True, label=name)
    ax.set_xscale("log")
    ax.set_xlabel("wake-up latency (us; 0 shown at 0.1)")
    ax.set_ylabel("ticks")
    ax.set_title(f"{rate_hz:g} Hz loop: wake-up latency")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
