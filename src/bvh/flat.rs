//! Tiny scenes: a one-level tree of boxes over groups of eight triangles,
//! instead of the walk.
//!
//! For a scene of a few dozen triangles (the built-in Cornell box has 32) the
//! wide walk spends more on its control flow than on arithmetic: per ray it
//! opens about three nodes, sorts the lanes hit, pushes and pops, and
//! mispredicts several branches, to test some ten triangles. [`Flat`] instead
//! holds the triangles in groups of eight that lie close together
//! ([`Flat::new`]), and the groups' boxes side by side: a ray tests all the
//! boxes in one vector test ([`RayPrecomp::slab_lanes`]), then the groups
//! whose boxes it enters, each in one branch-free loop that the compiler
//! turns into 8-wide vector instructions. This is cheaper than the walk for
//! scenes of at most [`FLAT_MAX`] triangles, or [`FLAT_ANY_MAX`] for any-hit
//! queries (measured in BENCHMARKS.md) — where the build has 256-bit vectors
//! ([`USE_FLAT`]; the repository's `.cargo/config.toml` builds for the host
//! CPU). With the x86-64 baseline's 128-bit SSE the test of every triangle
//! that this replaced was slower than the walk, so there [`super::Bvh`]
//! never makes a `Flat`.
//!
//! Each lane computes the edge functions, `det` and the scaled `t` of
//! [`crate::geometry::intersect_triangle`] with the same operations in the
//! same order, and decides by sign bits where the scalar test compares
//! (`test_group`: the same decisions wherever a hit can follow); a lane with
//! an edge function of exactly zero is re-tested by that scalar test, with
//! its f64 recomputation.
//! So `t` and the barycentrics are those of the scalar test bit for bit; the
//! closest hit is the least `(t, position in tri_order)` of the triangles
//! the scalar test hits, whatever order the groups are tested in, where the
//! walk keeps, among triangles at exactly the same `t`, the first it visits.
//!
//! The group type is generic in its lane count: the wide tree's leaves
//! ([`super::wide::Tri8`]) hold their triangles in the same groups of 8 and
//! test them with the same loop ([`TriGroup::closest`], [`TriGroup::any`]).
//!
//! The GPU has no twin of this: testing every triangle in
//! `shaders/trace_bvh.glsl` gained nothing on lavapipe (BENCHMARKS.md).

use super::traverse::CULL_MARGIN;
use crate::geometry::{intersect_triangle, Aabb, RayPrecomp};
use glam::Vec3;

/// Triangles per group: one 256-bit vector per coordinate row.
pub const LANES: usize = 8;

/// The cost of testing one more group's box, relative to testing a group's
/// triangles, in [`Flat::new`]'s grouping: eight boxes take one vector test,
/// about half the work of one group of triangles.
const C_BOX: f32 = 1.0 / 16.0;

/// The cost of each [`GroupBoxes`] a ray tests, relative to testing a
/// group's triangles, in [`Flat::new`]'s grouping.
const C_BOXES: f32 = 0.5;

/// The most triangles a scene may have for [`super::Bvh::intersect`] to
/// test its groups instead of walking the tree. Measured single-thread
/// (`examples/flat_bench.rs`, BENCHMARKS.md "Since 8926113"): the flat test
/// takes 0.47–0.89× the 8-wide walk's time on every scene tried from 8 to
/// 256 triangles (the Cornell box's and the multi-light box's own rays, UV
/// spheres, random soups), and renders EmissiveStrengthTest (90 triangles)
/// 9–14 % faster. The limit is [`Flat::new`]'s clustering, which compares
/// every pair of groups at every merge and so grows with the cube of the
/// count: 0.4 ms for 64 triangles, 3.3 ms for 128, 26 ms for 256, 0.2 s
/// for 512 (best of five, this machine).
pub const FLAT_MAX: usize = 128;

/// The most triangles a scene may have for [`super::Bvh::occluder`] to test
/// its groups instead of walking the tree; the same as [`FLAT_MAX`] since
/// the groups have boxes (an any-hit query gained longer before, as it
/// stops at the first hit in any group while the walk must still reach one;
/// 0.46–0.67× the walk's time from 8 to 256 triangles).
pub const FLAT_ANY_MAX: usize = 128;

/// Whether this build makes [`Flat`]s: with 256-bit vectors a group is one
/// instruction per operation; with the x86-64 baseline's 128-bit SSE, two,
/// and there the test of every triangle that the boxed groups replaced lost
/// to the walk (not measured again since).
pub const USE_FLAT: bool = cfg!(target_feature = "avx2");

