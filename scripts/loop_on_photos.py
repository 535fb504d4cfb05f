#!/usr/bin/env python3
"""Runs the closed loop on real photographs: the noise study, full pipeline.

`ctrvs sim --study noise` (rendered frames, the detector on each step, no
--geometry-only) with `camera.tissue_photo` set to each photograph of a split
of the real-photograph corpus (`scripts/render_on_photos.py` lists them the
same way) and the study's detection noise at 0 px, so that every failure is
the detector's or the loop's on that tissue, not the injected noise. Prints
one line per photograph and the total per law, with the outcomes (reached,
marker_lost, init_refused, ...).

    python3 scripts/loop_on_photos.py --split heldout --seed 1

Needs a release build (target/release/ctrvs, or --ctrvs PATH).
"""

import argparse
import collections
import json
import os
import subprocess
import sys
import tempfile

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import render_on_photos  # noqa: E402

corpus = render_on_photos.corpus


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--split", choices=corpus.SPLITS, required=True)
    ap.add_argument("--seed", type=int, default=1, help="seed of every photograph's study")
    ap.add_argument("--runs", type=int, default=20, help="runs per law and photograph")
    ap.add_argument("--laws", default="mfvs,jo-robust")
    ap.add_argument("--cache", default=os.path.expanduser("~/.cache/ctrvs-corpus"))
    ap.add_argument("--ctrvs", default="target/release/ctrvs")
    args = ap.parse_args()
    reached = collections.Counter()
    runs = collections.Counter()
    outcomes = collections.defaultdict(collections.Counter)
    with tempfile.TemporaryDirectory() as tmp:
        for photo in render_on_photos.photos_of(args.split, args.cache):
            path = os.path.join(tmp, "photo.toml")
            with open(path, "w") as f:
                f.write(render_on_photos.photo_config(
                    photo, "[study.noise]\nlevels_px = [0.0]\n"))
            out = subprocess.run(
                [args.ctrvs, "sim", "--config", path, "--study", "noise", "--json",
                 "--runs", str(args.runs), "--seed", str(args.seed), "--laws", args.laws],
                capture_output=True, text=True)
            if out.returncode != 0:
                sys.exit(f"loop_on_photos.py: {corpus.photo_name(photo)}: "
                         f"{out.stderr.strip().splitlines()[-1:]}")
            summary = json.loads(out.stdout.strip().splitlines()[-1])
            line = [f"{corpus.photo_name(photo):<14}"]
            for law, s in summary["laws"].items():
                ok = s["outcomes"].get("reached", 0)
                reached[law] += ok
                runs[law] += s["runs"]
                outcomes[law].update(s["outcomes"])
                line.append(f"{law} {ok}/{s['runs']}")
            print("  ".join(line), flush=True)
    for law in runs:
        print(f"{args.split}, seed {args.seed}, {law}: reached {reached[law]}/{runs[law]} "
              f"({100 * reached[law] / runs[law]:.1f} %), {dict(sorted(outcomes[law].items()))}")


if __name__ == "__main__":
    main()
