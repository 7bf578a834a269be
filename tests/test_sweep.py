"""`fxval sweep`: a grid of a variant's parameters, references shared, charts in the report."""

from __future__ import annotations

import json

from fxval.cli import main


def test_sweep_runs_the_grid_once_and_charts_it(tmp_path, monkeypatch, capsys):
    cache = tmp_path / "cache"
    monkeypatch.setenv("FXVAL_CACHE_DIR", str(cache))
    out = tmp_path / "sweep"
    # 160x90 has no stock bounds (they are per embedded scene, mode and resolution): one from the command line.
    status = main(["sweep", "ssao", "--variant", "gtao", "--param", "slices=1,4", "--param", "steps=2,4",
                   "--mode", "isolated", "--res", "160x90", "--quiet", "--out", str(out),
                   "--threshold", "ssao/gtao:max_relmse=10"])
    assert status == 0
    results = json.loads((out / "results.json").read_text())
    assert results["sweep"]["params"] == {"slices": [1.0, 4.0], "steps": [2.0, 4.0]}
    cases = results["cases"]
    assert sorted((c["params"]["slices"], c["params"]["steps"]) for c in cases) == [(1, 2), (1, 4), (4, 2), (4, 4)]
    assert len({c["images"]["realtime_view"] for c in cases}) == 4  # one folder per grid point
    assert len({c["images"]["reference_view"] for c in cases}) == 1  # one shared reference
    for chart in results["sweep"]["charts"]:
        assert (out / chart).is_file()
    assert {c.split("/")[-1] for c in results["sweep"]["charts"]} == {
        "ssim_vs_slices.png", "relmse_vs_slices.png", "flip_vs_slices.png", "ms_vs_slices.png"}
    html = (out / "index.html").read_text()
    assert "Sweep: ssao / gtao" in html and "sweep/ms_vs_slices.png" in html
    # Nothing rendered twice: the reference and its noise-floor twin, one realtime output per point, and once
    # doing nothing's (ssao's flat), which every point's skill is measured from (the cache also keeps derived
    # values and the baked scene: fxval.derived, fxval.scene.baked).
    records = [json.loads(p.read_text())["info"] for p in (cache / "renders").rglob("*.json")]
    assert {c["skill_identity"] for c in cases} == {"flat"}
    assert sum("spp" in r for r in records) == 2 and sum("timings_ms" in r for r in records) == 4 + 1
    # Metrics move with the parameters (the grid is real, not four copies of one case).
    assert len({round(c["metrics"]["relmse"], 6) for c in cases}) == 4


def test_sweep_exits_like_run(tmp_path, monkeypatch, capsys):
    """Before: fxval sweep returned 0 whatever its points did."""
    monkeypatch.setenv("FXVAL_CACHE_DIR", str(tmp_path / "cache"))
    args = ["sweep", "ssao", "--variant", "gtao", "--param", "slices=1,4", "--mode", "isolated", "--res", "160x90",
            "--quiet"]
    assert main([*args, "--out", str(tmp_path / "a"), "--threshold", "ssao/gtao:max_relmse=1e-9"]) == 1
    assert {c["status"] for c in json.loads((tmp_path / "a" / "results.json").read_text())["cases"]} == {"fail"}
    assert main([*args, "--out", str(tmp_path / "b")]) == 1  # no bound at 160x90: unjudged, never a pass
    assert {c["status"] for c in json.loads((tmp_path / "b" / "results.json").read_text())["cases"]} == {"unjudged"}


def test_sweep_bad_input_is_one_line(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("FXVAL_CACHE_DIR", str(tmp_path / "cache"))
    for args, message in (
        (["--param", "slices"], "expected NAME=VALUE"),
        (["--param", "slicez=1,2"], "unknown parameter 'slicez'"),
        (["--param", "slices=0,2"], "below its minimum"),
    ):
        status = main(["sweep", "ssao", "--variant", "gtao", *args, "--res", "160x90", "--quiet",
                       "--out", str(tmp_path / "out")])
        err = capsys.readouterr().err
        assert status == 2 and message in err and err.count("\n") == 1, err
        assert not (tmp_path / "out").exists()
