//! The flat BVH node shared by the CPU traversal and the GPU storage buffer.
//!
//! A [`Node`] is 32 bytes, `#[repr(C)]` and [`bytemuck::Pod`], so `Bvh::nodes`
//! can be uploaded with `bytemuck::cast_slice` and read in GLSL as
//! `struct Node { vec3 min; uint left_first; vec3 max; uint count; }` (std430
//! packs a `vec3` followed by a `uint` into one 16-byte slot, so the layouts agree).
//!
//! * `count == 0`: interior node; its children are `left_first` and
//!   `left_first + 1` (siblings are always adjacent, so one index suffices and
//!   both child boxes sit in one 64-byte cache line when the pair is aligned).
//! * `count > 0`: leaf over `tri_order[left_first .. left_first + count]`.
//!
//! Node 0 is the root.

use crate::geometry::Aabb;
use glam::Vec3;

#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct Node {
    pub min: [f32; 3],
    /// First child (interior) or first entry of `tri_order` (leaf).
    pub left_first: u32,
    pub max: [f32; 3],
    /// Number of triangles; 0 marks an interior node.
    pub count: u32,
}

// The GPU side relies on this exact layout.
const _: () = assert!(std::mem::size_of::<Node>() == 32);
const _: () = assert!(std::mem::offset_of!(Node, min) == 0);
const _: () = assert!(std::mem::offset_of!(Node, left_first) == 12);
const _: () = assert!(std::mem::offset_of!(Node, max) == 16);
const _: () = assert!(std::mem::offset_of!(Node, count) == 28);

impl Node {
    #[inline]
    pub fn interior(bounds: &Aabb, first_child: u32) -> Node {
        Node {
            min: bounds.min.to_array(),
            left_first: first_child,
            max: bounds.max.to_array(),
            count: 0,
        }
    }

    #[inline]
    pub fn leaf(bounds: &Aabb, first: u32, count: u32) -> Node {
        debug_assert!(count > 0);
        Node {
            min: bounds.min.to_array(),
            left_first: first,
            max: bounds.max.to_array(),
            count,
        }
    }

    #[inline]
    pub fn is_leaf(&self) -> bool {
        self.count > 0
    }

    #[inline]
    pub fn min(&self) -> Vec3 {
        Vec3::from_array(self.min)
    }

    #[inline]
    pub fn max(&self) -> Vec3 {
        Vec3::from_array(self.max)
    }

    #[inline]
    pub fn bounds(&self) -> Aabb {
        Aabb {
            min: self.min(),
            max: self.max(),
        }
    }
}
