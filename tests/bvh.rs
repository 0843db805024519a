//! BVH tests: traversal against brute force, structural invariants,
//! determinism across thread counts, and SAH quality against a median split.

mod common;

use glam::Vec3;
use hemi::bvh::{Bvh, Hit, Node, C_ISECT, C_TRAV};
use hemi::geometry::{intersect_triangle, Aabb, Ray, RayPrecomp};
use hemi::sampling::rng::SeqRng;

type Tri = [Vec3; 3];

fn v3(r: &mut SeqRng) -> Vec3 {
    Vec3::new(r.next_f32(), r.next_f32(), r.next_f32())
}

/// `n` triangles with vertices around random centres in `[0, 1)^3`, of size `size`.
fn soup(n: usize, size: f32, seed: u32) -> Vec<Tri> {
    let mut r = SeqRng::new(1, seed);
    (0..n)
        .map(|_| {
            let c = v3(&mut r);
            let mut o = || (v3(&mut r) - 0.5) * size;
            [c + o(), c + o(), c + o()]
        })
        .collect()
}

/// Long, nearly collinear triangles.
fn slivers(n: usize, seed: u32) -> Vec<Tri> {
    let mut r = SeqRng::new(2, seed);
    (0..n)
        .map(|_| {
            let a = v3(&mut r);
            let b = v3(&mut r);
            let m = 0.5 * (a + b) + (v3(&mut r) - 0.5) * 1e-4;
            [a, b, m]
        })
        .collect()
}

/// Axis-aligned unit-grid quads (two triangles each) in planes x = i, y = j, z = k:
/// many hits exactly on box faces and shared edges.
fn axis_grid(n: i32) -> Vec<Tri> {
    let mut tris = Vec::new();
    for i in 0..n {
        for j in 0..n {
            let (a, b) = (i as f32, j as f32);
            for axis in 0..3 {
                let p = |u: f32, v: f32| {
                    let w = ((i + j) % n) as f32;
                    match axis {
                        0 => Vec3::new(w, u, v),
                        1 => Vec3::new(u, w, v),
                        _ => Vec3::new(u, v, w),
                    }
                };
                tris.push([p(a, b), p(a + 1.0, b), p(a + 1.0, b + 1.0)]);
                tris.push([p(a, b), p(a + 1.0, b + 1.0), p(a, b + 1.0)]);
            }
        }
    }
    tris
}

fn bounds(tris: &[Tri]) -> Aabb {
    let mut b = Aabb::EMPTY;
    for t in tris {
        for &p in t {
            b.grow(p);
        }
    }
    b
}

/// Random rays for a scene with bounds `b`: inside and outside origins, random
/// and axis-aligned directions (zero components), origins exactly on the faces
/// of the root box and of other nodes' boxes, finite and infinite `t_max`.
fn rays(bvh: &Bvh, b: Aabb, n: usize, seed: u32) -> Vec<Ray> {
    let mut r = SeqRng::new(3, seed);
    let ext = b.diagonal().max(Vec3::splat(1e-3));
    let axis_dirs = [
        Vec3::X,
        -Vec3::X,
        Vec3::Y,
        -Vec3::Y,
        Vec3::Z,
        -Vec3::Z,
        Vec3::new(1.0, 1.0, 0.0),
        Vec3::new(0.0, -1.0, 1.0),
        Vec3::new(-1.0, 0.0, 1.0),
    ];
    (0..n)
        .map(|i| {
            let u = v3(&mut r);
            let mut origin = match i % 3 {
                0 => b.min + u * ext,                     // inside
                1 => b.min - ext + u * 3.0 * ext,         // around
                _ => b.center() + (u - 0.5) * 10.0 * ext, // far
            };
            let mut dir = if i % 4 == 0 {
                axis_dirs[(r.next_f32() * axis_dirs.len() as f32) as usize % axis_dirs.len()]
            } else {
                v3(&mut r) * 2.0 - 1.0
            };
            if dir == Vec3::ZERO {
                dir = Vec3::X;
            }
            if i % 5 == 0 && !bvh.nodes.is_empty() {
                // Snap one coordinate onto a face of some node's box.
                let k = (r.next_f32() * bvh.nodes.len() as f32) as usize % bvh.nodes.len();
                let node = &bvh.nodes[k];
                let axis = i % 3;
                origin[axis] = if r.next_f32() < 0.5 {
                    node.min[axis]
                } else {
                    node.max[axis]
                };
            }
            if i % 7 == 0 {
                // Rays towards a triangle vertex / edge midpoint, hitting exactly edges.
                let tris = &bvh.binary().tris;
                let t = &tris[(r.next_f32() * tris.len() as f32) as usize % tris.len()];
                let target = if i % 2 == 0 {
                    t[0]
                } else {
                    0.5 * (t[1] + t[2])
                };
                if target != origin {
                    dir = target - origin;
                }
            }
            let t_max = if i % 6 == 0 {
                r.next_f32() * 2.0 * ext.length()
            } else {
                f32::INFINITY
            };
            Ray { origin, dir, t_max }
        })
        .collect()
}