/// Up to `N` triangles at consecutive positions of `tri_order`, in SoA
/// order, `p[vertex][axis][lane]`: lane `i` is the triangle at position
/// `first + i`. Lanes past the last triangle are zero and not in `lanes`;
/// so is a triangle with two equal corners, which the watertight test never
/// hits (one edge function is then exactly zero and the other two exact
/// negatives of each other), and which would otherwise send its lane to the
/// scalar test on every ray. [`Flat`] keeps groups of [`LANES`]; the wide
/// tree's leaves ([`super::wide::Tri8`]) groups of 8.
#[derive(Clone, Debug, PartialEq)]
#[repr(C, align(64))]
pub struct TriGroup<const N: usize> {
    pub p: [[[f32; N]; 3]; 3],
    /// Position in `tri_order` of lane 0.
    pub first: u32,
    /// How many positions the group holds (lanes `0..len`), tested or not.
    pub len: u32,
    /// Bit mask of the lanes tested.
    pub lanes: u32,
}

/// A group of [`Flat`].
pub type FlatGroup = TriGroup<LANES>;

/// Every triangle of a scene, in groups of at most [`LANES`] that lie close
/// together, each with its bounding box ([`Flat::new`]).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Flat {
    /// The groups; their `first` is 0 and `pos` says where each lane is.
    pub groups: Vec<FlatGroup>,
    /// The position in `tri_order` of each group's lanes, ascending.
    pub pos: Vec<[u32; LANES]>,
    /// The groups' boxes, [`LANES`] groups per entry: group `g` is lane
    /// `g % LANES` of `boxes[g / LANES]`.
    pub boxes: Vec<GroupBoxes>,
}

/// Up to [`LANES`] boxes in SoA order, `lo[axis][lane]`; an unused lane has
/// `lo = hi = +∞`, which no ray enters.
#[derive(Clone, Debug, PartialEq)]
#[repr(C, align(64))]
pub struct GroupBoxes {
    pub lo: [[f32; LANES]; 3],
    pub hi: [[f32; LANES]; 3],
}

/// A closest hit of [`Flat::closest`]: position in `tri_order`, `t`, `b1`, `b2`.
pub type FlatHit = (usize, f32, f32, f32);

/// One group's per-lane results, before the division: a lane's `t` is
/// `t_scaled / det` and its barycentrics `v / det`, `w / det`, computed by
/// [`GroupHits::end`] only for the few lanes in `mask` (a vector division
/// of every lane cost more than the scalar ones of the candidates).
struct GroupHits<const N: usize> {
    t_scaled: [f32; N],
    det: [f32; N],
    v: [f32; N],
    w: [f32; N],
    /// Lanes that pass every test of the scalar one up to its division: a
    /// hit if the rounded `t` also lies in `0 < t < t_max`.
    mask: u32,
    /// Lanes tested with an edge function of exactly zero: the scalar test decides them.
    zero: u32,
}

impl<const N: usize> TriGroup<N> {
    /// The group of the triangles `corners(tri_order[pos])` at positions
    /// `first..first + ids.len()`, where `ids = tri_order[first..]` (at most `N`).
    pub fn new(corners: impl Fn(usize) -> [Vec3; 3], first: usize, ids: &[u32]) -> TriGroup<N> {
        assert!(ids.len() <= N && N <= 32);
        let mut p = [[[0.0f32; N]; 3]; 3];
        let mut lanes = 0;
        for (lane, &id) in ids.iter().enumerate() {
            let c = corners(id as usize);
            if c[0] != c[1] && c[1] != c[2] && c[2] != c[0] {
                lanes |= 1 << lane;
            }
            for (v, corner) in c.iter().enumerate() {
                for a in 0..3 {
                    p[v][a][lane] = corner[a];
                }
            }
        }
        TriGroup {
            p,
            first: first as u32,
            len: ids.len() as u32,
            lanes,
        }
    }

    /// The hit in this group with the least `t` in `0 < t < t_max` (the
    /// lowest position on ties).
    #[inline(always)]
    pub fn closest(&self, pre: &RayPrecomp, t_max: f32) -> Option<FlatHit> {
        let mut best = Closest::none(t_max);
        self.fold_closest(pre, &mut best);
        best.hit()
    }

    /// Folds this group's hits into `best`: a hit with `0 < t < best.t`
    /// replaces it, the lowest lane on ties (lanes ascending, `<`). Each
    /// candidate is kept or not by selects: whether a lane beats the hit so
    /// far is a coin flip the branch predictor lost about once per ray.
    #[inline(always)]
    fn fold_closest(&self, pre: &RayPrecomp, best: &mut Closest) {
        // Made here rather than returned from a helper, which copied the
        // 256 bytes of hits out (3.7 % of a Cornell-box sample, measured).
        let mut h = test_group(pre, self, best.t);
        h.rescue_zeros(pre, self, best.t);
        for lane in lanes_of(h.mask) {
            let (t, b1, b2) = h.end(lane);
            best.keep_if(
                (t > 0.0) & (t < best.t),
                (self.first as usize + lane, t, b1, b2),
            );
        }
    }

