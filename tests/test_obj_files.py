"""The files an OBJ names (its mtllib, its MTL's map_Kd and map_d) as untrusted input: each is read only if
it is a regular file inside the OBJ's folder, within a size bound; anything else, a missing file included,
is one line naming the OBJ, the MTL key and the name, before anything renders."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from PIL import Image
from scene_texts import scene_toml

from fxval.errors import InputError
from fxval.scene.files import read_file_mesh
from fxval.scene.load import load_scene

OBJ = "mtllib a.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 0 1\nusemtl mat\nf 1/1 2/2 3/3\n"
SCENE = scene_toml("obj_files", meshes='[[meshes]]\nname = "tri"\nshape = "file"\nfile = "in/a.obj"\n'
                                       'material = "red"\n')


def write(tmp_path: Path, mtl: str | None, obj: str = OBJ) -> Path:
    """A scene reading ``in/a.obj`` (whose MTL is ``in/a.mtl`` of ``mtl``, unless None), with a texture
    ``in/t.png`` inside the folder and ``secret.png`` outside it."""
    folder = tmp_path / "in"
    folder.mkdir()
    (folder / "a.obj").write_text(obj)
    if mtl is not None:
        (folder / "a.mtl").write_text(mtl)
    Image.new("RGBA", (2, 2), (200, 100, 50, 255)).save(folder / "t.png")
    Image.new("RGBA", (2, 2), (0, 0, 0, 0)).save(tmp_path / "secret.png")
    (tmp_path / "scene.toml").write_text(SCENE)
    return tmp_path / "scene.toml"


def load(scene_path: Path):
    scene = load_scene(scene_path)
    return read_file_mesh(scene, scene.meshes[0])


def refused(scene_path: Path, *needles: str) -> str:
    with pytest.raises(InputError) as info:
        load(scene_path)
    message = str(info.value)
    assert "\n" not in message, message
    for needle in ("a.obj", *needles):
        assert needle in message, f"{needle!r} not in {message!r}"
    return message


def test_a_texture_inside_the_folder_is_read(tmp_path):
    prims, materials = load(write(tmp_path, "newmtl mat\nKd 1 1 1\nmap_Kd t.png\nmap_d t.png\n"))
    assert materials["mat"].image.shape == (2, 2, 4) and materials["mat"].alpha_image.shape == (2, 2, 4)


@pytest.mark.parametrize("name, needle", [("nosuch.png", "not found"), ("../secret.png", "leaves"),
                                          ("ABSOLUTE", "absolute"), ("link.png", "leaves"),
                                          ("sub", "folder"), ("pipe.png", "not a regular file")])
@pytest.mark.parametrize("key", ["map_Kd", "map_d"])
def test_a_texture_the_mtl_names_is_read_only_from_inside_the_folder(tmp_path, key, name, needle):
    """Missing, outside (by '..', absolute path or a symbolic link), a folder or a FIFO (whose read would
    never end): one line naming the OBJ, the key and the name, never an untextured render."""
    name = str(tmp_path / "secret.png") if name == "ABSOLUTE" else name
    lines = "map_Kd t.png\nmap_d " + name if key == "map_d" else "map_Kd " + name
    scene_path = write(tmp_path, f"newmtl mat\nKd 1 1 1\n{lines}\n")
    os.symlink(tmp_path / "secret.png", tmp_path / "in" / "link.png")
    (tmp_path / "in" / "sub").mkdir()
    os.mkfifo(tmp_path / "in" / "pipe.png")
    refused(scene_path, key, f"'{name}'", needle)


@pytest.mark.parametrize("kind, needle", [("missing", "not found"), ("fifo", "not a regular file"),
                                          ("outside", "leaves"), ("folder", "folder")])
def test_the_mtllib_is_read_only_from_inside_the_folder(tmp_path, kind, needle):
    scene_path = write(tmp_path, None, OBJ.replace("mtllib a.mtl", "mtllib ../a.mtl" if kind == "outside"
                                                   else "mtllib a.mtl"))
    if kind == "fifo":
        os.mkfifo(tmp_path / "in" / "a.mtl")
    elif kind == "outside":
        (tmp_path / "a.mtl").write_text("newmtl mat\nKd 1 1 1\n")
    elif kind == "folder":
        (tmp_path / "in" / "a.mtl").mkdir()
    refused(scene_path, "mtllib", needle)


def test_a_texture_beyond_the_size_bound_is_refused_before_it_is_read(tmp_path, monkeypatch):
    from fxval.scene import files

    scene_path = write(tmp_path, "newmtl mat\nKd 1 1 1\nmap_Kd t.png\n")
    monkeypatch.setattr(files, "MAX_NAMED_FILE_BYTES", (tmp_path / "in" / "t.png").stat().st_size - 1)
    refused(scene_path, "map_Kd", "'t.png'", "more than fxval's limit")


def test_an_obj_without_mtllib_still_loads(tmp_path):
    scene_path = write(tmp_path, None, OBJ.replace("mtllib a.mtl\n", ""))
    prims, materials = load(scene_path)
    assert len(prims) == 1 and materials == {}
