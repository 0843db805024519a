//! The CPU's traversal layout: an 8-wide BVH collapsed from the binary one.
//!
//! The builder makes one binary [`Node`] tree, down to subtrees of at most
//! [`GROUP`] triangles (the GPU reads its refinement, `Bvh::binary`, as it
//! is: `shaders/trace_bvh.glsl`). [`collapse`] converts it once into
//! [`WideNode`]s for the CPU, which slab-tests eight child boxes with one
//! 8-lane test ([`crate::geometry::RayPrecomp::slab_lanes`], one 256-bit
//! vector per operation where the build has AVX2) instead of two boxes per
//! binary node (tinybvh's `BVH` → `BVH8_CPU`, Embree's BVH8). A ray through
//! a large scene waits on its node loads, not on the box arithmetic: the
//! 8-wide tree has about two thirds of the 4-wide tree's levels, so a ray
//! loads fewer nodes one after the other (against the 4-wide tree it
//! replaced, one thread: ToyCar, MetalRough and SheenCloth +10 %, +10 %,
//! +14 %; BENCHMARKS.md, "Since 8926113").
//!
//! Each wide node takes a binary interior node's two children and repeatedly
//! replaces its interior child with the largest surface area by that child's
//! own two children until it has eight (or only leaves are left): the
//! children most rays enter are the ones worth opening. A binary subtree of
//! at most [`GROUP`] triangles becomes one leaf lane: its triangles are
//! contiguous in leaf order, and one 8-wide triangle test (the flat test's,
//! [`super::flat::TriGroup`]) costs less than opening the nodes below it
//! would. Leaf triangles are copied into [`Tri8`] groups (SoA, eight
//! consecutive leaf positions each), so the test loads whole vectors and the
//! ray's axis permutation picks rows instead of shuffling lanes. Leaves keep
//! their positions in `Bvh::tri_order`, so a hit's triangle numbering is the
//! same on every traversal.
//!
//! Every wide node's children sit at least one binary level below it, so the
//! wide tree is no deeper than the binary one ([`super::build::DEPTH_LIMIT`]).

use super::flat::TriGroup;
use super::node::Node;
use glam::Vec3;
use rayon::prelude::*;

/// Children per wide node.
pub const WIDTH: usize = 8;
/// Triangles per [`Tri8`] group; binary subtrees this small become one leaf
/// lane. Measured on the 4-wide tree this replaced: against leaf lanes of
/// at most 4 triangles in 4-wide groups, on
/// `hemi bench`'s ray sets, one thread (BENCHMARKS.md, "Since 5b85c30"):
/// ToyCar's camera, bounce and shadow rays +10 %, +10 %, +12 %, the
/// multi-light box's camera and bounce rays +19 % and +26 %. Lanes of up to
/// 16 triangles (two groups) made that box's camera rays 27 % slower.
pub const GROUP: u32 = 8;

/// Up to eight consecutive leaf triangles (the flat test's group type). 320 bytes.
pub type Tri8 = TriGroup<{ GROUP as usize }>;

/// The CPU's tree: wide nodes (root at 0) and the leaf triangle groups.
#[derive(Clone, Debug, Default)]
pub struct Wide {
    pub nodes: Vec<WideNode>,
    pub tris: Vec<Tri8>,
}

impl Wide {
    /// The corners of every leaf position, in position order (`tri_order`'s,
    /// which [`super::Bvh::binary`] starts from). The groups tile the
    /// positions, each holding a run of consecutive ones, but they are laid
    /// out in the tree's order; so they are sorted by their first position
    /// and read as runs ([`super::collect_runs`]).
    pub fn corners_by_position(&self) -> Vec<[Vec3; 3]> {
        let mut order: Vec<u32> = (0..self.tris.len() as u32).collect();
        let first = |g: &u32| self.tris[*g as usize].first;
        if order.len() < super::PAR_MIN {
            order.sort_unstable_by_key(first);
        } else {
            order.par_sort_unstable_by_key(first);
        }
        let starts: Vec<usize> = order.iter().map(|g| first(g) as usize).collect();
        let n = self.tris.iter().map(|g| g.len as usize).sum();
        super::collect_runs(n, &starts, |run, lane| {
            self.tris[order[run] as usize].corners(lane)
        })
    }
}

