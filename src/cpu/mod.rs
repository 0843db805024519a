//! The CPU backend: [`kernel`] evaluates one path sample (the GLSL kernel's twin),
//! [`render`] spreads samples over tiles with rayon and accumulates them.

pub mod kernel;
pub mod render;
