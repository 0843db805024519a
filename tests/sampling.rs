//! Chi-square tests for every sampling routine the tracer uses. Each test
//! draws from a fixed seed, so it is deterministic; the threshold p > 1e-4
//! gives a false-failure rate of 1e-4 per test for a correct sampler, while a
//! wrong density (e.g. uniform instead of cosine) gives p ≈ 0 at these counts.

mod common;
use common::chi2_test;
use glam::Vec3;
use hemi::lights::{LightList, LightPick};
use hemi::sampling::rng::{rand_f32, SeqRng};
use hemi::sampling::{
    cosine_hemisphere, cosine_hemisphere_pdf, frame_from_normal, power_heuristic, uniform_triangle,
    Distribution1D,
};
use hemi::sampling::{Dim, Rng, Sampler};
use std::f64::consts::PI;

const P_MIN: f64 = 1e-4;

#[test]
fn cosine_hemisphere_matches_cos_over_pi() {
    // Bins uniform in cosθ and φ; the expected probability of a bin comes from
    // integrating cosθ/π over it analytically, independent of the sampler.
    let (nc, np) = (10usize, 16usize);
    let mut counts = vec![0u64; nc * np];
    let mut rng = SeqRng::new(1, 7);
    let n = 1_000_000;
    for _ in 0..n {
        let w = cosine_hemisphere(rng.next_f32(), rng.next_f32());
        assert!((w.length() - 1.0).abs() < 1e-5, "not unit: {w:?}");
        assert!(w.z >= 0.0);
        let ci = ((w.z as f64 * nc as f64) as usize).min(nc - 1);
        let phi = (w.y as f64).atan2(w.x as f64).rem_euclid(2.0 * PI);
        let pi_ = ((phi / (2.0 * PI) * np as f64) as usize).min(np - 1);
        counts[ci * np + pi_] += 1;
    }
    let mut probs = Vec::new();
    for ci in 0..nc {
        let (c0, c1) = (ci as f64 / nc as f64, (ci + 1) as f64 / nc as f64);
        for _ in 0..np {
            // ∫∫ cosθ/π dω over the bin = (Δφ/π)·(c1² − c0²)/2.
            probs.push((2.0 * PI / np as f64) / PI * (c1 * c1 - c0 * c0) / 2.0);
        }
    }
    let (stat, df, p) = chi2_test(&counts, &probs);
    println!("cosine hemisphere: chi2 = {stat:.1}, df = {df}, p = {p:.3}");
    assert!(p > P_MIN, "cosine sampling fails chi-square: p = {p}");
    assert!((cosine_hemisphere_pdf(1.0) as f64 - 1.0 / PI).abs() < 1e-7);
    assert_eq!(cosine_hemisphere_pdf(-0.5), 0.0);
}

#[test]
fn uniform_hemisphere_is_rejected_by_the_cosine_test() {
    // The test above must be able to fail: feed it uniformly distributed directions.
    let (nc, np) = (10usize, 16usize);
    let mut counts = vec![0u64; nc * np];
    let mut rng = SeqRng::new(2, 7);
    for _ in 0..200_000 {
        let z = rng.next_f64();
        let phi = 2.0 * PI * rng.next_f64();
        let ci = ((z * nc as f64) as usize).min(nc - 1);
        counts[ci * np + ((phi / (2.0 * PI) * np as f64) as usize).min(np - 1)] += 1;
    }
    let mut probs = Vec::new();
    for ci in 0..nc {
        let (c0, c1) = (ci as f64 / nc as f64, (ci + 1) as f64 / nc as f64);
        probs.extend(std::iter::repeat_n((c1 * c1 - c0 * c0) / np as f64, np));
    }
    let (_, _, p) = chi2_test(&counts, &probs);
    assert!(
        p < 1e-12,
        "the chi-square harness failed to reject a wrong density (p = {p})"
    );
}

