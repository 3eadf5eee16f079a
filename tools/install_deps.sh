#!/usr/bin/env bash
# Installs what priormdm needs from Debian 12's packages, and nothing else: the build tools and the
# libraries of the design card. Idempotent: it installs only what is missing and says what.
#   --peers  also installs the speed and parity peers (python3-torch, python3-h5py, python3-regex, nodejs, npm)
#            used by bench/ and tests/parity/make_fixtures.py; the build and the tests do not need them.
set -euo pipefail
# chromium runs the HTML viewer's screenshot tests (headless); zlib1g-dev decodes the screenshots.
packages=(cmake g++ make git pkg-config libxsimd-dev libhdf5-dev libcli11-dev libgtest-dev libbenchmark-dev
          nlohmann-json3-dev zlib1g-dev libicu-dev chromium)
if [ "${1:-}" = "--peers" ]; then
  # OpenBLAS: without it Debian's torch runs its matrix products on the reference netlib BLAS.
  packages+=(python3-torch python3-h5py python3-numpy python3-regex libopenblas0-pthread)
  # A node with its own npm (NodeSource's nodejs, which conflicts with Debian's npm) is used as it is.
  command -v node >/dev/null && command -v npm >/dev/null || packages+=(nodejs npm)
fi
missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -eq 0 ]; then
  echo "install_deps: all ${#packages[@]} packages already installed"
  exit 0
fi
echo "install_deps: installing ${missing[*]}"
sudo=""
[ "$(id -u)" -eq 0 ] || sudo="sudo"
$sudo apt-get update -qq
DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
echo "install_deps: done"
