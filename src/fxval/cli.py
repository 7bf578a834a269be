"""The ``fxval`` command line.

Exit status of ``fxval run`` and ``fxval sweep``: 0 only when every case passed its bounds; 1 when one
failed, could not be computed (error), or is unjudged (no bound applies to it: a user's variant or scene
with no thresholds and no approved baseline; CI must not go green on nothing judged); 2 on bad input
(one line on stderr naming the file, key or value and what is wrong; ``--debug`` adds the traceback),
130 on SIGINT and 143 on SIGTERM ("fxval: interrupted"; the staging folder of the report is removed
first), within seconds even inside a long render (:class:`fxval.processes.SignalWatch`). The processes a
command starts (``--jobs`` workers, the Mitsuba probe) die with it, SIGKILL included.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from fxval.errors import InputError, one_line, path_name_problem, shown_name
from fxval.processes import SignalWatch, Terminated
from fxval.questions import answers
from fxval.skill import describe, headline, no_better

EXIT_FAILED, EXIT_BAD_INPUT = 1, 2
EXIT_INTERRUPTED, EXIT_TERMINATED = 130, 143  # 128 + SIGINT, 128 + SIGTERM
EXIT_BROKEN_PIPE = 141  # 128 + SIGPIPE, what a shell reports for a program stopped by a closed pipe
EXR_HELP = ("also write the obtained images as files: exact float32 EXRs of both sides and the FLIP map "
            "(error.exr), display PNGs and the FLIP map's picture (error.png) (default: the viewer's compact data "
            "and a thumbnail of each FLIP map only)")


NAME_MAX_BYTES = 255  # the longest name of one file or folder that Linux and macOS file systems take
# The options (and positionals) whose value is a path that fxval reads or writes.
PATH_DESTS = frozenset({"out", "junit_xml", "cache", "compare_to", "baselines", "scene", "preview", "mask",
                        "old", "new", "ref", "test"})


class _Parser(argparse.ArgumentParser):
    """The parser of ``fxval`` and of each of its commands: every value is checked as it is read, before
    anything renders (no ``--`` as a value, UTF-8 text only, no path whose names the file system refuses)."""

    def error(self, message):  # argparse's own errors follow the one-line, exit-2 rule too
        self.exit(EXIT_BAD_INPUT, f"fxval: error: {one_line(message)}\n")

    def _get_values(self, action, arg_strings):
        # Python 3.11 drops '--' from an option's values: '--out=--' would leave the option an empty list.
        if action.option_strings and "--" in arg_strings:
            self.error(f"argument {'/'.join(action.option_strings)}: '--' is not a value (give the option its "
                       f"value, e.g. {action.option_strings[-1]}=VALUE)")
        return super()._get_values(action, arg_strings)

    def parse_known_args(self, args=None, namespace=None):
        namespace, extras = super().parse_known_args(args, namespace)
        for action in self._actions:
            value = getattr(namespace, action.dest, None)
            for text in value if isinstance(value, list) else [value]:
                if isinstance(text, str) and action.default is not text:
                    problem = value_problem(text, path=action.dest in PATH_DESTS)
                    if problem:
                        name = "/".join(action.option_strings) or action.metavar or action.dest
                        self.error(f"argument {name}: {problem}")
        return namespace, extras


def value_problem(text: str, *, path: bool) -> str | None:
    """Why a command-line value cannot be used (None when it can): bytes that are not UTF-8 (a report,
    JSON and JUnit XML hold only UTF-8 text) or, for a path, a name longer than the file system takes."""
    try:
        text.encode("utf-8")
    except UnicodeEncodeError:
        return f"{os.fsencode(text)!r}: not UTF-8 text (fxval's files and reports hold only UTF-8)"
    if path and "://" not in text:  # a store URL (s3://...) is not a file system path
        longest = max((len(part.encode("utf-8")) for part in text.split("/")), default=0)
        if longest > NAME_MAX_BYTES:
            return (f"{shown_name(text)}: a file or folder name of {longest} bytes (file systems take at "
                    f"most {NAME_MAX_BYTES})")
    return None


def _parser() -> argparse.ArgumentParser:
    p = _Parser(prog="fxval", description="Validate real-time rendering effects against Mitsuba ground truth.")
    p.add_argument("--debug", action="store_true", help="show tracebacks")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)

    r = sub.add_parser("run", help="render, compare and write a validation report")
    r.add_argument("--effects", help="comma-separated effects (default: all)")
    r.add_argument("--variants", help="comma-separated variants (default: each effect's variants)")
    r.add_argument("--scene", help="embedded scene name or a scene .toml (default: each effect's own)")
    r.add_argument("--mode", choices=["isolated", "end_to_end"],
                   help="only this comparison mode (default: each effect's modes)")
    r.add_argument("--res", default="640x360", help="resolution WxH (default 640x360)")
    r.add_argument("--quality", default="draft", choices=["draft", "final"], help="reference quality")
    r.add_argument("--out", default="reports/latest", help="output folder (default reports/latest)")
    r.add_argument("--cache", help="render cache: a folder or a store URL such as s3://bucket/prefix (default: "
                   "FXVAL_CACHE_DIR or the user cache)")
    _farm_options(r)
    r.add_argument("--refresh", action="store_true", help="render references again")
    r.add_argument("--quiet", action="store_true", help="no progress bars")
    r.add_argument("--exr", action="store_true", help=EXR_HELP)
    r.add_argument("--compare-to", metavar="OLD", help="an earlier report folder or its results.json: the "
                   "report shows what changed since it (a 'since OLD' column, old and new realtime images)")
    _judging_options(r)
    _junit_option(r)

    _sweep_parser(sub)

    from fxval import baselines, compare_cli, diff

    compare_cli.add_parser(sub)
    diff.add_parser(sub)
    baselines.add_approve_parser(sub)

    sub.add_parser("info", help="GL renderer, Mitsuba variant and why it was chosen")
    sub.add_parser("scenes", help="list the embedded scenes")
    from fxval import scene_info

    scene_info.add_parser(sub)
    e = sub.add_parser("effects", help="list effects and their variants")
    e.add_argument("--results", help="a report folder or results.json of an earlier run: each variant's skill "
                   "against doing nothing on its effect's default scene, from it (only read)")
    return p


def build_parser() -> argparse.ArgumentParser:
    """The ``fxval`` argument parser (every command and option; :data:`fxval.outdir.WRITERS` must name each
    option that writes)."""
    return _parser()


def _sweep_parser(sub) -> None:
    sw = sub.add_parser("sweep", help="run one variant over a grid of parameter values, with charts")
    sw.add_argument("effect")
    sw.add_argument("--variant", required=True)
    sw.add_argument("--param", action="append", required=True, metavar="NAME=V1,V2,...",
                    help="a parameter and its values (repeat for a grid)")
    sw.add_argument("--scene", help="embedded scene name or a scene .toml (default: the effect's own)")
    sw.add_argument("--mode", choices=["isolated", "end_to_end"], help="comparison mode (default: the first)")
    sw.add_argument("--res", default="640x360")
    sw.add_argument("--quality", default="draft", choices=["draft", "final"])
    sw.add_argument("--out", default="reports/sweep")
    sw.add_argument("--cache")
    sw.add_argument("--refresh", action="store_true")
    sw.add_argument("--quiet", action="store_true")
    sw.add_argument("--exr", action="store_true", help=EXR_HELP)
    sw.add_argument("--best", action="store_true", help="find the setting closest to ground truth (lowest relMSE, "
                    "ties within the noise floor by SSIM); the report shows the declared setting, the best one "
                    "and the ground truth side by side (fxval.best)")
    sw.add_argument("--refine", type=int, default=None, metavar="N",
                    help="with --best: N rounds of refinement around the best point (0-4, default 1)")
    _judging_options(sw)
    _junit_option(sw)
    _farm_options(sw)


def _judging_options(p) -> None:
    p.add_argument("--threshold", action="append", default=[], metavar="EFFECT/VARIANT[/SCENE]:NAME=BOUND",
                   help="a bound of the command line (repeatable); beats the effect's and the project's")
    p.add_argument("--baselines", help="folder of approved baselines (default: [tool.fxval] baselines, "
                   "else ./baselines)")


def _junit_option(p) -> None:
    p.add_argument("--junit-xml", metavar="FILE", help="also write the cases as JUnit XML for CI (fxval.junit: a new "
                   "file or a JUnit file is replaced, anything else refused)")


def _junit_target(args) -> Path | None:
    """``--junit-xml FILE`` checked before anything renders (:func:`fxval.junit.check_target`)."""
    if not args.junit_xml:
        return None
    from fxval.junit import check_target

    return check_target(Path(args.junit_xml), out=Path(args.out))


def _write_junit(args, result) -> None:
    if args.junit_xml:
        from fxval.junit import write_junit

        print(f"junit: {write_junit(Path(args.junit_xml), result, report=Path(args.out))}")


def _farm_options(p) -> None:
    p.add_argument("--cluster", metavar="ADDRESS", help="render references on the Dask scheduler at ADDRESS "
                   "(e.g. tcp://host:8786; fxval.farm)")
    p.add_argument("--workers", type=int, metavar="N", help="render references on N local worker processes "
                   "(a Dask LocalCluster)")
    p.add_argument("--jobs", type=int, metavar="N", help="render references and compute metrics on N worker "
                   "processes besides this one, without Dask (fxval.pool; default 1: all in this process)")
    p.add_argument("--farm-metrics", action="store_true", help="with --cluster or --workers: the farm's "
                   "workers compute the cases' metrics too")
    p.add_argument("--farm-realtime", action="store_true", help="with --cluster or --workers: the farm's "
                   "workers render the cases' realtime frames too, with their GL renderer")


def _exit_status(result) -> int:
    """0 only when every case passed; failed, error and unjudged cases all give 1 (see the docstring)."""
    return 0 if result.passed and result.cases else EXIT_FAILED


def _split(text: str | None, option: str) -> list[str] | None:
    """The names of a comma-separated ``option`` (None when it is not given). An empty name (``""``,
    ``","``, ``"shading,,bloom"``) is refused: read as "no names", it would run every case instead."""
    if text is None:
        return None
    names = [t.strip() for t in text.split(",")]
    if not all(names):
        raise InputError(f"{option} {text!r}: an empty name (give comma-separated names, e.g. shading,bloom)")
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise InputError(f"{option} {text!r}: '{twice[0]}' is given twice")
    return names


def check_out_before_cache(out, cache_location) -> None:
    """Check the ``--out`` folder against the render cache before the cache is opened (opening makes its
    folder): a cache inside the output folder is refused with nothing created."""
    from fxval.cache import local_cache_root
    from fxval.outdir import check_replaceable

    check_replaceable(Path(out).absolute(), option="--out", inputs=[local_cache_root(cache_location)])


def cmd_run(args) -> int:
    from rich.console import Console

    from fxval.cache import RenderCache
    from fxval.config import load_project, register_project_variants
    from fxval.farm import engine_for
    from fxval.run import command_line, parse_resolution, plan, run

    project = load_project(Path.cwd())  # [tool.fxval] of the nearest pyproject.toml: variants, thresholds
    register_project_variants(project)
    specs = plan(_split(args.effects, "--effects"), scene=args.scene,
                 variants=_split(args.variants, "--variants"), resolution=parse_resolution(args.res),
                 quality=args.quality, mode=args.mode)
    _print_skipped(args)
    thresholds = _threshold_options(args)
    _junit_target(args)
    check_out_before_cache(args.out, args.cache or project.cache)
    cache = RenderCache(args.cache or project.cache, refresh=args.refresh)
    out = Path(args.out)
    engine = engine_for(cluster=args.cluster, workers=args.workers, jobs=args.jobs, metrics=args.farm_metrics,
                        realtime=args.farm_realtime, project=project, quiet=args.quiet)
    result = run(specs, out, cache=cache, engine=engine, quiet=args.quiet, exr=args.exr,
                 command=command_line() or _reproduce(args),
                 project=project, threshold_options=thresholds, approved=_approved(args, project),
                 compare_to=Path(args.compare_to) if args.compare_to else None)
    console = Console()
    if not console.is_terminal:
        console = Console(width=160)  # a log file or CI: do not squeeze the table into 80 columns
    _print_summary(console, result)
    print(f"report: {(out / 'index.html').resolve()}")
    _write_junit(args, result)
    return _exit_status(result)


def _print_skipped(args) -> None:
    """The effects a run on ``--scene`` leaves out, and why (what each needs that the scene lacks)."""
    if args.scene is None or args.effects:
        return
    from fxval.applies import skipped_effects
    from fxval.scene import load_scene

    for name, why in skipped_effects(load_scene(args.scene)).items():
        print(f"skipped: {name} ({why})")


def _threshold_options(args) -> list[str]:
    """``--threshold`` options checked before anything renders: their syntax, bound name, effect and variant
    (a scene they name is checked against each case's scene when its bounds are resolved, also before)."""
    from fxval.config import check_threshold_options

    check_threshold_options(args.threshold)
    return list(args.threshold)


def _approved(args, project):
    """The approved baselines of metrics that judge this run (fxval.approved; none approved: no bounds)."""
    from fxval.approved import ApprovedFile, folder_for

    return ApprovedFile(folder_for(args.baselines, project))


def _reproduce(args) -> str:
    import shlex

    parts = ["fxval", "run"]
    for flag in ("effects", "variants", "scene", "mode", "res", "quality"):
        value = getattr(args, flag)
        if value:
            parts += [f"--{flag}", str(value)]
    return shlex.join(parts)


def _print_summary(console, result) -> None:
    """The table of cases; a case that could not be computed shows ERROR and why, and is listed again
    below the table, one line each (the table may cut long lines)."""
    import math

    from rich.markup import escape
    from rich.table import Table

    def number(value, spec: str, suffix: str = "") -> str:
        if isinstance(value, bool) or not isinstance(value, (int, float)) or math.isnan(value):
            return "-"  # not measured (a case that could not be computed)
        return (f"{value:{spec}}" if math.isfinite(value) else str(value)) + suffix

    table = Table(title="fxval results")
    table.add_column("case", no_wrap=True)
    for col in ("ssim", "relmse", "flip", "noise relmse", "skill", "GPU ms", "ref s", "result"):
        table.add_column(col)
    for c in result.cases:
        m, n, t = c.metrics or {}, c.noise_floor or {}, c.timings or {}
        verdict = _verdict(c, escape)
        table.add_row(
            escape(c.case_id), number(m.get("ssim"), ".4f"), number(m.get("relmse"), ".3g"),
            number(m.get("flip"), ".4f"), number(n.get("relmse"), ".3g"), _skill_text(c, escape),
            number((t.get("realtime_ms") or {}).get("total"), ".1f", " (cached)" if t.get("realtime_cached") else ""),
            number(t.get("reference_s"), ".1f", " (cached)" if t.get("reference_cached") else ""),
            verdict,
        )
    console.print(table)
    # "GPU ms" above are each variant's own passes; what cases read from one render is its own line.
    for entry in result.shared_passes():
        n = len(entry["cases"])
        console.print(f"shared: {escape(entry['product'])} of {escape(entry['scene'])} "
                      f"{number(entry['ms'].get('total'), '.1f')} GPU ms, read by {n} case{'' if n == 1 else 's'} "
                      "(in none of their GPU ms)", soft_wrap=True)
    for c in result.cases:
        if c.status == "error":
            console.print(f"[bold red]error[/bold red]: {escape(c.case_id)} could not be computed: "
                          f"{escape(c.error or 'unknown')}", soft_wrap=True)
        elif c.status == "unjudged":
            console.print(f"[bold yellow]unjudged[/bold yellow]: no bounds apply to {escape(c.case_id)}: add "
                          "thresholds or approve a baseline (fxval approve --metrics)", soft_wrap=True)
        if c.approval_note:
            console.print(f"[yellow]approval not applied[/yellow]: {escape(c.case_id)}: {escape(c.approval_note)}",
                          soft_wrap=True)
        if no_better(c.skill_grade):
            console.print(f"[bold magenta]no better than doing nothing[/bold magenta]: {escape(c.case_id)}: "
                          f"{escape(describe(c.skill_grade, c.origin))}", soft_wrap=True)
        for check in c.checks:
            if check.outcome == "improved":
                console.print(f"[cyan]improved[/cyan]: {escape(c.case_id)}: {escape(check.line())}; re-approve "
                              f"with: {escape(_reapprove_command(c))}", soft_wrap=True)
    counts = {s: sum(1 for c in result.cases if c.status == s) for s in ("pass", "fail", "unjudged", "error")}
    found = answers(result.cases)
    for line in found.lines():
        console.print(escape(line), soft_wrap=True)
    console.print(f"{counts['pass']} of {len(result.cases)} cases hold every bound, {counts['fail']} failed one, "
                  f"{counts['unjudged']} unjudged, {counts['error']} could not be computed", soft_wrap=True)


def _skill_text(c, escape) -> str:
    """The summary's skill cell: the median skill of the case's metrics and its grade (fxval.skill)."""
    value = headline(c.skill)
    if c.skill_grade == "identity":
        return "0 (identity)"
    if value != value:  # NaN: no metric's skill measured
        return "not measurable"
    return escape(f"{value:.3f} ({c.skill_grade})")


def _verdict(c, escape) -> str:
    if c.status == "error":
        return f"[bold red]ERROR[/bold red]: {escape(c.error or 'could not be computed')}"
    if c.status == "unjudged":
        return "[bold yellow]UNJUDGED[/bold yellow]: no bounds apply"
    if c.passed:
        return "[green]pass[/green]"
    return "[red]FAIL[/red]: " + escape("; ".join(c.failures))


def _reapprove_command(case) -> str:
    """The command that approves this case's current metrics as its baseline."""
    import shlex

    w, h = case.resolution
    words = shlex.split(case.command or "")
    scene = words[words.index("--scene") + 1] if "--scene" in words[:-1] else str(case.scene)
    return shlex.join(["fxval", "approve", "--metrics", case.effect, case.variant, "--scene", scene,
                       "--mode", case.mode, "--res", f"{w}x{h}", "--quality", case.quality,
                       *[a for k, v in sorted((case.params or {}).items()) if k in case.overrides
                         for a in ("--param", f"{k}={v:g}")]])


def cmd_sweep(args) -> int:
    from rich.console import Console

    from fxval.cache import RenderCache
    from fxval.config import load_project, register_project_variants
    import shlex

    from fxval.run import command_line, parse_resolution, run
    from fxval.sweep import grid_specs, parse_grid

    project = load_project(Path.cwd())
    register_project_variants(project)
    grid = parse_grid(args.param)
    specs = grid_specs(args.effect, args.variant, grid, scene=args.scene, resolution=parse_resolution(args.res),
                       quality=args.quality, mode=args.mode)
    _check_best_options(args)
    thresholds = _threshold_options(args)
    _junit_target(args)
    check_out_before_cache(args.out, args.cache or project.cache)
    cache = RenderCache(args.cache or project.cache, refresh=args.refresh)
    command = command_line() or shlex.join(
        ["fxval", "sweep", args.effect, "--variant", args.variant, *[a for p in args.param for a in ("--param", p)],
         *(["--mode", args.mode] if args.mode else []), *(["--best"] if args.best else [])])
    out = Path(args.out)
    from fxval.farm import engine_for

    engine = engine_for(cluster=args.cluster, workers=args.workers, jobs=args.jobs, metrics=args.farm_metrics,
                        realtime=args.farm_realtime, project=project, quiet=args.quiet)
    # One engine for every round of a --best search and the report's run: a farm's workers keep their scenes.
    judging = {"project": project, "threshold_options": thresholds, "approved": _approved(args, project),
               "engine": engine, "keep_engine": True}
    sweep = {"effect": args.effect, "variant": args.variant, "params": grid}
    try:
        if args.best:
            from fxval.errors import CaseError

            try:
                specs, sweep["best"] = _best_search(args, grid, cache, judging)
            except CaseError as err:  # nothing measurable: no best, and no report that would pretend one
                print(f"fxval: no best setting of {args.effect}/{args.variant}: {err}", file=sys.stderr)
                return EXIT_FAILED
        result = run(specs, out, cache=cache, quiet=args.quiet, command=command, exr=args.exr,
                     sweep=sweep, **judging)
    finally:
        engine.close()
    console = Console() if Console().is_terminal else Console(width=160)
    _print_summary(console, result)
    print(f"report: {(out / 'index.html').resolve()}")
    _write_junit(args, result)
    return _exit_status(result)


def _check_best_options(args) -> None:
    """``--best``/``--refine`` and the output folder, before the search renders anything."""
    from fxval.best import check_refine
    from fxval.outdir import check_replaceable

    if args.refine is not None and not args.best:
        raise InputError(f"--refine {args.refine}: only with --best (a plain sweep evaluates its grid as given)")
    if args.best:
        check_refine(1 if args.refine is None else args.refine)
        check_replaceable(Path(args.out).absolute(), option="--out")


def _best_search(args, grid: dict, cache, judging: dict) -> tuple[list, dict]:
    """``fxval sweep --best``: search the grid (:func:`fxval.best.search`, each round run without a report);
    returns the report's cases (the declared setting and the best one) and the search's summary."""
    from fxval.best import check_refine, search, settings_of
    from fxval.case import make_case
    from fxval.run import parse_resolution, run

    refine = check_refine(1 if args.refine is None else args.refine)
    resolution = parse_resolution(args.res)

    def evaluate(specs):
        return run(specs, None, cache=cache, quiet=args.quiet, **judging).cases

    found = search(args.effect, args.variant, grid, scene=args.scene, resolution=resolution, quality=args.quality,
                   mode=args.mode, refine=refine, evaluate=evaluate)
    summary = found.summary()
    chosen = ", ".join(f"{k}={v:g}" for k, v in found.best.params.items())
    print(f"best setting of {args.effect}/{args.variant} ({found.mode}, {len(found.points)} points): {chosen} "
          f"(relMSE {found.best.metrics['relmse']:.4g}, SSIM {found.best.metrics['ssim']:.4f}; declared setting "
          f"relMSE {found.declared.metrics.get('relmse', float('nan')):.4g})")
    specs = [make_case(args.effect, args.variant, args.scene, mode=found.mode, resolution=resolution,
                       quality=args.quality, params=overrides or None) for overrides in settings_of(summary)]
    return specs, summary


def cmd_info(args) -> int:
    from fxval.gl import renderer_info
    from fxval.mitsuba_env import active_choice

    for k, v in renderer_info().items():
        print(f"{k}: {v}")
    choice = active_choice()
    print(f"mitsuba_variant: {choice.variant}")
    if choice.libllvm:
        print(f"libllvm: {choice.libllvm}")
    print("why:")
    for reason in choice.reasons:
        print(f"  - {reason}")
    return 0


def cmd_scenes(args) -> int:
    from fxval.scene import load_scene, scene_names

    for name in scene_names():
        scene = load_scene(name)
        print(f"{name}: {scene.description} ({len(scene.meshes)} meshes, {len(scene.lights)} spotlights)")
    return 0


def _skill_lines(run: dict | None, eff, variant) -> list[str]:
    """The skill of ``variant`` on ``eff``'s default scene in each mode that ``run`` (a results.json) holds."""
    from fxval.diff import shown

    lines = []
    for case in (run or {}).get("cases", []):
        if (case["effect"], case["variant"], case["scene"], case["overrides"]) != (eff.name, variant.name,
                                                                                 eff.default_scene, ""):
            continue
        grade = case.get("skill_grade") or "not_measurable"
        value = headline(case.get("skill"))
        number = f"{value:.3f} " if value == value else ""
        w, h = case["resolution"]
        flag = " [no better than doing nothing]" if no_better(grade) else ""
        lines.append(f"    skill on {shown(case['scene'])} ({shown(case['mode'])}, {w}x{h}): {number}({grade}: "
                     f"{describe(grade, variant.origin)}){flag}")
    return lines


def cmd_effects(args) -> int:
    from fxval.diff import load_run
    from fxval.effects import effects
    from fxval.references import product

    run = load_run(args.results) if getattr(args, "results", None) else None
    for name, eff in sorted(effects().items()):
        print(f"{name}: {eff.summary} (default scene: {eff.default_scene}; reference: {eff.reference})")
        convention = product(eff.reference).convention
        if convention:
            print(f"  ground truth is a convention, not physics: {convention}")
        if eff.identity is None:
            print(f"  no identity variant (skill not measurable): {eff.no_identity or 'none declared'}")
        for vname, v in eff.variants.items():
            params = ", ".join(f"{p.name}={p.default}" for p in v.params)
            origin = f" (origin: {v.origin})" if v.origin else ""
            print(f"  {vname}: {v.summary}{origin}" + (f" [{params}]" if params else ""))
            for line in _skill_lines(run, eff, v):
                print(line)
            for quoted, reading in v.readings:
                print(f"    \"{quoted}\": {reading}")
    return 0


def cmd_compare(args) -> int:
    from fxval import compare_cli

    return compare_cli.run(args)


def cmd_approve(args) -> int:
    from fxval import baselines
    from fxval.config import load_project, register_project_variants

    project = load_project(Path.cwd())
    register_project_variants(project)
    if args.metrics:
        return _approve_metrics(args, project)
    if not args.effect or not args.variant:
        raise InputError("fxval approve: EFFECT and VARIANT are required (or --metrics to approve the metrics "
                         "of every case of a run)")
    return baselines.run_approve(args)


def _approve_metrics(args, project) -> int:
    """``fxval approve --metrics [EFFECT [VARIANT]]``: run the cases, record their metrics as approved."""
    from fxval.approved import ApprovedFile, folder_for
    from fxval.baselines import parse_params
    from fxval.cache import RenderCache, local_cache_root
    from fxval.case import make_case, parse_resolution
    from fxval.effects import effect, effects
    from fxval.outdir import check_baselines_folder
    from fxval.run import run
    from fxval.scene import load_scene
    from fxval.scene.geometry import build_geometry

    approved = ApprovedFile(folder_for(args.baselines, project))
    check_baselines_folder(approved.folder, option="--baselines",
                           cache_root=local_cache_root(args.cache or project.cache))
    approved.check_writable()  # before rendering: the approvals must have somewhere to go
    resolution, params = parse_resolution(args.res), parse_params(args.param)
    specs = []
    for name in [args.effect] if args.effect else sorted(effects()):
        eff = effect(name)
        for v in [args.variant] if args.variant else list(eff.variants):
            for m in [args.mode] if args.mode else list(eff.modes):
                specs.append(make_case(name, v, args.scene, mode=m, resolution=resolution, quality=args.quality,
                                       params=params or None))
    cache = RenderCache(args.cache or project.cache)
    result = run(specs, None, cache=cache, quiet=args.quiet, project=None)
    failed = 0
    for spec, case in zip(specs, result.cases):
        if case.status == "error":
            print(f"fxval: not approved: {case.case_id} could not be computed: {case.error}", file=sys.stderr)
            failed += 1
            continue
        geometry = build_geometry(load_scene(spec.scene))
        print(f"approved {approved.record(spec, geometry, case)}")
    print(approved.save())
    return EXIT_FAILED if failed else 0


COMMANDS = {"run": cmd_run, "info": cmd_info, "scenes": cmd_scenes, "effects": cmd_effects,
            "compare": cmd_compare, "approve": cmd_approve, "sweep": cmd_sweep,
            "diff": lambda args: __import__("fxval.diff", fromlist=["cmd_diff"]).cmd_diff(args),
            "scene": lambda args: __import__("fxval.scene_info", fromlist=["cmd_scene"]).cmd_scene(args)}


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    watch = SignalWatch()  # a signal takes effect within seconds, even inside a long call into C
    try:
        with watch:
            status = COMMANDS[args.command](args)
            sys.stdout.flush()  # a closed pipe is met here, in the handler below, rather than at exit
            return status
    except InputError as err:
        if args.debug:
            raise
        print(f"fxval: error: {one_line(str(err))}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        watch.say_interrupted()
        return EXIT_INTERRUPTED
    except Terminated:
        watch.say_interrupted()
        return EXIT_TERMINATED
    except BrokenPipeError:  # the reader of stdout went away (`fxval effects | head`): not an error of fxval's
        # Python flushes stdout at exit: point it at /dev/null so that the flush cannot raise again.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return EXIT_BROKEN_PIPE
    except OSError as err:
        problem = path_name_problem(err)  # a path the user gave whose name the file system refuses
        if problem is None or args.debug:
            raise
        print(f"fxval: error: {problem}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except MemoryError:
        if args.debug:
            raise
        # Every input is bounded by a documented limit (README: input limits); what is within them can still
        # exceed this machine's memory, and that is one line that says which limits to lower.
        print("fxval: error: out of memory: lower the resolution, or FXVAL_MAX_PIXELS, FXVAL_MAX_TEXTURE_PIXELS or "
              "FXVAL_MAX_TRIANGLES so that inputs this large are refused before they are read", file=sys.stderr)
        return EXIT_FAILED


if __name__ == "__main__":
    sys.exit(main())
