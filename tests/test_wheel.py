"""A wheel built from the checkout carries realtime/ and reference/ and works without the checkout.

The top-level folders ``realtime/`` and ``reference/`` ship as ``fxval.realtime`` and ``fxval.reference``
(setup.py's package mapping), GLSL and thresholds as package data. This test builds the wheel, looks inside
it, installs it into a bare directory and imports the effects from there, in a process whose working
directory is outside the checkout and from which the editable install's finder has been removed.

The wheel is built without build isolation, from the setuptools and wheel that the ``test`` extra installs
into the venv, so the test downloads nothing.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

REQUIRED_FILES = (
    "fxval/realtime/deferred/gbuffer.frag",
    "fxval/realtime/deferred/blinn_phong.glsl",
    "fxval/realtime/deferred/pcf.glsl",
    "fxval/realtime/shading/thresholds.toml",
    "fxval/reference/direct/__init__.py",
    "fxval/cli.py",
)

# Not copied into the build tree: build outputs, caches, the venv, reports (top level only) ...
_SKIP_TOP = {".git", ".venv", "build", "dist", "reports", ".fxval-cache", ".pytest_cache", ".gl", ".whl"}
# ... and, at any depth, bytecode and stale egg-info.
_SKIP_ANY = {"__pycache__"}


def _ignore(folder: str, names: list[str]) -> set[str]:
    top = Path(folder).resolve() == ROOT
    return {
        n
        for n in names
        if n in _SKIP_ANY or n.endswith((".egg-info", ".pyc")) or (top and n in _SKIP_TOP)
    }


def _run(cmd: list[str], **kwargs) -> subprocess.CompletedProcess:
    done = subprocess.run(cmd, capture_output=True, text=True, **kwargs)
    if done.returncode != 0:
        raise AssertionError(
            f"command failed ({done.returncode}): {' '.join(map(str, cmd))}\n"
            f"--- stdout ---\n{done.stdout[-4000:]}\n--- stderr ---\n{done.stderr[-4000:]}"
        )
    return done


def _build_wheel(tmp: Path) -> Path:
    # Build from a snapshot of the checkout: setuptools never cleans build/lib, so an in-place build
    # could ship files that no longer exist in the checkout (and would litter it with build/).
    tree = tmp / "tree"
    shutil.copytree(ROOT, tree, ignore=_ignore)
    outdir = tmp / "dist"
    _run([sys.executable, "-m", "build", "--wheel", "--no-isolation", "--outdir", str(outdir), str(tree)], cwd=tmp)
    wheels = sorted(outdir.glob("fxval-*.whl"))
    assert len(wheels) == 1, f"expected one fxval wheel in {outdir}, found {[w.name for w in wheels]}"
    return wheels[0]


# Runs in the child: the installed wheel must be what `import fxval` finds, and its effects must load.
_CHILD = textwrap.dedent(
    r"""
    import json, sys
    from pathlib import Path

    site_dir = Path(sys.argv[1]).resolve()

    # The editable install's finder (__editable___fxval_*_finder, put on sys.meta_path by a .pth file in
    # the venv) maps fxval to the checkout; drop it, and its namespace path hook, so only the wheel counts.
    def editable(obj):
        return "__editable__" in (getattr(obj, "__module__", None) or "")
    sys.meta_path[:] = [f for f in sys.meta_path if not editable(f)]
    sys.path_hooks[:] = [h for h in sys.path_hooks if not editable(h)]
    sys.path[:] = [p for p in sys.path if "__editable__" not in p]
    sys.path_importer_cache.clear()
    sys.path.insert(0, str(site_dir))
    assert not [m for m in sys.modules if m == "fxval" or m.startswith("fxval.")], "fxval already imported"

    def inside(path):
        return Path(path).resolve().is_relative_to(site_dir)

    import fxval
    import fxval.realtime.shading
    import fxval.reference.direct
    for mod in (fxval, fxval.realtime.shading, fxval.reference.direct):
        assert inside(mod.__file__), f"{mod.__name__} imported from {mod.__file__}, not from {site_dir}"
    glsl = fxval.realtime.shading.VARIANTS["blinn_phong"].glsl
    assert glsl.is_file() and inside(str(glsl)), f"{glsl} (shading's blinn_phong) is missing from the install"

    import fxval.effects
    names = sorted(fxval.effects.effects())
    for wanted in ("shading", "shadows"):
        assert wanted in names, f"effect {wanted!r} not found in the installed wheel (found: {names})"
    for eff in fxval.effects.effects().values():
        for variant in eff.variants.values():
            assert inside(variant.glsl) and variant.glsl.is_file(), (
                f"effect {eff.name!r} variant {variant.name!r}: GLSL {variant.glsl} is not in the wheel"
            )

    stray = sorted(
        f"{name} ({mod.__file__})"
        for name, mod in list(sys.modules.items())
        if (name == "fxval" or name.startswith("fxval.")) and getattr(mod, "__file__", None)
        and not inside(mod.__file__)
    )
    assert not stray, f"fxval modules imported from outside the wheel: {stray}"
    print(json.dumps({"fxval": fxval.__file__, "effects": names}))
    """
)


def test_wheel_carries_realtime_and_reference_and_works_outside_checkout(tmp_path):
    wheel = _build_wheel(tmp_path)

    with zipfile.ZipFile(wheel) as zf:
        names = set(zf.namelist())
    missing = [f for f in REQUIRED_FILES if f not in names]
    assert not missing, f"{wheel.name} lacks {missing}"

    target = tmp_path / "site"
    _run([
        sys.executable, "-m", "pip", "install", "--no-deps", "--no-index", "--disable-pip-version-check",
        "--target", str(target), str(wheel),
    ])

    # Dependencies (numpy, moderngl, ...) come from the venv's site-packages; the checkout is not on the path.
    venv_site = _run(
        [sys.executable, "-c", "import json, site; print(json.dumps(site.getsitepackages()))"]
    ).stdout
    pythonpath = [str(target), *json.loads(venv_site)]
    env = {k: v for k, v in os.environ.items() if not k.startswith("PYTHON")}
    env.update(PYTHONPATH=os.pathsep.join(pythonpath), PYTHONNOUSERSITE="1", PYTHONDONTWRITEBYTECODE="1")

    outside = tmp_path / "elsewhere"
    outside.mkdir()
    done = _run([sys.executable, "-c", _CHILD, str(target)], cwd=outside, env=env)
    result = json.loads(done.stdout.strip().splitlines()[-1])
    assert Path(result["fxval"]).resolve().is_relative_to(target.resolve())
    assert {"shading", "shadows"} <= set(result["effects"])
