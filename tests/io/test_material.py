"""Material libraries (issue 32, item 2): only images inside the material's own folder are read
or copied, decoded as images first, never more readable than their source; the MTL beside an
output is written by us; everything skipped is said in one line."""

import os
import stat

import pytest
from textured import solid_png

from crosslift.io.material import asset_file, copy_material_library, skipped_line
from crosslift.mesh.load import load_mesh

TRI = "v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 0 1\nf 1/1 2/2 3/3\n"


def png(path, value=128, mode=None):
    return solid_png(path, value, mode, size=4)


def perms(path):
    return stat.S_IMODE(os.stat(path).st_mode)


@pytest.fixture
def tree(tmp_path):
    """``in/`` (the asset's folder, with ``tex/albedo.png``), ``out/`` and a secret outside."""
    (tmp_path / "in" / "tex").mkdir(parents=True)
    (tmp_path / "out").mkdir()
    (tmp_path / "home").mkdir(mode=0o700)
    png(tmp_path / "in" / "tex" / "albedo.png")
    png(tmp_path / "home" / "secret.png", 7, mode=0o600)
    (tmp_path / "home" / ".gitconfig").write_text("[user]\n\temail = me@example.com\n")
    return tmp_path


def copy(tree, mtl_text):
    (tree / "in" / "m.mtl").write_text(mtl_text)
    return copy_material_library(tree / "in" / "m.mtl", tree / "out" / "q.mtl")


def test_images_inside_the_folder_are_copied_with_their_options(tree):
    written, skipped = copy(tree, "newmtl a\nKd 1 0 0\nmap_Kd -s 1 1 1 tex/albedo.png\nmap_Bump missing.png\n")
    out = tree / "out"
    assert (out / "albedo.png").read_bytes() == (tree / "in" / "tex" / "albedo.png").read_bytes()
    text = (out / "q.mtl").read_text()
    assert "map_Kd -s 1 1 1 albedo.png\n" in text and "Kd 1 0 0\n" in text and "newmtl a\n" in text
    # a missing image is not named by the material we write; it is said
    assert "missing.png" not in text and skipped == [("missing.png", "missing")]
    assert sorted(written) == sorted([str(out / "q.mtl"), str(out / "albedo.png")])


def test_another_file_of_the_name_is_never_overwritten(tree):
    png(tree / "in" / "a.png", 1)
    png(tree / "out" / "a.png", 2)
    mine = (tree / "out" / "a.png").read_bytes()
    written, _ = copy(tree, "newmtl a\nmap_Kd a.png\n")
    assert (tree / "out" / "a.png").read_bytes() == mine and written == [str(tree / "out" / "q.mtl")]
    assert "map_Kd ../in/a.png\n" in (tree / "out" / "q.mtl").read_text()
    # the same image already there is used as it is
    png(tree / "out" / "a.png", 1)
    copy(tree, "newmtl a\nmap_Kd a.png\n")
    assert "map_Kd a.png\n" in (tree / "out" / "q.mtl").read_text()


@pytest.mark.parametrize("line, why", [
    ("bump {home}/secret.png", "outside its folder"),      # a 0600 file elsewhere, absolute
    ("refl ../home/.gitconfig", "outside its folder"),     # a hidden file in a private home
    ("map_Ks ../../../../../../../etc/passwd", "outside its folder"),
    ("refl ~/.gitconfig", "hidden"),                        # no shell: "~" is a folder name here
    ("map_Kd notes.txt", "not an image"),                   # inside, but not an image
    ("decal .hidden.png", "hidden"),
    ("disp link.png", "outside its folder"),                # a link inside, to a file outside
])
def test_files_outside_hidden_or_not_images_are_skipped(tree, line, why):
    (tree / "in" / "notes.txt").write_text("my notes")
    png(tree / "in" / ".hidden.png")
    os.symlink(tree / "home" / "secret.png", tree / "in" / "link.png")
    line = line.format(home=tree / "home")
    _, skipped = copy(tree, f"newmtl a\nKd 1 1 1\n{line}\n")
    assert skipped == [(line.split()[-1], why)]
    assert sorted(os.listdir(tree / "out")) == ["q.mtl"]
    text = (tree / "out" / "q.mtl").read_text()
    assert line.split()[-1] not in text and "Kd 1 1 1" in text


