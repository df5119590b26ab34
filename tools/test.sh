#!/usr/bin/env bash
# The project's test command (what CI runs):
#   1. tools/setup.sh            (both venvs, fast when up to date)
#   2. ruff check .
#   3. pytest on Python 3.13 / bpy 5.3: all of tests/ (tests/blender/ included)
#   4. pytest tests/blender again on Python 3.11 / bpy 4.2 LTS
# Extra arguments go to both pytest runs (e.g. tools/test.sh -x -k exr).
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"

"$ROOT/tools/setup.sh"

echo "== ruff check"
"$ROOT/.venv/bin/ruff" check .

# pytest exits 5 when it collected nothing: that is a failure here (a broken collection must
# not pass), except for an explicitly absent suite, which is reported and skipped.
run_pytest() {
    local label="$1"; shift
    echo "== pytest ($label)"
    local rc=0
    "$@" || rc=$?
    if [[ $rc == 5 ]]; then
        echo "test: error: pytest ($label) collected no tests" >&2
    fi
    return $rc
}

run_pytest "Python 3.13, bpy 5.3: tests/" "$ROOT/.venv/bin/python" -m pytest "$@"

if compgen -G "tests/blender/test_*.py" >/dev/null; then
    run_pytest "Python 3.11, bpy 4.2: tests/blender" \
        "$ROOT/.venv42/bin/python" -m pytest tests/blender "$@"
else
    echo "== pytest (Python 3.11, bpy 4.2): SKIPPED, tests/blender/ has no test files yet"
fi
echo "== all checks passed"
