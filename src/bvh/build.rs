//! Binned-SAH BVH construction.
//!
//! `build` (reached through `Bvh::build` / `Bvh::build_with`) turns a
//! triangle list into the flat `nodes` / `tri_order` arrays described in
//! [`super::node`]:
//!
//! 1. One `PrimRef` (bounds) and one id per triangle; these are partitioned
//!    in place, so every subtree owns a contiguous slice and its leaves index
//!    a contiguous range of `tri_order` (the ids, in their final order).
//! 2. At a node of more than [`SMALL`] triangles the centroids are binned into
//!    `bins` buckets along each of the three axes of the centroid bounds; a
//!    sweep over the bucket boundaries (suffix areas first, then prefix)
//!    evaluates the surface area heuristic
//!    `C_trav + C_isect·(A_L·N_L + A_R·N_R)/A` for every candidate plane. At a
//!    node of at most `SMALL` triangles, where the per-node cost of binning
//!    (clearing and sweeping 3 × `bins` buckets) outweighs the triangles
//!    themselves, the same sweep runs over the centroids sorted along each
//!    axis instead: every object split, the exact SAH optimum, for less work.
//!    Such a subtree is sorted once, at its root (`build_small`); its
//!    nodes split those orders stably instead of sorting again. Large nodes
//!    bin into two sets of bins (even and odd primitives), so that runs of
//!    neighbouring triangles in one bin do not serialise on its updates.
//! 3. A leaf is made when the best split is no cheaper than the leaf cost
//!    `C_isect·N` and `N <= max_leaf`, and always at `N <= group` (8 by
//!    default, [`BuildParams::group`]). Nodes with more than `max_leaf`
//!    triangles are always split; when no plane separates them (all
//!    centroids equal, non-finite coordinates) an object-median split along
//!    the widest centroid axis is used instead. Stopping at `group` is what
//!    the CPU needs: its wide tree takes a subtree of at most eight
//!    triangles as one leaf lane, tested as one 8-lane group whatever its
//!    shape, so the levels below were built for nothing (two thirds of the
//!    nodes; MetalRough's build 0.34 → 0.28 s per million triangles,
//!    BENCHMARKS.md "Since e397026"). `refine` builds those levels
//!    afterwards, for the GPU's binary walk, into exactly the full tree.
//! 4. Parallelism: above `PAR_THRESHOLD` triangles the two halves are built
//!    with `rayon::join`; above `PAR_NODE` the node's own binning is a
//!    parallel fold of per-chunk bins, so the top levels, which every
//!    triangle passes through, use every core too. Every decision depends
//!    only on the input, never on scheduling: min/max and counts merge
//!    exactly in any order, and each parallel subtree is built into its own
//!    vector and laid out afterwards in a fixed order, so the output is
//!    bit-identical for any thread count. (A parallel partition was tried:
//!    it saves a few ms at the root of a million triangles and costs a
//!    scratch copy whose page faults cost more.)
//!
//! Depth is bounded: once `depth + ceil(log2 N)` reaches [`DEPTH_LIMIT`], the
//! builder switches to median splits, which halve `N` per level. The
//! traversal stack (`traverse::STACK_SIZE`) can therefore never overflow.

use super::node::Node;
use crate::geometry::Aabb;
use glam::{Vec3, Vec3A, Vec3Swizzles};
use rayon::prelude::*;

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
/// Nodes of at most this many triangles get the exact (sorted) SAH sweep.
pub const SMALL: usize = 16;
/// Subtrees with at least this many triangles are split in parallel.
const PAR_THRESHOLD: usize = 4096;
/// Nodes with at least this many triangles bin in parallel.
const PAR_NODE: usize = 1 << 16;
/// Triangles per task of the parallel binning.
const CHUNK: usize = 1 << 14;
/// Nodes with at least this many triangles bin into two sets of bins
/// ([`Bins::of`]); below it clearing the second set costs more than it saves.
const TWO_SETS: usize = 128;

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
    /// Subtrees of at most this many triangles end as one leaf, with no SAH
    /// decision below them (clamped to `1..=min(max_leaf, SMALL)`; 1 builds
    /// the full tree). The default, [`super::wide::GROUP`], stops where the
    /// CPU's wide tree stops reading: it tests such a subtree as one
    /// 8-lane group whatever its shape. `refine` (through
    /// [`super::Bvh::binary`]) splits those leaves afterwards, into exactly
    /// the tree `group: 1` builds.
    pub group: u32,
}

impl Default for BuildParams {
    fn default() -> Self {
        BuildParams {
            c_trav: C_TRAV,
            c_isect: C_ISECT,
            max_leaf: MAX_LEAF_SIZE,
            bins: BINS,
            group: super::wide::GROUP,
        }
    }
}

/// An axis-aligned box in SIMD registers (the builder's [`Aabb`]).
#[derive(Clone, Copy, Debug)]
struct Box3 {
    lo: Vec3A,
    hi: Vec3A,
}

impl Box3 {
    const EMPTY: Box3 = Box3 {
        lo: Vec3A::INFINITY,
        hi: Vec3A::NEG_INFINITY,
    };

    #[inline(always)]
    fn grow(&mut self, b: &Box3) {
        self.lo = self.lo.min(b.lo);
        self.hi = self.hi.max(b.hi);
    }

    #[inline(always)]
    fn grow_point(&mut self, p: Vec3A) {
        self.lo = self.lo.min(p);
        self.hi = self.hi.max(p);
    }

    /// [`Aabb::area`] on the SIMD lanes: the same emptiness test and the same
    /// products summed in the same order, so the same bits, without moving
    /// the box out of its registers first.
    #[inline(always)]
    fn area(&self) -> f32 {
        if self.lo.cmpgt(self.hi).any() {
            return 0.0;
        }
        let d = self.hi - self.lo;
        let p = d * d.yzx();
        2.0 * (p.x + p.y + p.z)
    }

    #[inline(always)]
    fn aabb(&self) -> Aabb {
        Aabb {
            min: self.lo.into(),
            max: self.hi.into(),
        }
    }
}

