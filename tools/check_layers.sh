#!/usr/bin/env bash
# Checks that each layer includes only itself and the layers below it (design.md):
#   tensor <- nn <- infer <- train <- cli ; data sits beside nn (depends on tensor only).
set -u
root=${1:-$(cd "$(dirname "$0")/.." && pwd)}
declare -A allowed=(
  [tensor]="tensor"
  [nn]="tensor nn"
  [data]="tensor data"
  [infer]="tensor nn data infer"
  [train]="tensor nn data infer train"
  [cli]="tensor nn data infer train cli"
)
bad=0
for layer in "${!allowed[@]}"; do
  [ -d "$root/$layer" ] || continue
  while IFS= read -r line; do
    file=${line%%:*}
    inc=$(sed -E 's/.*#include +"([a-z_]+)\/.*/\1/' <<<"$line")
    case " ${allowed[$layer]} " in
      *" $inc "*) ;;
      *) echo "layering: $file includes \"$inc/...\", but $layer may only include: ${allowed[$layer]}"; bad=1 ;;
    esac
  done < <(grep -rHE '^#include +"(tensor|nn|data|infer|train|cli)/' "$root/$layer" --include='*.h' --include='*.cpp' 2>/dev/null)
done
[ $bad -eq 0 ] && echo "layering: ok"
exit $bad
