import numpy as np
import pytest

from p2ag.errors import InputError
from p2ag.types import CameraIntrinsics, Frame, Instances, validate_rigid_transform


def test_camera_from_dict_reads_values():
    cam = CameraIntrinsics.from_dict({"fx": 500, "fy": 510.5, "cx": 319.5, "cy": 239.5, "width": 640, "height": 480})
    assert cam.K[0, 0] == 500 and cam.K[1, 1] == 510.5 and cam.K[0, 2] == 319.5
    assert cam.size == (640, 480)


@pytest.mark.parametrize(
    "data, fault",
    [
        ({"fx": 500, "fy": 500, "cx": 1, "cy": 1, "width": 640}, "missing camera intrinsic(s): height"),
        ({"fx": 0, "fy": 500, "cx": 1, "cy": 1, "width": 640, "height": 480}, "'fx' must be a positive number"),
        ({"fx": 500, "fy": -1, "cx": 1, "cy": 1, "width": 640, "height": 480}, "'fy' must be a positive number"),
        ({"fx": "a", "fy": 500, "cx": 1, "cy": 1, "width": 640, "height": 480}, "'fx' must be a number"),
        ({"fx": 500, "fy": 500, "cx": 1, "cy": 1, "width": 0, "height": 480}, "'width' must be a positive number"),
    ],
)
def test_camera_errors_name_the_source(data, fault):
    with pytest.raises(InputError) as exc:
        CameraIntrinsics.from_dict(data, source="cam.json")
    assert str(exc.value).startswith("cam.json: ")
    assert fault in str(exc.value)


def test_camera_from_fov():
    cam = CameraIntrinsics.from_fov(640, 480, np.deg2rad(90))
    assert cam.fy == pytest.approx(240.0)
    assert (cam.cx, cam.cy) == (319.5, 239.5)


def test_instances_validate_and_slice():
    masks = np.zeros((3, 5, 5), bool)
    masks[0, 1:3, 1:3] = True
    masks[1, 0, 0] = True
    masks[2, 4, 2:5] = True
    inst = Instances.from_masks(masks, np.array([0.9, 0.5, 0.7]))
    assert len(inst) == 3
    np.testing.assert_array_equal(inst.boxes[0], [1, 1, 3, 3])
    np.testing.assert_array_equal(inst.boxes[2], [2, 4, 5, 5])
    sub = inst[np.array([2, 0])]
    assert len(sub) == 2 and sub.scores.tolist() == pytest.approx([0.7, 0.9])
    assert len(inst[1]) == 1
    assert inst[inst.scores > 0.6].masks.shape == (2, 5, 5)
    with pytest.raises(ValueError):
        Instances(masks, np.zeros((2, 4)), np.zeros(3))
    empty = Instances.empty(4, 6)
    assert len(empty) == 0 and empty.image_size == (4, 6) and empty.boxes.shape == (0, 4)


def test_from_masks_drops_empty_masks():
    masks = np.zeros((2, 4, 4), bool)
    masks[1, 2, 2] = True
    inst = Instances.from_masks(masks)
    assert len(inst) == 1


def test_frame_checks_depth_size():
    cam = CameraIntrinsics(100, 100, 4.5, 3.5, 10, 8)
    Frame(np.zeros((8, 10, 3), np.uint8), cam, np.zeros((8, 10), np.float32))
    with pytest.raises(InputError, match="depth is 9x8 but rgb is 10x8"):
        Frame(np.zeros((8, 10, 3), np.uint8), cam, np.zeros((8, 9), np.float32))


def test_rigid_transform_validation():
    validate_rigid_transform(np.eye(4))
    bad = np.eye(4)
    bad[0, 0] = 2
    with pytest.raises(InputError, match="not a rotation"):
        validate_rigid_transform(bad)
    with pytest.raises(InputError, match="4x4"):
        validate_rigid_transform([[1, 0], [0, 1]])
