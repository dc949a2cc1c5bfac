"""Training precision: bfloat16 autocast where the CPU supports it, float32 on request, and the
weights float32 either way (the exported models are float32)."""

import argparse

import pytest
import torch

from untangle_train import trainer
from untangle_train.hulk import Hulk


def args(precision):
    return argparse.Namespace(precision=precision, init=None)


def test_fp32_on_request_and_bf16_only_where_supported():
    cpu = torch.device("cpu")
    assert not trainer.uses_bf16(args("fp32"), cpu)
    assert trainer.uses_bf16(args("auto"), cpu) == torch.ops.mkldnn._is_mkldnn_bf16_supported()


def test_bf16_autocast_runs_the_model_in_bf16_and_keeps_float32_weights():
    cpu = torch.device("cpu")
    if not trainer.uses_bf16(args("auto"), cpu):
        pytest.skip("this CPU has no bfloat16: float32 only, covered above")
    model = trainer.new_model(Hulk, args("bf16"), cpu)
    with trainer.autocast(args("bf16"), cpu):
        out = model.body(torch.zeros(1, 3, 240, 320))
    assert out.dtype == torch.bfloat16
    assert all(p.dtype == torch.float32 for p in model.parameters())
    with trainer.autocast(args("fp32"), cpu):
        assert model.body(torch.zeros(1, 3, 240, 320)).dtype == torch.float32
