"""fxval's pytest plugin (entry point ``pytest11``): validation cases as fixtures, with thresholds.

In a test::

    @pytest.mark.fxval(max_relmse=2e-4)          # highest precedence, this test only
    def test_my_phong(fxval_case):
        result = fxval_case("shading", "my_phong", resolution=(320, 180))
        fxval.testing.assert_passes(result)

Options, each on the command line and in ini (``[tool.pytest.ini_options]`` or pytest.ini):

=====================  =====================  ====================================================
command line           ini                    meaning
=====================  =====================  ====================================================
--fxval-report DIR     fxval_report           write the session's index.html and results.json (the effects'
                                              plots, fur's shell-count sweep, are made only for a report)
--fxval-exr            fxval_exr              float32 EXRs and PNGs of both sides, the FLIP map's EXR
--fxval-quality Q      fxval_quality          reference quality, draft (default) or final
--fxval-refresh        fxval_refresh          render references again (ignore the cache)
--fxval-cache DIR      fxval_cache            render cache folder, or a store URL (s3://bucket/prefix)
--fxval-cluster ADDR   fxval_cluster          render references on the Dask scheduler at ADDR (fxval.farm)
--fxval-workers N      fxval_workers          render references on N local Dask worker processes
--fxval-jobs N         fxval_jobs             references and metrics on N worker processes (fxval.pool;
                                              default 1: all in the test's process)
--fxval-farm-metrics   fxval_farm_metrics     with a cluster or workers, metrics on the farm too
--fxval-farm-realtime  fxval_farm_realtime    with a cluster or workers, realtime frames on the farm too
--fxval-threshold T    fxval_thresholds       EFFECT/VARIANT[/SCENE]:NAME=BOUND (repeatable / lines)
--fxval-baselines DIR  fxval_baselines        folder of approved realtime baselines
--fxval-approve        fxval_approve          approve realtime outputs (fxval_baseline) and the metrics of
                                              cases (fxval_case, into BASELINES/approved-metrics.json)
=====================  =====================  ====================================================

Thresholds: effect default < project file ([tool.fxval]) < command line < marker.

The header of the session names the GL renderer, the Mitsuba variant and libLLVM, and the render cache.
A test that approved something (``--fxval-approve``) and did not fail is reported as skipped, with the
reason "approved": it checked nothing. Each case a test ran is also in the test's ``user_properties``
(what ``record_property`` records, so pytest's ``--junitxml`` holds them as the testcase's properties):
``fxval.case``, ``fxval.status``, one ``fxval.failure`` per failing bound (metric, value, op, bound, noise
floor), ``fxval.error``, ``fxval.approval_note`` (why an approval of the case did not apply: what changed
of the scene it reads) and ``fxval.report``.

With pytest-xdist (``pytest -n N --fxval-report DIR``) there is still one report: the controller stages
the folder and each worker writes its cases' files into it (under names that start with the worker's id,
so two workers never write one file), then sends its cases (and its approvals) to the controller, which
writes results.json and index.html of them all and lands the folder (cases sorted by test id). The
workers share the render cache, whose per-key claim (:meth:`fxval.cache.RenderCache.claim`) has one
worker render a reference while another that needs it waits and reads it.
"""

from __future__ import annotations

import dataclasses
import json
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import pytest

OPTIONS = {
    # dest: (flag, ini type, help)
    "fxval_report": ("--fxval-report", "string", "write the session's report (index.html, results.json) to DIR"),
    "fxval_exr": ("--fxval-exr", "bool", "also write the obtained images as float32 EXRs (the FLIP map's too) and display PNGs"),
    "fxval_quality": ("--fxval-quality", "string", "reference quality: draft (default) or final"),
    "fxval_refresh": ("--fxval-refresh", "bool", "render references again instead of using the cache"),
    "fxval_cache": ("--fxval-cache", "string", "render cache folder, or a store URL (s3://bucket/prefix)"),
    "fxval_cluster": ("--fxval-cluster", "string", "render references on the Dask scheduler at ADDRESS"),
    "fxval_workers": ("--fxval-workers", "string", "render references on N local Dask worker processes"),
    "fxval_jobs": ("--fxval-jobs", "string", "render references and compute metrics on N worker processes "
                   "(default 1: all in the test's process)"),
    "fxval_farm_metrics": ("--fxval-farm-metrics", "bool", "with --fxval-cluster or --fxval-workers: the "
                           "farm's workers compute the metrics too"),
    "fxval_farm_realtime": ("--fxval-farm-realtime", "bool", "with --fxval-cluster or --fxval-workers: the "
                            "farm's workers render the realtime frames too"),
    "fxval_thresholds": ("--fxval-threshold", "linelist", "EFFECT/VARIANT[/SCENE]:NAME=BOUND, repeatable"),
    "fxval_baselines": ("--fxval-baselines", "string", "folder of approved realtime baselines"),
    "fxval_approve": ("--fxval-approve", "bool", "approve realtime outputs as baselines instead of checking"),
}

