"""Mask re-scoring: score = class probability x maskness ** exponent; the threshold stays on the class."""

from __future__ import annotations

import numpy as np
import pytest

from p2ag.segmentation.yolact.postprocess import maskness, postprocess, proto_logits


def _outputs():
    """Two detections on an 8 x 8 prototype grid: A (class 0.9) on the left half with a blurred mask
    (logit 0.2: sigmoid 0.55), B (class 0.8) on the right half with a crisp one (logit 6: 0.9975)."""
    proto = np.full((8, 8, 2), -1.0, np.float32)
    proto[:, :4, 0] = 1.0
    proto[:, 4:, 1] = 1.0
    coef = np.array([[0.2, 0.0], [0.0, 6.0]], np.float32)
    anchors = np.array([[0.25, 0.5, 0.5, 1.0], [0.75, 0.5, 0.5, 1.0]], np.float32)  # centre form; loc 0 = the anchor
    loc = np.zeros((2, 4), np.float32)
    conf = np.array([[0.1, 0.9], [0.2, 0.8]], np.float32)
    return loc, conf, coef, proto, anchors


def test_maskness_is_the_mean_sigmoid_of_the_on_pixels_in_the_box():
    loc, conf, coef, proto, anchors = _outputs()
    logits = proto_logits(proto, coef)
    boxes = np.array([[0.0, 0.0, 0.5, 1.0], [0.5, 0.0, 1.0, 1.0]])
    sig = lambda z: 1.0 / (1.0 + np.exp(-z))  # noqa: E731
    np.testing.assert_allclose(maskness(logits, boxes), [sig(0.2), sig(6.0)], rtol=1e-6)
    assert maskness(-np.abs(logits), boxes).tolist() == [0.0, 0.0]  # no on-pixel


@pytest.mark.parametrize("exponent", [0.0, 2.0])
def test_rescoring_reorders_but_keeps_the_masks_the_class_threshold_keeps(exponent):
    loc, conf, coef, proto, anchors = _outputs()
    inst = postprocess(loc, conf, coef, proto, anchors, 16, 16, score_threshold=0.5, mask_rescore=exponent)
    assert len(inst) == 2  # A's re-scored 0.27 is under 0.5, but the threshold is on its class probability 0.9
    left = inst.masks[:, :, :8].any(axis=(1, 2))
    if exponent == 0.0:
        assert left.tolist() == [True, False]
        np.testing.assert_allclose(inst.scores, [0.9, 0.8], rtol=1e-6)
    else:
        sig = lambda z: 1.0 / (1.0 + np.exp(-z))  # noqa: E731
        assert left.tolist() == [False, True]  # the crisp mask now ranks first
        np.testing.assert_allclose(inst.scores, [0.8 * sig(6.0) ** 2, 0.9 * sig(0.2) ** 2], rtol=1e-5)
    assert inst.masks[:, :, :8].sum() == inst.masks[:, :, 8:].sum() == 16 * 8  # each half, whole


def test_pipelines_whose_thresholds_were_tuned_on_class_scores_turn_it_off():
    from p2ag.pipeline import Pipeline
    from p2ag.segmentation.yolact.runtime import DEFAULT_INT8_MODEL, MASK_RESCORE

    if not DEFAULT_INT8_MODEL.is_file():
        pytest.skip("no shipped YOLACT")
    assert MASK_RESCORE > 0
    assert Pipeline.default(threads=1, classify=False).segmenter.mask_rescore == MASK_RESCORE
    assert Pipeline.default(threads=1, classify=False, class_scores=True).segmenter.mask_rescore == 0.0
    from p2ag.sim.config import sim_pipeline

    sim = sim_pipeline(threads=1).segmenter
    assert sim.mask_rescore == 0.0 and sim.purple_balance is False  # the camera's input and scores as tuned
    assert Pipeline.default(threads=1, classify=False).segmenter.purple_balance is True