fn brute_closest(tris: &[Tri], ray: &Ray) -> Option<(u32, f32)> {
    let pre = RayPrecomp::new(ray);
    let mut closest = ray.t_max;
    let mut best = None;
    for (i, t) in tris.iter().enumerate() {
        if let Some(h) = intersect_triangle(&pre, t[0], t[1], t[2], closest) {
            closest = h.t;
            best = Some((i as u32, h.t));
        }
    }
    best
}

fn brute_any(tris: &[Tri], ray: &Ray) -> bool {
    let pre = RayPrecomp::new(ray);
    tris.iter()
        .any(|t| intersect_triangle(&pre, t[0], t[1], t[2], ray.t_max).is_some())
}

/// Checks every ray against brute force; returns the number of hits.
fn check_against_brute(tris: &[Tri], n_rays: usize, seed: u32) -> usize {
    let bvh = Bvh::build(tris);
    check_structure(&bvh, tris);
    let mut hits = 0;
    for (k, ray) in rays(&bvh, bounds(tris), n_rays, seed).iter().enumerate() {
        let got = bvh.intersect(ray);
        let want = brute_closest(tris, ray);
        match (got, want) {
            (None, None) => {}
            (Some(h), Some((wi, wt))) => {
                hits += 1;
                assert_eq!(
                    h.t, wt,
                    "ray {k} {ray:?}: t differs (bvh tri {} vs brute {wi})",
                    h.tri
                );
                // Same triangle, or a tie: the BVH's triangle has exactly the same t.
                let t = &tris[h.tri as usize];
                let re = intersect_triangle(&RayPrecomp::new(ray), t[0], t[1], t[2], ray.t_max)
                    .expect("reported triangle must be hit");
                assert_eq!(re.t, wt, "ray {k}: tri {} vs {wi}", h.tri);
                assert_eq!((re.b1, re.b2), (h.b1, h.b2), "ray {k}: barycentrics");
            }
            (g, w) => panic!("ray {k} {ray:?}: bvh {g:?} vs brute {w:?}"),
        }
        assert_eq!(
            bvh.occluded(ray),
            brute_any(tris, ray),
            "ray {k} {ray:?}: occluded"
        );
        assert_eq!(bvh.occluded(ray), want.is_some());
        // The binary walk (the GPU's) and the wide walk (which `intersect`
        // skips for a tiny scene, testing every triangle: `hemi::bvh::flat`)
        // find the same: the same t and, off exact ties, the same triangle
        // and barycentrics.
        type Walks = (fn(&Bvh, &Ray) -> Option<Hit>, fn(&Bvh, &Ray) -> Option<u32>);
        let walks: [(&str, Walks); 2] = [
            ("binary", (Bvh::intersect_binary, Bvh::occluder_binary)),
            ("wide", (Bvh::intersect_wide, Bvh::occluder_wide)),
        ];
        for (name, (closest, any)) in walks {
            let walked = closest(&bvh, ray);
            assert_eq!(
                walked.map(|h| h.t),
                got.map(|h| h.t),
                "ray {k}: {name} walk t"
            );
            if let (Some(w), Some(g)) = (walked, got) {
                if w.tri == g.tri {
                    assert_eq!((w.b1, w.b2), (g.b1, g.b2), "ray {k}: {name} barycentrics");
                }
            }
            assert_eq!(
                any(&bvh, ray).is_some(),
                want.is_some(),
                "ray {k}: {name} occluded"
            );
        }
    }
    hits
}

