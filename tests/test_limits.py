"""Input limits: images are decoded within a pixel budget and a memory bound, scenes are refused before
rendering when they exceed the documented size limits, and ``--exposure`` is one validated option.

Each case runs the real CLI in a subprocess (the behaviour under test is the CLI's: exit status 2 and one
line on stderr); the image bombs run under an address-space limit, so an unbounded decode fails the test
with a MemoryError instead of exhausting the machine.
"""

from __future__ import annotations

import os
import resource
import struct
import subprocess
import sys
import zlib
from pathlib import Path

import numpy as np
import pytest

EXIT_BAD_INPUT = 2

SCENE = """\
name = "tiny"

[camera]
position = [0.0, 0.0, 4.0]
target = [0.0, 0.0, 0.0]
fov = 40.0

[[lights]]
name = "key"
position = [0.0, 1.0, 4.0]
target = [0.0, 0.0, 0.0]
intensity = [20.0, 20.0, 20.0]

[materials.red]
albedo = [0.7, 0.2, 0.2]

[[meshes]]
name = "ball"
shape = "sphere"
radius = 1.0
subdivisions = 2
material = "red"
"""


def _fxval(tmp_path: Path, *args: str, env: dict | None = None, memory_limit: int | None = None,
           timeout: float = 120) -> subprocess.CompletedProcess:
    """``fxval ARGS`` in a subprocess in ``tmp_path``; ``memory_limit`` bytes of address space if given."""

    def limit_memory():
        resource.setrlimit(resource.RLIMIT_AS, (memory_limit, memory_limit))

    full_env = {**os.environ, "FXVAL_CACHE_DIR": str(tmp_path / "cache"), **(env or {})}
    return subprocess.run([sys.executable, "-m", "fxval.cli", *args], capture_output=True, text=True,
                          env=full_env, cwd=tmp_path, timeout=timeout,
                          preexec_fn=limit_memory if memory_limit else None)


def _one_line_error(proc: subprocess.CompletedProcess, *needles: str) -> str:
    """The one-line, exit-2 contract; returns the message after the ``fxval: error: `` prefix."""
    detail = f"exit {proc.returncode}\nstdout:\n{proc.stdout}\nstderr:\n{proc.stderr}"
    assert proc.returncode == EXIT_BAD_INPUT, detail
    assert "Traceback" not in proc.stderr + proc.stdout, detail
    lines = proc.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("fxval: error: "), detail
    message = lines[0][len("fxval: error: "):]
    for needle in needles:
        assert needle.lower() in message.lower(), f"{needle!r} not in {message!r}"
    return message


# ---- --exposure -----------------------------------------------------------------------------------------


@pytest.mark.parametrize("command", ["scene", "compare"])
@pytest.mark.parametrize("value", ["nan", "inf", "-inf", "2000", "-129", "bright"])
def test_exposure_is_validated_before_anything_runs(command, value, tmp_path):
    """``scene`` and ``compare`` share one validator: the same values are refused, in the same words."""
    (tmp_path / "s.toml").write_text(SCENE)
    inputs = ["s.toml"] if command == "scene" else ["missing-a.png", "missing-b.png"]
    proc = _fxval(tmp_path, command, *inputs, "--res", "64x36", f"--exposure={value}") if command == "scene" \
        else _fxval(tmp_path, command, *inputs, f"--exposure={value}")
    message = _one_line_error(proc, "--exposure", value)
    assert "stops" in message
    assert not (tmp_path / "scene-preview.png").exists()
