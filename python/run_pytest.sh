#!/usr/bin/env bash
# The Python package's test (ctest `python_package`, label python; docs/python.md, "Tests"):
# creates a venv (Debian's /usr/bin/python3 with its numpy, pytest and matplotlib:
# --system-site-packages), runs `pip install .[test]` at the repository root (the `test` extra
# adds daqp from the registry, the second reference of test_task_stack_daqp.py), then pytest on
# python/tests. The build requirements of pyproject.toml (scikit-build-core, nanobind) are
# installed into the venv from the package registry once, and `pip install .` runs with
# --no-build-isolation on them: the same build as the README's plain `pip install .` (which puts
# them into a fresh temporary environment every time), but with a fixed nanobind path, so a
# rerun recompiles only what changed instead of everything. Eigen is the system's.
# Usage: python/run_pytest.sh WORK_DIR [pytest arguments]
#   WORK_DIR holds the venv and the extension's CMake build tree (reused: a rebuild only
#   recompiles what changed).
# Environment: PRIMAP_EXPERIMENT (the primap-experiment program for the comparisons; without it
#   they report themselves skipped), PRIMAP_PYTHON (default /usr/bin/python3),
#   PRIMAP_PYTHON_TEST_OPTIMIZE (default -O1: the extension's PRIMAP_PYTHON_OPTIMIZE, see
#   python/CMakeLists.txt; pytest times nothing and -O1 builds faster; empty keeps the -O3 of a
#   plain `pip install .`).
# Fails when pytest fails or collects no test (pytest exit 5).
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
work=${1:?usage: python/run_pytest.sh WORK_DIR [pytest arguments]}
shift
mkdir -p "$work"
work=$(cd "$work" && pwd)
python=${PRIMAP_PYTHON:-/usr/bin/python3}
venv=$work/venv
t0=$SECONDS
if [[ ! -x $venv/bin/python ]]; then
  "$python" -m venv --system-site-packages "$venv"
fi
# Both cores for the extension's build (ninja), unless the caller says otherwise.
export CMAKE_BUILD_PARALLEL_LEVEL=${CMAKE_BUILD_PARALLEL_LEVEL:-2}
pip=("$venv/bin/python" -m pip --disable-pip-version-check)
requires=$("$venv/bin/python" - "$root/pyproject.toml" <<'PY'
import sys, tomllib
with open(sys.argv[1], "rb") as f:
    print(" ".join(tomllib.load(f)["build-system"]["requires"]))
PY
)
# shellcheck disable=SC2086  # one argument per requirement
"${pip[@]}" install --quiet $requires
optimize=${PRIMAP_PYTHON_TEST_OPTIMIZE--O1}
"${pip[@]}" install --quiet --no-build-isolation --config-settings=build-dir="$work/build" \
  --config-settings=cmake.define.PRIMAP_PYTHON_OPTIMIZE="$optimize" "$root[test]"
echo "run_pytest: pip install . took $((SECONDS - t0)) s"
cd "$root/python/tests"
set +e
"$venv/bin/python" -m pytest -p no:cacheprovider -q "$@" .
rc=$?
set -e
if [[ $rc == 5 ]]; then
  echo "run_pytest: pytest collected no tests" >&2
  exit 1
fi
echo "run_pytest: $((SECONDS - t0)) s in all"
exit $rc
