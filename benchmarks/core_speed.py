"""Speed of the sensor's render and the guidance, as ratios to a memory-bound reference.

Reference: one `np.take` gather of a 512 x 424 float32 frame from a 512-entry table (seeded
random indices, into a preallocated frame), timed in the same process, interleaved with the
measurement (gather, then the measured call; the reverse order on the next frame). Measured:
`render_mm` with noise from a NoiseBank, as the sensor node calls it, per frame along a path
through a scene; target median <= 2.5 x the gather's median (issue 15, any scene of up to
10 obstacles), on the 10-obstacle scene below (tall and short boxes, cylinders, walls), on
the Fig. 20 scene (configs/paper/fig20_burst_loss.yaml) and on ten low walls diagonally
across the view: every one drawn by the exact path over most of the image, once the
costliest kind of scene found (random 10-obstacle scenes: median 1.2, the worst of 200 below
2.4), with the layout's per-row spans (cpsnav/sensing/layout.py) about 1.5; and on ten
overlapping low boxes rising one behind the other, each roof seen over the one in front,
the costliest scene now known (2.4-2.9 while only a nearer face hid a farther block; 2.2-2.35
since a nearer roof hides it too and a taller block behind hides the nearer one's far
part).
For information: the render without noise, and the guidance on millimetre frames
(`step_mm`, as the guidance node calls it), and what rendering only the consumed pixels
would cost (the guidance's ROI, the recorder's scaled frames).
Clock: the thread's CPU time (time.thread_time), with one OpenCV thread as every agent of a
run has (cpsnav.runtime.procs.SINGLE_THREADED): the machine's other load stays out of both
figures (wall-clock medians on a shared 2-core machine swing by 2-4x between runs; `--clock
wall` measures them so).

    .venv/bin/python benchmarks/core_speed.py [--frames 300] [--clock cpu|wall]
"""

import argparse
import math
import statistics
import time
from pathlib import Path

import cv2
import numpy as np
from targets import target

from cpsnav.config import (
    Box,
    Cylinder,
    GuidanceConfig,
    RecordingConfig,
    RobotConfig,
    SensorConfig,
    Wall,
    load_scenario,
)
from cpsnav.guidance import Guidance
from cpsnav.sensing import DepthCamera, NoiseBank

RENDER_TARGET = 2.5  # render_mm median / gather median
CLOCKS = {"cpu": time.thread_time, "wall": time.perf_counter}
CLOCK = [CLOCKS["cpu"]]  # set from --clock
FIG20 = Path(__file__).resolve().parents[1] / "configs" / "paper" / "fig20_burst_loss.yaml"

SCENE = [
    Box(center=(1.5, 0.8), size=(0.4, 0.4)),
    Box(center=(2.5, -0.6), size=(0.5, 0.3), yaw_deg=30.0),
    Box(center=(0.9, 0.2), size=(0.3, 0.3), height=0.25),  # short: seen from above
    Box(center=(1.8, -1.0), size=(0.3, 0.6), height=0.6),
    Cylinder(center=(1.2, -0.4), radius=0.15),
    Cylinder(center=(3.0, 0.2), radius=0.2, height=0.3),
    Cylinder(center=(2.0, 0.0), radius=0.1, height=0.4),
    Wall(start=(4.0, -2.0), end=(4.0, 2.0)),
    Wall(start=(0.0, 1.8), end=(4.0, 1.8)),
    Wall(start=(0.0, -1.8), end=(4.0, -1.8)),
]


LOW_WALLS = [  # 0.3 m, below the camera: seen from above, drawn exactly
    Wall(start=(0.5 + 0.3 * k, -3.0), end=(2.5 + 0.3 * k, 3.0), height=0.3) for k in range(10)
]
LOW_BOXES = [  # 0.10-0.37 m, overlapping in the view, each taller than the one in front
    Box(center=(0.8 + 0.3 * k, 0.1 * k), size=(0.5, 3.0), yaw_deg=20.0, height=0.1 + 0.03 * k)
    for k in range(10)
]


def poses(n: int, length: float) -> list[tuple[float, float, float]]:
    """A gentle S-curve `length` metres along x, so frames differ."""
    return [(length * k / n, 0.05 * math.sin(k / 7), 0.1 * math.sin(k / 11)) for k in range(n)]


class Gather:
    """The reference: one np.take of a full float32 frame from a 512-entry table."""

    def __init__(self, shape: tuple[int, int]):
        rng = np.random.default_rng(0)
        self.table = rng.random(512, dtype=np.float32)
        self.index = rng.integers(0, 512, size=shape)
        self.out = np.empty(shape, np.float32)

    def __call__(self, _arg: object) -> None:
        np.take(self.table, self.index, out=self.out)