/// A triangle's bounds during the build (32 bytes, moved by the partition
/// together with its id in a parallel array).
type PrimRef = Box3;

/// Twice the centroid; the factor 2 cancels everywhere it is used.
#[inline(always)]
fn c2(p: &PrimRef) -> Vec3A {
    p.lo + p.hi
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
    geom: Box3,
    cent: Box3,
}

impl Bounds {
    const EMPTY: Bounds = Bounds {
        geom: Box3::EMPTY,
        cent: Box3::EMPTY,
    };

    #[inline(always)]
    fn grow(&mut self, p: &PrimRef) {
        self.geom.grow(p);
        self.cent.grow_point(c2(p));
    }

    fn merge(mut self, o: Bounds) -> Bounds {
        self.geom.grow(&o.geom);
        self.cent.grow(&o.cent);
        self
    }

    fn of(prims: &[PrimRef]) -> Bounds {
        let mut b = Bounds::EMPTY;
        for p in prims {
            b.grow(p);
        }
        b
    }

    fn of_par(prims: &[PrimRef]) -> Bounds {
        if prims.len() < PAR_NODE {
            return Bounds::of(prims);
        }
        prims
            .par_chunks(CHUNK)
            .map(Bounds::of)
            .reduce(|| Bounds::EMPTY, Bounds::merge)
    }
}

/// A slice of the build's two parallel arrays, bounds and ids, split in step.
struct Part<'a> {
    prims: &'a mut [PrimRef],
    ids: &'a mut [u32],
}

impl<'a> Part<'a> {
    fn len(&self) -> usize {
        self.prims.len()
    }

    fn split_at(self, mid: usize) -> (Part<'a>, Part<'a>) {
        let (pl, pr) = self.prims.split_at_mut(mid);
        let (il, ir) = self.ids.split_at_mut(mid);
        (Part { prims: pl, ids: il }, Part { prims: pr, ids: ir })
    }
}

/// The tree over `n` triangles, triangle `i` having the corners `corners(i)`.
pub(crate) fn build(
    n: usize,
    corners: &(impl Fn(usize) -> [Vec3; 3] + Sync),
    params: &BuildParams,
) -> Built {
    assert!(
        n < (u32::MAX / 2) as usize,
        "BVH: too many triangles for u32 node indices"
    );
    let params = params.clamped();
    if n == 0 {
        return Built {
            nodes: Vec::new(),
            tri_order: Vec::new(),
        };
    }
    let mut prims: Vec<PrimRef> = super::par_map_range(n, |i| prim_ref(corners(i)));
    let mut ids: Vec<u32> = super::par_map_range(n, |i| i as u32);
    let bounds = Bounds::of_par(&prims);
    let part = Part {
        prims: &mut prims,
        ids: &mut ids,
    };
    let sub = build_par(part, 0, bounds, 0, &params);
    Built {
        nodes: flatten(sub),
        tri_order: ids,
    }
}

impl BuildParams {
    /// The values [`build`] and [`refine`] use.
    fn clamped(&self) -> BuildParams {
        let max_leaf = self.max_leaf.max(1);
        BuildParams {
            max_leaf,
            bins: self.bins.clamp(2, MAX_BINS),
            group: self.group.clamp(1, max_leaf.min(SMALL as u32)),
            ..*self
        }
    }
}

#[inline(always)]
fn prim_ref(corners: [Vec3; 3]) -> PrimRef {
    let [a, b, c] = corners.map(Vec3A::from);
    Box3 {
        lo: a.min(b).min(c),
        hi: a.max(b).max(c),
    }
}

/// The full tree of `nodes` over `tri_order`, a tree [`build`] made with
/// `params`: every leaf of 2 to [`SMALL`] triangles split by the exact SAH
/// sweep of [`build_small`], as [`build`] with `group: 1` would have split
/// it. Every decision is the one that build makes (a subtree's sorted
/// orders are its parent's, restricted; its depth is the same), and the
/// nodes are laid out in the same order, so the output is that build's,
/// node for node and id for id (`tests/bvh.rs`). A leaf of more than
/// `SMALL` triangles (`max_leaf` above `SMALL`) is one that build made too:
/// only a subtree's sorted sweep stops at `group`, and such a leaf was
/// decided above it, by the binned SAH.
///
/// `tris[pos]` holds the corners of triangle `tri_order[pos]`; each leaf's
/// are permuted with its ids, so that on return they are those of the
/// returned `tri_order[pos]`. Besides the coarse nodes it reads only each
/// leaf's own corners, where its few boxes are made as it is split: no
/// bounds array for the whole scene and nothing looked up by id (MetalRough's
/// refinement 148 → 104 ms against that, BENCHMARKS.md "Since 4d8fb53").
pub(crate) fn refine(
    nodes: &[Node],
    tri_order: &[u32],
    tris: &mut [[Vec3; 3]],
    params: &BuildParams,
) -> Built {
    let params = BuildParams {
        group: 1,
        ..params.clamped()
    };
    if nodes.is_empty() {
        return Built {
            nodes: Vec::new(),
            tri_order: Vec::new(),
        };
    }
    let mut ids = tri_order.to_vec();
    let part = Leaves {
        ids: &mut ids,
        tris,
    };
    let sub = refine_par(nodes, 0, part, 0, 0, &params);
    Built {
        nodes: flatten(sub),
        tri_order: ids,
    }
}

/// What [`refine`] splits in step: the ids and the corners of a range of
/// leaf positions.
struct Leaves<'a> {
    ids: &'a mut [u32],
    tris: &'a mut [[Vec3; 3]],
}

impl<'a> Leaves<'a> {
    fn split_at(self, mid: usize) -> (Leaves<'a>, Leaves<'a>) {
        let (il, ir) = self.ids.split_at_mut(mid);
        let (tl, tr) = self.tris.split_at_mut(mid);
        (Leaves { ids: il, tris: tl }, Leaves { ids: ir, tris: tr })
    }
}