STASH = pytest.StashKey["FxvalSession"]()
APPROVED = pytest.StashKey[int]()  # on a test item: how many cases or baselines it approved


def pytest_addoption(parser):
    group = parser.getgroup("fxval", "fxval: rendering effects against ground truth")
    for dest, (flag, kind, help_text) in OPTIONS.items():
        if kind == "bool":
            group.addoption(flag, dest=dest, action="store_true", default=None, help=help_text)
        elif kind == "linelist":
            group.addoption(flag, dest=dest, action="append", default=None, help=help_text)
        else:
            group.addoption(flag, dest=dest, default=None, help=help_text)
        parser.addini(dest, help=help_text, type=kind, default=[] if kind == "linelist" else None)


def option(config, dest: str):
    """The command line's value when given, else the ini file's."""
    value = config.getoption(dest)
    if value is not None:
        return value
    return config.getini(dest)


@dataclass
class FxvalSession:
    config: object
    staging: Path | None = None
    cases: list = field(default_factory=list)
    _runner: object = None
    _project: object = None
    registered: list = field(default_factory=list)  # (effect, variant) the project added
    _output: object = None  # the --fxval-report OutputFolder
    _approved: object = None  # the approved baselines of metrics (fxval.approved.ApprovedFile)
    approvals: int = 0  # cases approved with --fxval-approve, written at the end of the session
    interrupted: bool = False  # Ctrl-C: the staged report is removed, not landed half-done
    tests: list = field(default_factory=list)  # the test id of each of ``cases``
    approved_keys: list = field(default_factory=list)  # keys of the approvals of this session
    merged_stages: dict = field(default_factory=dict)  # the stage times of xdist workers (on the controller)

    @property
    def worker(self) -> str | None:
        """This process's xdist worker id ('gw0', ...), or None outside a worker."""
        workerinput = getattr(self.config, "workerinput", None)
        return workerinput.get("workerid") if workerinput is not None else None

    @property
    def project(self):
        if self._project is None:
            from fxval.config import load_project, register_project_variants

            self._project = load_project(Path(str(self.config.rootpath)))
            self.registered = register_project_variants(self._project)
        return self._project

    @property
    def quality(self) -> str:
        q = option(self.config, "fxval_quality") or "draft"
        if q not in ("draft", "final"):
            raise pytest.UsageError(f"--fxval-quality / fxval_quality: '{q}' is not draft or final")
        return q

    @property
    def runner(self):
        if self._runner is None:
            from fxval.cache import RenderCache
            from fxval.farm import engine_for
            from fxval.run import Runner

            cache_dir = option(self.config, "fxval_cache")
            cache_dir = cache_dir or self.project.cache  # a folder or a store URL (fxval.store)
            kind = _worker_runner(self.worker) if self.worker else Runner
            self._runner = kind(cache=RenderCache(cache_dir, refresh=bool(option(self.config, "fxval_refresh"))),
                                exr=bool(option(self.config, "fxval_exr")),
                                plots=bool(option(self.config, "fxval_report")))  # plots are for a report
            self._runner.engine = engine_for(cluster=option(self.config, "fxval_cluster"),
                                             workers=option(self.config, "fxval_workers"),
                                             jobs=option(self.config, "fxval_jobs"),
                                             metrics=bool(option(self.config, "fxval_farm_metrics")),
                                             realtime=bool(option(self.config, "fxval_farm_realtime")),
                                             project=self.project)
        return self._runner

    def approved(self):
        """The approved baselines of metrics (:mod:`fxval.approved`) of ``--fxval-baselines``, else
        ``[tool.fxval] baselines``, else ``baselines`` beside the project's root."""
        if self._approved is None:
            from fxval.approved import ApprovedFile, folder_for

            folder = folder_for(option(self.config, "fxval_baselines"), self.project)
            if not option(self.config, "fxval_baselines") and self.project.baselines is None:
                folder = Path(str(self.config.rootpath)) / folder
            self._approved = ApprovedFile(folder, option="--fxval-baselines")
        return self._approved

    def approve(self, spec, geometry, result):
        """``--fxval-approve``: record ``result``'s metrics as the case's baseline (written when the session
        ends), and judge it by them."""
        import dataclasses

        from fxval.judge import judge

        approved = self.approved()
        self.approved_keys.append(approved.record(spec, geometry, result))
        self.approvals += 1
        bounds = [b for b in result.bounds if b.source != "approved file"]
        bounds = {b.name: b for b in bounds}
        bounds.update({b.name: b for b in approved.bounds(spec, geometry)})
        bounds = list(bounds.values())
        verdict = judge(result.metrics, result.figures, result.noise_floor, bounds,
                        not_measurable=result.not_measurable, skill=result.skill, skill_reason=result.skill_reason)
        return dataclasses.replace(result, thresholds={b.name: b.value for b in bounds}, bounds=bounds,
                                   status="unjudged" if verdict.status == "unjudged" else None,
                                   passed=verdict.status == "pass", failures=[c.line() for c in verdict.failures])

    def output_folder(self):
        """The ``--fxval-report`` folder (checked: fxval replaces only a folder it made), or None."""
        if self._output is None:
            report = option(self.config, "fxval_report")
            if report:
                from fxval.errors import InputError, path_name_problem
                from fxval.outdir import OutputFolder

                try:
                    self._output = OutputFolder(Path(report), option="--fxval-report")
                except InputError as err:
                    raise pytest.UsageError(f"fxval: {err}") from None
                except OSError as err:  # a name the file system refuses (too long, a loop of links)
                    if path_name_problem(err) is None:
                        raise
                    raise pytest.UsageError(f"fxval: --fxval-report {path_name_problem(err)}") from None
        return self._output

    def output_dir(self) -> Path:
        if self.staging is None:
            output = self.output_folder()
            shared = getattr(self.config, "workerinput", {}).get("fxval_staging")
            if shared:  # an xdist worker writes into the controller's staging folder
                self.staging = Path(shared)
            else:
                self.staging = output.stage() if output is not None else self._scratch()
        return self.staging

    def _scratch(self) -> Path:
        """Where a session without ``--fxval-report`` writes the error maps its failure messages point at:
        pytest's own temporary folder (``--basetemp``), which pytest prunes to its last few sessions."""
        factory = getattr(self.config, "_tmp_path_factory", None)  # pytest's tmpdir plugin sets it at configure
        if factory is not None:
            return factory.mktemp("fxval", numbered=True)
        return Path(tempfile.mkdtemp(prefix="fxval-pytest-"))

    def worker_part(self) -> str:
        """What an xdist worker sends the controller: its cases (as results.json holds them), the realtime
        products they read (results.json's "shared_passes"), their tests, its stage times and its approvals,
        as JSON."""
        from fxval.results import RunResult

        doc = RunResult(environment={}, cases=self.cases).to_json()
        approved = self.approved().cases if self.approved_keys else {}
        return json.dumps({"cases": doc["cases"], "shared_passes": doc["shared_passes"], "tests": self.tests,
                           "stages": dict(self._runner.stages if self._runner else {}),
                           "approved": {k: approved[k] for k in self.approved_keys}})

    def merge(self, part: str) -> None:
        """Take in an xdist worker's :meth:`worker_part` (on the controller)."""
        doc = json.loads(part)
        products = {e["key"]: {k: v for k, v in e.items() if k not in ("key", "cases")}
                    for e in doc.get("shared_passes", [])}
        for case_doc in doc["cases"]:
            case = _case_from_json(case_doc)
            case.shared_passes = {key: products[key] for key in (case.timings or {}).get("shared", [])
                                  if key in products}
            self.cases.append(case)
        self.tests += doc["tests"]
        for stage, seconds in doc["stages"].items():
            self.merged_stages[stage] = self.merged_stages.get(stage, 0.0) + seconds
        if doc["approved"]:
            self.approved().cases.update(doc["approved"])
            self.approvals += len(doc["approved"])

    def finish(self) -> Path | None:
        output = self.output_folder()
        if output is None or self.staging is None or self.worker:
            return None
        if not self.cases or self.interrupted:
            output.discard()
            return None
        from fxval.report import write_report
        from fxval.results import RunResult, write_results
        from fxval.run import environment

        stages = dict(self.merged_stages)
        for stage, seconds in (self._runner.stages if self._runner else {}).items():
            stages[stage] = stages.get(stage, 0.0) + seconds
        cases = self.cases
        if self.merged_stages:  # from xdist workers, in the order they finished: by test id instead
            cases = [self.cases[i] for i in sorted(range(len(self.cases)), key=lambda i: self.tests[i])]
        try:
            result = RunResult(environment=environment(), cases=cases, command="pytest (fxval plugin)",
                               stages_s=stages)
            write_results(self.staging / "results.json", result)
            write_report(self.staging, result)
            target = output.land()
        finally:
            output.discard()
        self.staging = None
        return target


