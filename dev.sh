#!/usr/bin/env bash
# One entry point for a fresh machine: creates .venv, installs the pinned set, then runs
#   ./dev.sh demo    the main job (artimap demo on the embedded default store)
#   ./dev.sh test    lint (ruff), types (mypy --strict) and the whole test suite
#   ./dev.sh bench   every benchmark in benchmarks/
#   ./dev.sh setup   only the environment
set -euo pipefail
cd "$(dirname "$0")"

VENV=${ARTIMAP_VENV:-.venv}

find_python() {
    for cand in python3.11 python3.12 python3.13 python3; do
        if command -v "$cand" >/dev/null 2>&1 &&
            "$cand" -c 'import sys; sys.exit(0 if sys.version_info >= (3, 11) else 1)'; then
            echo "$cand"
            return 0
        fi
    done
    echo "error: Python >= 3.11 is required (none found on PATH)" >&2
    return 1
}

browser() {
    # the operator page's browser tests drive Debian's chromium through playwright (which
    # never downloads a browser here); as root on Debian/Ubuntu, install it when missing
    if ! command -v chromium >/dev/null 2>&1; then
        if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
            echo "== installing chromium (apt-get) for the browser tests"
            apt-get update -qq
            DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null
        else
            echo "warning: chromium is missing; the operator page's browser tests need it" \
                "(as root: apt-get install chromium)" >&2
        fi
    fi
}

setup() {
    local stamp="$VENV/.artimap-installed"
    if [ -f "$stamp" ] && [ "$stamp" -nt pyproject.toml ] && [ "$stamp" -nt constraints.txt ]; then
        return 0
    fi
    local py
    py=$(find_python)
    if [ ! -x "$VENV/bin/python" ]; then
        echo "== creating $VENV with $py"
        "$py" -m venv "$VENV"
    fi
    echo "== installing artimap and its pinned dependencies into $VENV"
    "$VENV/bin/python" -m pip install --quiet --upgrade pip
    "$VENV/bin/python" -m pip install --quiet -c constraints.txt -e '.[dev]'
    touch "$stamp"
}

cmd=${1:-help}
shift || true
case "$cmd" in
    setup)
        browser
        setup
        ;;
    demo)
        setup
        exec "$VENV/bin/artimap" demo "$@"
        ;;
    test)
        browser
        setup
        echo "== ruff check"
        "$VENV/bin/ruff" check .
        echo "== ruff format --check"
        "$VENV/bin/ruff" format --check .
        echo "== mypy (strict for the packages)"
        "$VENV/bin/mypy"
        echo "== pytest"
        # one worker per core (pytest-xdist); --dist loadfile keeps each file on one worker,
        # so a module-scoped fixture (a served robot, a shared world) sees all of its tests
        exec "$VENV/bin/pytest" -n auto --dist loadfile "$@"
        ;;
    bench)
        setup
        for b in benchmarks/*.py; do
            echo "== $b"
            "$VENV/bin/python" "$b" "$@"
        done
        ;;
    *)
        sed -n '2,6p' "$0"
        exit 2
        ;;
esac
