"""The training report names paths inside the repository relative to it."""

from untangle_train.report import REPO_ROOT, data_info, repo_relative


def test_paths_inside_the_repository_become_relative():
    assert repo_relative(REPO_ROOT / "data" / "hulk") == "data/hulk"
    assert repo_relative(str(REPO_ROOT / "models")) == "models"
    assert data_info(REPO_ROOT / "data" / "loki", 3, 1, 1)["dir"] == "data/loki"


def test_other_arguments_are_unchanged():
    assert repo_relative("/somewhere/else/data") == "/somewhere/else/data"
    assert repo_relative("--seed") == "--seed"
    assert repo_relative("data/hulk") == "data/hulk"


def test_checkpoint_arguments_name_no_machine_path():
    import argparse

    from untangle_train.trainer import portable_args

    args = argparse.Namespace(data=str(REPO_ROOT / "data" / "hulk"), out="/tmp/xyz/models",
                              init=None, seed=3, max_minutes=5.0)
    assert portable_args(args) == {"data": "data/hulk", "out": "models", "init": None,
                                   "seed": 3, "max_minutes": 5.0}
