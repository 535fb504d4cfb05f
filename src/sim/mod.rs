//! The mock world: CTR kinematics, obstacles, the pinhole endoscope and the
//! synthetic endoscope renderer. Reached by controllers only through the
//! `hw` traits (see `hw::mock`).

pub mod camera;
pub mod ctr;
pub mod obstacles;
pub mod photo_tissue;
pub mod plant;
pub mod render;
pub mod scenes;

pub use camera::Pinhole;
pub use ctr::{CtrKinematics, Pose};
pub use plant::{MarkerView, Plant};
pub use render::{GroundTruth, RenderStyle, Renderer};
