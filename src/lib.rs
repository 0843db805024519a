//! hemi: a headless, physically based path tracer.
//!
//! Data flow: a scene file is loaded by [`scene::load`] into a flat [`scene::Scene`],
//! [`bvh::Bvh::build`] builds a binned-SAH BVH over its triangles, and a backend
//! runs the estimator of [`cpu::kernel`] into an [`accum::Accumulator`], which
//! [`image_io`] writes out: [`cpu`], or [`vk`] with the same kernel in GLSL
//! (`shaders/`, ABI in [`gpu_abi`]) over the uploaded BVH or hardware
//! acceleration structures. [`render::render`] is the entry point for both.
//!
//! `unsafe` is denied everywhere except in [`vk`], the one module that talks to the driver.
#![deny(unsafe_code)]
// `!(x > 0.0)` is written on purpose throughout: unlike `x <= 0.0` it also rejects NaN.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod accum;
pub mod bench;
pub mod bvh;
pub mod cli_io;
pub mod cpu;
pub mod geometry;
pub mod gpu_abi;
pub mod image_io;
pub mod integrate;
pub mod lights;
pub mod limits;
pub mod pilot;
pub mod plot;
pub mod render;
pub mod sampling;
pub mod scene;
pub mod signals;
pub mod specialize;
pub mod stress;
pub mod vk;
