"""Times `fxval run` (by default the foundation's effects, shading + shadows, on their default scenes,
640x360, draft; `--effects all` for every effect): cold cache, then warm.

Each run is a fresh `fxval run` process; stage times come from its results.json (`stages_s`), the whole
wall time from this script. Targets on a 2-core machine: cold <= 60 s, warm <= 10 s.

    .venv/bin/python benchmarks/bench_run.py [--repeat N]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

TARGETS = {"cold": 60.0, "warm": 10.0}


def one_run(cache: Path, out: Path, effects: str) -> dict:
    env = {**os.environ, "FXVAL_CACHE_DIR": str(cache)}
    start = time.perf_counter()
    chosen = [] if effects == "all" else ["--effects", effects]
    proc = subprocess.run([sys.executable, "-m", "fxval.cli", "run", "--quiet", "--out", str(out), *chosen],
                          env=env, capture_output=True, text=True)
    wall = time.perf_counter() - start
    if proc.returncode not in (0, 1):
        sys.exit(f"fxval run failed ({proc.returncode}): {proc.stderr.strip()}")
    stages = json.loads((out / "results.json").read_text())["stages_s"]
    return {"wall": wall, **stages}


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=1, help="cold+warm pairs to run (medians are reported)")
    ap.add_argument("--effects", default="shading,shadows", help="comma-separated effects, or 'all'")
    args = ap.parse_args()
    rows: dict[str, list[dict]] = {"cold": [], "warm": []}
    for _ in range(args.repeat):
        with tempfile.TemporaryDirectory() as tmp:
            cache = Path(tmp) / "cache"
            # The Mitsuba variant probe is cached per machine, not per render cache: keep it out of "cold".
            rows["cold"].append(one_run(cache, Path(tmp) / "cold", args.effects))
            rows["warm"].append(one_run(cache, Path(tmp) / "warm", args.effects))
    print(f"effects: {args.effects}")
    print(f"{'run':<6}{'wall s':>9}{'reference':>11}{'realtime':>10}{'metrics':>9}{'report':>8}   target")
    ok = True
    for name, runs in rows.items():
        med = {k: statistics.median(r[k] for r in runs) for k in runs[0]}
        met = med["wall"] <= TARGETS[name]
        ok &= met
        print(f"{name:<6}{med['wall']:>9.1f}{med['reference']:>11.1f}{med['realtime']:>10.1f}"
              f"{med['metrics']:>9.1f}{med['report']:>8.1f}   <= {TARGETS[name]:.0f} s {'ok' if met else 'MISSED'}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
