"""The GIL is released while a prediction runs: Python code goes on in another thread."""

import threading
import time


def test_gil_is_released_during_predict(predictor, sample):
    c = sample["camera"]
    started, done = threading.Event(), threading.Event()
    elapsed = {}

    def work():
        started.set()
        t = time.perf_counter()
        predictor.predict_rgbd(sample["depth"], c["K"], depth_scale=c["depth_scale"])
        elapsed["s"] = time.perf_counter() - t
        done.set()

    worker = threading.Thread(target=work)
    worker.start()
    started.wait()
    ticks = 0
    while not done.is_set():
        ticks += 1
    worker.join()
    # Holding the GIL, the native call would leave this loop a few switch intervals (5 ms each)
    # at most; released, it spins all along.
    assert elapsed["s"] > 0.05
    assert ticks > 20_000, f"{ticks} loop iterations in {elapsed['s']:.3f} s of prediction"
