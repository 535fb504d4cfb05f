//! The evaluation of Table 1: judging rule, labelled folders, synthetic set.

use opencv::core::{Point, Rect};

use ctrvs::commands::render::write_frames;
use ctrvs::config::{Config, DetectorMethod};
use ctrvs::vision::dataset::{self, Truth};
use ctrvs::vision::{self, Detector, Marker};

fn marker_at(u: f64, v: f64) -> Marker {
    Marker {
        u,
        v,
        area: 10.0,
        bbox: Rect::new(u as i32, v as i32, 2, 2),
        contour: vec![Point::new(u as i32, v as i32)],
        score: 1.0,
    }
}

#[test]
fn judge_follows_the_issue_rule() {
    let t = Truth {
        pixel: Some((100.0, 100.0)),
        present: true,
        radius_px: Some(20.0),
    };
    // Tolerance max(5, 0.5 * 20) = 10 px.
    assert!(t.judge(Some(&marker_at(109.0, 100.0))));
    assert!(!t.judge(Some(&marker_at(111.0, 100.0))));
    assert!(!t.judge(None));
    let small = Truth {
        radius_px: Some(3.0),
        ..t
    };
    assert!(small.judge(Some(&marker_at(104.9, 100.0))));
    assert!(!small.judge(Some(&marker_at(105.1, 100.0))));
    let absent = Truth {
        pixel: None,
        present: false,
        radius_px: None,
    };
    assert!(absent.judge(None));
    assert!(!absent.judge(Some(&marker_at(1.0, 1.0))));
    // Centre just off-image, spot reaching in: either answer is fine.
    let edge = Truth {
        pixel: Some((-2.0, 50.0)),
        present: false,
        radius_px: Some(6.0),
    };
    assert!(edge.judge(None));
    assert!(edge.judge(Some(&marker_at(1.0, 50.0))));
    assert!(!edge.judge(Some(&marker_at(30.0, 50.0))));
}

fn run(
    method: DetectorMethod,
    samples: impl Iterator<Item = anyhow::Result<dataset::Sample>>,
) -> dataset::MethodResult {
    let config = Config::default();
    let mut dets: Vec<Box<dyn Detector + Send>> =
        vec![vision::detector_for(method, &config.detector, false)];
    let mut r = dataset::evaluate(samples, &mut dets, |_| Ok(())).expect("evaluate");
    r.remove(0)
}

#[test]
fn rendered_folder_with_labels_evaluates() {
    let dir = tempfile::tempdir().expect("tmp");
    let config = Config::default();
    write_frames(&config, dir.path(), 40, 11).expect("render");
    let r = run(
        DetectorMethod::IntensityGradient,
        dataset::labelled_dir(dir.path()).expect("labels"),
    );
    assert_eq!(r.n, 40);
    assert_eq!(r.errors, 0);
    assert!(r.success_pct() >= 95.0, "{}", r.success_pct());
    let (median, p95) = r.median_p95_ms();
    assert!(median > 0.0 && p95 >= median);
}

fn labels_error(dir: &std::path::Path) -> anyhow::Error {
    match dataset::labelled_dir(dir) {
        Ok(_) => panic!("expected an error for {}", dir.display()),
        Err(e) => e,
    }
}

#[test]
fn bad_labels_are_reported_with_their_line() {
    let dir = tempfile::tempdir().expect("tmp");
    std::fs::write(dir.path().join("labels.csv"), "file,u,v\na.png,1.0\n").expect("write");
    let e = labels_error(dir.path());
    assert!(format!("{e:#}").contains("labels.csv:2"), "{e:#}");
    std::fs::write(dir.path().join("labels.csv"), "file,u,v\na.png,x,2\n").expect("write");
    let e = labels_error(dir.path());
    assert!(format!("{e:#}").contains("bad u"), "{e:#}");
    let missing = labels_error(&dir.path().join("nope"));
    assert!(format!("{missing:#}").contains("cannot read"));
}