#[test]
fn frame_is_orthonormal() {
    let mut rng = SeqRng::new(3, 1);
    for _ in 0..10_000 {
        let n = Vec3::new(
            rng.next_f32() * 2.0 - 1.0,
            rng.next_f32() * 2.0 - 1.0,
            rng.next_f32() * 2.0 - 1.0,
        )
        .normalize();
        let (t, b) = frame_from_normal(n);
        assert!(t.dot(b).abs() < 1e-5 && t.dot(n).abs() < 1e-5 && b.dot(n).abs() < 1e-5);
        assert!((t.cross(b) - n).length() < 1e-4);
    }
}

#[test]
fn uniform_triangle_is_uniform_in_area() {
    // A skewed 3D triangle split into k² congruent sub-triangles of equal area;
    // barycentrics are recovered from the 3D point, not taken from the sampler.
    let (p0, p1, p2) = (
        Vec3::new(0.3, -1.0, 2.0),
        Vec3::new(4.0, 0.5, 1.0),
        Vec3::new(-0.7, 2.5, -1.5),
    );
    let k = 8usize;
    let mut counts = vec![0u64; k * k];
    let mut rng = SeqRng::new(4, 7);
    let (e1, e2) = (p1 - p0, p2 - p0);
    let (d11, d12, d22) = (e1.dot(e1) as f64, e1.dot(e2) as f64, e2.dot(e2) as f64);
    let det = d11 * d22 - d12 * d12;
    for _ in 0..640_000 {
        let b = uniform_triangle(rng.next_f32(), rng.next_f32());
        let q = p0 + b.x * e1 + b.y * e2 - p0;
        let (q1, q2) = (q.dot(e1) as f64, q.dot(e2) as f64);
        let u = ((d22 * q1 - d12 * q2) / det).clamp(0.0, 1.0 - 1e-12);
        let v = ((d11 * q2 - d12 * q1) / det).clamp(0.0, 1.0 - 1e-12);
        assert!(u + v <= 1.0 + 1e-4, "outside the triangle: {u} {v}");
        let (i, j) = ((u * k as f64) as usize, (v * k as f64) as usize);
        let (fu, fv) = (u * k as f64 - i as f64, v * k as f64 - j as f64);
        // Cell (i, j) holds a lower and (if i + j < k − 1) an upper sub-triangle.
        let upper = fu + fv > 1.0;
        let cell = sub_triangle_index(i, j, upper, k);
        counts[cell.min(k * k - 1)] += 1;
    }
    let probs = vec![1.0 / (k * k) as f64; k * k];
    let (stat, df, p) = chi2_test(&counts, &probs);
    println!("uniform triangle: chi2 = {stat:.1}, df = {df}, p = {p:.3}");
    assert!(p > P_MIN, "triangle sampling fails chi-square: p = {p}");
}

/// Numbers the k² sub-triangles of a k-subdivided triangle: lower triangles of
/// cell (i, j) with i + j ≤ k − 1, upper ones with i + j ≤ k − 2.
fn sub_triangle_index(i: usize, j: usize, upper: bool, k: usize) -> usize {
    let lower_count = k * (k + 1) / 2;
    let rank = |i: usize, j: usize, width: usize| -> usize {
        // Row i has (width − i) cells; rows before i hold Σ (width − r).
        (0..i).map(|r| width - r).sum::<usize>() + j
    };
    if upper && i + j < k - 1 {
        lower_count + rank(i, j, k - 1)
    } else {
        rank(i, j.min(k - 1 - i), k)
    }
}

#[test]
fn distribution_frequencies_match_the_seed_example() {
    // The seed's four potential contributions.
    let d = Distribution1D::new(&[0.01, 5.02, 2.77, 0.59]).unwrap();
    let expected: Vec<f64> = [0.01, 5.02, 2.77, 0.59].iter().map(|w| w / 8.39).collect();
    for (i, e) in expected.iter().enumerate() {
        assert!((d.pmf(i) as f64 - e).abs() < 1e-6);
    }
    let mut counts = [0u64; 4];
    let mut rng = SeqRng::new(5, 7);
    for _ in 0..1_000_000 {
        counts[d.sample_discrete(rng.next_f32()).0] += 1;
    }
    let (stat, df, p) = chi2_test(&counts, &expected);
    println!("seed lights: counts {counts:?}, chi2 = {stat:.2}, df = {df}, p = {p:.3}");
    assert!(p > P_MIN);
}

