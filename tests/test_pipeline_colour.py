"""The pipeline measures each classified fruit's share of red-to-orange pixels beside its label
(``coloured_px_share``, read by the pick gate), and only where a classifier ran."""

import numpy as np

from p2ag import LABELS
from p2ag.pipeline import Pipeline
from p2ag.types import CameraIntrinsics, Frame, Instances


class _Seg:
    name = "stub"

    def segment(self, rgb):
        m = np.zeros((1,) + rgb.shape[:2], bool)
        m[0, 2:6, 2:10] = True  # 4 x 8: columns 2..5 red, 6..9 green
        return Instances(masks=m, boxes=np.array([[2, 2, 10, 6]], np.float32), scores=np.array([0.9], np.float32))


class _Ripe:
    def predict(self, rgb, instances):
        return ["ripe"] * len(instances), np.tile(np.eye(len(LABELS))[0], (len(instances), 1))


def _frame():
    rgb = np.zeros((10, 12, 3), np.uint8)
    rgb[:, :6] = (210, 30, 25)
    rgb[:, 6:] = (50, 170, 40)
    return Frame(rgb=rgb, camera=CameraIntrinsics(10.0, 10.0, 6.0, 5.0, 12, 10))


def test_classified_fruit_carry_their_coloured_pixel_share():
    (obs,) = Pipeline(_Seg(), _Ripe()).process(_frame(), view="v").observations
    assert obs.label == "ripe" and obs.coloured_px_share == 0.5
    assert obs.to_json()["coloured_px_share"] == 0.5
    sample = obs.colour_sample  # every pixel of the 32-pixel mask, for the map's surface colour
    assert len(sample.uv) == 32 and int(sample.red.sum()) == 16
    assert "colour_sample" not in obs.to_json()


def test_without_a_classifier_there_is_no_share():
    (obs,) = Pipeline(_Seg(), None).process(_frame(), view="v").observations
    assert obs.coloured_px_share is None and "coloured_px_share" not in obs.to_json()
    assert obs.colour_sample is None


def test_classified_fruit_carry_their_dark_skin_share():
    """One of the mask's four rows of red skin is dark brown-red (value 60 under 0.4 x 210): 4 of its 16 skin pixels
    (the green half is not skin) are dark, in the observation and in its JSON; without a classifier there is none."""
    frame = _frame()
    frame.rgb[2, :6] = (60, 9, 7)
    (obs,) = Pipeline(_Seg(), _Ripe()).process(frame, view="v").observations
    assert obs.coloured_px_share == 0.5 and obs.dark_px_share == 0.25
    assert obs.to_json()["dark_px_share"] == 0.25
    (bare,) = Pipeline(_Seg(), None).process(frame, view="v").observations
    assert bare.dark_px_share is None and "dark_px_share" not in bare.to_json()
