#!/usr/bin/env python3
"""Builds a real-photograph evaluation corpus for `ctrvs detect --eval DIR`.

Real photographs (their colour statistics, texture, JPEG history and noise are
real) with a laser spot composited at a known position by the physical model
below, plus specular highlights, motion blur, noise and JPEG re-encoding.

Sources (Debian packages, downloaded with `apt-get download` and unpacked with
`dpkg-deb -x` into --cache, nothing installed system-wide):
  * opencv-doc:       /usr/share/doc/opencv-doc/examples/data/*.jpg|png
                      (the OpenCV sample photographs: fruits, baboon, ...)
  * mate-backgrounds: /usr/share/backgrounds/mate/nature/*.jpg (photographs)
  * lomiri-wallpapers-16.04, -20.04: /usr/share/backgrounds/*.jpg (Ubuntu's
                      wallpaper contest photographs), for the tune split only
  * plasma-workspace-wallpapers: /usr/share/wallpapers/<name>/contents/
                      images/*.jpg (KDE Plasma's wallpapers; its 12
                      photographs only), for the held-out split only
scikit-image's sample photographs are deliberately NOT used: they are
reserved for an independent check.

The photographs are split by name into two disjoint sets (`--split tune`
or `--split test`, default both, in DIR/tune and DIR/test): tune the
detector on one, report on the other.  A third set, `--split heldout`
(DIR/heldout, never built by default), comes from photographs in neither:
a validation folder of new frames of the tune photographs shares the fit's
backgrounds, so it cannot show a model that learnt them; this one can.
Within a split, frames are grouped in subfolders by background family, so
`ctrvs detect --eval` breaks success down per family:
  pale        desaturated, lifted towards pink/white (pale mucosa, skin)
  red         red-dominant, green/blue suppressed (fundus, inflamed tissue)
  dark        gain 0.2-0.45 (poorly lit cavity)
  overexposed gain 1.4-2.0, partly clipped
  textured    the photograph's own colours with its local contrast doubled
  natural     the photograph as it is (cropped and scaled only); not in the
              default cycle, so that earlier corpora rebuild the same:
              `--families natural` (or a list with it) draws it

Laser spot model (linear light, sRGB-ish gamma 2.2):
  irradiance E(d) = A * (exp(-d^2 / (2 s^2)) + h * halo(d))
  with core width s = radius / 2, halo strength h in 0.15-0.6 and halo
  length l = radius * (0.6-1.4) (red light scatters under the surface);
  halo(d) = exp(-d / l) in half the spots, exp(-d^2 / (2 l^2)) in the
  other half (how far the light spreads depends on the tissue and the
  optics; the detector must not learn one profile).
  The laser is red: it adds E * (1, c_g, c_b) to (R, G, B) of the photo's
  linear light, with sensor crosstalk c_g, c_b in 0-0.25, times the
  tissue's own red albedo (0.5 + 0.5 * R_lin).  In half the spots the
  camera's colour processing saturates that light by k in 0.2-1.0,
  c -> c + k (c - mean(c)): a colour-correction matrix with negative
  off-diagonal terms, or an endoscope processor's colour enhancement,
  pushes green and blue below the tissue's where strong red light falls,
  so the halo reads deep red even on red tissue.  A (peak) in 2-12, or
  0.6-1.6 for "no-core" spots (only red clips: a red core).
  Blooming: light far above full scale does not stay red.  Where the red
  light exceeds `bloom` (1.5-3x full scale) the excess spills into green
  and blue (charge blooming into the neighbouring Bayer sites, and the
  ISP's desaturation of clipped highlights), so a bright spot has a
  saturated white core inside its red halo, as laser spots on endoscope
  frames do; no-core spots mostly stay below it.  Halos run from faint
  pink (pale tissue, small h) to deep red.
  Radius 2-30 px; 15 % of spots sit within one radius of the frame edge
  (cut by it).  The label is the centroid of the visible pixels whose
  irradiance exceeds half its peak (equal to the centre unless cut).
Specular highlights: 0-6 per frame, saturated white ellipses with soft
edges, radius up to 1.5x the spot's and up to 40 px, some next to the spot.
Then: motion blur (half the frames, 3-15 px at a random angle), Gaussian
sensor noise (sigma 0-8), JPEG quality 35-95.  10 % of frames have no spot,
and a frame whose spot the final frame does not show (no pixel changed by
max(16 levels, 3 sigma) after the blur: `perceptible_px` 0, e.g. a spot on
clipped white tissue) is labelled as one without: a detector can only be
asked for what the frame shows (until 2026-12-23 such frames were labelled
with their spot; the images are the same).

`--fov F` blacks out what lies outside a centred circle of radius F times
half the frame's diagonal, as an endoscope's optics do (before the noise
and JPEG; the label is the centroid of the spot's part inside, and a spot
wholly outside makes a frame without a spot). Without it the frames are
the same as before the option existed.

`--compositing sprite` draws the spot another way, as an 8-bit sRGB sprite
(`add_sprite_spot`: an additive red glow and a near-white plateau, no light
model), a probe of how much the detector depends on the look of the spot.

Labels: DIR/<split>/labels.csv, `file,u,v` with paths relative to the split
folder, empty u,v for no spot.  DIR/<split>/params.csv says what was drawn
per frame (radius, bright_core = the large-amplitude draw, white_core = some
core pixel clipped in every channel, gaussian_halo, saturation = k above,
visible_px = pixels the spot changes by >= 16 levels before blur, noise and
JPEG (0: invisible, e.g. on clipped tissue), perceptible_px = pixels the
spot still changes after the blur by >= max(16 levels, 3 sigma of the
noise), red_px = those where red rose by 16 levels more than green and
blue (the halo as the frame shows it), amplitude, halo strength,
highlights, blur length, noise sigma, JPEG quality), to break failures down
by variant.  Deterministic: same --seed, same corpus.

Usage:
  python3 scripts/build_real_corpus.py --out /tmp/corpus [--n 600] [--seed 1]
      [--split tune|test|both|heldout] [--profile broad|issue-reserved]
      [--compositing physical|sprite] [--fov 0.78]
  ctrvs detect --eval /tmp/corpus/tune --method all
  ctrvs detect --eval /tmp/corpus/test --method all
Needs: python3, numpy, opencv-python-headless, apt-get, dpkg-deb.
"""

