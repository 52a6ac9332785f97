"""The command line under hostile values: each bad option ends in one
``pneuctl: error: argument --NAME`` line, exit status 2, no traceback and
nothing written (no output directory, no half table), before any work.
Each line runs as a user would run it, in a subprocess."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

import pneuctl as pc
from pneuctl import cli
from pneuctl.studies.reproduce import reproduce, write_index

# (command line, the option the error must name)
HOSTILE: list[tuple[str, str]] = [
    ("demo --phase 0", "--phase"),
    ("demo --phase -1", "--phase"),
    ("demo --phase nan", "--phase"),
    ("demo --phase inf", "--phase"),
    ("demo --phase 1e5", "--phase"),
    ("demo --phase 1e-5", "--phase"),             # fewer steps than table rows
    ("demo --phase 10 --dt 1e-6", "--phase"),     # 4e7 steps: too many (1e7 at most)
    ("demo --phase abc", "--phase"),
    ("demo --opening 2", "--opening"),
    ("demo --opening -0.1", "--opening"),
    ("demo --opening nan", "--opening"),
    ("demo --dt 0", "--dt"),
    ("demo --dt 1", "--dt"),
    ("demo --dt -1e-4", "--dt"),
    ("demo --dt inf", "--dt"),
    ("contact --quick --seeds 0", "--seeds"),
    ("contact --quick --seeds -3", "--seeds"),
    ("contact --quick --seeds 1e12", "--seeds"),
    ("contact --quick --seeds 2.5", "--seeds"),
    ("contact --quick --out {file}", "--out"),
    ("contact --quick --out /proc/pneuctl-x", "--out"),
    ("robustness --runs 10 --seed -1", "--seed"),
    ("robustness --runs 10 --seed 1e30", "--seed"),
    ("robustness --runs 1e30", "--runs"),
    ("robustness --runs 5", "--runs"),
    ("robustness --runs nan", "--runs"),
    ("robustness --executor bogus", "--executor"),
    ("robustness --executor dask://", "--executor"),
    ("robustness --executor dask://host:0", "--executor"),
    ("robustness --executor dask://host:99999", "--executor"),
    ("robustness --out {file}", "--out"),
    ("reproduce --only nope", "--only"),
    ("reproduce --contact maybe", "--contact"),
    ("reproduce --fidelity all", "--fidelity"),
    ("reproduce --out /proc/pneuctl-x", "--out"),
    ("reproduce --out {file}", "--out"),
    ("reproduce --out {file}/sub", "--out"),
]


def run(args: list[str], cwd: Path, **kw: object) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "pneuctl.cli", *args], cwd=cwd, capture_output=True, text=True,
                          timeout=120, **kw)  # type: ignore[call-overload]


def assert_refused(out: subprocess.CompletedProcess[str], option: str) -> None:
    assert out.returncode == 2, (out.returncode, out.stderr)
    assert "Traceback" not in out.stderr, out.stderr
    errors = [line for line in out.stderr.splitlines() if line.startswith("pneuctl: error:")]
    assert len(errors) == 1 and option in errors[0], out.stderr
    assert out.stdout == "", out.stdout  # no table header, no half report


@pytest.mark.parametrize(("line", "option"), HOSTILE)
def test_a_hostile_value_is_one_error_line_and_nothing_written(tmp_path, line, option) -> None:
    work = tmp_path / "work"
    work.mkdir()
    file = tmp_path / "a-file"
    file.write_text("keep me")
    args = line.format(file=file).split()
    t0 = time.perf_counter()
    out = run(args, work)
    assert_refused(out, option)
    assert time.perf_counter() - t0 < 30, "refused only after work"
    assert list(work.iterdir()) == [], "something was written"
    assert file.read_text() == "keep me"


def test_an_unreachable_dask_scheduler_is_an_error_naming_the_option(tmp_path) -> None:
    """The scheduler is asked before any work; the output folder made for
    the run is removed again, empty (it was left behind before)."""
    out = run(["robustness", "--runs", "10", "--quiet", "--executor", "dask://127.0.0.1:1"], tmp_path)
    assert_refused(out, "--executor")
    assert list(tmp_path.iterdir()) == []


def test_a_bad_executor_leaves_no_folder_from_python_either(tmp_path) -> None:
    from pneuctl.studies import robustness

    with pytest.raises(pc.InputError, match="executor = 'bogus'"):
        robustness.write_study(out=tmp_path / "results", runs=10, executor="bogus", quiet=True)
    assert not (tmp_path / "results").exists()


def test_a_missing_matplotlib_is_refused_before_the_study(tmp_path) -> None:
    code = textwrap.dedent("""
        import sys
        sys.modules["matplotlib"] = None  # import matplotlib now raises ImportError
        import pneuctl.studies.contact.report
        def study(*a, **k):
            raise SystemExit("the study ran")
        pneuctl.studies.contact.report.write_study = study
        from pneuctl.cli import main
        raise SystemExit(main(sys.argv[1:]))
    """)
    for cmd in (["contact", "--quick"], ["reproduce", "--only", "fig4"]):
        out = subprocess.run([sys.executable, "-c", code, *cmd], cwd=tmp_path, capture_output=True, text=True,
                             timeout=60)
        assert_refused(out, "--no-plots")
        assert "matplotlib" in out.stderr
        assert list(tmp_path.iterdir()) == []


def test_no_plots_reaches_the_studies(tmp_path, monkeypatch) -> None:
    import pneuctl.studies.contact.report
    import pneuctl.studies.reproduce

    seen: dict[str, object] = {}

    def contact_study(out: Path, **kw: object) -> dict[str, object]:
        seen["contact"] = kw
        Path(out, "contact.md").write_text("# contact\n")
        return {}

    def reproduce(**kw: object) -> int:
        seen["reproduce"] = kw
        return 0

    monkeypatch.setattr(pneuctl.studies.contact.report, "write_study", contact_study)
    monkeypatch.setattr(pneuctl.studies.reproduce, "reproduce", reproduce)
    assert cli.main(["contact", "--quick", "--no-plots", "--quiet", "--out", str(tmp_path / "c")]) == 0
    assert seen["contact"] == {"quick": True, "quiet": True, "seeds": None, "plots": False}
    assert cli.main(["reproduce", "--no-plots", "--quiet", "--only", "fig4", "fidelity", "--out",
                     str(tmp_path / "r")]) == 0
    assert seen["reproduce"]["plots"] is False and seen["reproduce"]["only"] == ["fig4", "fidelity"]


@pytest.mark.skipif(os.name != "posix", reason="pipes and SIGPIPE")
def test_a_closed_pipe_ends_the_demo_quietly() -> None:
    """``pneuctl demo | head -4``: the reader leaves; no BrokenPipeError traceback."""
    r, w = os.pipe()
    os.close(r)
    try:
        out = subprocess.run([sys.executable, "-m", "pneuctl.cli", "demo", "--phase", "0.01"], stdout=w,
                             stderr=subprocess.PIPE, text=True, timeout=60)
    finally:
        os.close(w)
    assert out.returncode == cli.EXIT_BROKEN_PIPE, out.stderr
    assert out.stderr == ""


def test_the_demo_still_runs(tmp_path) -> None:
    out = run(["demo", "--phase", "0.02", "--opening", "1", "--dt", "1e-3"], tmp_path)
    assert out.returncode == 0, out.stderr
    lines = out.stdout.splitlines()
    assert len(lines) == 3 + 16 + 1 and lines[-1].startswith("net air into chamber a")
    assert run(["demo", "--phase", "1e-1", "--opening", "0"], tmp_path).returncode == 0


def test_the_unknown_scenario_message_lists_every_name() -> None:
    with pytest.raises(pc.InputError, match=r"known: .*fig5_bench, fidelity"):
        reproduce(only=["nope"])


def test_the_readme_lists_every_command() -> None:
    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    block = readme.split("## Command line", 1)[1].split("```", 2)[1]
    for cmd in ("demo", "reproduce", "contact", "robustness"):
        assert f"pneuctl {cmd}" in block, cmd


def test_a_partial_run_shows_only_its_own_results(tmp_path) -> None:
    """reproduce --only fig4 over a full run: index.html shows fig4 and
    lists the earlier run's plots and studies apart, with their dates, not
    as this run's (it embedded the old contact plots and findings before)."""
    old = time.time() - 86400
    for name, text in [("contact.md", "# c\n\n## Findings\n\n1. **OLD FINDING** stable.\n\n## Ablation\n"),
                       ("contact_ablation.png", "png"), ("fig5.png", "png"), ("fidelity.md", "# f\n"),
                       ("fidelity.png", "png"), ("robustness.md", "# r\n")]:
        (tmp_path / name).write_text(text)
        os.utime(tmp_path / name, (old, old))
    reproduce(out=tmp_path, only=["fig4"], quiet=True)
    index = (tmp_path / "index.html").read_text()
    assert "<img src='fig4.png'" in index
    shown, older = index.split("Older results in this folder", 1)
    for stale in ("contact_ablation.png", "fig5.png", "fidelity.png", "OLD FINDING", "contact.md", "fidelity.md",
                  "robustness.md"):
        assert stale not in shown, stale
    for stale in ("contact_ablation.png", "fig5.png", "fidelity.png", "contact.md", "robustness.md"):
        assert f">{stale}</a>, {time.strftime('%Y-%m-%d', time.localtime(old))}" in older, stale
    assert "OLD FINDING" not in older and "fig4.png" not in older


def test_the_index_shows_the_fidelity_figure(tmp_path) -> None:
    (tmp_path / "fidelity.md").write_text("# f\n")
    (tmp_path / "fidelity.png").write_text("png")
    write_index(tmp_path, [], since=time.time() - 60)
    index = (tmp_path / "index.html").read_text()
    assert "<img src='fidelity.png'" in index and "href='fidelity.md'" in index
    assert "Older results" not in index
