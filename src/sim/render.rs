//! The synthetic endoscope: BGR frames of pinkish tissue with vignetting,
//! specular highlights, sensor noise and the laser spot.
//!
//! Everything expensive (the tissue texture, the vignette gain, the noise
//! table) is computed once per renderer; a frame is one pass that copies the
//! wrapped texture under the vignette, adds noise, then paints highlights and
//! the spot into small windows. The tissue texture is attached to the marker
//! in the image, so the tissue moves with the spot as the tip moves.
//! Frames depend only on (seed, frame index, marker view): same seed, same
//! frames.

use opencv::core::{CV_8UC3, Mat, Scalar};
use opencv::prelude::*;

use std::path::Path;
use std::sync::Arc;

use super::photo_tissue::photo_tissue;
use super::plant::MarkerView;
use crate::config::CameraConfig;

/// Side of the square, seamlessly tiling procedural tissue texture, pixels.
const TILE: usize = 1024;
/// Side of the square a photograph is scaled to before it is mirrored into
/// a texture of twice that side (`camera.tissue_photo`): larger than the
/// view, so one frame shows at most one mirror line each way.
const PHOTO_SQUARE: usize = 1024;
/// Extra noise-table length that lets each frame start at its own offset.
const NOISE_SLACK: usize = 8192;

/// Ground truth returned with every frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GroundTruth {
    pub u: f64,
    pub v: f64,
    /// The spot's centre is in the image (and in front of the camera).
    pub visible: bool,
    /// Drawn spot radius, pixels.
    pub radius_px: f64,
}

/// Fewer in-frame pixels of a spot's half-alpha disc than this, and the
/// frame shows no spot a detector could place (a sliver at the edge).
const MIN_VISIBLE_PX: usize = 4;

impl GroundTruth {
    /// Where the spot shows in a `width` x `height` frame: the centroid of
    /// its half-alpha disc (radius `radius_px`, see `paint_spot`) clipped to
    /// the frame, or `None` when fewer than [`MIN_VISIBLE_PX`] of its pixels
    /// are in the frame. This is what a detector can measure, and what a
    /// label says: a spot cut by the frame edge is labelled at its visible
    /// part, as `scripts/build_real_corpus.py` labels its edge spots, even
    /// when its centre is just off the image.
    pub fn visible_centroid(&self, width: u32, height: u32) -> Option<(f64, f64)> {
        let r = self.radius_px;
        if !(self.u.is_finite() && self.v.is_finite() && r > 0.0) {
            return None;
        }
        let (w, h) = (f64::from(width), f64::from(height));
        if self.u - r >= 0.0 && self.v - r >= 0.0 && self.u + r <= w - 1.0 && self.v + r <= h - 1.0
        {
            // Whole in the frame: its centre, not the pixel lattice's estimate.
            return Some((self.u, self.v));
        }
        let x0 = (self.u - r).floor().max(0.0);
        let y0 = (self.v - r).floor().max(0.0);
        let x1 = (self.u + r).ceil().min(w - 1.0);
        let y1 = (self.v + r).ceil().min(h - 1.0);
        let (mut n, mut sum_x, mut sum_y) = (0usize, 0.0, 0.0);
        let mut y = y0;
        while y <= y1 {
            let mut x = x0;
            while x <= x1 {
                if (x - self.u).hypot(y - self.v) <= r {
                    n += 1;
                    sum_x += x;
                    sum_y += y;
                }
                x += 1.0;
            }
            y += 1.0;
        }
        (n >= MIN_VISIBLE_PX).then(|| (sum_x / n as f64, sum_y / n as f64))
    }
}

