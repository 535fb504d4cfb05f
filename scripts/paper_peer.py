#!/usr/bin/env python3
"""Python + OpenCV peer of the paper's literal intensity+gradient pipeline.

Wu et al. 2019, Sec. III.B / Fig. 2, step by step on the full frame, with the
paper's constants and nothing of ours (no colour test, no relative threshold,
no abstention): P = 0.6 I + 0.4 R thresholded at 220; opening then closing
with a 3x3 square; outer contours; G = |Gx|/2 + |Gy|/2 (3x3 Sobel on grey,
each saturated to 255) set to 0/255 at 40; the contour whose bounding
rectangle has the largest mean G is the marker; centroid by moments.

`--lean` computes P with one OpenCV call (cv2.addWeighted to float32)
instead of NumPy's three float temporaries; the answers are the same (all
600 frames of a test folder, 2026-12-22). It exists because the temporaries
are fresh memory on every frame: on some VMs their page faults are most of
the literal peer's time, so the literal peer's speed says as much about the
machine as about the pipeline.

It exists so that the speed ratio of `ctrvs detect` to a straightforward
implementation is reproducible, and as a success baseline:

  python3 scripts/paper_peer.py --eval DIR            # a labels.csv folder
  ctrvs detect --eval DIR --method intensity-gradient  # compare

Prints success % (centroid within 5 px, or no marker where none), the
outcome counts and the median / p95 time per frame in ms (detection only,
decoding excluded). OpenCV runs on one thread, as in our benchmarks.
Needs: python3, numpy, opencv-python-headless.
"""

import argparse
import csv
import os
import time

import cv2
import numpy as np

KERNEL = cv2.getStructuringElement(cv2.MORPH_RECT, (3, 3))


def detect(bgr, lean=False):
    """The paper's pipeline; returns (u, v) or None (no contour at all)."""
    grey = cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY)
    if lean:
        p = cv2.addWeighted(grey, 0.6, bgr[:, :, 2], 0.4, 0.0, dtype=cv2.CV_32F)
    else:
        p = 0.6 * grey.astype(np.float32) + 0.4 * bgr[:, :, 2].astype(np.float32)
    binary = (p >= 220).astype(np.uint8) * 255
    binary = cv2.morphologyEx(binary, cv2.MORPH_OPEN, KERNEL)
    binary = cv2.morphologyEx(binary, cv2.MORPH_CLOSE, KERNEL)
    gx = cv2.convertScaleAbs(cv2.Sobel(grey, cv2.CV_16S, 1, 0, ksize=3))
    gy = cv2.convertScaleAbs(cv2.Sobel(grey, cv2.CV_16S, 0, 1, ksize=3))
    g = cv2.addWeighted(gx, 0.5, gy, 0.5, 0)
    _, g = cv2.threshold(g, 39, 255, cv2.THRESH_BINARY)
    contours, _ = cv2.findContours(binary, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    best, best_mean = None, -1.0
    for c in contours:
        x, y, w, h = cv2.boundingRect(c)
        mean = float(g[y:y + h, x:x + w].mean())
        if mean > best_mean:
            best, best_mean = c, mean
    if best is None:
        return None
    m = cv2.moments(best)
    if m["m00"] == 0:
        x, y, w, h = cv2.boundingRect(best)
        return x + (w - 1) / 2, y + (h - 1) / 2
    return m["m10"] / m["m00"], m["m01"] / m["m00"]


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--eval", required=True, help="folder with images and labels.csv")
    ap.add_argument("--lean", action="store_true",
                    help="compute P with cv2.addWeighted (same answers, no NumPy temporaries)")
    args = ap.parse_args()
    cv2.setNumThreads(1)
    counts = dict(ok=0, miss=0, wrong=0, false_pos=0, true_neg=0)
    times = []
    with open(os.path.join(args.eval, "labels.csv")) as f:
        rows = [r for r in csv.reader(f) if r and r[0] != "file"]
    for name, u, v in rows:
        img = cv2.imread(os.path.join(args.eval, name), cv2.IMREAD_COLOR)
        start = time.perf_counter()
        found = detect(img, args.lean)
        times.append((time.perf_counter() - start) * 1e3)
        truth = (float(u), float(v)) if u else None
        if found is None:
            counts["miss" if truth else "true_neg"] += 1
        elif truth is None:
            counts["false_pos"] += 1
        elif np.hypot(found[0] - truth[0], found[1] - truth[1]) <= 5.0:
            counts["ok"] += 1
        else:
            counts["wrong"] += 1
    n = len(rows)
    success = 100.0 * (counts["ok"] + counts["true_neg"]) / max(n, 1)
    t = np.array(times)
    print(f"python-opencv-peer  success {success:.2f}%  n {n}  "
          + "  ".join(f"{k} {v}" for k, v in counts.items())
          + f"  median {np.median(t):.3f} ms  p95 {np.percentile(t, 95):.3f} ms")


if __name__ == "__main__":
    main()
