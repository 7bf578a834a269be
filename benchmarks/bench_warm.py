"""Fast feedback (issue 16): the warm `fxval run`, and the runs after an edit of one shader or one reference.

On a temporary copy of fxval (``src/fxval`` with ``realtime/`` and ``reference/`` inside it, first on
``PYTHONPATH``, so the checkout is never edited), each step is a fresh ``fxval run`` process (all effects,
default scenes, 640x360, draft), timed from outside: wall time including interpreter start and report
writing, and the process's CPU time (user + sys; on a machine shared with other work, wall time grows
with the load, CPU time much less).

1. prime: renders whatever the cache lacks (not a target);
2. warm: everything cached, target <= 10 s wall; the metrics of every case must be those of the prime run;
3. GLSL edit: a comment appended to one variant's GLSL (``--glsl``): only the cases of the variants that
   use it render their realtime side again, and the run takes their render time + <= 5 s;
4. reference edit: a comment appended to one reference's code (``--reference``): only the cases that
   compare with it render their reference again, and the run takes that render time + <= 5 s.

The cache is the user's render cache (``FXVAL_CACHE_DIR`` or the default folder; the copy's code is the
checkout's, so its renders are found there), or ``--cache DIR``. The edits add entries to it (renders of
code with a comment more).

    .venv/bin/python benchmarks/bench_warm.py [--res 640x360] [--cache DIR]
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

CHECKOUT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))
TARGETS = {"warm": 10.0, "increment": 5.0}  # seconds: the warm run; what an edit may add to its renders


@dataclass
class Step:
    """One timed ``fxval run``: wall and CPU seconds, its results.json."""

    name: str
    wall: float
    cpu: float
    results: dict

    def rerendered(self, side: str) -> set[str]:
        """``effect/variant/mode`` of the cases whose ``side`` (realtime, reference) was not cached."""
        return {f"{c['effect']}/{c['variant']}/{c['mode']}" for c in self.results["cases"]
                if not c["timings"][f"{side}_cached"]}


def copy_of_fxval(root: Path) -> Path:
    """A copy of fxval under ``root/lib`` (the layout an installed fxval has): returns its package folder."""
    pkg, src = root / "lib" / "fxval", CHECKOUT / "src" / "fxval"
    # realtime/ and reference/ come from the checkout's top (a link to them inside src/fxval is left out).
    skip = lambda folder, names: [n for n in names if n == "__pycache__" or  # noqa: E731
                                  (Path(folder) == src and n in ("realtime", "reference"))]
    shutil.copytree(src, pkg, ignore=skip)
    for sub in ("realtime", "reference"):
        shutil.copytree(CHECKOUT / sub, pkg / sub, ignore=shutil.ignore_patterns("__pycache__"))
    return pkg


def one_run(name: str, root: Path, env: dict, res: str) -> Step:
    out = root / f"out-{name}"
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "fxval.cli", "run", "--quiet", "--res", res, "--out", str(out)],
                          env=env, cwd=root, capture_output=True, text=True)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode not in (0, 1):
        sys.exit(f"{name}: fxval run failed ({proc.returncode}): {proc.stderr.strip()[-2000:]}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return Step(name, wall, cpu, json.loads((out / "results.json").read_text()))


def _metrics(step: Step) -> list:
    return [json.dumps([c["effect"], c["variant"], c["mode"], c["metrics"], c["noise_floor"], c["figures"]])
            for c in step.results["cases"]]


def _append_comment(path: Path) -> None:
    """A comment of its own each time: an edit an earlier run of this benchmark made is in the cache."""
    import uuid

    mark = f"edited {uuid.uuid4().hex}"
    comment = f"// {mark}\n" if path.suffix in {".glsl", ".frag", ".vert"} else f"# {mark}\n"
    path.write_text(path.read_text() + comment)


def _print(step: Step, budget: float | None, note: str) -> bool:
    """One line of the table; False when the step missed its budget or a case could not be computed (an
    error case is fast and renders nothing: it would pass for a cached one)."""
    stages = step.results["stages_s"]
    errors = [c for c in step.results["cases"] if c["status"] == "error"]
    if errors:
        note = f"{len(errors)} CASES COULD NOT BE COMPUTED (the first: {errors[0]['error']}); {note}"
    met = (budget is None or step.wall <= budget) and not errors
    target = "" if budget is None else f"<= {budget:.1f} s {'ok' if met else 'MISSED'}"
    print(f"{step.name:<16}{step.wall:>8.1f}{step.cpu:>8.1f}{stages['reference']:>10.1f}{stages['realtime']:>10.1f}"
          f"{stages['metrics']:>9.1f}{stages['report']:>8.1f}   {target}  {note}")
    return met


def main() -> int:
    from common import print_renderers

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--res", default="640x360")
    ap.add_argument("--cache", type=Path, default=None, help="render cache folder (default: the user's)")
    ap.add_argument("--glsl", default="realtime/ssao/gtao.glsl", help="the variant GLSL to edit")
    ap.add_argument("--reference", default="reference/ao/__init__.py", help="the reference code to edit")
    args = ap.parse_args()
    from fxval.cache import default_cache_dir

    print_renderers()
    with tempfile.TemporaryDirectory(prefix="fxval-bench-warm-") as tmp:
        root = Path(tmp)
        pkg = copy_of_fxval(root)
        env = {**os.environ, "PYTHONPATH": str(root / "lib"),
               "FXVAL_CACHE_DIR": str(args.cache or default_cache_dir())}
        print(f"fxval run, all effects, default scenes, {args.res} draft; cache {env['FXVAL_CACHE_DIR']}")
        print(f"{'step':<16}{'wall s':>8}{'cpu s':>8}{'reference':>10}{'realtime':>10}{'metrics':>9}{'report':>8}")
        prime = one_run("prime", root, env, args.res)
        ok = _print(prime, None, "renders what the cache lacked")
        warm = one_run("warm", root, env, args.res)
        ok &= _print(warm, TARGETS["warm"], f"{len(warm.rerendered('realtime') | warm.rerendered('reference'))} "
                                            "cases rendered")
        same = _metrics(warm) == _metrics(prime)
        ok &= same and not warm.rerendered("realtime") and not warm.rerendered("reference")
        print(f"{'':<16}metrics, noise floors and figures of the warm run identical to the prime run's: {same}")
        for side, rel in (("realtime", args.glsl), ("reference", args.reference)):
            _append_comment(pkg / rel.removeprefix("src/fxval/"))
            step = one_run(f"edit {Path(rel).parent.name}/{Path(rel).name}"[:15], root, env, args.res)
            render = step.results["stages_s"][side]
            ok &= _print(step, render + TARGETS["increment"], f"{side} of {sorted(step.rerendered(side))}")
            others = step.rerendered("reference" if side == "realtime" else "realtime")
            print(f"{'':<16}the other side rendered again: {sorted(others) or 'nothing'}; "
                  f"time beyond the {render:.1f} s {side} renders: {step.wall - render:.1f} s")
            ok &= not others
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
