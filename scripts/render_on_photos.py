#!/usr/bin/env python3
"""Renders the synthetic endoscope's own frames on real photographs.

`ctrvs render` with `camera.tissue_photo` set to each photograph of a split
of the real-photograph corpus (`scripts/build_real_corpus.py`: the same
Debian packages, the same disjoint tune / test / held-out photographs), one
subfolder per photograph and one labels.csv for all, so that
`ctrvs detect --eval DIR` gives success per photograph.

The spot, highlights, vignette and noise are the renderer's; only the
tissue is real. These are the frames the console's mock camera and
`ctrvs sim` (without --geometry-only) show on a photograph, so a detector
that misses a spot here misses it in the closed loop.

    python3 scripts/render_on_photos.py --out /tmp/onphotos --split test --n 100 --seed 5

Needs a release build (target/release/ctrvs, or --ctrvs PATH).
"""

import argparse
import csv
import json
import os
import subprocess
import sys
import tempfile

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import build_real_corpus as corpus  # noqa: E402


def photos_of(split, cache):
    """The photographs of `split`, as build_real_corpus.py splits them."""
    if split == "heldout":
        return corpus.fetch_heldout(cache)
    photos = sorted(corpus.fetch_sources(cache, corpus.PACKAGES), key=os.path.basename)
    mine = [p for i, p in enumerate(photos) if corpus.split_of(i) == split]
    if split == "tune":
        mine += sorted(corpus.fetch_sources(cache, corpus.TUNE_ONLY_PACKAGES),
                       key=os.path.basename)
    return mine


def photo_config(photo, extra=""):
    """A config with `photo` as the tissue, then `extra` TOML; every other key
    keeps its built-in default (the same as config/default.toml)."""
    # A JSON string is a TOML basic string: quotes and backslashes escaped.
    return f"[camera]\ntissue_photo = {json.dumps(os.path.abspath(photo))}\n{extra}"


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", required=True, help="folder to write (must not exist)")
    ap.add_argument("--split", choices=corpus.SPLITS, required=True)
    ap.add_argument("--n", type=int, default=100, help="frames per photograph")
    ap.add_argument("--seed", type=int, default=1,
                    help="seed of the first photograph's frames (then +1 per photograph)")
    ap.add_argument("--cache", default=os.path.expanduser("~/.cache/ctrvs-corpus"))
    ap.add_argument("--ctrvs", default="target/release/ctrvs")
    args = ap.parse_args()
    if os.path.exists(args.out):
        sys.exit(f"render_on_photos.py: {args.out} exists; give a new folder")
    os.makedirs(args.out)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for i, photo in enumerate(photos_of(args.split, args.cache)):
            name = corpus.photo_name(photo)
            config = os.path.join(tmp, "photo.toml")
            with open(config, "w") as f:
                f.write(photo_config(photo))
            sub = os.path.join(args.out, name)
            subprocess.run([args.ctrvs, "render", "--config", config, "--out", sub,
                            "--n", str(args.n), "--seed", str(args.seed + i)],
                           check=True, stdout=subprocess.DEVNULL)
            labels = os.path.join(sub, "labels.csv")
            with open(labels) as f:
                for row in csv.DictReader(f):
                    rows.append((f"{name}/{row['file']}", row["u"], row["v"]))
            os.remove(labels)
    with open(os.path.join(args.out, "labels.csv"), "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["file", "u", "v"])
        w.writerows(rows)
    print(f"wrote {len(rows)} frames of {args.split} photographs to {args.out}")


if __name__ == "__main__":
    main()
