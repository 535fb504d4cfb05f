//! Pinhole projection from the tip (camera) frame onto the image.

use nalgebra::Vector3;

use crate::config::CameraConfig;

/// Intrinsics and image size of the simulated endoscope.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pinhole {
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
    pub width: u32,
    pub height: u32,
}

impl Pinhole {
    pub fn from_config(c: &CameraConfig) -> Self {
        Self {
            fx: c.fx,
            fy: c.fy,
            cx: c.cx,
            cy: c.cy,
            width: c.width,
            height: c.height,
        }
    }

    /// Image coordinates of a camera-frame point, or `None` behind the camera.
    pub fn project(&self, p: &Vector3<f64>) -> Option<(f64, f64)> {
        (p.z > 1e-6).then(|| (self.fx * p.x / p.z + self.cx, self.fy * p.y / p.z + self.cy))
    }

    /// Whether image coordinates fall inside the image.
    pub fn contains(&self, u: f64, v: f64) -> bool {
        u >= 0.0 && v >= 0.0 && u < f64::from(self.width) && v < f64::from(self.height)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn point_on_optical_axis_lands_on_principal_point() {
        let cam = Pinhole::from_config(&CameraConfig::default());
        let (u, v) = cam
            .project(&Vector3::new(0.0, 0.0, 123.0))
            .unwrap_or((f64::NAN, f64::NAN));
        assert_eq!((u, v), (320.0, 240.0));
        assert!(cam.project(&Vector3::new(0.0, 0.0, -1.0)).is_none());
    }
}