/// [`build_par`] over the coarse subtree at `coarse[i]`: the same
/// parallel splits (a subtree's size decides them, and sizes above
/// `group` are the same in both trees), so [`flatten`] lays it out the same.
fn refine_par(
    coarse: &[Node],
    i: usize,
    part: Leaves,
    first: u32,
    depth: u32,
    params: &BuildParams,
) -> Sub {
    let node = &coarse[i];
    let n = part.ids.len();
    if n < PAR_THRESHOLD || node.is_leaf() {
        let mut local = Vec::with_capacity(2 * n - 1);
        local.push(PLACEHOLDER);
        refine_seq(coarse, i, part, first, depth, params, &mut local, 0);
        return Sub::Seq(local);
    }
    let (c, right_first, (l, r)) = children(coarse, node, part, first);
    let (left, right) = rayon::join(
        || refine_par(coarse, c, l, first, depth + 1, params),
        || refine_par(coarse, c + 1, r, right_first, depth + 1, params),
    );
    Sub::Par {
        bounds: node.bounds(),
        left: Box::new(left),
        right: Box::new(right),
    }
}

/// [`build_seq`] over the coarse subtree at `coarse[i]`: interior nodes
/// copied in its depth-first order, leaves split by [`refine_leaf`].
#[allow(clippy::too_many_arguments)]
fn refine_seq(
    coarse: &[Node],
    i: usize,
    part: Leaves,
    first: u32,
    depth: u32,
    params: &BuildParams,
    out: &mut Vec<Node>,
    slot: usize,
) {
    let node = coarse[i];
    if node.is_leaf() {
        return refine_leaf(node, part, depth, params, out, slot);
    }
    let child = out.len();
    out.push(PLACEHOLDER);
    out.push(PLACEHOLDER);
    out[slot] = Node::interior(&node.bounds(), child as u32);
    let (c, right_first, (l, r)) = children(coarse, &node, part, first);
    refine_seq(coarse, c, l, first, depth + 1, params, out, child);
    refine_seq(
        coarse,
        c + 1,
        r,
        right_first,
        depth + 1,
        params,
        out,
        child + 1,
    );
}

/// The coarse leaf `node` over `part` as the full build makes it, at
/// `out[slot]`: [`build_small`] over boxes made here from its corners,
/// whose permutation of the ids is then applied to the corners.
fn refine_leaf(
    node: Node,
    part: Leaves,
    depth: u32,
    params: &BuildParams,
    out: &mut Vec<Node>,
    slot: usize,
) {
    let n = part.ids.len();
    if !(2..=SMALL).contains(&n) {
        out[slot] = node;
        return;
    }
    let mut prims = [Box3::EMPTY; SMALL];
    let mut ids = [0u32; SMALL];
    let mut corners = [[Vec3::ZERO; 3]; SMALL];
    for j in 0..n {
        prims[j] = prim_ref(part.tris[j]);
        ids[j] = part.ids[j];
        corners[j] = part.tris[j];
    }
    let geom = Box3 {
        lo: Vec3A::from_array(node.min),
        hi: Vec3A::from_array(node.max),
    };
    let mut local = Part {
        prims: &mut prims[..n],
        ids: &mut ids[..n],
    };
    build_small(&mut local, node.left_first, geom, depth, params, out, slot);
    // The ids are distinct, so each one's old slot names its corners.
    for (j, &id) in ids[..n].iter().enumerate() {
        let was = part.ids.iter().position(|&old| old == id);
        part.tris[j] = corners[was.expect("refine_leaf: build_small permutes the ids")];
    }
    part.ids.copy_from_slice(&ids[..n]);
}

/// The child pair of the coarse interior node `node` over `part`, whose
/// first leaf position is `first`: the pair's index, the right child's
/// first leaf position (its leftmost leaf's), and `part` split there.
fn children<'a>(
    coarse: &[Node],
    node: &Node,
    part: Leaves<'a>,
    first: u32,
) -> (usize, u32, (Leaves<'a>, Leaves<'a>)) {
    let c = node.left_first as usize;
    let mut n = &coarse[c + 1];
    while !n.is_leaf() {
        n = &coarse[n.left_first as usize];
    }
    let right_first = n.left_first;
    (
        c,
        right_first,
        part.split_at((right_first - first) as usize),
    )
}

/// Lays out the subtrees: root at 0, each `Par` node's children as a pair
/// after everything before them, each `Seq` vector's nodes after its root;
/// the copying (most of the nodes) runs in parallel.
fn flatten(sub: Sub) -> Vec<Node> {
    // First the layout: where each Seq's root and remaining nodes go.
    struct Seg {
        nodes: Vec<Node>,
        slot: usize,
        base: usize,
    }
    let mut segs = Vec::new();
    let mut pairs: Vec<(usize, Node)> = Vec::new();
    let mut len = 1;
    let mut stack = vec![(sub, 0usize)];
    while let Some((sub, slot)) = stack.pop() {
        match sub {
            Sub::Seq(nodes) => {
                let base = len;
                len += nodes.len() - 1;
                segs.push(Seg { nodes, slot, base });
            }
            Sub::Par {
                bounds,
                left,
                right,
            } => {
                let first = len;
                len += 2;
                pairs.push((slot, Node::interior(&bounds, first as u32)));
                // Left first, as the recursive layout would.
                stack.push((*right, first + 1));
                stack.push((*left, first));
            }
        }
    }
    // Local index j >= 1 lands at base + j - 1.
    let remap = |n: Node, base: usize| {
        if n.is_leaf() {
            n
        } else {
            Node {
                left_first: base as u32 + n.left_first - 1,
                ..n
            }
        }
    };
    // Then the output as runs in address order: single nodes (the pairs,
    // each Seq's root) and the Seq bodies, most of the nodes.
    enum Run<'a> {
        One(Node),
        Body(&'a Seg),
    }
    let mut runs: Vec<(usize, Run)> = pairs.iter().map(|&(slot, n)| (slot, Run::One(n))).collect();
    for s in &segs {
        runs.push((s.slot, Run::One(remap(s.nodes[0], s.base))));
        if s.nodes.len() > 1 {
            runs.push((s.base, Run::Body(s)));
        }
    }
    runs.sort_unstable_by_key(|r| r.0);
    let starts: Vec<usize> = runs.iter().map(|r| r.0).collect();
    super::collect_runs(len, &starts, |r, j| match runs[r].1 {
        Run::One(n) => {
            debug_assert_eq!(j, 0, "flatten: the runs tile the output");
            n
        }
        Run::Body(s) => remap(s.nodes[1 + j], s.base),
    })
}

