"""The pipeline's one-thread BLAS context: it limits OpenBLAS while a frame is processed, gives the
threads back afterwards, and leaves the numbers of a mask-assembly-sized product unchanged."""

import numpy as np
from threadpoolctl import threadpool_info

from p2ag.pipeline import Pipeline, one_blas_thread
from p2ag.types import CameraIntrinsics, Frame, Instances


def _blas_threads():
    return [i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"]


def test_one_blas_thread_limits_and_restores():
    before = _blas_threads()
    with one_blas_thread():
        assert all(n == 1 for n in _blas_threads())
    assert _blas_threads() == before


def test_product_is_the_same_on_one_thread():
    rng = np.random.default_rng(0)
    proto = rng.normal(size=(138 * 138, 32)).astype(np.float32)
    coef = rng.normal(size=(25, 32)).astype(np.float32)
    ref = proto @ coef.T
    with one_blas_thread():
        one = proto @ coef.T
    assert np.array_equal(ref, one)


class _Seg:
    name = "stub"

    def __init__(self):
        self.threads_seen = None

    def segment(self, rgb):
        self.threads_seen = _blas_threads()
        m = np.zeros((1,) + rgb.shape[:2], bool)
        m[0, 2:6, 3:8] = True
        return Instances(masks=m, boxes=np.array([[3, 2, 8, 6]], np.float32), scores=np.array([0.9], np.float32))


def test_process_runs_under_the_limit():
    seg = _Seg()
    before = _blas_threads()
    rgb = np.zeros((10, 12, 3), np.uint8)
    res = Pipeline(seg, None).process(Frame(rgb=rgb, camera=CameraIntrinsics(10.0, 10.0, 6.0, 5.0, 12, 10)), view="v")
    assert all(n == 1 for n in seg.threads_seen)
    assert _blas_threads() == before
    assert len(res.observations) == 1 and res.observations[0].area_px == 20
