"""The parameter dataclasses: each field declared once, and the CLI, the config and the report all know it."""

import dataclasses
import math

import numpy as np
import pytest

from texfuse import TexfuseError
from texfuse.cli import build_parser
from texfuse.config import job_from_options, options_from_table, schema
from texfuse.params import (STAGES, FusionParams, MappingParams, MeshParams, RenderParams, Spec, check_value,
                            fields_of, show)

#: which subcommands take each stage's options
COMMANDS = {"mesh": ("run", "map"), "fusion": ("run", "fuse", "map"), "mapping": ("run", "map"),
            "render": ("run", "render")}


def _options(command):
    parser = build_parser()
    sub = next(a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction").choices[command]
    return {opt: a.dest for a in sub._actions for opt in a.option_strings}


@pytest.mark.parametrize("section", sorted(STAGES))
def test_every_field_is_an_option_of_its_commands_and_a_config_key(section):
    cls = STAGES[section]
    keys = schema()
    for command in COMMANDS[section]:
        options = _options(command)
        for f in fields_of(cls):
            spec = f.metadata["spec"]
            assert options.get(spec.option(f.name)) == f.name, f"{command} lacks {spec.option(f.name)}"
    for f in fields_of(cls):
        assert keys[f.name][0] == section and keys[f.name][2] is cls
        # the default written in a config comes back as the default
        default = f.default if f.default is not None else None
        if default is None:
            continue
        value = list(default) if isinstance(default, tuple) else default
        got = options_from_table({section: {f.name: value}}, "test")[f.name]
        assert got == default, f.name


def test_the_config_and_the_command_line_give_the_same_params():
    table = {"fusion": {"min_region": 40, "distances": [1, 2], "align": "none"},
             "render": {"size": "64x48", "background": [1, 2, 3], "light": ["dir:0,0,-1"]},
             "mapping": {"outside_color": "none", "texel_scale": 0.5}, "primitive": "cube"}
    job = job_from_options(options_from_table(table, "test"))
    assert job.fusion == FusionParams(min_region=40, distances=(1.0, 2.0))
    assert job.render == RenderParams(size=(64, 48), background=(1, 2, 3))
    assert job.mapping == MappingParams(texel_scale=0.5) and job.lights == ("dir:0,0,-1",)
    assert job.mesh == MeshParams(primitive="cube")


def test_hand_worked_conversions():
    assert RenderParams(size="1024x768").size == (1024, 768)
    assert RenderParams(size=300).size == (300, 300)
    assert RenderParams(ambient=0.25).ambient == (0.25, 0.25, 0.25)
    assert RenderParams(background="10,20,30").background == (10.0, 20.0, 30.0)
    assert RenderParams(background=["10", "20", "30"]).background == (10.0, 20.0, 30.0)
    assert FusionParams(min_region="7").min_region == 7
    assert FusionParams(smooth_passes=3.0).smooth_passes == 3
    assert MappingParams(texel_scale="cover").texel_scale == "cover"
    assert MappingParams(texel_scale="0.5").texel_scale == 0.5
    assert FusionParams(align="none").align is None
    assert dataclasses.asdict(FusionParams())["distances"] == (1.0,)
    assert FusionParams().asdict()["distances"] == [1.0]


@pytest.mark.parametrize("cls, kwargs, message", [
    (FusionParams, dict(smooth_passes=2.5), "`smooth_passes` must be an integer in 0..100, got 2.5"),
    (FusionParams, dict(seg_levels=np.int64(0)), "`seg_levels` must be an integer in 1..255, got 0"),
    (FusionParams, dict(feather=np.float64(-1.0)), "`feather` must be a finite number in 0..256, got -1.0"),
    (FusionParams, dict(select="best"), "`select` must be one of both, contrast, entropy, got 'best'"),
    (FusionParams, dict(min_region=True), "`min_region` must be an integer >= 0 or auto, got True"),
    (FusionParams, dict(distances=[]), "`distances` must be one or more finite numbers in 0..1024, got []"),
    (MappingParams, dict(tol=1), "`tol` must be a finite number > 1 and <= 1000000, got 1"),
    (MappingParams, dict(texel_scale=0), "`texel_scale` must be auto, cover or a number in 1e-100..1e+100, got 0"),
    (MappingParams, dict(texel_scale=1e200), "`texel_scale` must be auto, cover or a number in 1e-100..1e+100, got 1e+200"),
    (MappingParams, dict(mapping="segments", padding=2), "`padding` must be an integer >= 4 for mapping='segments'"),
    (RenderParams, dict(size="0x10"), "`size` must be a size WxH, each side in 1..16384, got '0x10'"),
    (RenderParams, dict(size="big"), "`size` must look like 1024x768, got 'big'"),
    (RenderParams, dict(size=(4096, 4096), ssaa=8), "exceeds 16384 samples per side"),
    (RenderParams, dict(background=(0, 0, 300)), "`background` must be three numbers in 0..255, got (0, 0, 300)"),
    (MeshParams, dict(mesh="a.obj", primitive="cube"), "not both"),
])
def test_bad_values_name_the_parameter_and_print_numbers_as_numbers(cls, kwargs, message):
    with pytest.raises(TexfuseError, match=_escape(message)):
        cls(**kwargs)


def _escape(text):
    import re

    return re.escape(text)


def test_unknown_keyword_is_a_texfuse_error_naming_it():
    from texfuse.pipeline import run

    with pytest.raises(TexfuseError, match=r"`mapping`: unknown parameter `exact_limt`"):
        run([], None, "out", mapping={"exact_limt": 10})


def test_params_are_frozen_and_compare():
    p = FusionParams()
    with pytest.raises(dataclasses.FrozenInstanceError, match="cannot assign"):
        p.mode = "quality"
    assert p == FusionParams() and p != FusionParams(seed="min")
    assert p.replace(seed="min").seed == "min"
    with pytest.raises(TexfuseError, match="`seed`"):
        p.replace(seed="median")


def test_check_value_names_the_callers_own_keyword():
    with pytest.raises(TexfuseError, match="^`levels` must be an integer in 1..255"):
        check_value(FusionParams, "seg_levels", 0, "levels")
    assert check_value(FusionParams, "seg_levels", 5, "levels") == 5


def test_show():
    assert show(np.float64(1.0)) == "1.0" and show(np.int64(3)) == "3" and show("x") == "'x'"
    assert show((np.float64(0.5), 2)) == "(0.5, 2)" and show(math.inf) == "inf"


def test_spec_expected_words():
    assert Spec("int", "", lo=0, hi=8).expected() == "an integer in 0..8"
    assert Spec("float", "", lo=0.0, lo_open=True).expected() == "a finite number > 0"
    assert Spec("choice", "", choices=("a", "b"), optional=True, none_word="none").expected() == \
        "one of a, b or none"