/// Knobs of the scene; the defaults are a plausible endoscope view and the
/// detector evaluation turns them up for hard cases.
#[derive(Debug, Clone, PartialEq)]
pub struct RenderStyle {
    /// Number of specular highlights.
    pub highlights: usize,
    /// 0 = pink tissue, 1 = strongly red (inflamed) tissue.
    pub redness: f64,
    /// Softness of spot and highlight edges (defocus), pixels.
    pub blur_px: f64,
    /// Sensor noise standard deviation, grey levels.
    pub noise_sigma: f64,
    /// Brightness of the laser spot, 0..1 (1 = saturated core).
    pub spot_gain: f64,
    /// Largest specular highlight radius, pixels (smallest is 1.5).
    pub highlight_max_radius_px: f64,
    /// Exposure of the tissue: 1 = the default look, below 1 a dark cavity,
    /// above 1 over-exposed (channels clip at 255).
    pub exposure: f64,
    /// 0 = pink tissue, 1 = pale, nearly white mucosa (the laser's halo is
    /// then only faintly redder than the tissue).
    pub pallor: f64,
    /// The laser spot has a saturated white core (false: the core saturates
    /// red only, green and blue reach 150 of 255, as a spot of lower power).
    pub spot_core: bool,
}

impl Default for RenderStyle {
    fn default() -> Self {
        Self {
            highlights: 5,
            redness: 0.0,
            blur_px: 1.5,
            noise_sigma: 4.0,
            spot_gain: 1.0,
            highlight_max_radius_px: 5.0,
            exposure: 1.0,
            pallor: 0.0,
            spot_core: true,
        }
    }
}

#[derive(Debug, Clone, Copy)]
struct Highlight {
    u: f32,
    v: f32,
    radius: f32,
}

/// Renders frames for one seed and style.
pub struct Renderer {
    width: usize,
    height: usize,
    style: RenderStyle,
    seed: u64,
    /// Shared: a study's renderers draw one photograph's texture, loaded once.
    tissue: Arc<[u8]>,
    /// Side of the square `tissue`, pixels.
    tile: usize,
    /// The texture point drawn under the spot. On a photograph a point of
    /// its middle half drawn from the seed: runs of a study start on
    /// different parts of the photo, and never on a mirror line.
    tissue_under_spot: (f64, f64),
    /// The tissue is a photograph (`camera.tissue_photo`).
    on_photo: bool,
    /// Vignette gain per output byte (B, G and R of each pixel), 1/256 units.
    vignette: Vec<u8>,
    noise: Vec<i8>,
    highlights: Vec<Highlight>,
    texture_anchor: (f64, f64),
}

impl Renderer {
    pub fn new(width: u32, height: u32, seed: u64, style: RenderStyle) -> Self {
        Self::with_tissue(width, height, seed, style, None)
    }

    /// The renderer of the simulated camera `camera` describes: the
    /// procedural tissue, or the photograph `camera.tissue_photo` names
    /// (its look as it is: `style`'s redness, pallor and exposure shape
    /// only the procedural tissue). The error is one line naming the key.
    pub fn for_camera(
        camera: &CameraConfig,
        seed: u64,
        style: RenderStyle,
    ) -> Result<Self, String> {
        let photo = if camera.tissue_photo.is_empty() {
            None
        } else {
            let path = Path::new(&camera.tissue_photo);
            Some(
                photo_tissue(path, PHOTO_SQUARE)
                    .map_err(|e| format!("camera.tissue_photo: {e}"))?,
            )
        };
        Ok(Self::with_tissue(
            camera.width,
            camera.height,
            seed,
            style,
            photo,
        ))
    }

    /// `photo`: a texture of side `2 * PHOTO_SQUARE` from [`photo_tissue`];
    /// `None` draws the procedural tissue.
    fn with_tissue(
        width: u32,
        height: u32,
        seed: u64,
        style: RenderStyle,
        photo: Option<Arc<[u8]>>,
    ) -> Self {
        let (width, height) = (width as usize, height as usize);
        let mut rng = SplitMix(seed ^ 0x005e_ed0f_e4d0);
        let on_photo = photo.is_some();
        let (tissue, tile, tissue_under_spot) = match photo {
            Some(texture) => (texture, 2 * PHOTO_SQUARE, place_on_photo(seed)),
            None => (
                Arc::from(tissue_texture(&mut rng, &style)),
                TILE,
                (0.0, 0.0),
            ),
        };
        let vignette = vignette_gain(width, height);
        let noise = (0..width * height * 3 + NOISE_SLACK)
            .map(|_| {
                (rng.gaussian() * style.noise_sigma)
                    .round()
                    .clamp(-127.0, 127.0) as i8
            })
            .collect();
        let highlights = scatter(&mut rng, &style, width, height);
        Self {
            width,
            height,
            style,
            seed,
            tissue,
            tile,
            tissue_under_spot,
            on_photo,
            vignette,
            noise,
            highlights,
            texture_anchor: (0.0, 0.0),
        }
    }

