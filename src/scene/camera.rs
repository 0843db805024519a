//! The pinhole camera: a glTF perspective camera or one framed automatically.
//!
//! Convention (glTF's): the camera looks down its local −Z with +Y up. Pixel
//! (0, 0) is the top-left of the image; a sample at `(x + u, y + v)` with
//! `u, v ∈ [0, 1)` maps through the box filter onto the image plane, and the
//! aspect ratio always follows the image size, not the file.

use glam::{Mat3, Vec3};

#[derive(Clone, Debug, PartialEq)]
pub struct Camera {
    pub origin: Vec3,
    /// Columns: camera right, up and backward (−forward) in world space, orthonormal.
    pub world_from_camera: Mat3,
    /// Vertical field of view in radians.
    pub yfov: f32,
    /// `tan(yfov / 2)`, computed once by [`Camera::new`] (a `tan` per camera
    /// ray was about 1 % of a ToyCar render); a camera whose `yfov` changes
    /// must be made anew.
    pub tan_half_yfov: f32,
    pub name: String,
}

impl Default for Camera {
    fn default() -> Self {
        Camera::look_at(
            Vec3::new(0.0, 0.0, 5.0),
            Vec3::ZERO,
            Vec3::Y,
            45f32.to_radians(),
        )
    }
}

impl Camera {
    /// A camera at `origin` with the orthonormal frame `world_from_camera`
    /// (columns: right, up, backward) and vertical field of view `yfov`.
    pub fn new(origin: Vec3, world_from_camera: Mat3, yfov: f32, name: String) -> Camera {
        Camera {
            origin,
            world_from_camera,
            yfov,
            tan_half_yfov: (0.5 * yfov).tan(),
            name,
        }
    }

    /// A camera at `eye` looking at `target`; `up` need not be orthogonal to the view.
    pub fn look_at(eye: Vec3, target: Vec3, up: Vec3, yfov: f32) -> Camera {
        let back = (eye - target).normalize();
        let mut right = up.cross(back);
        if right.length_squared() < 1e-12 {
            right = back.any_orthonormal_vector();
        }
        let right = right.normalize();
        let up = back.cross(right);
        Camera::new(
            eye,
            Mat3::from_cols(right, up, back),
            yfov,
            "look-at".into(),
        )
    }

    /// Frames an axis-aligned box: looks at its centre from the +Z side, slightly
    /// raised, far enough that the bounding sphere fits the narrower field of view.
    pub fn framing(min: Vec3, max: Vec3) -> Camera {
        let center = 0.5 * (min + max);
        let radius = (0.5 * (max - min).length()).max(1e-6);
        let yfov = 45f32.to_radians();
        let dir = Vec3::new(0.3, 0.35, 1.0).normalize();
        // Fit the sphere into the smaller half-angle (square images are the worst case).
        let dist = radius / (0.5 * yfov).sin();
        let mut cam = Camera::look_at(center + dir * dist, center, Vec3::Y, yfov);
        cam.name = "auto".into();
        cam
    }

    /// World-space direction (not normalised) through image-plane point `(px, py)`
    /// in pixels, for an image of `width × height`.
    #[inline]
    pub fn direction(&self, px: f32, py: f32, width: u32, height: u32) -> Vec3 {
        let tan_half = self.tan_half_yfov;
        let aspect = width as f32 / height as f32;
        let sx = (2.0 * px / width as f32 - 1.0) * tan_half * aspect;
        let sy = (1.0 - 2.0 * py / height as f32) * tan_half;
        self.world_from_camera * Vec3::new(sx, sy, -1.0)
    }
}