/// The wide tree's invariants: every leaf position in exactly one group
/// lane, group lanes holding `by_pos` (the triangles in `tri_order` order),
/// every lane's box containing its subtree's triangles, unused lanes empty
/// (`+∞` boxes).
fn check_wide(bvh: &Bvh, by_pos: &[Tri]) {
    use hemi::bvh::wide::WIDTH;
    let w = &bvh.wide;
    let n = by_pos.len();
    if n == 0 {
        assert!(w.nodes.is_empty() && w.tris.is_empty());
        return;
    }
    let mut covered = vec![0u32; n];
    let mut reached = vec![false; w.nodes.len()];
    let mut stack = vec![0usize];
    reached[0] = true;
    while let Some(i) = stack.pop() {
        let node = &w.nodes[i];
        for lane in 0..WIDTH {
            let b = Aabb {
                min: Vec3::new(node.lo[0][lane], node.lo[1][lane], node.lo[2][lane]),
                max: Vec3::new(node.hi[0][lane], node.hi[1][lane], node.hi[2][lane]),
            };
            if b.min.x == f32::INFINITY {
                assert_eq!(
                    b.max,
                    Vec3::INFINITY,
                    "wide node {i} lane {lane}: unused lane"
                );
                continue;
            }
            let (child, count) = (node.child[lane] as usize, node.count[lane] as usize);
            if count == 0 {
                assert!(
                    child > i && !reached[child],
                    "wide node {i} lane {lane}: child {child}"
                );
                reached[child] = true;
                let c = &w.nodes[child];
                for a in 0..3 {
                    for l in (0..WIDTH).filter(|&l| c.lo[0][l] != f32::INFINITY) {
                        assert!(b.min[a] <= c.lo[a][l] && c.hi[a][l] <= b.max[a]);
                    }
                }
                stack.push(child);
                continue;
            }
            let group = hemi::bvh::wide::GROUP as usize;
            let groups = &w.tris[child..child + count.div_ceil(group)];
            assert_eq!(groups.iter().map(|g| g.len as usize).sum::<usize>(), count);
            for g in groups {
                assert!(g.len as usize <= group);
                assert_eq!(g.lanes & !((1u32 << g.len) - 1), 0, "lanes past len");
                for l in 0..g.len as usize {
                    let k = g.first as usize + l;
                    covered[k] += 1;
                    let t = by_pos[k];
                    assert_eq!(g.corners(l), t, "group lane {l} vs tris[{k}]");
                    // Left untested only where the test can never hit: two equal corners.
                    let tested = t[0] != t[1] && t[1] != t[2] && t[2] != t[0];
                    assert_eq!(g.lanes >> l & 1 == 1, tested, "lane {l} of tris[{k}]");
                    assert!(
                        contains(&b, &bounds(&[t])),
                        "wide node {i} lane {lane} vs slot {k}"
                    );
                }
            }
        }
    }
    assert!(reached.iter().all(|&r| r), "unused wide nodes");
    assert!(
        covered.iter().all(|&c| c == 1),
        "leaf slot not in exactly one group"
    );
}

fn contains(outer: &Aabb, inner: &Aabb) -> bool {
    outer.min.cmple(inner.min).all() && outer.max.cmpge(inner.max).all()
}

/// Structural invariants of both trees, the one built and the full one
/// ([`Bvh::binary`]), and of the wide tree.
fn check_structure(bvh: &Bvh, tris: &[Tri]) {
    let by_pos = check_tree("built", &bvh.nodes, &bvh.tri_order, tris);
    let s = bvh.stats();
    assert!(
        s.max_leaf_size <= hemi::bvh::wide::GROUP,
        "built: leaf of {}",
        s.max_leaf_size
    );
    let b = bvh.binary();
    let full = check_tree("full", &b.nodes, &b.tri_order, tris);
    assert_eq!(b.tris, full, "Binary::tris in its leaf order");
    assert!(b.stats().max_leaf_size <= 8 || tris.len() <= 8);
    check_wide(bvh, &by_pos);
}

/// One binary tree's invariants: permutation, containment, index ranges,
/// adjacency, full use. Returns the triangles in `tri_order` order.
fn check_tree(name: &str, nodes: &[Node], tri_order: &[u32], tris: &[Tri]) -> Vec<Tri> {
    let n = tris.len();
    assert_eq!(tri_order.len(), n, "{name}");
    let mut seen = vec![false; n];
    for &i in tri_order {
        assert!(!seen[i as usize], "{name}: triangle {i} twice in tri_order");
        seen[i as usize] = true;
    }
    assert!(
        seen.iter().all(|&s| s),
        "{name}: triangle missing from tri_order"
    );
    let by_pos: Vec<Tri> = tri_order.iter().map(|&i| tris[i as usize]).collect();
    if n == 0 {
        assert!(nodes.is_empty(), "{name}");
        return by_pos;
    }
    assert!(nodes.len() < 2 * n, "{name}");
    // Walk from the root; every node must be reached exactly once and every
    // triangle slot covered by exactly one leaf.
    let mut reached = vec![false; nodes.len()];
    let mut covered = vec![0u32; n];
    let mut stack = vec![0usize];
    reached[0] = true;
    while let Some(i) = stack.pop() {
        let node: &Node = &nodes[i];
        let b = node.bounds();
        if node.is_leaf() {
            let (f, c) = (node.left_first as usize, node.count as usize);
            assert!(f + c <= n, "{name}: leaf {i} out of range");
            for (k, cov) in covered.iter_mut().enumerate().skip(f).take(c) {
                *cov += 1;
                let tb = bounds(&[by_pos[k]]);
                assert!(
                    contains(&b, &tb),
                    "{name}: leaf {i} does not contain triangle slot {k}"
                );
            }
        } else {
            let c = node.left_first as usize;
            assert!(
                c > i && c + 1 < nodes.len(),
                "{name}: node {i}: children {c} out of range"
            );
            for child in [c, c + 1] {
                assert!(!reached[child], "{name}: node {child} reached twice");
                reached[child] = true;
                assert!(
                    contains(&b, &nodes[child].bounds()),
                    "{name}: node {i} vs child {child}"
                );
                stack.push(child);
            }
        }
    }
    assert!(reached.iter().all(|&r| r), "{name}: unused node slots");
    assert!(
        covered.iter().all(|&c| c == 1),
        "{name}: tri_order slot not in exactly one leaf"
    );
    let leaves = nodes.iter().filter(|n| n.is_leaf()).count();
    assert_eq!(leaves, nodes.len().div_ceil(2), "{name}");
    let depth = {
        let mut d = vec![0u32; nodes.len()];
        for i in 0..nodes.len() {
            if !nodes[i].is_leaf() {
                let c = nodes[i].left_first as usize;
                d[c] = d[i] + 1;
                d[c + 1] = d[i] + 1;
            }
        }
        d.into_iter().max().unwrap_or(0)
    };
    assert!(depth <= 60, "{name}: depth {depth}");
    by_pos
}

