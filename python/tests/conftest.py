"""Shared pieces of the package's tests: the `tps-devs` binary they compare against, and
the small nerve terminal they run."""

import json
import os
import subprocess
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
REPO = HERE.parent.parent
SMALL_PNT = HERE / "small-pnt.toml"


def _target_dir() -> Path:
    return Path(os.environ.get("CARGO_TARGET_DIR", REPO / "target"))


@pytest.fixture(scope="session")
def binary() -> Path:
    """The release binary (`TPS_DEVS_BIN`, else built with cargo if it is not there)."""
    if "TPS_DEVS_BIN" in os.environ:
        return Path(os.environ["TPS_DEVS_BIN"])
    path = _target_dir() / "release" / "tps-devs"
    if not path.exists():
        subprocess.run(["cargo", "build", "--release", "--bin", "tps-devs"], cwd=REPO, check=True)
    return path


def cli(binary: Path, *args: str) -> subprocess.CompletedProcess:
    """Runs the binary; stdout and stderr as text."""
    return subprocess.run([str(binary), *args], capture_output=True, text=True, cwd=REPO)


def cli_run(binary: Path, scene: Path, *args: str) -> dict:
    """`tps-devs run SCENE --quiet ARGS`: the stats line it prints."""
    p = cli(binary, "run", str(scene), "--quiet", *args)
    assert p.returncode == 0, p.stderr
    return json.loads(p.stdout.strip().splitlines()[-1])


@pytest.fixture(scope="session")
def small_pnt() -> Path:
    return SMALL_PNT