/// Eight child boxes in SoA order (`lo[axis][lane]`) and what each child is.
///
/// A lane with `count[lane] == 0` is an interior child, the wide node
/// `child[lane]`; with `count > 0` it is a leaf of `count` triangles in the
/// groups `tris[child ..]` (`⌈count/GROUP⌉` of them). An unused lane has the box
/// `lo = hi = +∞`, which no ray enters: on each axis both slab distances are
/// `±∞` of one sign, so either the entry is `+∞` or the exit `−∞`
/// ([`crate::geometry::RayPrecomp::slab_lanes`] rejects an entry of `+∞`).
/// 256 bytes, four cache lines.
#[repr(C, align(64))]
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WideNode {
    pub lo: [[f32; WIDTH]; 3],
    pub hi: [[f32; WIDTH]; 3],
    pub child: [u32; WIDTH],
    pub count: [u32; WIDTH],
}

const _: () = assert!(std::mem::size_of::<WideNode>() == 256);

impl WideNode {
    const EMPTY: WideNode = WideNode {
        lo: [[f32::INFINITY; WIDTH]; 3],
        hi: [[f32::INFINITY; WIDTH]; 3],
        child: [0; WIDTH],
        count: [0; WIDTH],
    };
}

/// The wide tree of the binary `nodes` (root at 0) over the triangles whose
/// corners `corners(id)` gives, ids as given to the builder, which `tri_order` puts in leaf order;
/// empty for an empty tree. A root leaf becomes a wide root with one leaf
/// lane.
///
/// Two passes: a sequential walk decides the shape (which binary node each
/// lane takes, where each wide node and group goes), then the nodes and
/// groups, most of the bytes, are written in parallel.
pub fn collapse(
    nodes: &[Node],
    corners: &(impl Fn(usize) -> [Vec3; 3] + Sync),
    tri_order: &[u32],
) -> Wide {
    if nodes.is_empty() {
        return Wide::default();
    }
    // Each subtree's triangle count, saturating at 255 (only `<= GROUP`
    // matters). Children always come after their parent, so one backward
    // pass sees children first.
    let mut size = vec![0u8; nodes.len()];
    for i in (0..nodes.len()).rev() {
        let n = &nodes[i];
        size[i] = if n.is_leaf() {
            n.count.min(255) as u8
        } else {
            let c = n.left_first as usize;
            debug_assert!(c > i);
            size[c].saturating_add(size[c + 1])
        };
    }
    let mut shape = Shape {
        nodes,
        size: &size,
        wide: Vec::with_capacity(nodes.len() / 4 + 1),
        groups: Vec::with_capacity(tri_order.len() / 2 + 1),
    };
    shape.wide.push([Lane::NONE; WIDTH]);
    match shape.leaf_range(0) {
        Some(range) => shape.wide[0][0] = shape.leaf_lane(0, range),
        None => shape.fill(0, 0),
    }
    let wide_node = |lanes: &[Lane; WIDTH]| {
        let mut w = WideNode::EMPTY;
        for (i, l) in lanes
            .iter()
            .enumerate()
            .filter(|(_, l)| l.count != u32::MAX)
        {
            let n = &nodes[l.node as usize];
            for a in 0..3 {
                w.lo[a][i] = n.min[a];
                w.hi[a][i] = n.max[a];
            }
            w.child[i] = l.child;
            w.count[i] = l.count;
        }
        w
    };
    let group = |&(first, n): &(u32, u32)| {
        let ids = &tri_order[first as usize..(first + n) as usize];
        Tri8::new(corners, first as usize, ids)
    };
    Wide {
        nodes: super::par_map(&shape.wide, wide_node),
        tris: super::par_map(&shape.groups, group),
    }
}

