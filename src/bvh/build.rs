//! Binned-SAH BVH construction.
//!
//! [`build`] (reached through `Bvh::build` / `Bvh::build_with`) turns a
//! triangle list into the flat `nodes` / `tri_order` arrays described in
//! [`super::node`]:
//!
//! 1. One [`PrimRef`] (bounds + original id) per triangle; these are
//!    partitioned in place, so every subtree owns a contiguous slice and its
//!    leaves index a contiguous range of `tri_order`.
//! 2. At each node the triangle centroids are binned into `bins` buckets along
//!    each of the three axes of the centroid bounds; a sweep over the bucket
//!    boundaries evaluates the surface area heuristic
//!    `C_trav + C_isect·(A_L·N_L + A_R·N_R)/A` for every candidate plane.
//! 3. A leaf is made when the best split is no cheaper than the leaf cost
//!    `C_isect·N` and `N <= max_leaf`. Nodes with more triangles are always
//!    split; when no plane separates them (all centroids equal, non-finite
//!    coordinates) an object-median split along the widest centroid axis is
//!    used instead.
//! 4. Above `PAR_THRESHOLD` triangles the two halves are built with
//!    `rayon::join`. Every decision depends only on the input, never on
//!    scheduling, and each parallel subtree is built into its own vector and
//!    flattened afterwards in a fixed order, so the output is bit-identical for
//!    any thread count.
//!
//! Depth is bounded: once `depth + ceil(log2 N)` reaches [`DEPTH_LIMIT`], the
//! builder switches to median splits, which halve `N` per level. The
//! traversal stack (`traverse::STACK_SIZE`) can therefore never overflow.

use super::node::Node;
use crate::geometry::Aabb;
use glam::Vec3;

/// SAH cost of one traversal step (testing a node pair's boxes), relative to [`C_ISECT`].
///
/// The traversal tests both children of an interior node with the slab test
/// (two 3-wide box tests); the watertight triangle test is somewhat more
/// expensive than one of those, so `1 : 1` is close to the measured ratio of
/// an interior visit to a triangle test. `sah_cost` always uses these values.
pub const C_TRAV: f32 = 1.0;
/// SAH cost of one ray/triangle test.
pub const C_ISECT: f32 = 1.0;
/// Default largest leaf; leaves are sized by the SAH below this.
pub const MAX_LEAF_SIZE: u32 = 8;
/// Default number of centroid bins per axis.
pub const BINS: usize = 16;
/// Largest number of bins `BuildParams::bins` may ask for.
pub const MAX_BINS: usize = 64;
/// No leaf is deeper than this (root depth 0); see the module docs.
pub const DEPTH_LIMIT: u32 = 60;
/// Subtrees with at least this many triangles are split in parallel.
const PAR_THRESHOLD: usize = 4096;

/// Slot filler for a node written later.
const PLACEHOLDER: Node = Node {
    min: [0.0; 3],
    left_first: 0,
    max: [0.0; 3],
    count: 0,
};

/// Tunables of the builder. `Default` gives the values the renderer uses.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BuildParams {
    pub c_trav: f32,
    pub c_isect: f32,
    /// Leaves never hold more than this many triangles (clamped to `1..`).
    pub max_leaf: u32,
    /// Centroid bins per axis (clamped to `2..=MAX_BINS`).
    pub bins: usize,
}

impl Default for BuildParams {
    fn default() -> Self {
        BuildParams {
            c_trav: C_TRAV,
            c_isect: C_ISECT,
            max_leaf: MAX_LEAF_SIZE,
            bins: BINS,
        }
    }
}

/// A triangle during the build: its bounds and original index (28 bytes,
/// moved around by the in-place partition).
#[derive(Clone, Copy, Debug)]
struct PrimRef {
    min: Vec3,
    id: u32,
    max: Vec3,
}

impl PrimRef {
    /// Twice the centroid; the factor 2 cancels everywhere it is used.
    #[inline]
    fn c2(&self) -> Vec3 {
        self.min + self.max
    }
}

/// Output of the build: the flat arrays.
pub(crate) struct Built {
    pub nodes: Vec<Node>,
    pub tri_order: Vec<u32>,
}

/// A subtree produced by one (possibly parallel) task. `Seq` holds nodes with
/// subtree-local indices (its root at 0, then child pairs); `Par` keeps the two
/// halves of a parallel split apart until [`flatten`] lays them out.
enum Sub {
    Seq(Vec<Node>),
    Par {
        bounds: Aabb,
        left: Box<Sub>,
        right: Box<Sub>,
    },
}

/// Bounds of the primitives and of their (doubled) centroids.
#[derive(Clone, Copy, Debug)]
struct Bounds {
    geom: Aabb,
    cent: Aabb,
}

impl Bounds {
    const EMPTY: Bounds = Bounds {
        geom: Aabb::EMPTY,
        cent: Aabb::EMPTY,
    };

    #[inline]
    fn grow(&mut self, p: &PrimRef) {
        self.geom.min = self.geom.min.min(p.min);
        self.geom.max = self.geom.max.max(p.max);
        self.cent.grow(p.c2());
    }

