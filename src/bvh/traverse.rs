//! CPU traversal: closest hit ([`Bvh::intersect`]) and any hit ([`Bvh::occluded`],
//! [`Bvh::occluder`]) over the 8-wide tree ([`super::wide`]), and the same
//! over the full binary tree ([`Bvh::intersect_binary`], [`Bvh::occluder_binary`]
//! on [`Bvh::binary`]), the simple twin the wide walk is tested against and the one
//! `shaders/trace_bvh.glsl` mirrors. For a tiny scene `intersect` and
//! `occluder` test its boxed groups of eight triangles instead
//! ([`super::flat`], where the build has 256-bit vectors); `intersect_wide`
//! and `occluder_wide` always walk.
//!
//! Both walks keep a fixed-size stack (no allocation per ray). At an interior
//! node every child box is slab-tested; the nearest child hit (by entry
//! distance) is visited next and the others are pushed, farthest first,
//! together with their entry distances, so that a pushed subtree is dropped
//! on pop when a closer hit has been found meanwhile (see `CULL_MARGIN` for
//! why the comparison has a few ulps of slack). Shadow rays take the same
//! order: the nearest child tends to hold the occluder of a ray leaving a
//! surface. Binary leaves read their triangles from `Binary::tris`, which
//! holds the vertices in its `tri_order` order, so a leaf is one contiguous
//! run of memory; wide leaves read the groups.
//!
//! Box and triangle tests are the shared robust ones of
//! [`crate::geometry::intersect`] (conservative slab, watertight triangle), so a
//! ray never slips through a shared edge or between a box and its contents.
//! The closest hit is the least `t` over all triangles, whichever walk finds
//! it; only among triangles at exactly the same `t` (a ray through a shared
//! edge) can the two walks return different ones.

use super::build::DEPTH_LIMIT;
use super::flat::Flat;
use super::node::Node;
use super::wide::{Tri8, GROUP, WIDTH};
use super::Bvh;
use crate::geometry::{intersect_triangle, Ray, RayPrecomp};
use glam::Vec3;
use std::ops::ControlFlow;

/// Binary traversal stack entries. Each level pushes at most one node and
/// leaves are at most `DEPTH_LIMIT` deep, so this never overflows.
pub const STACK_SIZE: usize = 64;
const _: () = assert!(DEPTH_LIMIT as usize <= STACK_SIZE);

/// Wide traversal stack entries: at most `WIDTH − 1` per level, and the wide
/// tree is no deeper than the binary one.
const WIDE_STACK_SIZE: usize = (WIDTH - 1) * DEPTH_LIMIT as usize;

const NO_ITEM: Item = Item {
    child: 0,
    count: 0,
    t: 0.0,
};

thread_local! {
    /// The wide walk's stack, one per thread: as a local array it would be
    /// zeroed on every call (4.9 KiB; the 4-wide tree's 2 KiB cost 6 % of
    /// the Cornell box's render time when that box still took the walk).
    static WIDE_STACK: std::cell::RefCell<[Item; WIDE_STACK_SIZE]> =
        const { std::cell::RefCell::new([NO_ITEM; WIDE_STACK_SIZE]) };
}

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
pub(super) const CULL_MARGIN: f32 = 1.0 + 32.0 * f32::EPSILON;

/// A subtree still to visit: a wide node (`count == 0`) or a leaf's range.
#[derive(Clone, Copy)]
struct Item {
    child: u32,
    count: u32,
    /// Entry distance of its box.
    t: f32,
}

/// What a leaf visit tells the walk: go on with this (possibly smaller)
/// `t_max`, or stop (an any-hit query found its hit).
type LeafFlow = ControlFlow<(), f32>;

/// The best hit of a closest-hit walk: `(position in tri_order, b1, b2)`, `t_max`.
struct Closest {
    best: Option<(usize, f32, f32)>,
    t: f32,
}

impl Closest {
    fn new(t_max: f32) -> Closest {
        Closest {
            best: None,
            t: t_max,
        }
    }

    /// Tests the binary leaf `tris[first..first + count]` against the closest `t` so far.
    #[inline(always)]
    fn leaf(
        &mut self,
        tris: &[[Vec3; 3]],
        pre: &RayPrecomp,
        first: usize,
        count: usize,
    ) -> LeafFlow {
        for (i, v) in tris[first..first + count].iter().enumerate() {
            if let Some(h) = intersect_triangle(pre, v[0], v[1], v[2], self.t) {
                self.t = h.t;
                self.best = Some((first + i, h.b1, h.b2));
            }
        }
        ControlFlow::Continue(self.t)
    }

    /// Tests the wide leaf of `count` triangles in the groups from `wide.tris[group]`.
    #[inline(always)]
    fn leaf_wide(&mut self, bvh: &Bvh, pre: &RayPrecomp, group: usize, count: usize) -> LeafFlow {
        for g in groups(bvh, group, count) {
            if let Some((pos, t, b1, b2)) = g.closest(pre, self.t) {
                self.t = t;
                self.best = Some((pos, b1, b2));
            }
        }
        ControlFlow::Continue(self.t)
    }

