//! Per-frame cost of each detector on 720x576 synthetic frames, OpenCV on
//! one thread (the issue 3 targets: intensity+gradient <= 1 ms full frame,
//! <= 0.2 ms tracked, intensity <= 0.5 ms, MR and BD <= 20 ms), and the
//! frame fingerprint of the frozen-feed check.
//!
//! Run with `cargo bench --bench detect`. With `CTRVS_BENCH_FRAME=PATH` (an
//! image, e.g. a frame of the real-photograph corpus of
//! scripts/build_real_corpus.py) intensity+gradient, full frame and tracked,
//! is also timed on that frame; with `CTRVS_BENCH_FOV=CX,CY,R` as well,
//! again with that `detector.field_of_view_px` (a frame with black corners,
//! e.g. from `build_real_corpus.py --fov 0.78`).

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use opencv::core::Mat;

use ctrvs::config::{Config, DetectorMethod};
use ctrvs::sim::{MarkerView, RenderStyle, Renderer};
use ctrvs::vision::{self, Detector, Tracked};

/// A default-style frame with the spot off-centre among the highlights.
fn frame() -> Mat {
    let mut r = Renderer::new(720, 576, 1, RenderStyle::default());
    let view = MarkerView {
        pixel: Some((412.3, 233.7)),
        depth_mm: 150.0,
        radius_px: 5.0,
        visible: true,
    };
    match r.render(&view, 0) {
        Ok((img, _)) => img,
        Err(e) => panic!("render: {e}"),
    }
}

fn bench(c: &mut Criterion) {
    if let Err(e) = opencv::core::set_num_threads(1) {
        panic!("set_num_threads: {e}");
    }
    let img = frame();
    let config = Config::default().detector;
    let mut group = c.benchmark_group("detect_720x576");
    for (label, method) in [
        ("intensity-gradient", DetectorMethod::IntensityGradient),
        ("intensity", DetectorMethod::Intensity),
        ("mr", DetectorMethod::Mr),
        ("bd", DetectorMethod::Bd),
    ] {
        let mut d = vision::detector_for(method, &config, false);
        group.bench_function(label, |b| b.iter(|| black_box(d.detect(black_box(&img)))));
    }
    // What the detect task adds per frame for the frozen-feed check.
    let whole = ctrvs::hw::Frame {
        image: img.clone(),
        index: 0,
        truth: None,
        sim_marker: None,
    };
    group.bench_function("frame-fingerprint", |b| {
        b.iter(|| black_box(black_box(&whole).fingerprint()))
    });
    let mut tracked = Tracked::new(&config);
    // One full-frame search to acquire the track; then every call is windowed.
    let _ = tracked.detect(&img);
    group.bench_function("intensity-gradient-tracked", |b| {
        b.iter(|| black_box(tracked.detect(black_box(&img))))
    });
    if let Some(path) = std::env::var_os("CTRVS_BENCH_FRAME") {
        let real = match ctrvs::image_file::read_image(std::path::Path::new(&path)) {
            Ok(m) => m,
            Err(e) => panic!("CTRVS_BENCH_FRAME: {e}"),
        };
        let mut configs = vec![("", config.clone())];
        if let Ok(fov) = std::env::var("CTRVS_BENCH_FOV") {
            let disc = fov
                .split(',')
                .map(|v| v.trim().parse::<f64>())
                .collect::<Result<Vec<_>, _>>()
                .unwrap_or_else(|e| panic!("CTRVS_BENCH_FOV: CX,CY,R in pixels: {e}"));
            let mut with = config.clone();
            with.field_of_view_px = disc;
            configs.push(("-fov", with));
        }
        for (suffix, c) in &configs {
            let mut d = vision::detector_for(DetectorMethod::IntensityGradient, c, false);
            group.bench_function(format!("intensity-gradient-real-frame{suffix}"), |b| {
                b.iter(|| black_box(d.detect(black_box(&real))))
            });
            let mut tracked = Tracked::new(c);
            let _ = tracked.detect(&real);
            group.bench_function(
                format!("intensity-gradient-tracked-real-frame{suffix}"),
                |b| b.iter(|| black_box(tracked.detect(black_box(&real)))),
            );
        }
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
