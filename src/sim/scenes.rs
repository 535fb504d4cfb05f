//! Random marker views for datasets: the plant at a random configuration
//! around its start, so the spot wanders over the image, changes size with
//! depth, and now and then leaves the view.

use rand::Rng;

use super::plant::{MarkerView, Plant};
use crate::config::Config;
use crate::units::JointVector;

/// Half-ranges of the random joint offsets from the start, motor radians.
/// Chosen so that roughly one frame in eight has the spot out of view.
const MOTOR_SPREAD_RAD: [f64; 3] = [6.0, 6.0, 0.5];

/// A view of the marker from a random configuration near the start.
pub fn random_view(config: &Config, rng: &mut impl Rng) -> MarkerView {
    let mut plant = Plant::new(config);
    let dq =
        JointVector::from_fn(|i, _| rng.random_range(-MOTOR_SPREAD_RAD[i]..=MOTOR_SPREAD_RAD[i]));
    plant.actuate(&dq);
    plant.view()
}
