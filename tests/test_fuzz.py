"""The generic fuzzer over every public callable (tests/fuzz_api.py): only
PneuctlError (or the hostile object's own exception) comes out, and never a
non-finite number. CI runs >= 1e4 calls on the binding, restores of mutated
pickles and a memory-capped worker; ``python tests/fuzz_api.py --calls
1000000`` runs a long campaign over every group (docs/data.md)."""

from __future__ import annotations

import importlib.util
import inspect
import time

import fuzz_api
import numpy as np


def test_every_callable_is_reached_and_its_valid_call_works() -> None:
    ts = fuzz_api.targets()
    names = {t.name for t in ts}
    # the public functions, constructors, methods and setters are all there
    for must in ("simulate", "simulate_batch", "Plant", "Plant.step", "Plant.full_state=", "Reference.steps",
                 "Sensors.measure", "ImpedanceLaw.demand", "ContactForceLaw.demand", "derivative",
                 "SlidingModeController.step", "SimResult.metrics", "ActuatorParams.replace", "Fidelity",
                 "Fidelity.full_plant", "Fidelity.iso6358_from_kv", "Fidelity.options", "FidelityPlant",
                 "FidelityPlant.step", "FidelityPlant.full_state=", "FidelityPlant.totals", "simulate[full plant]",
                 "simulate_batch[full plant]"):
        assert must in names, must
    assert len(ts) >= 50
    broken = [e for t in ts if (e := fuzz_api.valid_call_fails(t))]
    assert broken == []


def test_hostile_arguments_give_project_errors_and_finite_numbers_only() -> None:
    # the binding's callables (the Python layers are fuzzed by the long campaign, each group in a worker)
    calls, findings = fuzz_api.run(6000, seed=0, groups=("core",))
    assert calls >= 6000
    assert findings == [], "\n".join(findings[:20])


def test_the_hostile_values_include_the_classes_that_found_crashes() -> None:
    kinds = {type(h).__name__ for h in fuzz_api.HOSTILE}
    assert {"LyingLength", "matrix", "MaskedArray"} <= kinds
    assert any(isinstance(h, np.ndarray) and 0 in h.strides and h.size >= 10**9 for h in fuzz_api.HOSTILE)
    assert {5e-324, 1e-320, 1e-310} <= {h for h in fuzz_api.HOSTILE if isinstance(h, float)}


def test_mutated_pickles_restore_to_an_error_or_a_working_object() -> None:
    restores, findings = fuzz_api.mutate_pickles(step=8)
    assert restores > 1000
    assert findings == [], "\n".join(findings[:20])


def test_a_memory_capped_worker_gets_errors_never_a_crash() -> None:
    calls, findings = fuzz_api.capped(calls=300, gib=8.0)
    assert calls == 300
    assert findings == [], "\n".join(findings[:20])


def test_the_python_layers_are_reached_and_a_dead_worker_is_reported() -> None:
    groups = {t.name: t.group for t in fuzz_api.targets()}
    for name, group in [("sweep.run_seeds", "sweep"), ("sweep.chunk_bounds", "sweep"), ("sweep", "sweep"),
                        ("gym.CylinderEnv", "gym"), ("gym.ForceStiffnessVectorEnv.step", "gym"),
                        ("BatchResult[]", "results"), ("SimResult.metrics", "results"), ("force", "physics")]:
        assert groups.get(name) == group, name
    if importlib.util.find_spec("control") is not None:
        assert groups.get("interop.plant_nlsys") == "interop"
    # a worker killed in a call (a segfault, an abort) is a finding naming that call
    _, findings = fuzz_api._worker("import os\nprint('CALL [sweep] sweep.run_seeds(boom)', flush=True)\n"
                                       "os.abort()")
    assert len(findings) == 1 and findings[0].startswith("[sweep] the worker died (return code -6) in "
                                                          "[sweep] sweep.run_seeds(boom)"), findings
    # and a call that outlives its limit is one too
    slow = fuzz_api.Target("slow", lambda: time.sleep, [inspect.Parameter("secs", inspect.Parameter.POSITIONAL_ONLY)],
                           {"secs": 5.0}, "sweep")
    fuzz_api.CALL_SECONDS = 0.2
    try:
        t0 = time.perf_counter()
        assert fuzz_api.call(slow, {"secs": 5.0}) == "still running after 0.2 s (work not refused before it started)"
        assert time.perf_counter() - t0 < 2.0
    finally:
        fuzz_api.CALL_SECONDS = 0.0


def test_the_checker_finds_what_it_looks_for() -> None:
    # the result checker itself: a NaN anywhere is found, NaN-by-design trace columns are not
    import numpy as np

    assert fuzz_api.finite_everywhere((1.0, [2.0, float("nan")])) == "result[1][1]"
    assert fuzz_api.finite_everywhere({"x_d": np.array([np.nan]), "x": np.array([1.0])}) is None
    assert fuzz_api.finite_everywhere({"x": np.array([np.inf])}) == "result['x']"
