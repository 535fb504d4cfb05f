//! Forward kinematics of the two-tube CTR under the dominating-stiffness model
//! (Section II): inside the stiff outer tube the inner tube takes the outer
//! tube's shape; the part of the inner tube extended beyond the outer tube
//! relaxes to its own pre-curvature.
//!
//! Base frame: z is the insertion axis, the outer tube leaves the actuation
//! unit at the origin. The tube bends in the local x-z plane; rotating the
//! inner tube by theta2 turns its bending plane (and the endoscope at its tip)
//! about the local z axis.

use nalgebra::{Matrix3, Rotation3, Vector3};

use crate::units::JointVector;

/// Position and orientation of the tip. The columns of `rotation` are the
/// camera axes in the base frame: x right, y down, z = optical axis = tip
/// tangent.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    pub position: Vector3<f64>,
    pub rotation: Matrix3<f64>,
}

impl Pose {
    fn identity() -> Self {
        Self {
            position: Vector3::zeros(),
            rotation: Matrix3::identity(),
        }
    }

    /// Expresses a base-frame point in this frame.
    pub fn to_local(&self, world: &Vector3<f64>) -> Vector3<f64> {
        self.rotation.transpose() * (world - self.position)
    }

    fn compose(&self, local: &Pose) -> Pose {
        Pose {
            position: self.position + self.rotation * local.position,
            rotation: self.rotation * local.rotation,
        }
    }
}

/// Constant-curvature arc of length `s` bending towards local +x.
fn arc(curvature: f64, s: f64) -> Pose {
    if curvature.abs() < 1e-12 {
        return Pose {
            position: Vector3::new(0.0, 0.0, s),
            rotation: Matrix3::identity(),
        };
    }
    let angle = curvature * s;
    Pose {
        position: chord(curvature, angle.sin_cos()),
        rotation: *Rotation3::from_axis_angle(&Vector3::y_axis(), angle).matrix(),
    }
}

/// The end of a curved arc in its own frame, from the sine and cosine of
/// its angle.
fn chord(curvature: f64, (sin, cos): (f64, f64)) -> Vector3<f64> {
    Vector3::new((1.0 - cos) / curvature, 0.0, sin / curvature)
}

/// The points of an arc at arc lengths `i * step` for `i` in
/// `first..=last`, in the arc's own frame: the angle advances by a fixed
/// rotation, so a walk costs two `sin_cos` however many points it visits
/// (the contact checks visit thousands per step).
struct ArcWalk {
    curvature: f64,
    step: f64,
    i: usize,
    last: usize,
    sin_cos: (f64, f64),
    turn: (f64, f64),
}

impl ArcWalk {
    fn new(curvature: f64, step: f64, first: usize, last: usize) -> Self {
        Self {
            curvature,
            step,
            i: first,
            last,
            sin_cos: (curvature * step * first as f64).sin_cos(),
            turn: (curvature * step).sin_cos(),
        }
    }
}

impl ArcWalk {
    /// Moves past the next point without computing it, to the same angle
    /// the walk would reach visiting it.
    fn pass(&mut self) {
        let ((s, c), (sd, cd)) = (self.sin_cos, self.turn);
        self.sin_cos = (s * cd + c * sd, c * cd - s * sd);
        self.i += 1;
    }

    /// Whether any of the remaining points, placed in the base frame by
    /// `place`, is blocked: `clearance` is `None` for a blocked point, else
    /// a distance within which no point is blocked. The points closer than
    /// that along the arc are passed unvisited: a chord is never longer
    /// than its arc, so they lie within it too.
    fn any_blocked(
        mut self,
        place: impl Fn(Vector3<f64>) -> Vector3<f64>,
        clearance: &mut impl FnMut(&Vector3<f64>) -> Option<f64>,
    ) -> bool {
        // Rounding of the walked points, far below any clearance that
        // matters (mm).
        const SLACK_MM: f64 = 1e-9;
        while let Some(point) = self.next() {
            let Some(clear) = clearance(&place(point)) else {
                return true;
            };
            let mut ahead = self.step;
            while ahead < clear - SLACK_MM && self.i <= self.last {
                self.pass();
                ahead += self.step;
            }
        }
        false
    }
}