/// A wide node's lane as the first pass decides it: the binary node whose box
/// it takes, and its `child` / `count` as in [`WideNode`]; `count == u32::MAX`
/// marks an unused lane.
#[derive(Clone, Copy)]
struct Lane {
    node: u32,
    child: u32,
    count: u32,
}

impl Lane {
    const NONE: Lane = Lane {
        node: 0,
        child: 0,
        count: u32::MAX,
    };
}

/// The first pass: the wide nodes' lanes and the groups' `(first, count)`.
struct Shape<'a> {
    nodes: &'a [Node],
    /// Subtree triangle counts, saturating.
    size: &'a [u8],
    wide: Vec<[Lane; WIDTH]>,
    groups: Vec<(u32, u32)>,
}

impl Shape<'_> {
    /// The leaf range `(first, count)` of binary node `i` if it becomes a
    /// leaf lane: a binary leaf, or a subtree of at most [`GROUP`] triangles
    /// (whose first position is its leftmost leaf's).
    fn leaf_range(&self, i: usize) -> Option<(u32, u32)> {
        let n = &self.nodes[i];
        if n.is_leaf() {
            return Some((n.left_first, n.count));
        }
        let count = self.size[i] as u32;
        if count > GROUP {
            return None;
        }
        let mut leftmost = n;
        while !leftmost.is_leaf() {
            leftmost = &self.nodes[leftmost.left_first as usize];
        }
        Some((leftmost.left_first, count))
    }

    /// A leaf lane over binary node `i`'s triangles, with its groups queued.
    fn leaf_lane(&mut self, i: usize, (first, count): (u32, u32)) -> Lane {
        let child = self.groups.len() as u32;
        for g in (first..first + count).step_by(GROUP as usize) {
            self.groups.push((g, (first + count - g).min(GROUP)));
        }
        Lane {
            node: i as u32,
            child,
            count,
        }
    }

    /// Decides the lanes of the wide node at `slot` for binary interior node
    /// `b`, then those of its interior children, which go after it (siblings
    /// adjacent, depth first).
    fn fill(&mut self, b: usize, slot: usize) {
        let c = self.nodes[b].left_first as usize;
        // (binary node, its leaf range if it is a leaf lane)
        let mut lanes = [(0, None); WIDTH];
        lanes[0] = (c, self.leaf_range(c));
        lanes[1] = (c + 1, self.leaf_range(c + 1));
        let mut n = 2;
        while n < WIDTH {
            // Open the interior lane with the largest area (the first on ties).
            let mut open: Option<(usize, f32)> = None;
            for (k, &(i, range)) in lanes[..n].iter().enumerate() {
                let area = self.nodes[i].bounds().area();
                if range.is_none() && open.is_none_or(|(_, a)| area > a) {
                    open = Some((k, area));
                }
            }
            let Some((k, _)) = open else { break };
            let first = self.nodes[lanes[k].0].left_first as usize;
            lanes.copy_within(k + 1..n, k + 2);
            lanes[k] = (first, self.leaf_range(first));
            lanes[k + 1] = (first + 1, self.leaf_range(first + 1));
            n += 1;
        }
        let mut interior = [None; WIDTH];
        for (lane, &(i, range)) in lanes[..n].iter().enumerate() {
            self.wide[slot][lane] = match range {
                Some(range) => self.leaf_lane(i, range),
                None => {
                    let at = self.wide.len();
                    self.wide.push([Lane::NONE; WIDTH]);
                    interior[lane] = Some((i, at));
                    Lane {
                        node: i as u32,
                        child: at as u32,
                        count: 0,
                    }
                }
            };
        }
        for (i, at) in interior.into_iter().flatten() {
            self.fill(i, at);
        }
    }
}