import argparse
import glob
import hashlib
import os
import subprocess
import sys

import cv2
import numpy as np

WIDTH, HEIGHT = 720, 576
FAMILIES = ["pale", "red", "dark", "overexposed", "textured"]
# Not in the default cycle (which keeps earlier corpora reproducible):
# the photograph as it is, only cropped and scaled; `--families` adds it.
EXTRA_FAMILIES = ["natural"]
PACKAGES = {
    "opencv-doc": "usr/share/doc/opencv-doc/examples/data",
    "mate-backgrounds": "usr/share/backgrounds/mate/nature",
}
# More photographs for the tune split only (Ubuntu's wallpaper contest
# photographs, as packaged for Lomiri): more variety to fit on, while the
# test split stays the 11 photographs every earlier figure was measured on.
TUNE_ONLY_PACKAGES = {
    "lomiri-wallpapers-16.04": "usr/share/backgrounds",
    "lomiri-wallpapers-20.04": "usr/share/backgrounds",
}
# The held-out split's photographs (KDE Plasma's wallpapers that are
# photographs; the rest are drawings and renders), one image each.
HELDOUT_PACKAGE = ("plasma-workspace-wallpapers", "usr/share/wallpapers")
HELDOUT_PHOTOS = [
    "BytheWater", "ColdRipple", "ColorfulCups", "DarkestHour", "EveningGlow",
    "FallenLeaf", "Grey", "Kite", "OneStandsOut", "Path", "Volna", "summer_1am",
]
SPLITS = ["tune", "test", "heldout"]
# Drawings, logos, charts, renders and near-duplicates: not photographs.
NOT_PHOTOS = {
    "Blender_Suzanne1", "Blender_Suzanne2", "HappyFish", "LinuxLogo",
    "WindowsLogo", "aloeGT", "blox", "box", "cards", "chessboard",
    "detect_blob", "digits", "ellipses", "gradient", "imageTextN",
    "imageTextR", "mask", "ml", "notes", "opencv-logo", "opencv-logo-white",
    "pic1", "pic2", "pic3", "pic4", "pic5", "pic6", "sudoku", "templ", "tmpl",
    "text_defocus", "text_motion", "pca_test1", "ela_modified", "aloeR",
    "starry_night", "graf3", "leuvenB", "basketball2", "rubberwhale2",
    "smarties", "licenseplate_motion",
    # lomiri-wallpapers: renders and a composite, not photographs.
    "umang_by_Abhishek_Mudgal", "Fossa_by_Jasper_Roks",
    "Painting-Colors_by__herobrine7gamer", "Infinite-Sea_by_Aury88",
}


