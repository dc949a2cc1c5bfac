#!/usr/bin/env bash
# The test command: sets up the machine (idempotent, including the training packages), then
# checks formatting and lints, runs every test of the workspace (unit, integration,
# multi-process, and each benchmark once), the training package's tests, and the smoke version
# of the full retrain (tiny simulator datasets, one short epoch per model, ONNX export, load
# and comparison against PyTorch).
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"

bash scripts/setup.sh --training
source scripts/env.sh

echo "[test] cargo fmt --check"
cargo fmt --all -- --check
echo "[test] cargo clippy"
cargo clippy --workspace --all-targets --quiet -- -D warnings
echo "[test] training: smoke retrain (datagen smoke preset -> train, export, check, cards)"
SMOKE_DIR="$(mktemp -d)"
trap 'rm -rf "$SMOKE_DIR"' EXIT
bash scripts/train_all.sh --smoke --data "$SMOKE_DIR/data" --models "$SMOKE_DIR/models"
for f in hulk.onnx loki.onnx spiderman.onnx hulk.md loki.md spiderman.md spiderman_ref.png; do
  [ -s "$SMOKE_DIR/models/$f" ] || { echo "[test] smoke retrain did not write $f" >&2; exit 1; }
done
echo "[test] training: pytest"
(cd training && "$ROOT/.deps/venv/bin/python" -m pytest -q -p no:cacheprovider)
echo "[test] cargo test"
cargo test --workspace --all-targets
echo "[test] dependency direction: the simulated world never depends on the controller"
if cargo tree -p world | grep arm_proc >/dev/null; then
  echo "[test] world depends on arm_proc" >&2; exit 1
fi
echo "[test] camera_proc without the simulator (a robot build)"
if cargo tree -p camera_proc --no-default-features | grep -w sim >/dev/null; then
  echo "[test] camera_proc --no-default-features still links sim" >&2; exit 1
fi
cargo test -p camera_proc --no-default-features --lib