impl Iterator for ArcWalk {
    type Item = Vector3<f64>;

    fn next(&mut self) -> Option<Vector3<f64>> {
        if self.i > self.last {
            return None;
        }
        let point = if self.curvature.abs() < 1e-12 {
            Vector3::new(0.0, 0.0, self.step * self.i as f64)
        } else {
            chord(self.curvature, self.sin_cos)
        };
        self.pass();
        Some(point)
    }
}

fn roll(theta: f64) -> Pose {
    Pose {
        position: Vector3::zeros(),
        rotation: *Rotation3::from_axis_angle(&Vector3::z_axis(), theta).matrix(),
    }
}

/// The two tubes' pre-curvatures, 1/mm.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CtrKinematics {
    pub outer_curvature: f64,
    pub inner_curvature: f64,
}

impl CtrKinematics {
    /// Tip pose for joints q = (s1 mm, s2 mm, theta2 rad): s1 is the length of
    /// the outer tube beyond the base, s2 the inner tube's extension beyond
    /// the outer tube (negative values are treated as 0: it cannot retract
    /// past the outer tip), theta2 the inner tube's rotation.
    pub fn tip_pose(&self, q: &JointVector) -> Pose {
        let outer_end = arc(self.outer_curvature, q[0].max(0.0));
        outer_end
            .compose(&roll(q[2]))
            .compose(&arc(self.inner_curvature, q[1].max(0.0)))
    }

    /// Whether any point of [`Self::backbone`] at least `from_arc_mm` of
    /// arc length from the base is blocked, stopping at the first:
    /// `clearance` is `None` for a blocked point, else a distance (mm)
    /// within which no point is blocked (`Some(0.0)` when unknown). Contact
    /// checks run this millions of times per study, so it neither allocates
    /// nor visits points past a hit, nor the points within a visited
    /// point's clearance. A point within arc length s of the base is within
    /// s of it, so a caller whose obstacles all lie beyond z = Z passes Z
    /// and skips the points that cannot touch them.
    pub fn backbone_blocked(
        &self,
        q: &JointVector,
        spacing_mm: f64,
        from_arc_mm: f64,
        mut clearance: impl FnMut(&Vector3<f64>) -> Option<f64>,
    ) -> bool {
        let s1 = q[0].max(0.0);
        let s2 = q[1].max(0.0);
        let n1 = (s1 / spacing_mm).ceil().max(1.0) as usize;
        let n2 = (s2 / spacing_mm).ceil().max(1.0) as usize;
        let outer = |i: usize| s1 * i as f64 / n1 as f64;
        let inner = |i: usize| s2 * i as f64 / n2 as f64;
        let outer_from = (1..=n1).find(|&i| outer(i) >= from_arc_mm);
        if let Some(first) = outer_from
            && ArcWalk::new(self.outer_curvature, s1 / n1 as f64, first, n1)
                .any_blocked(|p| p, &mut clearance)
        {
            return true;
        }
        let outer_end = arc(self.outer_curvature, s1).compose(&roll(q[2]));
        let Some(first) = (1..=n2).find(|&i| s1 + inner(i) >= from_arc_mm) else {
            return false;
        };
        ArcWalk::new(self.inner_curvature, s2 / n2 as f64, first, n2).any_blocked(
            |p| outer_end.position + outer_end.rotation * p,
            &mut clearance,
        )
    }