#[test]
fn missing_image_in_a_labelled_folder_is_an_error_before_the_first_frame() {
    let dir = tempfile::tempdir().expect("tmp");
    std::fs::write(dir.path().join("labels.csv"), "file,u,v\ngone.png,,\n").expect("write");
    let e = format!("{:#}", labels_error(dir.path()));
    assert!(e.contains("labels.csv:2: "), "{e}");
    assert!(e.ends_with("gone.png: no such file"), "{e}");
}

#[test]
fn synthetic_set_is_seeded_and_has_hard_cases() {
    let config = Config::default();
    let a: Vec<Truth> = dataset::synthetic(&config, 60, 5)
        .map(|s| s.expect("sample").truth)
        .collect();
    let b: Vec<Truth> = dataset::synthetic(&config, 60, 5)
        .map(|s| s.expect("sample").truth)
        .collect();
    assert_eq!(a, b);
    let many: Vec<Truth> = dataset::synthetic(&config, 400, 6)
        .map(|s| s.expect("sample").truth)
        .collect();
    let absent = many.iter().filter(|t| !t.present).count();
    // About 10% without a spot (issue 3).
    assert!(
        (24..=60).contains(&absent),
        "{absent} of 400 without a spot"
    );
    let partly = many
        .iter()
        .filter(|t| !t.present && t.pixel.is_some())
        .count();
    assert!(partly > 0, "no spot partly off-image");
    let names: Vec<String> = dataset::synthetic(&config, 6, 5)
        .map(|s| s.expect("sample").name)
        .collect();
    assert!(names.iter().any(|n| n.contains("reddish")));
    assert!(names.iter().any(|n| n.contains("blur")));
}

/// The issue's target is >= 99.6% on n >= 2000 (see docs/vision.md for the
/// measured figure). Since issue 10 the set cycles eleven styles, among them
/// pale, dark, over-exposed tissue and spots without a white core, and the
/// detector measures about 98% on it: a 300-frame seeded subset must stay
/// above 97%, with wrong places and false positives under 1.5%.
#[test]
fn intensity_gradient_succeeds_on_the_synthetic_set() {
    let config = Config::default();
    let r = run(
        DetectorMethod::IntensityGradient,
        dataset::synthetic(&config, 300, 2),
    );
    assert!(
        r.success_pct() >= 97.0,
        "{} {:?}",
        r.success_pct(),
        r.counts
    );
    let c = r.counts;
    assert_eq!(c.n(), 300);
    assert!(c.wrong + c.false_pos <= 4, "{c:?}");
}

/// The shipped cautious preset (`config/cautious-detector.toml`) reports a
/// subset of the default detector's markers, each at the same place and
/// scored at least its floor, and drops some that the default reports: it
/// trades misses for fewer guesses and changes nothing else.
#[test]
fn the_cautious_preset_reports_only_markers_it_is_all_but_sure_of() {
    let path = std::path::Path::new("config/cautious-detector.toml");
    let cautious = ctrvs::config::load_config(path).unwrap_or_else(|e| panic!("{e}"));
    let default = Config::default();
    let floor = cautious.detector.spot_score_min;
    assert!(floor > default.detector.spot_score_min);
    let method = DetectorMethod::IntensityGradient;
    let mut by_default = vision::detector_for(method, &default.detector, false);
    let mut by_preset = vision::detector_for(method, &cautious.detector, false);
    let (mut kept, mut dropped) = (0, 0);
    for sample in dataset::synthetic(&default, 200, 3) {
        let sample = sample.expect("frame");
        let a = by_default.detect(&sample.image).expect("detect");
        let b = by_preset.detect(&sample.image).expect("detect");
        match (a, b) {
            (Some(a), Some(b)) => {
                assert_eq!((a.u, a.v), (b.u, b.v), "{}", sample.name);
                assert!(b.score >= floor, "{}: {}", sample.name, b.score);
                kept += 1;
            }
            (Some(_), None) => dropped += 1,
            (None, Some(b)) => panic!("{}: only the preset reported {b:?}", sample.name),
            (None, None) => {}
        }
    }
    assert!(kept > 0 && dropped > 0, "kept {kept}, dropped {dropped}");
}