#[test]
fn empty_scene_hits_nothing() {
    let bvh = Bvh::build(&[]);
    check_structure(&bvh, &[]);
    let ray = Ray {
        origin: Vec3::ZERO,
        dir: Vec3::X,
        t_max: f32::INFINITY,
    };
    assert_eq!(bvh.intersect(&ray), None);
    assert!(!bvh.occluded(&ray));
    let s = bvh.stats();
    assert_eq!((s.nodes, s.leaves, s.sah_cost), (0, 0, 0.0));
}

#[test]
fn single_triangle() {
    let tris = vec![[Vec3::ZERO, Vec3::X, Vec3::Y]];
    let bvh = Bvh::build(&tris);
    assert_eq!(bvh.nodes.len(), 1);
    assert_eq!(bvh.nodes[0].count, 1);
    let ray = Ray {
        origin: Vec3::new(0.25, 0.25, 1.0),
        dir: -Vec3::Z,
        t_max: f32::INFINITY,
    };
    let h = bvh.intersect(&ray).expect("hit");
    assert_eq!((h.tri, h.t), (0, 1.0));
    // t_max is exclusive.
    assert!(!bvh.occluded(&Ray { t_max: 1.0, ..ray }));
    assert!(bvh.occluded(&Ray {
        t_max: 1.0001,
        ..ray
    }));
    assert!(check_against_brute(&tris, 500, 1) > 0);
}

#[test]
fn tiny_scenes_test_flat_groups_where_the_build_has_wide_vectors() {
    use hemi::bvh::flat::{FLAT_ANY_MAX, FLAT_MAX, USE_FLAT};
    for n in [
        1,
        16,
        FLAT_MAX,
        FLAT_MAX + 1,
        FLAT_ANY_MAX,
        FLAT_ANY_MAX + 1,
        100,
    ] {
        let bvh = Bvh::build(&soup(n, 0.3, 40));
        assert_eq!(bvh.flat.is_some(), USE_FLAT && n <= FLAT_ANY_MAX, "n = {n}");
        assert_eq!(bvh.flat_closest, USE_FLAT && n <= FLAT_MAX, "n = {n}");
    }
    assert!(Bvh::build(&[]).flat.is_none());
}

/// The flat groups of the Cornell box hold its walls apart from its blocks,
/// so that a ray from inside enters few groups (its closest hits and shadow
/// rays test only those): one vector of boxes, and on
/// the box's own rays (`scene_rays`) at most two groups entered before the
/// closest hit (shadow rays: before their end) per ray, where testing every
/// triangle took four groups' worth of lanes; and always the group of the
/// hit triangle.
#[test]
fn cornell_rays_enter_few_flat_groups() {
    use hemi::bvh::flat::{LANES, USE_FLAT};
    let ps = hemi::render::PreparedScene::new(hemi::scene::builtin::cornell_box());
    if !USE_FLAT {
        assert!(ps.bvh.flat.is_none());
        return;
    }
    let flat = ps.bvh.flat.as_ref().expect("a tiny scene has flat groups");
    assert_eq!(flat.boxes.len(), 1, "{} groups", flat.groups.len());
    assert!(flat.groups.iter().all(|g| g.len as usize <= LANES));
    let [camera, bounce, shadow] = hemi::bench::rays::scene_rays(&ps, 64, 64, 20_000);
    for (name, rays, closest, most) in [
        ("camera", &camera, true, 1.5),
        ("bounce", &bounce, true, 2.0),
        ("shadow", &shadow, false, 1.5),
    ] {
        let mut entered = 0;
        for ray in rays {
            let pre = RayPrecomp::new(ray);
            let closest_hit = ps.bvh.intersect(ray).filter(|_| closest);
            let end = closest_hit.map_or(ray.t_max, |h| h.t);
            let b = &flat.boxes[0];
            let (enter, hit) = pre.slab_lanes(&b.lo, &b.hi, ray.t_max);
            let inside = |l: usize| hit[l] && enter[l] <= end * 1.0001;
            entered += (0..LANES).filter(|&l| inside(l)).count();
            // The group holding the hit triangle is among them.
            if let Some(h) = closest_hit {
                let pos = ps.bvh.tri_order.iter().position(|&t| t == h.tri).unwrap() as u32;
                let g = flat.pos.iter().position(|p| p.contains(&pos)).unwrap();
                assert!(
                    inside(g),
                    "{name} ray {ray:?} misses the box of its hit {h:?}"
                );
            }
        }
        let per_ray = entered as f64 / rays.len() as f64;
        assert!(
            (0.5..most).contains(&per_ray),
            "{name} rays enter {per_ray:.3} groups each"
        );
    }
}

