"""Scene files of the tests, as text: the smallest valid scene (one camera, one spotlight, one red sphere),
and its parts, which a test swaps one at a time so that each test changes exactly one thing."""

from __future__ import annotations

CAMERA = """\
[camera]
position = [0.0, 0.0, 4.0]
target = [0.0, 0.0, 0.0]
fov = 40.0
"""

KEY_LIGHT = """\
[[lights]]
name = "key"
position = [0.0, 1.0, 4.0]
target = [0.0, 0.0, 0.0]
intensity = [20.0, 20.0, 20.0]
"""

RED = """\
[materials.red]
albedo = [0.7, 0.2, 0.2]
"""

BALL = """\
[[meshes]]
name = "ball"
shape = "sphere"
radius = 1.0
subdivisions = 2
material = "red"
"""


def scene_toml(name: str, *, description: str | None = None, materials: str = RED, meshes: str = BALL,
               separator: str = "\n") -> str:
    """The scene file of the smallest valid scene called ``name``, with ``materials`` and ``meshes`` (TOML
    text) in place of the red sphere's; its tables apart by ``separator``."""
    head = f'name = "{name}"\n' + (f'description = "{description}"\n' if description else "")
    return separator.join([head, CAMERA, KEY_LIGHT, materials, meshes])