    /// On a photograph, puts the spot on another place of it drawn from
    /// `seed`, so that a labelled set of many frames (`ctrvs render`) is not
    /// one neighbourhood of the photo many times over (the tissue moves with
    /// the spot). The procedural tissue is left as it is.
    pub fn reseat_on_photo(&mut self, seed: u64) {
        if self.on_photo {
            self.tissue_under_spot = place_on_photo(seed);
        }
    }

    /// Moves the specular highlights to new random places (same count and
    /// size range), so that datasets do not reuse one highlight layout.
    pub fn scatter_highlights(&mut self, seed: u64) {
        let mut rng = SplitMix(seed ^ 0x0419_b7c3_5d2e);
        self.highlights = scatter(&mut rng, &self.style, self.width, self.height);
    }

    /// Renders frame `index` of the given marker view.
    pub fn render(&mut self, view: &MarkerView, index: u64) -> opencv::Result<(Mat, GroundTruth)> {
        let mut mat = Mat::new_rows_cols_with_default(
            self.height as i32,
            self.width as i32,
            CV_8UC3,
            Scalar::all(0.0),
        )?;
        let truth = self.render_into(view, index, mat.data_bytes_mut()?);
        Ok((mat, truth))
    }

    /// Renders into a BGR buffer of `width * height * 3` bytes.
    pub fn render_into(&mut self, view: &MarkerView, index: u64, out: &mut [u8]) -> GroundTruth {
        if let Some((u, v)) = view.pixel {
            self.texture_anchor = (u, v);
        }
        self.paint_tissue(index, out);
        for h in self.highlights.clone() {
            self.paint_highlight(out, h);
        }
        let radius_px = view.radius_px.clamp(1.0, 80.0);
        let (u, v) = view.pixel.unwrap_or((f64::NAN, f64::NAN));
        if view.pixel.is_some() {
            self.paint_spot(out, u, v, radius_px);
        }
        GroundTruth {
            u,
            v,
            visible: view.visible,
            radius_px,
        }
    }

    /// Copies the wrapped texture under the vignette and adds sensor noise.
    fn paint_tissue(&self, index: u64, out: &mut [u8]) {
        let (w, h) = (self.width, self.height);
        let tile = self.tile;
        let under = self.tissue_under_spot;
        let ox = (under.0 - self.texture_anchor.0).rem_euclid(tile as f64) as usize;
        let oy = (under.1 - self.texture_anchor.1).rem_euclid(tile as f64) as usize;
        let noise_start = (SplitMix(self.seed ^ index.wrapping_mul(0x9e37_79b9_7f4a_7c15)).next()
            as usize)
            % NOISE_SLACK;
        for y in 0..h {
            let ty = (y + oy) % tile;
            let row = y * w * 3..(y + 1) * w * 3;
            let row_out = &mut out[row.clone()];
            let gains = &self.vignette[row.clone()];
            let noise = &self.noise[noise_start + row.start..noise_start + row.end];
            let mut x = 0;
            while x < w {
                let tx = (x + ox) % tile;
                let run = (tile - tx).min(w - x);
                let bytes = x * 3..(x + run) * 3;
                let src = &self.tissue[(ty * tile + tx) * 3..(ty * tile + tx + run) * 3];
                // Byte-linear so the compiler can vectorise it.
                for (((d, s), g), n) in row_out[bytes.clone()]
                    .iter_mut()
                    .zip(src)
                    .zip(&gains[bytes.clone()])
                    .zip(&noise[bytes])
                {
                    let value = ((u16::from(*s) * u16::from(*g)) >> 8) as i16 + i16::from(*n);
                    *d = value.clamp(0, 255) as u8;
                }
                x += run;
            }
        }
    }

