"""The trainer returns the epoch with the best validation, not the last one."""

import argparse

import torch

from untangle_train import trainer


def args(**kw):
    base = dict(epochs=3, max_minutes=0.0, batch_size=4, lr=1e-2, weight_decay=0.0, seed=0,
                precision="fp32", init=None)
    return argparse.Namespace(**{**base, **kw})


def run(scores, **kw):
    model = torch.nn.Linear(2, 1)
    x, y = torch.randn(16, 2), torch.randn(16, 1)
    seen = []

    def loss_fn(idx):
        return ((model(x[idx]) - y[idx]) ** 2).mean()

    def val_fn():
        seen.append(model.weight.detach().clone())
        return {"val_loss": 1.0, "select": scores[len(seen) - 1]}

    info = trainer.fit(model, 16, loss_fn, val_fn, args(**kw))
    return model, seen, info


def test_the_best_epoch_is_kept():
    model, seen, info = run([0.5, 0.9, 0.4])
    assert info["best_epoch"] == 2 and info["selected_by"] == "select"
    assert torch.equal(model.weight, seen[1])
    assert not torch.equal(seen[1], seen[2]), "the last epoch did change the weights"


def test_a_fine_tuned_checkpoint_no_epoch_beats_is_kept():
    model, seen, info = run([0.8, 0.5, 0.6, 0.7], init="some.pt")
    assert info["best_epoch"] == 0 and info["epochs_run"] == 3
    assert torch.equal(model.weight, seen[0])
