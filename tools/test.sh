#!/usr/bin/env bash
# The README's second command: installs the dependencies, builds, and runs the whole test suite.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
bash "$root/tools/install_deps.sh"
bash "$root/tools/build.sh"
cd "${PRIORMDM_BUILD_DIR:-$root/build}"
ctest --output-on-failure -j2