def pytest_configure(config):
    config.addinivalue_line(
        "markers", "fxval(**bounds): fxval thresholds for this test (max_relmse=..., min_ssim=...); "
        "they override the effect's defaults, the project file and --fxval-threshold")
    config.stash[STASH] = FxvalSession(config)
    if config.pluginmanager.hasplugin("xdist"):
        config.pluginmanager.register(XdistMerge(config.stash[STASH]), "fxval-xdist")


def _case_from_json(doc: dict):
    """A :class:`fxval.results.CaseResult` from its results.json form (an xdist worker's case)."""
    from fxval.results import CaseResult

    names = {f.name for f in dataclasses.fields(CaseResult)}
    case = CaseResult(**{k: v for k, v in doc.items() if k in names})
    case.resolution = tuple(case.resolution)
    return case


def _worker_runner(worker: str):
    """A :class:`fxval.run.Runner` whose file names start with ``worker``: each runner keeps its names
    unique only among its own cases, and xdist workers write into one folder."""
    from fxval.run import Runner

    @dataclass
    class WorkerRunner(Runner):
        def _file_name(self, kind: str, readable: str, identity) -> str:
            return super()._file_name(kind, f"{worker}-{readable}", identity)

    return WorkerRunner


class XdistMerge:
    """The controller's side of a pytest-xdist session: one staging folder for every worker, and their
    cases merged into one report (see the module docstring)."""

    def __init__(self, session: FxvalSession):
        self.session = session

    @pytest.hookimpl(optionalhook=True)
    def pytest_configure_node(self, node):
        if self.session.output_folder() is not None:
            node.workerinput["fxval_staging"] = str(self.session.output_dir())

    @pytest.hookimpl(optionalhook=True)
    def pytest_testnodedown(self, node, error):
        part = getattr(node, "workeroutput", {}).get("fxval")
        if part:
            self.session.merge(part)


