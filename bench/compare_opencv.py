#!/usr/bin/env python3
"""Compare lumitexel's HDR merge of an rgb8 bracket with OpenCV's Debevec merge of the same frames.

What it does: reads a capture folder written by `lumitexel capture --format rgb8 --hdr` on a
simulated camera (capture.json, the light frames' 8-bit PNGs, hdr.exr and truth_000.exr, the
noise-free radiance), recovers the response with cv2.createCalibrateDebevec().process and merges
with cv2.createMergeDebevec().process (each timed with time.perf_counter), then scores OpenCV's
result and lumitexel's against the truth. Both results are relative (8-bit frames carry no
absolute scale), so each gets one scale factor, the median of truth/merged over object pixels.
Errors are relative, |s*merged - truth| / truth, per channel value:
  - "object": median over values with truth > 1e-3 * max(truth) (a simple stand-in for "at least
    10x the noise floor": the background the lamp does not light is far below it),
  - "highlight": median over the top 0.1 % of truth values (the specular peak).
Values a method left non-finite or <= 0 count as missing and are reported, not scored.
Prints one JSON summary on stdout.

Run (after `pip install opencv-python-headless numpy`; see BENCHMARKS.md, "HDR merge"):
    python3 bench/compare_opencv.py CAPTURE_DIR [--lumitexel FILE]
FILE defaults to CAPTURE_DIR/hdr.exr (the daemon's merge); pass CAPTURE_DIR/merged.exr to score
the offline `lumitexel hdr` result instead.
"""

import argparse
import json
import os
import resource
import sys
import time

os.environ["OPENCV_IO_ENABLE_OPENEXR"] = "1"
import cv2  # noqa: E402  (must come after the environment variable)
import numpy as np  # noqa: E402


def read_exr_rgb(path):
    """An OpenEXR file's R, G, B channels as float32 H×W×3 in RGB order."""
    image = cv2.imread(path, cv2.IMREAD_UNCHANGED)
    if image is None:
        sys.exit(f"cannot read {path}")
    return np.ascontiguousarray(image[:, :, 2::-1], dtype=np.float32)


def score(merged, truth, object_mask, highlight_mask):
    """Scale fit and relative errors of one method against the truth."""
    usable = np.isfinite(merged) & (merged > 0)
    fit = object_mask & usable
    scale = float(np.median(truth[fit] / merged[fit]))
    rel = np.abs(scale * merged - truth) / np.maximum(truth, np.finfo(np.float32).tiny)

    def stats(mask):
        ok = mask & usable
        e = rel[ok]
        return {
            "values": int(mask.sum()),
            "missing": int((mask & ~usable).sum()),
            "median_rel_error": float(np.median(e)),
            "p90_rel_error": float(np.percentile(e, 90)),
        }

    return {"scale": scale, "object": stats(object_mask), "highlight": stats(highlight_mask)}


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("capture_dir")
    parser.add_argument("--lumitexel", help="lumitexel's merged EXR (default CAPTURE_DIR/hdr.exr)")
    args = parser.parse_args()
    folder = args.capture_dir
    with open(os.path.join(folder, "capture.json")) as f:
        record = json.load(f)
    lights = [fr for fr in record["frames"] if fr["role"] == "light"]
    if any(fr["settings"]["format"] != "rgb8" for fr in lights):
        sys.exit("the capture's light frames must be rgb8")

    t = time.perf_counter()
    images = [cv2.imread(os.path.join(folder, fr["image"]["name"]), cv2.IMREAD_COLOR) for fr in lights]
    times = np.array([fr["settings"]["exposure_s"] for fr in lights], dtype=np.float32)
    load_s = time.perf_counter() - t

    t = time.perf_counter()
    response = cv2.createCalibrateDebevec().process(images, times)
    calibrate_s = time.perf_counter() - t
    t = time.perf_counter()
    opencv = cv2.createMergeDebevec().process(images, times, response)
    merge_s = time.perf_counter() - t
    opencv = np.ascontiguousarray(opencv[:, :, ::-1], dtype=np.float32)
    del images

    truth_name = record.get("truth", {}).get("name", "truth_000.exr")
    truth = read_exr_rgb(os.path.join(folder, truth_name))
    ours = read_exr_rgb(args.lumitexel or os.path.join(folder, "hdr.exr"))
    floor = 1e-3 * float(truth.max())
    object_mask = truth > floor
    highlight_mask = truth >= np.quantile(truth, 0.999)

    summary = {
        "frames": len(lights),
        "size": [int(truth.shape[1]), int(truth.shape[0])],
        "exposures_s": [float(x) for x in times],
        "object_floor": floor,
        "object_fraction": float(object_mask.mean()),
        "opencv": {
            "version": cv2.__version__,
            "threads": cv2.getNumThreads(),
            "png_load_s": load_s,
            "calibrate_s": calibrate_s,
            "merge_s": merge_s,
            **score(opencv, truth, object_mask, highlight_mask),
        },
        "lumitexel": score(ours, truth, object_mask, highlight_mask),
        "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
    }
    json.dump(summary, sys.stdout, indent=2)
    print()


if __name__ == "__main__":
    main()