/// Every style of the synthetic set (background families: pink, reddish,
/// pale, dark, over-exposed; spot variants: dim, without a white core,
/// blurred; highlights many, large, next to the spot) is evaluated and found
/// most of the time; the per-group counts add up to the total.
#[test]
fn every_background_family_and_spot_variant_is_covered() {
    let config = Config::default();
    let styles = dataset::hard_styles().len();
    let r = run(
        DetectorMethod::IntensityGradient,
        dataset::synthetic(&config, 24 * styles as u64, 5),
    );
    assert_eq!(r.by_group.len(), styles);
    let mut total = dataset::Counts::default();
    for (group, c) in &r.by_group {
        assert_eq!(c.n(), 24, "{group}");
        assert!(c.success_pct() >= 75.0, "{group}: {c:?}");
        total.ok += c.ok;
        total.miss += c.miss;
        total.wrong += c.wrong;
        total.false_pos += c.false_pos;
        total.true_neg += c.true_neg;
    }
    assert_eq!(total, r.counts);
    for name in ["pale", "dark", "overexposed", "no-core", "big-highlights"] {
        assert!(r.by_group.iter().any(|(g, _)| g == name), "{name}");
    }
}

/// A frame's verdict names its kind of failure: a wrong place is not a miss.
#[test]
fn verdicts_tell_misses_from_wrong_places_and_false_positives() {
    use dataset::Verdict;
    let spot = Truth {
        pixel: Some((100.0, 100.0)),
        present: true,
        radius_px: None,
    };
    let empty = Truth {
        pixel: None,
        present: false,
        radius_px: None,
    };
    assert_eq!(spot.verdict(Some(&marker_at(102.0, 100.0))), Verdict::Ok);
    assert_eq!(spot.verdict(None), Verdict::Miss);
    assert_eq!(
        spot.verdict(Some(&marker_at(300.0, 100.0))),
        Verdict::WrongPlace
    );
    assert_eq!(
        empty.verdict(Some(&marker_at(1.0, 1.0))),
        Verdict::FalsePositive
    );
    assert_eq!(empty.verdict(None), Verdict::TrueNegative);
    let mut c = dataset::Counts::default();
    for v in [Verdict::Ok, Verdict::Miss, Verdict::TrueNegative] {
        c.add(Some(v));
    }
    c.add(None);
    assert_eq!((c.n(), c.ok, c.miss, c.true_neg, c.errors), (4, 1, 1, 1, 1));
    assert!((c.success_pct() - 50.0).abs() < 1e-9);
}

#[test]
fn intensity_only_is_fooled_by_highlights() {
    let config = Config::default();
    let ig = run(
        DetectorMethod::IntensityGradient,
        dataset::synthetic(&config, 120, 3),
    );
    let i = run(
        DetectorMethod::Intensity,
        dataset::synthetic(&config, 120, 3),
    );
    assert!(
        i.success_pct() + 10.0 < ig.success_pct(),
        "{} vs {}",
        i.success_pct(),
        ig.success_pct()
    );
}

#[test]
fn saliency_methods_run_on_the_synthetic_set() {
    let config = Config::default();
    for m in [DetectorMethod::Mr, DetectorMethod::Bd] {
        let r = run(m, dataset::synthetic(&config, 12, 4));
        assert_eq!((r.n, r.errors), (12, 0));
        // Better than never finding anything right.
        assert!(r.successes > 0, "{}", r.method);
    }
}