def pytest_report_header(config):
    """The GL renderer, the Mitsuba variant and libLLVM, and the render cache (on the controller only)."""
    if hasattr(config, "workerinput"):
        return None
    from fxval.errors import one_line

    lines = []
    try:
        from fxval.gl import renderer_info

        lines.append(f"fxval: GL renderer {renderer_info()['gl_renderer']}")
    except Exception as err:  # noqa: BLE001 - the header never stops a session; the first case says why
        lines.append(f"fxval: GL renderer unavailable ({one_line(str(err))})")
    try:
        from fxval.mitsuba_env import choose

        choice = choose()  # the cached probe: Mitsuba itself is not imported for the header
        lines.append(f"fxval: Mitsuba variant {choice.variant}, libLLVM {choice.libllvm or 'not used'}")
    except Exception as err:  # noqa: BLE001
        lines.append(f"fxval: Mitsuba unavailable ({one_line(str(err))})")
    lines.append(f"fxval: render cache {_cache_location(config)}")
    return lines


def _cache_location(config) -> str:
    from fxval.cache import default_cache_dir

    given = option(config, "fxval_cache")
    if given:
        return str(given)
    try:
        project_cache = config.stash[STASH].project.cache
    except Exception:  # noqa: BLE001 - a bad [tool.fxval] is reported by pytest_sessionstart
        project_cache = None
    return str(project_cache or default_cache_dir())


@pytest.hookimpl(wrapper=True)
def pytest_runtest_makereport(item, call):
    """A test that approved something and did not fail is skipped ("approved"): it judged nothing."""
    report = yield
    if call.when == "call" and report.passed and item.stash.get(APPROVED, 0):
        report.outcome = "skipped"
        report.longrepr = (str(item.path), (item.location[1] or 0) + 1, "approved")
    return report


