"""Manifests, folders and names (crosslift.batch.inputs), results.jsonl, summary.html."""

from __future__ import annotations

import argparse
import json
import os

import pytest

from crosslift.batch.inputs import (
    collect_jobs,
    options_hash,
    read_manifest,
    unique_names,
)
from crosslift.batch.results import ResultsFile
from crosslift.batch.summary import histogram_svg, summary_table, write_summary_html
from crosslift.cli import build_parser, main
from crosslift.cli.batch_cmd import base_run_args
from crosslift.errors import InputError


def batch_args(*argv) -> argparse.Namespace:
    commands: dict = {}
    build_parser(commands)
    return commands["batch"].parse_args(list(argv))


@pytest.fixture
def tree(tmp_path):
    for rel in ("a.obj", "b.ply", "notes.txt", "sub/a.obj", "sub/c.STL", ".hidden/d.obj", "out/quads.obj"):
        p = tmp_path / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text("v 0 0 0\n")
    return tmp_path


def test_csv_manifest_options_are_converted_and_paths_relative_to_it(tree):
    (tree / "lists").mkdir()
    m = tree / "lists" / "m.csv"
    m.write_text("path,name,quads,ransac,prior,reference,time-limit,up\n"
                 "../a.obj,first,150,true,wireframe,../sub/a.obj,30,z\n"
                 "../b.ply,,,,,,,\n")
    rows = read_manifest(str(m))
    assert [r["path"] for r in rows] == [str(tree / "a.obj"), str(tree / "b.ply")]
    assert rows[0]["name"] == "first" and rows[1]["name"] is None
    assert rows[0]["options"] == {"quads": 150, "ransac": True, "prior": "wireframe",
                                  "reference": str(tree / "sub" / "a.obj"), "time_limit": 30.0, "up": "z"}
    assert rows[1]["options"] == {}  # empty cells keep the batch's values
    assert rows[0]["source"].endswith("m.csv:2") and rows[1]["source"].endswith("m.csv:3")


def test_jsonl_manifest_typed_values(tree):
    m = tree / "m.jsonl"
    m.write_text('{"path": "a.obj", "scale": 24, "no-curl-reduction": true, "prior-option": ["a=1", "b=2"]}\n'
                 "\n# a comment line\n"
                 '{"mesh": "sub/c.STL", "interpolation": "single", "seed": null}\n')
    rows = read_manifest(str(m))
    assert rows[0]["options"] == {"scale": 24.0, "no_curl_reduction": True, "prior_option": ["a=1", "b=2"]}
    assert rows[1]["path"] == str(tree / "sub" / "c.STL") and rows[1]["options"] == {"interpolation": "single"}
    assert rows[1]["source"].endswith("m.jsonl:4")


@pytest.mark.parametrize("text, message", [
    ("name,quads\nx,100\n", "has no 'path' column (its header: name, quads)"),
    ("path,quads\na.obj,100\n,200\n", "m.csv, line 3: no mesh path"),
    ("path,quads\na.obj,many\n", "m.csv, line 2: quads must be a whole number, got 'many'"),
    ("path,colour\na.obj,red\n", "m.csv, line 2: unknown option 'colour'"),
    ("path,interpolation\na.obj,bilinear\n", "interpolation must be one of two-stage, single, image"),
    ("path,ransac\na.obj,maybe\n", "ransac must be true or false"),
    ("path,out\na.obj,elsewhere\n", "unknown option 'out'"),
])
def test_csv_manifest_errors_name_file_and_line(tree, text, message):
    m = tree / "m.csv"
    m.write_text(text)
    with pytest.raises(InputError, match=None) as exc:
        read_manifest(str(m))
    assert message in str(exc.value) and "\n" not in str(exc.value)