    fn of(prims: &[PrimRef]) -> Bounds {
        let mut b = Bounds::EMPTY;
        for p in prims {
            b.grow(p);
        }
        b
    }
}

pub(crate) fn build(tris: &[[Vec3; 3]], params: &BuildParams) -> Built {
    assert!(
        tris.len() < (u32::MAX / 2) as usize,
        "BVH: too many triangles for u32 node indices"
    );
    let params = BuildParams {
        max_leaf: params.max_leaf.max(1),
        bins: params.bins.clamp(2, MAX_BINS),
        ..*params
    };
    if tris.is_empty() {
        return Built {
            nodes: Vec::new(),
            tri_order: Vec::new(),
        };
    }
    let mut prims: Vec<PrimRef> = tris
        .iter()
        .enumerate()
        .map(|(i, t)| PrimRef {
            min: t[0].min(t[1]).min(t[2]),
            id: i as u32,
            max: t[0].max(t[1]).max(t[2]),
        })
        .collect();
    let bounds = Bounds::of(&prims);
    let sub = build_par(&mut prims, 0, bounds, 0, &params);
    let mut nodes = Vec::with_capacity(2 * tris.len() - 1);
    nodes.push(PLACEHOLDER);
    flatten(sub, 0, &mut nodes);
    Built {
        nodes,
        tri_order: prims.iter().map(|p| p.id).collect(),
    }
}

/// Lays `sub` out with its root at `slot` and its other nodes appended to `out`.
fn flatten(sub: Sub, slot: usize, out: &mut Vec<Node>) {
    match sub {
        Sub::Seq(local) => {
            // Local index j >= 1 lands at base + j - 1.
            let base = out.len() as u32;
            let remap = |n: Node| {
                if n.is_leaf() {
                    n
                } else {
                    Node {
                        left_first: base + n.left_first - 1,
                        ..n
                    }
                }
            };
            out[slot] = remap(local[0]);
            out.extend(local[1..].iter().map(|&n| remap(n)));
        }
        Sub::Par {
            bounds,
            left,
            right,
        } => {
            let first = out.len();
            out.push(PLACEHOLDER);
            out.push(PLACEHOLDER);
            out[slot] = Node::interior(&bounds, first as u32);
            flatten(*left, first, out);
            flatten(*right, first + 1, out);
        }
    }
}

fn build_par(
    prims: &mut [PrimRef],
    first: u32,
    bounds: Bounds,
    depth: u32,
    params: &BuildParams,
) -> Sub {
    if prims.len() < PAR_THRESHOLD {
        let mut local = vec![PLACEHOLDER];
        build_seq(prims, first, bounds, depth, params, &mut local, 0);
        return Sub::Seq(local);
    }
    match split(prims, &bounds, depth, params) {
        None => Sub::Seq(vec![Node::leaf(&bounds.geom, first, prims.len() as u32)]),
        Some((mid, lb, rb)) => {
            let (l, r) = prims.split_at_mut(mid);
            let (left, right) = rayon::join(
                || build_par(l, first, lb, depth + 1, params),
                || build_par(r, first + mid as u32, rb, depth + 1, params),
            );
            Sub::Par {
                bounds: bounds.geom,
                left: Box::new(left),
                right: Box::new(right),
            }
        }
    }
}

/// Builds the subtree over `prims` with its root at `out[slot]`, reserving
/// each child pair before descending (depth-first layout, siblings adjacent).
fn build_seq(
    prims: &mut [PrimRef],
    first: u32,
    bounds: Bounds,
    depth: u32,
    params: &BuildParams,
    out: &mut Vec<Node>,
    slot: usize,
) {
    match split(prims, &bounds, depth, params) {
        None => out[slot] = Node::leaf(&bounds.geom, first, prims.len() as u32),
        Some((mid, lb, rb)) => {
            let child = out.len();
            out.push(PLACEHOLDER);
            out.push(PLACEHOLDER);
            out[slot] = Node::interior(&bounds.geom, child as u32);
            let (l, r) = prims.split_at_mut(mid);
            build_seq(l, first, lb, depth + 1, params, out, child);
            build_seq(r, first + mid as u32, rb, depth + 1, params, out, child + 1);
        }
    }
}

#[inline]
fn ceil_log2(n: usize) -> u32 {
    n.next_power_of_two().trailing_zeros()
}

#[derive(Clone, Copy)]
struct Bin {
    bounds: Aabb,
    count: u32,
}

/// Decides how to split `prims` and partitions them in place: `None` makes a
/// leaf; `Some((mid, left, right))` puts `prims[..mid]` left and the rest right.
fn split(
    prims: &mut [PrimRef],
    bounds: &Bounds,
    depth: u32,
    params: &BuildParams,
) -> Option<(usize, Bounds, Bounds)> {
    let n = prims.len();
    if n <= 1 {
        return None;
    }
    let forced_median = depth + ceil_log2(n) >= DEPTH_LIMIT;
    if !forced_median {
        if let Some((axis, k, cost)) = best_binned_split(prims, bounds, params) {
            // Both costs are scaled by the node's area A so that a zero-area
            // node compares as "no gain" instead of producing NaN.
            let leaf_cost = params.c_isect * n as f32 * bounds.geom.area();
            if cost < leaf_cost || n > params.max_leaf as usize {
                return Some(partition_binned(prims, bounds, axis, k, params.bins));
            }
            return None;
        }
    }
    if n <= params.max_leaf as usize {
        return None;
    }
    Some(median_split(prims, bounds))
}