#[test]
fn small_soups_match_brute_force() {
    // 32: every query flat; 33 to 64: any hits flat, closest hits walked.
    for (n, seed) in [
        (2, 1),
        (3, 2),
        (9, 3),
        (17, 4),
        (32, 6),
        (33, 7),
        (48, 8),
        (64, 9),
        (100, 5),
    ] {
        let hits = check_against_brute(&soup(n, 0.3, seed), 2000, seed);
        assert!(
            hits > 20,
            "n={n}: only {hits} hits, rays not exercising the tree"
        );
    }
}

#[test]
fn large_soup_matches_brute_force() {
    // Above the parallel threshold, so the rayon path is exercised.
    let tris = soup(6000, 0.05, 7);
    assert!(check_against_brute(&tris, 1500, 7) > 200);
}

#[test]
fn slivers_match_brute_force() {
    assert!(check_against_brute(&slivers(300, 8), 3000, 8) > 50);
}

#[test]
fn coincident_triangles_match_brute_force() {
    // 40 copies of one triangle (all centroids equal: no binned split exists),
    // plus a few others.
    let mut tris = vec![
        [
            Vec3::ZERO,
            Vec3::new(1.0, 0.0, 0.2),
            Vec3::new(0.0, 1.0, 0.5)
        ];
        40
    ];
    tris.extend(soup(10, 0.3, 9));
    let bvh = Bvh::build(&tris);
    assert!(bvh.stats().max_leaf_size <= 8);
    assert!(check_against_brute(&tris, 3000, 9) > 50);
    // Only coincident triangles: median splits down to leaves of at most 8.
    let same = vec![[Vec3::ZERO, Vec3::X, Vec3::Y]; 100];
    let bvh = Bvh::build(&same);
    assert!(bvh.stats().max_leaf_size <= 8);
    assert!(check_against_brute(&same, 1000, 10) > 50);
}

#[test]
fn degenerate_extents_match_brute_force() {
    // All triangles in the plane z = 0.5 (zero-extent axis), plus point- and
    // line-degenerate triangles.
    let mut tris: Vec<Tri> = soup(200, 0.2, 11)
        .into_iter()
        .map(|t| t.map(|p| Vec3::new(p.x, p.y, 0.5)))
        .collect();
    tris.push([Vec3::splat(0.3); 3]);
    tris.push([Vec3::ZERO, Vec3::ONE, Vec3::splat(0.5)]);
    assert!(check_against_brute(&tris, 3000, 11) > 50);
}

#[test]
fn axis_aligned_grid_matches_brute_force() {
    // Box faces coincide with triangle planes; axis-aligned rays hit edges exactly.
    assert!(check_against_brute(&axis_grid(6), 4000, 12) > 500);
    // 54 triangles: any hits by the flat test, closest hits by the walk.
    assert!(check_against_brute(&axis_grid(3), 4000, 14) > 500);
}

/// Exponentially spaced triangles: binned SAH peels off one triangle per
/// level, which would make the tree ~n deep without the depth limit.
fn exponential_tris() -> Vec<Tri> {
    (0..300)
        .map(|k| {
            let x = 1.2f32.powi(k);
            [
                Vec3::new(x, 0.0, 0.0),
                Vec3::new(x * 1.01, 1.0, 0.0),
                Vec3::new(x, 0.0, 1.0),
            ]
        })
        .collect()
}

