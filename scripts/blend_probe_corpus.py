#!/usr/bin/env python3
"""Builds a probe folder for `ctrvs detect --eval DIR` whose laser spots are
composited by a model that is NOT the corpus' physical one: the way a quick
compositing script would draw them, in 8-bit sRGB.

Why: the detector's models are fitted on `build_real_corpus.py`'s spots
(light added in linear light, blooming, ...). A figure that holds only for
that model says little about another camera or another person's
compositing. This probe is for evaluation only: never fit on it, never
tune on it.

Model (per frame, the test photographs and background families of
`build_real_corpus.py`, 0-5 of its specular highlights up to 20 px, 10 %
of frames without a spot): radius r log-uniform in 4-14 px; a red halo
alpha-blended towards (R 255, G and B 20-120) with alpha a0 * exp(-(d / w)^2),
a0 in 0.5-0.9 and w = r * (1-2), so green and blue fall under the halo (it
can be darker than pale tissue); a hard white disc of radius r / 2 (1 px
soft edge) as the saturated core; Gaussian blur sigma 0.5-2 in half the
frames, noise sigma 0-6, JPEG quality 60-95. Labels are the disc's centre.

Usage:
  python3 scripts/blend_probe_corpus.py --out /tmp/blend-probe [--n 300] [--seed 11]
  ctrvs detect --eval /tmp/blend-probe
Needs what `build_real_corpus.py` needs (its photograph cache).
"""

import argparse
import os

import cv2
import numpy as np

import build_real_corpus as corpus


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", required=True)
    ap.add_argument("--n", type=int, default=300)
    ap.add_argument("--seed", type=int, default=11)
    ap.add_argument("--cache", default=os.path.expanduser("~/.cache/ctrvs-corpus"))
    args = ap.parse_args()
    photos = sorted(corpus.fetch_sources(args.cache, corpus.PACKAGES), key=os.path.basename)
    test = [p for i, p in enumerate(photos) if corpus.split_of(i) == "test"]
    images = [cv2.imread(p, cv2.IMREAD_COLOR) for p in test]
    rng = np.random.default_rng(args.seed)
    yy, xx = np.mgrid[0:corpus.HEIGHT, 0:corpus.WIDTH].astype(np.float32)
    rows = ["file,u,v"]
    for i in range(args.n):
        family = corpus.FAMILIES[i % len(corpus.FAMILIES)]
        lin = corpus.background(images[int(rng.integers(len(images)))], family, rng)
        corpus.add_highlights(lin, int(rng.integers(0, 6)), 20.0, None, rng)
        img = corpus.to_8(lin).astype(np.float32)
        label = None
        if rng.random() >= 0.10:
            r = float(np.exp(rng.uniform(np.log(4.0), np.log(14.0))))
            cx = rng.uniform(r + 8, corpus.WIDTH - r - 8)
            cy = rng.uniform(r + 8, corpus.HEIGHT - r - 8)
            d = np.hypot(xx - cx, yy - cy)
            a0 = rng.uniform(0.5, 0.9)
            halo = (a0 * np.exp(-(d / (r * rng.uniform(1.0, 2.0))) ** 2))[..., None]
            colour = np.array([rng.uniform(20, 120), rng.uniform(20, 120), 255.0], np.float32)
            img = img * (1 - halo) + colour * halo
            core = np.clip(0.5 * r - d + 0.5, 0.0, 1.0)[..., None]
            img = img * (1 - core) + 255.0 * core
            label = (cx, cy)
        img = np.clip(img, 0, 255).astype(np.uint8)
        if rng.random() < 0.5:
            img = cv2.GaussianBlur(img, (0, 0), rng.uniform(0.5, 2.0))
        img = np.clip(img + rng.normal(0, rng.uniform(0, 6), img.shape), 0, 255).astype(np.uint8)
        name = f"{family}/{i:05d}.jpg"
        os.makedirs(os.path.join(args.out, family), exist_ok=True)
        quality = int(rng.integers(60, 96))
        if not cv2.imwrite(os.path.join(args.out, name), img, [cv2.IMWRITE_JPEG_QUALITY, quality]):
            raise RuntimeError(f"cannot write {name}")
        rows.append(f"{name},," if label is None else f"{name},{label[0]:.2f},{label[1]:.2f}")
    with open(os.path.join(args.out, "labels.csv"), "w") as f:
        f.write("\n".join(rows) + "\n")


if __name__ == "__main__":
    main()
