"""``p2ag models``: every shipped model with its size, sha256 and model card."""

from __future__ import annotations

import hashlib
import json

from p2ag.models import MODELS_DIR, shipped_models
from p2ag.models.catalog import installed_models, model_card


def test_every_shipped_model_has_a_card_and_a_true_hash():
    infos = installed_models()
    assert {m.name for m in infos} >= {"yolact_tomato.onnx", "ripeness_lr.npz", "pick_paper.json", "pick_extended.json"}
    for m in infos:
        assert m.card is not None and m.card.is_file(), f"{m.name} has no model card"
        assert m.title
        assert m.size_bytes == (MODELS_DIR / m.name).stat().st_size > 0
        assert m.sha256 == hashlib.sha256((MODELS_DIR / m.name).read_bytes()).hexdigest()


def test_the_card_rule(tmp_path):
    (tmp_path / "a_x.onnx").write_bytes(b"1")
    (tmp_path / "a_MODEL_CARD.md").write_text("# A\n")
    (tmp_path / "b_y.npz").write_bytes(b"1")
    (tmp_path / "b_y.md").write_text("# own\n")
    (tmp_path / "b_MODEL_CARD.md").write_text("# family\n")
    (tmp_path / "c.json").write_text("{}")
    assert model_card(tmp_path / "a_x.onnx") == tmp_path / "a_MODEL_CARD.md"
    assert model_card(tmp_path / "b_y.npz") == tmp_path / "b_y.md"
    assert model_card(tmp_path / "c.json") is None


def test_p2ag_models_lists_them(run_cli):
    res = run_cli("models")
    assert res.returncode == 0, res.stderr
    lines = res.stdout.splitlines()
    assert lines[0].startswith(f"{len(shipped_models())} model(s) in ")
    onnx = next(line for line in lines if line.startswith("yolact_tomato.onnx"))
    assert hashlib.sha256((MODELS_DIR / "yolact_tomato.onnx").read_bytes()).hexdigest() in onnx
    assert "yolact_tomato.md" in onnx
    res = run_cli("models", "--json")
    data = json.loads(res.stdout)
    assert [d["name"] for d in data] == [p.name for p in shipped_models()]
    assert all(set(d) == {"name", "path", "bytes", "sha256", "card", "title"} for d in data)
