#!/usr/bin/env bash
# Install geosparse WITHOUT extras into a fresh venv on one Python version and run the core tests.
#
#   scripts/test_python.sh VERSION VENV [--skip-missing]
#
# VERSION is a minor version (3.10); the interpreter is `pythonVERSION` on PATH, else the newest
# pyenv install of that version. Without it the script fails, or with --skip-missing says so and
# exits 0 (CI on a machine that lacks that Python). VENV is rebuilt from scratch every run.
set -euo pipefail
version=$1
venv=$2
skip_missing=${3:-}
cd "$(dirname "$0")/.."

# The tests that need neither torch nor ray nor a GPU and prove the install: back-projection, the
# options and their declarations (typing.Unpack), the samplers through sample(), metrics, I/O,
# outputs, the classical backends, the CLI, the plugin registry, the defaults and the structure
# rules. The slower numerics (normals, reliability terms, proposals, statistics) are the same
# NumPy/numba code on every Python; `make test` runs them.
CORE_TESTS=(
    tests/test_backprojection.py tests/test_intrinsics.py tests/test_options.py tests/test_sampling.py
    tests/test_metrics.py tests/test_io.py tests/test_outputs.py tests/test_completion.py
    tests/test_cli.py tests/test_plugins.py tests/test_defaults.py tests/test_structure.py
    tests/test_python_versions.py tests/test_cli_vocabulary.py tests/test_cli_all_problems.py
)

find_python() {
    local candidate
    if candidate=$(command -v "python$version" 2>/dev/null) && "$candidate" -c '' 2>/dev/null; then
        echo "$candidate"
        return 0
    fi
    local root=${PYENV_ROOT:-$HOME/.pyenv}
    candidate=$(ls -d "$root/versions/$version".* 2>/dev/null | sort -V | tail -n 1 || true)
    if [ -n "$candidate" ] && [ -x "$candidate/bin/python$version" ]; then
        echo "$candidate/bin/python$version"
        return 0
    fi
    return 1
}

if ! python=$(find_python); then
    message="Python $version is not on this machine (no python$version on PATH, none under pyenv)"
    if [ "$skip_missing" = "--skip-missing" ]; then
        echo "skipping the Python $version tests: $message"
        exit 0
    fi
    echo "error: $message; install it (e.g. pyenv install $version) or put python$version on PATH" >&2
    exit 2
fi

echo "Python $version: $python ($("$python" -c 'import sys; print(sys.version.split()[0])'))"
rm -rf "$venv"
"$python" -m venv "$venv"
"$venv/bin/python" -m pip install --quiet --upgrade pip
# a plain (non-editable) install: the tests import the installed package, as a user would
"$venv/bin/python" -m pip install --quiet . 'pytest>=7' 'hypothesis>=6.80' "tomli>=2; python_version < '3.11'"
"$venv/bin/python" -c 'import geosparse, sys; print("import geosparse", geosparse.__version__, "on", sys.version.split()[0])'
# run from a folder without src/ on the path, so the installed package is the one tested
"$venv/bin/python" -m pytest -q -p no:cacheprovider "${CORE_TESTS[@]}"
