"""Time one 2400 x 2400 photo through ``egbm segment`` end to end, per step, on one core.

Usage: ``NUMBA_NUM_THREADS=1 OMP_NUM_THREADS=1 python benchmarks/imaging_speed.py [--size 2400]``.
Prints the time of each step; asserts nothing.
"""

from __future__ import annotations

import argparse
import os

for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ.setdefault(var, "1")

import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import cv2  # noqa: E402

cv2.setNumThreads(1)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", type=int, default=2400)
    parser.add_argument("--specimen", type=int, default=1)
    args = parser.parse_args()
    from egbm.imaging.photo import read_photo
    from egbm.imaging.pipeline import process_photo, write_outputs
    from egbm.imaging.segment import Thresholds
    from egbm.synth import TABLE1_THRESHOLDS, make_photo

    t0 = time.perf_counter()
    photo = make_photo(specimen=args.specimen, seed=100 + args.specimen, size_px=args.size)
    print(f"(stand-in photo generated in {time.perf_counter() - t0:.1f} s, not counted)")
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "photo.png"
        cv2.imwrite(str(path), photo.rgb[:, :, ::-1])
        steps = {}
        t_all = time.perf_counter()
        t0 = time.perf_counter()
        rgb = read_photo(path)
        steps["read"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        result = process_photo(rgb, pixel_size_m=photo.pixel_size_m,
                               thresholds=Thresholds(*TABLE1_THRESHOLDS[args.specimen]))
        steps["process (total)"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        write_outputs(result, Path(tmp) / "out", figures=False)
        steps["write outputs"] = time.perf_counter() - t0
        t_core = time.perf_counter() - t_all
        t0 = time.perf_counter()
        write_outputs(result, Path(tmp) / "out_fig", figures=True)
        steps["write outputs with figures"] = time.perf_counter() - t0
    print(f"photo {args.size} x {args.size} px, {result.summary['grain_counts']['all']} grains, "
          f"{result.summary['fabric']['n_vertices']} polygon vertices")
    for name, value in result.timings_s.items():
        print(f"  process / {name:28s} {value:7.3f} s")
    for name, value in steps.items():
        print(f"  {name:38s} {value:7.3f} s")
    print(f"end to end without figures: {t_core:.2f} s (target < 10 s); "
          f"with figures: {t_core - steps['write outputs'] + steps['write outputs with figures']:.2f} s")


if __name__ == "__main__":
    main()
