//! Bounding volume hierarchy over the scene's triangles.
//!
//! ```no_run
//! use glam::Vec3;
//! use hemi::bvh::Bvh;
//! use hemi::geometry::Ray;
//! let tris: Vec<[Vec3; 3]> = vec![[Vec3::ZERO, Vec3::X, Vec3::Y]];
//! let bvh = Bvh::build(&tris);
//! let ray = Ray { origin: Vec3::new(0.2, 0.2, 1.0), dir: -Vec3::Z, t_max: f32::INFINITY };
//! if let Some(hit) = bvh.intersect(&ray) {
//!     assert_eq!(hit.tri, 0);
//! }
//! assert!(bvh.occluded(&ray));
//! ```
//!
//! * [`node`]: the 32-byte [`Node`] (GPU-compatible layout).
//! * [`build`]: binned-SAH, parallel, deterministic construction. It stops
//!   at subtrees of at most eight triangles ([`BuildParams::group`]), which
//!   the CPU tests as one group; [`Bvh::binary`] splits those on demand
//!   into the full tree for the GPU.
//! * [`wide`]: the 8-wide [`WideNode`] tree the CPU traverses, collapsed from
//!   the binary one.
//! * [`traverse`]: closest-hit and any-hit CPU traversal.
//! * [`flat`]: for scenes of at most [`flat::FLAT_MAX`] triangles, groups of
//!   eight triangles behind vectors of eight boxes instead of the walk (any-hit
//!   queries up to [`flat::FLAT_ANY_MAX`]).
//!
//! [`Binary`]'s `nodes` and `tri_order` are plain arrays meant to be
//! uploaded to the GPU unchanged (`bytemuck::cast_slice`). An empty scene gives empty arrays
//! (no root node), which the traversal treats as "hits nothing"; a GPU
//! uploader must bind a dummy buffer and skip traversal in that case.

pub mod build;
pub mod flat;
pub mod node;
pub mod traverse;
pub mod wide;

pub use build::{BuildParams, C_ISECT, C_TRAV, MAX_LEAF_SIZE};
pub use node::Node;
pub use traverse::Hit;
pub use wide::{Tri8, Wide, WideNode};

use glam::Vec3;
use rayon::prelude::*;

/// Below this many items the builder's passes run on the calling thread:
/// the first parallel call starts rayon's pool, which alone costs a small
/// scene milliseconds.
const PAR_MIN: usize = 4096;

/// `items.iter().map(f).collect()`, in parallel above [`PAR_MIN`] items
/// (in order either way).
pub(crate) fn par_map<T: Sync, U: Send>(items: &[T], f: impl Fn(&T) -> U + Sync + Send) -> Vec<U> {
    par_map_range(items.len(), |i| f(&items[i]))
}

/// `(0..n).map(f).collect()`, in parallel above [`PAR_MIN`] items (in order either way).
pub(crate) fn par_map_range<U: Send>(n: usize, f: impl Fn(usize) -> U + Sync + Send) -> Vec<U> {
    if n < PAR_MIN {
        (0..n).map(f).collect()
    } else {
        (0..n)
            .into_par_iter()
            .with_min_len(PAR_MIN / 4)
            .map(f)
            .collect()
    }
}

/// Items laid out as consecutive runs, run `r` starting at `starts[r]`
/// (strictly ascending, from 0): `(0..n).map(|pos| f(r, pos − starts[r]))`
/// for the run `r` holding `pos`, in parallel above [`PAR_MIN`] items (in
/// order either way). Each task searches for its first position's run and
/// steps on from there. Collecting such a layout as one indexed iterator
/// writes (and so first touches) the output's pages on every thread, where
/// filling a vector first and copying the runs in would fault them all in
/// on one.
pub(crate) fn collect_runs<U: Send>(
    n: usize,
    starts: &[usize],
    f: impl Fn(usize, usize) -> U + Sync + Send,
) -> Vec<U> {
    debug_assert!(starts.first().is_none_or(|&s| s == 0));
    debug_assert!(starts.windows(2).all(|w| w[0] < w[1]));
    // `r`: the previous position's run (`usize::MAX` before the first).
    let at = |r: &mut usize, pos: usize| {
        if *r >= starts.len() || starts[*r] > pos {
            *r = starts.partition_point(|&s| s <= pos) - 1;
        }
        while *r + 1 < starts.len() && starts[*r + 1] <= pos {
            *r += 1;
        }
        f(*r, pos - starts[*r])
    };
    if n < PAR_MIN {
        let mut r = usize::MAX;
        (0..n).map(|pos| at(&mut r, pos)).collect()
    } else {
        (0..n)
            .into_par_iter()
            .with_min_len(PAR_MIN / 4)
            .map_init(|| usize::MAX, at)
            .collect()
    }
}

