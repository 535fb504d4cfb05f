//! Joint vectors, the conversion between motor radians and joint units, and
//! the step limits every commanded move respects (servo, runtime and drivers
//! all use them, so they live below all three).
//!
//! The servo laws and the `Motors` trait speak **motor radians** (as in the
//! paper's figures), so that the columns of the image Jacobian are comparable
//! and its condition number means something. Operators, limits and displays
//! speak **joint units**: q1 and q2 in millimetres, q3 in radians (shown in
//! degrees). [`JointMap`] is the one place that converts between the two.

use nalgebra::Vector3;

/// Three joint values: q1 = outer+inner tube translation, q2 = inner tube
/// extension beyond the outer tube, q3 = inner tube rotation.
pub type JointVector = Vector3<f64>;

/// Names of the joints, in order, as operators and CLIs spell them.
pub const JOINT_NAMES: [&str; 3] = ["q1", "q2", "q3"];

/// Converts motor radians to joint units and back.
///
/// `joint = joint_at_zero + motor / motor_rad_per_unit`, per joint. For a
/// translation stage `motor_rad_per_unit = 2*pi / lead` (lead in mm per
/// revolution); for the rotation joint it is the gear ratio.
#[derive(Debug, Clone, PartialEq)]
pub struct JointMap {
    motor_rad_per_unit: JointVector,
    joint_at_zero: JointVector,
}

impl JointMap {
    /// Builds the map from the translation-stage leads (mm/rev), the rotation
    /// gear ratio (motor rad per joint rad) and the joint values at motor zero.
    pub fn new(
        lead_mm_per_rev: [f64; 2],
        rotation_gear_ratio: f64,
        joint_at_zero: JointVector,
    ) -> Self {
        let tau = std::f64::consts::TAU;
        Self {
            motor_rad_per_unit: JointVector::new(
                tau / lead_mm_per_rev[0],
                tau / lead_mm_per_rev[1],
                rotation_gear_ratio,
            ),
            joint_at_zero,
        }
    }

    /// Absolute joint values for absolute motor positions.
    pub fn joint_from_motor(&self, motor_rad: &JointVector) -> JointVector {
        self.joint_at_zero + motor_rad.component_div(&self.motor_rad_per_unit)
    }

    /// Absolute motor positions for absolute joint values.
    pub fn motor_from_joint(&self, joint: &JointVector) -> JointVector {
        (joint - self.joint_at_zero).component_mul(&self.motor_rad_per_unit)
    }

    /// A joint-unit increment for a motor-radian increment.
    pub fn joint_delta(&self, motor_delta: &JointVector) -> JointVector {
        motor_delta.component_div(&self.motor_rad_per_unit)
    }

    /// A motor-radian increment for a joint-unit increment.
    pub fn motor_delta(&self, joint_delta: &JointVector) -> JointVector {
        joint_delta.component_mul(&self.motor_rad_per_unit)
    }

    /// Joint values at motor zero.
    pub fn joint_at_zero(&self) -> JointVector {
        self.joint_at_zero
    }
}

/// Limits that every commanded step must respect.
#[derive(Debug, Clone, PartialEq)]
pub struct StepLimits {
    pub map: JointMap,
    /// Joint limits, internal units (mm, mm, rad).
    pub q_min: JointVector,
    pub q_max: JointVector,
    /// Largest increment per motor per step, motor radians.
    pub max_step_rad: JointVector,
}

impl StepLimits {
    /// Clamps `dq` (motor radians) from motor position `at`: first scaled as
    /// a whole so that no motor exceeds its maximum step (the direction of
    /// the step is kept), then cut per joint so the target stays within the
    /// joint limits.
    pub fn clamp(&self, at: &JointVector, dq: &JointVector) -> JointVector {
        if dq.iter().any(|v| !v.is_finite()) {
            return JointVector::zeros();
        }
        let scaled = self.within_max_step(dq);
        let lo = self.map.motor_from_joint(&self.q_min);
        let hi = self.map.motor_from_joint(&self.q_max);
        JointVector::from_fn(|i, _| {
            // Widening the interval to include the current position lets a
            // joint that is already outside its limits move back, never further.
            let lower = lo[i].min(hi[i]).min(at[i]);
            let upper = lo[i].max(hi[i]).max(at[i]);
            (at[i] + scaled[i]).clamp(lower, upper) - at[i]
        })
    }

    /// `dq` (motor radians) scaled down as a whole so that no motor
    /// exceeds its maximum step: the first half of [`Self::clamp`].
    pub fn within_max_step(&self, dq: &JointVector) -> JointVector {
        let scale = (0..3)
            .map(|i| dq[i].abs() / self.max_step_rad[i])
            .fold(1.0_f64, f64::max);
        dq / scale
    }

    /// The first joint that a step `dq` (motor radians) from motor position
    /// `at` would take outside its limits, if any.
    pub fn violation(&self, at: &JointVector, dq: &JointVector) -> Option<LimitViolation> {
        let target = self.map.joint_from_motor(&(at + dq));
        (0..3)
            .find(|&i| !(target[i] >= self.q_min[i] - 1e-9 && target[i] <= self.q_max[i] + 1e-9))
            .map(|joint| LimitViolation {
                joint,
                target: target[joint],
                q_min: self.q_min[joint],
                q_max: self.q_max[joint],
            })
    }

    /// Whether motor position `at` is within the joint limits.
    pub fn within(&self, at: &JointVector) -> bool {
        self.violation(at, &JointVector::zeros()).is_none()
    }
}

/// A step refused because it would take a joint outside its limits; says
/// which joint, where it would have gone and the limits, in joint units
/// (q3 in degrees).
#[derive(Debug, Clone, PartialEq)]
pub struct LimitViolation {
    pub joint: usize,
    /// Internal units (mm, mm, rad), like the limits.
    pub target: f64,
    pub q_min: f64,
    pub q_max: f64,
}

impl std::fmt::Display for LimitViolation {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let (target, lo, hi, unit) = if self.joint == 2 {
            (
                self.target.to_degrees(),
                self.q_min.to_degrees(),
                self.q_max.to_degrees(),
                "deg",
            )
        } else {
            (self.target, self.q_min, self.q_max, "mm")
        };
        write!(
            f,
            "joint limit: {} would reach {target:.2} {unit}, outside [{lo:.1}, {hi:.1}]",
            JOINT_NAMES[self.joint]
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_motor_joint() {
        let map = JointMap::new([8.0, 4.0], 2.0, JointVector::new(50.0, 50.0, 0.0));
        let m = JointVector::new(std::f64::consts::TAU, -std::f64::consts::PI, 1.0);
        let j = map.joint_from_motor(&m);
        assert!((j - JointVector::new(58.0, 48.0, 0.5)).norm() < 1e-12);
        assert!((map.motor_from_joint(&j) - m).norm() < 1e-12);
    }
}
