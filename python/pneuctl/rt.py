"""Real-time loops against a bench: :class:`Loop` paces the caller's loop,
:class:`Bench` is the one interface the loop talks to (a simulated plant,
:class:`SimBench`, or a driver for real valves and sensors), and
:class:`Recorder` keeps what happened as a :class:`pneuctl.Log`.

A loop written once runs against either bench::

    loop = pneuctl.rt.Loop(1000.0, duration=2.0)
    rec = pneuctl.rt.Recorder(loop)
    for k, t in loop:
        m = bench.read()
        area_a, area_b = control(m, t)
        bench.write(area_a, area_b)
        rec.record(t, m, area_a, area_b)
    print(loop.stats())

The wait is Rust's (``clock_nanosleep`` with an absolute deadline on
``CLOCK_MONOTONIC``, then a short spin, the GIL released); the body is the
caller's. Timing records go into a ring allocated once, when the loop is
made. Linux only for the optional scheduling (``priority``, ``cpus``).
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable, Generator, Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal, NamedTuple, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from . import _core
from ._core import ActuatorParams, InputError, InUseError, Plant, PneuctlError, PneuctlTypeError, Sensors
from .log import Log

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = [
    "MAX_RATE_HZ",
    "Bench",
    "Loop",
    "LoopStats",
    "Measurement",
    "OverrunError",
    "Recorder",
    "SchedulingError",
    "SimBench",
]

#: Highest loop rate, Hz (a 10 us period; a Python loop body alone takes a few us).
MAX_RATE_HZ: float = _core._Pacer.MAX_RATE_HZ
#: Longest run a ``duration`` may ask for, s (115 days).
MAX_DURATION = 1e7
#: Records an endless loop's ring keeps by default (the last 2**18 ticks: 4.4 min at 1 kHz, 4.5 MB).
DEFAULT_CAPACITY = 1 << 18
#: Default spin before each deadline, us (a quarter period at most), with or without a real-time priority:
#: 1 % of this VM's wake-ups came more than 50 us late (BENCHMARKS.md). At 1 kHz on the idle machine, without
#: a priority, the runner's p99 was 19.5 us with a 50 us spin and 0.1-0.3 us with 100-300 us (time.sleep's
#: 123-206 us); under SCHED_FIFO, loaded, 2.6-68 us with 50 us and 0.1-26 us with 200 us.
DEFAULT_SPIN_US = 200.0

OnOverrun = Literal["skip", "catch_up", "raise"]


class OverrunError(PneuctlError, RuntimeError):
    """A loop made with ``on_overrun="raise"`` had a body run past its next deadline."""


class SchedulingError(PneuctlError, OSError):
    """The process may not have the real-time priority or CPU affinity asked
    for (the message says which limit, and how to raise it)."""


def _real(name: str, value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise PneuctlTypeError(f"argument '{name}': a real number, not {type(value).__name__}")
    v = float(value)
    if not math.isfinite(v):
        raise InputError(f"argument '{name}': {v} is not finite")
    return v


@dataclass(frozen=True)
class LoopStats:
    """Timing of a loop's run (the ring's ticks; latencies and times in s).

    Attributes:
        rate_hz: the loop rate, Hz.
        ticks: ticks run (the percentiles cover the last ``recorded`` of them).
        recorded: ticks in the ring.
        latency_p50, latency_p99, latency_p999, latency_max: wake-up latency
            (the wake-up minus the deadline), s.
        jitter: standard deviation of the wake-up latency, s (the spread of
            the tick instants around the grid).
        compute_p50, compute_p99, compute_max: the body's time (from the
            wake-up to the next wait), s.
        overruns: bodies that ran past their next deadline.
        missed: deadlines skipped after overruns (``on_overrun="skip"``).
        longest_streak: the most consecutive overrunning bodies.
    """

    rate_hz: float
    ticks: int
    recorded: int
    latency_p50: float
    latency_p99: float
    latency_p999: float
    latency_max: float
    jitter: float
    compute_p50: float
    compute_p99: float
    compute_max: float
    overruns: int
    missed: int
    longest_streak: int

    def __str__(self) -> str:
        us = 1e6
        return (f"{self.ticks} ticks at {self.rate_hz:g} Hz: wake-up latency p50 {self.latency_p50 * us:.1f} us, "
                f"p99 {self.latency_p99 * us:.1f} us, p99.9 {self.latency_p999 * us:.1f} us, "
                f"max {self.latency_max * us:.1f} us, jitter {self.jitter * us:.1f} us; body p50 "
                f"{self.compute_p50 * us:.1f} us, p99 {self.compute_p99 * us:.1f} us; {self.overruns} overruns "
                f"(longest streak {self.longest_streak}, {self.missed} deadlines skipped)")


def _stats_of(rate_hz: float, rec: Mapping[str, Any]) -> LoopStats:
    lat = rec["latency"]
    comp = rec["compute"][np.isfinite(rec["compute"])]

    def q(a: NDArray[np.float64], p: float) -> float:
        return float(np.percentile(a, p)) if len(a) else math.nan

    return LoopStats(
        rate_hz=rate_hz, ticks=int(rec["ticks"]), recorded=len(lat),
        latency_p50=q(lat, 50), latency_p99=q(lat, 99), latency_p999=q(lat, 99.9),
        latency_max=float(lat.max()) if len(lat) else math.nan,
        jitter=float(lat.std()) if len(lat) else math.nan,
        compute_p50=q(comp, 50), compute_p99=q(comp, 99), compute_max=float(comp.max()) if len(comp) else math.nan,
        overruns=int(rec["overruns"]), missed=int(rec["missed"]), longest_streak=int(rec["longest_streak"]),
    )


class Loop:
    """A loop paced at absolute deadlines: iterate over it to run the body
    once per period, ``for k, t in Loop(1000.0, duration=2.0): ...``.

    Tick k is due at ``epoch + k / rate_hz`` (``epoch``: one period after
    the iteration starts, on ``time.monotonic()``'s clock); each iteration
    yields ``(k, t)``, the tick's index and its scheduled time t = k /
    rate_hz, s since the epoch. Deadlines are absolute: a late tick does not
    shift the later ones (no drift). The wait is Rust's, the GIL released:
    ``clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME)`` until ``spin_us``
    before the deadline, then a spin on the clock (see ``rust/python/src/rt.rs``
    for why). Ctrl-C stops the loop within one period and within 5 ms
    whatever the period (the sleep polls for signals every 5 ms; plus the
    time a loaded machine takes to schedule the process): KeyboardInterrupt
    out of the ``for``.

    Per tick the loop records, in a ring allocated here (no allocation per
    tick), the wake-up latency, the body's time and whether it overran
    (ran past the next deadline): :meth:`stats`, :meth:`records`, :meth:`plot`.
    Iterating again starts a new run (the ring starts empty). Breaking out
    of the ``for`` ends the run when Python drops the iterator; ``with
    loop:`` (or ``loop.close()``) ends it for sure, scheduling restored.

    Args:
        rate_hz (float): ticks per second, within (0, MAX_RATE_HZ = 1e5].
        duration (float | None): run for round(duration * rate_hz) ticks
            (duration in s, within (0, 1e7]; at least one tick); None: until
            the caller breaks out or Ctrl-C.
        spin_us (float | None): spin before each deadline, us, within
            [0, 1e6]. Default (None): 200, capped at a quarter period.
            0: sleep only (the wake-up latency is then the kernel's); on a
            loaded machine without a priority, spinning costs the loop its
            scheduler credit (measured: p99 0.5-0.9x time.sleep's with 50 us,
            parity with 0): use 0 there.
        on_overrun (str): when a body runs past the next deadline: "skip"
            (default: the deadlines already past are skipped, counted in
            ``missed``; the next tick is the next one on the grid, so ``k``
            jumps), "catch_up" (the late ticks run at once, back to back)
            or "raise" (OverrunError out of the loop).
        priority (int | None): run the iterating thread under SCHED_FIFO at
            this priority (1-99) while the loop runs (restored after).
        cpus (int | Iterable[int] | None): pin the iterating thread to these
            CPUs while the loop runs (restored after).
        capacity (int | None): ticks the ring keeps (default: all of a
            ``duration``'s ticks, else the last 2**18), 1 to 2**24.

    Raises:
        InputError: an argument out of its bound (the message names it and the bound).
        PneuctlTypeError: an argument of the wrong type.
        SchedulingError: (when the loop starts) the process may not have
            the priority or the CPUs asked for.

    Copies and pickles carry the configuration, not the records (they are
    instants of a run on this machine's clock); a running loop refuses
    with PneuctlTypeError.
    """

    def __init__(self, rate_hz: float, *, duration: float | None = None, spin_us: float | None = None,
                 on_overrun: OnOverrun = "skip", priority: int | None = None,
                 cpus: int | Iterable[int] | None = None, capacity: int | None = None) -> None:
        rate = _real("rate_hz", rate_hz)
        if not 0.0 < rate <= MAX_RATE_HZ:
            raise InputError(f"argument 'rate_hz': {rate:g} Hz, a loop rate must lie within (0, {MAX_RATE_HZ:g}] Hz")
        ticks: int | None = None
        if duration is not None:
            d = _real("duration", duration)
            if not 0.0 < d <= MAX_DURATION:
                raise InputError(f"argument 'duration': {d:g} s, must lie within (0, {MAX_DURATION:g}] s")
            ticks = max(1, round(d * rate))
        self._priority = _check_priority(priority)
        spin = _default_spin(rate, self._priority) if spin_us is None else _real("spin_us", spin_us)
        if not 0.0 <= spin <= _core._Pacer.MAX_SPIN_US:
            raise InputError(f"argument 'spin_us': {spin:g} us, must lie within [0, {_core._Pacer.MAX_SPIN_US:g}] us")
        if on_overrun not in ("skip", "catch_up", "raise"):
            raise InputError(f"argument 'on_overrun': {on_overrun!r}, one of 'skip', 'catch_up', 'raise'")
        if capacity is None:
            capacity = min(ticks, _core._Pacer.MAX_RECORDS) if ticks is not None else DEFAULT_CAPACITY
        if isinstance(capacity, bool) or not isinstance(capacity, (int, np.integer)):
            raise PneuctlTypeError(f"argument 'capacity': an int, not {type(capacity).__name__}")
        if not 1 <= capacity <= _core._Pacer.MAX_RECORDS:
            raise InputError(f"argument 'capacity': {capacity}, must lie within [1, {_core._Pacer.MAX_RECORDS}]")
        self._cpus = _check_cpus(cpus)
        self.rate_hz = rate
        self.duration = None if ticks is None else ticks / rate
        self.spin_us = spin
        self.on_overrun: OnOverrun = on_overrun
        self.capacity = int(capacity)
        self._ticks = ticks
        self._pacer = _core._Pacer(rate, spin, ticks, "skip" if on_overrun == "raise" else on_overrun,
                                   self.capacity)
        self._live = False
        self._gen: Generator[tuple[int, float], None, None] | None = None

    @property
    def period(self) -> float:
        """The period, s."""
        return 1.0 / self.rate_hz

    @property
    def epoch(self) -> float:
        """When tick 0 was due, s on ``time.monotonic()``'s clock (0 before the first run)."""
        return float(self._pacer.epoch)

    @property
    def ticks(self) -> int | None:
        """Ticks a run takes (None: until stopped)."""
        return self._ticks

    def __iter__(self) -> Generator[tuple[int, float], None, None]:
        gen = self._run()
        self._gen = gen
        return gen

    def close(self) -> None:
        """End the current run, if any: restore the thread's scheduling and
        timer slack, and let the loop run again. Leaving the ``for`` with
        ``break`` does this as soon as Python drops the iterator (at once in
        CPython, unless something, such as a traceback kept, still holds
        it); ``with loop:`` does it for sure."""
        gen, self._gen = self._gen, None
        if gen is not None:
            gen.close()

    def __enter__(self) -> Loop:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _run(self) -> Generator[tuple[int, float], None, None]:
        # Checked and marked when the run starts (the first next()), not at iter(): an iterator made and
        # dropped unstarted never runs its finally, and would leave the loop marked as running.
        if self._live:
            raise InUseError("this Loop is running already (another for statement over it): make one Loop per "
                             "loop, or break out of the first")
        self._live = True
        pacer = self._pacer
        wait = pacer.wait
        try:
            restore = _schedule(self._priority, self._cpus)
        except BaseException:
            self._live = False
            raise
        try:
            pacer.start()
            if self.on_overrun == "raise":
                while (tick := wait()) is not None:
                    if pacer.overruns:
                        rec = pacer.records()
                        late = int(rec["index"][-2]) if len(rec["index"]) > 1 else 0
                        raise OverrunError(f"tick {late} ran past the next deadline ({self.period * 1e3:g} ms "
                                           f"period); on_overrun='raise'")
                    yield tick
            else:
                while (tick := wait()) is not None:
                    yield tick
        finally:
            pacer.finish()
            self._live = False
            restore()

    def records(self) -> dict[str, NDArray[Any]]:
        """The ring's ticks in order: ``index`` (grid index k), ``latency``
        (wake-up minus deadline, s), ``compute`` (the body's time, s; NaN
        for a body the loop was left in), ``overrun`` (bool)."""
        rec = self._pacer.records()
        return {k: rec[k] for k in ("index", "latency", "compute", "overrun")}

    def stats(self) -> LoopStats:
        """Latency, jitter, body time and overruns of the last (or current) run."""
        return _stats_of(self.rate_hz, self._pacer.records())

    def plot(self, path: str | os.PathLike[str] | None = None, title: str = "") -> Figure | None:
        """A histogram of the wake-up latency (us, log counts) and the time
        series of latency and body time over the run, overruns marked.
        Written to ``path`` (and closed) if given, else returned."""
        from .plotting import pyplot

        rec = self._pacer.records()
        plt = pyplot()
        fig, (ax_h, ax_t) = plt.subplots(1, 2, figsize=(11, 3.8))
        lat_us = rec["latency"] * 1e6
        ax_h.hist(lat_us, bins=100, log=True, color="C0")
        ax_h.set_xlabel("wake-up latency (us)")
        ax_h.set_ylabel("ticks")
        t = rec["index"] / self.rate_hz
        ax_t.plot(t, lat_us, ".", ms=1.5, label="wake-up latency")
        ax_t.plot(t, rec["compute"] * 1e6, ".", ms=1.5, label="body")
        over = rec["overrun"]
        if over.any():
            ax_t.plot(t[over], rec["compute"][over] * 1e6, "rx", label="overrun")
        ax_t.axhline(self.period * 1e6, color="k", lw=0.8, ls="--", label="period")
        ax_t.set_yscale("log")
        ax_t.set_xlabel("t (s)")
        ax_t.set_ylabel("us")
        ax_t.legend(loc="upper right", fontsize=8)
        fig.suptitle(title or str(self.stats()), fontsize=8)
        fig.tight_layout()
        if path is None:
            return fig  # type: ignore[no-any-return]
        fig.savefig(path, dpi=110, bbox_inches="tight")
        plt.close(fig)
        return None

    def __repr__(self) -> str:
        span = "until stopped" if self._ticks is None else f"{self._ticks} ticks"
        return f"Loop({self.rate_hz:g} Hz, {span}, spin {self.spin_us:g} us, on_overrun={self.on_overrun!r})"

    def _config(self) -> dict[str, Any]:
        return {"duration": self.duration, "spin_us": self.spin_us, "on_overrun": self.on_overrun,
                "priority": self._priority, "cpus": self._cpus, "capacity": self.capacity}

    def __reduce__(self) -> tuple[Any, ...]:
        if self._live:
            raise PneuctlTypeError("a running Loop cannot be pickled or copied: its deadlines are instants on this "
                                   "machine's clock; copy it before or after the run (the configuration is copied)")
        return (_restore_loop, (self.rate_hz, self._config()))

    def __copy__(self) -> Loop:
        f, args = self.__reduce__()
        return f(*args)  # type: ignore[no-any-return]

    def __deepcopy__(self, memo: object) -> Loop:
        return self.__copy__()


def _restore_loop(rate_hz: float, config: dict[str, Any]) -> Loop:
    return Loop(rate_hz, **config)


def _default_spin(rate_hz: float, priority: int | None) -> float:
    """The spin a loop takes by default, us (see ``Loop``'s ``spin_us``):
    the same with a priority or without one (``priority`` is kept for the
    callers that pass it)."""
    del priority
    return min(DEFAULT_SPIN_US, 0.25e6 / rate_hz)


def _check_priority(priority: object) -> int | None:
    if priority is None:
        return None
    if isinstance(priority, bool) or not isinstance(priority, (int, np.integer)):
        raise PneuctlTypeError(f"argument 'priority': an int, not {type(priority).__name__}")
    if not hasattr(os, "sched_setscheduler"):
        raise SchedulingError("argument 'priority': SCHED_FIFO is not available on this platform (Linux only)")
    lo, hi = os.sched_get_priority_min(os.SCHED_FIFO), os.sched_get_priority_max(os.SCHED_FIFO)
    if not lo <= priority <= hi:
        raise InputError(f"argument 'priority': {priority}, a SCHED_FIFO priority lies within [{lo}, {hi}]")
    return int(priority)


def _check_cpus(cpus: object) -> tuple[int, ...] | None:
    if cpus is None:
        return None
    items = [cpus] if isinstance(cpus, (int, np.integer)) else cpus
    if isinstance(cpus, bool) or not isinstance(items, Iterable):
        raise PneuctlTypeError(f"argument 'cpus': an int or an iterable of ints, not {type(cpus).__name__}")
    out = []
    for c in items:
        if isinstance(c, bool) or not isinstance(c, (int, np.integer)):
            raise PneuctlTypeError(f"argument 'cpus': CPU numbers are ints, not {type(c).__name__}")
        out.append(int(c))
    if not hasattr(os, "sched_setaffinity"):
        raise SchedulingError("argument 'cpus': CPU affinity is not available on this platform (Linux only)")
    allowed = os.sched_getaffinity(0)
    if not out or not set(out) <= allowed:
        raise InputError(f"argument 'cpus': {sorted(out)}, must be a non-empty subset of the CPUs this process "
                         f"may use, {sorted(allowed)}")
    return tuple(sorted(set(out)))


def _schedule(priority: int | None, cpus: tuple[int, ...] | None) -> Callable[[], None]:
    """Apply the loop's scheduling to the calling thread; return what undoes it."""
    undo: list[Callable[[], None]] = []

    def restore() -> None:
        for f in reversed(undo):
            f()

    try:
        if cpus is not None:
            old_cpus = os.sched_getaffinity(0)
            try:
                os.sched_setaffinity(0, cpus)
            except OSError as e:
                raise SchedulingError(f"argument 'cpus': cannot pin the thread to {list(cpus)}: {e.strerror}") \
                    from None
            undo.append(lambda: os.sched_setaffinity(0, old_cpus))
        if priority is not None:
            old_policy, old_param = os.sched_getscheduler(0), os.sched_getparam(0)
            try:
                os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
            except PermissionError:
                raise SchedulingError(
                    f"argument 'priority': this process may not run under SCHED_FIFO at priority {priority} "
                    f"(RLIMIT_RTPRIO is {_rtprio()}): raise it with `ulimit -r {priority}` or an rtprio line in "
                    f"/etc/security/limits.conf, or grant CAP_SYS_NICE; or run without a priority") from None
            undo.append(lambda: os.sched_setscheduler(0, old_policy, old_param))
    except BaseException:
        restore()
        raise
    return restore


def _rtprio() -> str:
    try:
        import resource

        soft, _ = resource.getrlimit(resource.RLIMIT_RTPRIO)
    except (ImportError, AttributeError, OSError):  # pragma: no cover - platform dependent
        return "unknown"
    return "unlimited" if soft == resource.RLIM_INFINITY else str(soft)


class Measurement(NamedTuple):
    """One sample of a bench's sensors (SI units, pressures absolute).

    Attributes:
        x: piston position, m.  v: its velocity, m/s (measured or estimated).
        p_a, p_b: chamber pressures, Pa absolute.
        timestamp: when the sample was taken, s on the bench's clock.
        f_env: the environment's force on the piston (a load cell), N, or None.
    """

    x: float
    v: float
    p_a: float
    p_b: float
    timestamp: float
    f_env: float | None = None

    @property
    def state(self) -> tuple[float, float, float, float]:
        """(x, v, p_a, p_b), as the controllers take it."""
        return (self.x, self.v, self.p_a, self.p_b)


@runtime_checkable
class Bench(Protocol):
    """The one interface a loop talks to: a simulated plant (:class:`SimBench`)
    or a driver for real valves and sensors (the "Running on a bench" docs
    page has a DAQ driver's skeleton)."""

    def read(self) -> Measurement:
        """Sample the sensors now."""
        ...

    def write(self, area_a: float, area_b: float) -> None:
        """Command the valves: signed areas, m^2 (> 0 opens to supply, < 0 to exhaust)."""
        ...


class SimBench:
    """The simulated plant behind the :class:`Bench` interface, advanced in
    real time: every ``read`` and ``write`` first steps the plant (RK4 step
    ``dt``, the last command held) to the RK4 step nearest the wall clock,
    so a slow loop sees the plant move on, as a real one would.

    The clock starts at the first ``read`` or ``write`` (or at ``start()``),
    or, given ``loop``, at that loop's tick 0 deadline (its ``epoch``): the
    plant is then at its initial state, at ``timestamp`` 0. With ``loop``,
    the plant's time is the loop's grid time, and a tick's lateness shows
    as the plant having moved on (``timestamp - t``).

    Args:
        params (ActuatorParams): the plant's physics.
        dt (float): the plant's RK4 step, s (default 1e-4; ``Plant``'s bounds).
        sensors (Sensors | None): sampled, noisy sensors (default: the true
            state); then ``sample_period`` is needed (their velocity filter's period).
        wall (tuple | None): a wall, as ``Plant.wall`` takes it.
        state (tuple | None): initial (x, v, p_a, p_b) (``Plant``'s default).
        valve_time_constant (float | None): valve spool lag, s (default: ideal valves).
        f_ext (float): external load opposing +x, N (default 0).
        sample_period (float | None): the loop's period, s (with ``sensors``).
        clock (Callable[[], float]): the wall clock, s (default ``time.monotonic``).
        loop (Loop | None): start the clock at this loop's epoch (then
            ``clock`` must be ``time.monotonic``, the loop's clock).
    """

    def __init__(self, params: ActuatorParams, dt: float = 1e-4, *, sensors: Sensors | None = None,
                 wall: Any = None, state: Any = None, valve_time_constant: float | None = None,
                 f_ext: float = 0.0, sample_period: float | None = None,
                 clock: Callable[[], float] = time.monotonic, loop: Loop | None = None) -> None:
        if loop is not None and clock is not time.monotonic:
            raise InputError("argument 'clock': a bench started by a loop runs on the loop's clock, time.monotonic")
        self.loop = loop
        self.plant = Plant(params, dt, state)
        if wall is not None:
            self.plant.wall = wall
        if valve_time_constant is not None:
            self.plant.valve_time_constant = valve_time_constant
        if sensors is not None:
            if sample_period is None:
                raise InputError("argument 'sample_period': needed with sensors (their velocity filter's period, s)")
            sample_period = _real("sample_period", sample_period)
            if not 0.0 < sample_period <= 1.0:
                raise InputError(f"argument 'sample_period': {sample_period:g} s, must lie within (0, 1] s")
            sensors = sensors.with_seed(sensors.seed)  # a fresh copy: the caller's is not advanced
        self.sensors = sensors
        self.sample_period = sample_period
        self.f_ext = _real("f_ext", f_ext)
        self.clock = clock
        self._dt = self.plant.dt
        self._t0: float | None = None
        self._steps = 0
        self._area = (0.0, 0.0)
        self._area_max = params.valve_area_max

    def start(self, now: float | None = None) -> None:
        """Start the bench's clock at ``now`` (default: the clock's now)."""
        self._t0 = (self.clock() if now is None else float(now)) - 0.5 * self._dt

    def _advance(self) -> None:
        if self._t0 is None:
            self.start(self.loop.epoch if self.loop is not None and self.loop.epoch > 0.0 else None)
        assert self._t0 is not None
        target = int((self.clock() - self._t0) / self._dt)
        if target > self._steps:
            self.plant.step(*self._area, self.f_ext, n=target - self._steps)
            self._steps = target

    def read(self) -> Measurement:
        """The plant's state now (through the sensors, if any); ``timestamp``
        is the plant's time, s since the bench's clock started."""
        self._advance()
        state = self.plant.state
        wall = self.plant.wall
        f_env = 0.0
        if wall is not None:
            w = (*wall, 0.0, 0.0)  # (x_wall, k_env, b_env, amplitude, freq), a fixed wall's last two 0
            f_env = _core.wall_force(state[0], state[1], w[0], w[1], w[2], w[3], w[4], self.plant.t)
        if self.sensors is not None:
            assert self.sample_period is not None
            (x, v, p_a, p_b), f_meas = self.sensors.measure(state, f_env, dt=self.sample_period)
            return Measurement(x, v, p_a, p_b, self.plant.t, f_meas)
        return Measurement(*state, self.plant.t, f_env)

    def write(self, area_a: float, area_b: float) -> None:
        """Hold these valve areas (m^2) from now on (one sample late with
        the sensors' ``delay``)."""
        self._advance()
        a = (_real("area_a", area_a), _real("area_b", area_b))
        for name, v in zip(("area_a", "area_b"), a, strict=True):
            if abs(v) > self._area_max:
                raise InputError(f"argument '{name}': {v:g} m^2, must lie within [-{self._area_max:g}, "
                                 f"{self._area_max:g}] m^2 (valve_area_max)")
        if self.sensors is not None:
            a = self.sensors.delay_command(*a)
        self._area = a


#: The columns a Recorder keeps, beside the Log's: the scheduled tick time and the sample's timestamp.
_REC = ("t", "timestamp", "area_a", "area_b", "x", "v", "p_a", "p_b", "f_env")


class Recorder:
    """Records a loop's ticks (commands, measurements, timing) into arrays
    allocated once; :meth:`log` turns them into a :class:`pneuctl.Log`.

    Args:
        capacity (int | Loop): rows to allocate, or a Loop with a
            ``duration`` (one row per tick).

    Raises:
        InputError: capacity out of [1, 2**28]; ``record`` past the last row.
    """

    MAX_ROWS = 1 << 28

    def __init__(self, capacity: int | Loop) -> None:
        if isinstance(capacity, Loop):
            if capacity.ticks is None:
                raise InputError("argument 'capacity': a Loop without a duration: give the number of rows")
            capacity = capacity.ticks
        if isinstance(capacity, bool) or not isinstance(capacity, (int, np.integer)):
            raise PneuctlTypeError(f"argument 'capacity': an int or a Loop, not {type(capacity).__name__}")
        if not 1 <= capacity <= self.MAX_ROWS:
            raise InputError(f"argument 'capacity': {capacity} rows, must lie within [1, {self.MAX_ROWS}]")
        self._data = np.full((len(_REC), int(capacity)), np.nan)
        self._n = 0
        self._has_f_env = False

    def __len__(self) -> int:
        return self._n

    def record(self, t: float, m: Measurement, area_a: float, area_b: float) -> None:
        """Keep one tick: its scheduled time t (s), the measurement and the command (m^2)."""
        i = self._n
        if i >= self._data.shape[1]:
            raise InputError(f"Recorder full: it was made for {self._data.shape[1]} rows")
        d = self._data
        d[0, i] = t
        d[1, i] = m.timestamp
        d[2, i] = area_a
        d[3, i] = area_b
        d[4, i] = m.x
        d[5, i] = m.v
        d[6, i] = m.p_a
        d[7, i] = m.p_b
        if m.f_env is not None:
            d[8, i] = m.f_env
            self._has_f_env = True
        self._n = i + 1

    def arrays(self) -> dict[str, NDArray[np.float64]]:
        """The recorded rows, per column (copies)."""
        return {k: self._data[j, : self._n].copy() for j, k in enumerate(_REC)}

    def log(self, clock: Literal["scheduled", "timestamp"] = "scheduled", **extra: Any) -> Log:
        """The recording as a :class:`pneuctl.Log`.

        Args:
            clock: the time column: "scheduled" (default: the ticks' grid
                times k / rate, evenly spaced; when each sample was really
                taken stays in ``arrays()["timestamp"]``) or "timestamp" (the
                bench's stamps: uneven by the loop's jitter, so
                ``Log.resample`` it before a tool that needs even sampling;
                refused with InputError where two ticks caught up within one
                stamp, as ``on_overrun="catch_up"`` can).
            **extra: more Log columns (p_supply, temperature).
        """
        if clock not in ("timestamp", "scheduled"):
            raise InputError(f"argument 'clock': {clock!r}, one of 'timestamp', 'scheduled'")
        a = self.arrays()
        t = a["timestamp"] if clock == "timestamp" else a["t"]
        return Log(t=t, area_a=a["area_a"], area_b=a["area_b"], x=a["x"], p_a=a["p_a"], p_b=a["p_b"], v=a["v"],
                   f_env=a["f_env"] if self._has_f_env else None, **extra)

    def save(self, path: str | os.PathLike[str], clock: Literal["scheduled", "timestamp"] = "scheduled") -> Path:
        """Write :meth:`log` to ``path``: Parquet for a ``.parquet`` suffix, else CSV."""
        return self.log(clock).save(path)