fn build_par(mut part: Part, first: u32, bounds: Bounds, depth: u32, params: &BuildParams) -> Sub {
    let n = part.len();
    if n < PAR_THRESHOLD {
        let mut local = Vec::with_capacity(2 * n - 1);
        local.push(PLACEHOLDER);
        build_seq(part, first, bounds, depth, params, &mut local, 0);
        return Sub::Seq(local);
    }
    let geom = bounds.geom.aabb();
    match split(&mut part, &bounds, depth, params) {
        None => Sub::Seq(vec![Node::leaf(&geom, first, n as u32)]),
        Some((mid, lb, rb)) => {
            let (l, r) = part.split_at(mid);
            let (left, right) = rayon::join(
                || build_par(l, first, lb, depth + 1, params),
                || build_par(r, first + mid as u32, rb, depth + 1, params),
            );
            Sub::Par {
                bounds: geom,
                left: Box::new(left),
                right: Box::new(right),
            }
        }
    }
}

/// Builds the subtree over `part` with its root at `out[slot]`, reserving
/// each child pair before descending (depth-first layout, siblings adjacent).
fn build_seq(
    mut part: Part,
    first: u32,
    bounds: Bounds,
    depth: u32,
    params: &BuildParams,
    out: &mut Vec<Node>,
    slot: usize,
) {
    if part.len() <= SMALL {
        return build_small(&mut part, first, bounds.geom, depth, params, out, slot);
    }
    let geom = bounds.geom.aabb();
    match split(&mut part, &bounds, depth, params) {
        None => out[slot] = Node::leaf(&geom, first, part.len() as u32),
        Some((mid, lb, rb)) => {
            let child = out.len();
            out.push(PLACEHOLDER);
            out.push(PLACEHOLDER);
            out[slot] = Node::interior(&geom, child as u32);
            let (l, r) = part.split_at(mid);
            build_seq(l, first, lb, depth + 1, params, out, child);
            build_seq(r, first + mid as u32, rb, depth + 1, params, out, child + 1);
        }
    }
}

#[inline]
fn ceil_log2(n: usize) -> u32 {
    n.next_power_of_two().trailing_zeros()
}

/// Decides how to split `part` and partitions it in place: `None` makes a
/// leaf; `Some((mid, left, right))` puts `[..mid]` left and the rest right.
fn split(
    part: &mut Part,
    bounds: &Bounds,
    depth: u32,
    params: &BuildParams,
) -> Option<(usize, Bounds, Bounds)> {
    let n = part.len();
    if n <= 1 {
        return None;
    }
    let forced_median = depth + ceil_log2(n) >= DEPTH_LIMIT;
    if !forced_median {
        // Both costs are scaled by the node's area A so that a zero-area
        // node compares as "no gain" instead of producing NaN.
        let leaf_cost = params.c_isect * n as f32 * bounds.geom.area();
        let worth = |cost: f32| cost < leaf_cost || n > params.max_leaf as usize;
        let found = match params.bins {
            ..=16 => best_binned_split::<16>(part.prims, bounds, params),
            17..=32 => best_binned_split::<32>(part.prims, bounds, params),
            _ => best_binned_split::<MAX_BINS>(part.prims, bounds, params),
        };
        if let Some((axis, k, cost)) = found {
            if !worth(cost) {
                return None;
            }
            let side = BinMap::new(&bounds.cent, params.bins).side(axis, k);
            return Some(partition(part, side));
        }
    }
    if n <= params.max_leaf as usize {
        return None;
    }
    Some(median_split(part, bounds))
}

/// The bin of a (doubled) centroid along each axis of the centroid bounds.
#[derive(Clone, Copy)]
struct BinMap {
    min: Vec3A,
    scale: Vec3A,
    /// `bins − 1`, the last bin, in every lane.
    last: Vec3A,
}

impl BinMap {
    #[inline]
    fn new(cent: &Box3, bins: usize) -> BinMap {
        let extent = cent.hi - cent.lo;
        // Slightly less than bins/extent, so the largest centroid lands in the last
        // bin rather than one past it; the index is clamped anyway.
        let scale = Vec3A::splat(bins as f32 * (1.0 - 1e-6)) / extent;
        BinMap {
            min: cent.lo,
            scale,
            last: Vec3A::splat((bins - 1) as f32),
        }
    }

    /// The bins of `c` along the three axes: `(c − min)·scale` clamped to
    /// `[0, bins − 1]` (a NaN, from a non-finite coordinate or extent, goes
    /// to 0: `max` returns its second operand then), then truncated.
    ///
    /// The truncation is done on all three lanes at once with the `2²³`
    /// trick, since `as` casts one lane at a time with saturation checks (8 %
    /// of a million-triangle build's instructions, callgrind): adding `2²³`
    /// rounds a float in `[0, 2²²)` to the nearest integer, kept in the low
    /// mantissa bits; one less where that rounded up gives the floor, which
    /// is the truncation of a non-negative value, exactly.
    #[inline(always)]
    fn index(&self, c: Vec3A) -> [usize; 3] {
        const TWO_23: f32 = 8_388_608.0;
        let magic = Vec3A::splat(TWO_23);
        let f = ((c - self.min) * self.scale)
            .max(Vec3A::ZERO)
            .min(self.last);
        let nearest = (f + magic) - magic;
        let floor = nearest - Vec3A::select(nearest.cmpgt(f), Vec3A::ONE, Vec3A::ZERO);
        (floor + magic)
            .to_array()
            .map(|x| (x.to_bits() - TWO_23.to_bits()) as usize)
    }

