"""The C ABI's cost: a C caller's controller step and plant step through
libpneuctl (benches/capi_step.c, compiled with cc -O2 against the installed
package) against the same work on the Rust crate called directly
(rust/capi/examples/direct_step.rs, cargo --release), in one run: the two
programs alternate ``--rounds`` times and each one's best round counts.
Both print a check of their results; the run fails unless the checks are
equal (the same work, bit for bit). Goal: the C ABI within 1.1x.

    python benches/capi_cost.py [--rounds 25] [--smc-rounds 10] [--plant-steps 40000]
"""

from __future__ import annotations

import argparse
import platform
import shutil
import subprocess
import sys
from pathlib import Path

import pneuctl

ROOT = Path(__file__).resolve().parent.parent


def cpu() -> str:
    """The CPU's model name, family and model (from /proc/cpuinfo)."""
    info: dict[str, str] = {}
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            k, _, v = line.partition(":")
            info.setdefault(k.strip(), v.strip())
    except OSError:
        return platform.processor() or "unknown CPU"
    return f"{info.get('model name', '?')} (family {info.get('cpu family', '?')}, model {info.get('model', '?')})"


def parse(line: str) -> tuple[float, float, str, float]:
    """(controller ns, plant ns, check, the Rust program's ns through the extern "C" entry or nan)."""
    f = line.split()
    return float(f[1]), float(f[3]), " ".join(f[5:7]), float(f[8]) if len(f) > 8 else float("nan")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    # Many short rounds, the best of each: on a shared machine the quiet moments decide.
    ap.add_argument("--rounds", type=int, default=25)
    ap.add_argument("--smc-rounds", type=int, default=10)
    ap.add_argument("--plant-steps", type=int, default=40_000)
    ap.add_argument("--out", type=Path, default=ROOT / "target" / "capi-bench")
    a = ap.parse_args(argv)
    a.out.mkdir(parents=True, exist_ok=True)
    cc = shutil.which("cc")
    if cc is None:
        sys.exit("capi_cost: no C compiler (cc) on PATH")
    inc, lib = pneuctl.get_include(), pneuctl.get_library_dir()
    c_exe = a.out / "capi_step"
    subprocess.run([cc, "-std=c11", "-O2", "-ffp-contract=off", str(ROOT / "benches" / "capi_step.c"), f"-I{inc}",
                    f"-L{lib}", "-lpneuctl", f"-Wl,-rpath,{lib}", "-lm", "-o", str(c_exe)], check=True)
    subprocess.run(["cargo", "build", "--release", "-q", "-p", "pneuctl-capi", "--example", "direct_step"],
                   cwd=ROOT, check=True)
    rust_exe = ROOT / "target" / "release" / "examples" / "direct_step"
    args = [str(a.smc_rounds), str(a.plant_steps)]
    best = {"C ABI": [float("inf")] * 2, "Rust direct": [float("inf")] * 2}
    abi_from_rust = float("inf")
    checks = set()
    for _ in range(a.rounds):
        for name, exe in (("C ABI", c_exe), ("Rust direct", rust_exe)):
            smc, plant, check, abi = parse(subprocess.run([str(exe), *args], check=True, capture_output=True,
                                                          text=True).stdout)
            best[name] = [min(best[name][0], smc), min(best[name][1], plant)]
            abi_from_rust = min(abi_from_rust, abi) if abi == abi else abi_from_rust
            checks.add(check)
    if len(checks) != 1:
        sys.exit(f"capi_cost: the two programs' results differ: {sorted(checks)}")
    (c_smc, c_plant), (r_smc, r_plant) = best["C ABI"], best["Rust direct"]
    print(f"CPU: {cpu()}")
    print(f"best of {a.rounds} rounds; controller: {a.smc_rounds} x 2000 steps, plant: {a.plant_steps} RK4 steps")
    print("| call | C caller through libpneuctl | Rust crate directly | ratio |")
    print("| --- | --- | --- | --- |")
    print(f"| controller step (pneuctl_smc_step) | {c_smc:.1f} ns | {r_smc:.1f} ns | {c_smc / r_smc:.3f} |")
    print(f"| plant step, 1 RK4 step (pneuctl_plant_step) | {c_plant:.1f} ns | {r_plant:.1f} ns | "
          f"{c_plant / r_plant:.3f} |")
    print(f"pneuctl_smc_step called from Rust in the direct program's process: {abi_from_rust:.1f} ns "
          f"(the entry's own cost against {r_smc:.1f} ns direct: {abi_from_rust / r_smc:.3f})")
    print(f"results equal bit for bit (check {checks.pop()})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
