"""Train, export, check and evaluate HULK, LOKI and SPiDERMan in turn, each writing its .onnx,
.pt, metrics JSON and model card into the models dir.

    python -m untangle_train.train_all --data data --out models [--init-from models] \
        [--hulk-minutes 48 --loki-minutes 8 --spiderman-minutes 8]
    python -m untangle_train.train_all --data DIR --out DIR --smoke   # the whole pipeline, fast

--smoke: one epoch on at most 64 examples per split, training capped at 1 minute per model;
export, ONNX check, evaluation and cards run as in a full run.
"""

import argparse
import sys
from pathlib import Path

from . import hulk, loki, spiderman
from .common import Timer
from .trainer import log

SMOKE = ["--epochs", "1", "--max-minutes", "1", "--limit", "64"]


def init_checkpoint(models_dir, name, size):
    """The checkpoint to fine-tune `name` from: `<models_dir>/<name>.pt` where it exists and was
    trained at the size asked for (`size`: [] or [SIZE]); None trains afresh. Fine-tuning keeps
    what the last models learned, as a DAgger round builds on the policy that visited its states."""
    if not models_dir:
        return None
    path = Path(models_dir) / f"{name}.pt"
    if not path.is_file():
        return None
    import torch
    trained = torch.load(path, map_location="cpu").get("args", {}).get("size", "s")
    if size and size[0] != trained:
        log(f"{name}: {path} is size {trained}, not {size[0]}: training afresh")
        return None
    return path


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--data", required=True, help="dataset root with hulk/, loki/, spiderman/")
    p.add_argument("--out", required=True, help="models dir")
    # Fine-tuning from the last models (--init-from), these fit the whole retrain, datasets
    # included, in 2 hours on a 2-core machine (the 5,055 kept states of step 3: HULK 13 epochs
    # of 20,220 frames; models/README.md).
    p.add_argument("--hulk-minutes", type=float, default=48.0)
    p.add_argument("--loki-minutes", type=float, default=8.0)
    p.add_argument("--spiderman-minutes", type=float, default=8.0)
    p.add_argument("--hulk-size", default="s", help="hulk.SIZES")
    p.add_argument("--spiderman-size", default="s", help="spiderman.SIZES")
    p.add_argument("--init-from", default=None,
                   help="models dir whose <model>.pt each trainer fine-tunes from (--init), where present")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--threads", type=int, default=None)
    p.add_argument("--smoke", action="store_true")
    args = p.parse_args(sys.argv[1:] if argv is None else argv)

    data = Path(args.data)
    common = ["--out", args.out, "--seed", str(args.seed)]
    if args.threads:
        common += ["--threads", str(args.threads)]
    results = {}
    sizes = {"hulk": ["--size", args.hulk_size], "loki": [], "spiderman": ["--size", args.spiderman_size]}
    for module, minutes in ((hulk, args.hulk_minutes), (loki, args.loki_minutes), (spiderman, args.spiderman_minutes)):
        name = module.__name__.rsplit(".", 1)[1]
        extra = (SMOKE if args.smoke else ["--max-minutes", str(minutes)]) + sizes[name]
        init = init_checkpoint(args.init_from, name, sizes[name][1:])
        if init is not None:
            extra += ["--init", str(init)]
        timer = Timer()
        log(f"== {name} ==")
        results[name] = module.main(["--data", str(data / name), *common, *extra])
        log(f"== {name}: done in {timer.seconds():.0f} s, targets met: "
            f"{sum(t['met'] for t in results[name]['targets'])}/{len(results[name]['targets'])}")
    return results


if __name__ == "__main__":
    main()