    /// Whether a primitive goes left of the plane before bin `k` on `axis`:
    /// whether [`BinMap::index`] puts it in a bin below `k`, decided without
    /// its conversion to an integer. For the clamped bin coordinate `f` and
    /// the integer `1 <= k <= bins − 1`, `trunc(f) < k` exactly when `f < k`;
    /// the clamp to `bins − 1` cannot change that comparison, the clamp to 0
    /// can only for a NaN (which `max` turns into 0, bin 0), so only it stays.
    #[inline(always)]
    fn side(self, axis: usize, k: usize) -> impl Fn(&PrimRef) -> bool {
        let (min, scale, k) = (self.min[axis], self.scale[axis], k as f32);
        move |p| ((c2(p)[axis] - min) * scale).max(0.0) < k
    }
}

/// Per-axis bins: bounds and counts of the primitives whose centroid falls in each.
#[derive(Clone, Copy)]
struct Bins<const N: usize> {
    bounds: [[Box3; N]; 3],
    count: [[u32; N]; 3],
}

impl<const N: usize> Bins<N> {
    const EMPTY: Bins<N> = Bins {
        bounds: [[Box3::EMPTY; N]; 3],
        count: [[0; N]; 3],
    };

    #[inline(always)]
    fn add(&mut self, p: &PrimRef, map: &BinMap) {
        let k = map.index(c2(p));
        for a in 0..3 {
            // `& (N − 1)` is the identity (k < bins <= N, a power of two)
            // and lets the compiler drop the bounds check.
            let k = k[a] & (N - 1);
            self.bounds[a][k].grow(p);
            self.count[a][k] += 1;
        }
    }

    fn of(prims: &[PrimRef], map: &BinMap) -> Bins<N> {
        if prims.len() < TWO_SETS {
            let mut b = Self::EMPTY;
            for p in prims {
                b.add(p, map);
            }
            return b;
        }
        // Neighbouring triangles of a mesh mostly fall in the same bins, so
        // with one set every update would wait for the previous one's store
        // of the same bin; even and odd primitives go to two sets instead,
        // merged at the end (min/max and counts merge exactly).
        let mut b = [Self::EMPTY; 2];
        let mut pairs = prims.chunks_exact(2);
        for pair in &mut pairs {
            b[0].add(&pair[0], map);
            b[1].add(&pair[1], map);
        }
        for p in pairs.remainder() {
            b[0].add(p, map);
        }
        b[0].merge(&b[1])
    }

    fn merge(mut self, o: &Bins<N>) -> Bins<N> {
        for a in 0..3 {
            for k in 0..N {
                self.bounds[a][k].grow(&o.bounds[a][k]);
                self.count[a][k] += o.count[a][k];
            }
        }
        self
    }
}

/// Best binned SAH plane over all three axes: `(axis, first right bin, cost·A)`.
/// Ties go to the lower axis and plane, keeping the result deterministic.
fn best_binned_split<const N: usize>(
    prims: &[PrimRef],
    bounds: &Bounds,
    params: &BuildParams,
) -> Option<(usize, usize, f32)> {
    let nb = params.bins;
    debug_assert!(nb <= N && N.is_power_of_two());
    let map = BinMap::new(&bounds.cent, nb);
    let bins = if prims.len() >= PAR_NODE {
        prims
            .par_chunks(CHUNK)
            .map(|c| Bins::<N>::of(c, &map))
            .reduce(|| Bins::EMPTY, |a, b| a.merge(&b))
    } else {
        Bins::<N>::of(prims, &map)
    };
    let extent = bounds.cent.hi - bounds.cent.lo;
    let total = prims.len() as u32;
    let axis_best = sah_sweep3::<false, N>(
        nb,
        |a, k| (&bins.bounds[a][k], bins.count[a][k]),
        total,
        bounds.geom.area(),
        params,
    );
    let mut best: Option<(usize, usize, f32)> = None;
    for (a, axis) in axis_best.iter().enumerate() {
        // Skips zero, NaN and infinite extents (no plane can separate those centroids).
        if !(extent[a].is_finite() && extent[a] > 0.0) {
            continue;
        }
        if let Some((k, cost)) = *axis {
            if best.is_none_or(|(_, _, c)| cost < c) {
                best = Some((a, k, cost));
            }
        }
    }
    best
}

/// The SAH sweep over `m` ordered buckets per axis (`bucket(axis, i)`:
/// bounds and count): for each axis, the cheapest plane `k` (buckets `< k`
/// left, `1 <= k < m`) with primitives on both sides, and its cost scaled
/// by the parent's area `area`; ties go to the lower plane (the first plane
/// with both sides is taken, then only a strictly cheaper one).
///
/// The three axes run in the lanes of one vector ([`areas3`]): the same
/// costs, bit for bit, as one scalar sweep per axis, for fewer instructions
/// (callgrind, MetalRough's build: 3.70 G → 3.00 G with the binning's
/// truncation in [`BinMap::index`]).
///
/// `UNIT`: every bucket is one primitive (the object splits of a small
/// node), so the counts are the plane's index and every plane has both sides.
#[inline(always)]
fn sah_sweep3<'b, const UNIT: bool, const CAP: usize>(
    m: usize,
    bucket: impl Fn(usize, usize) -> (&'b Box3, u32),
    total: u32,
    area: f32,
    params: &BuildParams,
) -> [Option<(usize, f32)>; 3] {
    let counts = |cnt: &[u32; 3]| Vec3A::from_array(cnt.map(|c| c as f32));
    // right_cost[k] = A(buckets k..) · N(buckets k..), zero when empty.
    // (`CAP >= m`, the callers' bucket capacity: zeroing a larger array was
    // a measurable part of a small node's sweep.)
    let mut right_cost = [Vec3A::ZERO; CAP];
    let mut acc = [Box3::EMPTY; 3];
    let mut cnt = [0u32; 3];
    for k in (1..m).rev() {
        for a in 0..3 {
            let (b, c) = bucket(a, k);
            acc[a].grow(b);
            cnt[a] += c;
        }
        right_cost[k] = if UNIT {
            areas3(&acc) * (m - k) as f32
        } else {
            let n = counts(&cnt);
            Vec3A::select(n.cmpeq(Vec3A::ZERO), Vec3A::ZERO, areas3(&acc) * n)
        };
    }
    let mut acc = [Box3::EMPTY; 3];
    let mut cnt = [0u32; 3];
    // Per axis (cost, plane); plane 0 (never a plane) while none is found.
    let mut best = [(f32::NAN, 0usize); 3];
    for (k, &right) in right_cost.iter().enumerate().take(m).skip(1) {
        for a in 0..3 {
            let (b, c) = bucket(a, k - 1);
            acc[a].grow(b);
            cnt[a] += c;
        }
        let left = if UNIT {
            areas3(&acc) * k as f32
        } else {
            areas3(&acc) * counts(&cnt)
        };
        let cost = (params.c_trav * area) + params.c_isect * (left + right);
        for ((best, c), n) in best.iter_mut().zip(cost.to_array()).zip(cnt) {
            if !UNIT && (n == 0 || n == total) {
                continue;
            }
            let first = if UNIT { k == 1 } else { best.1 == 0 };
            if first || c < best.0 {
                *best = (c, k);
            }
        }
    }
    best.map(|(cost, k)| (k > 0).then_some((k, cost)))
}