@pytest.mark.parametrize("text, message", [
    ('{"path": "a.obj"}\n{"quads": 100}\n', "m.jsonl, line 2: no mesh path"),
    ('{"path": "a.obj"}\n{"path": "b.ply", \n', "m.jsonl, line 2: not a JSON object"),
    ('["a.obj"]\n', "m.jsonl, line 1: not a JSON object"),
    ('{"path": "a.obj", "quads": 1.5}\n', "line 1: quads must be a whole number, got '1.5'"),
])
def test_jsonl_manifest_errors_name_file_and_line(tree, text, message):
    m = tree / "m.jsonl"
    m.write_text(text)
    with pytest.raises(InputError) as exc:
        read_manifest(str(m))
    assert message in str(exc.value)


def test_folders_recursive_names_unique_output_folder_and_hidden_left_out(tree):
    args = batch_args(str(tree), "-o", str(tree / "out"), "--prior", "smooth")
    jobs = collect_jobs([str(tree), str(tree / "a.obj")], str(tree / "out"), base_run_args(args))
    # sorted, sub-folders after the files; a.obj listed twice runs once; out/ and .hidden/ skipped
    assert [j.input for j in jobs] == [str(tree / "a.obj"), str(tree / "b.ply"), str(tree / "sub" / "a.obj"),
                                       str(tree / "sub" / "c.STL")]
    assert [j.name for j in jobs] == ["a", "b", "a-2", "c"]
    assert [j.args.out for j in jobs] == [str(tree / "out" / n) for n in ("a", "b", "a-2", "c")]
    assert all(j.args.mesh == j.input and j.args.prior == "smooth" for j in jobs)


def test_manifest_options_override_the_batch_and_change_the_options_hash(tree):
    m = tree / "m.csv"
    m.write_text("path,name,quads,time_limit\na.obj,x,300,\na.obj,y,,5\nb.ply,results.jsonl,,\n")
    args = batch_args(str(m), "-o", "o", "--prior", "curvature", "--scale", "20")
    jobs = collect_jobs([str(m)], str(tree / "o"), base_run_args(args))
    x, y, z = jobs
    assert (x.args.quads, x.args.scale) == (300, None)  # --quads of the row replaces the batch's --scale
    assert (y.args.quads, y.args.scale, y.args.time_limit) == (None, 20.0, 5.0)
    assert z.name == "results.jsonl-2"  # a mesh folder never shadows OUT's own files
    assert x.options_hash != y.options_hash
    # the time limit is not part of the hash: a resume with another limit keeps finished meshes
    y2 = argparse.Namespace(**vars(y.args))
    y2.time_limit = 600.0
    assert options_hash(y2) == y.options_hash
    y2.resolution = 512
    assert options_hash(y2) != y.options_hash


def test_unique_names_case_insensitive():
    assert unique_names(["Chair", "chair", "chair-2", "summary.html"]) == ["Chair", "chair-2", "chair-2-2",
                                                                            "summary.html-2"]


def test_input_errors(tree, capsys):
    assert main(["batch", str(tree / "missing.obj"), "-o", str(tree / "o"), "--prior", "smooth"]) == 2
    assert "input not found" in capsys.readouterr().err
    assert main(["batch", str(tree / "notes.txt"), "-o", str(tree / "o"), "--prior", "smooth"]) == 2
    assert "neither a mesh" in capsys.readouterr().err
    (tree / "empty").mkdir()
    assert main(["batch", str(tree / "empty"), "-o", str(tree / "o"), "--prior", "smooth"]) == 2
    assert "holds no mesh files" in capsys.readouterr().err
    assert main(["batch", str(tree / "a.obj"), "-o", str(tree / "o")]) == 2  # every mesh needs a prior
    assert "--prior is required" in capsys.readouterr().err
    assert main(["batch", str(tree / "a.obj"), "-o", str(tree / "o"), "--prior", "smooth", "--jobs", "0"]) == 2
    assert "--jobs must be at least 1" in capsys.readouterr().err
    m = tree / "m.csv"
    m.write_text("path,prior\na.obj,wireframe\n")  # the wireframe prior needs a reference
    assert main(["batch", str(m), "-o", str(tree / "o"), "--prior", "smooth"]) == 2
    err = capsys.readouterr().err
    assert "m.csv:2: the wireframe prior needs --reference" in err and err.count("\n") == 1
    assert not (tree / "o").exists()  # nothing ran