#[test]
fn depth_stays_bounded_on_pathological_input() {
    let tris = exponential_tris();
    let bvh = Bvh::build(&tris);
    let s = bvh.binary().stats();
    assert!(s.max_depth <= 60, "depth {}", s.max_depth);
    assert!(
        s.max_depth >= 20,
        "expected the SAH to go deep here, got {}",
        s.max_depth
    );
    check_against_brute(&tris, 2000, 13);
}

#[test]
fn build_is_deterministic_across_thread_counts() {
    // Above the builder's parallel-binning threshold (65,536), so the
    // parallel fold runs too.
    let tris = soup(70_000, 0.02, 14);
    let a = Bvh::build(&tris);
    let b = Bvh::build(&tris);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    let c = pool.install(|| Bvh::build(&tris));
    let pool4 = rayon::ThreadPoolBuilder::new()
        .num_threads(4)
        .build()
        .unwrap();
    let d = pool4.install(|| Bvh::build(&tris));
    for other in [&b, &c, &d] {
        assert_eq!(a.nodes, other.nodes);
        assert_eq!(a.tri_order, other.tri_order);
        assert_eq!(a.wide.nodes, other.wide.nodes);
        assert_eq!(a.wide.tris, other.wide.tris);
    }
    check_structure(&a, &tris);
}

/// The full tree `Bvh::binary` refines from the built one is, node for node
/// and id for id, the tree a build that splits every subtree (`group: 1`)
/// makes: on soups of every size around the group size, the small-subtree
/// size and the parallel threshold, on the depth-limited case, on
/// coincident triangles and on sample models; with the default tunables,
/// and with leaves of up to 32 triangles that the SAH prefers to splits
/// (leaves larger than the builder's small-subtree size, which the build
/// makes above its sorted sweep), and with leaves of at most 4.
#[test]
fn refined_tree_is_the_full_build() {
    use hemi::bvh::BuildParams;
    let same = vec![[Vec3::ZERO, Vec3::X, Vec3::Y]; 40];
    let mut cases: Vec<(String, Vec<Tri>)> =
        [1, 2, 7, 8, 9, 15, 16, 17, 33, 500, 4095, 4096, 9000, 70_000]
            .into_iter()
            .map(|n| (format!("soup {n}"), soup(n, 0.05, 30 + n as u32)))
            .collect();
    cases.push(("slivers".into(), slivers(2000, 31)));
    cases.push(("grid".into(), axis_grid(12)));
    cases.push(("exponential".into(), exponential_tris()));
    cases.push(("coincident".into(), same));
    for m in ["Suzanne/glTF/Suzanne.gltf", "ToyCar/glTF/ToyCar.gltf"] {
        cases.push((m.into(), sample_model(m).1));
    }
    let big_leaves = BuildParams {
        max_leaf: 32,
        c_isect: 0.05,
        ..BuildParams::default()
    };
    let small_leaves = BuildParams {
        max_leaf: 4,
        ..BuildParams::default()
    };
    let tunables = [BuildParams::default(), big_leaves, small_leaves];
    for (params, (name, tris)) in tunables
        .iter()
        .flat_map(|p| cases.iter().map(move |c| (p, c)))
    {
        let name = format!("{name}, max_leaf {}", params.max_leaf);
        let full = BuildParams {
            group: 1,
            ..*params
        };
        let built = Bvh::build_with(tris, params);
        let want = Bvh::build_with(tris, &full);
        let got = built.binary();
        assert_eq!(got.nodes, want.nodes, "{name}: nodes");
        assert_eq!(got.tri_order, want.tri_order, "{name}: tri_order");
        assert_eq!(got.stats(), want.stats(), "{name}: stats");
        // The built tree stops at subtrees of the group size, so it has
        // fewer nodes wherever a subtree of 2..=8 triangles was split.
        assert!(built.nodes.len() <= want.nodes.len(), "{name}");
        // (With the default tunables: with big leaves there is little to
        // split, with leaves of 4 the group is 4.)
        if tris.len() >= 500 && *params == BuildParams::default() {
            assert!(
                built.nodes.len() * 2 < want.nodes.len(),
                "{name}: {} vs {}",
                built.nodes.len(),
                want.nodes.len()
            );
        }
        // What the CPU walks is the same either way: the wide tree's shape.
        assert_eq!(built.wide.nodes, want.wide.nodes, "{name}: wide nodes");
        assert_eq!(
            built
                .wide
                .tris
                .iter()
                .map(|g| (g.first, g.len))
                .collect::<Vec<_>>(),
            want.wide
                .tris
                .iter()
                .map(|g| (g.first, g.len))
                .collect::<Vec<_>>(),
            "{name}: groups"
        );
    }
}