#[test]
fn distribution_never_picks_zero_bins() {
    let mut rng = SeqRng::new(6, 7);
    let weights: Vec<f32> = (0..1000)
        .map(|i| {
            if i % 7 == 0 || i > 990 {
                0.0
            } else {
                rng.next_f32()
            }
        })
        .collect();
    let d = Distribution1D::new(&weights).unwrap();
    let mut counts = vec![0u64; 1000];
    for _ in 0..2_000_000 {
        let (i, pmf, r) = d.sample_discrete(rng.next_f32());
        assert!(weights[i] > 0.0, "picked empty bin {i}");
        assert!((0.0..1.0).contains(&r));
        assert!((pmf - d.pmf(i)).abs() < 1e-9);
        counts[i] += 1;
    }
    // Extreme inputs: u = 0 and the largest u below 1.
    assert!(weights[d.find(0.0)] > 0.0);
    assert!(weights[d.find(1.0 - f32::EPSILON / 2.0)] > 0.0);
    let probs: Vec<f64> = (0..1000).map(|i| d.pmf(i) as f64).collect();
    let (stat, df, p) = chi2_test(&counts, &probs);
    println!("1000-bin distribution: chi2 = {stat:.1}, df = {df}, p = {p:.3}");
    assert!(p > P_MIN);
    assert!(Distribution1D::new(&[0.0, 0.0]).is_none());
    assert!(Distribution1D::new(&[1.0, f32::NAN]).is_none());
    assert!(Distribution1D::new(&[]).is_none());
}

#[test]
fn rng_is_uniform_and_dimensions_are_independent() {
    // 2D histogram of consecutive dimensions of one path over many pixels.
    let k = 16usize;
    let mut counts = vec![0u64; k * k];
    for pixel in 0..100_000u32 {
        for dim in [0u32, 5] {
            let a = rand_f32(pixel, 3, dim, 42);
            let b = rand_f32(pixel, 3, dim + 1, 42);
            assert!((0.0..1.0).contains(&a));
            counts[(a * k as f32) as usize * k + (b * k as f32) as usize] += 1;
        }
    }
    let (stat, df, p) = chi2_test(&counts, &vec![1.0 / (k * k) as f64; k * k]);
    println!("rng pairs: chi2 = {stat:.1}, df = {df}, p = {p:.3}");
    assert!(p > P_MIN);
    // Same inputs, same number; any input changed, a different stream.
    assert_eq!(rand_f32(1, 2, 3, 4), rand_f32(1, 2, 3, 4));
    assert_ne!(rand_f32(1, 2, 3, 4), rand_f32(1, 2, 3, 5));
}

#[test]
fn light_pick_frequencies_match_their_pmf() {
    // Every pick strategy at several shading points of the multi-light box: the
    // frequency of each light must match the probability the picker reports.
    let scene = hemi::scene::builtin::cornell_multilight();
    let lights = LightList::build(&scene);
    assert!(lights.len() >= 10);
    let points = [
        Vec3::new(0.278, 0.01, 0.3),
        Vec3::new(0.05, 0.4, 0.5),
        Vec3::new(0.5, 0.54, 0.1),
    ];
    for mode in [
        LightPick::Uniform,
        LightPick::Power,
        LightPick::Contribution,
    ] {
        for p in points {
            let mut counts = vec![0u64; lights.len()];
            let mut pmf = vec![0f64; lights.len()];
            let mut rng = SeqRng::new(8, 1);
            let n = 400_000;
            let mut none = 0;
            for _ in 0..n {
                match lights.pick(mode, p, rng.next_f32()) {
                    Some((i, q)) => {
                        counts[i] += 1;
                        if pmf[i] == 0.0 {
                            pmf[i] = q as f64;
                        }
                        assert!(
                            (pmf[i] - q as f64).abs() < 1e-5,
                            "pmf of light {i} varies with u"
                        );
                        // MIS re-evaluates the pick's probability for a light a bounce hit.
                        assert_eq!(lights.pmf(mode, p, i), q, "{mode:?}: pmf of light {i}");
                    }
                    None => none += 1,
                }
            }
            assert_eq!(none, 0, "{mode:?}: no light picked at {p:?}");
            let total: f64 = pmf.iter().sum();
            assert!(
                (total - 1.0).abs() < 1e-3,
                "{mode:?}: picked pmfs sum to {total}"
            );
            let all: f64 = (0..lights.len())
                .map(|i| lights.pmf(mode, p, i) as f64)
                .sum();
            assert!((all - 1.0).abs() < 1e-5, "{mode:?}: pmf sums to {all}");
            let (stat, df, pv) = chi2_test(&counts, &pmf);
            println!("{mode:?} at {p:?}: chi2 = {stat:.1}, df = {df}, p = {pv:.3}");
            assert!(pv > P_MIN, "{mode:?} frequencies disagree with pmf");
        }
    }
}

