//! The CPU backend: [`kernel`] evaluates one path sample (the GLSL kernel's twin),
//! [`render`] spreads samples over tiles with rayon and accumulates them, and
//! `packet` runs a tile's paths eight samples of a pixel at a time.

pub mod kernel;
mod packet;
pub mod render;
mod soa;