    /// Points along the backbone, base to tip, at most `spacing_mm` apart;
    /// the tip is always the last point. Used for contact checks.
    pub fn backbone(&self, q: &JointVector, spacing_mm: f64) -> Vec<Vector3<f64>> {
        let s1 = q[0].max(0.0);
        let s2 = q[1].max(0.0);
        let n1 = (s1 / spacing_mm).ceil().max(1.0) as usize;
        let n2 = (s2 / spacing_mm).ceil().max(1.0) as usize;
        let mut points = Vec::with_capacity(n1 + n2 + 1);
        let base = Pose::identity();
        for i in 1..=n1 {
            points.push(
                base.compose(&arc(self.outer_curvature, s1 * i as f64 / n1 as f64))
                    .position,
            );
        }
        let outer_end = arc(self.outer_curvature, s1).compose(&roll(q[2]));
        for i in 1..=n2 {
            points.push(
                outer_end
                    .compose(&arc(self.inner_curvature, s2 * i as f64 / n2 as f64))
                    .position,
            );
        }
        points
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_arc_walk_visits_the_points_of_the_arc() {
        for curvature in [0.0, 0.0125, -0.05] {
            let walk: Vec<_> = ArcWalk::new(curvature, 0.7, 3, 140).collect();
            assert_eq!(walk.len(), 138);
            for (k, p) in walk.iter().enumerate() {
                let s = 0.7 * (k + 3) as f64;
                assert!(
                    (p - arc(curvature, s).position).norm() < 1e-9,
                    "{curvature} {s}"
                );
            }
        }
    }

    #[test]
    fn straight_tubes_translate_along_z() {
        let k = CtrKinematics {
            outer_curvature: 0.0,
            inner_curvature: 0.0,
        };
        let p = k.tip_pose(&JointVector::new(30.0, 20.0, 1.0));
        assert!((p.position - Vector3::new(0.0, 0.0, 50.0)).norm() < 1e-12);
        assert!((p.rotation.column(2) - Vector3::z()).norm() < 1e-12);
    }

    /// Passing the points within a visited point's clearance finds the
    /// same contacts as visiting every point, for a channel and a block
    /// that the tube meets at many configurations.
    #[test]
    fn the_points_passed_within_the_clearance_hold_no_contact() {
        use crate::sim::obstacles::Obstacle;
        let k = CtrKinematics {
            outer_curvature: 0.002,
            inner_curvature: 0.0125,
        };
        let obstacles = [
            Obstacle::Channel {
                center: [0.0, 0.0],
                half: [8.0, 4.5],
                z: [45.0, 77.0],
            },
            Obstacle::Block {
                min: Vector3::new(5.0, -30.0, 80.0),
                max: Vector3::new(40.0, 30.0, 100.0),
            },
        ];
        for o in &obstacles {
            let (mut blocked, mut free) = (0, 0);
            for s1 in (30..70).step_by(3) {
                for s2 in (0..90).step_by(4) {
                    for theta in 0..12 {
                        let q = JointVector::new(s1 as f64, s2 as f64, 0.5 * theta as f64);
                        let skipping = k.backbone_blocked(&q, 1.0, 45.0, |p| o.clearance(p));
                        let every =
                            k.backbone_blocked(&q, 1.0, 45.0, |p| (!o.blocks(p)).then_some(0.0));
                        assert_eq!(skipping, every, "{o:?} {q}");
                        if every {
                            blocked += 1;
                        } else {
                            free += 1;
                        }
                    }
                }
            }
            assert!(
                blocked > 100 && free > 100,
                "{o:?}: {blocked} blocked, {free} free"
            );
        }
    }

    #[test]
    fn backbone_ends_at_tip() {
        let k = CtrKinematics {
            outer_curvature: 0.0,
            inner_curvature: 0.0125,
        };
        let q = JointVector::new(50.0, 50.0, 0.3);
        let pts = k.backbone(&q, 2.0);
        assert!((pts.last().copied().unwrap_or_default() - k.tip_pose(&q).position).norm() < 1e-9);
        let mut visited = Vec::new();
        k.backbone_blocked(&q, 2.0, 0.0, |p| {
            visited.push(*p);
            Some(0.0)
        });
        let same = |a: &[Vector3<f64>], b: &[Vector3<f64>]| {
            a.len() == b.len() && a.iter().zip(b).all(|(p, q)| (p - q).norm() < 1e-9)
        };
        // The walk turns by a fixed rotation per point, so it agrees with
        // the direct formula to rounding.
        assert!(same(&visited, &pts));
        // From 60 mm of arc: the outer tube's 25 points (50 mm) are skipped,
        // and the inner tube's first 4 (58 mm at most).
        let mut visited = Vec::new();
        k.backbone_blocked(&q, 2.0, 60.0, |p| {
            visited.push(*p);
            Some(0.0)
        });
        assert!(same(&visited, &pts[29..]));
    }
}
