"""Package mapping only; all metadata is in pyproject.toml.

The GLSL of every effect lives in the top-level ``realtime/`` folder and the Mitsuba side in ``reference/``
(the project's layout). Both ship inside the wheel as ``fxval.realtime`` and ``fxval.reference`` so that an
installed fxval finds its effects without the checkout.
"""
from setuptools import find_packages, setup

ROOTS = {"fxval": "src/fxval", "fxval.realtime": "realtime", "fxval.reference": "reference"}


def _packages():
    found = []
    for name, folder in ROOTS.items():
        found.append(name)
        found += [f"{name}.{sub}" for sub in find_packages(folder)]
    return found


setup(packages=_packages(), package_dir=ROOTS)