    /// The hit, its position mapped to a triangle by `tri_order`.
    fn hit(self, tri_order: &[u32]) -> Option<Hit> {
        self.best.map(|(i, b1, b2)| Hit {
            t: self.t,
            tri: tri_order[i],
            b1,
            b2,
        })
    }
}

/// The groups of a wide leaf of `count` triangles starting at `wide.tris[group]`.
#[inline(always)]
fn groups(bvh: &Bvh, group: usize, count: usize) -> &[Tri8] {
    &bvh.wide.tris[group..group + count.div_ceil(GROUP as usize)]
}

/// The result of an any-hit walk: the position in `tri_order` of the first
/// triangle found with `0 < t < t_max`.
struct AnyHit {
    found: Option<usize>,
    t_max: f32,
}

impl AnyHit {
    fn new(t_max: f32) -> AnyHit {
        AnyHit { found: None, t_max }
    }

    /// The flow after a leaf: stop once something is found.
    fn flow(&self) -> LeafFlow {
        match self.found {
            Some(_) => ControlFlow::Break(()),
            None => ControlFlow::Continue(self.t_max),
        }
    }

    /// Tests the binary leaf `tris[first..first + count]`.
    #[inline(always)]
    fn leaf(
        &mut self,
        tris: &[[Vec3; 3]],
        pre: &RayPrecomp,
        first: usize,
        count: usize,
    ) -> LeafFlow {
        self.found = tris[first..first + count]
            .iter()
            .position(|v| intersect_triangle(pre, v[0], v[1], v[2], self.t_max).is_some())
            .map(|i| first + i);
        self.flow()
    }

    /// Tests the wide leaf of `count` triangles in the groups from
    /// `wide.tris[group]` (the lowest lane of the first group hit).
    #[inline(always)]
    fn leaf_wide(&mut self, bvh: &Bvh, pre: &RayPrecomp, group: usize, count: usize) -> LeafFlow {
        self.found = groups(bvh, group, count)
            .iter()
            .find_map(|g| g.any(pre, self.t_max));
        self.flow()
    }

    /// The triangle found, its position mapped by `tri_order`.
    fn hit(self, tri_order: &[u32]) -> Option<u32> {
        self.found.map(|i| tri_order[i])
    }
}

impl Bvh {
    /// Closest hit with `0 < t < ray.t_max`, or `None`: the boxed groups
    /// tested if the BVH has a [`Flat`] copy for closest hits
    /// ([`Bvh::flat_closest`]), else the wide walk.
    #[inline]
    pub fn intersect(&self, ray: &Ray) -> Option<Hit> {
        match &self.flat {
            Some(flat) if self.flat_closest => self.intersect_flat(flat, ray),
            _ => self.intersect_wide(ray),
        }
    }

    /// [`Bvh::intersect`] by the wide walk, whatever the scene's size.
    #[inline]
    pub fn intersect_wide(&self, ray: &Ray) -> Option<Hit> {
        let pre = RayPrecomp::new(ray);
        let mut c = Closest::new(ray.t_max);
        self.walk_wide(&pre, ray.t_max, |g, n| c.leaf_wide(self, &pre, g, n));
        c.hit(&self.tri_order)
    }

    /// Whether anything is hit with `0 < t < ray.t_max` (stops at the first hit).
    #[inline]
    pub fn occluded(&self, ray: &Ray) -> bool {
        self.occluder(ray).is_some()
    }

    /// The first triangle found with a hit at `0 < t < ray.t_max` (not
    /// necessarily the closest), or `None`: [`Bvh::occluded`] that also says
    /// what blocked the ray, for counting self-hits.
    #[inline]
    pub fn occluder(&self, ray: &Ray) -> Option<u32> {
        match &self.flat {
            Some(flat) => self.occluder_flat(flat, ray),
            None => self.occluder_wide(ray),
        }
    }

    /// [`Bvh::occluder`] by the wide walk, whatever the scene's size.
    #[inline]
    pub fn occluder_wide(&self, ray: &Ray) -> Option<u32> {
        let pre = RayPrecomp::new(ray);
        let mut a = AnyHit::new(ray.t_max);
        self.walk_wide(&pre, ray.t_max, |g, n| a.leaf_wide(self, &pre, g, n));
        a.hit(&self.tri_order)
    }

    /// [`Bvh::intersect`] over `flat`'s groups (a `Flat` of this BVH's `tri_order`).
    #[inline]
    pub fn intersect_flat(&self, flat: &Flat, ray: &Ray) -> Option<Hit> {
        let pre = RayPrecomp::new(ray);
        flat.closest(&pre, ray.t_max).map(|(pos, t, b1, b2)| Hit {
            t,
            tri: self.tri_order[pos],
            b1,
            b2,
        })
    }

