"""Runs from Python are the binary's runs: same trace, same series, same files."""

import threading
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import tps_devs
from conftest import cli_run


def test_pnt_trace_and_series_match_the_binary(binary, small_pnt, tmp_path):
    out = tmp_path / "cli"
    stats = cli_run(binary, small_pnt, "--out", str(out), "--seed", "7")
    res = tps_devs.Scene.from_file(small_pnt).run(seed=7, out=tmp_path / "py")
    assert res.trace_hash == stats["trace_hash"]
    assert res.stats["events"] == stats["events"]
    cli_series = pd.read_csv(out / "series.csv")
    pd.testing.assert_frame_equal(res.series, cli_series, check_dtype=False)
    py_series = pd.read_csv(tmp_path / "py" / "series.csv")
    pd.testing.assert_frame_equal(py_series, cli_series)
    cli_events = pd.read_csv(out / "events.csv", keep_default_na=False, dtype={"particle": str})
    pd.testing.assert_frame_equal(res.events, cli_events, check_dtype=False)
    assert sorted(Path(f).name for f in res.files) == sorted(p.name for p in out.iterdir())


def test_another_seed_gives_another_trace(small_pnt):
    scene = tps_devs.Scene.from_file(small_pnt)
    assert scene.run(seed=7).trace_hash != scene.run(seed=8).trace_hash


def test_parallel_pnt_run_matches_the_binary(binary, small_pnt, tmp_path):
    seq = cli_run(binary, small_pnt, "--out", str(tmp_path / "seq"))
    par = cli_run(binary, small_pnt, "--engine", "parallel", "--threads", "2",
                  "--out", str(tmp_path / "par"))
    res = tps_devs.Scene.from_file(small_pnt).run(engine="parallel", threads=2)
    assert res.trace_hash == par["trace_hash"] == seq["trace_hash"]
    assert res.stats["engine"] == par["engine"] == "parallel"


def test_gas_trace_matches_the_binary(binary, tmp_path):
    scene = tps_devs.gas(n=2000, eta=0.3, seed=4)
    path = tmp_path / "gas.toml"
    path.write_text(scene.text)
    stats = cli_run(binary, path, "--events", "20000", "--out", str(tmp_path / "cli"))
    res = scene.run(events=20000)
    assert res.trace_hash == stats["trace_hash"]
    assert res.stats["events"] == stats["events"] == 20000
    assert res.series is None and res.events is None


def test_frames_hold_every_particle_at_every_frame(small_pnt, tmp_path):
    scene = tps_devs.Scene.from_file(small_pnt)
    res = scene.run(frames_every=50.0)
    f = res.frames
    assert list(f.times) == [0.0, 50.0, 100.0, 150.0]
    assert f.positions.shape == (4, 200, 3) and f.present.shape == (4, 200)
    assert list(f.species[:50]) == ["vesicle"] * 50 and set(f.species[50:]) == {"synapsin"}
    # Everything lies in the terminal (a sphere of radius 500 at the origin).
    assert np.all(np.linalg.norm(f.positions, axis=2) < 500.0)
    # Particles move; the vesicles present are those the series counts, synapsin stays.
    assert np.any(f.positions[3] != f.positions[0])
    series = res.series.set_index("t")
    for k, t in enumerate(f.times):
        assert f.present[k].sum() == series.loc[t, "vesicles_remaining"] + 150
    # Frames are the binary's trajectory.xyz, read back.
    with_out = scene.run(frames_every=50.0, out=tmp_path / "o")
    np.testing.assert_array_equal(with_out.frames.positions, f.positions)
    assert (tmp_path / "o" / "trajectory.xyz").exists()


def test_the_gil_is_released_while_the_engine_runs():
    scene = tps_devs.gas(n=4000, eta=0.3)
    count = [0]
    running = threading.Event()
    done = threading.Event()

    def counter():
        running.set()
        while not done.is_set():
            count[0] += 1

    t = threading.Thread(target=counter)
    t.start()
    running.wait()
    before = count[0]
    scene.run(events=300000)
    during = count[0] - before
    done.set()
    t.join()
    # With the GIL held for the run, the counting thread would stand still.
    assert during > 100000, during


def test_a_scene_runs_the_same_after_set_and_after_pickling(small_pnt):
    import pickle

    scene = tps_devs.Scene.from_file(small_pnt)
    scene.set("generate.1.count", 100)
    res = scene.run()
    assert res.stats["particles"] == 150
    # The kept parse, a parse of the edited text, and a scene sent to another process.
    assert tps_devs.Scene.from_toml(scene.text).run().trace_hash == res.trace_hash
    assert pickle.loads(pickle.dumps(scene)).run().trace_hash == res.trace_hash