def unpack(cache, pkg, sub):
    """Downloads the Debian package `pkg` into `cache` and unpacks it there
    (once); returns the path of its folder `sub`."""
    os.makedirs(cache, exist_ok=True)
    root = os.path.join(cache, pkg)
    if not os.path.isdir(os.path.join(root, sub)):
        debs = glob.glob(os.path.join(cache, pkg + "_*.deb"))
        if not debs:
            subprocess.run(["apt-get", "download", pkg], cwd=cache, check=True)
            debs = glob.glob(os.path.join(cache, pkg + "_*.deb"))
        subprocess.run(["dpkg-deb", "-x", debs[0], root], check=True)
    return os.path.join(root, sub)


def fetch_sources(cache, packages):
    """Unpacks `packages` into `cache` (once) and lists their photos."""
    paths = []
    for pkg, sub in packages.items():
        for p in sorted(glob.glob(os.path.join(unpack(cache, pkg, sub), "*"))):
            name, ext = os.path.splitext(os.path.basename(p))
            # left01..right14 are one chessboard calibration series.
            if ext.lower() not in (".jpg", ".png") or name in NOT_PHOTOS:
                continue
            if name[:4] in ("left", "righ") and name not in ("left", "right"):
                continue
            paths.append(p)
    return paths


def fetch_heldout(cache):
    """Unpacks the held-out package into `cache` (once) and picks, per
    photograph, its landscape image closest to 1920 px wide."""
    pkg, sub = HELDOUT_PACKAGE
    folder = unpack(cache, pkg, sub)
    paths = []
    for name in HELDOUT_PHOTOS:
        sizes = []
        for p in glob.glob(os.path.join(folder, name, "contents", "images", "*.jpg")):
            w, h = (int(v) for v in os.path.splitext(os.path.basename(p))[0].split("x"))
            if w >= h:
                sizes.append((abs(w - 1920), p))
        if not sizes:
            sys.exit(f"build_real_corpus.py: {pkg} has no landscape image of {name}")
        paths.append(min(sizes)[1])
    return paths


def photo_name(path):
    """A photograph's name: its file name, or for a wallpaper package whose
    files are named by size (contents/images/1920x1080.jpg) its folder's."""
    parts = path.split(os.sep)
    if len(parts) > 3 and parts[-2] == "images" and parts[-3] == "contents":
        return parts[-4]
    return os.path.splitext(os.path.basename(path))[0]


def split_of(index):
    """Disjoint tune/test split by photograph: every third photo (by name) is test."""
    return "test" if index % 3 == 2 else "tune"


def to_lin(img8):
    return (img8.astype(np.float32) / 255.0) ** 2.2


def to_8(lin):
    return (np.clip(lin, 0.0, 1.0) ** (1 / 2.2) * 255.0 + 0.5).astype(np.uint8)


