"""The optimisation loop and command-line options shared by the three trainers.

The learning rate follows a cosine from --lr to 0 over the run's progress, where progress is
the larger of steps done / (epochs x steps per epoch) and training time / --max-minutes: a run
cut short by its time limit still ends annealed instead of at a high learning rate.

Precision: on a CPU with bfloat16 support (AVX-512 BF16 or AMX, as this project's machine has)
the forward and backward passes run under bfloat16 autocast with channels-last weights, about 3x
the float32 speed measured here for HULK; the weights, the optimiser and the exported model
stay float32, and the losses' softmax and log run in float32 under autocast's own rules.
"""

import contextlib

import argparse
import math
import sys
from pathlib import Path

import numpy as np
import torch

from .common import Timer, keep_freed_memory, pick_device, seed_all, setup_threads


def parser(description, epochs, batch_size, lr):
    """The options every trainer takes; defaults are the full-run values of that model."""
    p = argparse.ArgumentParser(description=description)
    p.add_argument("--data", required=True, help="dataset dir with train/ and val/ (DATASETS.md)")
    p.add_argument("--out", required=True, help="models dir: .onnx, .pt, metrics JSON and card")
    p.add_argument("--epochs", type=int, default=epochs)
    p.add_argument("--max-minutes", type=float, default=0.0, help="stop training after this wall time (0: none)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--init", default=None, help="checkpoint .pt to fine-tune from")
    p.add_argument("--batch-size", type=int, default=batch_size)
    p.add_argument("--lr", type=float, default=None,
                   help=f"peak learning rate (default {lr}; a quarter of it when fine-tuning with --init)")
    p.set_defaults(base_lr=lr)
    p.add_argument("--weight-decay", type=float, default=1e-4)
    p.add_argument("--threads", type=int, default=None, help="torch / ORT threads (default $UNTANGLE_TRAIN_THREADS or 2)")
    p.add_argument("--limit", type=int, default=0, help="use only the first N examples of each split (0: all)")
    p.add_argument("--precision", choices=("auto", "fp32", "bf16"), default="auto",
                   help="training arithmetic; auto: bf16 autocast on a CPU that supports it, else fp32")
    return p


def uses_bf16(args, device):
    """Whether training runs under bfloat16 autocast (see the module's docstring)."""
    if args.precision == "fp32" or device.type != "cpu":
        return False
    supported = torch.ops.mkldnn._is_mkldnn_bf16_supported()
    if args.precision == "bf16" and not supported:
        raise SystemExit("--precision bf16: this CPU has no bfloat16 support")
    return supported


def autocast(args, device):
    """The context the forward and backward passes run in."""
    if uses_bf16(args, device):
        return torch.autocast("cpu", dtype=torch.bfloat16)
    return contextlib.nullcontext()


def start(args):
    """The start of every trainer's run: (whole-run timer, threads, device, output dir), with
    threads set, every generator seeded and the output dir made."""
    total = Timer()
    if args.lr is None:
        # A fine-tuned model starts near a minimum: the full rate would first undo it.
        args.lr = args.base_lr / 4 if args.init else args.base_lr
    threads = setup_threads(args.threads)
    keep_freed_memory()
    seed_all(args.seed)
    device = pick_device()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    return total, threads, device, out


def new_model(cls, args, device):
    """A fresh `cls()`, or the weights of --init to fine-tune from, on `device`."""
    model = cls()
    if args.init:
        load_init(model, args.init)
    model = model.to(device)
    if uses_bf16(args, device):
        model = model.to(memory_format=torch.channels_last)
    return model


def log(msg):
    print(msg, file=sys.stderr, flush=True)


def fit(model, n_train, loss_fn, val_fn, args):
    """Train `model` with AdamW; loss_fn(indices) -> loss on those training examples, val_fn() ->
    dict of validation numbers (called in eval mode after every epoch, partial or not).

    The model returned is the epoch's with the best validation: the largest `select` where
    val_fn gives one, else the smallest `val_loss` (small datasets overfit within a run)."""
    opt = torch.optim.AdamW(model.parameters(), lr=args.lr, weight_decay=args.weight_decay)
    device = next(model.parameters()).device
    bs = min(args.batch_size, n_train)
    steps_per_epoch = max(1, n_train // bs)
    total = args.epochs * steps_per_epoch
    max_s = args.max_minutes * 60.0
    rng = np.random.default_rng(args.seed)
    timer = Timer()
    history, step, stopped_by = [], 0, "epochs"
    best = None  # (score, epoch, weights)

    def consider(val, epoch):
        nonlocal best
        score = val["select"] if "select" in val else -val.get("val_loss", float("nan"))
        if math.isfinite(score) and (best is None or score > best[0]):
            best = (score, epoch, {k: v.detach().clone() for k, v in model.state_dict().items()})

    if getattr(args, "init", None):
        # Fine-tuning: the checkpoint itself is epoch 0, kept if no epoch beats it.
        model.eval()
        with torch.no_grad(), autocast(args, device):
            val = val_fn()
        history.append({"epoch": 0, "steps": 0, "seconds": timer.seconds(), **val})
        log(" ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in history[-1].items()))
        consider(val, 0)
    for epoch in range(args.epochs):
        perm = rng.permutation(n_train)
        model.train()
        losses, lr_now = [], args.lr
        for k in range(steps_per_epoch):
            progress = max(step / total, timer.seconds() / max_s if max_s > 0 else 0.0)
            if progress >= 1.0:
                stopped_by = "time"
                break
            lr_now = args.lr * 0.5 * (1.0 + math.cos(math.pi * progress))
            for g in opt.param_groups:
                g["lr"] = lr_now
            with autocast(args, device):
                loss = loss_fn(perm[k * bs:(k + 1) * bs])
            opt.zero_grad(set_to_none=True)
            loss.backward()
            torch.nn.utils.clip_grad_norm_(model.parameters(), 5.0)
            opt.step()
            losses.append(loss.item())
            step += 1
        if not losses:
            break
        model.eval()
        with torch.no_grad(), autocast(args, device):
            val = val_fn()
        row = {"epoch": epoch + 1, "steps": len(losses), "train_loss": float(np.mean(losses)),
               "lr_end": lr_now, "seconds": timer.seconds(), **val}
        history.append(row)
        log(" ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in row.items()))
        consider(val, epoch + 1)
        if stopped_by == "time":
            break
    if best is not None:
        model.load_state_dict(best[2])
    return {"epochs_run": sum(1 for h in history if h["epoch"] > 0), "steps": step, "wall_s": timer.seconds(),
            "best_epoch": best[1] if best else None,
            "selected_by": "select" if history and "select" in history[-1] else "val_loss",
            "stopped_by": stopped_by, "batch_size": bs,
            "precision": "bf16 autocast" if uses_bf16(args, device) else "fp32", "history": history}


def portable_args(args):
    """The run's options as a shipped checkpoint may carry them: a path inside the repository as
    the repository names it, a path outside it by its last component only (no machine's paths)."""
    from .report import repo_relative
    out = {}
    for key, value in vars(args).items():
        if key in ("data", "out", "init") and value is not None:
            value = repo_relative(value)
            if Path(value).is_absolute():
                value = Path(value).name
        out[key] = value
    return out


def save_checkpoint(path, model, args, train_info):
    torch.save({"model": model.state_dict(), "args": portable_args(args), "train": train_info}, path)


def load_init(model, path):
    """Fine-tuning start: weights of a checkpoint written by save_checkpoint."""
    model.load_state_dict(torch.load(path, map_location="cpu")["model"])
