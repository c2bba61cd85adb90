"""Ctrl-C stops a run from Python as it stops the binary's: at its next event, with whole
outputs that say so."""

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd

SCRIPT = """
import json, sys
import tps_devs
scene = tps_devs.default_pnt()
print("running", flush=True)
try:
    scene.run(out=sys.argv[1])
except tps_devs.RunInterrupted as e:
    print(json.dumps(e.result.stats), flush=True)
    sys.exit(3)
"""


def test_ctrl_c_stops_the_run_cleanly(tmp_path):
    out = tmp_path / "out"
    p = subprocess.Popen([sys.executable, "-c", SCRIPT, str(out)], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True)
    assert p.stdout.readline().strip() == "running"
    # The default terminal runs to t = 1450, tens of seconds here: well past this.
    time.sleep(2.0)
    p.send_signal(signal.SIGINT)
    stdout, stderr = p.communicate(timeout=120)
    assert p.returncode == 3, stderr
    stats = json.loads(stdout.strip().splitlines()[-1])
    assert stats["interrupted"] is True
    assert 0 < stats["sim_time"] < 1500
    # The outputs are whole and cover what ran.
    assert json.loads((out / "stats.json").read_text()) == stats
    series = pd.read_csv(out / "series.csv")
    assert series.t.iloc[-1] <= stats["sim_time"]
    assert sorted(f.name for f in tmp_path.iterdir()) == ["out"]
