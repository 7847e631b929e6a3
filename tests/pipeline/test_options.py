"""The option table: typed groups, the flags and config keys made from it, old names."""

import argparse
import dataclasses
import warnings

import numpy as np
import pytest

from crosslift.cli import build_parser, main
from crosslift.cli.options import check_options, from_args, parser_specs, run_specs
from crosslift.errors import InputError
from crosslift.pipeline.options import (
    FIELD_GROUPS,
    FieldOptions,
    QuadOptions,
    SolveOptions,
    ViewOptions,
    specs,
)


def test_field_options_take_names_and_groups_and_read_through_the_groups():
    o = FieldOptions(resolution=512, lambda_c=2.0)
    assert o.view.resolution == o.resolution == 512 and o.solve.lambda_c == 2.0
    g = FieldOptions(view=ViewOptions(resolution=256), solve=SolveOptions(seed=3))
    assert (g.resolution, g.seed, g.lambda_s) == (256, 3, 1.0)
    o.up = "z"
    assert o.view.up == "z"
    assert FieldOptions(**o.to_dict()) == o and FieldOptions.from_dict(o.to_dict()) == o
    assert o.with_options(seed=5).seed == 5 and o.seed == 0  # a copy
    # the groups hold every option once
    names = [f.name for cls in FIELD_GROUPS.values() for f in dataclasses.fields(cls)]
    assert len(names) == len(set(names)) == len(FieldOptions.names())


def test_unknown_field_option_is_a_type_error():
    with pytest.raises(TypeError, match="resolutoin"):
        FieldOptions(resolutoin=512)
    with pytest.raises(AttributeError):
        FieldOptions().resolutoin  # noqa: B018


@pytest.mark.parametrize("kw, flag", [({"resolution": 8}, "--resolution"), ({"lambda_s": float("nan")}, "--lambda-s"),
                                      ({"structure_window": 10}, "--structure-window"),
                                      ({"geometry_low": 0.6}, "low < high")])
def test_validate_names_the_flag(kw, flag):
    with pytest.raises(InputError, match=flag):
        FieldOptions(**kw).validate()


def test_old_quad_names_work_with_a_deprecation_warning():
    with pytest.warns(DeprecationWarning, match="target_quads"):
        q = QuadOptions.from_dict({"target_quads": 300})
    assert q.quads == 300
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert QuadOptions.from_dict({"quads": 300}).quads == 300
    with pytest.raises(TypeError, match="quad option"):
        QuadOptions.from_dict({"qauds": 3})
    with pytest.raises(InputError, match="not both"):
        QuadOptions(scale=8, quads=100).validate()


def test_every_option_of_the_table_is_a_flag_of_run_and_back():
    p = build_parser()
    args = p.parse_args(["run", "m.obj"])
    table = run_specs()
    for cls in (FieldOptions, QuadOptions):
        for s in specs(cls):
            assert s.dest in table, s.dest
            assert hasattr(args, s.dest), s.flag
    # the library's defaults come back from the flags' defaults
    assert from_args(FieldOptions, args).validate() == FieldOptions().validate()
    q = from_args(QuadOptions, args)
    assert q == QuadOptions()
    # options only the library takes are no flags
    assert "feature_edges" not in table and "n" not in table


def test_flags_reach_the_typed_options():
    p = build_parser()
    args = p.parse_args(["run", "m.obj", "--no-curl-reduction", "--no-refine-lines", "--magnitude-threshold", "0.2",
                         "--quads", "500", "--ransac-subset", "3"])
    f, q = from_args(FieldOptions, args), from_args(QuadOptions, args)
    assert f.refine_lines is False and f.magnitude_threshold == 0.2 and f.ransac_subset == 3
    assert q.curl_reduction is False and q.quads == 500
    assert from_args(FieldOptions, p.parse_args(["run", "m.obj", "--refine-lines"])).refine_lines is True