/// Prints the fitted constants of `vision::spot` (see `vision::spot_fit`);
/// run by hand on the tune half of the real-photograph corpus.
#[test]
#[ignore = "fits the spot score on CTRVS_FIT_DIR (e.g. /tmp/corpus/tune)"]
fn fit_spot_score() {
    // One folder or several, separated as in PATH.
    let dirs: Vec<std::path::PathBuf> = std::env::split_paths(
        &std::env::var_os("CTRVS_FIT_DIR").expect("CTRVS_FIT_DIR: the tune folder(s) to fit on"),
    )
    .collect();
    let synthetic = std::env::var("CTRVS_FIT_SYNTHETIC")
        .ok()
        .and_then(|n| n.parse().ok())
        .unwrap_or(0);
    let fitted = vision::spot_fit::fit_dirs(&dirs, synthetic, &Config::default())
        .unwrap_or_else(|e| panic!("{e:#}"));
    println!("{}", fitted.stage1_source);
    let out = std::env::var("CTRVS_FIT_OUT")
        .expect("CTRVS_FIT_OUT: the folder to write spot_stage1.forest and spot_stage2.forest to");
    for (name, forest) in [
        ("spot_stage1.forest", &fitted.rerank),
        ("spot_stage2.forest", &fitted.forest),
    ] {
        let path = std::path::Path::new(&out).join(name);
        std::fs::write(&path, forest.to_text())
            .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        println!("// {} written", path.display());
    }
}

/// The fit reads every folder it is given, in turn (the stored models are
/// fitted on the restyled and the natural tune folders together): a folder
/// given twice gives twice its samples at every stage.
#[test]
fn the_fit_reads_every_folder_it_is_given() {
    let config = Config::default();
    let dir = tempfile::tempdir().expect("tempdir");
    write_frames(&config, dir.path(), 3, 7).expect("render");
    let counts = |dirs: &[std::path::PathBuf]| -> Vec<u64> {
        let fitted = vision::spot_fit::fit_dirs(dirs, 0, &config).expect("fit");
        // "// stage 1: N samples, P positive; its forest: ...; stage 2: ..."
        let summary = fitted
            .stage1_source
            .lines()
            .next()
            .expect("summary line")
            .to_owned();
        summary
            .split(';')
            .flat_map(|stage| {
                let counts = stage.rsplit(':').next().unwrap_or_default().to_owned();
                counts
                    .split(|c: char| !c.is_ascii_digit())
                    .filter(|t| !t.is_empty())
                    .map(|t| t.parse::<u64>().expect("count"))
                    .collect::<Vec<_>>()
            })
            .collect()
    };
    let one = counts(&[dir.path().to_path_buf()]);
    let two = counts(&[dir.path().to_path_buf(), dir.path().to_path_buf()]);
    assert_eq!(
        one.len(),
        6,
        "samples and positives of three stages: {one:?}"
    );
    assert!(
        one.iter().all(|&n| n > 0),
        "every stage has samples and positives: {one:?}"
    );
    assert_eq!(two, one.iter().map(|n| 2 * n).collect::<Vec<_>>());
}