def interleaved_medians(fn, args: list, reference, warmup: int = 20) -> tuple[float, float]:
    """Median CPU seconds of fn(a) over args and of reference(a), timed alternately."""
    for a in args[:warmup]:
        fn(a)
        reference(a)
    times: tuple[list[float], list[float]] = ([], [])
    for k, a in enumerate(args):
        pair = ((0, fn), (1, reference)) if k % 2 else ((1, reference), (0, fn))
        for slot, call in pair:
            t0 = CLOCK[0]()
            call(a)
            times[slot].append(CLOCK[0]() - t0)
    return statistics.median(times[0]), statistics.median(times[1])


def report(name: str, fn, args: list, reference, bound: float | None) -> None:
    ms, ref_ms = (1e3 * t for t in interleaved_medians(fn, args, reference))
    ratio = ms / ref_ms
    print(f"{name:52s} {ms:6.3f} ms  gather {ref_ms:6.3f} ms  ratio {ratio:5.2f}")
    if bound is not None:
        print(target(f"{name}: time / one gather", ratio, "<=", bound))


def consumed(sensor: SensorConfig, obstacles: list, path: list, label: str) -> None:
    """What rendering only the consumed pixels would cost (not built: README, Benchmarks):
    the guidance's ROI every frame plus the recorder's scaled frame every n-th, each from a
    camera cropped or scaled to those pixels, against the full render_mm, interleaved."""
    roi = Guidance(GuidanceConfig(), DepthCamera(sensor), RobotConfig().width).roi
    rec = RecordingConfig()
    cropped = sensor.model_copy(update={
        "width": roi.width, "height": roi.height, "cx": sensor.cx - roi.left,
        "cy": sensor.cy - roi.top})
    k = rec.depth_scale
    scaled = sensor.model_copy(update={
        "width": round(sensor.width * k), "height": round(sensor.height * k),
        "fx": sensor.fx * k, "fy": sensor.fy * k, "cx": sensor.cx * k, "cy": sensor.cy * k})
    full, part, small = (DepthCamera(c) for c in (sensor, cropped, scaled))
    banks = [NoiseBank(np.random.default_rng(1), frame_size=c.shape[0] * c.shape[1])
             for c in (full, part, small)]
    whole, roi_only = interleaved_medians(lambda p: full.render_mm(p, obstacles, banks[0]), path,
                                          lambda p: part.render_mm(p, obstacles, banks[1]))
    recorded, _ = interleaved_medians(lambda p: small.render_mm(p, obstacles, banks[2]), path,
                                      lambda p: None)
    share = (roi_only + recorded / rec.depth_every_n) / whole
    print(f"{'  only the consumed pixels, ' + label:52s} {share:5.2f} x the full "
          f"render_mm (ROI {roi.width} x {roi.height}, every {rec.depth_every_n}th frame "
          f"at scale {k}; not built)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=300)
    parser.add_argument("--clock", choices=sorted(CLOCKS), default="cpu",
                        help="the thread's CPU time (default) or wall-clock time")
    args = parser.parse_args()
    n, CLOCK[0] = args.frames, CLOCKS[args.clock]
    cv2.setNumThreads(1)
    fig20 = load_scenario(FIG20)
    print(f"frames per measurement: {n} (after warm-up), {args.clock} clock; "
          "ratios: median / gather median")
    for label, sensor, obstacles, path in (
        ("10-obstacle scene", SensorConfig(), SCENE, poses(n, 0.3)),
        ("Fig. 20 scene", fig20.sensor, list(fig20.world.obstacles), poses(n, 2.0)),
    ):
        camera = DepthCamera(sensor)
        gather = Gather(camera.shape)
        bank = NoiseBank(np.random.default_rng(1), frame_size=camera.shape[0] * camera.shape[1])
        report(f"render_mm, noise (sensor node), {label}",
               lambda p, c=camera, o=obstacles, b=bank: c.render_mm(p, o, b), path, gather,
               RENDER_TARGET)
        report(f"render, no noise, {label}", lambda p, c=camera, o=obstacles: c.render(p, o),
               path, gather, None)
        consumed(sensor, obstacles, path, label)
    camera = DepthCamera(SensorConfig())
    bank = NoiseBank(np.random.default_rng(1), frame_size=camera.shape[0] * camera.shape[1])
    for label, obstacles in (("ten low walls", LOW_WALLS), ("ten low boxes", LOW_BOXES)):
        report(f"render_mm, noise (sensor node), {label}",
               lambda p, o=obstacles: camera.render_mm(p, o, bank), poses(n, 0.3),
               Gather(camera.shape), RENDER_TARGET)
    guidance = Guidance(GuidanceConfig(), camera, RobotConfig().width)
    bank = NoiseBank(np.random.default_rng(2))
    frames = [camera.render_mm(p, SCENE, bank) for p in poses(n, 0.3)]
    report("guidance, step_mm, 10-obstacle scene", guidance.step_mm, frames,
           Gather(camera.shape), None)


if __name__ == "__main__":
    main()
