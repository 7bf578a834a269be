"""Times `fxval run` (by default the foundation's effects, shading + shadows, on their default scenes,
640x360, draft; `--effects all` for every effect, the default run): cold cache, then warm.

Each run is a fresh `fxval run` process; stage times come from its results.json (`stages_s`), the whole
wall time, the CPU seconds (user + system, of the process and the workers it waited for) and the run's
peak resident memory from this script. Targets on a 2-core machine: cold <= 60 s, warm <= 10 s, and at
most 1.5 GB peak RSS for any run; for the default run (`--effects all`) cold CPU seconds at most 0.7 of
the 814 measured when the target was set. Then the report's size by kind of file (the viewer's data,
EXRs, PNGs, the rest), against 30 MB for the default run's 73 cases at 640x360 scaled to the cases and
resolution run. With `--effects all` at 640x360 the table is written to docs/performance.md (its section).

    .venv/bin/python benchmarks/bench_run.py [--repeat N] [--effects all] [--res WxH] [--exr] [--keep DIR]

``--keep DIR``: the last warm run's report is written to DIR (``fxval run --out DIR``: a new folder or a report
of fxval) instead of a temporary folder, to read after the benchmark (``scripts/seed_at_best.py fixes``).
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

from bench_materials import write_section
from fxval.effects import effect

TARGETS = {"cold": 60.0, "warm": 10.0}
DEFAULT_RUN_CPU_TARGET_S = 0.7 * 814  # the default run's cold CPU seconds: 0.7 of those measured when set
STAGES = ("setup", "reference", "realtime", "metrics", "plots", "report")
PEAK_TARGET_GB = 1.5  # peak RSS of any one run, `--effects all` (the default run's 73 cases) included
REPORT_BYTES_PER_CASE_PIXEL = 30e6 / 73 / (640 * 360)  # the default run's report: 30 MB for 73 cases
KINDS = (("viewer data", (".view.js",)), ("EXR", (".exr",)), ("PNG", (".png",)))


def report_sizes(folder: Path) -> dict[str, int]:
    """Bytes of the report in ``folder`` by kind of file (``KINDS``, then "other"), and "total"."""
    sizes = {name: 0 for name, _ in KINDS} | {"other": 0}
    for path in folder.rglob("*"):
        if path.is_file():
            kind = next((name for name, ends in KINDS if path.name.endswith(ends)), "other")
            sizes[kind] += path.stat().st_size
    sizes["total"] = sum(sizes.values())
    return sizes


def one_run(cache: Path, out: Path, effects: str, options: list[str]) -> dict:
    """One `fxval run` process: its wall time, its peak resident memory (its own, from wait4: not the
    largest of every child so far, as RUSAGE_CHILDREN's) and its stage times."""
    env = {**os.environ, "FXVAL_CACHE_DIR": str(cache)}
    chosen = [] if effects == "all" else ["--effects", effects]
    with tempfile.TemporaryFile(mode="w+") as err:
        start = time.perf_counter()
        proc = subprocess.Popen([sys.executable, "-m", "fxval.cli", "run", "--quiet", "--out", str(out), *chosen,
                                 *options], env=env, stdout=subprocess.DEVNULL, stderr=err, text=True)
        _, status, usage = os.wait4(proc.pid, 0)
        wall = time.perf_counter() - start
        proc.returncode = os.waitstatus_to_exitcode(status)
        if proc.returncode not in (0, 1):
            err.seek(0)
            sys.exit(f"fxval run failed ({proc.returncode}): {err.read().strip()}")
    results = json.loads((out / "results.json").read_text())
    stages = results["stages_s"]
    return {"wall": wall, "cpu": usage.ru_utime + usage.ru_stime, "peak_gb": usage.ru_maxrss * 1024 / 1e9,
            **{k: stages.get(k, float("nan")) for k in STAGES}}, results  # ru_maxrss: KiB on Linux


def reference_rows(results: dict) -> list[str]:
    """A table of the run's references (one per product and scene; its twin of another seed costs about
    the same): samples per pixel, seconds and the noise floor, from a cold run's results.json."""
    seen = {}
    for case in results["cases"]:
        timings, floor = case.get("timings") or {}, case.get("noise_floor") or {}
        if case.get("status") == "error" or "reference_s" not in timings:
            continue
        seen.setdefault((effect(case["effect"]).reference, case["scene"]),
                        (timings["reference_spp"], timings["reference_s"], floor.get("relmse"), floor.get("flip")))
    number = lambda v, spec: format(v, spec) if isinstance(v, (int, float)) else "n/a"  # noqa: E731
    rows = ["| product | scene | spp | seconds | noise floor relMSE | noise floor FLIP |",
            "| --- | --- | --- | --- | --- | --- |"]
    rows += [f"| {prod} | {scene} | {spp} | {number(s, '.2f')} | {number(rel, '.1e')} | {number(flip, '.4f')} |"
             for (prod, scene), (spp, s, rel, flip) in sorted(seen.items())]
    return rows


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=1, help="cold+warm pairs to run (medians are reported)")
    ap.add_argument("--effects", default="shading,shadows", help="comma-separated effects, or 'all'")
    ap.add_argument("--res", default="640x360", help="resolution WxH")
    ap.add_argument("--exr", action="store_true", help="with fxval run --exr (the obtained images as files)")
    ap.add_argument("--keep", type=Path, help="write the last warm run's report to this folder")
    args = ap.parse_args()
    options = ["--res", args.res] + (["--exr"] if args.exr else [])
    rows: dict[str, list[dict]] = {"cold": [], "warm": []}
    for _ in range(args.repeat):
        with tempfile.TemporaryDirectory() as tmp:
            cache = Path(tmp) / "cache"
            # The Mitsuba variant probe is cached per machine, not per render cache: keep it out of "cold".
            cold, cold_results = one_run(cache, Path(tmp) / "cold", args.effects, options)
            rows["cold"].append(cold)
            warm = args.keep if args.keep is not None else Path(tmp) / "warm"
            rows["warm"].append(one_run(cache, warm, args.effects, options)[0])
            sizes = report_sizes(warm)
            cases = len(json.loads((warm / "results.json").read_text())["cases"])
    default_run = args.effects == "all" and args.res == "640x360" and not args.exr
    lines = [f"effects: {args.effects}, {cases} cases, {args.res}{' --exr' if args.exr else ''}",
             f"{'run':<6}{'wall s':>8}{'CPU s':>8}{'peak GB':>9}" + "".join(f"{k:>10}" for k in STAGES)
             + f"   targets (peak RSS <= {PEAK_TARGET_GB} GB)"]
    ok = True
    for name, runs in rows.items():
        med = {k: statistics.median(r[k] for r in runs) for k in runs[0]}
        met = med["wall"] <= TARGETS[name]
        small = max(r["peak_gb"] for r in runs) <= PEAK_TARGET_GB
        ok &= met and small
        lines.append(f"{name:<6}{med['wall']:>8.1f}{med['cpu']:>8.1f}{med['peak_gb']:>9.2f}"
                     + "".join(f"{med[k]:>10.1f}" for k in STAGES)
                     + f"   <= {TARGETS[name]:.0f} s {'ok' if met else 'MISSED'}, memory {'ok' if small else 'MISSED'}")
    if default_run:
        cpu = statistics.median(r["cpu"] for r in rows["cold"])
        lines.append(f"cold CPU seconds <= {DEFAULT_RUN_CPU_TARGET_S:.0f} (0.7 of 814): "
                     f"{'ok' if cpu <= DEFAULT_RUN_CPU_TARGET_S else 'MISSED'}; per case {cpu / cases:.1f} "
                     f"(0.7 of 814 over the 73 cases then: {DEFAULT_RUN_CPU_TARGET_S / 73:.1f})")
    width, height = (int(v) for v in args.res.split("x"))
    bound = REPORT_BYTES_PER_CASE_PIXEL * cases * width * height
    lines.append("report: " + ", ".join(f"{kind} {size / 1e6:.2f} MB" for kind, size in sizes.items()))
    if not args.exr:  # the obtained images' files are asked for: no bound
        ok &= sizes["total"] <= bound
        lines.append(f"report size <= {bound / 1e6:.2f} MB (30 MB for 73 cases at 640x360) "
                     f"{'ok' if sizes['total'] <= bound else 'MISSED'}")
    lines += ["", "references of the (last) cold run, seed 0 (the twin of another seed, for the noise floor, "
              "costs about the same):", "", *reference_rows(cold_results)]
    print("\n".join(lines))
    if default_run:
        write_section("run", "the default run (every effect on its default scenes, 640x360 draft), each run a "
                      "fresh process, cold (empty render cache) then warm", lines)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