def background(photo, family, rng):
    """A 720x576 crop of `photo`, restyled as `family`, in linear light."""
    h, w = photo.shape[:2]
    scale = max(WIDTH / w, HEIGHT / h) * rng.uniform(1.0, 1.6)
    img = cv2.resize(photo, (int(w * scale) + 1, int(h * scale) + 1),
                     interpolation=cv2.INTER_AREA if scale < 1 else cv2.INTER_LINEAR)
    y = rng.integers(0, img.shape[0] - HEIGHT + 1)
    x = rng.integers(0, img.shape[1] - WIDTH + 1)
    img = img[y:y + HEIGHT, x:x + WIDTH]
    if rng.random() < 0.5:
        img = img[:, ::-1]
    lin = to_lin(img)
    grey = lin @ np.array([0.114, 0.587, 0.299], np.float32)
    grey = grey[..., None]
    if family == "pale":
        tint = np.array([rng.uniform(0.75, 1.0), rng.uniform(0.7, 0.9), 1.0], np.float32)
        keep = rng.uniform(0.1, 0.4)
        lin = (keep * lin + (1 - keep) * grey) * 0.5 + 0.45 * tint * rng.uniform(0.8, 1.1)
    elif family == "red":
        lum = 0.5 * grey + 0.5 * lin.mean(axis=2, keepdims=True)
        lin = lum * np.array([rng.uniform(0.05, 0.25), rng.uniform(0.1, 0.35),
                              rng.uniform(1.2, 1.8)], np.float32)
    elif family == "dark":
        lin = lin * rng.uniform(0.04, 0.2)  # gain 0.2-0.45 after gamma
    elif family == "overexposed":
        lin = lin * rng.uniform(2.1, 4.6)  # gain 1.4-2.0 after gamma
    elif family == "textured":
        blur = cv2.GaussianBlur(lin, (0, 0), 6)
        lin = blur + 2.0 * (lin - blur)
    return np.clip(lin, 0.0, 1.0)


def add_highlights(lin, n, max_r, near, rng):
    """Saturated white ellipses with soft edges (specular reflections)."""
    yy, xx = np.mgrid[0:HEIGHT, 0:WIDTH].astype(np.float32)
    for k in range(n):
        r = rng.uniform(2.0, max_r)
        if near is not None and k == 0:
            ang = rng.uniform(0, 2 * np.pi)
            dist = near[2] * rng.uniform(1.5, 3.0) + r
            cx, cy = near[0] + dist * np.cos(ang), near[1] + dist * np.sin(ang)
        else:
            cx, cy = rng.uniform(0, WIDTH), rng.uniform(0, HEIGHT)
        ax, ay = r, r * rng.uniform(0.4, 1.0)
        th = rng.uniform(0, np.pi)
        x0, x1 = int(max(cx - r - 4, 0)), int(min(cx + r + 5, WIDTH))
        y0, y1 = int(max(cy - r - 4, 0)), int(min(cy + r + 5, HEIGHT))
        if x0 >= x1 or y0 >= y1:
            continue
        dx, dy = xx[y0:y1, x0:x1] - cx, yy[y0:y1, x0:x1] - cy
        u = (dx * np.cos(th) + dy * np.sin(th)) / ax
        v = (-dx * np.sin(th) + dy * np.cos(th)) / ay
        d = np.sqrt(u * u + v * v)
        a = np.clip((1.25 - d) / 0.5, 0.0, 1.0)[..., None]
        lin[y0:y1, x0:x1] = lin[y0:y1, x0:x1] * (1 - a) + 1.5 * a


# A pixel the spot changes by at least this many 8-bit levels (in some
# channel, before blur, noise and JPEG) is a visible pixel of the spot; a
# spot on clipped white tissue may have none.
VISIBLE_LEVELS = 16


