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
--fxval-report DIR     fxval_report           write the session's index.html and results.json
--fxval-exr            fxval_exr              also write float32 EXRs of both sides into the report
--fxval-quality Q      fxval_quality          reference quality, draft (default) or final
--fxval-refresh        fxval_refresh          render references again (ignore the cache)
--fxval-cache DIR      fxval_cache            render cache folder
--fxval-threshold T    fxval_thresholds       EFFECT/VARIANT[/SCENE]:NAME=BOUND (repeatable / lines)
--fxval-baselines DIR  fxval_baselines        folder of approved realtime baselines
--fxval-approve        fxval_approve          approve realtime outputs (fxval_baseline) and the metrics of
                                              cases (fxval_case, into BASELINES/approved-metrics.json)
=====================  =====================  ====================================================

Thresholds: effect default < project file ([tool.fxval]) < command line < marker.
"""

from __future__ import annotations

import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import pytest

OPTIONS = {
    # dest: (flag, ini type, help)
    "fxval_report": ("--fxval-report", "string", "write the session's report (index.html, results.json) to DIR"),
    "fxval_exr": ("--fxval-exr", "bool", "also write float32 EXRs of both sides of every case into the report"),
    "fxval_quality": ("--fxval-quality", "string", "reference quality: draft (default) or final"),
    "fxval_refresh": ("--fxval-refresh", "bool", "render references again instead of using the cache"),
    "fxval_cache": ("--fxval-cache", "string", "render cache folder"),
    "fxval_thresholds": ("--fxval-threshold", "linelist", "EFFECT/VARIANT[/SCENE]:NAME=BOUND, repeatable"),
    "fxval_baselines": ("--fxval-baselines", "string", "folder of approved realtime baselines"),
    "fxval_approve": ("--fxval-approve", "bool", "approve realtime outputs as baselines instead of checking"),
}

STASH = pytest.StashKey["FxvalSession"]()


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
            from fxval.run import Runner

            cache_dir = option(self.config, "fxval_cache")
            cache_dir = Path(cache_dir) if cache_dir else self.project.cache
            self._runner = Runner(cache=RenderCache(cache_dir, refresh=bool(option(self.config, "fxval_refresh"))),
                                  exr=bool(option(self.config, "fxval_exr")))
        return self._runner

    def approved(self):
        """The approved baselines of metrics (:mod:`fxval.approved`) of ``--fxval-baselines``, else
        ``[tool.fxval] baselines``, else ``baselines`` beside the project's root."""
        if self._approved is None:
            from fxval.approved import ApprovedFile, folder_for

            folder = folder_for(option(self.config, "fxval_baselines"), self.project)
            if not option(self.config, "fxval_baselines") and self.project.baselines is None:
                folder = Path(str(self.config.rootpath)) / folder
            self._approved = ApprovedFile(folder)
        return self._approved

    def approve(self, spec, geometry, result):
        """``--fxval-approve``: record ``result``'s metrics as the case's baseline (written when the session
        ends), and judge it by them."""
        import dataclasses

        from fxval.judge import judge

        approved = self.approved()
        approved.record(spec, geometry.scene.name, geometry.digest, result)
        self.approvals += 1
        bounds = [b for b in result.bounds if b.source != "approved file"]
        bounds = {b.name: b for b in bounds}
        bounds.update({b.name: b for b in approved.bounds(spec, geometry.digest, geometry.scene.name)})
        bounds = list(bounds.values())
        verdict = judge(result.metrics, result.figures, result.noise_floor, bounds,
                        not_measurable=result.not_measurable)
        return dataclasses.replace(result, thresholds={b.name: b.value for b in bounds}, bounds=bounds,
                                   status="unjudged" if verdict.status == "unjudged" else None,
                                   passed=verdict.status == "pass", failures=[c.line() for c in verdict.failures])

    def output_folder(self):
        """The ``--fxval-report`` folder (checked: fxval replaces only a folder it made), or None."""
        if self._output is None:
            report = option(self.config, "fxval_report")
            if report:
                from fxval.errors import InputError
                from fxval.outdir import OutputFolder

                try:
                    self._output = OutputFolder(Path(report), option="--fxval-report")
                except InputError as err:
                    raise pytest.UsageError(f"fxval: {err}") from None
        return self._output

    def output_dir(self) -> Path:
        if self.staging is None:
            output = self.output_folder()
            self.staging = output.stage() if output is not None else Path(tempfile.mkdtemp(prefix="fxval-pytest-"))
        return self.staging

    def finish(self) -> Path | None:
        output = self.output_folder()
        if output is None or self.staging is None:
            return None
        if not self.cases or self.interrupted:
            output.discard()
            return None
        from fxval.report import write_report
        from fxval.results import RunResult, write_results
        from fxval.run import environment

        try:
            result = RunResult(environment=environment(), cases=self.cases, command="pytest (fxval plugin)",
                               stages_s=dict(self.runner.stages))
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


def pytest_sessionstart(session):
    """Read the project's [tool.fxval] now: a bad configuration is one usage error, not N test errors."""
    from fxval.errors import InputError

    fx = session.config.stash.get(STASH, None)
    if fx is None:
        return
    fx.output_folder()  # a --fxval-report folder that fxval may not replace is refused before any test runs
    try:
        fx.project
        for text in option(session.config, "fxval_thresholds") or []:
            from fxval.config import parse_threshold_option

            parse_threshold_option(text)
    except InputError as err:
        raise pytest.UsageError(f"fxval: {err}") from None


def pytest_sessionfinish(session, exitstatus):
    fx = session.config.stash.get(STASH, None)
    if fx is not None:
        fx.interrupted = exitstatus == pytest.ExitCode.INTERRUPTED


def pytest_unconfigure(config):
    session = config.stash.get(STASH, None)
    if session is not None:
        if session.registered:
            from fxval.effects import unregister_variant

            for effect_name, name in session.registered:
                unregister_variant(effect_name, name)
        if session.approvals and not session.interrupted:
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
                            scene_digest=geometry.digest)
    with Progress(quiet=True) as progress:
        result = runner.run_case(spec, session.output_dir(), progress, bounds=bounds)
    if option(request.config, "fxval_approve") and result.status != "error":
        result = session.approve(spec, geometry, result)
    report = option(request.config, "fxval_report")
    result.root = str(Path(report).resolve() if report else session.output_dir())
    session.cases.append(result)
    return result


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
                return baselines.approve(folder, effect_name, variant, scene, tuple(resolution), params=params)
            check = baselines.check(folder, effect_name, variant, scene, tuple(resolution), params=params,
                                    max_relmse=max_relmse, out_dir=fxval_session.output_dir() / "baselines")
        except InputError as err:  # no baseline, another renderer's baseline, other parameters
            pytest.fail(str(err), pytrace=False)
        if not check.passed:
            pytest.fail(check.message, pytrace=False)
        return check

    return run
