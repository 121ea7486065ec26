#!/usr/bin/env bash
# Create .venv/ at the repository root and install hdt-agent into it.
#
# Torch goes in first, from TORCH_SPEC (default: the CPU build this machine keeps on disk), so
# resolving the package's own `torch>=...` floor never pulls a multi-GB CUDA wheel.
#   TORCH_SPEC="torch==2.5.1" scripts/install.sh      # another torch
#   EXTRAS="dev" scripts/install.sh                   # with test tools (and the peers' d3rlpy)
#   EXTRAS="peers" scripts/install.sh                 # with d3rlpy, for the zoo's IQL, TD3+BC,
#                                                     # ReBRAC and CQL (zoo/peers.py)
set -euo pipefail
cd "$(dirname "$0")/.."
PYTHON="${PYTHON:-python3}"
TORCH_SPEC="${TORCH_SPEC:-torch==2.13.0}"
EXTRAS="${EXTRAS:-}"

if [[ ! -x .venv/bin/python ]]; then
  "$PYTHON" -m venv .venv
fi
.venv/bin/python -m pip install --quiet --upgrade pip
.venv/bin/python -m pip install --quiet "$TORCH_SPEC"
# "peers" is no pip extra: d3rlpy goes in below, without its pins.
extras="$(echo ",$EXTRAS," | sed 's/,peers,/,/g; s/^,*//; s/,*$//')"
target="."
[[ -n "$extras" ]] && target=".[$extras]"
.venv/bin/python -m pip install --quiet -e "$target"
if [[ ",$EXTRAS," == *",dev,"* ]]; then
  # imitation (the BC cross-check in tests/test_zoo_agents.py) pins old gymnasium and SB3;
  # its BC runs on ours, so it goes in without its dependencies.
  .venv/bin/python -m pip install --quiet --no-deps "imitation==1.0.1"
fi
if [[ ",$EXTRAS," == *",dev,"* || ",$EXTRAS," == *",peers,"* ]]; then
  # d3rlpy (the zoo's peers, zoo/peers.py, and the DT cross-check, `zoo dt-check`) pins
  # gymnasium 1.0.0 and imports gym: it goes in without its pins, beside gym 0.26.2 and the
  # small packages it imports (not gym-notices, whose notice gym would print on every import
  # of SB3).
  .venv/bin/python -m pip install --quiet --no-deps "d3rlpy==2.8.1" "gym==0.26.2" \
    structlog colorama click "dataclasses-json" "marshmallow>=3.18,<4" typing-inspect \
    mypy-extensions scikit-learn scipy joblib threadpoolctl narwhals
fi
