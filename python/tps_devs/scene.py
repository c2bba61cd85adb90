"""Scenes and their runs: :class:`Scene` holds a scene's TOML text, :meth:`Scene.run` runs
it in-process as ``tps-devs run`` does and gives a :class:`Result`.
"""

from __future__ import annotations

import json
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Dict, List, Mapping, Optional, Union

import numpy as np
import pandas as pd

from . import _native
from .model import Atomic

PathLike = Union[str, "os.PathLike[str]"]

#: The models of a nerve terminal that a Python model can take the place of.
REPLACEABLE = ("action", "kinase")


@dataclass
class Frames:
    """A run's trajectory frames (``frames_every``): every particle ever in the system, in
    id order, in every frame; particles that left keep their last position."""

    #: Simulated time of each frame, shape ``(F,)``.
    times: np.ndarray
    #: Particle centres, shape ``(F, N, 3)``.
    positions: np.ndarray
    #: Species name of each particle, shape ``(N,)``.
    species: np.ndarray
    #: Whether each particle is in the system in each frame, shape ``(F, N)``.
    present: np.ndarray


@dataclass
class Result:
    """What a run gave: the same numbers as the files ``tps-devs run`` writes."""

    #: ``stats.json``: events, rates, ``trace_hash``, ``interrupted``, ...
    stats: Dict[str, Any]
    #: ``series.csv`` as a DataFrame (nerve-terminal runs; ``None`` for TPS runs, which
    #: have no series).
    series: Optional[pd.DataFrame]
    #: ``events.csv`` as a DataFrame: ``t``, ``kind``, ``particle`` (nerve-terminal runs).
    events: Optional[pd.DataFrame]
    #: The trajectory, if ``frames_every`` was given.
    frames: Optional[Frames] = None
    #: Files written into ``out``.
    files: List[str] = field(default_factory=list)

    @property
    def trace_hash(self) -> str:
        """The physics trace's hash, 16 hex digits, as ``tps-devs run`` prints it."""
        return self.stats["trace_hash"]

    @property
    def interrupted(self) -> bool:
        """Whether the run was stopped before its end (Ctrl-C)."""
        return bool(self.stats.get("interrupted", False))


class RunInterrupted(KeyboardInterrupt):
    """Ctrl-C stopped a run. It stopped at its next event, its outputs are whole and cover
    what ran (as the binary's are), and ``result`` holds it."""

    def __init__(self, result: Result):
        super().__init__("the run was interrupted; .result holds what ran")
        self.result = result