/// A BVH over a triangle list, with the triangles' vertices copied in leaf order.
#[derive(Clone, Debug)]
pub struct Bvh {
    /// The binary tree as built: root at 0, siblings adjacent; empty for an
    /// empty scene. Its leaves are the subtrees of at most
    /// [`BuildParams::group`] triangles (8 by default), which the wide tree
    /// tests as one group whatever their shape, so the build does not split
    /// them; [`Bvh::binary`] is the full tree.
    pub nodes: Vec<Node>,
    /// Leaf ranges of `nodes` (and of `wide`, `flat`) index this; it maps
    /// to original triangle indices.
    pub tri_order: Vec<u32>,
    /// What `nodes` was built with, for [`Bvh::binary`].
    params: BuildParams,
    /// [`Bvh::binary`], made on first use: only the binary walk (the GPU's
    /// tree, and its CPU twin) reads it, so a render on the CPU never makes it.
    binary: std::sync::OnceLock<Binary>,
    /// The CPU's 8-wide copy of `nodes` and the triangles ([`wide::collapse`]).
    pub wide: Wide,
    /// The triangles in boxed groups of eight, which [`Bvh::occluder`] tests
    /// instead of walking `wide` when the scene is tiny (at most
    /// [`flat::FLAT_ANY_MAX`] triangles) and the build has 256-bit vectors
    /// ([`flat::USE_FLAT`]); [`Bvh::intersect`] too where `flat_closest`.
    pub flat: Option<flat::Flat>,
    /// Whether [`Bvh::intersect`] tests `flat` (at most [`flat::FLAT_MAX`]
    /// triangles). Stored, although `tri_order.len()` gives it: derived in
    /// `intersect` on every call, the Cornell box rendered 20 % slower (one
    /// thread, 6.8–6.9 against 8.3–8.7 M rays/s, twice; the call structure
    /// unchanged, so likely code layout).
    pub flat_closest: bool,
}

/// The full binary tree: [`Bvh::nodes`] with every leaf split by the exact
/// SAH (`build::refine`), the tree a build with `group: 1` makes, node
/// for node. The GPU's software BVH (`shaders/trace_bvh.glsl`) walks it as
/// it is, and [`Bvh::intersect_binary`] on the CPU.
#[derive(Clone, Debug)]
pub struct Binary {
    /// Root at 0, siblings adjacent; empty for an empty scene.
    pub nodes: Vec<Node>,
    /// Leaf ranges of `nodes` index this; it maps to original triangle
    /// indices. The same ids as [`Bvh::tri_order`], each leaf of that
    /// tree's permuted within its own range.
    pub tri_order: Vec<u32>,
    /// The triangles' corners in this tree's leaf order: `tris[i]` is
    /// triangle `tri_order[i]`, so a leaf is one contiguous run.
    pub tris: Vec<[Vec3; 3]>,
    /// Wall time [`Bvh::binary`] took to make it.
    pub seconds: f64,
}

impl Binary {
    /// [`Bvh::stats`] of this tree.
    pub fn stats(&self) -> BvhStats {
        stats(&self.nodes)
    }
}

/// Summary numbers of a built BVH (for logs and `--stats` output).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct BvhStats {
    pub nodes: usize,
    pub leaves: usize,
    /// Depth of the deepest leaf; the root has depth 0.
    pub max_depth: u32,
    pub sah_cost: f32,
    pub max_leaf_size: u32,
}

impl Bvh {
    /// Builds with the default [`BuildParams`]. `tris` is indexed by original
    /// triangle id; [`Hit::tri`] refers to that index.
    pub fn build(tris: &[[Vec3; 3]]) -> Bvh {
        Bvh::build_with(tris, &BuildParams::default())
    }