def pytest_sessionstart(session):
    """Read the project's [tool.fxval] now: a bad configuration is one usage error, not N test errors."""
    from fxval.errors import InputError, path_name_problem

    fx = session.config.stash.get(STASH, None)
    if fx is None:
        return
    try:
        fx.output_folder()  # a --fxval-report folder that fxval may not replace is refused before any test runs
        fx.project
        from fxval.config import check_threshold_options

        check_threshold_options(option(session.config, "fxval_thresholds") or [])
        cache = option(session.config, "fxval_cache")
        if cache:  # a cache that cannot be written is found before any test, not at its first render
            from fxval.outdir import check_writable_folder
            from fxval.store import is_url

            if not is_url(cache):
                check_writable_folder(Path(cache), option="--fxval-cache")
        if option(session.config, "fxval_approve"):  # the approvals must have somewhere to go
            from fxval.cache import local_cache_root
            from fxval.outdir import check_baselines_folder

            report = option(session.config, "fxval_report")
            check_baselines_folder(fx.approved().folder, option="--fxval-baselines",
                                   cache_root=local_cache_root(cache or fx.project.cache),
                                   output_folders=[("--fxval-report", Path(report) if report else None)])
            fx.approved().check_writable()
    except InputError as err:
        raise pytest.UsageError(f"fxval: {err}") from None
    except OSError as err:  # a path option whose name the file system refuses (too long, a loop of links)
        if path_name_problem(err) is None:
            raise
        raise pytest.UsageError(f"fxval: {path_name_problem(err)}") from None


def pytest_sessionfinish(session, exitstatus):
    fx = session.config.stash.get(STASH, None)
    if fx is not None:
        fx.interrupted = exitstatus == pytest.ExitCode.INTERRUPTED
        if fx.worker and (fx.cases or fx.approved_keys):
            session.config.workeroutput["fxval"] = fx.worker_part()


def pytest_unconfigure(config):
    session = config.stash.get(STASH, None)
    if session is not None:
        if session.registered:
            from fxval.effects import unregister_variant

            for effect_name, name in session.registered:
                unregister_variant(effect_name, name)
        if session.approvals and not session.interrupted and not session.worker:  # workers: the controller saves
            path = session.approved().save()
            print(f"\nfxval: approved the metrics of {session.approvals} case(s) in {path}")
        target = session.finish()
        if session._runner is not None:
            session._runner.release()  # the GL objects of the session's cases
        if target is not None:
            config.stash[STASH] = None
            print(f"\nfxval report: {target / 'index.html'}")
        elif session.staging is not None and not option(config, "fxval_report"):
            pass  # a temporary folder of error maps the failure messages point at: kept for reading


def _marker_bounds(request) -> dict:
    bounds: dict = {}
    for mark in reversed(list(request.node.iter_markers("fxval"))):  # closest marker wins
        if mark.args:
            raise pytest.UsageError("@pytest.mark.fxval takes keyword bounds only, e.g. max_relmse=1e-4")
        bounds.update(mark.kwargs)
    return bounds


@pytest.fixture(scope="session")
def fxval_session(request) -> FxvalSession:
    return request.config.stash[STASH]


@pytest.fixture
def fxval_thresholds(request, fxval_session):
    """``fxval_thresholds(effect, variant, scene, *, mode, resolution)``: the bounds that apply to this test
    (``scene`` by name), as ``{name: bound}``; approved baselines of metrics are not included."""
    from fxval.config import resolve_thresholds

    def resolve(effect_name: str, variant: str, scene: str, *, mode: str = "end_to_end",
                resolution: tuple[int, int] = (320, 180)) -> dict[str, float]:
        return resolve_thresholds(
            effect_name, variant, scene, project=fxval_session.project,
            command_line=option(request.config, "fxval_thresholds") or [], marker=_marker_bounds(request),
            mode=mode, resolution=tuple(resolution))

    return resolve


