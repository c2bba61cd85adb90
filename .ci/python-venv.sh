#!/usr/bin/env bash
# The one virtual environment of CI's Python checks, at target/ci-venv: created if absent,
# then brought up to .ci/requirements.txt. Prints the venv's python to use.
set -euo pipefail
cd "$(dirname "$0")/.."
venv=target/ci-venv
if [ ! -x "$venv/bin/python" ]; then
    python3 -m venv "$venv"
fi
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check -r .ci/requirements.txt >&2
echo "$venv/bin/python"