#[test]
fn clustered_contribution_pick_keeps_every_light_reachable() {
    // More lights than candidates: a strip of 200 small emitters of varied power.
    let mut scene = hemi::scene::builtin::furnace(0.5, 0.0);
    let m = scene.materials.len() as u32;
    scene.materials.push(hemi::scene::Material {
        emission: [1.0, 1.0, 1.0],
        ..Default::default()
    });
    let mut rng = SeqRng::new(9, 1);
    for i in 0..200 {
        let x = -0.45 + 0.0045 * i as f32;
        let s = 0.001 + 0.003 * rng.next_f32();
        let base = scene.positions.len() as u32;
        for p in [[x, 0.49, 0.0], [x + s, 0.49, 0.0], [x, 0.49, s]] {
            scene.positions.push(p);
            scene.uv0.push([0.0; 2]);
            scene.uv1.push([0.0; 2]);
            scene.colors.push([1.0; 4]);
        }
        scene.indices.push([base, base + 1, base + 2]);
        scene.tri_material.push(m);
    }
    let lights = LightList::build(&scene);
    assert_eq!(lights.len(), 200);
    assert_eq!(lights.clusters.len(), hemi::lights::MAX_CANDIDATES);
    let p = Vec3::new(0.1, -0.4, 0.0);
    let mut counts = vec![0u64; 200];
    let mut pmf = vec![0f64; 200];
    for _ in 0..2_000_000 {
        let (i, q) = lights
            .pick(LightPick::Contribution, p, rng.next_f32())
            .unwrap();
        counts[i] += 1;
        pmf[i] = q as f64;
        assert_eq!(lights.pmf(LightPick::Contribution, p, i), q, "light {i}");
    }
    assert!(counts.iter().all(|&c| c > 0), "some light was never picked");
    let all: f64 = (0..200)
        .map(|i| lights.pmf(LightPick::Contribution, p, i) as f64)
        .sum();
    assert!((all - 1.0).abs() < 1e-5, "clustered pmf sums to {all}");
    for (i, l) in lights.lights.iter().enumerate() {
        assert_eq!(lights.light_of_tri(l.tri), Some(i));
    }
    // The furnace's own walls emit nothing here: not lights.
    assert_eq!(lights.light_of_tri(0), None);
    let (stat, df, pv) = chi2_test(&counts, &pmf);
    println!("clustered: chi2 = {stat:.1}, df = {df}, p = {pv:.3}");
    assert!(pv > P_MIN);
}

/// Whether `points` (2^m of them) form a (0,m,2)-net: for every split
/// `m = a + b`, each cell of the 2^a × 2^b grid holds exactly one point.
fn is_net(points: &[[f32; 2]], m: u32) -> Result<(), String> {
    assert_eq!(points.len(), 1 << m);
    for a in 0..=m {
        let (nx, ny) = (1usize << a, 1usize << (m - a));
        let mut seen = vec![false; nx * ny];
        for p in points {
            let (cx, cy) = ((p[0] * nx as f32) as usize, (p[1] * ny as f32) as usize);
            let cell = &mut seen[cy * nx + cx];
            if *cell {
                return Err(format!("two points in cell ({cx}, {cy}) of {nx}x{ny}"));
            }
            *cell = true;
        }
    }
    Ok(())
}