/// SAH cost of a naive tree: split at the object median of the longest
/// centroid axis, leaves of at most 4.
fn median_tree_cost(tris: &[Tri]) -> f64 {
    fn rec(items: &mut [(Vec3, Aabb)], root_area: f64) -> f64 {
        let mut b = Aabb::EMPTY;
        let mut cb = Aabb::EMPTY;
        for (c, tb) in items.iter() {
            b = b.union(tb);
            cb.grow(*c);
        }
        let rel = b.area() as f64 / root_area;
        if items.len() <= 4 {
            return C_ISECT as f64 * items.len() as f64 * rel;
        }
        let d = cb.diagonal();
        let axis = if d.x >= d.y && d.x >= d.z {
            0
        } else if d.y >= d.z {
            1
        } else {
            2
        };
        items.sort_by(|p, q| p.0[axis].total_cmp(&q.0[axis]));
        let mid = items.len() / 2;
        let (l, r) = items.split_at_mut(mid);
        C_TRAV as f64 * rel + rec(l, root_area) + rec(r, root_area)
    }
    let mut items: Vec<(Vec3, Aabb)> = tris
        .iter()
        .map(|t| {
            let b = bounds(&[*t]);
            (b.center(), b)
        })
        .collect();
    let root_area = bounds(tris).area() as f64;
    rec(&mut items, root_area)
}

#[test]
fn sah_beats_median_split() {
    // Clustered scene: dense clumps of small triangles plus sparse large ones.
    let mut tris = Vec::new();
    for k in 0..8 {
        let off = Vec3::new(k as f32 * 7.0, (k * k % 5) as f32 * 3.0, 0.0);
        tris.extend(
            soup(500, 0.02, 100 + k)
                .into_iter()
                .map(|t| t.map(|p| p * 0.5 + off)),
        );
    }
    tris.extend(soup(50, 0.5, 200).into_iter().map(|t| t.map(|p| p * 50.0)));
    let bvh = Bvh::build(&tris);
    let sah = bvh.binary().stats().sah_cost as f64;
    let median = median_tree_cost(&tris);
    eprintln!("clustered: binned SAH {sah} vs median {median}");
    assert!(
        sah < 0.9 * median,
        "binned SAH {sah} vs median split {median}"
    );

    // A regular 3D grid of small triangles: the median split is near its best
    // case here, and the SAH (which also sizes leaves) must still beat it.
    let mut grid = Vec::new();
    let n = 16;
    for i in 0..n {
        for j in 0..n {
            for k in 0..n {
                let p = Vec3::new(i as f32, j as f32, k as f32);
                grid.push([
                    p,
                    p + Vec3::new(0.5, 0.0, 0.0),
                    p + Vec3::new(0.0, 0.5, 0.5),
                ]);
            }
        }
    }
    let bvh = Bvh::build(&grid);
    let sah = bvh.binary().stats().sah_cost as f64;
    let median = median_tree_cost(&grid);
    assert!(
        sah <= median * 1.02,
        "grid: binned SAH {sah} vs median {median}"
    );
    eprintln!("grid: binned SAH {sah} vs median {median}");
    assert!(
        sah < 0.95 * median,
        "grid: binned SAH {sah} vs median {median}"
    );
}

#[test]
fn stats_serialize() {
    let bvh = Bvh::build(&soup(50, 0.1, 15));
    let s = bvh.stats();
    let json = serde_json::to_string(&s).unwrap();
    assert!(json.contains("\"sah_cost\""), "{json}");
    assert!(s.sah_cost > 0.0 && s.leaves >= 50 / 8);
}

/// The sample model at `m` (relative to the sample folder) and its
/// triangles as the renderer sees them (world space, after the loader dropped
/// degenerate triangles).
fn sample_model(m: &str) -> (hemi::scene::Scene, Vec<Tri>) {
    let path = common::gltf::sample(m);
    let scene = hemi::scene::load(path.to_str().unwrap(), &Default::default())
        .unwrap_or_else(|e| panic!("{m}: {e}"));
    let tris = (0..scene.triangle_count())
        .map(|t| scene.triangle(t))
        .collect();
    (scene, tris)
}

/// The sample models, as the renderer sees them, against brute force: same hit and `t`.
#[test]
fn sample_models_match_brute_force() {
    let models = [
        "Suzanne/glTF/Suzanne.gltf",
        "NegativeScaleTest/glTF-Binary/NegativeScaleTest.glb",
        "SimpleInstancing/glTF/SimpleInstancing.gltf",
        "MetalRoughSpheresNoTextures/glTF-Binary/MetalRoughSpheresNoTextures.glb",
        "ToyCar/glTF/ToyCar.gltf",
    ];
    for m in models {
        let (_, tris) = sample_model(m);
        // Fewer rays on big meshes keeps brute force to about 10⁸ triangle tests.
        let n_rays = (100_000_000 / tris.len()).clamp(200, 3000);
        let hits = check_against_brute(&tris, n_rays, 17);
        println!("{m}: {} triangles, {n_rays} rays, {hits} hits", tris.len());
        assert!(
            hits > n_rays / 20,
            "{m}: too few rays hit ({hits}) for the test to mean much"
        );
    }
}

