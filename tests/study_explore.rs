use ctrvs::config::{Config, LawName};
use ctrvs::study::run::run_geometry;
use ctrvs::study::scenarios::*;
use rand::SeedableRng;

#[test]
fn explore() {
    let base = Config::default();
    for run in 0..6u64 {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(run);
        let c = confined_config(&base, run, &mut rng);
        for law in LawName::ALL {
            let r = run_geometry(&c, law, run).unwrap();
            let m = r.metrics;
            println!(
                "run {run} {:7} {:?} steps {} avgc {:.1} maxc {:.1} q {:.2} d {:.2} init {:?}",
                law.key(),
                m.outcome,
                m.steps,
                m.avg_cond,
                m.max_cond,
                m.quality,
                m.distance_px,
                r.init.as_ref().map(|i| i.cond)
            );
        }
    }
    let c = singular3_config(&base, 200.0, 80.0);
    for law in LawName::ALL {
        let r = run_geometry(&c, law, 1).unwrap();
        let m = r.metrics;
        println!(
            "s3 {:7} {:?} steps {} avgc {:.1} maxc {:.1} q {:.2} d {:.2} jump {:.1}",
            law.key(),
            m.outcome,
            m.steps,
            m.avg_cond,
            m.max_cond,
            m.quality,
            m.distance_px,
            m.max_error_jump_px
        );
    }
    for noise in [5.0, 20.0] {
        let c = noise_config(&base, noise, 3);
        for law in LawName::ALL {
            let r = run_geometry(&c, law, 1).unwrap();
            let m = r.metrics;
            println!(
                "noise {noise} {:7} {:?} steps {} avgc {:.1} maxc {:.1} q {:.2} d {:.2}",
                law.key(),
                m.outcome,
                m.steps,
                m.avg_cond,
                m.max_cond,
                m.quality,
                m.distance_px
            );
        }
    }
}