/// [`Box3::area`] of three boxes, one per lane: the same emptiness test and
/// the same products summed in the same order, so the same bits.
#[inline(always)]
fn areas3(b: &[Box3; 3]) -> Vec3A {
    let lane = |f: fn(&Box3) -> f32| Vec3A::new(f(&b[0]), f(&b[1]), f(&b[2]));
    let (lo_x, lo_y, lo_z) = (lane(|b| b.lo.x), lane(|b| b.lo.y), lane(|b| b.lo.z));
    let (hi_x, hi_y, hi_z) = (lane(|b| b.hi.x), lane(|b| b.hi.y), lane(|b| b.hi.z));
    let empty = lo_x.cmpgt(hi_x) | lo_y.cmpgt(hi_y) | lo_z.cmpgt(hi_z);
    let (dx, dy, dz) = (hi_x - lo_x, hi_y - lo_y, hi_z - lo_z);
    let area = 2.0 * (dx * dy + dy * dz + dz * dx);
    Vec3A::select(empty, Vec3A::ZERO, area)
}

/// Builds the subtree of at most [`SMALL`] triangles over `part`, its root
/// at `out[slot]`, with the exact SAH optimum at every node: the centroids
/// are sorted along each axis once, here ([`sort_along`]), and every node
/// sweeps all object splits of its slices of those orders. A split takes
/// the first `k` of the best axis's order and partitions the other two
/// orders stably, so every child's slices are still sorted and nothing is
/// sorted again below the root. Ties go to the lower axis and split. The
/// triangles are written back once at the end, each leaf's in its parent's
/// split-axis order (the root, if a leaf, keeps its order).
fn build_small(
    part: &mut Part,
    first: u32,
    geom: Box3,
    depth: u32,
    params: &BuildParams,
    out: &mut Vec<Node>,
    slot: usize,
) {
    let n = part.len();
    debug_assert!((1..=SMALL).contains(&n));
    let mut s = Small {
        prims: part.prims,
        order: [[0; SMALL]; 3],
        layout: [0; SMALL],
        params,
    };
    for (a, order) in s.order.iter_mut().enumerate() {
        sort_along(part, a, &mut order[..n]);
    }
    s.node(0, n, first, geom, depth, None, out, slot);
    let mut tmp = [(Box3::EMPTY, 0u32); SMALL];
    for (t, &i) in tmp.iter_mut().zip(&s.layout[..n]) {
        *t = (part.prims[i as usize], part.ids[i as usize]);
    }
    for (i, &(p, id)) in tmp[..n].iter().enumerate() {
        part.prims[i] = p;
        part.ids[i] = id;
    }
}

/// State of [`build_small`]: positions are local (`0..part.len()`).
struct Small<'a> {
    /// The subtree's primitives, untouched until it is built.
    prims: &'a [PrimRef],
    /// Per axis, the positions sorted by centroid; a node owns the same
    /// range `lo..hi` of all three, each range still sorted.
    order: [[u8; SMALL]; 3],
    /// The final order: which position goes to each slot.
    layout: [u8; SMALL],
    params: &'a BuildParams,
}