/// `Bvh::build_indexed`, which the renderer uses, reads the corners through
/// the index buffer instead of a copy of them: the same tree to the bit.
#[test]
fn indexed_build_is_the_build_of_the_copied_corners() {
    for m in ["Suzanne/glTF/Suzanne.gltf", "ToyCar/glTF/ToyCar.gltf"] {
        let (scene, tris) = sample_model(m);
        let copied = Bvh::build(&tris);
        let indexed = Bvh::build_indexed(&scene.positions, &scene.indices);
        assert!(
            copied.nodes.len() > 1000,
            "{m}: too small a tree to mean much"
        );
        assert_eq!(copied.nodes, indexed.nodes, "{m}");
        assert_eq!(copied.tri_order, indexed.tri_order, "{m}");
        assert_eq!(copied.wide.nodes, indexed.wide.nodes, "{m}");
        assert_eq!(copied.wide.tris, indexed.wide.tris, "{m}");
    }
}

/// Rays for the lane tests: random, axis-aligned (zero components) and
/// towards the corners of `pts` (through edges and vertices exactly), from
/// origins some of which lie exactly on a coordinate of `pts`.
fn lane_rays(pts: &[Vec3], n: usize, seed: u32) -> Vec<Ray> {
    let mut r = SeqRng::new(5, seed);
    (0..n)
        .map(|i| {
            let mut origin = v3(&mut r) * 3.0 - 1.0;
            let pick = |r: &mut SeqRng| pts[(r.next_f32() * pts.len() as f32) as usize % pts.len()];
            if i % 3 == 0 {
                origin[i % 3] = pick(&mut r)[i % 3];
            }
            let dir = match i % 4 {
                0 => [Vec3::X, -Vec3::Y, Vec3::Z, Vec3::new(1.0, -1.0, 0.0)][i / 4 % 4],
                1 => pick(&mut r) - origin,
                _ => v3(&mut r) * 2.0 - 1.0,
            };
            let t_max = if i % 5 == 0 {
                r.next_f32() * 3.0
            } else {
                f32::INFINITY
            };
            Ray { origin, dir, t_max }
        })
        .collect()
}

/// `boxes` in SoA order, `lo[axis][lane]`, the lanes past them `+∞` (unused).
fn soa<const N: usize>(boxes: &[Aabb]) -> ([[f32; N]; 3], [[f32; N]; 3]) {
    let mut lo = [[f32::INFINITY; N]; 3];
    let mut hi = [[f32::INFINITY; N]; 3];
    for (l, b) in boxes.iter().enumerate() {
        for a in 0..3 {
            lo[a][l] = b.min[a];
            hi[a][l] = b.max[a];
        }
    }
    (lo, hi)
}

/// `RayPrecomp::slab_lanes` (eight lanes, as the wide nodes' and the flat
/// groups' boxes) gives each box's `slab` answer, bit for bit.
#[test]
fn slab_lanes_match_scalar_slab_lane_by_lane() {
    let mut r = SeqRng::new(6, 1);
    let mut boxes: Vec<Aabb> = (0..64)
        .map(|_| {
            let (a, b) = (v3(&mut r), v3(&mut r));
            Aabb {
                min: a.min(b),
                max: a.max(b),
            }
        })
        .collect();
    // Flat boxes and shared faces.
    boxes[3].max.y = boxes[3].min.y;
    boxes[7].min.x = boxes[6].max.x;
    let pts: Vec<Vec3> = boxes.iter().flat_map(|b| [b.min, b.max]).collect();
    for ray in lane_rays(&pts, 4000, 2) {
        let pre = RayPrecomp::new(&ray);
        // Lane `l` (used or not) against the scalar test of its box `b`.
        let check = |b: &Aabb, l: usize, used: bool, lane: Option<f32>| {
            let scalar = pre
                .slab(b.min.into(), b.max.into(), ray.t_max)
                .filter(|&t| t < f32::INFINITY);
            let want = if used { scalar } else { None };
            assert_eq!(
                lane.map(f32::to_bits),
                want.map(f32::to_bits),
                "{ray:?} box {b:?} lane {l}"
            );
        };
        for eight in boxes.chunks(8) {
            // Some lanes unused, as in a wide node or the last flat group.
            let used = if ray.origin.y > 0.5 { 5 } else { 8 };
            let (lo, hi) = soa::<8>(&eight[..used]);
            let (enter, hit) = pre.slab_lanes(&lo, &hi, ray.t_max);
            for (l, b) in eight.iter().enumerate() {
                check(b, l, l < used, hit[l].then(|| enter[l]));
            }
        }
    }
}
