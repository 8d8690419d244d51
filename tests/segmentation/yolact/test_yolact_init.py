"""Fine-tuning from a checkpoint with another head (``p2ag train segmenter --init``)."""

from __future__ import annotations

import pytest

torch = pytest.importorskip("torch")


def tiny(classes: list[str], **kw):
    from p2ag.segmentation.yolact.config import YolactConfig
    from p2ag.segmentation.yolact.model import Yolact

    torch.manual_seed(len(classes))
    cfg = YolactConfig(backbone="slim", size=128, fpn_channels=32, num_prototypes=8, proto_channels=32,
                       head_channels=32, class_names=classes, **kw)
    return Yolact(cfg)


def test_one_class_weights_go_into_a_four_class_model_except_the_class_layer():
    from p2ag.segmentation.yolact.train import load_matching_weights

    src = tiny(["tomato"])
    dst = tiny(["ripe", "half_ripe", "unripe", "rotten"])
    before = {k: v.clone() for k, v in dst.state_dict().items()}
    n, skipped = load_matching_weights(dst, src.state_dict())
    after, given = dst.state_dict(), src.state_dict()
    assert skipped, "the class layer has another shape and must be left fresh"
    assert n == len(after) - len(skipped)
    for k in skipped:  # only shape-mismatched tensors are skipped, and they are untouched
        assert given[k].shape != after[k].shape
        assert torch.equal(after[k], before[k])
    for k in after:
        if k not in skipped:
            assert torch.equal(after[k], given[k])


def test_a_checkpoint_sharing_nothing_is_refused():
    from p2ag.errors import InputError
    from p2ag.segmentation.yolact.train import load_matching_weights

    with pytest.raises(InputError, match="shares no weights"):
        load_matching_weights(tiny(["tomato"]), {"not.a.layer": torch.zeros(3)})


def test_train_cli_rejects_an_init_file_that_is_not_a_checkpoint(tmp_path, one_square_set):
    import subprocess
    import sys

    bad = tmp_path / "bad.pt"
    bad.write_text("not a checkpoint")
    run = tmp_path / "run"
    r = subprocess.run([sys.executable, "-m", "p2ag.cli", "train", "segmenter", "--train", one_square_set, "--out", str(run),
                        "--init", str(bad), "--iters", "1"], capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "bad.pt: not a YOLACT checkpoint" in r.stderr, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    assert not run.exists()
