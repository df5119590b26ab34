#!/usr/bin/env bash
# Create/refresh the project's two environments:
#   .venv   Python 3.13 + bpy 5.3 (tools/requirements-dev.txt): development, tests, CLI
#   .venv42 Python 3.11 + bpy 4.2 LTS (tools/requirements-blender42.txt): oldest supported Blender
# Idempotent and fast when up to date: each venv holds a stamp with the hash of its
# requirements file; a matching stamp skips pip entirely.
# Usage: tools/setup.sh [--force]
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
FORCE=0
[[ "${1:-}" == "--force" ]] && FORCE=1

die() { echo "setup: error: $*" >&2; exit 1; }

# Print the path of a working interpreter for version $1 (e.g. 3.13), or nothing.
# pyenv shims on PATH can exist but fail ("command not found in this version"), so every
# candidate is run and its reported version checked.
find_python() {
    local want="$1" cand
    local -a cands=("python$want")
    if command -v pyenv >/dev/null 2>&1; then
        local proot
        proot="$(pyenv root 2>/dev/null || true)"
        # Newest patch release first.
        if [[ -n "$proot" ]]; then
            while IFS= read -r cand; do cands+=("$cand"); done < <(
                ls -d "$proot"/versions/"$want"*/bin/python"$want" 2>/dev/null | sort -rV)
        fi
    fi
    for cand in "${cands[@]}"; do
        if "$cand" -c "import sys; assert '%d.%d' % sys.version_info[:2] == '$want'" \
                >/dev/null 2>&1; then
            command -v "$cand" 2>/dev/null || echo "$cand"
            return 0
        fi
    done
    return 0
}

# make_venv DIR PYTHON_VERSION REQUIREMENTS
make_venv() {
    local dir="$ROOT/$1" want="$2" req="$ROOT/$3"
    [[ -f "$req" ]] || die "missing requirements file $3"
    local stamp="$dir/.vaopp-requirements.sha256"
    local hash
    hash="$( (sha256sum "$req" | cut -d' ' -f1; echo "python$want") | sha256sum | cut -d' ' -f1)"
    if [[ $FORCE == 0 && -x "$dir/bin/python" && -f "$stamp" && "$(cat "$stamp")" == "$hash" ]] \
            && "$dir/bin/python" -c "import sys; assert '%d.%d' % sys.version_info[:2] == '$want'" \
                2>/dev/null; then
        echo "setup: $1 is up to date (Python $want, $3)"
        return 0
    fi
    if [[ -x "$dir/bin/python" ]] && ! "$dir/bin/python" -c \
            "import sys; assert '%d.%d' % sys.version_info[:2] == '$want'" 2>/dev/null; then
        die "$1 exists but is not a working Python $want venv; remove it and rerun"
    fi
    if [[ ! -x "$dir/bin/python" ]]; then
        local py
        py="$(find_python "$want")"
        [[ -n "$py" ]] || die "Python $want not found (looked for python$want on PATH and for" \
            "\$(pyenv root)/versions/$want*/bin/python$want); install it, e.g. 'pyenv install $want'"
        echo "setup: creating $1 with $py"
        "$py" -m venv "$dir"
    fi
    echo "setup: installing $3 into $1 (bpy is about 1 GB on first install)"
    "$dir/bin/python" -m pip install --disable-pip-version-check --no-input -q -r "$req" \
        || die "pip install -r $3 into $1 failed"
    echo "$hash" > "$stamp"
}

make_venv .venv 3.13 tools/requirements-dev.txt
make_venv .venv42 3.11 tools/requirements-blender42.txt