#[test]
fn sobol_pairs_are_nets_at_every_power_of_two() {
    // The stratification itself, exactly: the first 2^m samples of every pair
    // of a pixel put one point in each elementary interval of area 2^-m.
    for (pixel, seed) in [(0u32, 0u32), (1, 0), (12_345, 7), (u32::MAX, u32::MAX)] {
        for dim in [0u32, 2, 4, 6, 38, 200] {
            for m in 0..=12u32 {
                let points: Vec<[f32; 2]> = (0..1u32 << m)
                    .map(|s| {
                        let r = Rng::new(pixel, s, seed, Sampler::Sobol);
                        let p = r.get2(dim);
                        // The pair is its two 1D values.
                        assert_eq!(p, [r.get(dim), r.get(dim + 1)]);
                        assert!(p.iter().all(|v| (0.0..1.0).contains(v)), "{p:?}");
                        p
                    })
                    .collect();
                is_net(&points, m).unwrap_or_else(|e| {
                    panic!(
                        "pixel {pixel} seed {seed} dims {dim},{}: first 2^{m}: {e}",
                        dim + 1
                    )
                });
            }
        }
    }
    // The independent sampler is not stratified: 256 of its points are no net.
    let points: Vec<[f32; 2]> = (0..256)
        .map(|s| Rng::new(3, s, 0, Sampler::Independent).get2(0))
        .collect();
    assert!(is_net(&points, 8).is_err());
}

#[test]
fn sobol_values_are_uniform_over_pixels_and_seeds() {
    // Each value is an independent randomisation per pixel (and seed): for a
    // fixed sample index, the pair over many pixels is uniform on the square.
    let k = 16usize;
    for (sample, dim, seed) in [(0u32, 0u32, 0u32), (5, 2, 1), (1000, 10, 2), (77, 4, 3)] {
        let mut counts = vec![0u64; k * k];
        for pixel in 0..100_000u32 {
            let [a, b] = Rng::new(pixel, sample, seed, Sampler::Sobol).get2(dim);
            counts[(a * k as f32) as usize * k + (b * k as f32) as usize] += 1;
        }
        let (stat, df, p) = chi2_test(&counts, &vec![1.0 / (k * k) as f64; k * k]);
        println!(
            "sobol sample {sample} dims {dim},{}: chi2 = {stat:.1}, df = {df}, p = {p:.3}",
            dim + 1
        );
        assert!(p > P_MIN);
    }
    let mut counts = vec![0u64; k * k];
    for seed in 0..100_000u32 {
        let [a, b] = Rng::new(9, 3, seed, Sampler::Sobol).get2(6);
        counts[(a * k as f32) as usize * k + (b * k as f32) as usize] += 1;
    }
    let (_, _, p) = chi2_test(&counts, &vec![1.0 / (k * k) as f64; k * k]);
    assert!(p > P_MIN, "over seeds: p = {p}");
}

#[test]
fn sobol_pairs_are_not_correlated_with_each_other() {
    // Padding: within one pixel, values from different pairs (e.g. the pixel
    // jitter and a bounce direction) must be unrelated. Each 1D marginal is
    // stratified, so the joint histogram is at least as even as random; a
    // shared shuffle or scramble puts every point on a few diagonals and the
    // chi-square explodes. Only the upper tail is tested.
    let k = 8usize;
    let n = 4096u32;
    for (pixel, da, db) in [
        (0u32, 0u32, 2u32),
        (1, 2, 4),
        (2, 0, 3),
        (3, 4, 5),
        (4, 1, 20),
        (5, 2, 8),
    ] {
        let mut counts = vec![0u64; k * k];
        for s in 0..n {
            let r = Rng::new(pixel, s, 11, Sampler::Sobol);
            let (a, b) = (r.get(da), r.get(db));
            counts[(a * k as f32) as usize * k + (b * k as f32) as usize] += 1;
        }
        let (stat, df, p) = chi2_test(&counts, &vec![1.0 / (k * k) as f64; k * k]);
        println!("sobol dims {da} vs {db}: chi2 = {stat:.1}, df = {df}, p = {p:.3}");
        assert!(p > P_MIN, "dims {da} and {db} correlated: chi2 {stat:.1}");
    }
    // The test has power: a pair against itself shifted (x, x + ½ mod 1) fails.
    let mut counts = vec![0u64; k * k];
    for s in 0..n {
        let a = Rng::new(0, s, 11, Sampler::Sobol).get(0);
        let b = (a + 0.5) % 1.0;
        counts[(a * k as f32) as usize * k + (b * k as f32) as usize] += 1;
    }
    let (_, _, p) = chi2_test(&counts, &vec![1.0 / (k * k) as f64; k * k]);
    assert!(p < 1e-12);
}

