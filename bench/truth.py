"""Issue #14's truth table: synthetic subjects made by OpenSim (tests/truth), calibrated by
osimcal and by OpenSim's Scale + IK on the same files, both measured by OpenSim.

Per model and seed (and pooled per model and over all): length error RMS over the measured lengths
(osimcal / OpenSim), truth inside osimcal's 95 % intervals, unmeasured lengths given an interval,
moved markers' median location error, marker RMS on the noisy walk, the noiseless subject's worst
length error, the uniform start against the true uniform factor, out-of-sample / in-sample error
when calibration.json has it, and the wall time of each tool.
Run: python bench/truth.py [--cases gait2392 lai2017 wholebody] [--seeds 1 2 3] [--frames N] [--keep DIR]
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

from _common import REPO  # noqa: F401  (puts the repository on sys.path)

from tests.truth.cases import ALL_CASES, CASES
from tests.truth.suite import format_rows, pooled, run_subject


def _pool_line(label: str, results: list) -> str:
    p = pooled(results)
    ours, theirs = p["osimcal"], p["opensim"] or {}
    return (f"{label}: {p['subjects']} subjects | length RMS osimcal {ours['length_rms_m'] * 1e3:.2f} mm, "
            f"OpenSim {theirs.get('length_rms_m', float('nan')) * 1e3:.2f} mm | coverage {ours['coverage'] * 100:.0f} % | "
            f"moved median {ours['moved_median_m'] * 1e3:.2f} / {theirs.get('moved_median_m', float('nan')) * 1e3:.2f} mm | "
            f"walk marker RMS {ours['walk_marker_rms_m'] * 1e3:.2f} / {theirs.get('walk_marker_rms_m', float('nan')) * 1e3:.2f} mm")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", nargs="+", default=list(CASES), choices=list(ALL_CASES))
    parser.add_argument("--seeds", nargs="+", type=int, default=[1, 2, 3])
    parser.add_argument("--frames", type=int, default=None, help="motion frames per subject (default: all)")
    parser.add_argument("--bootstrap", type=int, default=20)
    parser.add_argument("--keep", type=Path, default=None, help="keep the subjects and outputs in this folder")
    args = parser.parse_args()
    root = args.keep or Path(tempfile.mkdtemp(prefix="osimcal_truth_"))
    noisy, clean = [], []
    for name in args.cases:
        for seed in args.seeds:
            noisy.append(run_subject(ALL_CASES[name], seed, root, frames=args.frames, bootstrap=args.bootstrap))
            clean.append(run_subject(ALL_CASES[name], seed, root, noise=False, frames=args.frames, bootstrap=0, opensim=False))
            print("\n".join(format_rows([noisy[-1], clean[-1]])[2:]), flush=True)
    print("\n".join(format_rows(noisy + clean)))
    print()
    for name in args.cases:
        print(_pool_line(name, [r for r in noisy if r["case"] == name]))
    print(_pool_line("all", noisy))
    ours = sum(r["osimcal"]["seconds"] for r in noisy)
    theirs = sum(r["opensim"]["seconds"] for r in noisy)
    print(f"wall time (noisy subjects): osimcal calibrate (bootstrap {args.bootstrap}) {ours:.1f} s | "
          f"OpenSim Scale + IK {theirs:.1f} s | ratio {theirs / ours:.2f}x")
    print(f"subjects and outputs in {root}")


if __name__ == "__main__":
    main()