def add_spot(lin, cx, cy, radius, core, rng, look_rng, params, view=None):
    """The laser spot (model in the module doc); returns the label.

    `look_rng` draws the camera's look of the spot (halo profile, ISP
    colour saturation) from its own stream, so the rest of a seed's corpus
    (photographs, positions, radii, highlights) is the same with or without
    these variants."""
    s = radius / 2.0
    h = rng.uniform(0.15, 0.6)
    ell = radius * rng.uniform(0.6, 1.4)
    amp = rng.uniform(2.0, 12.0) if core else rng.uniform(0.6, 1.6)
    gaussian_halo = bool(look_rng.random() < 0.5)
    saturation = look_rng.uniform(0.2, 1.0) if look_rng.random() < 0.5 else 0.0
    params.update(halo=h, amplitude=amp, gaussian_halo=gaussian_halo, saturation=saturation)
    reach = int(radius * 6 + 10)
    x0, x1 = int(max(cx - reach, 0)), int(min(cx + reach + 1, WIDTH))
    y0, y1 = int(max(cy - reach, 0)), int(min(cy + reach + 1, HEIGHT))
    yy, xx = np.mgrid[y0:y1, x0:x1].astype(np.float32)
    d = np.hypot(xx - cx, yy - cy)
    halo = np.exp(-d * d / (2 * ell * ell)) if gaussian_halo else np.exp(-d / ell)
    e = amp * (np.exp(-d * d / (2 * s * s)) + h * halo)
    albedo = 0.5 + 0.5 * lin[y0:y1, x0:x1, 2]
    cross = np.array([rng.uniform(0, 0.25), rng.uniform(0, 0.25), 1.0], np.float32)
    # ISP colour saturation (colour-correction matrix with negative
    # off-diagonal terms, an endoscope processor's colour enhancement):
    # strongly red light comes out redder than it fell, with green and
    # blue pushed below the tissue's, so the halo reads deep red even on
    # red tissue whose red channel is already near full scale.
    cross = cross + saturation * (cross - cross.mean())
    patch = lin[y0:y1, x0:x1]
    before = to_8(patch)
    patch += (e * albedo)[..., None] * cross
    np.maximum(patch, 0.0, out=patch)
    bloom = rng.uniform(1.5, 3.0)
    excess = np.maximum(patch[..., 2] - bloom, 0.0)
    patch[..., 0] += excess
    patch[..., 1] += excess
    changed = np.abs(to_8(patch).astype(np.int16) - before).max(axis=2)
    params["visible_px"] = int((changed >= VISIBLE_LEVELS).sum())
    inside = e >= 0.5 * amp * (1 + h)
    if view is not None:  # only what the endoscope's optics show
        inside &= view[y0:y1, x0:x1]
    if not inside.any():
        return None
    core_px = lin[y0:y1, x0:x1][inside]
    params["white_core"] = bool((core_px >= 1.0).all(axis=1).any())
    return float(xx[inside].mean()), float(yy[inside].mean())


def add_sprite_spot(img, cx, cy, radius, core, rng, params, view=None):
    """The spot as an 8-bit sRGB sprite (`--compositing sprite`): another
    look than `add_spot`'s light, to measure how much the detector depends
    on the look of the spot (docs/vision.md, sixth round). `img` is the
    frame in sRGB levels (float, 0-255, BGR) and is changed in place;
    returns the label.

    A red glow is *added* to the levels (not light: no albedo, no gamma)
    with a long-tailed profile 1 / (1 + (d / w)^p), p 2-3, w = radius *
    (0.6-1.5), 40-200 levels of red, green and blue moved by c * that with
    c in -0.35-0.25 (negative: the halo pulls them below the tissue); the
    core is a plateau of near-white, alpha exp(-(d / (k radius))^4) with k
    0.35-0.7 (a no-core spot: alpha at most 0.3).  The label is the centroid
    of the visible pixels with core alpha >= 0.5 (the centre unless cut by
    the frame edge), or of glow >= half its peak for a faint core."""
    w = radius * rng.uniform(0.6, 1.5)
    power = rng.uniform(2.0, 3.0)
    red = rng.uniform(40.0, 200.0)
    cross = rng.uniform(-0.35, 0.25, 2)
    k = rng.uniform(0.35, 0.7)
    core_alpha = 1.0 if core else rng.uniform(0.0, 0.3)
    tint = rng.uniform(0.0, 30.0, 2)
    params.update(halo=red / 255.0, amplitude=core_alpha, gaussian_halo=False,
                  saturation=float(-cross.min()))
    reach = int(radius * 8 + 10)
    x0, x1 = int(max(cx - reach, 0)), int(min(cx + reach + 1, WIDTH))
    y0, y1 = int(max(cy - reach, 0)), int(min(cy + reach + 1, HEIGHT))
    yy, xx = np.mgrid[y0:y1, x0:x1].astype(np.float32)
    d = np.hypot(xx - cx, yy - cy)
    glow = red / (1.0 + (d / w) ** power)
    patch = img[y0:y1, x0:x1]
    before = np.clip(patch, 0, 255).astype(np.uint8)
    patch[..., 2] += glow
    patch[..., 1] += cross[0] * glow
    patch[..., 0] += cross[1] * glow
    alpha = (core_alpha * np.exp(-(d / (k * radius)) ** 4))[..., None]
    white = np.array([255.0 - tint[0], 255.0 - tint[1], 255.0], np.float32)
    patch[...] = patch * (1 - alpha) + white * alpha
    np.clip(patch, 0, 255, out=patch)
    changed = np.abs(patch.astype(np.int16) - before).max(axis=2)
    params["visible_px"] = int((changed >= VISIBLE_LEVELS).sum())
    params["white_core"] = bool(core)
    inside = alpha[..., 0] >= 0.5 if core else glow >= 0.5 * red
    if view is not None:
        inside &= view[y0:y1, x0:x1]
    if not inside.any():
        return None
    return float(xx[inside].mean()), float(yy[inside].mean())


