#!/usr/bin/env bash
# Retrains everything that is bound to the built-in prior after a new one is shipped: the five
# joint-control fine-tunes and the two ComMDM blocks (their files name the prior's weight
# fingerprint, and tests/cli/test_control_cli.cpp and loading refuse a mismatch). Each run
# checkpoints every 100 steps and is resumed where a checkpoint exists, so the script can be
# stopped at any point and run again to continue. Packs the results into --models (data/models/).
#
#   bash tools/retrain_on_prior.sh [--prior data/models/prior.h5] [--corpus /tmp/corpus]
#        [--two /tmp/two] [--work /tmp/retrain] [--control-steps 1200] [--control-ema 0] [--commdm-steps 2000]
#        [--only control|commdm] [--masks root_horizontal,left_wrist,...] [--modes prefix,text]
#        [--models data/models]
#
# The text block trains twice --commdm-steps (4,000 by default), with the README's options of ours.
#
# --masks and --modes pick some of the seven (a later sitting can pass the ones still to do: a
# packed model that is already in --models is not checked, only overwritten).
#
# The settings are those the shipped models were made with (README: 'Joint control and
# DiffusionBlending on the built-in prior' and 'ComMDM on the built-in prior'), in three calls:
#   --only control --masks root_horizontal,left_wrist --control-ema 0.999      (1,200 steps)
#   --only control --masks right_wrist,left_foot,right_foot --control-steps 800
#   --only commdm
set -euo pipefail
cd "$(dirname "$0")/.."
prior=data/models/prior.h5 corpus=/tmp/corpus two=/tmp/two work=/tmp/retrain
control_steps=1200 control_ema=0 commdm_steps=2000 only="" models=data/models
masks=root_horizontal,left_wrist,right_wrist,left_foot,right_foot modes=prefix,text
while [ $# -gt 0 ]; do
  case "$1" in
    --prior) prior=$2; shift 2 ;;
    --corpus) corpus=$2; shift 2 ;;
    --two) two=$2; shift 2 ;;
    --work) work=$2; shift 2 ;;
    --control-steps) control_steps=$2; shift 2 ;;
    --control-ema) control_ema=$2; shift 2 ;;
    --commdm-steps) commdm_steps=$2; shift 2 ;;
    --only) only=$2; shift 2 ;;
    --models) models=$2; shift 2 ;;
    --masks) masks=$2; shift 2 ;;
    --modes) modes=$2; shift 2 ;;
    *) echo "retrain_on_prior.sh: unknown argument '$1' (see the header of $0)" >&2; exit 2 ;;
  esac
done
bin=build/priormdm
[ -x "$bin" ] || { echo "retrain_on_prior.sh: $bin is missing; build first (bash tools/build.sh)" >&2; exit 2; }
[ -f "$prior" ] || { echo "retrain_on_prior.sh: no prior at $prior" >&2; exit 2; }
[ -d "$corpus" ] || "$bin" dataset synth --out "$corpus"
[ -d "$two" ] || "$bin" dataset synth --two-person --out "$two"
mkdir -p "$work" "$models"

# resume_flag CKPT: --resume when the run has a checkpoint to continue from.
resume_flag() { [ -f "$1" ] && echo --resume || true; }

if [ -z "$only" ] || [ "$only" = control ]; then
  for mask in ${masks//,/ }; do
    out="$work/control_$mask.h5"
    "$bin" train control --prior "$prior" --mask "$mask" --data "$corpus" --out "$out" --steps "$control_steps" \
      --batch 32 --lr 1e-4 --save-every 100 --seed 0 --ema "$control_ema" $(resume_flag "$out")
    "$bin" pack --drop-pe --sampling-steps 100 "$out" "$models/control_$mask.h5"
  done
fi
if [ -z "$only" ] || [ "$only" = commdm ]; then
  for mode in ${modes//,/ }; do
    out="$work/commdm_$mode.h5"
    # The text block: 4,000 steps (twice --commdm-steps) with the README's options of ours.
    steps=$commdm_steps text_flags=""
    if [ "$mode" = text ]; then
      steps=$((2 * commdm_steps))
      text_flags="--person-roles --block-words --canon-weight 1 --canon-at-crop --zero-canon-head"
    fi
    "$bin" train commdm --prior "$prior" --data "$two" --mode "$mode" --out "$out" --steps "$steps" --batch 32 \
      --lr 2e-4 --save-every 100 $text_flags $(resume_flag "$out")
    "$bin" pack "$out" "$models/commdm_$mode.h5" --prior-file "$prior"
  done
fi
echo "retrained on $prior; packed into $models/ (now rerun eval control and eval commdm)"
