//! CPU traversal: closest hit ([`Bvh::intersect`]) and any hit ([`Bvh::occluded`],
//! [`Bvh::occluder`]).
//!
//! Both walk the flat node array with a fixed-size stack (no allocation per
//! ray). At an interior node both child boxes are slab-tested; the nearer
//! child (by entry distance) is visited next and the farther one pushed
//! together with its entry distance, so that a pushed subtree is dropped on
//! pop when a closer hit has been found meanwhile (see [`CULL_MARGIN`] for
//! why the comparison has a few ulps of slack). Leaves read their
//! triangles from `Bvh::tris`, which holds the vertices in `tri_order`
//! order, so a leaf is one contiguous run of memory.
//!
//! Box and triangle tests are the shared robust ones of
//! [`crate::geometry::intersect`] (conservative slab, watertight triangle), so a
//! ray never slips through a shared edge or between a box and its contents.

use super::build::DEPTH_LIMIT;
use super::node::Node;
use super::Bvh;
use crate::geometry::{intersect_triangle, Ray, RayPrecomp};

/// Traversal stack entries. Each level pushes at most one node and leaves are
/// at most `DEPTH_LIMIT` deep, so this never overflows.
pub const STACK_SIZE: usize = 64;
const _: () = assert!(DEPTH_LIMIT as usize <= STACK_SIZE);

/// A closest hit.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hit {
    pub t: f32,
    /// Index of the triangle in the slice given to `Bvh::build`.
    pub tri: u32,
    /// Barycentrics of vertices 1 and 2 (vertex 0 gets `1 − b1 − b2`).
    pub b1: f32,
    pub b2: f32,
}

/// Boxes are culled against `closest · CULL_MARGIN`, not `closest` itself.
///
/// The slab test is conservative on the far side only; its entry distance and
/// the watertight triangle `t` are rounded independently, so a triangle lying
/// on its box's entry face (a vertex or edge shared with the current closest
/// hit, an axis-aligned quad on a box face) can have a computed `t` a few ulps
/// *below* the computed box entry. Culling at exactly `closest` would then miss
/// the truly closest triangle; 32 ulps of slack costs nothing measurable and
/// keeps the result identical to testing every triangle. Triangles themselves
/// are still tested against the exact `closest`.
const CULL_MARGIN: f32 = 1.0 + 32.0 * f32::EPSILON;

/// Entry distance of `node`'s box if the ray enters it no later than `cull`, else `+∞`.
#[inline(always)]
fn entry(pre: &RayPrecomp, node: &Node, cull: f32) -> f32 {
    pre.slab(
        glam::Vec3A::from_array(node.min),
        glam::Vec3A::from_array(node.max),
        cull,
    )
    .unwrap_or(f32::INFINITY)
}

impl Bvh {
    /// Closest hit with `0 < t < ray.t_max`, or `None`.
    pub fn intersect(&self, ray: &Ray) -> Option<Hit> {
        let nodes = self.nodes.as_slice();
        let root = nodes.first()?;
        let pre = RayPrecomp::new(ray);
        let mut closest = ray.t_max;
        let mut cull = closest * CULL_MARGIN;
        if entry(&pre, root, cull) == f32::INFINITY {
            return None;
        }
        // (position in tri_order, b1, b2) of the best hit so far.
        let mut best: Option<(usize, f32, f32)> = None;
        let mut stack = [(0u32, 0.0f32); STACK_SIZE];
        let mut sp = 0usize;
        let mut node = root;
        'walk: loop {
            if node.is_leaf() {
                let first = node.left_first as usize;
                let end = first + node.count as usize;
                for (i, v) in self.tris[first..end].iter().enumerate() {
                    if let Some(h) = intersect_triangle(&pre, v[0], v[1], v[2], closest) {
                        closest = h.t;
                        cull = closest * CULL_MARGIN;
                        best = Some((first + i, h.b1, h.b2));
                    }
                }
            } else {
                let c = node.left_first as usize;
                let (a, b) = (&nodes[c], &nodes[c + 1]);
                let ta = entry(&pre, a, cull);
                let tb = entry(&pre, b, cull);
                let (near, far, tnear, tfar) = if ta <= tb {
                    (c, c + 1, ta, tb)
                } else {
                    (c + 1, c, tb, ta)
                };
                if tnear < f32::INFINITY {
                    if tfar < f32::INFINITY {
                        stack[sp] = (far as u32, tfar);
                        sp += 1;
                    }
                    node = &nodes[near];
                    continue 'walk;
                }
            }
            // Pop the next subtree that can still hold a closer hit.
            loop {
                if sp == 0 {
                    break 'walk;
                }
                sp -= 1;
                let (n, t) = stack[sp];
                if t <= cull {
                    node = &nodes[n as usize];
                    continue 'walk;
                }
            }
        }
        best.map(|(i, b1, b2)| Hit {
            t: closest,
            tri: self.tri_order[i],
            b1,
            b2,
        })
    }

    /// Whether anything is hit with `0 < t < ray.t_max` (stops at the first hit).
    #[inline]
    pub fn occluded(&self, ray: &Ray) -> bool {
        self.occluder(ray).is_some()
    }

    /// The first triangle found with a hit at `0 < t < ray.t_max` (not
    /// necessarily the closest), or `None`: [`Bvh::occluded`] that also says
    /// what blocked the ray, for counting self-hits.
    pub fn occluder(&self, ray: &Ray) -> Option<u32> {
        let nodes = self.nodes.as_slice();
        let root = nodes.first()?;
        let pre = RayPrecomp::new(ray);
        let t_max = ray.t_max;
        let cull = t_max * CULL_MARGIN;
        if entry(&pre, root, cull) == f32::INFINITY {
            return None;
        }
        let mut stack = [0u32; STACK_SIZE];
        let mut sp = 0usize;
        let mut node = root;
        loop {
            if node.is_leaf() {
                let first = node.left_first as usize;
                let end = first + node.count as usize;
                if let Some(i) = self.tris[first..end]
                    .iter()
                    .position(|v| intersect_triangle(&pre, v[0], v[1], v[2], t_max).is_some())
                {
                    return Some(self.tri_order[first + i]);
                }
            } else {
                let c = node.left_first as usize;
                let (a, b) = (&nodes[c], &nodes[c + 1]);
                let ta = entry(&pre, a, cull);
                let tb = entry(&pre, b, cull);
                // Nearer first still pays off for any-hit: it tends to find the
                // occluder sooner, e.g. for shadow rays leaving a surface.
                let (near, far, tfar) = if ta <= tb {
                    (c, c + 1, tb)
                } else {
                    (c + 1, c, ta)
                };
                if ta.min(tb) < f32::INFINITY {
                    if tfar < f32::INFINITY {
                        stack[sp] = far as u32;
                        sp += 1;
                    }
                    node = &nodes[near];
                    continue;
                }
            }
            if sp == 0 {
                return None;
            }
            sp -= 1;
            node = &nodes[stack[sp] as usize];
        }
    }
}
