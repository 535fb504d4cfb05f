//! The plant's contact models and the feasibility search of the confined
//! study (issue 11 item 2).

use ctrvs::config::{Config, ContactModel, ObstacleConfig};
use ctrvs::sim::Plant;
use ctrvs::study::feasibility::reachable_inside;
use ctrvs::units::JointVector;

/// A 6 mm wide channel whose +x wall the inner tube meets when q2 extends
/// from 10 mm (tip at x = 0.6 mm) to about 22 mm (x = 3 mm).
fn narrow(model: ContactModel) -> Config {
    let mut c = Config::default();
    c.plant.start_s2_mm = 10.0;
    c.plant.obstacles.push(ObstacleConfig::Channel {
        center_xy_mm: [0.0, 0.0],
        entry_z_mm: 45.0,
        length_mm: 60.0,
        width_mm: 6.0,
        height_mm: 6.0,
    });
    c.plant.contact.model = model;
    c.plant.contact.breakaway = [3.0, 3.0, 0.1];
    c
}

/// Extends q2 (motor radians: 8 mm lead) until the tube is pressed on the
/// wall, returning the plant.
fn pressed(model: ContactModel) -> Plant {
    let mut p = Plant::new(&narrow(model));
    assert!(p.is_free_at(&p.joints()), "the start must be free");
    for _ in 0..40 {
        p.actuate(&JointVector::new(0.0, 0.5, 0.0));
    }
    p
}

#[test]
fn a_rigid_wall_stops_the_tube_for_good() {
    let mut p = pressed(ContactModel::Rigid);
    let q = p.joints();
    let tip = p.tip_pose().position;
    p.actuate(&JointVector::new(0.0, 2.0, 0.0));
    assert_eq!(p.joints(), q, "pushing on moves nothing");
    assert!((p.tip_pose().position - tip).norm() < 1e-12);
    assert!(!p.is_stuck());
}

#[test]
fn stick_slip_stalls_the_tip_then_slips() {
    // Pressed against the wall, pushing on (q2) sticks: the motion is
    // stored as bending of the tube until it exceeds the 3 mm break-away;
    // then the tube slips, and into a rigid wall the stored push is lost.
    let mut p = pressed(ContactModel::StickSlip);
    let q = p.joints();
    let push = JointVector::new(0.0, 0.4, 0.0); // 0.51 mm of q2
    let mut stored = vec![p.stored_motion()[1]];
    for _ in 0..20 {
        p.actuate(&push);
        assert_eq!(p.joints(), q, "the tip stalls");
        stored.push(p.stored_motion()[1]);
    }
    assert!(
        stored.iter().all(|s| *s < 3.0),
        "never past the break-away: {stored:?}"
    );
    let slips = stored.windows(2).filter(|w| w[1] < w[0]).count();
    // 20 x 0.51 mm = 10.2 mm of push: three slips at 3 mm each.
    assert_eq!(slips, 3, "{stored:?}");
    // Pulling back is free: what was stored springs back at once.
    p.actuate(&push);
    p.actuate(&(push * -3.0));
    assert!(!p.is_stuck());
    assert!(p.joints()[1] < q[1] - 0.5, "the tube retracts");
}

#[test]
fn a_soft_wall_holds_the_tube_for_a_while_and_then_lets_it_catch_up() {
    // Pressed into a soft wall, pushing on sticks (the tip stalls) until
    // the stored push passes the 3 mm break-away; then the wall gives way
    // and the tube goes to where the drive has put it: nothing is lost.
    let mut p = pressed(ContactModel::SoftWall);
    let drive = |p: &Plant| p.joints()[1] + p.stored_motion()[1];
    let start = drive(&p);
    let push = JointVector::new(0.0, 0.4, 0.0); // 0.51 mm of q2
    let mut stalls = 0;
    for _ in 0..20 {
        let q = p.joints();
        p.actuate(&push);
        if p.joints() == q {
            stalls += 1;
        }
        assert!(p.stored_motion()[1] < 3.0, "never past the break-away");
    }
    let pushed = 20.0 * 0.4 * 8.0 / std::f64::consts::TAU;
    assert!((drive(&p) - start - pushed).abs() < 1e-9, "nothing lost");
    assert!(stalls >= 10, "the tip stalls in most steps: {stalls}");
    assert!(
        p.joints()[1] > start + 5.0,
        "and catches up: {:?}",
        p.joints()
    );
    assert!(!p.is_free_at(&p.joints()), "the soft wall gave way");
}

