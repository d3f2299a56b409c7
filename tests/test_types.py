"""The closed sets of `warpbump.types`: one table per family, and device ids with no catch-all."""

from __future__ import annotations

import inspect
import re

import numpy as np
import pytest

from warpbump import types
from warpbump.kernels import bake as bake_kernels
from warpbump.kernels import shade as shade_kernels
from warpbump.types import (
    MODES,
    BakePolicy,
    BakePolicyId,
    InputError,
    MapName,
    ShadingMode,
    ShadingModeId,
    ShadowKind,
    Shadows,
    kernel_id,
)


def test_every_mode_has_one_row():
    assert list(MODES) == list(ShadingMode)
    for mode, info in MODES.items():
        assert MapName.HEIGHT in info.reads, mode  # the renderer builds its surface from it
        assert len(set(info.reads)) == len(info.reads)
    searching = {m.value for m, info in MODES.items() if info.searches_height}
    assert searching == {
        "parallax",
        "parallax_limited",
        "steep_parallax",
        "pom",
        "relief",
        "displacement_raycast",
    }


def test_the_shading_kernel_names_every_mode_it_draws():
    """Each device id is compared by name in `shade_kernel` (an id nothing names would render as
    some other mode), and the ids are the `ShadingMode` members minus the ground truth, which
    has its own kernel."""
    assert [m.name for m in ShadingModeId] == [m.name for m in ShadingMode if m != ShadingMode.GROUND_TRUTH]
    source = inspect.getsource(shade_kernels.shade_kernel.func)
    named = set(re.findall(r"ShadingModeId\.([A-Z_]+)", source))
    assert named == {m.name for m in ShadingModeId}
    assert "mode >=" not in source and "mode <=" not in source and "mode >" not in source


def test_kernel_ids_translate_only_members_with_an_id():
    assert kernel_id(ShadingModeId, ShadingMode.POM) == ShadingModeId.POM
    assert kernel_id(BakePolicyId, BakePolicy.OUTERMOST) == BakePolicyId.OUTERMOST == 1
    assert kernel_id(ShadowKind, Shadows.SOFT) == ShadowKind.SOFT
    with pytest.raises(InputError, match="ground_truth"):
        kernel_id(ShadingModeId, ShadingMode.GROUND_TRUTH)
    with pytest.raises(InputError, match="auto"):
        kernel_id(ShadowKind, Shadows.AUTO)


def test_an_unknown_mode_is_an_error_before_any_launch():
    from warpbump.config import ShadeConfig
    from warpbump.shading.renderer import _mode, shade_params

    with pytest.raises(InputError, match="unknown shading mode 'cone_stepping'; modes: flat, smooth"):
        _mode("cone_stepping")
    for mode in ShadingMode:  # every member has its id, or (the ground truth) needs none
        params = shade_params(ShadeConfig(mode=mode), 1, mode, False)
        if mode != ShadingMode.GROUND_TRUTH:
            assert params.mode == ShadingModeId[mode.name]


def test_values_are_the_names_users_write():
    assert types.values(MapName) == (
        "normal_tangent",
        "normal_object",
        "height",
        "coverage",
        "miss",
        "horizon",
        "skew",
        "ao",
        "bent_normal_tangent",
        "bent_normal_object",
        "position",
        "curvature",
        "thickness",
        "id",
    )
    optional = {"horizon", "skew", "ao", "bent_normal_tangent", "bent_normal_object"}
    optional |= {"position", "curvature", "thickness", "id"}
    assert set(types.DEFAULT_MAPS) == set(types.values(MapName)) - optional
    assert BakePolicy.NEAREST == "nearest"  # str enums compare equal to what a scene says
    assert kernel_id(BakePolicyId, BakePolicy("nearest")) == 0


def test_the_bake_kernel_compares_the_policy_enum():
    source = inspect.getsource(bake_kernels)
    assert "BakePolicyId.OUTERMOST" in source and "POLICY_" not in source
    assert np.int32(BakePolicyId.OUTERMOST) == 1