    /// Builds with explicit tunables (for experiments and benchmarks).
    pub fn build_with(tris: &[[Vec3; 3]], params: &BuildParams) -> Bvh {
        Bvh::build_from(tris.len(), |i| tris[i], params)
    }

    /// [`Bvh::build`] over indexed triangles (`indices[i]` names triangle
    /// `i`'s corners in `positions`), the same tree without a copy of their
    /// corners: fresh memory costs here about as much to touch as the build's
    /// own passes over it (1.6 µs per 4-KiB page, measured), so a renderer
    /// that keeps its triangles indexed builds from them as they are.
    ///
    /// Panics if an index is out of range (a loaded scene has none).
    pub fn build_indexed(positions: &[[f32; 3]], indices: &[[u32; 3]]) -> Bvh {
        let corners = |i: usize| indices[i].map(|v| Vec3::from(positions[v as usize]));
        Bvh::build_from(indices.len(), corners, &BuildParams::default())
    }

    /// The build over `n` triangles whose corners `corners(i)` gives.
    fn build_from(
        n: usize,
        corners: impl Fn(usize) -> [Vec3; 3] + Sync,
        params: &BuildParams,
    ) -> Bvh {
        let built = build::build(n, &corners, params);
        let wide = wide::collapse(&built.nodes, &corners, &built.tri_order);
        let flat = (flat::USE_FLAT && (1..=flat::FLAT_ANY_MAX).contains(&n))
            .then(|| flat::Flat::new(&corners, &built.tri_order));
        Bvh {
            wide,
            flat_closest: flat.is_some() && n <= flat::FLAT_MAX,
            flat,
            nodes: built.nodes,
            tri_order: built.tri_order,
            params: *params,
            binary: std::sync::OnceLock::new(),
        }
    }

    /// The full binary tree ([`Binary`]), refined from `nodes` the first
    /// time it is asked for. The triangles' corners come from the wide
    /// tree's groups, which hold every leaf position of `tri_order` once
    /// ([`Wide::corners_by_position`]).
    pub fn binary(&self) -> &Binary {
        self.binary.get_or_init(|| {
            let start = std::time::Instant::now();
            let mut tris = self.wide.corners_by_position();
            let full = build::refine(&self.nodes, &self.tri_order, &mut tris, &self.params);
            Binary {
                nodes: full.nodes,
                tri_order: full.tri_order,
                tris,
                seconds: start.elapsed().as_secs_f64(),
            }
        })
    }

    /// SAH cost with [`C_TRAV`] and [`C_ISECT`]:
    /// `Σ_interior C_trav·A(n)/A(root) + Σ_leaves C_isect·count·A(n)/A(root)`.
    /// Zero for an empty BVH; if the root has zero area every ratio is taken as 1.
    pub fn sah_cost(&self) -> f32 {
        self.stats().sah_cost
    }

    /// Node and leaf counts, depth, SAH cost and largest leaf, in one walk
    /// (of `nodes`, the tree as built; [`Binary::stats`] for the full tree).
    pub fn stats(&self) -> BvhStats {
        stats(&self.nodes)
    }
}

/// [`Bvh::stats`] of the tree `nodes`.
fn stats(nodes: &[Node]) -> BvhStats {
    let mut s = BvhStats {
        nodes: nodes.len(),
        leaves: 0,
        max_depth: 0,
        sah_cost: 0.0,
        max_leaf_size: 0,
    };
    let Some(root) = nodes.first() else {
        return s;
    };
    let root_area = root.bounds().area() as f64;
    let rel = |n: &Node| {
        if root_area > 0.0 {
            n.bounds().area() as f64 / root_area
        } else {
            1.0
        }
    };
    // Accumulate in f64: millions of small terms.
    let mut cost = 0.0f64;
    let mut stack = vec![(0usize, 0u32)];
    while let Some((i, depth)) = stack.pop() {
        let n = &nodes[i];
        if n.is_leaf() {
            s.leaves += 1;
            s.max_depth = s.max_depth.max(depth);
            s.max_leaf_size = s.max_leaf_size.max(n.count);
            cost += C_ISECT as f64 * n.count as f64 * rel(n);
        } else {
            cost += C_TRAV as f64 * rel(n);
            let c = n.left_first as usize;
            stack.push((c + 1, depth + 1));
            stack.push((c, depth + 1));
        }
    }
    s.sah_cost = cost as f32;
    s
}