def test_config_values_are_checked_against_the_same_table():
    commands: dict = {}
    build_parser(commands)
    table = parser_specs(commands["run"])
    assert check_options(table, {"lambda_s": "2", "views": 4}, source="c.toml") == {"lambda_s": 2.0, "views": "4"}
    with pytest.raises(InputError, match="'no-quads' in config file c.toml is a switch"):
        check_options(table, {"no_quads": "no"}, source="c.toml")
    with pytest.raises(InputError, match="--resolution"):
        check_options(table, {"resolution": 8})


def test_unknown_config_key_is_refused_in_one_line(tmp_path, capsys):
    cfg = tmp_path / "c.toml"
    cfg.write_text("lambda-z = 2\n")
    assert main(["run", str(tmp_path / "m.obj"), "--config", str(cfg)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "lambda_z" in err


def test_the_run_and_field_commands_do_not_import_each_other():
    import inspect

    import crosslift.cli.field_cmd as field_cmd
    import crosslift.cli.run_cmd as run_cmd

    assert "run_cmd" not in inspect.getsource(field_cmd) and "field_cmd" not in inspect.getsource(run_cmd)


def test_parser_specs_of_a_plain_parser_is_empty():
    assert parser_specs(argparse.ArgumentParser()) == {}


@pytest.mark.parametrize("name, on", [("flux", True), ("sd", True), ("gemini", True), ("openai", True),
                                      ("wireframe", False), ("texture", False), ("images", False)])
def test_view_ransac_is_on_by_default_for_the_generative_priors_only(name, on):
    from crosslift.pipeline.guided import use_ransac
    from crosslift.priors.base import prior_class

    cls = prior_class(name)  # the class alone: no model is loaded
    assert use_ransac(FieldOptions(), cls) is on
    assert use_ransac(FieldOptions(ransac=True), cls) is True
    assert use_ransac(FieldOptions(ransac=False), cls) is False


def test_ransac_flags_and_bad_values():
    from crosslift.pipeline.guided import use_ransac

    assert FieldOptions().ransac == "auto" and use_ransac(FieldOptions()) is False
    with pytest.raises(InputError, match="ransac is true, false or 'auto'"):
        FieldOptions(ransac="maybe").validate()
    for bad, msg in ((dict(fine_window=4), "--fine-window must be 0 or an odd"),
                     (dict(balance_families=-1.0), "--balance-families must be >= 0"),
                     (dict(dense_closeups=-1), "--dense-closeups must be >= 0")):
        with pytest.raises(InputError, match=msg):
            FieldOptions(**bad).validate()


def test_family_balance_only_for_priors_that_draw_a_layout(monkeypatch):
    """The balance of line families weighs a wireframe's pixels, never a texture's own lines."""
    from types import SimpleNamespace

    import crosslift.pipeline.guided as guided
    from crosslift.field.directions import ImageDirections
    from crosslift.pipeline.options import FieldOptions
    from crosslift.priors.texture import TexturePrior
    from crosslift.priors.wireframe import WireframePrior

    got = []
    monkeypatch.setattr(guided, "back_project", lambda V, F, raster, d, basis=None, pixel_weights=None:
                        got.append(pixel_weights) or "bp")
    cols = np.arange(32) % 8
    d = np.where(np.broadcast_to(cols < 6, (32, 32)), 1.0 + 0j, np.exp(1j * np.radians(70.0)))
    dirs = ImageDirections(np.ones((32, 32), bool), d, np.ones((32, 32)), np.ones((32, 32)), {})
    mesh = SimpleNamespace(V=np.zeros((3, 3)), F=np.zeros((1, 3), int))
    render = SimpleNamespace(views=[SimpleNamespace(raster=None)])
    guidance = SimpleNamespace(view=[0], images=[None])
    opts = FieldOptions()
    assert opts.balance_families > 0
    for prior in (WireframePrior.__new__(WireframePrior), TexturePrior()):
        guided.backproject_stage(mesh, render, guidance, [dirs], opts=opts, prior=prior)
    wire, texture = got
    assert wire is not None and wire.std() > 0.1  # the sparse 70-degree family weighs more
    assert texture is None  # every kept pixel alike
