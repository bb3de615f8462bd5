#!/bin/sh
# The compiled build of the estimator, tested like the pure-Python package (issue 34).
#   sh tools/compiled_suite.sh [pytest args...]
# 1. builds the wheel as a user would (SMO_CAN_COMPILE=1 pip wheel .: setup.py and mypyc)
#    and installs it into build/compiled/site;
# 2. runs the tests with it first on the path (SMO_CAN_EXPECT_COMPILED=1:
#    tests/test_compiled_build.py checks every listed module runs compiled; the tests marked
#    pure_python, which patch an estimator class, are skipped);
# 3. hashes every estimate of tools/estimate_hashes.py with both builds, side by side, and
#    fails unless the two are identical (bit for bit).
# Needs a C compiler (gcc) and the .venv of tools/quickstart.sh.
set -eu
cd "$(dirname "$0")/.."
out=build/compiled
site="$PWD/$out/site"
rm -rf "$out"
mkdir -p "$out/wheel"
SMO_CAN_COMPILE=1 .venv/bin/python -m pip wheel -q --no-deps -w "$out/wheel" .
.venv/bin/python -m pip install -q --no-deps --target "$site" "$out"/wheel/smo_can-*.whl
# the pytest script, not python -m pytest: -m would put the source tree first on the path
PYTHONPATH="$site" SMO_CAN_EXPECT_COMPILED=1 .venv/bin/pytest -q -p no:cacheprovider "$@"
.venv/bin/python tools/estimate_hashes.py > "$out/hashes_pure.txt" &
pure=$!
PYTHONPATH="$site" .venv/bin/python tools/estimate_hashes.py > "$out/hashes_compiled.txt"
wait "$pure"
if diff "$out/hashes_pure.txt" "$out/hashes_compiled.txt"; then
    echo "compiled_suite: $(wc -l < "$out/hashes_pure.txt") estimate hashes identical in both builds"
else
    echo "compiled_suite: the compiled build's estimates differ from the pure-Python ones" >&2
    exit 1
fi
