"""Parameter sweeps beyond one process: every (value, seed) run of ``tps-devs sweep`` as a
task on a Dask cluster's workers, or on local processes, gathered into ``sweep.csv``'s
table.
"""

from __future__ import annotations

import multiprocessing
import os
from concurrent.futures import ProcessPoolExecutor
from typing import Any, List, Optional, Sequence, Tuple, Union

import pandas as pd

from . import _native
from .scene import Scene, _cli_text

Run = Tuple[float, int, List[float], str]


def _point(text: str, name: str, param: str, value: str, offset: int,
           until: Optional[float]) -> Run:
    """One run of the sweep, on a worker: (value, seed, summary, trace hash)."""
    return _native.sweep_point(text, name, param, value, offset, until)


def sweep(
    scene: Scene,
    param: str,
    values: Sequence[Union[int, float]],
    seeds: int = 3,
    client: Any = None,
    until: Optional[float] = None,
) -> pd.DataFrame:
    """Runs the nerve terminal ``scene`` for each of ``values`` of the dotted key
    ``param`` and ``seeds`` seeds (the scene's seed plus 0..seeds−1), as
    ``tps-devs sweep SCENE --param PARAM --values ... --seeds SEEDS`` does.

    With a ``dask.distributed.Client``, each run is a task on the client's workers
    (each needs ``tps_devs`` installed); without one, the runs go to local processes,
    one per core. Every point is checked here before any run starts, with the command
    line's errors.

    Returns ``sweep.csv``'s table (per value: ``seeds`` and the mean and 95% interval
    of each summary); ``.attrs["runs"]`` holds ``sweep_runs.csv``'s, one row per run with
    its ``trace_hash``, equal to the command line's for the same scene, values and seeds.
    """
    texts = [_cli_text(v) for v in values]
    numbers = _native.sweep_values(scene.text, scene.name, param, texts, seeds)
    tasks = [(scene.text, scene.name, param, v, k, until) for v in texts for k in range(seeds)]
    runs: List[Run]
    if client is not None:
        futures = client.map(_point, *zip(*tasks), pure=False)
        runs = client.gather(futures)
    else:
        workers = max(1, min(len(tasks), os.cpu_count() or 1))
        # Fresh interpreters, not forks of this one: the engine's thread pools do not
        # survive a fork.
        ctx = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool:
            runs = list(pool.map(_point, *zip(*tasks)))
    columns, rows = _native.sweep_table(param, numbers, [tuple(r) for r in runs])
    table = pd.DataFrame(rows, columns=columns)
    per_run = pd.DataFrame(
        [[r[0], r[1], *r[2], r[3]] for r in runs],
        columns=["value", "seed", *_native.SUMMARY_COLUMNS, "trace_hash"],
    )
    table.attrs["runs"] = per_run
    return table
