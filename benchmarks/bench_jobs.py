"""Cold runs side by side (issue 16): `fxval run --jobs 1` (everything in one process, as fxval always ran)
and `--jobs N` (references and metrics on N worker processes, fxval.pool), each from its own empty cache.

Each run is a fresh `fxval run` process (all effects, default scenes, 640x360, draft, unless told), timed
from outside: wall time and CPU time (user + sys of the process and its workers). Printed per run: wall,
CPU, cores kept busy (CPU / wall), the ratio to `--jobs 1` against the target (<= 0.6), and whether every
case's metrics, noise floor and figures are identical to the `--jobs 1` run's (they must be). Then what
the machine allows: no run can take less wall time than the `--jobs 1` run's CPU time spread over every
core, so the best possible ratio is that CPU time / (cores x its wall time).

Then the cost of each reference of the `--jobs 1` run: product, scene, samples per pixel, seconds and the
noise floor (relMSE and FLIP between the reference and its twin of another seed).

    .venv/bin/python benchmarks/bench_jobs.py [--jobs 1,2] [--effects all] [--res 640x360]
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
TARGET_RATIO = 0.6


def cold_run(root: Path, jobs: int, effects: str, res: str) -> dict:
    out, cache = root / f"jobs{jobs}", root / f"jobs{jobs}-cache"
    chosen = [] if effects == "all" else ["--effects", effects]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "fxval.cli", "run", "--quiet", "--jobs", str(jobs), "--res", res,
                           "--out", str(out), *chosen], env={**os.environ, "FXVAL_CACHE_DIR": str(cache)},
                          capture_output=True, text=True)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode not in (0, 1):
        sys.exit(f"fxval run --jobs {jobs} failed ({proc.returncode}): {proc.stderr.strip()[-2000:]}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return {"jobs": jobs, "wall": wall, "cpu": cpu, "results": json.loads((out / "results.json").read_text())}


def measured(results: dict) -> dict:
    return {(c["effect"], c["variant"], c["scene"], c["mode"]): (c["metrics"], c["noise_floor"], c["figures"])
            for c in results["cases"]}


def reference_costs(results: dict) -> list[tuple]:
    """(product, scene, spp, seconds, noise-floor relMSE, noise-floor FLIP), once per reference rendered."""
    from fxval.effects import effect

    seen = {}
    for c in results["cases"]:
        t = c["timings"]
        key = (effect(c["effect"]).reference, c["scene"], t["reference_spp"])
        if key not in seen and not t["reference_cached"]:
            seen[key] = (*key, t["reference_s"], c["noise_floor"]["relmse"], c["noise_floor"]["flip"])
    return sorted(seen.values())


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--jobs", default="1,2", help="job counts to run, comma-separated; the first is the baseline")
    ap.add_argument("--effects", default="all")
    ap.add_argument("--res", default="640x360")
    args = ap.parse_args()
    counts = [int(j) for j in args.jobs.split(",")]
    from common import print_renderers

    print_renderers()
    cores = os.cpu_count()
    print(f"cold fxval run, effects {args.effects}, default scenes, {args.res} draft; {cores} cores")
    with tempfile.TemporaryDirectory(prefix="fxval-bench-jobs-") as tmp:
        runs = [cold_run(Path(tmp), jobs, args.effects, args.res) for jobs in counts]
    base = runs[0]
    print(f"{'jobs':>4} {'wall s':>8} {'cpu s':>8} {'cores':>6} {'ratio':>6}  cases  identical to --jobs {base['jobs']}")
    for run in runs:
        ratio = run["wall"] / base["wall"]
        verdict = "" if run is base else f"<= {TARGET_RATIO} {'ok' if ratio <= TARGET_RATIO else 'MISSED'}"
        same = "-" if run is base else str(measured(run["results"]) == measured(base["results"]))
        print(f"{run['jobs']:>4} {run['wall']:>8.1f} {run['cpu']:>8.1f} {run['cpu'] / run['wall']:>6.2f} "
              f"{ratio:>6.2f}  {len(run['results']['cases']):>5}  {same:5} {verdict}")
    floor = base["cpu"] / cores
    print(f"best possible on this machine: the --jobs {base['jobs']} run's {base['cpu']:.0f} CPU s over {cores} cores "
          f"= {floor:.0f} s, ratio {floor / base['wall']:.2f}")
    print(f"\nreferences of the --jobs {base['jobs']} run (draft):")
    print(f"{'product':10} {'scene':16} {'spp':>5} {'seconds':>8} {'floor relMSE':>13} {'floor FLIP':>11}")
    for prod, scene, spp, seconds, relmse, flip in reference_costs(base["results"]):
        print(f"{prod:10} {scene:16} {spp:>5} {seconds:>8.2f} {relmse:>13.3g} {flip:>11.3g}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
