#!/usr/bin/env bash
# The README's first command: installs the dependencies, builds, and runs DoubleTake with the
# built-in DoubleTake prior (data/models/prior_doubletake.h5): four intervals, each with its own prompt, joined into one
# continuous motion, written as an HDF5 motion file and a self-contained HTML viewer; then two
# and three persons from text with the built-in ComMDM block (data/models/commdm_text.h5); then the root and
# left-wrist control models blended along a path while the wrist writes "hello".
#   bash tools/demo.sh [OUT_DIR]     (default: demo/ in the repository, which git ignores)
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
out=${1:-$root/demo}
bash "$root/tools/install_deps.sh"
bash "$root/tools/build.sh"
mkdir -p "$out"
"$root/build/priormdm" info
"$root/build/priormdm" double-take \
  --text "a person walks forward" --seconds 6 \
  --text "a person sits down" --seconds 5 \
  --text "a person stands up and waves the right hand" --seconds 6 \
  --text "a person runs in a circle" --seconds 6 \
  --seed 0 --out "$out/double_take.h5" --html "$out/double_take.html"
"$root/build/priormdm" two-person --text "two people shake hands" --samples 2 --seed 0 \
  --out "$out/two_person.h5" --html "$out/two_person.html"
"$root/build/priormdm" two-person --text "three people walk side by side" --persons 3 --seed 1 \
  --out "$out/three_persons.h5" --html "$out/three_persons.html"
"$root/build/priormdm" trajectory --shape hello --out "$out/hello"
"$root/build/priormdm" control --model root_horizontal --model left_wrist \
  --control "$out/hello/root.csv" --joint root --control "$out/hello/left_wrist.csv" --joint left_wrist \
  --text "a person walks forward" --seed 0 --out "$out/hello.h5" --html "$out/hello.html"
echo "demo: the motion is in $out/double_take.h5; open $out/double_take.html in a browser to watch it"
echo "      (orange: intervals, purple: handshakes, blue: the second take's refined transitions)"
echo "      two persons from the built-in ComMDM block: $out/two_person.html"
echo "      three persons from the same pair-trained block, as a chain of pairs: $out/three_persons.html"
echo "      the root and left-wrist control models blended, writing \"hello\": $out/hello.html (add #yaw=-1.57 to the address to view it from the side)"
