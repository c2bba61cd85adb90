"""Sweeps on a Dask cluster and on local processes are the command line's sweep."""

import pandas as pd
import pytest

import tps_devs
from conftest import cli

PARAM, VALUES, SEEDS = "generate.1.count", [0, 150], 2


@pytest.fixture(scope="module")
def cli_sweep(binary, small_pnt, tmp_path_factory):
    out = tmp_path_factory.mktemp("cli-sweep")
    p = cli(binary, "sweep", str(small_pnt), "--param", PARAM,
            "--values", ",".join(map(str, VALUES)), "--seeds", str(SEEDS), "--quiet",
            "--out", str(out))
    assert p.returncode == 0, p.stderr
    return pd.read_csv(out / "sweep.csv"), pd.read_csv(out / "sweep_runs.csv", dtype={"trace_hash": str})


def check_against_cli(table, cli_sweep):
    cli_table, cli_runs = cli_sweep
    assert list(table.columns) == list(cli_table.columns)
    pd.testing.assert_frame_equal(table, cli_table, check_dtype=False)
    runs = table.attrs["runs"]
    assert list(runs.columns) == list(cli_runs.columns)
    pd.testing.assert_frame_equal(runs, cli_runs, check_dtype=False)
    # Every run is its own: the seeds and the values change the trace.
    assert runs.trace_hash.nunique() == len(VALUES) * SEEDS


def test_a_sweep_on_a_dask_cluster_is_the_cli_sweep(small_pnt, cli_sweep):
    from dask import distributed
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client:
        table = tps_devs.sweep(tps_devs.Scene.from_file(small_pnt), PARAM, VALUES, SEEDS,
                               client=client)
        workers = client.run(lambda: __import__("os").getpid())
    assert len(workers) == 2
    check_against_cli(table, cli_sweep)


def test_a_sweep_on_local_processes_is_the_cli_sweep(small_pnt, cli_sweep):
    table = tps_devs.sweep(tps_devs.Scene.from_file(small_pnt), PARAM, VALUES, SEEDS)
    check_against_cli(table, cli_sweep)
