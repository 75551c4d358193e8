#!/usr/bin/env bash
# Builds primap and runs its whole test suite (unit, timing, integration, vcan) with ctest.
# Installs what it needs first (tools/install-deps.sh; idempotent). Usage:
#   tools/run-tests.sh [extra ctest arguments, e.g. -L unit]
# Environment: PRIMAP_BUILD_DIR (default build/release), PRIMAP_JOBS (default: nproc).
set -euo pipefail
here=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$here"
tools/install-deps.sh
build=${PRIMAP_BUILD_DIR:-build/release}
jobs=${PRIMAP_JOBS:-$(nproc)}
cmake -S . -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=Release
cmake --build "$build" -j "$jobs"
ctest --test-dir "$build" --output-on-failure -j "$jobs" --timeout 600 "$@"
