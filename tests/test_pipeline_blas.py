"""The pipeline's one-thread BLAS: from its first frame on, OpenBLAS uses one thread (no spinning
worker), and the numbers of a mask-assembly-sized product agree with its threads' to float32 rounding
(bit-equal on some CPUs; OpenBLAS's Haswell kernels on 2 threads split the sums differently, about 1e-6
relative, far below what moves a mask's 0.5 cut)."""

import numpy as np
from threadpoolctl import threadpool_info

from p2ag.pipeline import Pipeline, one_blas_thread
from p2ag.types import CameraIntrinsics, Frame, Instances


def _blas_threads():
    """numpy's own BLAS (the one its products use); torch or scipy may load others."""
    return [i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas" and "numpy" in i["filepath"]]


def test_product_is_the_same_on_one_thread():
    from threadpoolctl import threadpool_limits

    rng = np.random.default_rng(0)
    proto = rng.normal(size=(138 * 138, 32)).astype(np.float32)
    coef = rng.normal(size=(25, 32)).astype(np.float32)
    with threadpool_limits(limits=2, user_api="blas"):
        ref = proto @ coef.T
    with threadpool_limits(limits=1, user_api="blas"):
        one = proto @ coef.T
    np.testing.assert_allclose(one, ref, rtol=1e-5, atol=1e-4)


class _Seg:
    name = "stub"

    def __init__(self):
        self.threads_seen = None

    def segment(self, rgb):
        self.threads_seen = _blas_threads()
        m = np.zeros((1,) + rgb.shape[:2], bool)
        m[0, 2:6, 3:8] = True
        return Instances(masks=m, boxes=np.array([[3, 2, 8, 6]], np.float32), scores=np.array([0.9], np.float32))


def test_process_runs_on_one_blas_thread():
    from threadpoolctl import threadpool_limits

    seg = _Seg()
    rgb = np.zeros((10, 12, 3), np.uint8)
    frame = Frame(rgb=rgb, camera=CameraIntrinsics(10.0, 10.0, 6.0, 5.0, 12, 10))
    threadpool_limits(limits=2, user_api="blas")  # other code (a batch worker) gave BLAS two threads
    res = Pipeline(seg, None).process(frame, view="v")
    assert seg.threads_seen == [1]
    assert _blas_threads() == [1]  # and it stays (restoring would restart the spinning)
    with threadpool_limits(limits=2, user_api="blas"):
        Pipeline(seg, None).process(frame, view="w")
        assert seg.threads_seen == [1]  # set again at every frame
    assert len(res.observations) == 1 and res.observations[0].area_px == 20
