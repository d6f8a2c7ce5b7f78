"""``make bench``: run every ``benchmarks/bench_*.py`` (or those named) and print their figures.

Each benchmark compares against a baseline measured in the same run and quotes
ratios: the machine is shared and timings alone are noise.
"""

from __future__ import annotations

import importlib
import os
import pkgutil
import sys
from pathlib import Path

# One core, one thread: BLAS sizes its thread pool to the machine, not to the
# CPU a benchmark is pinned to, and its threads then take turns on that one
# core (the detector's products: 3.6 -> 2.9 ms per frame on the simulator's
# passes). Set before any benchmark imports numpy; a value already set wins.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")


def main(argv: list[str]) -> int:
    from screwsight.runtime import keep_freed_memory

    keep_freed_memory()  # as the `screwsight` command runs (screwsight.runtime)
    here = Path(__file__).parent
    names = sorted(m.name for m in pkgutil.iter_modules([str(here)]) if m.name.startswith("bench_"))
    if argv:
        names = [n for n in names if any(a in n for a in argv)]
    for name in names:
        print(f"== {name}", flush=True)
        importlib.import_module(f"benchmarks.{name}").main()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
