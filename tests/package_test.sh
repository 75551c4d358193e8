#!/usr/bin/env bash
# Installs primap into a staging prefix, then configures, builds and runs a consumer project
# that finds it with find_package(primap CONFIG REQUIRED).
set -euo pipefail
src=$1; build=$2; generator=${3:-Ninja}
stage=$build/package-test
rm -rf "$stage"
cmake --install "$build" --prefix "$stage/prefix" >/dev/null
test -f "$stage/prefix/share/cmake/primap/primapConfig.cmake"
test -f "$stage/prefix/share/cmake/primap/primapConfigVersion.cmake"
test -f "$stage/prefix/include/primap/primap.hpp"
cmake -S "$src/tests/package_consumer" -B "$stage/consumer" -G "$generator" \
  -DCMAKE_PREFIX_PATH="$stage/prefix" -DCMAKE_BUILD_TYPE=Release >/dev/null
cmake --build "$stage/consumer" >/dev/null
"$stage/consumer/consumer"
