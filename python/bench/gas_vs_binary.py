"""Times a 10^5-particle gas run (N = 97 556 = 4·29³ on an fcc lattice, η = 0.4) from
Python, in-process, by wall clock around `Scene.from_file(path).run(...)`, against the
same run of the `tps-devs` binary, by wall clock of the process, alternating, and prints
the medians.

    python python/bench/gas_vs_binary.py [--binary target/release/tps-devs] [--repeat 5]

Both write the run's outputs into a scratch folder, as `tps-devs run` does. Each line
gives the whole run's wall time, the event loop's own (`wall_seconds` of the stats) and
the CPU time of the process (the binary's) or of the call (Python's).
"""

import argparse
import json
import os
import resource
import statistics
import subprocess
import tempfile
import time

import tps_devs


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--binary", default="target/release/tps-devs")
    ap.add_argument("--n", type=int, default=97_556)
    ap.add_argument("--eta", type=float, default=0.4)
    ap.add_argument("--lattice", default="fcc")
    ap.add_argument("--events", type=int, default=1_000_000)
    ap.add_argument("--repeat", type=int, default=5)
    a = ap.parse_args()
    scene = tps_devs.gas(n=a.n, eta=a.eta, lattice=a.lattice)
    tmp = tempfile.mkdtemp(prefix="tps-devs-bench-")
    path = os.path.join(tmp, "gas.toml")
    with open(path, "w") as f:
        f.write(scene.text)
    rows = {"binary": [], "python": []}
    hashes = set()

    def cpu(who):
        r = resource.getrusage(who)
        return r.ru_utime + r.ru_stime

    def binary():
        c0 = cpu(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        p = subprocess.run([a.binary, "run", path, "--events", str(a.events), "--quiet",
                            "--out", os.path.join(tmp, "cli")],
                           check=True, capture_output=True, text=True)
        wall = time.perf_counter() - t0
        stats = json.loads(p.stdout.strip().splitlines()[-1])
        return wall, cpu(resource.RUSAGE_CHILDREN) - c0, stats

    def python():
        # As the binary does: read the file, parse it, run, write the outputs.
        c0 = cpu(resource.RUSAGE_SELF)
        t0 = time.perf_counter()
        res = tps_devs.Scene.from_file(path).run(events=a.events, out=os.path.join(tmp, "py"))
        return time.perf_counter() - t0, cpu(resource.RUSAGE_SELF) - c0, res.stats

    for r in range(a.repeat):
        order = [("binary", binary), ("python", python)]
        if r % 2:
            order.reverse()
        for name, f in order:
            wall, cpu_s, stats = f()
            hashes.add(stats["trace_hash"])
            rows[name].append((wall, stats["wall_seconds"], cpu_s))
            print(f"{name:6} run {r}: {wall:7.2f} s whole, {stats['wall_seconds']:7.2f} s event "
                  f"loop, {cpu_s:7.2f} s CPU; load {os.getloadavg()[0]:.2f}", flush=True)
    med = {k: [statistics.median(x[i] for x in v) for i in range(3)] for k, v in rows.items()}
    pair_ratios = [p[0] / b[0] for p, b in zip(rows["python"], rows["binary"])]
    print(json.dumps({
        "particles": a.n, "events": a.events, "repeats": a.repeat,
        "binary_median_s": med["binary"][0], "python_median_s": med["python"][0],
        "python_over_binary": med["python"][0] / med["binary"][0],
        "binary_loop_median_s": med["binary"][1], "python_loop_median_s": med["python"][1],
        "binary_cpu_median_s": med["binary"][2], "python_cpu_median_s": med["python"][2],
        "python_over_binary_cpu": med["python"][2] / med["binary"][2],
        "pair_ratios": pair_ratios,
        "median_pair_ratio": statistics.median(pair_ratios),
        "traces_match": len(hashes) == 1,
        "load_average": os.getloadavg(),
    }))


if __name__ == "__main__":
    main()
