"""Train, export, check and evaluate HULK, LOKI and SPiDERMan in turn, each writing its .onnx,
.pt, metrics JSON and model card into the models dir.

    python -m untangle_train.train_all --data data --out models \
        [--hulk-minutes 50 --loki-minutes 8 --spiderman-minutes 10]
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


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--data", required=True, help="dataset root with hulk/, loki/, spiderman/")
    p.add_argument("--out", required=True, help="models dir")
    p.add_argument("--hulk-minutes", type=float, default=50.0)
    p.add_argument("--loki-minutes", type=float, default=8.0)
    p.add_argument("--spiderman-minutes", type=float, default=10.0)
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
        # Fine-tuning keeps what the last models learned; a missing checkpoint trains afresh.
        init = Path(args.init_from) / f"{name}.pt" if args.init_from else None
        if init is not None and init.is_file():
            extra += ["--init", str(init)]
        timer = Timer()
        log(f"== {name} ==")
        results[name] = module.main(["--data", str(data / name), *common, *extra])
        log(f"== {name}: done in {timer.seconds():.0f} s, targets met: "
            f"{sum(t['met'] for t in results[name]['targets'])}/{len(results[name]['targets'])}")
    return results


if __name__ == "__main__":
    main()