def test_python_api_rejects_unknown_options(tree):
    import crosslift

    with pytest.raises(InputError, match="unknown option.*colour"):
        crosslift.batch(str(tree / "a.obj"), str(tree / "o"), prior="smooth", colour="red")


def test_results_file_appends_rows_and_ignores_a_torn_last_line(tmp_path):
    rf = ResultsFile(tmp_path / "results.jsonl")
    assert rf.read() == []
    rf.append({"name": "a", "status": "ok", "sj_mean": 0.97})
    rf.append({"name": "b", "status": "failed", "sj_mean": float("nan")})
    rf.close()
    with open(rf.path, "a") as fh:
        fh.write('{"name": "c", "sta')  # a crash in the middle of a line
    rows = rf.read()
    assert [r["name"] for r in rows] == ["a", "b"] and rf.torn == 1
    assert rows[1]["sj_mean"] is None  # NaN is not JSON
    rf.reset(rows[:1])
    assert [r["name"] for r in rf.read()] == ["a"] and rf.torn == 0


def test_summary_escapes_and_histograms(tmp_path):
    rows = [{"name": "<b>x</b>", "status": "failed", "error": "bad <script>alert(1)</script> & more", "input": "i"},
            {"name": "y", "status": "ok", "quads": 100, "sj_mean": 0.95, "iv_pct": 3.0, "seconds": 1.0},
            {"name": "z", "status": "ok", "quads": 120, "sj_mean": 0.97, "iv_pct": 5.0, "seconds": 2.0}]
    path = write_summary_html(tmp_path / "s.html", rows, title="t & <t>")
    text = open(path).read()
    assert "<script>" not in text and "&lt;script&gt;" in text and "&lt;b&gt;x&lt;/b&gt;" in text
    assert "t &amp; &lt;t&gt;" in text and text.count("<svg") == 3
    svg = histogram_svg([0.95, 0.97], "SJ", bins=2)
    assert svg.count("<rect") == 2 and "(n = 2)" in svg
    assert "no values" in histogram_svg([], "SJ")
    table = summary_table(rows)
    assert "3 meshes: 2 ok, 1 failed" in table and "mean SJ 0.9600" in table
    assert json.loads(json.dumps(rows))  # rows stay JSON
    assert os.path.getsize(path) > 500


def test_config_file_sets_the_run_options_of_a_batch(tree, capsys):
    cfg = tree / "c.toml"
    cfg.write_text('prior = "wireframe"\nquads = 100\n')
    assert main(["batch", str(tree / "a.obj"), "-o", str(tree / "o"), "--config", str(cfg)]) == 2
    assert "the wireframe prior needs --reference" in capsys.readouterr().err  # the config's prior
    cfg.write_text('prior = "smooth"\ncolour = "red"\n')
    assert main(["batch", str(tree / "a.obj"), "-o", str(tree / "o"), "--config", str(cfg)]) == 2
    assert "unknown option(s) in config file" in capsys.readouterr().err


def test_remove_partial_files_only_takes_atomic_write_leftovers(tmp_path):
    from crosslift.batch.worker import remove_partial_files

    (tmp_path / "views").mkdir()
    for name in (".quads.obj.k2j3.tmp", "views/.front_field.png.x.tmp", "quads.obj", ".ray-attempts", "a.tmp"):
        (tmp_path / name).write_text("x")
    assert remove_partial_files(tmp_path) == 2
    left = sorted(str(p.relative_to(tmp_path)) for p in tmp_path.rglob("*") if p.is_file())
    assert left == [".ray-attempts", "a.tmp", "quads.obj"]
