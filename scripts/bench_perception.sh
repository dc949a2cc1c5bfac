#!/usr/bin/env bash
# perception_proc's criterion benchmark with the shipped models and, as the baseline, the
# authors' architectures (random weights) through the same ONNX Runtime, then a table of
# medians and ratios. Keep the machine otherwise idle while it runs (about 4 minutes).
#   bash scripts/bench_perception.sh
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"

bash scripts/setup.sh --training
source scripts/env.sh
BASELINE="$ROOT/runs/baseline_models"
if [[ ! -f "$BASELINE/spiderman_resnet34.onnx" ]]; then
  echo "[bench] exporting the authors' architectures (random weights) to $BASELINE"
  (cd training && "$ROOT/.deps/venv/bin/python" -m untangle_train.baseline --out "$BASELINE")
fi
cargo bench -p benches --bench perception -- --noplot
python3 - "$ROOT/target/criterion" <<'PY'
import json, os, sys
base = sys.argv[1]

def median_ms(group, name):
    p = os.path.join(base, group, name, "new", "estimates.json")
    if not os.path.exists(p):
        return None
    return json.load(open(p))["median"]["point_estimate"] / 1e6

ours = "perception_2_threads"
theirs = "baseline_authors_2_threads"
rows = [
    ("HULK", "hulk", 31.0, "hulk_resnet34"),
    ("LOKI, 4 crops", "loki_4_crops", 26.0, "loki_resnet34_4_crops"),
    ("density stage (frame + 4 comparisons)", "density_stage", 1.8, "spiderman_resnet34_4_pairs"),
    ("contour analysis", "contour", 1.0, None),
    ("full query (one step of Algorithm 1)", "full_query", 60.0, None),
]
print("| stage | ours, median ms | target ms | met | authors' architecture, median ms | ratio |")
print("|---|---|---|---|---|---|")
for label, name, target, base_name in rows:
    m = median_ms(ours, name)
    b = median_ms(theirs, base_name) if base_name else None
    ms = f"{m:.2f}" if m is not None else "-"
    met = "yes" if m is not None and m <= target else "no"
    bs = f"{b:.1f}" if b is not None else "-"
    ratio = f"{b / m:.0f}x" if (b is not None and m) else "-"
    print(f"| {label} | {ms} | {target:g} | {met} | {bs} | {ratio} |")
one_pair = median_ms(theirs, "spiderman_resnet34_1_pairs")
if one_pair is not None:
    print(f"\nauthors' SPiDERMan, one pair: {one_pair:.1f} ms")
PY
