"""One run's metrics and a batch's come from one function: equal, bitwise,
key for key, with the fidelity runs' true-stiffness errors in both."""

from __future__ import annotations

from typing import Any

import numpy as np

import pneuctl as pc
from pneuctl.sweep import batch_metrics

P = pc.ActuatorParams()


def test_batch_metrics_are_each_runs_metrics_bitwise_fidelity_included() -> None:
    c = pc.SlidingModeController(P)
    fid = pc.Fidelity(heat_transfer=30.0)
    b = pc.simulate_batch(P, c, duration=0.3, x_ref=[0.0, 0.01, -0.01], k_ref=3000.0, fidelity=[None, fid, fid])
    m = batch_metrics(b, skip=0.1)
    assert {"rms_k_true", "rms_k_true_rel"} <= set(m)
    for i in range(len(b)):
        one = b[i].metrics(skip=0.1)
        assert list(one) == list(m)
        for key, v in one.items():
            assert np.float64(v).tobytes() == m[key][i].tobytes(), (i, key)
    # A run alone gives what it gives in the batch.
    alone = pc.simulate(P, c, duration=0.3, x_ref=0.01, k_ref=3000.0, fidelity=fid).metrics(skip=0.1)
    assert alone == b[1].metrics(skip=0.1)
    # On the paper's plant the true stiffness is Eq. (18): rms_k_true is rms_k.
    assert m["rms_k_true"][0] == m["rms_k"][0]


def test_no_true_stiffness_metrics_without_fidelity() -> None:
    b = pc.simulate_batch(P, pc.SlidingModeController(P), n=2, duration=0.05, x_ref=0.0, k_ref=3000.0)
    assert "rms_k_true" not in batch_metrics(b) and "rms_k_true" not in b[0].metrics()


def test_sweep_metrics_with_fidelity_in_some_chunks_are_one_batchs() -> None:
    c = pc.SlidingModeController(P)
    fid = pc.Fidelity(heat_transfer=30.0)
    kw: dict[str, Any] = {"duration": 0.05, "x_ref": 0.0, "k_ref": 3000.0, "fidelity": [None, None, fid, fid, None]}
    want = batch_metrics(pc.simulate_batch(P, c, **kw))
    for chunk_size in (1, 2, 3):
        got = pc.sweep(P, c, chunk_size=chunk_size, progress=False, reduce="metrics", **kw).metrics
        assert list(got) == list(want)
        for key, v in want.items():
            assert v.tobytes() == got[key].tobytes(), (chunk_size, key)
