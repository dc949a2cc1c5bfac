"""Which checkpoint a retrain fine-tunes from: the models folder's, at the size asked for."""

import torch

from untangle_train.train_all import init_checkpoint


def test_a_checkpoint_of_the_size_asked_for_is_fine_tuned(tmp_path):
    torch.save({"model": {}, "args": {"size": "s"}}, tmp_path / "hulk.pt")
    torch.save({"model": {}, "args": {}}, tmp_path / "loki.pt")
    assert init_checkpoint(str(tmp_path), "hulk", ["s"]) == tmp_path / "hulk.pt"
    assert init_checkpoint(str(tmp_path), "loki", []) == tmp_path / "loki.pt"


def test_another_size_a_missing_file_or_no_folder_trains_afresh(tmp_path):
    torch.save({"model": {}, "args": {"size": "s"}}, tmp_path / "hulk.pt")
    assert init_checkpoint(str(tmp_path), "hulk", ["l"]) is None
    assert init_checkpoint(str(tmp_path), "spiderman", ["s"]) is None
    assert init_checkpoint(None, "hulk", ["s"]) is None