def test_the_material_is_written_not_copied(tree):
    _, skipped = copy(tree, "# my secret comment\nnewmtl a\nKd 1 0 0\nKs one two three\nfoo bar\n"
                            "map_Kd -s $(rm) tex/albedo.png\n")
    text = (tree / "out" / "q.mtl").read_text()
    assert "secret" not in text and "foo" not in text and "Ks" not in text and "$(rm)" not in text
    assert "map_Kd -s albedo.png\n" in text and skipped == []


@pytest.mark.parametrize("mode", [0o600, 0o640, 0o644])
def test_a_copy_is_never_more_readable_than_its_source(tree, mode):
    os.chmod(tree / "in" / "tex" / "albedo.png", mode)
    old = os.umask(0o022)
    try:
        copy(tree, "newmtl a\nmap_Kd tex/albedo.png\n")
    finally:
        os.umask(old)
    assert perms(tree / "out" / "albedo.png") == mode & ~0o022


def test_asset_file_resolves_links_and_dots(tree):
    albedo = os.path.realpath(tree / "in" / "tex" / "albedo.png")
    assert asset_file("tex/../tex/albedo.png", str(tree / "in"))[0] == albedo
    assert asset_file("../in/tex/albedo.png", str(tree / "in"))[1] == ""  # back inside: fine
    assert asset_file("../home/secret.png", str(tree / "in")) == (None, "outside its folder")
    assert asset_file("tex", str(tree / "in")) == (None, "not a file")  # a folder
    assert asset_file("", str(tree / "in")) == (None, "not a file")
    assert asset_file("a\x00b.png", str(tree / "in")) == (None, "not a file")
    assert asset_file("nothing.png", str(tree / "in")) == (None, "missing")


def test_skipped_line_is_one_line_naming_the_files():
    line = skipped_line("material m.mtl", [(f"f{i}", "missing") for i in range(7)])
    assert "\n" not in line and "skipped 7 files" in line and "f4 (missing)" in line and "2 more" in line


def obj_with(tree, mtllib):
    p = tree / "in" / "m.obj"
    p.write_text(f"mtllib {mtllib}\n" + TRI)
    return p


@pytest.mark.parametrize("mtllib", ["/etc/passwd", "../home/secret.png", ".m.mtl"])
def test_a_material_library_outside_the_folder_is_not_read(tree, mtllib):
    (tree / "in" / ".m.mtl").write_text("newmtl a\nmap_Kd tex/albedo.png\n")
    with pytest.warns(UserWarning, match="is not read"):
        m = load_mesh(obj_with(tree, mtllib), repair=False)
    assert m.material_file is None and m.texture is None


@pytest.mark.parametrize("name", ["../home/secret.png", "link.png"])
def test_a_texture_outside_the_folder_is_not_read(tree, name):
    os.symlink(tree / "home" / "secret.png", tree / "in" / "link.png")
    (tree / "in" / "m.mtl").write_text(f"newmtl a\nmap_Kd {name}\n")
    with pytest.warns(UserWarning, match="outside its folder"):
        m = load_mesh(obj_with(tree, "m.mtl"), repair=False)
    assert m.texture is None and m.material_file == os.path.realpath(tree / "in" / "m.mtl")


def test_a_texture_inside_is_read_and_its_file_kept(tree):
    (tree / "in" / "m.mtl").write_text("newmtl a\nmap_Kd tex/albedo.png\n")
    m = load_mesh(obj_with(tree, "m.mtl"), repair=False)
    assert m.texture is not None and m.texture_file == os.path.realpath(tree / "in" / "tex" / "albedo.png")


def test_ply_texture_file_outside_the_folder_is_not_read(tree):
    p = tree / "in" / "m.ply"
    p.write_text("ply\nformat ascii 1.0\ncomment TextureFile ../home/secret.png\nelement vertex 3\n"
                 "property float x\nproperty float y\nproperty float z\nelement face 1\n"
                 "property list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n")
    with pytest.warns(UserWarning, match="outside its folder"):
        m = load_mesh(p, repair=False)
    assert m.texture is None