def _cli_text(value: Union[int, float, bool, str]) -> str:
    """A value as it is written on the command line (``--values``)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, (float, np.floating)):
        return repr(float(value))
    if isinstance(value, str):
        return value
    raise TypeError(f"a scene value is a number, a boolean or a string, not {type(value).__name__}")


class Scene:
    """A scene (TOML text), checked as the engine checks it.

    A scene with a ``[pnt]`` table is a nerve terminal (``kind == "pnt"``); any other is a
    TPS scene (``kind == "tps"``). Scenes are plain values: they pickle, and a sweep
    sends them to its workers.
    """

    def __init__(self, text: str, name: str = "<scene>"):
        self._set(text, name, _native.check_scene(text, name))

    def _set(self, text: str, name: str, parsed: Optional[Any]) -> None:
        self.text = text
        self.name = name
        # The engine's parse of `text`, which a run takes instead of parsing again.
        self._parsed = parsed
        self.kind: str = parsed.kind if parsed is not None else self.kind

    def __getstate__(self) -> Dict[str, str]:
        # The text is the scene; the parse is made again where it is needed.
        return {"text": self.text, "name": self.name, "kind": self.kind}

    def __setstate__(self, state: Dict[str, str]) -> None:
        self.kind = state["kind"]
        self._set(state["text"], state["name"], None)

    @classmethod
    def from_file(cls, path: PathLike) -> "Scene":
        """Reads a scene file (errors name it as the command line does)."""
        p = os.fspath(path)
        try:
            text = Path(p).read_text()
        except OSError as e:
            raise _native.Error(f"{p}: cannot read: {e}") from e
        return cls(text, p)

    @classmethod
    def from_toml(cls, text: str, name: str = "<toml>") -> "Scene":
        """A scene from its TOML text; ``name`` stands for it in errors."""
        return cls(text, name)

    def set(self, key: str, value: Union[int, float, bool, str]) -> None:
        """Sets the dotted ``key`` (list entries by index: ``generate.1.count``) to
        ``value``, with the keys and errors of ``tps-devs sweep --param``: the value keeps
        the type the scene gives the key, a key the scene leaves at its default can be
        set, and the edited scene is checked at once (:class:`tps_devs.Error`)."""
        text, parsed = _native.set_key(self.text, self.name, key, _cli_text(value))
        self._set(text, self.name, parsed)

    def run(
        self,
        until: Optional[float] = None,
        events: Optional[int] = None,
        engine: str = "sequential",
        threads: Optional[int] = None,
        seed: Optional[int] = None,
        out: Optional[PathLike] = None,
        frames_every: Optional[float] = None,
        progress: bool = False,
        models: Optional[Mapping[str, Atomic]] = None,
    ) -> Result:
        """Runs the scene in this process, as ``tps-devs run`` does with the same options.

        ``until`` (simulated time) or ``events`` (physics events) says how far; a nerve
        terminal goes to its ``pnt.until`` by default, a TPS scene 100 000 events.
        ``engine`` is ``"sequential"``, ``"parallel"`` (``threads`` workers) or
        ``"auto"``; ``seed`` overrides the scene's. With ``out``, the run's files are
        written there (whole, or not at all). ``frames_every`` keeps a trajectory frame
        every that much simulated time (nerve terminals). ``models`` puts Python models
        (:class:`tps_devs.Atomic`) in the place of a nerve terminal's built-in ``action``
        (output port ``ap``) or ``kinase`` (input ``ap``, output ``transition``):
        ``{"action": model}``.

        The GIL is released while the engine runs. Ctrl-C stops the run at its next event
        and raises :class:`RunInterrupted` with the result so far; an exception in a Python
        model raises :class:`tps_devs.ModelError` and writes nothing.
        """
        models = dict(models or {})
        unknown = sorted(set(models) - set(REPLACEABLE))
        if unknown:
            raise _native.Error(
                f"{self.name}: models: no built-in model {unknown[0]!r} can be replaced; "
                f"a Python model takes the place of one of {list(REPLACEABLE)}"
            )
        stage = None
        if out is not None:
            parent = Path(os.fspath(out)).absolute().parent
            parent.mkdir(parents=True, exist_ok=True)
            # The run writes into a folder beside `out` and its files move into `out` when
            # it has ended, so that a failed run leaves `out` as it was.
            stage = tempfile.TemporaryDirectory(prefix=".tps-devs-run-", dir=parent)
        elif frames_every is not None:
            stage = tempfile.TemporaryDirectory(prefix="tps-devs-frames-")
        try:
            raw = _native.run(
                self.text,
                self.name,
                until=until,
                events=events,
                engine=engine,
                threads=threads,
                seed=seed,
                out=stage.name if stage else None,
                frames_every=frames_every,
                progress=progress,
                action=models.get("action"),
                kinase=models.get("kinase"),
                parsed=self._parsed,
            )
            files: List[str] = []
            if out is not None and stage is not None:
                files = _publish(raw["files"], stage.name, Path(os.fspath(out)))
        finally:
            if stage is not None:
                stage.cleanup()
        result = _result(raw, files)
        signal = raw["signal"]
        if signal is not None:
            if isinstance(signal, KeyboardInterrupt):
                raise RunInterrupted(result) from signal
            raise signal
        return result

    def __repr__(self) -> str:
        return f"Scene(kind={self.kind!r}, name={self.name!r})"


def _publish(files: List[str], stage: str, out: Path) -> List[str]:
    """Moves the run's files from `stage` into `out` (each by an atomic rename)."""
    out.mkdir(parents=True, exist_ok=True)
    moved = []
    for f in files:
        rel = os.path.relpath(f, stage)
        dest = out / rel
        dest.parent.mkdir(parents=True, exist_ok=True)
        os.replace(f, dest)
        moved.append(str(dest))
    return moved


def _result(raw: Dict[str, Any], files: List[str]) -> Result:
    series = None
    if raw["series"] is not None:
        series = pd.DataFrame(
            np.asarray(raw["series"], dtype=np.float64).reshape(-1, len(_native.SERIES_COLUMNS)),
            columns=list(_native.SERIES_COLUMNS),
        )
        # Counts are counts, as series.csv writes them.
        for c in ("vesicles_remaining", "docked", "released_total", "recycled_total",
                  "clusters", "largest_cluster"):
            series[c] = series[c].astype(np.int64)
    events = None
    if raw["events"] is not None:
        events = pd.DataFrame(raw["events"], columns=["t", "kind", "particle"])
    frames = None
    if raw["frames"] is not None:
        f = raw["frames"]
        count, n = len(f["times"]), f["particles"]
        frames = Frames(
            times=np.asarray(f["times"], dtype=np.float64),
            positions=np.frombuffer(f["positions"], dtype="<f8").reshape(count, n, 3).copy(),
            species=np.asarray(f["species"], dtype=object),
            present=np.frombuffer(f["present"], dtype=np.uint8).reshape(count, n).astype(bool),
        )
    return Result(
        stats=json.loads(raw["stats"]),
        series=series,
        events=events,
        frames=frames,
        files=files,
    )


def default_pnt() -> Scene:
    """The default nerve-terminal scene (``tps-devs scene pnt``; ``tps-devs`` runs it)."""
    return Scene(_native.default_pnt(), "<default PNT scene>")


def gas(
    n: int,
    eta: float,
    seed: int = 1,
    lattice: str = "random",
    kt: float = 1.0,
    ri_rate: Optional[float] = None,
    ri_alpha: float = 0.0,
) -> Scene:
    """A periodic hard-sphere gas of ``n`` particles at packing fraction ``eta``
    (``tps-devs scene gas``): σ = m = 1, Maxwell–Boltzmann velocities at ``kt``,
    ``lattice`` ``"random"`` or ``"fcc"`` (``n = 4k³``), random impulses at ``ri_rate``
    with memory ``ri_alpha``."""
    return Scene(_native.gas(n, eta, seed, lattice, kt, ri_rate, ri_alpha), "<gas>")
