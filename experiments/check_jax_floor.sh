#!/usr/bin/env bash
# Does jghks work with the lowest jax that pyproject.toml allows?
#
#   experiments/check_jax_floor.sh            # the floor read from pyproject.toml ("jax>=X")
#   experiments/check_jax_floor.sh 0.7.2      # any other version the bound allows (below it pip
#                                             # refuses; 0.6.0 lacks jax.shard_map)
#   PYTHON=python3.10 experiments/check_jax_floor.sh
#
# Makes a throw-away venv, installs jax==X and jaxlib==X with a constraints file (so resolving the
# other dependencies cannot upgrade them), then the package with its test extra, and runs the
# kernel, padding, matching and layout tests plus the one test that calls jax.shard_map (two CPU devices
# in a subprocess). Prints one line: PASS or FAIL, the jax version and the resolved dependencies.
# Needs the package index (about 300 MB of wheels); takes 1-2 minutes on two cores.
set -u
cd "$(dirname "$0")/.."
ROOT=$PWD
V=${1:-$(sed -n 's/^ *"jax>=\([0-9.]*\)".*/\1/p' pyproject.toml)}
[ -n "$V" ] || { echo "FAIL: no \"jax>=X\" in pyproject.toml"; exit 2; }
PY=${PYTHON:-python3}
TMP=$(mktemp -d "${TMPDIR:-/tmp}/jghks-jaxfloor-$V.XXXXXX")
trap 'rm -rf "$TMP"' EXIT
printf 'jax==%s\njaxlib==%s\n' "$V" "$V" > "$TMP/constraints.txt"
LOG="$TMP/log"

if ! { "$PY" -m venv "$TMP/venv" \
       && "$TMP/venv/bin/pip" install -q -c "$TMP/constraints.txt" "jax==$V" "jaxlib==$V" \
                                         -e "$ROOT[test]"; } >"$LOG" 2>&1; then
    tail -5 "$LOG"; echo "FAIL: jax==$V could not be installed with jghks's dependencies"; exit 1
fi
VERSIONS=$("$TMP/venv/bin/python" - <<'EOF'
from importlib.metadata import version
print(" ".join(f"{p}={version(p)}" for p in
               ("jax", "jaxlib", "optimistix", "equinox", "lineax", "numpy", "scipy")))
EOF
)
# -p no:cacheprovider: leave no .pytest_cache behind
if "$TMP/venv/bin/python" -m pytest -q -x -p no:cacheprovider \
        tests/kernels tests/api/test_signature_accuracy.py tests/api/test_buckets_and_batches.py \
        tests/matching/test_fit_and_metrics.py tests/package/test_layout.py \
        "tests/cli/test_batch.py::test_sharded_kernels_equal_unsharded" >"$LOG" 2>&1; then
    echo "PASS: jax $V ($(tail -1 "$LOG" | tr -d '=' | xargs); $("$PY" -V); $VERSIONS)"
else
    grep -E "^(E  |FAILED|ERROR)" "$LOG" | tail -8
    echo "FAIL: jax $V ($(tail -1 "$LOG" | tr -d '=' | xargs); $("$PY" -V); $VERSIONS)"; exit 1
fi