impl Small<'_> {
    /// Bounds of the primitives at `positions`.
    fn bounds(&self, positions: &[u8]) -> Box3 {
        let mut b = Box3::EMPTY;
        for &i in positions {
            b.grow(&self.prims[i as usize]);
        }
        b
    }

    /// The node over `lo..hi` (triangles from `first`) at `out[slot]`;
    /// `axis`: the order its leaf keeps (its parent's split axis).
    #[allow(clippy::too_many_arguments)]
    fn node(
        &mut self,
        lo: usize,
        hi: usize,
        first: u32,
        geom: Box3,
        depth: u32,
        axis: Option<usize>,
        out: &mut Vec<Node>,
        slot: usize,
    ) {
        let m = hi - lo;
        match self.decide(lo, hi, &geom, depth) {
            None => {
                for i in lo..hi {
                    self.layout[i] = axis.map_or(i as u8, |a| self.order[a][i]);
                }
                out[slot] = Node::leaf(&geom.aabb(), first, m as u32);
            }
            Some((a, k)) => {
                // Stable partition of the other two orders by side.
                let mut left = [false; SMALL];
                for &i in &self.order[a][lo..lo + k] {
                    left[i as usize] = true;
                }
                for b in (0..3).filter(|&b| b != a) {
                    let mut tmp = [0u8; SMALL];
                    let src = &self.order[b][lo..hi];
                    let mut l = 0;
                    let mut r = k;
                    for &i in src {
                        if left[i as usize] {
                            tmp[l] = i;
                            l += 1;
                        } else {
                            tmp[r] = i;
                            r += 1;
                        }
                    }
                    self.order[b][lo..hi].copy_from_slice(&tmp[..m]);
                }
                let lb = self.bounds(&self.order[a][lo..lo + k]);
                let rb = self.bounds(&self.order[a][lo + k..hi]);
                let child = out.len();
                out.push(PLACEHOLDER);
                out.push(PLACEHOLDER);
                out[slot] = Node::interior(&geom.aabb(), child as u32);
                let mid = lo + k;
                self.node(lo, mid, first, lb, depth + 1, Some(a), out, child);
                let right_first = first + k as u32;
                self.node(mid, hi, right_first, rb, depth + 1, Some(a), out, child + 1);
            }
        }
    }

    /// `None` for a leaf, else `(axis, k)`: the first `k` of the axis's
    /// order go left. The SAH optimum over every object split (leaf when not
    /// cheaper and the leaf size allows); past the depth budget an
    /// object-median split along the widest centroid axis (as
    /// [`median_split`], whose ties by id the orders share).
    fn decide(&self, lo: usize, hi: usize, geom: &Box3, depth: u32) -> Option<(usize, usize)> {
        let m = hi - lo;
        let params = self.params;
        if m <= params.group as usize {
            return None;
        }
        if depth + ceil_log2(m) >= DEPTH_LIMIT {
            if m <= params.max_leaf as usize {
                return None;
            }
            let mut cent = Box3::EMPTY;
            for &i in &self.order[0][lo..hi] {
                cent.grow_point(c2(&self.prims[i as usize]));
            }
            let ext = cent.aabb().diagonal();
            let axis = if ext.x >= ext.y && ext.x >= ext.z {
                0
            } else if ext.y >= ext.z {
                1
            } else {
                2
            };
            return Some((axis, m / 2));
        }
        // Both costs are scaled by the node's area A (see `split`).
        let area = geom.area();
        let leaf_cost = params.c_isect * m as f32 * area;
        // (cost, axis, k); with only non-finite costs, the x order split in half.
        let mut best = (f32::INFINITY, 0, m / 2);
        let sweeps = sah_sweep3::<true, SMALL>(
            m,
            |a, k| (&self.prims[self.order[a][lo + k] as usize], 1),
            m as u32,
            area,
            params,
        );
        for (a, sweep) in sweeps.into_iter().enumerate() {
            if let Some((k, cost)) = sweep {
                if cost < best.0 {
                    best = (cost, a, k);
                }
            }
        }
        let (cost, axis, k) = best;
        (cost < leaf_cost || m > params.max_leaf as usize).then_some((axis, k))
    }
}

/// `order` (of length `part.len()`) set to the positions sorted by centroid
/// along `axis` (`f32::total_cmp` order), ties by triangle id, so that a
/// subset of an order is in the order it would sort to by itself (what
/// [`build_small`] relies on). Sorts `(centroid bits, id)` keys packed in a
/// `u64` by insertion (at most [`SMALL`] of them), the positions alongside.
fn sort_along(part: &Part, axis: usize, order: &mut [u8]) {
    let mut keys = [(0u64, 0u8); SMALL];
    let n = order.len();
    for (i, (k, (p, &id))) in keys
        .iter_mut()
        .zip(part.prims.iter().zip(part.ids.iter()))
        .enumerate()
    {
        // The bit pattern that orders as `total_cmp` does.
        let b = c2(p)[axis].to_bits();
        let ordered = if b >> 31 == 1 { !b } else { b | 1 << 31 };
        *k = ((ordered as u64) << 32 | id as u64, i as u8);
    }
    let keys = &mut keys[..n];
    for i in 1..n {
        let k = keys[i];
        let mut j = i;
        while j > 0 && keys[j - 1].0 > k.0 {
            keys[j] = keys[j - 1];
            j -= 1;
        }
        keys[j] = k;
    }
    for (o, k) in order.iter_mut().zip(keys.iter()) {
        *o = k.1;
    }
}

/// In-place partition: primitives with `left(p)` go first. Computes both
/// sides' bounds on the way.
///
/// Hoare's scheme: runs already on their side are skipped from both ends
/// and only misplaced pairs swapped. Mesh triangles are stored coherently,
/// so sides come in long runs, the branches predict well, and few of the
/// 36-byte primitive-and-id pairs move (an always-swapping branch-free
/// Lomuto loop was slower on the sphere and the glTF scenes; only on a
/// random soup was it faster).
fn partition(part: &mut Part, left: impl Fn(&PrimRef) -> bool) -> (usize, Bounds, Bounds) {
    let mut lb = Bounds::EMPTY;
    let mut rb = Bounds::EMPTY;
    let mut i = 0;
    let mut j = part.len();
    loop {
        while i < j && left(&part.prims[i]) {
            lb.grow(&part.prims[i]);
            i += 1;
        }
        while i < j && !left(&part.prims[j - 1]) {
            rb.grow(&part.prims[j - 1]);
            j -= 1;
        }
        if i >= j {
            break;
        }
        // `prims[i]` goes right and `prims[j − 1]` left.
        part.prims.swap(i, j - 1);
        part.ids.swap(i, j - 1);
        lb.grow(&part.prims[i]);
        rb.grow(&part.prims[j - 1]);
        i += 1;
        j -= 1;
    }
    debug_assert!(i > 0 && i < part.len());
    (i, lb, rb)
}

