#!/usr/bin/env python3
"""Ceiling of a candidate search, P against the frame's saturation.

For each labelled spot of a corpus folder (labels.csv + params.csv, as
scripts/build_real_corpus.py writes them), whether the half image (2 x 2
means) holds a 5 x 5 local maximum within max(8 px, spot radius) of the
label whose contrast (3 x 3 mean minus the mean over the 9 x 9 blocks of
8 x 8 half pixels around it) is at least 20, in two planes:

- P = 0.6 I + 0.4 R, the plane the detector's candidate search uses (here
  every pixel of a plateau counts and there is no cap of 250 maxima, so
  this is more generous than `diagnose_where_spots_are_lost`);
- W = min(B, G, R), the frame's whiteness: a laser core clips every
  channel, so on tissue whose red and green are clipped (yellow,
  over-exposed) the spot shows in W and hardly in P.

Prints the share per background family for P, W and either. A
prototype to size a second candidate source before building it; it does
not run the detector.

  python3 scripts/candidate_ceiling.py /tmp/corpus-v/tune
"""
import argparse
import csv

import cv2
import numpy as np


def maximum_near(plane, u, v, reach):
    """A 5 x 5 maximum with contrast >= 20 within `reach` full px of (u, v)."""
    h, w = plane.shape
    mean3 = cv2.blur(plane.astype(np.float32), (3, 3), borderType=cv2.BORDER_REPLICATE)
    bh, bw = (h + 7) // 8, (w + 7) // 8
    padded = np.zeros((bh * 8, bw * 8), np.float32)
    padded[:h, :w] = plane
    count = np.zeros_like(padded)
    count[:h, :w] = 1
    sums = padded.reshape(bh, 8, bw, 8).sum((1, 3))
    counts = count.reshape(bh, 8, bw, 8).sum((1, 3))
    box = np.ones((9, 9), np.float32)
    around = cv2.filter2D(sums, -1, box, borderType=cv2.BORDER_CONSTANT)
    n = np.maximum(cv2.filter2D(counts, -1, box, borderType=cv2.BORDER_CONSTANT), 1)
    background = np.repeat(np.repeat(around / n, 8, 0), 8, 1)[:h, :w]
    peak = plane == cv2.dilate(plane, np.ones((5, 5), np.uint8), borderType=cv2.BORDER_REPLICATE)
    hit = peak & (mean3 - background >= 20)
    ys, xs = np.nonzero(hit)
    return bool(np.any(np.hypot(2 * xs + 0.5 - u, 2 * ys + 0.5 - v) <= reach))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("folder", help="a corpus folder with labels.csv and params.csv")
    args = ap.parse_args()
    labels = list(csv.DictReader(open(f"{args.folder}/labels.csv")))
    params = {r["file"]: r for r in csv.DictReader(open(f"{args.folder}/params.csv"))}
    stats = {}
    for row in labels:
        if row["u"] == "":
            continue
        u, v = float(row["u"]), float(row["v"])
        frame = cv2.imread(f"{args.folder}/{row['file']}")
        half = cv2.resize(frame, (frame.shape[1] // 2, frame.shape[0] // 2),
                          interpolation=cv2.INTER_AREA).astype(np.uint32)
        b, g, r = half[..., 0], half[..., 1], half[..., 2]
        p = np.minimum((70 * b + 361 * g + 593 * r) >> 10, 255).astype(np.uint8)
        whiteness = np.minimum(np.minimum(b, g), r).astype(np.uint8)
        reach = max(8.0, float(params[row["file"]]["radius"]))
        in_p, in_w = maximum_near(p, u, v, reach), maximum_near(whiteness, u, v, reach)
        s = stats.setdefault(row["file"].split("/")[0], [0, 0, 0, 0])
        s[0] += 1
        s[1] += in_p
        s[2] += in_w
        s[3] += in_p or in_w
    total = [sum(s[i] for s in stats.values()) for i in range(4)]
    for family, s in list(stats.items()) + [("all", total)]:
        print(f"{family:12s} spots {s[0]:4d}  P {100 * s[1] / s[0]:5.1f}%  "
              f"W {100 * s[2] / s[0]:5.1f}%  P or W {100 * s[3] / s[0]:5.1f}%")


if __name__ == "__main__":
    main()