    /// [`TriGroup::fold_closest`] for a group whose lane `l` holds position
    /// `pos(l)`: each lane is tested against `bound` (at least `best.t`), and
    /// a hit replaces `best` if `t < t_max` and `(t, position)` is less.
    #[inline(always)]
    fn fold_at(
        &self,
        pre: &RayPrecomp,
        best: &mut Closest,
        pos: impl Fn(usize) -> usize,
        bound: f32,
        t_max: f32,
    ) {
        let mut h = test_group(pre, self, bound);
        h.rescue_zeros(pre, self, bound);
        for lane in lanes_of(h.mask) {
            let (t, b1, b2) = h.end(lane);
            let p = pos(lane);
            let less = (t < best.t) | ((t == best.t) & (p < best.pos));
            best.keep_if((t > 0.0) & (t < t_max) & less, (p, t, b1, b2));
        }
    }

    /// The lowest position in this group of a triangle hit with `0 < t < t_max`.
    #[inline(always)]
    pub fn any(&self, pre: &RayPrecomp, t_max: f32) -> Option<usize> {
        let mut h = test_group(pre, self, t_max);
        h.rescue_zeros(pre, self, t_max);
        lanes_of(h.mask)
            .find(|&l| h.hits(l, t_max))
            .map(|lane| self.first as usize + lane)
    }

    /// The corners of the triangle in `lane`.
    pub fn corners(&self, lane: usize) -> [Vec3; 3] {
        [0, 1, 2].map(|v| Vec3::new(self.p[v][0][lane], self.p[v][1][lane], self.p[v][2][lane]))
    }
}

impl Flat {
    /// The triangles `corners(tri_order[pos])`, grouped by `cluster` (below).
    pub fn new(corners: impl Fn(usize) -> [Vec3; 3], tri_order: &[u32]) -> Flat {
        let bounds: Vec<Aabb> = tri_order
            .iter()
            .map(|&id| {
                let mut b = Aabb::EMPTY;
                corners(id as usize).into_iter().for_each(|p| b.grow(p));
                b
            })
            .collect();
        let clusters = cluster(&bounds);
        let mut flat = Flat::default();
        for (g, members) in clusters.iter().enumerate() {
            let ids: Vec<u32> = members.iter().map(|&p| tri_order[p as usize]).collect();
            flat.groups.push(FlatGroup::new(&corners, 0, &ids));
            let mut pos = [u32::MAX; LANES];
            pos[..members.len()].copy_from_slice(members);
            flat.pos.push(pos);
            let b = members
                .iter()
                .fold(Aabb::EMPTY, |b, &p| b.union(&bounds[p as usize]));
            if g % LANES == 0 {
                flat.boxes.push(GroupBoxes {
                    lo: [[f32::INFINITY; LANES]; 3],
                    hi: [[f32::INFINITY; LANES]; 3],
                });
            }
            let boxes = flat.boxes.last_mut().expect("pushed above");
            for a in 0..3 {
                boxes.lo[a][g % LANES] = b.min[a];
                boxes.hi[a][g % LANES] = b.max[a];
            }
        }
        flat
    }

    /// The hit with the least `t` in `0 < t < t_max`, the lowest position on
    /// ties: of the triangles the scalar test [`intersect_triangle`] hits
    /// with this `t_max`, the least `(t, position)`, whatever order the
    /// groups are tested in: only the groups whose boxes the ray enters
    /// before the closest hit so far are tested (`CULL_MARGIN`'s few ulps of
    /// slack, as the walk does), in lane order. Each lane is
    /// tested against a bound with the same slack, so that no tie is lost to
    /// the rounding of the scaled test. (Testing every triangle of a scene
    /// of at most 32, 16 lanes at a time, rendered the Cornell box 1.5–2.5 %
    /// faster on one machine and 1.6–1.8 % slower on another, BENCHMARKS.md
    /// "Since f81dc60"; one way for every tiny scene is simpler.)
    #[inline]
    pub fn closest(&self, pre: &RayPrecomp, t_max: f32) -> Option<FlatHit> {
        let mut best = Closest::none(t_max);
        for (b, boxes) in self.boxes.iter().enumerate() {
            let (enter, hit) = pre.slab_lanes(&boxes.lo, &boxes.hi, t_max * CULL_MARGIN);
            for lane in lanes_of(bit_mask(hit)) {
                let cull = best.t * CULL_MARGIN;
                if enter[lane] <= cull {
                    let g = b * LANES + lane;
                    let bound = cull.min(t_max);
                    let pos = &self.pos[g];
                    self.groups[g].fold_at(pre, &mut best, |l| pos[l] as usize, bound, t_max);
                }
            }
        }
        best.hit()
    }