#[inline]
fn bin_params(cent: &Aabb, bins: usize) -> (Vec3, Vec3) {
    let extent = cent.max - cent.min;
    // Slightly less than bins/extent, so the largest centroid lands in the last
    // bin rather than one past it; the index is clamped anyway.
    let scale = Vec3::splat(bins as f32 * (1.0 - 1e-6)) / extent;
    (cent.min, scale)
}

#[inline]
fn bin_index(c: f32, min: f32, scale: f32, bins: usize) -> usize {
    // `as usize` saturates and maps NaN to 0, so non-finite input stays in range.
    (((c - min) * scale) as usize).min(bins - 1)
}

/// Best binned SAH plane over all three axes: `(axis, first right bin, cost·A)`.
/// Ties go to the lower axis and plane, keeping the result deterministic.
fn best_binned_split(
    prims: &[PrimRef],
    bounds: &Bounds,
    params: &BuildParams,
) -> Option<(usize, usize, f32)> {
    let nb = params.bins;
    let (cmin, scale) = bin_params(&bounds.cent, nb);
    let extent = bounds.cent.max - bounds.cent.min;
    let empty = Bin {
        bounds: Aabb::EMPTY,
        count: 0,
    };
    let mut bins = [[empty; MAX_BINS]; 3];
    for p in prims {
        let c = p.c2();
        for a in 0..3 {
            let b = &mut bins[a][bin_index(c[a], cmin[a], scale[a], nb)];
            b.bounds.min = b.bounds.min.min(p.min);
            b.bounds.max = b.bounds.max.max(p.max);
            b.count += 1;
        }
    }
    let mut best: Option<(usize, usize, f32)> = None;
    for (a, bins) in bins.iter().enumerate() {
        // Skips zero, NaN and infinite extents (no plane can separate those centroids).
        if !(extent[a].is_finite() && extent[a] > 0.0) {
            continue;
        }
        let bins = &bins[..nb];
        // right_cost[k] = A(bins k..) · N(bins k..)
        let mut right_cost = [0.0f32; MAX_BINS];
        let mut acc = Aabb::EMPTY;
        let mut cnt = 0u32;
        for k in (1..nb).rev() {
            acc = acc.union(&bins[k].bounds);
            cnt += bins[k].count;
            right_cost[k] = acc.area() * cnt as f32;
        }
        let mut acc = Aabb::EMPTY;
        let mut cnt = 0u32;
        let total = prims.len() as u32;
        for k in 1..nb {
            acc = acc.union(&bins[k - 1].bounds);
            cnt += bins[k - 1].count;
            if cnt == 0 || cnt == total {
                continue;
            }
            let cost = params.c_trav * bounds.geom.area()
                + params.c_isect * (acc.area() * cnt as f32 + right_cost[k]);
            if best.map_or(true, |(_, _, c)| cost < c) {
                best = Some((a, k, cost));
            }
        }
    }
    best
}

/// In-place partition: bins `< k` on `axis` go left. Computes both sides' bounds on the way.
fn partition_binned(
    prims: &mut [PrimRef],
    bounds: &Bounds,
    axis: usize,
    k: usize,
    nb: usize,
) -> (usize, Bounds, Bounds) {
    let (cmin, scale) = bin_params(&bounds.cent, nb);
    let (cmin, scale) = (cmin[axis], scale[axis]);
    let mut lb = Bounds::EMPTY;
    let mut rb = Bounds::EMPTY;
    let mut i = 0;
    let mut j = prims.len();
    while i < j {
        let p = prims[i];
        if bin_index(p.c2()[axis], cmin, scale, nb) < k {
            lb.grow(&p);
            i += 1;
        } else {
            rb.grow(&p);
            j -= 1;
            prims.swap(i, j);
        }
    }
    debug_assert!(i > 0 && i < prims.len());
    (i, lb, rb)
}

/// Object-median split along the widest centroid axis (always makes progress).
fn median_split(prims: &mut [PrimRef], bounds: &Bounds) -> (usize, Bounds, Bounds) {
    let ext = bounds.cent.diagonal();
    let axis = if ext.x >= ext.y && ext.x >= ext.z {
        0
    } else if ext.y >= ext.z {
        1
    } else {
        2
    };
    let mid = prims.len() / 2;
    // Ties broken by id, so the order (and thus the output) is fully determined.
    prims.select_nth_unstable_by(mid, |a, b| {
        a.c2()[axis].total_cmp(&b.c2()[axis]).then(a.id.cmp(&b.id))
    });
    let (l, r) = prims.split_at(mid);
    (mid, Bounds::of(l), Bounds::of(r))
}