#[test]
fn sobol_building_blocks_match_their_definitions() {
    use hemi::sampling::rng::{laine_karras_permutation, nested_uniform_scramble, sobol1_reversed};
    // The second Sobol dimension by its direction numbers (v₀ = ½,
    // vₖ = vₖ₋₁ ⊕ vₖ₋₁/2), bit-reversed, against the superset-sum form.
    let mut v = [0u32; 32];
    v[0] = 1 << 31;
    for k in 1..32 {
        v[k] = v[k - 1] ^ (v[k - 1] >> 1);
    }
    let mut x = SeqRng::new(77, 1);
    for i in (0..4096u32).chain((0..4096).map(|_| (x.next_f64() * 4_294_967_296.0) as u32)) {
        let direct = (0..32)
            .filter(|b| i >> b & 1 == 1)
            .fold(0u32, |acc, b| acc ^ v[b]);
        assert_eq!(sobol1_reversed(i), direct.reverse_bits(), "index {i}");
    }
    // Both scrambles are bijections, and each output bit depends only on
    // the input bits on its more significant side (lower bits for the
    // Laine-Karras form, higher bits for the nested scramble).
    for seed in [0u32, 1, 0xdead_beef] {
        let mut seen = std::collections::HashSet::new();
        for i in 0..1u32 << 16 {
            assert!(seen.insert(laine_karras_permutation(i, seed) & 0xffff));
        }
        for i in 0..1000u32 {
            let x = i.wrapping_mul(0x9e37_79b9);
            // Flipping bit 20 leaves bits 0..20 of the LK output alone.
            let d = laine_karras_permutation(x, seed) ^ laine_karras_permutation(x ^ 1 << 20, seed);
            assert_eq!(d & ((1 << 20) - 1), 0);
            // Flipping bit 11 leaves bits 12..32 of the nested scramble alone.
            let d = nested_uniform_scramble(x, seed) ^ nested_uniform_scramble(x ^ 1 << 11, seed);
            assert_eq!(d >> 12, 0);
        }
    }
}

/// The CPU tiles' per-pixel seed cache changes no value: with and without it,
/// every dimension (inside and past the cached pairs) gives the same bits.
#[test]
fn cached_pixel_seeds_give_the_same_values() {
    use hemi::sampling::rng::{PixelSeeds, CACHED_PAIRS};
    for (pixel, seed) in [(0u32, 0u32), (1, 0), (12345, 7), (u32::MAX, u32::MAX)] {
        let cache = PixelSeeds::new(pixel, seed);
        for sample in [0u32, 1, 2, 3, 63, 1000, u32::MAX] {
            let plain = Rng::new(pixel, sample, seed, Sampler::Sobol);
            let cached = Rng::with_pixel_seeds(&cache, sample);
            assert_eq!(
                (cached.pixel, cached.sample, cached.seed, cached.sampler),
                (pixel, sample, seed, Sampler::Sobol)
            );
            for dim in 0..(2 * CACHED_PAIRS as u32 + 8) {
                assert_eq!(plain.get(dim).to_bits(), cached.get(dim).to_bits());
                if dim % 2 == 0 {
                    assert_eq!(
                        plain.get2(dim).map(f32::to_bits),
                        cached.get2(dim).map(f32::to_bits)
                    );
                }
            }
        }
    }
}

