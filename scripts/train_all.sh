#!/usr/bin/env bash
# Regenerates every dataset from the simulator and retrains, exports, checks and documents
# every model (HULK, LOKI, SPiDERMan), on the CPU (a GPU is used when PyTorch sees one).
#
#   bash scripts/train_all.sh                    # full: data/ and models/ (under 2 h on 2 cores)
#   bash scripts/train_all.sh --smoke            # tiny data, one short epoch, into a temp dir
#   bash scripts/train_all.sh --data DIR --models DIR [--smoke]
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"

SMOKE=0
DATA=""
MODELS=""
while [ $# -gt 0 ]; do
  case "$1" in
    --smoke) SMOKE=1 ;;
    --data) DATA="$2"; shift ;;
    --models) MODELS="$2"; shift ;;
    *) echo "usage: train_all.sh [--smoke] [--data DIR] [--models DIR]" >&2; exit 2 ;;
  esac
  shift
done
if [ "$SMOKE" -eq 1 ]; then
  # Without --data/--models the smoke run writes into a fresh temporary folder, never models/.
  if [ -z "$DATA" ] || [ -z "$MODELS" ]; then TMP="$(mktemp -d)"; fi
  DATA="${DATA:-$TMP/data}"
  MODELS="${MODELS:-$TMP/models}"
  PRESET=smoke
else
  DATA="${DATA:-$ROOT/data}"
  MODELS="${MODELS:-$ROOT/models}"
  PRESET=full
fi

bash scripts/setup.sh --training
source scripts/env.sh
START=$(date +%s)

echo "[train_all] datasets ($PRESET) -> $DATA"
# The smoke run reuses the test build (the generator and the simulator are optimised in it).
if [ "$SMOKE" -eq 1 ]; then PROFILE=debug; cargo build --quiet -p datagen
else PROFILE=release; cargo build --release --quiet -p datagen; fi
rm -rf "$DATA"
"./target/$PROFILE/datagen" --out "$DATA" --preset "$PRESET"

echo "[train_all] training -> $MODELS"
SMOKE_FLAG=()
[ "$SMOKE" -eq 1 ] && SMOKE_FLAG=(--smoke)
PYTHONPATH="$ROOT/training" "$ROOT/.deps/venv/bin/python" -m untangle_train.train_all \
  --data "$DATA" --out "$MODELS" "${SMOKE_FLAG[@]}"

echo "[train_all] done in $(( $(date +%s) - START )) s: $MODELS"
