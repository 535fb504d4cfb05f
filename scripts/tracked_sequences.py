#!/usr/bin/env python3
"""Sequences of real-photograph frames with a moving laser spot, and how
the detector does on them frame by frame (full frame) and as the console
runs it (tracked: the window around the last position first).

`build_real_corpus.py` judges single frames. The console sees a sequence:
the spot moves a few pixels per control step and the tracked detector
(`vision::Tracked`) looks near its last position before the whole frame.
Each sequence here is one background of the corpus' test photographs (one
family per sequence, as the corpus' subfolders), its specular highlights
fixed on the tissue, and one spot of the corpus' physical model (the same
draw in every frame: radius, halo, colour) moving along a straight line at
2-8 px per frame; the spot is switched off for the last `--gap` frames (the
marker leaves the view: a tracker must then report nothing rather than
lock on a highlight). Each frame gets its own sensor noise; the motion
blur and the JPEG quality are the sequence's. Frames go into an MJPEG AVI
(read back by `ctrvs detect`, which tracks in a video) and, decoded from
that AVI, into PNGs with labels.csv for `ctrvs detect --eval` (the same
pixels, judged one by one). `--fov` blacks out the corners as
`build_real_corpus.py --fov` does; `--config` is passed to `ctrvs detect`
(e.g. one with `[detector] field_of_view_px`).

Usage:
  python3 scripts/tracked_sequences.py --out /tmp/seq [--sequences 50]
      [--frames 60] [--gap 15] [--seed 1] [--ctrvs target/release/ctrvs]
      [--fov 0.78 [--config with-fov.toml]]
  prints ok / miss / wrong place / false positive / true negative per
  family for both modes (success as `ctrvs detect --eval`: within 5 px,
  or nothing reported where there is no spot).
Needs what build_real_corpus.py needs, and a release build of ctrvs.
"""

import argparse
import collections
import json
import math
import os
import subprocess
import sys

import cv2
import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import build_real_corpus as corpus  # noqa: E402

TOLERANCE_PX = 5.0


def sequence(photo, family, rng, frames, gap, view=None):
    """Frames (8-bit BGR) and labels ((u, v) or None) of one sequence;
    `view` as `build_real_corpus.field_of_view` gives it."""
    base = corpus.background(photo, family, rng)
    profile = corpus.PROFILES["issue-reserved"]
    r_lo, r_hi = profile["radius"]
    radius = float(np.exp(rng.uniform(np.log(r_lo), np.log(r_hi))))
    m = radius + 8
    start = np.array([rng.uniform(m, corpus.WIDTH - m), rng.uniform(m, corpus.HEIGHT - m)])
    speed = rng.uniform(2.0, 8.0)
    heading = rng.uniform(0, 2 * np.pi)
    step = speed * np.array([np.cos(heading), np.sin(heading)])
    n_hl = int(rng.integers(0, profile["highlights"] + 1))
    max_r = min(40.0, max(6.0, 1.5 * radius))
    near = (start[0], start[1], radius) if rng.random() < 0.3 else None
    corpus.add_highlights(base, n_hl, max_r, near, rng)
    spot_seed, look_seed = int(rng.integers(1 << 31)), int(rng.integers(1 << 31))
    blur = int(rng.integers(3, 16)) if rng.random() < 0.5 else 0
    blur_angle = rng.uniform(0, np.pi)
    sigma = rng.uniform(0, 8)
    quality = int(rng.integers(35, 96))
    out = []
    pos = start.copy()
    for k in range(frames):
        lin = base.copy()
        label = None
        if k < frames - gap:
            # Bounce off the frame's margin so the spot stays in view.
            for axis, size in ((0, corpus.WIDTH), (1, corpus.HEIGHT)):
                if not m <= pos[axis] + step[axis] <= size - m:
                    step[axis] = -step[axis]
            pos = pos + step
            label = corpus.add_spot(lin, pos[0], pos[1], radius, True,
                                    np.random.default_rng(spot_seed),
                                    np.random.default_rng(look_seed), {},
                                    None if view is None else view[0])
        img = corpus.to_8(lin)
        if blur:
            img = corpus.motion_blur(img, blur, blur_angle)
        img = corpus.black_out(img, view)
        img = np.clip(img + rng.normal(0, sigma, img.shape), 0, 255).astype(np.uint8)
        out.append((img, label))
    return out, quality


def write(root, name, frames, quality):
    """The sequence as an MJPEG AVI, and its frames decoded from it as PNGs."""
    path = os.path.join(root, name + ".avi")
    writer = cv2.VideoWriter(path, cv2.VideoWriter_fourcc(*"MJPG"), 30,
                             (corpus.WIDTH, corpus.HEIGHT))
    if not writer.isOpened():
        raise RuntimeError(f"{path}: cannot write an MJPEG AVI")
    writer.set(cv2.VIDEOWRITER_PROP_QUALITY, quality)
    for img, _ in frames:
        writer.write(img)
    writer.release()
    cap = cv2.VideoCapture(path)
    os.makedirs(os.path.join(root, "frames", name), exist_ok=True)
    names = []
    for k in range(len(frames)):
        ok, img = cap.read()
        if not ok:
            raise RuntimeError(f"{path}: frame {k} does not read back")
        rel = f"{name}/{k:04d}.png"
        cv2.imwrite(os.path.join(root, "frames", rel), img)
        names.append(rel)
    return path, names


