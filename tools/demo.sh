#!/usr/bin/env bash
# The README's first command: installs the dependencies, builds, and runs the main job on the
# built-in model. (Until the built-in prior lands, the main job is the build itself and --help.)
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
bash "$root/tools/install_deps.sh"
bash "$root/tools/build.sh"
"$root/build/priormdm" --help
"$root/build/priormdm" info
