"""``--cluster ADDRESS`` (:mod:`fxval.farm`): an address Dask has no transport for, or one it cannot use
or reach, is one line and exit status 2 at once, with none of a half-made Client's noise at exit
('Exception ignored ... TimeoutError' after a 10 s wait)."""

from __future__ import annotations

import os
import subprocess
import sys
import time

import pytest

from fxval.errors import InputError
from fxval.farm import check_cluster_address, open_engine

RUN = [sys.executable, "-m", "fxval.cli", "run", "--effects", "shading", "--res", "64x36", "--quiet"]


def _run(tmp_path, address: str) -> tuple[subprocess.CompletedProcess, float]:
    start = time.monotonic()
    proc = subprocess.run([*RUN, "--cluster", address, "--out", str(tmp_path / "out")], capture_output=True,
                          text=True, timeout=120, env={**os.environ, "FXVAL_CACHE_DIR": str(tmp_path / "c")})
    return proc, time.monotonic() - start


@pytest.fixture(scope="module")
def refusal_seconds(tmp_path_factory) -> float:
    """How long the same command takes to start and refuse a bad resolution, which no connection precedes:
    the machine's own start-up time, against which "at once" is measured (a loaded machine starts slowly)."""
    tmp = tmp_path_factory.mktemp("refusal")
    start = time.monotonic()
    proc = subprocess.run([*RUN[:-2], "0x36", "--quiet", "--out", str(tmp / "out")], capture_output=True, text=True,
                          timeout=120, env={**os.environ, "FXVAL_CACHE_DIR": str(tmp / "c")})
    assert proc.returncode == 2 and "resolution 0x36" in proc.stderr, proc.stderr
    return time.monotonic() - start


def _one_line(proc: subprocess.CompletedProcess, *needles: str) -> str:
    lines = proc.stderr.splitlines()
    assert proc.returncode == 2 and len(lines) == 1 and lines[0].startswith("fxval: error: --cluster "), proc.stderr
    assert all(n in lines[0] for n in needles), lines[0]
    return lines[0]


@pytest.mark.parametrize("address", ["foo://bar", "http://host:8786", "TCP://127.0.0.1:8786", "://x"])
def test_an_unknown_scheme_is_refused_at_once(tmp_path, address, refusal_seconds):
    proc, seconds = _run(tmp_path, address)
    _one_line(proc, address, "unknown address scheme", "tcp")
    assert seconds < refusal_seconds + 5  # no connection tried (a half-made Client waits 10 s at exit)
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("address", ["tcp://", "tcp://:::", "tls://127.0.0.1:1", "inproc://x", "tcp:/x"])
def test_an_address_dask_cannot_use_is_one_line_without_noise(tmp_path, address, refusal_seconds):
    proc, seconds = _run(tmp_path, address)
    _one_line(proc, address, "no Dask scheduler answers there")
    assert "Exception ignored" not in proc.stderr and seconds < refusal_seconds + 5


def test_the_schemes_are_dasks_own():
    from distributed.comm.registry import backends

    for scheme in backends:
        check_cluster_address(f"{scheme}://127.0.0.1:8786")
    check_cluster_address("127.0.0.1:8786")  # no scheme: Dask's default, tcp
    with pytest.raises(InputError, match="unknown address scheme 'foo'"):
        check_cluster_address("foo://bar")


def test_a_real_scheduler_passes_the_probe(tmp_path):
    """A scheduler that answers is connected to (here one without workers, which is refused after)."""
    from distributed import LocalCluster

    with LocalCluster(n_workers=0, processes=False, dashboard_address=":0") as cluster:
        with pytest.raises(InputError, match="has no workers"):
            open_engine(cluster=cluster.scheduler_address)