    /// The position of a triangle hit with `0 < t < t_max`, if any (not
    /// necessarily the closest, nor the lowest position).
    #[inline]
    pub fn any(&self, pre: &RayPrecomp, t_max: f32) -> Option<usize> {
        for (b, boxes) in self.boxes.iter().enumerate() {
            let (_, hit) = pre.slab_lanes(&boxes.lo, &boxes.hi, t_max * CULL_MARGIN);
            for lane in lanes_of(bit_mask(hit)) {
                let g = b * LANES + lane;
                if let Some(l) = self.groups[g].any(pre, t_max) {
                    return Some(self.pos[g][l] as usize);
                }
            }
        }
        None
    }
}

/// The triangles (bounds `bounds[pos]`) in groups of at most [`LANES`]
/// positions (each ascending; the groups by their first position): a greedy
/// bottom-up clustering that minimises the expected cost of a ray's tests.
/// A ray through the scene enters a box with a probability about
/// proportional to its surface area (the surface area heuristic), so a
/// group costs its box's area over the scene's (its triangle test) plus
/// [`C_BOX`] (its box test), and each vector of [`LANES`] boxes
/// [`C_BOXES`]. Starting from one group per triangle, the pair whose merge
/// lowers that sum most is merged while some merge lowers it (ties to the
/// lowest pair).
///
/// The built-in Cornell box gets eight groups, one vector of boxes: four
/// sides of the tall block; the short block's top and three sides; the
/// tall block's top; each wall alone, but the ceiling with the light and
/// the floor with the short block's last side. A wall's box is its
/// rectangle, so a ray from inside enters only the wall it ends on and the
/// blocks it passes: 1.1 groups per camera ray, 1.6 per bounce ray and 1.1
/// per shadow ray, against four groups' worth of lanes before.
fn cluster(bounds: &[Aabb]) -> Vec<Vec<u32>> {
    let root = bounds.iter().fold(Aabb::EMPTY, |a, b| a.union(b));
    let scale = match root.area() {
        a if a > 0.0 && a.is_finite() => 1.0 / a,
        _ => 1.0,
    };
    let mut groups: Vec<(Aabb, Vec<u32>)> = bounds
        .iter()
        .enumerate()
        .map(|(p, b)| (*b, vec![p as u32]))
        .collect();
    let vectors = |g: usize| g.div_ceil(LANES) as f32 * C_BOXES;
    loop {
        let fewer = vectors(groups.len()) - vectors(groups.len() - 1);
        let mut best: Option<(f32, usize, usize)> = None;
        for i in 0..groups.len() {
            for j in i + 1..groups.len() {
                let ((bi, mi), (bj, mj)) = (&groups[i], &groups[j]);
                if mi.len() + mj.len() > LANES {
                    continue;
                }
                let gain = (bi.area() + bj.area() - bi.union(bj).area()) * scale + C_BOX + fewer;
                if gain > 0.0 && best.is_none_or(|(g, _, _)| gain > g) {
                    best = Some((gain, i, j));
                }
            }
        }
        let Some((_, i, j)) = best else { break };
        let (bj, mj) = groups.remove(j);
        let (bi, mi) = &mut groups[i];
        *bi = bi.union(&bj);
        mi.extend(mj);
        mi.sort_unstable();
    }
    let mut clusters: Vec<Vec<u32>> = groups.into_iter().map(|(_, m)| m).collect();
    clusters.sort_unstable_by_key(|m| m[0]);
    clusters
}

/// The closest hit so far of [`TriGroup::fold_closest`]: `t` is the bound a
/// hit must beat, `pos` is `usize::MAX` while there is none.
#[derive(Clone, Copy)]
struct Closest {
    t: f32,
    pos: usize,
    b1: f32,
    b2: f32,
}

impl Closest {
    #[inline(always)]
    fn none(t_max: f32) -> Closest {
        Closest {
            t: t_max,
            pos: usize::MAX,
            b1: 0.0,
            b2: 0.0,
        }
    }

    /// `(pos, t, b1, b2)` in place of the hit so far where `better`, by a
    /// select per field (no branch).
    #[inline(always)]
    fn keep_if(&mut self, better: bool, (pos, t, b1, b2): FlatHit) {
        use std::hint::select_unpredictable as pick;
        self.t = pick(better, t, self.t);
        self.pos = pick(better, pos, self.pos);
        self.b1 = pick(better, b1, self.b1);
        self.b2 = pick(better, b2, self.b2);
    }

