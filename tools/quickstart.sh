#!/bin/sh
# Set everything up in ./.venv and run the main job or the test suite.
#   sh tools/quickstart.sh run    # the main job on the embedded default
#   sh tools/quickstart.sh test   # the whole test suite
# Needs only python3 (>= 3.11); as root on Debian it installs python3-venv if missing.
set -eu
cd "$(dirname "$0")/.."
PYTHON=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then
    if ! "$PYTHON" -m venv .venv 2>/dev/null; then
        rm -rf .venv
        if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
            echo "quickstart: installing python3-venv with apt-get" >&2
            apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq python3-venv >/dev/null
            "$PYTHON" -m venv .venv
        else
            echo "quickstart: '$PYTHON -m venv' failed; install python3-venv (apt-get install python3-venv)" >&2
            exit 1
        fi
    fi
fi
stamp=.venv/.smo-can-installed
if [ ! -f "$stamp" ] || [ pyproject.toml -nt "$stamp" ]; then
    .venv/bin/python -m pip install -q --upgrade pip
    .venv/bin/python -m pip install -q -e '.[dev,plot]'
    touch "$stamp"
fi
case "${1:-run}" in
    run)
        shift 2>/dev/null || true
        exec .venv/bin/smo-can demo "$@" ;;
    test)
        shift
        exec .venv/bin/python -m pytest -q "$@" ;;
    *)
        echo "usage: sh tools/quickstart.sh [run|test] [args...]" >&2
        exit 2 ;;
esac
