"""Run every benchmark in turn and print their markdown tables (see docs/performance.md)."""

from __future__ import annotations

import runpy
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
#: Run on their own, never by default: the fault campaign is 76 runs, ~16 min (docs/reliability.md).
SEPARATE = {"bench_faults"}

if __name__ == "__main__":
    names = sys.argv[1:] or sorted(
        p.stem for p in HERE.glob("bench_*.py") if p.stem not in SEPARATE)
    for name in names:
        print(f"\n## {name}\n", flush=True)
        runpy.run_path(str(HERE / f"{name}.py"), run_name="__main__")