/// Where the intensity+gradient detector loses the spot, frame by frame
/// on a labelled folder (`CTRVS_DIAG_DIR`): the first stage of
/// docs/vision.md's pipeline that the spot does not pass, then a count per
/// stage. Run by hand to see what to work on next.
#[test]
#[ignore = "diagnoses the detector on CTRVS_DIAG_DIR (e.g. /tmp/corpus/tune)"]
fn diagnose_where_spots_are_lost() {
    use ctrvs::vision::candidates::Weights;
    use ctrvs::vision::dataset::Verdict;
    use ctrvs::vision::spot::{Models, Peak, STAGE1_MODEL, STAGE2_KEEP, SpotSearch, stage2_order};
    use opencv::core::Rect;
    use opencv::prelude::*;
    let dir = std::env::var("CTRVS_DIAG_DIR").expect("CTRVS_DIAG_DIR: a folder with labels.csv");
    let config = Config::default();
    let c = &config.detector;
    let weights = Weights::new(c.lambda, c.mu, c.intensity_threshold);
    let mut search = SpotSearch::default();
    let mut det = vision::IntensityGradient::new(c);
    let mut counts = std::collections::BTreeMap::<&str, usize>::new();
    for sample in vision::dataset::labelled_dir(std::path::Path::new(&dir)).expect("labels") {
        let sample = sample.expect("frame");
        let Some((u, v)) = sample.truth.pixel.filter(|_| sample.truth.present) else {
            continue;
        };
        let bgr = vision::frame::to_bgr8(&sample.image)
            .expect("frame")
            .expect("8-bit");
        let full = Rect::new(0, 0, bgr.cols(), bgr.rows());
        search.prepare(&bgr, full, &weights).expect("prepare");
        let mut peaks = search.peaks(full, c.spot_contrast.round() as i16, &STAGE1_MODEL);
        // As in the fit: a peak within 8 px of the label is the spot's.
        let distance =
            |p: &Peak| (f64::from(2 * p.x) + 0.5 - u).hypot(f64::from(2 * p.y) + 0.5 - v);
        let near = |p: &Peak| distance(p) <= 8.0;
        let any_near = peaks.iter().any(near);
        let order = stage2_order(&mut peaks, &Models::builtin());
        // Not in stage 1's order at all: ranked below its shortlist.
        let rank1 = any_near.then(|| {
            order
                .iter()
                .position(|&i| near(&peaks[i]))
                .unwrap_or(usize::MAX)
        });
        let candidates = det.candidates(&bgr, full, None).expect("candidates");
        let rank2 = candidates.iter().position(|o| {
            (o.candidate.u - u).hypot(o.candidate.v - v) <= sample.truth.tolerance_px()
        });
        let found = vision::Detector::detect(&mut det, &sample.image).expect("detect");
        // Why no peak is near: past the cap, too little contrast, or no
        // maximum of P there at all (every maximum, with C >= 1).
        let within_radius =
            |p: &Peak| distance(p) <= sample.truth.radius_px.unwrap_or(0.0).max(8.0);
        let mut beyond_cap = None;
        let mut no_peak = || {
            let all = search.peaks_up_to(full, 1, &STAGE1_MODEL, usize::MAX);
            match all.iter().position(near) {
                Some(i) if all[i].features[0] >= c.spot_contrast => {
                    let strong = all
                        .iter()
                        .filter(|p| p.features[0] >= c.spot_contrast)
                        .count();
                    beyond_cap = Some(format!(", C rank {i} of {strong}"));
                    "no peak near the spot: past the cap of the strongest C"
                }
                Some(_) => "no peak near the spot: C below spot_contrast",
                None if all.iter().any(within_radius) => {
                    "no peak near the spot: maxima only off-centre (the core's rim)"
                }
                None => "no peak near the spot: no maximum of P there",
            }
        };
        let stage = match (sample.truth.verdict(found.as_ref()), rank1, rank2) {
            (Verdict::Ok, _, _) => "found",
            (_, None, _) => no_peak(),
            (_, Some(r), None) if r >= STAGE2_KEEP => "peak ranked out by stage 1",
            (_, Some(_), None) => "stage-2 region off the spot",
            (_, _, Some(r)) if r > 0 => "outscored by another candidate",
            (Verdict::WrongPlace, _, _) => "best, but localised elsewhere",
            _ => "best, but below the score floor or abstained",
        };
        *counts.entry(stage).or_default() += 1;
        println!(
            "{}: {stage} (stage-1 rank {}, stage-2 rank {}{})",
            sample.name,
            rank1.map_or("-".into(), |r| if r == usize::MAX {
                "out".into()
            } else {
                r.to_string()
            }),
            rank2.map_or("-".into(), |r| r.to_string()),
            beyond_cap.unwrap_or_default()
        );
    }
    for (stage, n) in &counts {
        println!("{n:5}  {stage}");
    }
    // What a perfect scorer could reach on these frames: the share of
    // spots that the candidate search offers at all, with its cap and
    // without it.
    let spots: usize = counts.values().sum();
    let lost = |what: &str| -> usize {
        counts
            .iter()
            .filter(|(stage, _)| stage.contains(what))
            .map(|(_, n)| n)
            .sum()
    };
    let share = |lost: usize| 100.0 * (spots - lost) as f64 / spots as f64;
    println!(
        "spots offered as a candidate: {:.1} % of {spots}; without the cap {:.1} %",
        share(lost("no peak near")),
        share(lost("below spot_contrast") + lost("no maximum"))
    );
    assert!(!counts.is_empty(), "no frame with a spot in {dir}");
}