/// `Rng::vertex`, which the CPU kernel draws a vertex's values with, is one
/// `Rng::get` per slot, bit for bit, for both samplers, with and without the
/// per-pixel seed cache, at vertices inside and past the cached pairs.
#[test]
fn a_vertex_values_are_its_dimensions_values() {
    use hemi::sampling::rng::PixelSeeds;
    let mut checked = 0;
    for (pixel, seed) in [(0u32, 0u32), (1, 0), (12345, 7), (u32::MAX, u32::MAX)] {
        let cache = PixelSeeds::new(pixel, seed);
        for sample in [0u32, 1, 2, 3, 63, 1000, u32::MAX] {
            let rngs = [
                Rng::new(pixel, sample, seed, Sampler::Independent),
                Rng::new(pixel, sample, seed, Sampler::Sobol),
                Rng::with_pixel_seeds(&cache, sample),
            ];
            for rng in rngs {
                let (jitter, first) = rng.pixel_and_first_vertex();
                assert_eq!(
                    jitter.map(f32::to_bits),
                    rng.get2(Dim::PIXEL_X).map(f32::to_bits)
                );
                assert_eq!(first.map(f32::to_bits), rng.vertex(0).map(f32::to_bits));
                for bounce in [0u32, 1, 2, 3, 4, 5, 6, 20, 63] {
                    let v = rng.vertex(bounce);
                    for slot in 0..Dim::PER_BOUNCE {
                        let single = rng.get(Dim::at(bounce, slot));
                        assert_eq!(
                            v[slot as usize].to_bits(),
                            single.to_bits(),
                            "{:?} pixel {pixel} sample {sample} seed {seed} bounce {bounce} slot {slot}",
                            rng.sampler
                        );
                        checked += 1;
                    }
                }
            }
        }
    }
    assert_eq!(checked, 4 * 7 * 3 * 9 * 6);
}

/// The eight-lane draws of the CPU tiles (`vertex_lanes`,
/// `pixel_and_first_vertex_lanes`: eight samples of one pixel, or one sample
/// of eight pixels, at once) give each lane the bits of its own path's
/// `Rng::get`, for both samplers, with and without the seed cache, at
/// vertices inside and past the cached pairs, for consecutive and scattered
/// sample indices and pixels.
#[test]
#[allow(clippy::needless_range_loop)] // lane by lane, as the lanes are laid out
fn eight_lane_draws_are_each_samples_own_values() {
    use hemi::sampling::rng::{
        pixel_and_first_vertex_lanes, vertex_lanes, LaneKeys, PixelSeeds, LANES8,
    };
    let mut checked = 0;
    // Every lane of `keys` against its own path's `Rng` (`one(l)`).
    let mut check = |keys: &LaneKeys, one: &dyn Fn(usize) -> Rng<'static>| {
        let (jitter, first) = pixel_and_first_vertex_lanes(keys);
        for l in 0..LANES8 {
            let (j, f) = one(l).pixel_and_first_vertex();
            assert_eq!(
                [jitter[0][l], jitter[1][l]].map(f32::to_bits),
                j.map(f32::to_bits)
            );
            for slot in 0..6 {
                assert_eq!(first[slot][l].to_bits(), f[slot].to_bits());
                checked += 1;
            }
        }
        for bounce in [0u32, 1, 2, 3, 4, 5, 6, 20, 63] {
            let v = vertex_lanes(keys, bounce);
            for l in 0..LANES8 {
                let want = one(l).vertex(bounce);
                for slot in 0..6 {
                    assert_eq!(
                        v[slot][l].to_bits(),
                        want[slot].to_bits(),
                        "{keys:?} lane {l} bounce {bounce} slot {slot}"
                    );
                    checked += 1;
                }
            }
        }
    };
    let consecutive: [u32; LANES8] = std::array::from_fn(|l| 1000 + l as u32);
    let scattered = [0u32, 1, 63, 64, 1 << 20, u32::MAX - 1, u32::MAX, 5];
    for (pixel, seed) in [(0u32, 0u32), (12345, 7), (u32::MAX, u32::MAX)] {
        let cache = PixelSeeds::new(pixel, seed);
        // Eight samples of one pixel, with and without the seed cache.
        for samples in [consecutive, scattered] {
            // The lane functions ignore the sample index of the `Rng` they get.
            let batches = [
                Rng::new(pixel, 999, seed, Sampler::Independent),
                Rng::new(pixel, 999, seed, Sampler::Sobol),
                Rng::with_pixel_seeds(&cache, 999),
            ];
            for batch in batches {
                let one = |l: usize| Rng::new(pixel, samples[l], seed, batch.sampler);
                check(&LaneKeys::one_pixel(&batch, samples), &one);
            }
        }
        // One sample of eight pixels.
        for pixels in [consecutive, scattered] {
            for sampler in [Sampler::Independent, Sampler::Sobol] {
                for sample in [0, 1, 77, u32::MAX] {
                    let one = |l: usize| Rng::new(pixels[l], sample, seed, sampler);
                    check(&LaneKeys::pixels(pixels, sample, seed, sampler), &one);
                }
            }
        }
    }
    assert_eq!(checked, 3 * 2 * (3 + 2 * 4) * 8 * 6 * 10);
}

