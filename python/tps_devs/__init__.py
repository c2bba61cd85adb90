"""tps-devs from Python: run scenes of the Tethered Particle System and the presynaptic
nerve terminal, couple DEVS models written in Python into them, and sweep parameters on
local processes or a Dask cluster.

>>> import tps_devs
>>> res = tps_devs.default_pnt().run(until=100.0, seed=3)
>>> res.series[["t", "docked"]].tail(1)          # a pandas DataFrame
>>> res.trace_hash                                # as `tps-devs run` reports it

The engine is the binary's, in-process: the same scene and seed give the same
``trace_hash`` as ``tps-devs run``.
"""

from __future__ import annotations

from ._native import Error, Message, ModelError, SERIES_COLUMNS, SUMMARY_COLUMNS
from .model import Atomic
from .scene import Frames, Result, RunInterrupted, Scene, default_pnt, gas
from .sweep import sweep

__all__ = [
    "Atomic",
    "Error",
    "Frames",
    "Message",
    "ModelError",
    "Result",
    "RunInterrupted",
    "SERIES_COLUMNS",
    "SUMMARY_COLUMNS",
    "Scene",
    "default_pnt",
    "gas",
    "sweep",
]