def motion_blur(img, length, angle):
    k = np.zeros((length, length), np.float32)
    c = (length - 1) / 2
    for t in np.linspace(-c, c, 4 * length):
        k[int(round(c + t * np.sin(angle))), int(round(c + t * np.cos(angle)))] = 1
    return cv2.filter2D(img, -1, k / k.sum())


# --profile: "broad" is the corpus above; "issue-reserved" follows the
# issue's description of the reserved set (every spot with a saturated
# core, radius 4-14 px, 0-5 highlights, 10 % without a spot), as a proxy
# for it built from our own photographs.
PROFILES = {
    "broad": dict(radius=(2.0, 30.0), highlights=6, core_share=0.75),
    "issue-reserved": dict(radius=(4.0, 14.0), highlights=5, core_share=1.0),
}


def field_of_view(fov):
    """The endoscope's circular field of view, radius `fov` times half the
    frame's diagonal, centred: (inside as booleans, gain 0..1 with a 4 px
    soft edge), or None for the whole frame."""
    if fov is None:
        return None
    yy, xx = np.mgrid[0:HEIGHT, 0:WIDTH].astype(np.float32)
    d = np.hypot(xx - WIDTH / 2, yy - HEIGHT / 2)
    r = fov * 0.5 * np.hypot(WIDTH, HEIGHT)
    return d <= r - 2.0, np.clip((r - d) / 4.0, 0.0, 1.0)[..., None]


def black_out(img, view):
    """`img` (8-bit) with what lies outside `view` (from `field_of_view`)
    blacked out; unchanged for the whole frame (`view` None)."""
    if view is None:
        return img
    return (img * view[1] + 0.5).astype(np.uint8)