#[test]
fn bending_keeps_the_tube_inside_the_channel_and_moving() {
    let mut p = pressed(ContactModel::Bending);
    let before = p.tip_pose().position;
    for _ in 0..4 {
        p.actuate(&JointVector::new(0.0, 2.0, 0.0));
    }
    assert!(p.is_free_at(&p.joints()));
    let after = p.tip_pose().position;
    assert!(after.z > before.z + 1.0, "the straightened tube advances");
    assert!(
        after.x.abs() <= 3.0 + 1e-6,
        "and stays within the wall: x = {}",
        after.x
    );
}

/// While the plant moves, the bending contact's shape search starts from
/// the last configuration's factor; a fresh look at the same configuration
/// (`view_at`) searches from the middle. Both find the same shape, so the
/// view is the same, step by step into the wall and along it.
#[test]
fn the_bending_shape_found_on_the_way_is_the_one_found_afresh() {
    let mut p = Plant::new(&narrow(ContactModel::Bending));
    let mut straightened = 0;
    for _ in 0..60 {
        p.actuate(&JointVector::new(0.0, 0.5, 0.0));
        assert_eq!(p.view(), p.view_at(&p.joints()), "at {:?}", p.joints());
        let straight = Plant::new(&Config::default()).kinematics();
        let free_shape = straight.tip_pose(&p.joints()).position;
        if (p.tip_pose().position - free_shape).norm() > 1e-6 {
            straightened += 1;
        }
    }
    assert!(
        straightened > 10,
        "the wall straightened the tube {straightened} times"
    );
}

#[test]
fn the_feasibility_search_finds_targets_inside_and_refuses_walled_ones() {
    // The default confined draw: reachable with the tube inside.
    let mut c = Config::default();
    c.plant
        .obstacles
        .push(ctrvs::study::scenarios::study_channel(&c));
    let r = reachable_inside(&c).unwrap_or_else(|| panic!("the default target is reachable"));
    let plant = Plant::new(&c);
    assert!(plant.is_free_at(&r.q));
    let (u, v) = plant.view_at(&r.q).pixel.unwrap_or((f64::NAN, f64::NAN));
    let e = ((u - 320.0).powi(2) + (v - 240.0).powi(2)).sqrt();
    assert!(
        e <= 2.5,
        "the found configuration puts the marker {e} px away"
    );
    // A channel so narrow that the tube must stay nearly straight, and a
    // marker far off the axis: no configuration inside reaches it.
    let mut walled = Config::default();
    walled.plant.marker_mm = [200.0, 0.0, 100.0];
    walled.plant.obstacles.push(ObstacleConfig::Channel {
        center_xy_mm: [0.0, 0.0],
        entry_z_mm: 10.0,
        length_mm: 200.0,
        width_mm: 1.0,
        height_mm: 1.0,
    });
    assert_eq!(reachable_inside(&walled), None);
}

#[test]
fn unreachable_draws_are_redrawn_and_counted() {
    use ctrvs::config::LawName;
    use ctrvs::study::StudyKind;
    let mut c = Config::default();
    // A marker far outside the channel's view: every draw is unreachable.
    c.plant.marker_mm = [400.0, 0.0, 60.0];
    c.study.confined.max_draws = 3;
    let r = crate::support::geometry_study(&c, StudyKind::Confined, 2, 1, vec![LawName::Mfvs]);
    assert_eq!(r.unreachable, 2);
    assert_eq!(r.redraws, 6);
}
