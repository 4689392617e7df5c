"""The viewer's layout (a Rerun blueprint) for evolve's recording and for replays."""

from __future__ import annotations

from typing import Any

from ..config import TaskSpec
from . import entities as E
from .drawing import GRAPH_SCALE


def _plot(name: str, origin: str, contents: Any = "$origin/**", window: Any = None) -> Any:
    """A time-series view with its own x axis (Rerun links them all by default, which would
    squeeze the statistics into the behaviour plots' window)."""
    import rerun.blueprint as rrb

    if window is None:  # the whole timeline
        shown = rrb.TimeRange(start=rrb.TimeRangeBoundary.infinite(),
                              end=rrb.TimeRangeBoundary.infinite())
    else:
        shown = window.range
    return rrb.TimeSeriesView(name=name, origin=origin, contents=contents,
                              axis_x=rrb.TimeAxis(link="Independent", view_range=shown),
                              time_ranges=[window] if window is not None else None)


def default_blueprint(spec: TaskSpec, index: str = E.GENERATION) -> Any:
    """Arena, network and summary on top. For evolution (index `generation`, the timeline the
    viewer opens on) the statistics below, on the generation axis, with the replay's behaviour
    plots in a second tab (they need the `step` timeline); for a replay (index
    `start`) the behaviour below, on the step timeline it opens on."""
    import rerun.blueprint as rrb
    from rerun.blueprint import archetypes as rba

    pad = spec.layout.outer_half * 1.04
    # origin "/" so that the flip logged at /arena applies (a view's origin is its own frame)
    arena = rrb.Spatial2DView(name="arena", origin="/", contents=[E.ARENA_ALL],
                              visual_bounds=rrb.VisualBounds2D(x_range=[-pad, pad],
                                                               y_range=[-pad, pad]))
    g_pad = 1.38 * GRAPH_SCALE
    no_forces = {"force_link": rba.ForceLink(enabled=False),
                 "force_many_body": rba.ForceManyBody(enabled=False),
                 "force_position": rba.ForcePosition(enabled=False),
                 "force_collision_radius": rba.ForceCollisionRadius(enabled=False),
                 "force_center": rba.ForceCenter(enabled=False)}
    graph = rrb.GraphView(name="network (graph)", origin=E.NETWORK_GRAPH,
                          visual_bounds=rrb.VisualBounds2D(x_range=[-g_pad, g_pad],
                                                           y_range=[-g_pad, g_pad]), **no_forces)
    drawing = rrb.Spatial2DView(name="network (weights, biases)", origin=E.NETWORK_DRAWING)
    window = rrb.VisibleTimeRange(E.STEP, start=rrb.TimeRangeBoundary.cursor_relative(
        seq=-spec.steps), end=rrb.TimeRangeBoundary.cursor_relative(seq=0))
    behaviour = [_plot("proximity (step)", E.BEHAVIOUR_PROXIMITY, window=window)]
    if spec.uses_light:
        behaviour.append(_plot("light (step)", E.BEHAVIOUR_LIGHT, window=window))
    behaviour.append(_plot("motors (step)", E.BEHAVIOUR_MOTORS, window=window))
    if index == E.GENERATION:
        side = rrb.TextDocumentView(name="summary", origin=E.SUMMARY)
        evolution = rrb.Horizontal(
            _plot("fitness (generation)", E.EVOLUTION_FITNESS),
            _plot("network size (generation)", E.EVOLUTION_SIZE),
            _plot("evaluations / s", E.EVOLUTION, [E.EVOLUTION_EVALS_PER_S]),
            _plot("population", E.EVOLUTION, [E.EVOLUTION_POPULATION]),
            column_shares=[3, 3, 2, 2], name="evolution (timeline generation)")
        bottom = rrb.Tabs(evolution, rrb.Horizontal(*behaviour, name="replays (timeline step)"),
                          active_tab=0)
        timeline = E.GENERATION
    else:
        side = rrb.Vertical(rrb.TextDocumentView(name="summary", origin=E.SUMMARY),
                            _plot("fitness per start", E.REPLAY), row_shares=[2, 1])
        bottom = rrb.Horizontal(*behaviour, _plot("reward (step)", E.BEHAVIOUR_REWARD,
                                                  window=window))
        timeline = E.STEP
    return rrb.Blueprint(
        rrb.Vertical(rrb.Horizontal(arena, graph, drawing, side, column_shares=[1, 1, 1, 1]),
                     bottom, row_shares=[3, 2]),
        # 25 steps/s: a 40 ms control period plays at the robot's own speed
        rrb.TimePanel(timeline=timeline, state="collapsed",
                      fps=1.0 / spec.robot.control_period),
        collapse_panels=True)