def frame(photo, family, rng, look_rng, profile, compositing="physical", view=None):
    """One frame: image (8-bit BGR), label (u, v) or None, and the drawn
    parameters (for `params.csv`: which variants a detector misses).
    `compositing` "sprite" draws the spot with `add_sprite_spot` after the
    frame is in sRGB levels instead of `add_spot`'s light. `view` (from
    `field_of_view`) blacks out what lies outside the endoscope's optics
    before the sensor noise and JPEG; a spot then counts only by its part
    inside."""
    params = {}
    lin = background(photo, family, rng)
    has_spot = rng.random() >= 0.10
    r_lo, r_hi = profile["radius"]
    radius = float(np.exp(rng.uniform(np.log(r_lo), np.log(r_hi))))
    label = None
    cx = cy = None
    if has_spot:
        if rng.random() < 0.15:  # cut by the frame edge
            edge = rng.integers(4)
            off = rng.uniform(0.2, 1.0) * radius
            cx, cy = rng.uniform(0, WIDTH), rng.uniform(0, HEIGHT)
            cx, cy = [(off, cy), (WIDTH - 1 - off, cy), (cx, off), (cx, HEIGHT - 1 - off)][edge]
        else:
            m = radius + 8
            cx, cy = rng.uniform(m, WIDTH - m), rng.uniform(m, HEIGHT - m)
    n_hl = int(rng.integers(0, profile["highlights"] + 1))
    max_r = min(40.0, max(6.0, 1.5 * radius))
    near = (cx, cy, radius) if has_spot and rng.random() < 0.3 else None
    add_highlights(lin, n_hl, max_r, near, rng)
    params.update(highlights=n_hl, highlight_near=near is not None)
    # The frame as it would be without the spot, taken through the same
    # blur and mask: what the spot changes in the final frame
    # (`perceptible_px`). No random draw is added, so every frame is the
    # same as before this column existed.
    plain = to_8(lin) if has_spot else None
    if has_spot:
        core = rng.random() < profile["core_share"]
        params.update(radius=radius, bright_core=core)
        if compositing == "physical":
            label = add_spot(lin, cx, cy, radius, core, rng, look_rng, params,
                             None if view is None else view[0])
    img = to_8(lin)
    if has_spot and compositing == "sprite":
        levels = img.astype(np.float32)
        label = add_sprite_spot(levels, cx, cy, radius, core, look_rng, params,
                                None if view is None else view[0])
        img = levels.astype(np.uint8)
    params["blur"] = 0
    if rng.random() < 0.5:
        params["blur"] = int(rng.integers(3, 16))
        angle = rng.uniform(0, np.pi)
        img = motion_blur(img, params["blur"], angle)
        if has_spot:
            plain = motion_blur(plain, params["blur"], angle)
    img = black_out(img, view)
    sigma = rng.uniform(0, 8)
    params.update(perceptible_px=0, red_px=0)
    if has_spot:
        # What the spot still changes after blur (before noise and JPEG),
        # by more than the noise can: >= max(16 levels, 3 sigma). A spot
        # with no such pixel is not there to be seen (clipped tissue, or
        # faint and smeared by motion blur); one with no such pixel where
        # red also rose 16 levels more than green and blue shows no halo,
        # a white disc that nothing in the frame tells from a highlight.
        delta = img.astype(np.int16) - black_out(plain, view)
        floor = max(VISIBLE_LEVELS, 3.0 * sigma)
        redder = delta[..., 2] - np.maximum(delta[..., 0], delta[..., 1]) >= VISIBLE_LEVELS
        params["perceptible_px"] = int((np.abs(delta).max(axis=2) >= floor).sum())
        params["red_px"] = int(((delta[..., 2] >= floor) & redder).sum())
    if params["perceptible_px"] == 0:
        # Drawn but not shown (on clipped tissue, say): the frame holds no
        # spot for a detector to find, so it is labelled as one without.
        label = None
    img = np.clip(img + rng.normal(0, sigma, img.shape), 0, 255).astype(np.uint8)
    quality = int(rng.integers(35, 96))
    params.update(noise_sigma=sigma, jpeg_quality=quality)
    ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, quality])
    if not ok:
        raise RuntimeError("JPEG encoding failed")
    return buf, label, params


# params.csv: what was drawn for each frame (empty when not applicable).
PARAM_COLUMNS = ["radius", "bright_core", "white_core", "visible_px", "perceptible_px",
                 "red_px", "amplitude", "halo",
                 "gaussian_halo", "saturation",
                 "highlights", "highlight_near", "blur", "noise_sigma", "jpeg_quality"]