def outcome(label, found):
    if label is None:
        return "true_neg" if found is None else "false_pos"
    if found is None:
        return "miss"
    return "ok" if math.dist(label, found) <= TOLERANCE_PX else "wrong"


def detect(ctrvs, config, paths):
    """`ctrvs detect [--config CONFIG] PATHS`; exits with its last line of
    stderr if it fails."""
    flags = [] if config is None else ["--config", config]
    res = subprocess.run([ctrvs, "detect", *flags, *paths], capture_output=True, text=True)
    if res.returncode != 0:
        last = res.stderr.strip().splitlines()[-1:] or ["no message"]
        sys.exit(f"tracked_sequences.py: ctrvs detect failed: {last[0]}")
    return res


def report(title, outcomes):
    print(title)
    keys = ["ok", "miss", "wrong", "false_pos", "true_neg"]
    for group in sorted(outcomes, key=lambda g: (g != "(all)", g)):
        c = outcomes[group]
        n = sum(c.values())
        success = 100.0 * (c["ok"] + c["true_neg"]) / max(n, 1)
        print(f"  {group:12s} n {n:5d}  success {success:6.2f} %  "
              + "  ".join(f"{k} {c[k]}" for k in keys))


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", required=True)
    ap.add_argument("--sequences", type=int, default=50)
    ap.add_argument("--frames", type=int, default=60)
    ap.add_argument("--gap", type=int, default=15, help="frames without the spot at the end")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--ctrvs", default="target/release/ctrvs")
    ap.add_argument("--config", default=None,
                    help="config file for ctrvs detect (e.g. with [detector] field_of_view_px)")
    ap.add_argument("--fov", type=float, default=None,
                    help="black out all but a centred disc, as build_real_corpus.py --fov")
    ap.add_argument("--cache", default=os.path.expanduser("~/.cache/ctrvs-corpus"))
    args = ap.parse_args()
    if not 0 <= args.gap < args.frames:
        ap.error("--gap must be at least 0 and below --frames")
    if args.sequences < 1:
        ap.error("--sequences must be at least 1")
    if not os.access(args.ctrvs, os.X_OK):
        ap.error(f"{args.ctrvs} is not an executable: run cargo build --release first")
    if args.fov is not None and not 0.1 <= args.fov <= 1.0:
        ap.error("--fov must be between 0.1 and 1.0")
    if args.config is not None and not os.path.isfile(args.config):
        ap.error(f"--config {args.config}: no such file")
    view = corpus.field_of_view(args.fov)
    photos = sorted(corpus.fetch_sources(args.cache, corpus.PACKAGES), key=os.path.basename)
    test = [p for i, p in enumerate(photos) if corpus.split_of(i) == "test"]
    images = [cv2.imread(p, cv2.IMREAD_COLOR) for p in test]
    rng = np.random.default_rng([args.seed, 7])
    os.makedirs(args.out, exist_ok=True)
    labels = {}
    videos = []
    rows = ["file,u,v"]
    for s in range(args.sequences):
        family = corpus.FAMILIES[s % len(corpus.FAMILIES)]
        k = int(rng.integers(len(test)))
        frames, quality = sequence(images[k], family, rng, args.frames, args.gap, view)
        name = f"{family}_{s:03d}_{corpus.photo_name(test[k])}"
        path, names = write(args.out, name, frames, quality)
        videos.append((path, family, [lab for _, lab in frames]))
        for rel, (_, lab) in zip(names, frames):
            labels[rel] = (family, lab)
            rows.append(f"{rel},," if lab is None else f"{rel},{lab[0]:.2f},{lab[1]:.2f}")
    with open(os.path.join(args.out, "frames", "labels.csv"), "w") as f:
        f.write("\n".join(rows) + "\n")
    print(f"{args.out}: {args.sequences} sequences of {args.frames} frames", file=sys.stderr)

    tracked = collections.defaultdict(collections.Counter)
    for path, family, labs in videos:
        res = detect(args.ctrvs, args.config, [path])
        lines = [json.loads(line) for line in res.stdout.splitlines()]
        if len(lines) != len(labs):
            raise RuntimeError(f"{path}: {len(lines)} results for {len(labs)} frames")
        for j, lab in zip(lines, labs):
            found = (j["u"], j["v"]) if j.get("found") else None
            o = outcome(lab, found)
            tracked[family][o] += 1
            tracked["(all)"][o] += 1
    still = collections.defaultdict(collections.Counter)
    folders = os.path.join(args.out, "frames")
    res = detect(args.ctrvs, args.config,
                 sorted(os.path.join(folders, d) for d in os.listdir(folders)
                        if os.path.isdir(os.path.join(folders, d))))
    root = os.path.join(args.out, "frames") + os.sep
    for line in res.stdout.splitlines():
        j = json.loads(line)
        family, lab = labels[j["frame"][len(root):]]
        found = (j["u"], j["v"]) if j.get("found") else None
        o = outcome(lab, found)
        still[family][o] += 1
        still["(all)"][o] += 1
    report("tracked (as the console: a video, the window around the last position first)",
           tracked)
    report("full frame (each frame alone)", still)


if __name__ == "__main__":
    main()