/// The cosine map's inline `(sin 2πr, cos 2πr)` against f64, over every
/// 2^-24 step near the quarter-turn seams and a fine grid elsewhere: within
/// 1.2e-7 absolute (≤ 2 ulp of 1; libm's `sincosf` is within 1 ulp), and
/// `sin² + cos²` within 3e-7 of 1, so bounce directions stay unit length.
#[test]
fn sin_cos_turns_is_sin_and_cos_of_whole_turns() {
    use hemi::sampling::warp::sin_cos_turns;
    let mut rs: Vec<f32> = (0..=1u32 << 20)
        .map(|i| i as f32 / (1u32 << 20) as f32)
        .collect();
    for seam in [0.0f32, 0.125, 0.25, 0.375, 0.5, 0.625, 0.75, 0.875, 1.0] {
        for k in -2000i32..=2000 {
            let r = seam + k as f32 * (1.0 / 16_777_216.0);
            if (0.0..=1.0).contains(&r) {
                rs.push(r);
            }
        }
    }
    let (mut worst, mut worst_norm) = (0.0f64, 0.0f64);
    for &r in &rs {
        let (s, c) = sin_cos_turns(r);
        let phi = 2.0 * std::f64::consts::PI * r as f64;
        let err = (s as f64 - phi.sin())
            .abs()
            .max((c as f64 - phi.cos()).abs());
        worst = worst.max(err);
        worst_norm = worst_norm.max(((s as f64).powi(2) + (c as f64).powi(2) - 1.0).abs());
    }
    assert!(worst < 1.2e-7, "max error {worst:e}");
    assert!(worst_norm < 3e-7, "max |sin² + cos² − 1| {worst_norm:e}");
    // Exact at the quarter turns.
    assert_eq!(sin_cos_turns(0.0), (0.0, 1.0));
    assert_eq!(sin_cos_turns(0.25), (1.0, 0.0));
    assert_eq!(sin_cos_turns(0.5), (0.0, -1.0));
    assert_eq!(sin_cos_turns(0.75), (-1.0, 0.0));
    eprintln!("sin_cos_turns: max error {worst:e}, max norm error {worst_norm:e}");
}

#[test]
fn power_heuristic_weights_of_two_strategies_sum_to_one() {
    // MIS is unbiased only if the two weights of every sample sum to one,
    // including where a pdf is zero, tiny, huge or infinite.
    let mut rng = SeqRng::new(12, 1);
    let mut pdfs = vec![
        0.0f32,
        f32::MIN_POSITIVE,
        1e-30,
        1e30,
        f32::MAX,
        f32::INFINITY,
    ];
    pdfs.extend((0..200).map(|_| (rng.next_f32() * 80.0 - 40.0).exp2()));
    for &a in &pdfs {
        for &b in &pdfs {
            let (wa, wb) = (power_heuristic(a, b), power_heuristic(b, a));
            assert!((0.0..=1.0).contains(&wa), "w({a}, {b}) = {wa}");
            assert!(
                (wa + wb - 1.0).abs() < 1e-6,
                "w({a}, {b}) + w({b}, {a}) = {}",
                wa + wb
            );
        }
    }
    assert_eq!(power_heuristic(1.0, 0.0), 1.0);
    assert_eq!(power_heuristic(0.0, 1.0), 0.0);
    assert_eq!(power_heuristic(3.0, 1.0), 0.9);
}