def param_text(value):
    if value is None:
        return ""
    if isinstance(value, bool):
        return str(int(value))
    if isinstance(value, float):
        return f"{value:.3f}"
    return str(value)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", required=True)
    ap.add_argument("--n", type=int, default=600, help="frames per split")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--split", choices=SPLITS + ["both"], default="both",
                    help="tune, test, both (default) or heldout")
    ap.add_argument("--profile", choices=sorted(PROFILES), default="broad")
    ap.add_argument("--compositing", choices=["physical", "sprite"], default="physical",
                    help="how spots are drawn: light added in linear light (default) or an "
                    "sRGB sprite (another look to evaluate on, see add_sprite_spot)")
    ap.add_argument("--fov", type=float, default=None,
                    help="black out all but a centred circle of this radius, as a fraction of "
                    "half the frame's diagonal (an endoscope's field of view; 0.78 blacks the "
                    "corners); a spot counts only by its part inside")
    ap.add_argument("--families", default=",".join(FAMILIES),
                    help="comma-separated background families, drawn in turn (default: "
                    + ",".join(FAMILIES) + "; also: " + ",".join(EXTRA_FAMILIES) + ")")
    ap.add_argument("--cache", default=os.path.expanduser("~/.cache/ctrvs-corpus"))
    args = ap.parse_args()
    families = args.families.split(",")
    unknown = [f for f in families if f not in FAMILIES + EXTRA_FAMILIES]
    if unknown:
        ap.error(f"--families: unknown family {unknown[0]!r}; "
                 f"known: {', '.join(FAMILIES + EXTRA_FAMILIES)}")
    if args.fov is not None and not 0.1 <= args.fov <= 1.0:
        ap.error("--fov must be between 0.1 and 1.0")
    view = field_of_view(args.fov)
    splits = ["tune", "test"] if args.split == "both" else [args.split]
    photos = [] if splits == ["heldout"] else sorted(
        fetch_sources(args.cache, PACKAGES), key=os.path.basename)
    for split in splits:
        if split == "heldout":
            mine = fetch_heldout(args.cache)
        else:
            mine = [p for i, p in enumerate(photos) if split_of(i) == split]
        if split == "tune":
            mine += sorted(fetch_sources(args.cache, TUNE_ONLY_PACKAGES), key=os.path.basename)
        images = [cv2.imread(p, cv2.IMREAD_COLOR) for p in mine]
        photos_digest = hashlib.sha256()
        for p in mine:
            with open(p, "rb") as f:
                photos_digest.update(f.read())
        frames_digest = hashlib.sha256()
        rng = np.random.default_rng([args.seed, SPLITS.index(split)])
        look_rng = np.random.default_rng([args.seed, SPLITS.index(split), 1])
        root = os.path.join(args.out, split)
        rows = ["file,u,v"]
        param_rows = ["file," + ",".join(PARAM_COLUMNS)]
        for i in range(args.n):
            family = families[i % len(families)]
            k = int(rng.integers(len(mine)))
            buf, label, params = frame(images[k], family, rng, look_rng, PROFILES[args.profile],
                                        args.compositing, view)
            name = f"{family}/{i:05d}_{photo_name(mine[k])}.jpg"
            os.makedirs(os.path.join(root, family), exist_ok=True)
            buf.tofile(os.path.join(root, name))
            frames_digest.update(name.encode() + buf.tobytes())
            rows.append(f"{name},," if label is None else f"{name},{label[0]:.2f},{label[1]:.2f}")
            param_rows.append(name + "," + ",".join(param_text(params.get(c)) for c in PARAM_COLUMNS))
        with open(os.path.join(root, "labels.csv"), "w") as f:
            f.write("\n".join(rows) + "\n")
        with open(os.path.join(root, "params.csv"), "w") as f:
            f.write("\n".join(param_rows) + "\n")
        frames_digest.update("\n".join(rows).encode())
        print(f"{root}: {args.n} frames from {len(mine)} photographs: "
              + ", ".join(photo_name(p) for p in mine), file=sys.stderr)
        # Two folders built the same way hold the same frames exactly when
        # their digests agree; when they do not, the photographs' digest
        # tells a changed package from a changed encoder or library.
        print(f"{root}: frames {frames_digest.hexdigest()[:16]}, photographs "
              f"{photos_digest.hexdigest()[:16]} (numpy {np.__version__}, "
              f"OpenCV {cv2.__version__})", file=sys.stderr)


if __name__ == "__main__":
    main()