@pytest.fixture
def fxval_case(request, fxval_session):
    """``fxval_case(effect, variant, scene=None, *, mode, resolution, quality, params)`` -> CaseResult.

    Renders (or takes from the cache) the reference and the realtime output, compares them and judges
    the result against the bounds of this test (effect default < approved baseline < project file <
    command line < marker). The case is checked by :func:`fxval.case.make_case`, as for ``fxval run``: a
    bad value (a mode the effect lacks, an unknown quality) fails the test with one line naming it. The
    result is the one ``fxval run`` writes, and it goes into the session's report (``--fxval-report``).
    With ``--fxval-approve``, its metrics are approved as the case's baseline instead (written at the end
    of the session) and it is judged by them.
    """
    from fxval.errors import InputError

    def run(effect_name: str, variant: str, scene: str | None = None, *, mode: str = "end_to_end",
            resolution: tuple[int, int] = (320, 180), quality: str | None = None, params: dict | None = None):
        try:
            return _run_case(request, fxval_session, effect_name, variant, scene, mode=mode,
                             resolution=resolution, quality=quality, params=params)
        except InputError as err:
            pytest.fail(f"fxval: {err}", pytrace=False)

    return run


def _run_case(request, session, effect_name, variant, scene, *, mode, resolution, quality, params):
    from fxval.case import make_case
    from fxval.config import resolve_bounds
    from fxval.run import Progress

    session.project  # registers the project's variants before the effect is looked up
    spec = make_case(effect_name, variant, scene, mode=mode, resolution=tuple(resolution),
                     quality=quality or session.quality, params=params)
    runner = session.runner
    runner.check([spec])
    geometry = runner.geometry(spec.scene)
    bounds = resolve_bounds(spec, geometry.scene.name, project=session.project,
                            command_line=option(request.config, "fxval_thresholds") or [],
                            marker=_marker_bounds(request), approved=session.approved(),
                            geometry=geometry)
    approval_note = session.approved().note(spec, geometry)
    with Progress(quiet=True) as progress:
        result = runner.run_case(spec, session.output_dir(), progress, bounds=bounds)
    result.approval_note = approval_note
    if option(request.config, "fxval_approve") and result.status != "error":
        result = session.approve(spec, geometry, result)
        _approved_by(request)
    report = option(request.config, "fxval_report")
    result.root = str(Path(report).resolve() if report else session.output_dir())
    session.cases.append(result)
    session.tests.append(request.node.nodeid)
    _record_properties(request, result, report)
    return result


def _approved_by(request) -> None:
    request.node.stash[APPROVED] = request.node.stash.get(APPROVED, 0) + 1


def _record_properties(request, result, report: str | None) -> None:
    """The case in the test's ``user_properties`` (as ``record_property`` would; see the module docstring)."""
    from fxval.diff import case_key
    from fxval.junit import check_details

    properties = request.node.user_properties
    properties += [("fxval.case", case_key(result)), ("fxval.status", result.status)]
    properties += [("fxval.failure", f"{c.line()} ({check_details(c)})") for c in result.checks if c.outcome == "fail"]
    if result.error:
        properties.append(("fxval.error", result.error))
    if result.approval_note:
        properties.append(("fxval.approval_note", result.approval_note))
    if report:
        properties.append(("fxval.report", str(Path(report).resolve() / "index.html")))


@pytest.fixture
def fxval_baseline(request, fxval_session):
    """``fxval_baseline(effect, variant, scene=None, *, resolution, params, max_relmse)``.

    With ``--fxval-approve`` it approves the realtime output as the baseline; otherwise it checks the
    output against the approved baseline and fails when it drifted beyond ``max_relmse``. A baseline
    approved on another GL renderer is an error, never compared.
    """
    from fxval import baselines
    from fxval.effects import effect
    from fxval.errors import InputError

    def run(effect_name: str, variant: str, scene: str | None = None, *, resolution=(320, 180),
            params: dict | None = None, max_relmse: float = 1e-4):
        folder = option(request.config, "fxval_baselines") or fxval_session.project.baselines
        if not folder:
            raise pytest.UsageError("baselines need a folder: --fxval-baselines DIR, ini fxval_baselines, "
                                    "or baselines = \"DIR\" in [tool.fxval]")
        folder = Path(folder)
        fxval_session.project
        scene = scene or effect(effect_name).default_scene
        try:
            if option(request.config, "fxval_approve"):
                _approved_by(request)
                return baselines.approve(folder, effect_name, variant, scene, tuple(resolution), params=params)
            check = baselines.check(folder, effect_name, variant, scene, tuple(resolution), params=params,
                                    max_relmse=max_relmse, out_dir=fxval_session.output_dir() / "baselines")
        except InputError as err:  # no baseline, another renderer's baseline, other parameters
            pytest.fail(str(err), pytrace=False)
        if not check.passed:
            pytest.fail(check.message, pytrace=False)
        return check

    return run
