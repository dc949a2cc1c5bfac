#!/usr/bin/env bash
# Regenerates every dataset from the simulator and retrains, exports, checks and documents
# every model (HULK, LOKI, SPiDERMan), on the CPU (a GPU is used when PyTorch sees one).
#
# The datasets: a DAgger round first (the learned H+L+S with the models now in models/ runs
# lock-step trials on the training seeds; `evaluation --bin dagger`), then `datagen`: the
# oracle's episodes with frames of each primitive's approach (tools in view), the policy's
# states, all labelled by the oracle. Both are kept in the store of cable states (data/states/,
# in the repository; training/DATASETS.md): the DAgger round's under the digest of the models
# that drove it, so every round's states accumulate; a stopped run resumes, and a rerun only
# renders and trains. The train split renders every kept training episode.
#
#   bash scripts/train_all.sh                    # full: data/ and models/
#   bash scripts/train_all.sh --smoke            # tiny data, one short epoch, into a temp dir
#   bash scripts/train_all.sh --data DIR --models DIR [--states DIR] [--smoke]
#   bash scripts/train_all.sh --dagger-seeds 1-30 --hulk-minutes 90   # a larger one
#   bash scripts/train_all.sh --smoke --bin-dir target/debug   # with the binaries built already
#
# The defaults fit in 2 hours on a 2-core machine (models/README.md has the times of the last
# whole run: 103.8 min with 7,370 states; with the 9,953 of seeds 1-100 rendering takes 15.6 min
# and loading HULK's frames 10, about 110 min in all, not yet run end to end): the DAgger round
# on seeds 1-8 (about 9 min for models whose round is not kept yet), datagen rendering every
# kept training state (data/states), and each model fine-tuned from its checkpoint in the models folder
# for 48, 8 and 8 minutes (a DAgger round builds on the policy that visited its
# states; --from-scratch trains afresh).
# --seeds picks the training knot seeds of both the DAgger round and datagen;
# --dagger-seeds those of the DAgger round alone (its trials take longest);
# --hulk-minutes, --loki-minutes, --spiderman-minutes, --hulk-size, --spiderman-size and
# --init-from DIR (fine-tune from DIR's checkpoints instead) go to the training
# (python -m untangle_train.train_all --help).
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"

SMOKE=0
DATA=""
MODELS=""
STATES=""
SEEDS=""
DAGGER_SEEDS=""
FROM_SCRATCH=0
INIT_FROM=""
BIN_DIR=""
TRAIN_ARGS=()
while [ $# -gt 0 ]; do
  case "$1" in
    --smoke) SMOKE=1 ;;
    --data) DATA="$2"; shift ;;
    --models) MODELS="$2"; shift ;;
    --states) STATES="$2"; shift ;;
    --seeds) SEEDS="$2"; shift ;;
    --dagger-seeds) DAGGER_SEEDS="$2"; shift ;;
    --from-scratch) FROM_SCRATCH=1 ;;
    --init-from) INIT_FROM="$2"; shift ;;
    --bin-dir) BIN_DIR="$2"; shift ;;
    --hulk-minutes|--loki-minutes|--spiderman-minutes|--hulk-size|--spiderman-size)
      TRAIN_ARGS+=("$1" "$2"); shift ;;
    *) echo "usage: train_all.sh [--smoke] [--data DIR] [--models DIR] [--states DIR] [--seeds A-B] [--dagger-seeds A-B] [--from-scratch] [--bin-dir DIR]" \
         "[--hulk-minutes M] [--loki-minutes M] [--spiderman-minutes M] [--hulk-size S] [--spiderman-size S] [--init-from DIR]" >&2
       exit 2 ;;
  esac
  shift
done
if [ "$SMOKE" -eq 1 ]; then
  # Without --data/--models the smoke run writes into a fresh temporary folder, never models/.
  if [ -z "$DATA" ] || [ -z "$MODELS" ]; then TMP="$(mktemp -d)"; fi
  DATA="${DATA:-$TMP/data}"
  MODELS="${MODELS:-$TMP/models}"
  # A smoke run never reuses states: they live and die with its data.
  if [ -z "$STATES" ]; then STATES="$DATA.states"; rm -rf "$STATES"; fi
  PRESET=smoke
  DAGGER=(--seeds 1-1 --tiers 1 --threads 1)
  # The smoke preset's knots (tiers 1-5, seeds 1, 901 and 1001) are among the suite's kept knots:
  # read, not settled again (about two minutes of physics on 2 cores).
  KEPT_KNOTS=(--kept-knots "$ROOT/shared/test_support/knots")
else
  DATA="${DATA:-$ROOT/data}"
  MODELS="${MODELS:-$ROOT/models}"
  STATES="${STATES:-$ROOT/data/states}"
  PRESET=full
  DAGGER=(--seeds "${DAGGER_SEEDS:-${SEEDS:-1-8}}" --threads 2)
  KEPT_KNOTS=()
fi
DATAGEN_SEEDS=()
[ -n "$SEEDS" ] && DATAGEN_SEEDS=(--train-seeds "$SEEDS")

bash scripts/setup.sh --training
source scripts/env.sh
START=$(date +%s)

echo "[train_all] datasets ($PRESET) -> $DATA (kept states $STATES)"
# The smoke run reuses the test build (the generator and the simulator are optimised in it);
# --bin-dir takes binaries built already (the test command builds every target once).
if [ -z "$BIN_DIR" ]; then
  if [ "$SMOKE" -eq 1 ]; then BIN_DIR=target/debug; cargo build --quiet -p datagen -p evaluation --bins
  else BIN_DIR=target/release; cargo build --release --quiet -p datagen -p evaluation --bins; fi
fi
T=$(date +%s)
"$BIN_DIR/dagger" --states "$STATES" "${DAGGER[@]}"
echo "[train_all] DAgger states in $(( $(date +%s) - T )) s"
T=$(date +%s)
# The rendered dataset is made anew: only what datagen renders is removed, never the kept
# states (data/states/ lies inside data/).
for f in hulk loki spiderman manifest.json heldout_states.jsonl; do rm -rf "${DATA:?}/$f"; done
"$BIN_DIR/datagen" --out "$DATA" --preset "$PRESET" --states "$STATES" \
  "${DATAGEN_SEEDS[@]}" "${KEPT_KNOTS[@]}"
echo "[train_all] datagen in $(( $(date +%s) - T )) s"
# The held-out states travel with the models: the suite checks HULK's accuracy on them.
mkdir -p "$MODELS"
cp "$DATA/heldout_states.jsonl" "$MODELS/heldout_states.jsonl"

echo "[train_all] training -> $MODELS"
SMOKE_FLAG=()
[ "$SMOKE" -eq 1 ] && SMOKE_FLAG=(--smoke)
# The checkpoints to fine-tune from: the models folder's own unless told otherwise.
[ "$FROM_SCRATCH" -eq 0 ] && TRAIN_ARGS+=(--init-from "${INIT_FROM:-$MODELS}")
PYTHONPATH="$ROOT/training" "$ROOT/.deps/venv/bin/python" -m untangle_train.train_all \
  --data "$DATA" --out "$MODELS" "${SMOKE_FLAG[@]}" "${TRAIN_ARGS[@]}"

echo "[train_all] done in $(( $(date +%s) - START )) s: $MODELS"
