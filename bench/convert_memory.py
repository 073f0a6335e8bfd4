"""Peak memory and time of `osimcal convert` on a long generated trial (not part of the test suite).

Usage: python bench/convert_memory.py [--frames 100000] [--markers 100] [--dir DIR]

Writes a random-walk .trc (mm, some gaps), then converts it in fresh subprocesses and prints the
peak resident memory (ru_maxrss) and wall time of: importing osimcal.mocap only (baseline),
a streamed conversion (no filter), and a whole-trial conversion with filtering and gap filling.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

CHILD = """
import resource, sys, time
t0 = time.perf_counter()
from osimcal.mocap.convert import convert_trial
mode, src, dst = sys.argv[1:4]
if mode == "baseline":
    pass
elif mode == "stream":
    convert_trial(src, dst, rotate="none")
elif mode == "filter":
    convert_trial(src, dst, rotate="none", filter_hz=6.0, fill_gaps=10)
elif mode == "read":
    from osimcal.mocap import read_trc
    read_trc(src)
print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, time.perf_counter() - t0)
"""


def generate(path: Path, n_frames: int, n_markers: int, chunk: int = 10_000) -> None:
    from osimcal.mocap.trc import TrcWriter

    rng = np.random.default_rng(0)
    start = rng.uniform(-1.0, 1.0, size=(n_markers, 3)) + [0.0, 1.0, 0.0]
    with open(path, "w") as handle:
        writer = TrcWriter(handle, [f"M{i:03d}" for i in range(n_markers)], 100.0, n_frames, file_name=path.name)
        for a in range(0, n_frames, chunk):
            n = min(chunk, n_frames - a)
            pos = start + np.cumsum(rng.normal(scale=1e-3, size=(n, n_markers, 3)), axis=0)
            start = pos[-1]
            pos[rng.random((n, n_markers)) < 0.001] = np.nan  # isolated gaps
            writer.write(np.arange(a, a + n) / 100.0, pos)
        writer.close()


def measure(mode: str, src: Path, dst: Path) -> tuple[float, float]:
    # ru_maxrss survives exec on Linux: the parent must stay small (generation runs in a child too)
    out = subprocess.run([sys.executable, "-c", CHILD, mode, str(src), str(dst)], check=True,
                         capture_output=True, text=True).stdout.split()
    return float(out[0]), float(out[1])


def main() -> None:
    if len(sys.argv) == 5 and sys.argv[1] == "--generate":
        generate(Path(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4]))
        return
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=100_000)
    parser.add_argument("--markers", type=int, default=100)
    parser.add_argument("--dir", default=None)
    args = parser.parse_args()
    directory = Path(args.dir or tempfile.mkdtemp(prefix="osimcal_bench_"))
    directory.mkdir(parents=True, exist_ok=True)
    src = directory / "long.trc"
    t0 = time.perf_counter()
    subprocess.run([sys.executable, __file__, "--generate", str(src), str(args.frames), str(args.markers)], check=True)
    print(f"generated {src} ({args.frames} frames x {args.markers} markers, "
          f"{src.stat().st_size / 2**20:.0f} MiB) in {time.perf_counter() - t0:.1f} s")
    print(f"whole trial as float64: {args.frames * args.markers * 3 * 8 / 2**20:.0f} MiB")
    for mode in ("baseline", "read", "stream", "filter"):
        peak, seconds = measure(mode, src, directory / f"out_{mode}.trc")
        print(f"{mode:>8}: peak RSS {peak:7.0f} MiB, {seconds:6.1f} s")


if __name__ == "__main__":
    main()
