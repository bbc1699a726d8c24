"""Run every benchmark in turn and print their markdown tables (see docs/performance.md)."""

from __future__ import annotations

import runpy
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent

if __name__ == "__main__":
    names = sys.argv[1:] or sorted(p.stem for p in HERE.glob("bench_*.py"))
    for name in names:
        print(f"\n## {name}\n", flush=True)
        runpy.run_path(str(HERE / f"{name}.py"), run_name="__main__")
