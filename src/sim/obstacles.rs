//! The confined environment: walls the tube cannot pass.

use nalgebra::Vector3;

use crate::config::ObstacleConfig;

/// One obstacle, in base-frame millimetres.
#[derive(Debug, Clone, PartialEq)]
pub enum Obstacle {
    /// Free space inside an x-y rectangle over a z span (Fig. 11's channel);
    /// a point in the z span but outside the rectangle is in a wall.
    Channel {
        center: [f64; 2],
        half: [f64; 2],
        z: [f64; 2],
    },
    /// A solid box.
    Block {
        min: Vector3<f64>,
        max: Vector3<f64>,
    },
}

impl Obstacle {
    pub fn from_config(c: &ObstacleConfig) -> Self {
        match c {
            ObstacleConfig::Channel {
                center_xy_mm,
                entry_z_mm,
                length_mm,
                width_mm,
                height_mm,
            } => Obstacle::Channel {
                center: *center_xy_mm,
                half: [width_mm / 2.0, height_mm / 2.0],
                z: [*entry_z_mm, entry_z_mm + length_mm],
            },
            ObstacleConfig::Block { min_mm, max_mm } => Obstacle::Block {
                min: Vector3::from(*min_mm),
                max: Vector3::from(*max_mm),
            },
        }
    }

    /// The lowest z of its solid material, mm: no point below it is
    /// blocked.
    pub fn lowest_z_mm(&self) -> f64 {
        match self {
            Obstacle::Channel { z, .. } => z[0],
            Obstacle::Block { min, .. } => min[2],
        }
    }

    /// `None` if `p` lies inside solid material, else a distance (mm) within
    /// which no point does (possibly 0): a free point is at least that far
    /// from the material along some axis, and a ball of that radius cannot
    /// reach past it.
    pub fn clearance(&self, p: &Vector3<f64>) -> Option<f64> {
        if self.blocks(p) {
            return None;
        }
        Some(match self {
            Obstacle::Channel { center, half, z } => {
                let below_or_above = (z[0] - p.z).max(p.z - z[1]);
                let inside =
                    (half[0] - (p.x - center[0]).abs()).min(half[1] - (p.y - center[1]).abs());
                below_or_above.max(inside).max(0.0)
            }
            Obstacle::Block { min, max } => (0..3)
                .map(|i| (min[i] - p[i]).max(p[i] - max[i]))
                .fold(0.0, f64::max),
        })
    }

    /// Whether a point lies inside solid material.
    pub fn blocks(&self, p: &Vector3<f64>) -> bool {
        match self {
            Obstacle::Channel { center, half, z } => {
                p.z >= z[0]
                    && p.z <= z[1]
                    && ((p.x - center[0]).abs() > half[0] || (p.y - center[1]).abs() > half[1])
            }
            Obstacle::Block { min, max } => (0..3).all(|i| p[i] >= min[i] && p[i] <= max[i]),
        }
    }
}