    /// [`Bvh::occluder`] over `flat`'s groups.
    #[inline]
    pub fn occluder_flat(&self, flat: &Flat, ray: &Ray) -> Option<u32> {
        let pre = RayPrecomp::new(ray);
        flat.any(&pre, ray.t_max).map(|pos| self.tri_order[pos])
    }

    /// [`Bvh::intersect`] on the full binary tree ([`Bvh::binary`]), as the GPU traverses it.
    pub fn intersect_binary(&self, ray: &Ray) -> Option<Hit> {
        let b = self.binary();
        let pre = RayPrecomp::new(ray);
        let mut c = Closest::new(ray.t_max);
        walk2(&b.nodes, &pre, ray.t_max, |f, n| {
            c.leaf(&b.tris, &pre, f, n)
        });
        c.hit(&b.tri_order)
    }

    /// [`Bvh::occluder`] on the full binary tree ([`Bvh::binary`]), as the GPU traverses it.
    pub fn occluder_binary(&self, ray: &Ray) -> Option<u32> {
        let b = self.binary();
        let pre = RayPrecomp::new(ray);
        let mut a = AnyHit::new(ray.t_max);
        walk2(&b.nodes, &pre, ray.t_max, |f, n| {
            a.leaf(&b.tris, &pre, f, n)
        });
        a.hit(&b.tri_order)
    }

    /// Walks the wide tree nearest child first, calling `leaf(group, count)`
    /// for every leaf the ray enters before the `t_max` it last returned.
    #[inline(always)]
    fn walk_wide(
        &self,
        pre: &RayPrecomp,
        t_max: f32,
        mut leaf: impl FnMut(usize, usize) -> LeafFlow,
    ) {
        let nodes = self.wide.nodes.as_slice();
        if nodes.is_empty() {
            return;
        }
        let mut cull = t_max * CULL_MARGIN;
        WIDE_STACK.with_borrow_mut(|stack| {
            let mut sp = 0usize;
            let mut item = Item {
                child: 0,
                count: 0,
                t: 0.0,
            };
            'walk: loop {
                if item.count == 0 {
                    let node = &nodes[item.child as usize];
                    let (enter, hit) = pre.slab_lanes(&node.lo, &node.hi, cull);
                    let mut mask = super::flat::bit_mask(hit);
                    if mask != 0 {
                        // The lanes hit, sorted by entry (stable: lane order on ties).
                        let mut order = [0usize; WIDTH];
                        let mut n = 0;
                        while mask != 0 {
                            let lane = mask.trailing_zeros() as usize;
                            mask &= mask - 1;
                            let mut k = n;
                            while k > 0 && enter[order[k - 1]] > enter[lane] {
                                order[k] = order[k - 1];
                                k -= 1;
                            }
                            order[k] = lane;
                            n += 1;
                        }
                        for &lane in order[1..n].iter().rev() {
                            stack[sp] = Item {
                                child: node.child[lane],
                                count: node.count[lane],
                                t: enter[lane],
                            };
                            sp += 1;
                        }
                        let lane = order[0];
                        item = Item {
                            child: node.child[lane],
                            count: node.count[lane],
                            t: enter[lane],
                        };
                        continue 'walk;
                    }
                } else {
                    match leaf(item.child as usize, item.count as usize) {
                        ControlFlow::Break(()) => return,
                        ControlFlow::Continue(t) => cull = t * CULL_MARGIN,
                    }
                }
                // Pop the next subtree that can still hold a closer hit.
                loop {
                    if sp == 0 {
                        break 'walk;
                    }
                    sp -= 1;
                    item = stack[sp];
                    if item.t <= cull {
                        continue 'walk;
                    }
                }
            }
        })
    }
}

/// [`Bvh::walk_wide`] on the binary tree `nodes`.
fn walk2(
    nodes: &[Node],
    pre: &RayPrecomp,
    t_max: f32,
    mut leaf: impl FnMut(usize, usize) -> LeafFlow,
) {
    let Some(root) = nodes.first() else {
        return;
    };
    let mut cull = t_max * CULL_MARGIN;
    if entry(pre, root, cull) == f32::INFINITY {
        return;
    }
    let mut stack = [(0u32, 0.0f32); STACK_SIZE];
    let mut sp = 0usize;
    let mut node = root;
    'walk: loop {
        if node.is_leaf() {
            match leaf(node.left_first as usize, node.count as usize) {
                ControlFlow::Break(()) => return,
                ControlFlow::Continue(t) => cull = t * CULL_MARGIN,
            }
        } else {
            let c = node.left_first as usize;
            let (a, b) = (&nodes[c], &nodes[c + 1]);
            let ta = entry(pre, a, cull);
            let tb = entry(pre, b, cull);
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
}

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