/// Object-median split along the widest centroid axis (always makes progress).
fn median_split(part: &mut Part, bounds: &Bounds) -> (usize, Bounds, Bounds) {
    let ext = bounds.cent.aabb().diagonal();
    let axis = if ext.x >= ext.y && ext.x >= ext.z {
        0
    } else if ext.y >= ext.z {
        1
    } else {
        2
    };
    let mid = part.len() / 2;
    let mut both: Vec<(PrimRef, u32)> = part
        .prims
        .iter()
        .copied()
        .zip(part.ids.iter().copied())
        .collect();
    // Ties broken by id, so the order (and thus the output) is fully determined.
    both.select_nth_unstable_by(mid, |a, b| {
        c2(&a.0)[axis]
            .total_cmp(&c2(&b.0)[axis])
            .then(a.1.cmp(&b.1))
    });
    for (i, (p, id)) in both.into_iter().enumerate() {
        part.prims[i] = p;
        part.ids[i] = id;
    }
    let (l, r) = part.prims.split_at(mid);
    (mid, Bounds::of(l), Bounds::of(r))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The partition's side test decides as the binning does, for every
    /// plane, on centroids at, beside and between the bin boundaries, outside
    /// the bounds, and non-finite.
    #[test]
    fn side_agrees_with_the_bin_index() {
        let cent = Box3 {
            lo: Vec3A::new(-1.0, 0.0, 3.0),
            hi: Vec3A::new(1.0, 1e-3, 3.0 + 1e-6),
        };
        let mut centroids = Vec::new();
        for a in 0..3 {
            let (lo, hi) = (cent.lo[a], cent.hi[a]);
            for i in 0..=64 * 8 {
                let x = lo + (hi - lo) * i as f32 / (64.0 * 8.0);
                for y in [x, x.next_up(), x.next_down()] {
                    let mut c = Vec3A::splat(lo);
                    c[a] = y;
                    centroids.push(c);
                }
            }
            for y in [
                f32::NAN,
                f32::INFINITY,
                f32::NEG_INFINITY,
                lo - 1.0,
                hi + 1.0,
            ] {
                let mut c = Vec3A::splat(lo);
                c[a] = y;
                centroids.push(c);
            }
        }
        let mut checked = 0;
        for bins in [2, 7, 16, 64] {
            let map = BinMap::new(&cent, bins);
            for &c in &centroids {
                // A primitive whose doubled centroid `c2` is `c`.
                let p = Box3 {
                    lo: c,
                    hi: Vec3A::ZERO,
                };
                assert_eq!(
                    c2(&p).to_array().map(f32::to_bits),
                    c.to_array().map(f32::to_bits)
                );
                for (axis, bin) in map.index(c).into_iter().enumerate() {
                    for k in 1..bins {
                        assert_eq!(
                            map.side(axis, k)(&p),
                            bin < k,
                            "bins {bins}, axis {axis}, plane {k}, centroid {c}"
                        );
                        checked += 1;
                    }
                }
            }
        }
        assert!(checked > 100_000);
        // And the bin is what a saturating cast of the clamped coordinate gives.
        for bins in [2, 7, 16, 64] {
            let map = BinMap::new(&cent, bins);
            for &c in &centroids {
                let f = ((c - map.min) * map.scale).max(Vec3A::ZERO).min(map.last);
                assert_eq!(
                    map.index(c),
                    f.to_array().map(|x| x as usize),
                    "centroid {c}"
                );
            }
        }
    }

    /// The scalar sweep over one axis's buckets that `sah_sweep3` runs three
    /// at a time (what the builder ran before it).
    fn scalar_sweep(buckets: &[(Box3, u32)], total: u32, area: f32) -> Option<(usize, f32)> {
        let params = BuildParams::default();
        let m = buckets.len();
        let mut right_cost = vec![0.0f32; m];
        let (mut acc, mut cnt) = (Box3::EMPTY, 0u32);
        for k in (1..m).rev() {
            acc.grow(&buckets[k].0);
            cnt += buckets[k].1;
            right_cost[k] = if cnt == 0 {
                0.0
            } else {
                acc.area() * cnt as f32
            };
        }
        let (mut acc, mut cnt) = (Box3::EMPTY, 0u32);
        let mut best: Option<(usize, f32)> = None;
        for k in 1..m {
            acc.grow(&buckets[k - 1].0);
            cnt += buckets[k - 1].1;
            if cnt == 0 || cnt == total {
                continue;
            }
            let cost =
                params.c_trav * area + params.c_isect * (acc.area() * cnt as f32 + right_cost[k]);
            if best.is_none_or(|(_, c)| cost < c) {
                best = Some((k, cost));
            }
        }
        best
    }

    /// `sah_sweep3` returns, per axis, the plane and the cost bits of the
    /// scalar sweep: on random buckets, with empty ones, repeated boxes
    /// (ties), boxes so large that areas overflow, and NaN coordinates.
    #[test]
    fn three_lane_sweep_is_the_scalar_sweep() {
        let mut rng = crate::sampling::rng::SeqRng::new(7, 11);
        let mut compared = 0;
        for case in 0..3000 {
            let unit = case % 2 == 0;
            let m = 2 + case % 15;
            let scale = match case % 5 {
                0 => 1e30,
                1 => 1e-30,
                _ => 1.0,
            };
            let point = |r: &mut crate::sampling::rng::SeqRng| {
                Vec3A::new(r.next_f32(), r.next_f32(), r.next_f32()) * scale
            };
            let mut axes: [Vec<(Box3, u32)>; 3] = Default::default();
            for buckets in axes.iter_mut() {
                for k in 0..m {
                    let roll = rng.next_f32();
                    let count = if unit {
                        1
                    } else {
                        (rng.next_f32() * 3.0) as u32
                    };
                    let b = if !unit && count == 0 {
                        Box3::EMPTY
                    } else if roll < 0.1 && k > 0 {
                        buckets[k - 1].0
                    } else {
                        let (p, q) = (point(&mut rng), point(&mut rng));
                        let mut b = Box3 {
                            lo: p.min(q),
                            hi: p.max(q),
                        };
                        if roll > 0.98 {
                            b.hi.y = f32::NAN;
                        }
                        b
                    };
                    buckets.push((b, count));
                }
            }
            let total = if unit {
                m as u32
            } else {
                axes[0].iter().map(|b| b.1).sum()
            };
            let area = 2.0 * scale * scale;
            let bucket = |a: usize, k: usize| (&axes[a][k].0, axes[a][k].1);
            let params = BuildParams::default();
            let got = if unit {
                sah_sweep3::<true, SMALL>(m, bucket, total, area, &params)
            } else {
                sah_sweep3::<false, SMALL>(m, bucket, total, area, &params)
            };
            for a in 0..3 {
                let want = scalar_sweep(&axes[a], total, area);
                let bits = |r: Option<(usize, f32)>| r.map(|(k, c)| (k, c.to_bits()));
                assert_eq!(bits(got[a]), bits(want), "case {case}, axis {a}");
                compared += 1;
            }
        }
        assert_eq!(compared, 9000);
    }
}