    #[inline(always)]
    fn hit(self) -> Option<FlatHit> {
        (self.pos != usize::MAX).then_some((self.pos, self.t, self.b1, self.b2))
    }
}

impl<const N: usize> GroupHits<N> {
    /// The end of the scalar test in `lane`, its division: `(t, b1, b2)`.
    /// A hit if the rounded `t` lies in `0 < t < t_max`.
    #[inline(always)]
    fn end(&self, lane: usize) -> (f32, f32, f32) {
        let inv_det = 1.0 / self.det[lane];
        let t = self.t_scaled[lane] * inv_det;
        (t, self.v[lane] * inv_det, self.w[lane] * inv_det)
    }

    /// Whether the rounded `t` of `lane` lies in `0 < t < t_max`.
    #[inline(always)]
    fn hits(&self, lane: usize, t_max: f32) -> bool {
        let (t, _, _) = self.end(lane);
        t > 0.0 && t < t_max
    }

    /// [`GroupHits::rescue`] where some lane needs it.
    #[inline(always)]
    fn rescue_zeros(&mut self, pre: &RayPrecomp, g: &TriGroup<N>, t_max: f32) {
        if self.zero != 0 {
            self.rescue(pre, g, t_max);
        }
    }

    /// Replaces the lanes with a zero edge function by the scalar test's
    /// answer, stored with `det = 1` so that [`GroupHits::end`] returns it
    /// unchanged (`x / 1 = x·1 = x` exactly).
    #[cold]
    fn rescue(&mut self, pre: &RayPrecomp, g: &TriGroup<N>, t_max: f32) {
        for lane in lanes_of(self.zero) {
            let [p0, p1, p2] = g.corners(lane);
            match intersect_triangle(pre, p0, p1, p2, t_max) {
                Some(s) => {
                    self.mask |= 1 << lane;
                    (self.t_scaled[lane], self.det[lane]) = (s.t, 1.0);
                    (self.v[lane], self.w[lane]) = (s.b1, s.b2);
                }
                None => self.mask &= !(1 << lane),
            }
        }
    }
}

/// The set bits of `mask`, ascending.
#[inline(always)]
fn lanes_of(mut mask: u32) -> impl Iterator<Item = usize> {
    std::iter::from_fn(move || {
        (mask != 0).then(|| {
            let lane = mask.trailing_zeros() as usize;
            mask &= mask - 1;
            lane
        })
    })
}

/// Lane `i`'s flag as bit `i`. Packed bit by bit, the flags cost some thirty
/// instructions per mask (the compiler extracts every byte); here each eight
/// flags, as bytes of 0 or 1, are gathered into one byte by a multiply whose
/// partial products `bᵢ·2^(8i + 7k + 7)` all fall on distinct bits, so no
/// carry disturbs the top byte, where `k = 7 − i` puts `bᵢ` at bit `56 + i`.
/// (Vector code that makes the mask directly, such as a 16-lane compare,
/// brings 512-bit instructions into the loop, and on this machine they slow
/// every vector instruction around them: −10 to −20 %, measured.)
#[inline(always)]
pub(crate) fn bit_mask<const N: usize>(flags: [bool; N]) -> u32 {
    const GATHER: u64 = 0x0102_0408_1020_4080;
    // Every caller has eight lanes: the groups, the wide nodes, the boxes.
    const { assert!(N == 8) };
    let bytes: [u8; 8] = std::array::from_fn(|i| u8::from(flags[i]));
    (u64::from_le_bytes(bytes).wrapping_mul(GATHER) >> 56) as u32
}

