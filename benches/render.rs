//! Synthetic endoscope: time to render one 720x576 frame (target <= 2 ms median).

use criterion::{Criterion, criterion_group, criterion_main};
use std::hint::black_box;

use ctrvs::config::Config;
use ctrvs::sim::{Plant, RenderStyle, Renderer};

fn render_frame(c: &mut Criterion) {
    let _ = opencv::core::set_num_threads(1);
    let config = Config::default();
    let view = Plant::new(&config).view();
    let mut renderer = Renderer::new(720, 576, 1, RenderStyle::default());
    let mut buffer = vec![0u8; 720 * 576 * 3];
    let mut index = 0u64;
    c.bench_function("render 720x576 into buffer", |b| {
        b.iter(|| {
            index += 1;
            black_box(renderer.render_into(black_box(&view), index, &mut buffer))
        })
    });
    c.bench_function("render 720x576 as new Mat", |b| {
        b.iter(|| {
            index += 1;
            black_box(renderer.render(black_box(&view), index).map(|(m, _)| m))
        })
    });
}

criterion_group!(benches, render_frame);
criterion_main!(benches);
