//! `ctrvs render --out DIR --n N --seed S`: synthetic endoscope frames as PNG
//! files plus `labels.csv` (`file,u,v`; empty u and v = no marker in view).

use std::io::Write;
use std::path::Path;
use std::process::ExitCode;

use anyhow::{Context, Result};
use opencv::core::Vector;
use opencv::imgcodecs;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use super::EXIT_BAD_INPUT;
use crate::config::Config;
use crate::outfile::prepare_out_dir;
use crate::sim::scenes::random_view;
use crate::sim::{RenderStyle, Renderer};

/// Renders the frames; an unusable `--out` or `camera.tissue_photo` is
/// refused (exit 2) before the first frame, as `sim`, `report` and
/// `detect --overlay` refuse theirs.
pub fn run(config: &Config, out: &Path, n: u64, seed: u64) -> ExitCode {
    if let Err(e) = prepare_out_dir(out) {
        crate::stdio::errln!("ctrvs render: --out {e}");
        return ExitCode::from(EXIT_BAD_INPUT);
    }
    let renderer = match Renderer::for_camera(&config.camera, seed, RenderStyle::default()) {
        Ok(r) => r,
        Err(e) => {
            crate::stdio::errln!("ctrvs render: {e}");
            return ExitCode::from(EXIT_BAD_INPUT);
        }
    };
    match render_frames(renderer, config, out, n, seed) {
        Ok(()) => {
            crate::stdio::outln!("wrote {n} frames and labels.csv to {}", out.display());
            ExitCode::SUCCESS
        }
        Err(e) => {
            crate::stdio::errln!("ctrvs render: {e:#}");
            ExitCode::FAILURE
        }
    }
}

/// Renders `n` frames of random views with seed `seed` into `out`.
pub fn write_frames(config: &Config, out: &Path, n: u64, seed: u64) -> Result<()> {
    let renderer = Renderer::for_camera(&config.camera, seed, RenderStyle::default())
        .map_err(anyhow::Error::msg)?;
    render_frames(renderer, config, out, n, seed)
}

fn render_frames(
    mut renderer: Renderer,
    config: &Config,
    out: &Path,
    n: u64,
    seed: u64,
) -> Result<()> {
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    let labels_path = out.join("labels.csv");
    let mut labels = std::io::BufWriter::new(
        std::fs::File::create(&labels_path)
            .with_context(|| format!("cannot create {}", labels_path.display()))?,
    );
    writeln!(labels, "file,u,v")?;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let digits = n.max(1).to_string().len().max(4);
    for i in 0..n {
        let view = random_view(config, &mut rng);
        renderer.reseat_on_photo(seed ^ i.wrapping_mul(0x9e37_79b9_7f4a_7c15));
        let (image, truth) = renderer.render(&view, i)?;
        let name = format!("frame_{i:0digits$}.png");
        let path = out.join(&name);
        let written = imgcodecs::imwrite(&path, &image, &Vector::new())?;
        anyhow::ensure!(written, "OpenCV could not write {}", path.display());
        // Labelled where the spot shows, also when the frame edge cuts it.
        match truth.visible_centroid(config.camera.width, config.camera.height) {
            Some((u, v)) => writeln!(labels, "{name},{u:.3},{v:.3}")?,
            None => writeln!(labels, "{name},,")?,
        }
    }
    labels.flush()?;
    Ok(())
}
