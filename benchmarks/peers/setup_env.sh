#!/usr/bin/env bash
# Create benchmarks/peers/.venv, the environment of the peers' runner (pink and pyroboplan),
# and install the pinned versions of requirements.txt into it. Apart from the project's
# environment: pyroboplan pins pin 4.0.0. About 1 min and 1 GB (drake comes with pyroboplan).
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
python="${PYTHON:-python3}"
venv="$here/.venv"
if [ ! -x "$venv/bin/python" ]; then
  echo "==> creating the peers' environment $venv ($python -m venv)"
  "$python" -m venv "$venv"
  "$venv/bin/python" -m pip install -q --upgrade pip
fi
echo "==> installing pin-pink, pyroboplan and their pinned dependencies into $venv"
"$venv/bin/python" -m pip install -q -r "$here/requirements.txt"
"$venv/bin/python" - <<'PY'
import importlib.metadata as m

import pink  # noqa: F401
import pyroboplan  # noqa: F401
import qpsolvers

assert "proxqp" in qpsolvers.available_solvers, qpsolvers.available_solvers
print("==> peers' environment ready: " + ", ".join(
    f"{name} {m.version(name)}" for name in ("pin-pink", "pyroboplan", "pin", "coal", "proxsuite")
))
PY
