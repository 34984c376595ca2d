"""Figures: regions drawn as their outlines in the palette's colours (pixels of the Agg canvas)."""

from __future__ import annotations

import numpy as np
import pytest

from pibb_tl import palette, plots
from pibb_tl.regions import Box, Cylinder, Sphere
from pibb_tl.task import Task


def _canvas(draw, limits):
    """Draw on a bare 400x400 px axes (no grid, no frame) and return the pixels and the data->pixel map."""
    plt = plots.pyplot()
    fig = plt.figure(figsize=(4, 4), dpi=100)
    ax = fig.add_axes((0, 0, 1, 1))
    ax.set_axis_off()
    draw(ax)
    ax.set_xlim(*limits)
    ax.set_ylim(*limits)
    fig.canvas.draw()
    rgba = np.asarray(fig.canvas.buffer_rgba())[..., :3].astype(int)
    H = rgba.shape[0]

    def pixel(points):
        xy = ax.transData.transform(points)
        return np.c_[H - 1 - np.floor(xy[:, 1]), np.floor(xy[:, 0])].astype(int)

    plt.close(fig)
    return rgba, pixel


@pytest.mark.parametrize("region, axes", [
    (Sphere((0.1, -0.2), 0.5), (0, 1)),
    (Box((0.0, 0.2, 0.3), (0.6, 0.3, 0.4)), (0, 2)),
    (Cylinder((0.0, 0.0, 0.1), 0.4, 0.7), (0, 1)),
    (Cylinder((0.0, 0.0, 0.1), 0.4, 0.7), (1, 2)),
])
def test_a_region_is_filled_exactly_where_it_is(region, axes):
    """Oracle: the signed distance. Points inside (by 2 px) have the alpha-blended palette colour, points
    outside (by 2 px) the white background."""
    colour = palette.REGIONS[2]
    rgba, pixel = _canvas(lambda ax: plots.draw_region(ax, region, colour=colour.hex, label=None, axes=axes),
                          (-1.0, 1.0))
    u, v = np.meshgrid(np.linspace(-0.95, 0.95, 40), np.linspace(-0.95, 0.95, 40))
    plane = np.c_[u.ravel(), v.ravel()]
    P = np.tile(np.asarray(region.center, float), (len(plane), 1))
    P[:, list(axes)] = plane
    sd = region.signed_distance(P)
    margin = 2 * 2.0 / 400  # 2 px in metres
    want = 0.65 * 255 + 0.35 * np.array(colour.rgb255)  # alpha 0.35 over white
    got = rgba[tuple(pixel(plane).T)]
    inside, outside = sd < -margin, sd > margin
    assert inside.sum() > 50 and outside.sum() > 50
    np.testing.assert_allclose(got[inside], np.broadcast_to(want, got[inside].shape), atol=2)
    assert (got[outside] == 255).all()


def test_trajectory_plot_uses_the_palette_and_the_outlines(tmp_path, monkeypatch):
    figures = []
    save = plots.save_figure
    monkeypatch.setattr(plots, "save_figure", lambda fig, path: (figures.append(fig), save(fig, path))[1])
    task = Task.from_dict({
        "name": "t3", "dimension": 3, "start": [0, 0, 0], "goal": [1, 1, 1], "duration": 2.0, "dt": 0.02,
        "formula": "F A & F C & G !O",
        "regions": {"A": {"shape": "sphere", "center": [0.5, 0.5, 0.5], "radius": 0.1},
                    "C": {"shape": "cylinder", "center": [0.2, 0.7, 0.4], "radius": 0.1, "half_height": 0.2}},
        "obstacles": {"O": {"shape": "box", "center": [0.7, 0.3, 0.5], "half_size": [0.1, 0.15, 0.2]}},
    })
    out = plots.plot_trajectories(task, np.linspace(task.start, task.goal, 20), tmp_path / "t.png")
    assert out.is_file() and out.stat().st_size > 1000
    (fig,) = figures
    views = [(0, 1), (0, 2), (1, 2)]
    assert len(fig.axes) == 3
    colours = palette.region_colours(task.regions, task.obstacles)
    assert colours["O"] == palette.OBSTACLE and colours["A"] == palette.REGIONS[0] and colours["C"] == palette.REGIONS[1]
    from matplotlib.colors import to_rgba

    for ax, view in zip(fig.axes, views):
        assert len(ax.patches) == len(task.regions)
        for patch, (name, region) in zip(ax.patches, task.regions.items()):
            np.testing.assert_allclose(patch.get_facecolor(), to_rgba(colours[name].hex, plots.REGION_ALPHA))
            np.testing.assert_allclose(patch.get_xy(), region.footprint(axes=view))


@pytest.mark.parametrize("name", ["ur5e-reagent", "case2-prefer-b"])
def test_the_goal_regions_name_clears_the_goal_star_and_the_human_workspace_is_named(name, monkeypatch, tmp_path):
    from pathlib import Path

    from pibb_tl.task import load_task

    figures = []
    monkeypatch.setattr(plots, "save_figure", lambda fig, path: figures.append(fig) or Path(path))
    task = load_task(name)
    plots.plot_trajectories(task, task.dmp.positions(np.zeros(task.n_params)), tmp_path / "t.png")
    fig = figures[0]
    ax = fig.axes[0]
    renderer = fig.canvas.get_renderer()
    texts = {t.get_text(): t for t in ax.texts}
    star = ax.transData.transform(task.goal[:2])
    box = texts["G"].get_window_extent(renderer)
    # the star (12 pt: 10 px at the canvas' 100 dpi) lies wholly outside the label's box
    gap = max(box.x0 - star[0], star[0] - box.x1, box.y0 - star[1], star[1] - box.y1)
    assert gap > 5.0, (box, star)
    others = [r for n, r in task.regions.items() if n != "G"]
    for n, r in zip([n for n in task.regions if n != "G"], others):  # labels without a marker stay centred
        np.testing.assert_allclose(texts[n].xy, r.center[:2])
    if task.human_workspace is None:
        assert "human workspace" not in texts
    else:
        corner = texts["human workspace"].xy
        outline = task.human_workspace.footprint()
        assert corner == (outline[:, 0].min(), outline[:, 1].max())
        inside = texts["human workspace"].get_window_extent(renderer)
        x0, y0 = ax.transData.transform((outline[:, 0].min(), outline[:, 1].min()))
        x1, y1 = ax.transData.transform((outline[:, 0].max(), outline[:, 1].max()))
        assert x0 <= inside.x0 and inside.y1 <= y1 + 0.5 and inside.y0 >= y0  # in the shaded area, from its corner
    for f in figures:
        plots.pyplot().close(f)
