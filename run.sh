#!/usr/bin/env bash
# One entry point that sets itself up on a fresh machine.
#   ./run.sh demo    headless demo session (synthetic humans, embedded router)
#   ./run.sh test    the test suite without the slow suites (what CI runs), in parallel
#   ./run.sh test-all    every test, the long studies, soaks and network-namespace suites included
#   ./run.sh setup   only create/update the virtual environment (.venv)
# Any other arguments after the verb are passed on.
set -euo pipefail
cd "$(dirname "$0")"
VENV="${CHRONOS_VENV:-.venv}"
PY="$VENV/bin/python"

setup() {
    if [ ! -x "$PY" ]; then
        python3 -m venv "$VENV"
    fi
    # Reinstall only when the project definition changed.
    local want have
    want=$(sha256sum pyproject.toml | cut -d' ' -f1)
    have=$(cat "$VENV/.install-stamp" 2>/dev/null || true)
    if [ "$want" != "$have" ]; then
        echo "run.sh: installing chronos-py and its dependencies into $VENV (log: $VENV/install.log)" >&2
        # torch is pinned in pyproject (2.13.0); on this kind of machine pip takes the CPU wheel from disk.
        if ! { "$PY" -m pip install --upgrade pip && "$PY" -m pip install -e ".[all]"; } \
                > "$VENV/install.log" 2>&1; then
            tail -n 40 "$VENV/install.log" >&2
            echo "run.sh: installation failed (full log: $VENV/install.log)" >&2
            exit 1
        fi
        echo "$want" > "$VENV/.install-stamp"
    fi
}

# Browser tests drive Debian's chromium (never a downloaded browser): install it when missing.
ensure_chromium() {
    if [ ! -x /usr/bin/chromium ] && command -v apt-get >/dev/null 2>&1; then
        echo "run.sh: /usr/bin/chromium is missing: installing Debian's chromium (apt-get install -y chromium)" >&2
        if ! { apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium; } \
                > "$VENV/apt-chromium.log" 2>&1; then
            tail -n 20 "$VENV/apt-chromium.log" >&2
            echo "run.sh: could not install chromium (log: $VENV/apt-chromium.log); browser tests will fail" >&2
        fi
    fi
}

# pytest in parallel (pytest-xdist): workers default to twice the cores, since most tests wait
# on subprocesses, sockets and real-time trials rather than compute; CHRONOS_TEST_WORKERS overrides.
pytest_with() {  # pytest_with WORKERS [pytest args...]
    local workers="$1"
    shift
    "$PY" -m pytest -q -n "$workers" --dist loadgroup --durations=20 "$@"
}
TEST_WORKERS="${CHRONOS_TEST_WORKERS:-$(( $(nproc) * 2 ))}"

run_tests() {
    pytest_with "$TEST_WORKERS" "$@"
}

# every test: the default run as above, then the slow ones with one worker per two cores
# (CHRONOS_SLOW_WORKERS overrides). The slow tests are whole sessions, browsers, studies and
# network namespaces that each load the machine and check their own real-time rates; beside
# each other and the default run, on two cores, they starve one another and fail on timing.
# A phase that selects no test (pytest's 5) is not a failure while the other one ran tests.
run_all_tests() {
    local fast=0 slow=0
    pytest_with "$TEST_WORKERS" -m "not slow" "$@" || fast=$?
    pytest_with "${CHRONOS_SLOW_WORKERS:-$(( ($(nproc) + 1) / 2 ))}" -m slow "$@" || slow=$?
    if [ "$fast" -eq 5 ] && [ "$slow" -eq 5 ]; then return 5; fi
    [ "$fast" -eq 5 ] && fast=0
    [ "$slow" -eq 5 ] && slow=0
    return $(( fast != 0 ? fast : slow ))
}

verb="${1:-demo}"
shift || true
setup
case "$verb" in
    setup) ;;
    demo)
        if "$VENV/bin/chronos-server" --help >/dev/null 2>&1; then
            exec "$VENV/bin/chronos-server" --protocol demo.yaml --synthetic 5 \
                --listen tcp/127.0.0.1:0 --record recordings "$@"
        else
            exec "$VENV/bin/chronos-sim" theorem --json --omega1 4.6 --omega2 3.4 --c 0.5 "$@"
        fi
        ;;
    test)
        ensure_chromium
        run_tests -m "not slow" "$@"
        ;;
    test-all)
        ensure_chromium
        run_all_tests "$@"
        ;;
    *)
        echo "usage: ./run.sh [demo|test|test-all|setup] [args...]" >&2
        exit 2
        ;;
esac
