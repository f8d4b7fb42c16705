"""Rerun logging of the stack: one recording of the world as simulated, from every process.

The sink (:class:`Viz`, :class:`VizConfig`), the layout (:func:`blueprint`), the tracks' lanes
(:func:`lanes_of`) and the merge of per-process parts (:func:`merge_parts`). It imports only
numpy, Rerun and :mod:`bus`; the sim's PyBullet-side logging is :mod:`sim.world_viz`.
"""

from viz._log import (  # noqa: F401
    APPLICATION_ID,
    PLAN_COLORS,
    TIMELINE,
    VIZ_MODES,
    WALL_TIMELINE,
    Lane,
    LinkShapes,
    Viz,
    VizConfig,
    blueprint,
    lanes_of,
    merge_parts,
    rerun_command,
)

__all__ = ["APPLICATION_ID", "PLAN_COLORS", "TIMELINE", "VIZ_MODES", "WALL_TIMELINE", "Lane",
           "LinkShapes", "Viz", "VizConfig", "blueprint", "lanes_of", "merge_parts",
           "rerun_command"]
