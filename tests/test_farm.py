"""The reference farm (fxval.farm) on a real Dask LocalCluster of two worker processes.

A farm's render is the in-process render of the same seeds (the passes are added up in pass order with the
same arithmetic: identical to the last bit here), a worker killed mid-pass costs nothing but time, and a
scheduler that does not answer is one line and exit status 2 before anything renders.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from fxval.cache import RenderCache
from fxval.errors import InputError
from fxval.farm import DaskFarm, open_engine
from fxval.references import pass_plan, product, render_reference
from fxval.scene import load_scene
from fxval.scene.geometry import build_geometry

RES = (64, 36)


@pytest.fixture(scope="module")
def farm():
    engine = open_engine(workers=2)
    try:
        yield engine
    finally:
        engine.close()


@pytest.fixture(scope="module")
def atrium():
    return build_geometry(load_scene("atrium"))


def assert_same_render(farm_images: dict, local_images: dict) -> None:
    """Identical to the last bit, else within 1e-6 relative (the issue's rule), output by output."""
    assert set(farm_images) == set(local_images)
    for name, local in local_images.items():
        got = farm_images[name]
        assert got.dtype == local.dtype and got.shape == local.shape, name
        if not np.array_equal(got, local):
            scale = np.maximum(np.abs(local), 1e-30)
            assert float(np.max(np.abs(got - local) / scale)) <= 1e-6, name


def test_a_farm_render_equals_the_local_one(farm, atrium, tmp_path):
    """AO (pinhole AOVs once per reference, whichever worker renders which pass) and thin lens."""
    assert isinstance(farm, DaskFarm) and len(farm.probes) == 2
    for name, spp, seed in (("ao", 128, 0), ("thinlens", 128, 1)):
        prod = product(name)
        assert len(pass_plan(prod, spp, seed)) == spp // prod.pass_spp > 1
        reported = []
        remote = render_reference(prod, atrium, RES, spp=spp, seed=seed, cache=RenderCache(tmp_path / "farm"),
                                  engine=farm, progress=lambda done, total: reported.append((done, total)))
        local = render_reference(prod, atrium, RES, spp=spp, seed=seed, cache=RenderCache(tmp_path / "here"))
        assert not remote.cached and remote.variant == local.variant == farm.chosen
        assert_same_render(remote.images, local.images)
        # Its start (0 done: the progress line's clock starts as the workers take it), then a report per pass
        # as it completes, up to all of the samples.
        assert [d for d, _ in reported] == sorted(d for d, _ in reported) and reported[-1] == (spp, spp)
        assert reported[0] == (0, spp) and len(reported) == 1 + spp // prod.pass_spp


def test_each_pass_carries_its_workers_variant_probe(farm, atrium):
    prod = product("direct")
    from fxval.references import ReferenceRequest

    request = ReferenceRequest(product=prod, geometry=atrium, resolution=RES, spp=128, seed=5,
                               params=dict(prod.defaults))
    rendering = farm.start(request, None)
    rendering.wait()
    assert [c.index for c in rendering.chunks] == [0, 1]
    for chunk in rendering.chunks:
        probe = next(p for a, p in farm.probes.items() if a == chunk.worker)
        assert chunk.variant == probe.variant == farm.chosen and chunk.libllvm == probe.libllvm
    # Each worker its own Dr.Jit kernel cache, named by the worker (the same folder in the next run).
    from fxval.names import safe_filename

    folders = {Path(p.drjit_cache_dir) for p in farm.probes.values()}
    assert {f.name for f in folders} == {safe_filename(f"{socket.gethostname()}-{n}") for n in (0, 1)}
    assert all(f.parent.name == "drjit" for f in folders)


def test_a_worker_killed_mid_pass_is_replaced_and_the_result_is_the_same(farm, atrium, tmp_path):
    prod = product("direct")
    params = {"shadows": False}  # a scene neither worker has prepared: its first pass takes a while
    pids = farm.client.run(os.getpid)

    from fxval.references import ReferenceRequest

    request = ReferenceRequest(product=prod, geometry=atrium, resolution=RES, spp=256, seed=7,
                               params={**prod.defaults, **params})
    rendering = farm.start(request, None)
    victim = None
    deadline = time.monotonic() + 60
    while victim is None and time.monotonic() < deadline:
        busy = [address for address, keys in farm.client.processing().items()
                if any(str(k).startswith("fxval-pass-") for k in keys)]
        if busy:
            victim = busy[0]
        else:
            time.sleep(0.02)
    assert victim is not None, "no worker took a pass"
    os.kill(pids[victim], signal.SIGKILL)
    images, _ = rendering.wait()
    assert victim not in {c.worker for c in rendering.chunks}  # its pass was rendered again elsewhere
    local = render_reference(prod, atrium, RES, spp=256, seed=7, params=params, cache=RenderCache(tmp_path))
    assert_same_render(images, local.images)


def test_a_run_on_the_farm_judges_as_the_run_in_process(farm, tmp_path):
    """fxval.run.run with the farm as its engine: every reference started at once, the same metrics."""
    from fxval.run import plan, run

    specs = plan(["shading"], resolution=RES)
    here = run(specs, None, cache=RenderCache(tmp_path / "here"), quiet=True)
    # keep_engine: the module's farm stays open for the next tests
    there = run(specs, None, cache=RenderCache(tmp_path / "farm"), quiet=True, engine=farm, keep_engine=True)
    assert [c.metrics for c in there.cases] == [c.metrics for c in here.cases]
    assert all(not c.timings["reference_cached"] for c in there.cases)
    assert there.environment["mitsuba_variant"] == farm.chosen  # what rendered the references


def test_with_farm_metrics_the_workers_measure_and_the_run_judges_as_in_process(farm, tmp_path):
    """--farm-metrics: every metric (the case's and its noise floor's) is a task on the workers, and the
    cases' metrics, noise floors and figures are those of the in-process run."""
    from distributed import get_task_stream

    from fxval.run import plan, run

    specs = plan(["ssao", "bloom"], resolution=RES, mode="isolated")
    here = run(specs, None, cache=RenderCache(tmp_path / "here"), quiet=True)
    farm.measures = True
    try:
        with get_task_stream(client=farm.client) as stream:
            there = run(specs, None, cache=RenderCache(tmp_path / "farm"), quiet=True, engine=farm,
                        keep_engine=True)
    finally:
        farm.measures = False
    measured = [t for t in stream.data if str(t["key"]).startswith("fxval-metrics-")]
    # One per case, and one per noise floor (cases that compare with one reference share theirs).
    assert len(there.cases) < len(measured) <= 2 * len(there.cases), len(measured)
    assert there.environment["farm_metrics"] is True
    for key in ("metrics", "noise_floor", "figures", "status", "skill"):
        assert [getattr(c, key) for c in there.cases] == [getattr(c, key) for c in here.cases], key


def test_with_farm_realtime_the_workers_render_every_frame_as_this_process_would(farm, tmp_path, broken_variant):
    """--farm-realtime: each case's realtime frame is a task on a worker, in the worker's own GL context and
    keyed with the workers' GL renderer, also a user's variant the workers do not have (its GLSL travels
    with the task); the metrics, noise floors, figures and verdicts are those of the in-process run."""
    from distributed import get_task_stream

    from fxval.run import plan, run

    mine = broken_variant.linear_distance_falloff()
    specs = (plan(["shading"], variants=["blinn_phong", mine], resolution=RES, mode="end_to_end")
             + plan(["ssao"], variants=["gtao"], resolution=RES, mode="isolated"))
    here = run(specs, None, cache=RenderCache(tmp_path / "here"), quiet=True)
    farm.render_realtime_on_workers()
    try:
        with get_task_stream(client=farm.client) as stream:
            there = run(specs, None, cache=RenderCache(tmp_path / "farm"), quiet=True, engine=farm,
                        keep_engine=True)
    finally:
        farm.gl, farm.gl_probes = {}, {}
    rendered = [t for t in stream.data if str(t["key"]).startswith("fxval-realtime-")]
    # Every case's frame, and the frame of doing nothing that gtao's skill is measured from (ssao's flat; shading
    # has no identity variant): the workers render it as well.
    assert len(specs) == 3 and [c.skill_identity for c in there.cases] == [None, None, "flat"]
    assert len(rendered) == len(specs) + 1
    assert all(not c.timings["realtime_cached"] for c in there.cases)
    assert there.environment["farm_realtime"] is True
    assert there.environment["gl_renderer"] == here.environment["gl_renderer"]  # one machine: one llvmpipe
    for key in ("metrics", "noise_floor", "figures", "status", "skill"):
        assert [getattr(c, key) for c in there.cases] == [getattr(c, key) for c in here.cases], key
    assert there.cases[1].metrics != there.cases[0].metrics  # the worker rendered the user's GLSL, not its own


def test_a_frame_rendered_on_a_worker_keeps_its_shared_passes_apart(farm, tmp_path):
    """A worker's frame that reads the lit frame comes back with the variant's own passes in its ms and the
    lit frame's passes apart, as a frame rendered here does: results.json reports them once."""
    from fxval.run import plan, run

    specs = plan(["bloom"], scene="atrium", variants=["seed"], resolution=RES, mode="end_to_end")
    farm.render_realtime_on_workers()
    try:
        there = run(specs, None, cache=RenderCache(tmp_path / "farm"), quiet=True, engine=farm, keep_engine=True)
    finally:
        farm.gl, farm.gl_probes = {}, {}
    [case] = there.cases
    assert case.status != "error", case.error
    own = case.timings["realtime_ms"]
    assert set(own) == {"bloom", "total"} and own["total"] == own["bloom"]
    [lit] = there.to_json()["shared_passes"]
    assert case.timings["shared"] == [lit["key"]] and lit["cases"] == [case.case_id]
    assert set(lit["ms"]) == {"gbuffer", "shadow_maps", "lighting", "resolve", "total"}


@pytest.mark.parametrize("wrong", ["code", "gl"])
def test_a_worker_with_other_realtime_code_or_gl_refuses_its_frame(atrium, wrong):
    """The realtime key holds the client's code digest and GL renderer: a worker with either other must not
    answer under it."""
    import pickle

    from fxval.effects import effect
    from fxval.farm import RealtimeTask, render_realtime
    from fxval.gl import read_glsl, renderer_info
    from fxval.run import _realtime_sources_digest

    eff = effect("shading")
    variant = eff.variant("blinn_phong")
    task = RealtimeTask(effect="shading", variant=variant, glsl=read_glsl(variant.glsl),
                        code="0" * 64 if wrong == "code" else _realtime_sources_digest(eff, variant),
                        gl={**renderer_info(), "gl_renderer": "another GPU"} if wrong == "gl" else renderer_info(),
                        scene=atrium.digest, resolution=RES, params=variant.resolve_params({}, where="test"),
                        mode="end_to_end", frames=(0, 1), reference=None, effect_params={})
    message = "its fxval code of shading/blinn_phong differs" if wrong == "code" else "the run keys another GPU"
    with pytest.raises(RuntimeError, match=message):
        render_realtime(task, pickle.dumps(atrium))


def test_a_worker_with_other_metric_code_refuses_to_measure():
    from fxval.pool import measured_by

    image = np.ones((8, 8, 3), np.float32)
    with pytest.raises(RuntimeError, match="its metric code .* differs from the client's"):
        measured_by("0" * 64, image, image, None)


def test_a_best_search_on_the_farm_finds_what_the_search_in_process_finds(farm, tmp_path, monkeypatch):
    """``fxval sweep --best --cluster``: every round and the report's run on one engine, the same points."""
    import json

    from fxval.cli import main

    def sweep(where: str, *farm_options: str) -> dict:
        monkeypatch.setenv("FXVAL_CACHE_DIR", str(tmp_path / f"cache-{where}"))
        status = main(["sweep", "ssao", "--variant", "seed", "--param", "samples=4,8", "--best", "--refine", "0",
                       "--mode", "isolated", "--res", "64x36", "--quiet", *farm_options,
                       "--out", str(tmp_path / where)])
        assert status in (0, 1)  # judged (64x36 has no bounds of its own: unjudged is 1)
        return json.loads((tmp_path / where / "results.json").read_text())

    from distributed import get_task_stream

    here = sweep("here")
    with get_task_stream(client=farm.client) as stream:
        there = sweep("farm", "--cluster", farm.client.scheduler.address)
    passes = [t for t in stream.data if str(t["key"]).startswith("fxval-pass-")]
    assert passes, "the farm's workers rendered none of the references' passes"
    assert [(p["params"], p["metrics"]) for p in there["sweep"]["best"]["points"]] == \
        [(p["params"], p["metrics"]) for p in here["sweep"]["best"]["points"]]
    assert farm.client.scheduler_info()["workers"]  # the module's farm is still up (the sweep did not close it)


def test_each_worker_process_takes_a_device_and_a_kernel_cache_of_its_own(tmp_path, monkeypatch):
    """FXVAL_WORKER_GPUS: the worker processes of one machine claim different devices (set as
    CUDA_VISIBLE_DEVICES before Mitsuba is imported) and keep their Dr.Jit kernels apart. On this machine
    without a GPU the workers then render with LLVM, which the probe reports."""
    monkeypatch.setenv("FXVAL_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.setenv("FXVAL_WORKER_GPUS", "0,1")
    monkeypatch.delenv("CUDA_VISIBLE_DEVICES", raising=False)
    monkeypatch.delenv("DRJIT_CACHE_DIR", raising=False)
    engine = open_engine(workers=2)
    try:
        probes = list(engine.probes.values())
        assert sorted(p.cuda_visible_devices for p in probes) == ["0", "1"]
        kernels = {p.drjit_cache_dir for p in probes}
        assert len(kernels) == 2 and all(Path(k).is_relative_to(tmp_path / "cache" / "drjit") for k in kernels)
        assert {p.variant for p in probes} == {engine.chosen}
    finally:
        engine.close()


def test_a_worker_with_other_code_refuses_its_pass(atrium):
    """The cache key holds the client's code digest: a worker whose fxval renders differently must not
    answer under it."""
    import pickle

    from fxval.farm import ChunkTask, render_chunk

    task = ChunkTask(product="direct", code="0" * 64, scene=atrium.digest, resolution=RES, params="{}",
                     variant="llvm_ad_rgb", index=0, seed=0, spp=1)
    with pytest.raises(RuntimeError, match="its fxval code of reference 'direct' differs from the client's"):
        render_chunk(task, pickle.dumps(atrium))


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.parametrize("command", [["run", "--effects", "shading"],
                                     ["sweep", "ssao", "--variant", "seed", "--param", "samples=4,8", "--best"]],
                         ids=["run", "sweep"])
def test_an_unreachable_scheduler_is_one_line_and_exit_2_before_rendering(tmp_path, command):
    address = f"tcp://127.0.0.1:{_free_port()}"
    proc = subprocess.run([sys.executable, "-m", "fxval.cli", *command, "--res", "64x36",
                           "--quiet", "--cluster", address, "--out", str(tmp_path / "out")],
                          env={**os.environ, "FXVAL_CACHE_DIR": str(tmp_path / "cache")},
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"fxval: error: --cluster {address}: no Dask scheduler answers")
    assert not (tmp_path / "out").exists()
    assert not list((tmp_path / "cache").rglob("*.npz"))  # nothing rendered


@pytest.mark.parametrize("options, message", [
    ({"cluster": "tcp://127.0.0.1:1", "workers": 2}, "give one of them"),
    ({"workers": 0}, "--workers 0: expected a positive number"),
    ({"workers": True}, "--workers True: expected a positive number"),
    ({"metrics": True}, "--farm-metrics: there is no farm to compute them on"),
    ({"jobs": 2, "metrics": True}, "--farm-metrics: there is no farm to compute them on"),
    ({"realtime": True}, "--farm-realtime: there is no farm to render them on"),
])
def test_bad_farm_options_are_bad_input(options, message):
    with pytest.raises(InputError, match=message):
        open_engine(**options)


def test_a_laptop_run_imports_nothing_of_dask_or_s3fs(tmp_path):
    """The in-process path with a local folder: neither Dask nor fsspec/s3fs is imported."""
    code = ("import sys; from fxval.cache import RenderCache; from fxval import cli, run, references, farm; "
            f"RenderCache({str(tmp_path / 'c')!r}); farm.open_engine(); "
            "print(sorted(m for m in ('dask', 'distributed', 'fsspec', 's3fs', 'botocore') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


@pytest.mark.parametrize("table, expected", [
    ('cluster = "tcp://sched:8786"', ("tcp://sched:8786", None)),
    ("workers = 3", (None, 3)),
    ("cluster = 5", "'cluster' must be a Dask scheduler address (a string), got 5"),
    ("workers = 0", "'workers' must be a positive integer, got 0"),
    ("workers = true", "'workers' must be a positive integer, got True"),
    ('cluster = "tcp://a:1"\nworkers = 2', "'cluster' and 'workers' both given"),
    ('workers = 2\nfarm_metrics = "yes"', "'farm_metrics' must be true or false, got 'yes'"),
    ('workers = 2\nfarm_realtime = 1', "'farm_realtime' must be true or false, got 1"),
])
def test_the_farm_in_tool_fxval(tmp_path, table, expected):
    from fxval.config import load_project

    (tmp_path / "pyproject.toml").write_text(f"[tool.fxval]\n{table}\n")
    if isinstance(expected, str):
        with pytest.raises(InputError, match=expected.replace("(", r"\(").replace(")", r"\)")):
            load_project(tmp_path)
    else:
        project = load_project(tmp_path)
        assert (project.cluster, project.workers) == expected


def test_a_store_url_in_tool_fxval_is_kept_as_a_url(tmp_path):
    from fxval.config import load_project

    (tmp_path / "pyproject.toml").write_text('[tool.fxval]\ncache = "s3://bucket/prefix"\n')
    assert load_project(tmp_path).cache == "s3://bucket/prefix"
