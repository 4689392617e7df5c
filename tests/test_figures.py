"""The figures draw the arena the simulation uses: ens3_mj.figures.draw_arena from the layout."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import matplotlib.patches as mp  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from ens3_mj.config import load_spec  # noqa: E402
from ens3_mj.figures import fig_paths  # noqa: E402
from ens3_mj.layout import Box, Cylinder  # noqa: E402


@pytest.mark.parametrize("task", ["obstacle", "obstacle_cluttered", "light_moving"])
def test_drawn_arena_is_the_layout(task, tmp_path):
    spec = load_spec(task)
    lay = spec.layout
    out = tmp_path / "paths.png"
    fig = fig_paths(spec, [np.array([[0.0, 0.0], [0.1, 0.05]])], task, out)
    assert out.stat().st_size > 0
    patches = fig.axes[0].patches
    walls = patches[0]
    assert isinstance(walls, mp.Rectangle) and walls.get_width() == lay.size
    assert walls.get_xy() == (-lay.half, -lay.half)
    drawn = patches[1:1 + len(lay.obstacles)]
    for ob, patch in zip(lay.obstacles, drawn, strict=True):
        if isinstance(ob, Cylinder):
            assert isinstance(patch, mp.Circle)
            assert patch.center == ob.pos and patch.radius == ob.radius
        else:
            assert isinstance(ob, Box) and isinstance(patch, mp.Polygon)
            np.testing.assert_allclose(patch.get_xy()[:5], ob.outline(), atol=1e-12)
    rest = patches[1 + len(lay.obstacles):]
    if lay.lamp_motion is not None:
        assert len(rest) == 1 and rest[0].radius == lay.lamp_motion.radius
    else:
        assert rest == []
    stars = [ln for ln in fig.axes[0].lines if ln.get_marker() == "*"]
    assert [tuple(ln.get_xydata()[0]) for ln in stars] == [lamp.pos for lamp in lay.lamps]