/// The watertight test of [`intersect_triangle`] in every lane of `g`, the
/// same arithmetic in the same order, written lane by lane without branches
/// so that the compiler vectorises the loop. The decisions take 18 vector
/// operations per eight lanes where the scalar test's comparisons took 31
/// (Cornell box 128², 32 spp, one thread: +6 %, BENCHMARKS.md "Since
/// fbe3372").
#[inline(always)]
fn test_group<const N: usize>(pre: &RayPrecomp, g: &TriGroup<N>, t_max: f32) -> GroupHits<N> {
    let (kx, ky, kz) = (pre.kx, pre.ky, pre.kz);
    let o = pre.origin.to_array();
    let (ox, oy, oz) = (o[kx], o[ky], o[kz]);
    let (sx, sy, sz) = (pre.sx, pre.sy, pre.sz);
    let p = &g.p;
    let (p0x, p0y, p0z) = (&p[0][kx], &p[0][ky], &p[0][kz]);
    let (p1x, p1y, p1z) = (&p[1][kx], &p[1][ky], &p[1][kz]);
    let (p2x, p2y, p2z) = (&p[2][kx], &p[2][ky], &p[2][kz]);
    let mut on_edge = [false; N];
    let mut hit = [false; N];
    let mut t_scaled = [0.0; N];
    let mut dets = [0.0; N];
    let mut vs = [0.0; N];
    let mut ws = [0.0; N];
    for i in 0..N {
        let (az, bz, cz) = (p0z[i] - oz, p1z[i] - oz, p2z[i] - oz);
        let ax = (p0x[i] - ox) - sx * az;
        let ay = (p0y[i] - oy) - sy * az;
        let bx = (p1x[i] - ox) - sx * bz;
        let by = (p1y[i] - oy) - sy * bz;
        let cx = (p2x[i] - ox) - sx * cz;
        let cy = (p2y[i] - oy) - sy * cz;
        let u = cx * by - cy * bx;
        let v = ax * cy - ay * cx;
        let w = bx * ay - by * ax;
        on_edge[i] = (u == 0.0) | (v == 0.0) | (w == 0.0);
        // The scalar test's decisions in fewer operations, exact for every
        // lane with no zero edge function (the others go to the scalar test:
        // `rescue`). There the three are non-zero, so "some u < 0 and some
        // u > 0" is "the sign bits differ", and `det`, a sum of three of one
        // sign, is not zero. Its sign folded into `ts` and the range, the
        // two range tests of either sign become one: `ts·sgn(det) ≤ 0` or
        // `> t_max·|det|` (`t_max·|det| = |t_max·det|` exactly). A lane
        // whose edge function or `det` is NaN may pass either way: its `t`
        // is NaN, which the end's `0 < t < t_max` rejects, as the scalar
        // test's does.
        let (ub, vb, wb) = (u.to_bits(), v.to_bits(), w.to_bits());
        let mixed = ((ub ^ vb) | (ub ^ wb)) >> 31 != 0;
        let det = u + v + w;
        let ts = u * (sz * az) + v * (sz * bz) + w * (sz * cz);
        let ts_signed = f32::from_bits(ts.to_bits() ^ (det.to_bits() & 0x8000_0000));
        let behind = (ts_signed <= 0.0) | (ts_signed > t_max * det.abs());
        hit[i] = !(mixed | behind);
        t_scaled[i] = ts;
        dets[i] = det;
        vs[i] = v;
        ws[i] = w;
    }
    let (mask, zero) = (bit_mask(hit), bit_mask(on_edge));
    GroupHits {
        t_scaled,
        det: dets,
        v: vs,
        w: ws,
        mask: mask & g.lanes,
        zero: zero & g.lanes,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::Ray;
    use crate::sampling::rng::SeqRng;

    type Tri = [Vec3; 3];

    fn v3(r: &mut SeqRng) -> Vec3 {
        Vec3::new(r.next_f32(), r.next_f32(), r.next_f32())
    }

    /// Random triangles, axis-aligned unit quads sharing edges and vertices
    /// (edge functions exactly zero for rays through them), triangles with
    /// two equal corners and collinear ones: `n` in all.
    fn scene(n: usize, seed: u32) -> Vec<Tri> {
        let mut r = SeqRng::new(11, seed);
        (0..n)
            .map(|i| match i % 5 {
                0 | 1 => {
                    let c = v3(&mut r);
                    let mut o = || (v3(&mut r) - 0.5) * 0.6;
                    [c + o(), c + o(), c + o()]
                }
                2 | 3 => {
                    let (x, y) = ((i / 5 % 3) as f32 * 0.5, (i / 15) as f32 * 0.5);
                    let z = (i % 2) as f32 * 0.5;
                    let [a, b, c, d] = [(0.0, 0.0), (0.5, 0.0), (0.5, 0.5), (0.0, 0.5)]
                        .map(|(u, v)| Vec3::new(x + u, y + v, z));
                    if i % 5 == 2 {
                        [a, b, c]
                    } else {
                        [a, c, d]
                    }
                }
                _ if i % 2 == 0 => {
                    let a = v3(&mut r);
                    [a, v3(&mut r), a]
                }
                _ => {
                    let (a, b) = (v3(&mut r), v3(&mut r));
                    [a, b, 0.5 * (a + b)]
                }
            })
            .collect()
    }

    /// Random rays, and rays from random points through corners and edge
    /// midpoints, some along the axes, some with a finite `t_max`.
    fn rays(tris: &[Tri], n: usize, seed: u32) -> Vec<Ray> {
        let mut r = SeqRng::new(12, seed);
        (0..n)
            .map(|i| {
                let mut origin = v3(&mut r) * 2.0 - 0.5;
                let t = tris[(r.next_f32() * tris.len() as f32) as usize % tris.len()];
                let target = match i % 4 {
                    0 => t[i % 3],
                    1 => 0.5 * (t[0] + t[1]),
                    2 => origin + v3(&mut r) - 0.5,
                    _ => {
                        origin = t[0] + Vec3::Z;
                        t[0]
                    }
                };
                let dir = if target == origin {
                    Vec3::X
                } else {
                    target - origin
                };
                let t_max = if i % 3 == 0 {
                    r.next_f32() * 2.0
                } else {
                    f32::INFINITY
                };
                Ray { origin, dir, t_max }
            })
            .collect()
    }

    /// The scalar test, with the ray's `t_max`, of every triangle in
    /// `order`: the hit with the least `(t, position)`, and every position hit.
    fn brute(tris: &[Tri], order: &[u32], ray: &Ray) -> (Option<FlatHit>, Vec<usize>) {
        let pre = RayPrecomp::new(ray);
        let mut best: Option<FlatHit> = None;
        let mut hit = Vec::new();
        for (pos, &id) in order.iter().enumerate() {
            let [p0, p1, p2] = tris[id as usize];
            if let Some(h) = intersect_triangle(&pre, p0, p1, p2, ray.t_max) {
                hit.push(pos);
                if best.is_none_or(|b| h.t < b.1) {
                    best = Some((pos, h.t, h.b1, h.b2));
                }
            }
        }
        (best, hit)
    }

    fn bits(h: Option<FlatHit>) -> Option<(usize, [u32; 3])> {
        h.map(|(pos, t, b1, b2)| (pos, [t, b1, b2].map(f32::to_bits)))
    }

    /// Asserts that `flat`'s closest hit of `ray` is [`brute`]'s, and that
    /// its any hit is one that `brute` finds (none if it finds none);
    /// returns the ray's set-up, the closest hit and the positions hit.
    fn flat_agrees(
        flat: &Flat,
        tris: &[Tri],
        order: &[u32],
        ray: &Ray,
    ) -> (RayPrecomp, Option<FlatHit>, Vec<usize>) {
        let pre = RayPrecomp::new(ray);
        let (closest, hit) = brute(tris, order, ray);
        assert_eq!(
            bits(flat.closest(&pre, ray.t_max)),
            bits(closest),
            "{ray:?}"
        );
        match flat.any(&pre, ray.t_max) {
            Some(pos) => assert!(hit.contains(&pos), "{pos} not hit: {ray:?}"),
            None => assert!(hit.is_empty(), "{hit:?} hit: {ray:?}"),
        }
        (pre, closest, hit)
    }

    /// Every position in exactly one lane of `flat`, that lane holding its
    /// triangle, inside its group's box; no group over [`LANES`].
    fn check_groups(flat: &Flat, tris: &[Tri], order: &[u32]) {
        let mut seen = vec![0; order.len()];
        for (g, group) in flat.groups.iter().enumerate() {
            let n = group.len as usize;
            assert!((1..=LANES).contains(&n));
            let boxes = &flat.boxes[g / LANES];
            for lane in 0..n {
                let pos = flat.pos[g][lane] as usize;
                seen[pos] += 1;
                let corners = tris[order[pos] as usize];
                assert_eq!(group.corners(lane), corners);
                for p in corners {
                    for a in 0..3 {
                        assert!(boxes.lo[a][g % LANES] <= p[a] && p[a] <= boxes.hi[a][g % LANES]);
                    }
                }
            }
            assert!(flat.pos[g][..n].is_sorted());
        }
        assert!(seen.iter().all(|&k| k == 1), "{seen:?}");
        assert_eq!(flat.boxes.len(), flat.groups.len().div_ceil(LANES));
    }

    #[test]
    fn flat_test_is_the_scalar_test_over_every_triangle() {
        let (mut hits, mut rescued, mut rescued8) = (0, 0, 0);
        for (n, seed) in [
            (1, 1),
            (5, 2),
            (16, 3),
            (17, 4),
            (32, 5),
            (45, 6),
            (64, 7),
            (100, 8),
            (128, 9),
        ] {
            let tris = scene(n, seed);
            // A permutation, as `tri_order` is (7 is prime to every `n` here).
            let order: Vec<u32> = (0..n as u32).map(|i| (i * 7 + 3) % n as u32).collect();
            let mut sorted = order.clone();
            sorted.sort_unstable();
            assert!(sorted.iter().copied().eq(0..n as u32), "n = {n}");
            let flat = Flat::new(|i| tris[i], &order);
            check_groups(&flat, &tris, &order);
            // The wide tree's leaf groups: 8 lanes, one after the other.
            let eights: Vec<TriGroup<8>> = order
                .chunks(8)
                .enumerate()
                .map(|(g, ids)| TriGroup::new(|i| tris[i], 8 * g, ids))
                .collect();
            for ray in rays(&tris, 3000, seed) {
                let (pre, closest, hit) = flat_agrees(&flat, &tris, &order, &ray);
                let mut t_max = ray.t_max;
                let mut best = None;
                for g in &eights {
                    if let Some(h) = g.closest(&pre, t_max) {
                        (t_max, best) = (h.1, Some(h));
                    }
                }
                assert_eq!(bits(best), bits(closest), "8 lanes: {ray:?}");
                let any8 = eights.iter().find_map(|g| g.any(&pre, ray.t_max));
                assert_eq!(any8, hit.first().copied(), "8 lanes: {ray:?}");
                hits += closest.is_some() as usize;
                rescued += flat
                    .groups
                    .iter()
                    .filter(|g| test_group(&pre, g, ray.t_max).zero != 0)
                    .count();
                rescued8 += eights
                    .iter()
                    .filter(|g| test_group(&pre, g, ray.t_max).zero != 0)
                    .count();
            }
            // Every position is held once, tested or not.
            for g in &eights {
                for lane in 0..g.len as usize {
                    let id = order[g.first as usize + lane] as usize;
                    assert_eq!(g.corners(lane), tris[id]);
                }
            }
        }
        // The rays must reach both paths: vector lanes and the scalar rescue.
        assert!(hits > 5000, "{hits} hits");
        assert!(rescued > 500, "{rescued} groups rescued");
        assert!(rescued8 > 500, "{rescued8} groups of 8 rescued");
    }

    /// Coordinates whose edge functions, `det` or scaled `t` overflow to
    /// ±inf or NaN, or underflow towards zero: the vector lanes' sign tests
    /// must still agree with the scalar test's comparisons wherever a hit
    /// could follow.
    #[test]
    fn flat_test_is_the_scalar_test_at_extreme_scales() {
        const SCALES: [f32; 8] = [1e-12, 1e-13, 1e12, 1e13, 3e19, 1e25, 1e30, 3e38];
        let (mut non_finite, mut hits) = (0, [0; SCALES.len()]);
        for (k, scale) in SCALES.into_iter().enumerate() {
            let tris: Vec<Tri> = scene(32, 20 + k as u32)
                .into_iter()
                .map(|t| t.map(|p| p * scale))
                .collect();
            let order: Vec<u32> = (0..32).collect();
            let flat = Flat::new(|i| tris[i], &order);
            for ray in rays(&tris, 2000, 30 + k as u32) {
                // The same direction from the scaled origin reaches the
                // scaled targets, at `t` scaled alike.
                let ray = Ray {
                    origin: ray.origin * scale,
                    dir: ray.dir,
                    t_max: ray.t_max * scale,
                };
                let (pre, closest, _) = flat_agrees(&flat, &tris, &order, &ray);
                hits[k] += usize::from(closest.is_some());
                for g in &flat.groups {
                    let h = test_group(&pre, g, ray.t_max);
                    non_finite += (0..LANES)
                        .filter(|&l| g.lanes >> l & 1 == 1)
                        .filter(|&l| !(h.det[l].is_finite() && h.v[l].is_finite()))
                        .count();
                }
            }
        }
        // The overflow must be reached, and hits found up to 3e19 (beyond,
        // every `t` overflows and neither test finds any).
        assert!(non_finite > 1000, "{non_finite} non-finite lanes");
        assert!(
            hits[..5].iter().all(|&h| h > 100),
            "hits per scale: {hits:?}"
        );
    }

    #[test]
    fn bit_mask_puts_lane_i_at_bit_i() {
        for m in 0..=u8::MAX as u32 {
            let flags: [bool; 8] = std::array::from_fn(|i| m >> i & 1 == 1);
            assert_eq!(bit_mask(flags), m);
        }
    }

    #[test]
    fn triangles_with_two_equal_corners_are_left_out() {
        let (a, b) = (Vec3::ZERO, Vec3::X);
        let tris = [[a, b, Vec3::Y], [a, a, b], [a, b, b], [b, a, b], [a, a, a]];
        let flat = Flat::new(|i| tris[i], &[0, 1, 2, 3, 4]);
        for (g, group) in flat.groups.iter().enumerate() {
            for lane in 0..group.len as usize {
                let tested = group.lanes >> lane & 1 == 1;
                assert_eq!(tested, flat.pos[g][lane] == 0, "group {g}, lane {lane}");
            }
        }
    }
}
