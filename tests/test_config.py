"""`warpbump.config`: settings validated where they are made, closed sets normalised, and the
CLI flags built from the same settings as the scene tables."""

from __future__ import annotations

import dataclasses

import pytest

from warpbump.cli.main import build_parser
from warpbump.config import BakeConfig, Camera, Light, ShadeConfig, settings_of
from warpbump.types import GreenConvention, InputError, ShadingMode


@pytest.mark.parametrize(
    ("make", "fragment"),
    [
        (lambda: BakeConfig(size=0), "at least 1×1"),
        (lambda: BakeConfig(samples=3), "samples"),
        (lambda: BakeConfig(front=0.0), "search distance front must be > 0"),
        (lambda: BakeConfig(rear=float("nan")), "search distance rear"),
        (lambda: BakeConfig(policy="closest"), "policy must be one of nearest, outermost"),
        (lambda: BakeConfig(high_normals="vertex"), "high_normals must be one of auto, smooth, face"),
        (lambda: BakeConfig(maps=("normals",)), "unknown map 'normals'"),
        (lambda: BakeConfig(maps=()), "no maps"),
        (lambda: BakeConfig(padding=-1), "padding must be ≥ 0"),
        (lambda: BakeConfig(horizon_distance=0), "horizon_distance"),
        (lambda: BakeConfig(threads=0), "threads must be ≥ 1"),
        (lambda: BakeConfig(green="opengl"), "green must be one of gl, dx"),
        (lambda: BakeConfig(height_range=0), "height_range must be"),
        (lambda: BakeConfig(height_range="100.5"), "height_range must be"),
        (lambda: BakeConfig(height_range="0.1,-0.1"), "MIN < MAX"),
        (lambda: BakeConfig(height_range=(0.0, 1.0, 2.0)), "height_range must be"),
        (lambda: BakeConfig(height_range="wide"), "height_range must be"),
        (lambda: BakeConfig(height_range=True), "height_range must be"),
        (lambda: BakeConfig(ray_normals="split"), "ray_normals must be one of averaged, mesh"),
        (lambda: BakeConfig(tangent_basis="quads"), "tangent_basis must be one of auto, file"),
        (lambda: ShadeConfig(mode="cone"), "mode must be one of flat, smooth"),
        (lambda: ShadeConfig(steps_min=9, steps_max=8), "steps_min ≤ steps_max"),
        (lambda: ShadeConfig(horizon_soft=2.0), "horizon_soft must be ≤ 1.5708"),
        (lambda: ShadeConfig(ambient=(0.1, -0.1, 0.1)), "ambient must be three numbers ≥ 0"),
        (lambda: ShadeConfig(toksvig=1), "toksvig must be true or false"),
        (lambda: Camera(position=(1, 1, 1), target=(1, 1, 1)), "position and target must differ"),
        (lambda: Camera(width=0), "width, height and samples"),
        (lambda: Light(direction=(0, 0, 0)), "light direction must not be zero"),
    ],
)
def test_bad_settings_are_refused_where_they_are_made(make, fragment):
    with pytest.raises(InputError, match=fragment.replace("(", r"\(").replace(")", r"\)")):
        make()


def test_height_ranges_are_read_in_every_spelling():
    """The CLI's strings and the scene's numbers and pairs give one canonical value."""
    for given, canonical in [
        ("auto", "auto"), (" auto ", "auto"), ("99.5", 99.5), (99.5, 99.5), (100, 100.0),
        ("-0.05,0.07", (-0.05, 0.07)), ((-0.05, 0.07), (-0.05, 0.07)), ([-1, 2], (-1.0, 2.0)),
    ]:  # fmt: skip
        assert BakeConfig(height_range=given).height_range == canonical, given


def test_closed_sets_are_normalised_to_their_members():
    assert ShadeConfig(mode="pom") == ShadeConfig(mode=ShadingMode.POM)
    assert ShadeConfig(mode="pom").mode is ShadingMode.POM
    assert BakeConfig(green="dx").green is GreenConvention.DX
    assert dataclasses.replace(BakeConfig(), green="dx") == BakeConfig(green=GreenConvention.DX)


@pytest.mark.parametrize(("command", "config"), [("bake", BakeConfig), ("shade", ShadeConfig)])
def test_every_flagged_setting_is_a_flag_of_its_command(command, config):
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command").choices[command]
    flags = {s for action in sub._actions for s in action.option_strings}
    for f in settings_of(config):
        if f.flag is not None:
            assert f.flag in flags, f.name
            action = next(a for a in sub._actions if f.flag in a.option_strings)
            assert action.dest == f.name and action.default is None  # None: the config's default


def test_a_setting_on_by_default_can_be_switched_off_from_the_command_line():
    """`macro_shadows` defaults to on: `--no-macro-shadows` turns it off, `--macro-shadows` and
    no flag leave the config's default."""
    from warpbump.cli.common import given_settings

    parser = build_parser()
    for argv, want in (([], True), (["--macro-shadows"], True), (["--no-macro-shadows"], False)):
        args = parser.parse_args(["shade", "m.obj", "--maps", "d", "--out", "o.png", *argv])
        assert ShadeConfig(**given_settings(args, ShadeConfig)).macro_shadows is want, argv
