#!/bin/sh
# The compiled build of the estimator, tested like the pure-Python package (issue 34).
#   sh tools/compiled_suite.sh [pytest args...]
# 1. builds the wheel as a user would (SMO_CAN_COMPILE=1 pip wheel .: setup.py and mypyc)
#    and installs it into build/compiled/site;
# 2. runs the tests with it first on the path (SMO_CAN_EXPECT_COMPILED=1:
#    tests/test_compiled_build.py checks every listed module runs compiled; the tests marked
#    pure_python, which patch an estimator class, are skipped);
# 3. hashes every estimate of tools/estimate_hashes.py and every output of
#    tools/replay_hashes.py (the same logs) with both builds, side by side, and fails unless
#    each pair of lists is identical (bit for bit, byte for byte).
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

same() {  # same WHAT PURE COMPILED: fail unless the two hash lists are identical
    if diff "$2" "$3"; then
        echo "compiled_suite: $(wc -l < "$2") $1 hashes identical in both builds"
    else
        echo "compiled_suite: the compiled build's $1 differ from the pure-Python ones" >&2
        exit 1
    fi
}
.venv/bin/python tools/estimate_hashes.py > "$out/estimates_pure.txt" &
pure=$!
PYTHONPATH="$site" .venv/bin/python tools/estimate_hashes.py > "$out/estimates_compiled.txt"
wait "$pure"
same estimate "$out/estimates_pure.txt" "$out/estimates_compiled.txt"
logs="$PWD/$out/logs"  # made by the first run, replayed by both: the very same files
mkdir -p "$logs"
.venv/bin/python tools/replay_hashes.py "$logs" > "$out/replay_pure.txt"
PYTHONPATH="$site" .venv/bin/python tools/replay_hashes.py "$logs" > "$out/replay_compiled.txt"
# a replay failing alike in both builds proves nothing: most must run (4 of 34 exit 3 by design)
succeeded=$(grep -c " exit 0" "$out/replay_pure.txt" || true)
if [ "$succeeded" -lt 20 ]; then
    echo "compiled_suite: only $succeeded replays of tools/replay_hashes.py ran clean:" >&2
    grep " exit [^0]" "$out/replay_pure.txt" >&2
    exit 1
fi
same replay "$out/replay_pure.txt" "$out/replay_compiled.txt"