    fn paint_highlight(&self, out: &mut [u8], h: Highlight) {
        let soft = self.style.blur_px.max(0.5) as f32;
        self.paint_disc(
            out,
            f64::from(h.u),
            f64::from(h.v),
            f64::from(h.radius + soft),
            |d| {
                let a = smoothstep(h.radius + soft, h.radius - soft, d);
                (a, [255.0, 255.0, 255.0])
            },
        );
    }

    /// The laser spot: a saturated white core inside a red halo, soft-edged.
    fn paint_spot(&self, out: &mut [u8], u: f64, v: f64, radius: f64) {
        let r = radius as f32;
        let soft = self.style.blur_px.max(0.5) as f32;
        let gain = self.style.spot_gain.clamp(0.0, 1.0) as f32;
        let core_rise = if self.style.spot_core { 185.0 } else { 80.0 };
        self.paint_disc(out, u, v, radius + f64::from(soft), |d| {
            let a = smoothstep(r + soft, r - soft, d) * gain;
            let core = smoothstep(0.75 * r, 0.35 * r, d);
            let bg = 70.0 + core_rise * core;
            (a, [bg, bg, 255.0])
        });
    }

    /// Alpha-blends `shade(distance) -> (alpha, bgr)` over a disc window.
    fn paint_disc(
        &self,
        out: &mut [u8],
        u: f64,
        v: f64,
        reach: f64,
        shade: impl Fn(f32) -> (f32, [f32; 3]),
    ) {
        if !(u.is_finite() && v.is_finite()) {
            return;
        }
        let x0 = (u - reach).floor().max(0.0) as usize;
        let y0 = (v - reach).floor().max(0.0) as usize;
        let x1 = ((u + reach).ceil() as isize).min(self.width as isize - 1);
        let y1 = ((v + reach).ceil() as isize).min(self.height as isize - 1);
        if x1 < 0 || y1 < 0 {
            return;
        }
        for y in y0..=y1 as usize {
            for x in x0..=x1 as usize {
                let d = ((x as f64 - u).hypot(y as f64 - v)) as f32;
                let (a, color) = shade(d);
                if a <= 0.0 {
                    continue;
                }
                let i = (y * self.width + x) * 3;
                for c in 0..3 {
                    let old = f32::from(out[i + c]);
                    out[i + c] = (old + (color[c] - old) * a).round().clamp(0.0, 255.0) as u8;
                }
            }
        }
    }
}

/// A point of a photograph's middle half (its square's coordinates), drawn
/// from `seed`: away from the mirror lines at the square's edges.
fn place_on_photo(seed: u64) -> (f64, f64) {
    let mut rng = SplitMix(seed ^ 0x0070_4070_0a11);
    let mut coordinate = || PHOTO_SQUARE as f64 * (0.25 + 0.5 * rng.unit());
    (coordinate(), coordinate())
}

/// Random highlight positions and radii for `style`.
fn scatter(rng: &mut SplitMix, style: &RenderStyle, width: usize, height: usize) -> Vec<Highlight> {
    let spread = (style.highlight_max_radius_px - 1.5).max(0.0);
    (0..style.highlights)
        .map(|_| Highlight {
            u: (rng.unit() * width as f64) as f32,
            v: (rng.unit() * height as f64) as f32,
            radius: (1.5 + rng.unit() * spread) as f32,
        })
        .collect()
}

