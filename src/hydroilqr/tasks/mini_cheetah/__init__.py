"""Quadruped gait discovery: the Mini Cheetah in receding horizon (Kurtz & Lin, Sec. V-A).

:mod:`~hydroilqr.tasks.mini_cheetah.task` holds the problem (robot and ground, a run's
parameters, the window problems), :mod:`~hydroilqr.tasks.mini_cheetah.gait` the metrics of what a
run did (footfalls, slip, velocity tracking, push recovery), and
:mod:`~hydroilqr.tasks.mini_cheetah.example` the CLI adapter.
"""

from hydroilqr.tasks.mini_cheetah.example import EXAMPLE, MiniCheetahExample
from hydroilqr.tasks.mini_cheetah.gait import gait_metrics, gait_summary
from hydroilqr.tasks.mini_cheetah.task import (
    MiniCheetahBuilder,
    MiniCheetahParams,
    MiniCheetahTask,
    params_from_dict,
)

__all__ = [
    "EXAMPLE",
    "MiniCheetahBuilder",
    "MiniCheetahExample",
    "MiniCheetahParams",
    "MiniCheetahTask",
    "gait_metrics",
    "gait_summary",
    "params_from_dict",
]
