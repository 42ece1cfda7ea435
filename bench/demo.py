"""Time `swarmchoreo demo` end to end (plan, proof, 4 flown runs, three exports, figures, viewer).

Target: <= 60 s of work after installation. Prints the median of --repeat runs and the per-stage
times of the last one. Run: `.venv/bin/python bench/demo.py --repeat 3`.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    exe = Path(sys.executable).with_name("swarmchoreo")
    times = []
    for k in range(args.repeat):
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            proc = subprocess.run([str(exe), "demo", "-o", str(Path(tmp) / "demo")], capture_output=True, text=True)
            times.append(time.perf_counter() - t0)
            if proc.returncode != 0:
                print(proc.stderr)
                return proc.returncode
        print(f"run {k + 1}: {times[-1]:.1f} s")
    print(f"swarmchoreo demo: median {statistics.median(times):.1f} s over {len(times)} runs "
          f"(min {min(times):.1f}, max {max(times):.1f}); target <= 60 s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