/// Hermite step from 0 at `edge0` to 1 at `edge1` (edges may be reversed).
fn smoothstep(edge0: f32, edge1: f32, x: f32) -> f32 {
    let t = ((x - edge0) / (edge1 - edge0)).clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

/// Brightness gain per output byte in 1/256 units: bright centre, dark rim.
fn vignette_gain(width: usize, height: usize) -> Vec<u8> {
    let (cx, cy) = (width as f64 / 2.0, height as f64 / 2.0);
    let rmax = cx.hypot(cy);
    let mut g = Vec::with_capacity(width * height * 3);
    for y in 0..height {
        for x in 0..width {
            let r = (x as f64 - cx).hypot(y as f64 - cy) / rmax;
            let gain = (255.0 * (1.0 - 0.75 * r.powi(2)).max(0.1)) as u8;
            g.extend_from_slice(&[gain; 3]);
        }
    }
    g
}

/// A seamlessly tiling tissue texture: smooth periodic value noise in pink
/// tones (redder with `redness`, paler with `pallor`, scaled by `exposure`),
/// with darker red vessel-like ridges.
fn tissue_texture(rng: &mut SplitMix, style: &RenderStyle) -> Vec<u8> {
    let base = PeriodicNoise::new(rng, &[8, 16, 32, 64]);
    let vessels = PeriodicNoise::new(rng, &[4, 8]);
    let redness = style.redness.clamp(0.0, 1.0);
    let pallor = style.pallor.clamp(0.0, 1.0);
    let exposure = style.exposure.clamp(0.05, 4.0);
    // At the default exposure red stops at 230, so the laser stays the
    // reddest thing in view; over-exposed tissue clips like a real sensor.
    let red_max = if exposure > 1.0 { 255.0 } else { 230.0 };
    let mut out = vec![0u8; TILE * TILE * 3];
    for y in 0..TILE {
        for x in 0..TILE {
            let (fx, fy) = (x as f64 / TILE as f64, y as f64 / TILE as f64);
            let n = base.sample(fx, fy);
            let ridge = 1.0 - ((vessels.sample(fx, fy) - 0.5).abs() * 18.0).min(1.0);
            let shade = 0.75 + 0.5 * n - 0.35 * ridge;
            let r = (205.0 + 25.0 * redness) * shade;
            let g = (120.0 - 70.0 * redness) * shade * (1.0 - 0.3 * ridge);
            let b = (135.0 - 65.0 * redness) * shade * (1.0 - 0.2 * ridge);
            // Pale mucosa: towards a pinkish white, keeping some shading.
            let pale = |c: f64, white: f64| c + (white * (0.85 + 0.15 * shade) - c) * pallor;
            let (r, g, b) = (pale(r, 215.0), pale(g, 190.0), pale(b, 195.0));
            let i = (y * TILE + x) * 3;
            out[i] = (b * exposure).clamp(0.0, 255.0) as u8;
            out[i + 1] = (g * exposure).clamp(0.0, 255.0) as u8;
            out[i + 2] = (r * exposure).clamp(0.0, red_max) as u8;
        }
    }
    out
}

/// Sum of octaves of value noise on lattices that divide the tile, so the
/// result wraps around seamlessly.
struct PeriodicNoise {
    octaves: Vec<(usize, Vec<f64>)>,
}

impl PeriodicNoise {
    fn new(rng: &mut SplitMix, cells: &[usize]) -> Self {
        Self {
            octaves: cells
                .iter()
                .map(|&n| (n, (0..n * n).map(|_| rng.unit()).collect()))
                .collect(),
        }
    }

    /// Value in 0..1 at tile coordinates (0..1, 0..1).
    fn sample(&self, fx: f64, fy: f64) -> f64 {
        let mut sum = 0.0;
        let mut weight = 0.0;
        let mut amplitude = 1.0;
        for (n, lattice) in &self.octaves {
            let (gx, gy) = (fx * *n as f64, fy * *n as f64);
            let (ix, iy) = (gx.floor() as usize % n, gy.floor() as usize % n);
            let (tx, ty) = (fade(gx.fract()), fade(gy.fract()));
            let at = |x: usize, y: usize| lattice[(y % n) * n + (x % n)];
            let top = at(ix, iy) + (at(ix + 1, iy) - at(ix, iy)) * tx;
            let bottom = at(ix, iy + 1) + (at(ix + 1, iy + 1) - at(ix, iy + 1)) * tx;
            sum += amplitude * (top + (bottom - top) * ty);
            weight += amplitude;
            amplitude *= 0.55;
        }
        sum / weight
    }
}

fn fade(t: f64) -> f64 {
    t * t * (3.0 - 2.0 * t)
}

/// SplitMix64: a tiny, fast, well-mixed generator for texture and noise
/// tables, so a seed fully determines every frame.
struct SplitMix(u64);

impl SplitMix {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1).
    fn unit(&mut self) -> f64 {
        (self.next() >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Approximately standard normal (sum of four uniforms, rescaled).
    fn gaussian(&mut self) -> f64 {
        let s: f64 = (0..4).map(|_| self.unit()).sum();
        (s - 2.0) * (3.0_f64).sqrt()
    }
}

#[cfg(test)]
mod tests {
    use super::{GroundTruth, MarkerView, PHOTO_SQUARE, RenderStyle, Renderer};

    /// A texture for a photo renderer whose every texel is different: blue
    /// and green count columns, red counts rows (mod 256).
    fn ramp_texture() -> Vec<u8> {
        let side = 2 * PHOTO_SQUARE;
        (0..side * side)
            .flat_map(|i| {
                let (x, y) = (i % side, i / side);
                [x as u8, (x / 256) as u8, y as u8]
            })
            .collect()
    }

    fn frame(renderer: &mut Renderer) -> Vec<u8> {
        let view = MarkerView {
            pixel: Some((300.0, 200.0)),
            depth_mm: 100.0,
            radius_px: 6.0,
            visible: true,
        };
        let mut out = vec![0u8; 720 * 576 * 3];
        renderer.render_into(&view, 0, &mut out);
        out
    }

    #[test]
    fn a_photo_renderer_puts_the_spot_on_another_place_for_another_seed() {
        let style = RenderStyle {
            noise_sigma: 0.0,
            ..RenderStyle::default()
        };
        let mut on_photo =
            Renderer::with_tissue(720, 576, 1, style.clone(), Some(ramp_texture().into()));
        let first = frame(&mut on_photo);
        assert_eq!(
            first,
            frame(&mut on_photo),
            "the same place, the same frame"
        );
        on_photo.reseat_on_photo(2);
        let second = frame(&mut on_photo);
        let corner = |f: &[u8]| f[..30].to_vec();
        assert_ne!(
            corner(&first),
            corner(&second),
            "another place of the photo"
        );
        // The procedural tissue has no places to move to.
        let mut procedural = Renderer::new(720, 576, 1, style);
        let before = frame(&mut procedural);
        procedural.reseat_on_photo(2);
        assert_eq!(before, frame(&mut procedural));
    }

    fn truth(u: f64, v: f64, radius_px: f64) -> GroundTruth {
        GroundTruth {
            u,
            v,
            visible: false,
            radius_px,
        }
    }

    #[test]
    fn a_spot_inside_the_frame_shows_at_its_centre() {
        let (u, v) = truth(100.0, 50.0, 6.0)
            .visible_centroid(720, 576)
            .unwrap_or_default();
        assert!(
            (u - 100.0).abs() < 1e-9 && (v - 50.0).abs() < 1e-9,
            "{u} {v}"
        );
    }

    #[test]
    fn a_spot_cut_by_the_edge_shows_at_its_visible_part() {
        // Centre 2 px below the last row: the cap above it is in the frame.
        let (u, v) = truth(300.0, 577.0, 10.0)
            .visible_centroid(720, 576)
            .unwrap_or_default();
        assert!((u - 300.0).abs() < 1e-9, "{u}");
        assert!(v < 575.0 && v > 567.0, "{v}");
        // Off the left edge by half its radius.
        let (u, _) = truth(-5.0, 200.0, 10.0)
            .visible_centroid(720, 576)
            .unwrap_or_default();
        assert!(u > 0.0 && u < 3.0, "{u}");
    }

    #[test]
    fn a_sliver_or_a_spot_out_of_the_frame_shows_nowhere() {
        assert_eq!(truth(300.0, 586.0, 10.0).visible_centroid(720, 576), None);
        assert_eq!(truth(300.0, 585.5, 10.0).visible_centroid(720, 576), None);
        // 3 pixels of the last row are within the radius: a sliver; 9: a spot.
        assert_eq!(truth(300.0, 584.9, 10.0).visible_centroid(720, 576), None);
        assert!(
            truth(300.0, 584.0, 10.0)
                .visible_centroid(720, 576)
                .is_some()
        );
        assert_eq!(truth(-50.0, 100.0, 10.0).visible_centroid(720, 576), None);
        assert_eq!(
            truth(f64::NAN, f64::NAN, 10.0).visible_centroid(720, 576),
            None
        );
    }
}
