//! The light list: every emissive triangle is a light, and next-event estimation
//! picks one per shading point with one of three strategies ([`LightPick`]):
//!
//! * `uniform` — each of `n` lights with probability `1/n` (the seed's "multiply by n");
//! * `power` — a global CDF over emitted power `Φ = π·L·A` (×2 for double-sided);
//! * `contribution` — the seed's per-point CDF over the potential contribution
//!   `I·SA`, with `SA = A·cosθ_light/d²` from the light's centroid. With more than
//!   [`MAX_CANDIDATES`] lights the per-point work is bounded by grouping lights into
//!   that many spatial clusters: a cluster is picked by `Φ_c / max(d², r²)`, which is
//!   never zero, then a light inside it by power. So every light that can
//!   contribute keeps a non-zero probability and the estimator stays unbiased.
//!
//! All three CDFs are [`Distribution1D`], the same type `integrate` samples.
//! [`LightList::pmf`] gives the probability [`LightList::pick`] has of
//! returning a given light at a given point (the same bits it returns with
//! it), and [`LightList::light_of_tri`] which light a triangle is: MIS needs
//! both for an emitter that a bounce ray hit.

use crate::sampling::Distribution1D;
use crate::scene::Scene;
use glam::{Vec2, Vec3};

/// Lights are scored one by one up to this count; beyond it, in this many clusters.
pub const MAX_CANDIDATES: usize = 32;

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, clap::ValueEnum, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum LightPick {
    Uniform,
    Power,
    Contribution,
}

#[derive(Clone, Debug)]
pub struct Light {
    pub tri: u32,
    pub p0: Vec3,
    pub e1: Vec3,
    pub e2: Vec3,
    /// Unit normal of the front (emitting) face.
    pub normal: Vec3,
    pub area: f32,
    pub double_sided: bool,
    /// Luminance of the mean emitted radiance.
    pub luminance: f32,
    pub centroid: Vec3,
    pub power: f32,
    /// Position in [`LightList::cluster_order`] (`u32::MAX` without clusters).
    pub slot: u32,
}

#[derive(Clone, Debug)]
pub struct Cluster {
    pub center: Vec3,
    pub radius2: f32,
    pub power: f32,
    /// Range into [`LightList::cluster_order`].
    pub first: u32,
    pub count: u32,
    /// Power CDF over the cluster's lights.
    pub dist: Distribution1D,
}

#[derive(Clone, Debug, Default)]
pub struct LightList {
    pub lights: Vec<Light>,
    pub power_dist: Option<Distribution1D>,
    pub clusters: Vec<Cluster>,
    /// Light indices grouped by cluster.
    pub cluster_order: Vec<u32>,
}

#[inline]
pub fn luminance(c: Vec3) -> f32 {
    0.2126 * c.x + 0.7152 * c.y + 0.0722 * c.z
}

/// Picks from an inclusive running sum `sums` of non-negative weights (a CDF
/// not yet normalised, built per shading point on the stack): the first entry
/// that exceeds `u · total` (the seed's lookup, written correctly). Returns the
/// index, its probability, and `u` rescaled to `[0, 1)` within the pick's span;
/// `None` when the total is zero or not finite.
#[inline]
fn pick_running_sum(sums: &[f32], u: f32) -> Option<(usize, f32, f32)> {
    let total = *sums.last()?;
    if !(total > 0.0) || !total.is_finite() {
        return None;
    }
    let target = u * total;
    let i = sums.partition_point(|&c| c <= target).min(sums.len() - 1);
    let prev = if i == 0 { 0.0 } else { sums[i - 1] };
    let width = sums[i] - prev;
    let rescaled = if width > 0.0 {
        ((target - prev) / width).clamp(0.0, 1.0 - f32::EPSILON / 2.0)
    } else {
        0.0
    };
    Some((i, width / total, rescaled))
}

/// The pmf with which [`pick_running_sum`] over `sums` returns bin `i` (the
/// same operations; zero where it picks nothing).
fn running_sum_pmf(sums: &[f32], i: usize) -> f32 {
    let total = sums[sums.len() - 1];
    if !(total > 0.0) || !total.is_finite() {
        return 0.0;
    }
    let prev = if i == 0 { 0.0 } else { sums[i - 1] };
    (sums[i] - prev) / total
}

/// The least weight of a textured light, relative to its texture's mean.
pub const TEXTURED_FLOOR: f32 = 1e-3;

/// Texels summed one by one up to this many per footprint; beyond it, whole
/// blocks of [`BLOCK`]² texels from a summed-area table.
const DIRECT_TEXELS: i64 = 1024;
const BLOCK: i64 = 16;

/// The mean luminance of a texture over any texel rectangle, for weighting
/// textured lights: direct sums for small rectangles, a summed-area table of
/// [`BLOCK`]×[`BLOCK`] block sums (built on first use, 8 bytes per block, in
/// f64 so that differences of large sums keep their precision) for large ones.
/// Block sums cover a superset of the rectangle, so the mean stays
/// conservative: every texel a triangle can read is in it.
struct TexelMeans<'a> {
    texture: &'a crate::scene::Texture,
    /// A `OnceLock`, so that [`LightList::build`]'s threads share it.
    blocks: std::sync::OnceLock<(usize, Vec<f64>)>,
}

impl<'a> TexelMeans<'a> {
    fn new(texture: &'a crate::scene::Texture) -> Self {
        TexelMeans {
            texture,
            blocks: std::sync::OnceLock::new(),
        }
    }

    fn texel_lum(&self, x: i64, y: i64) -> f64 {
        let t = self
            .texture
            .texels
            .get(y as usize * self.texture.width as usize + x as usize);
        luminance(Vec3::new(t[0], t[1], t[2])) as f64
    }

    /// Summed-area table over blocks: entry `(by, bx)` sums blocks `< by, < bx`.
    fn blocks(&self) -> &(usize, Vec<f64>) {
        self.blocks.get_or_init(|| {
            let (w, h) = (self.texture.width as i64, self.texture.height as i64);
            let (bw, bh) = ((w + BLOCK - 1) / BLOCK, (h + BLOCK - 1) / BLOCK);
            let stride = bw as usize + 1;
            let mut sat = vec![0.0f64; stride * (bh as usize + 1)];
            for by in 0..bh {
                let mut row = 0.0;
                for bx in 0..bw {
                    row += self.direct_sum(
                        (bx * BLOCK, ((bx + 1) * BLOCK).min(w)),
                        (by * BLOCK, ((by + 1) * BLOCK).min(h)),
                    );
                    let (i, up) = (
                        (by as usize + 1) * stride + bx as usize + 1,
                        by as usize * stride + bx as usize + 1,
                    );
                    sat[i] = sat[up] + row;
                }
            }
            (stride, sat)
        })
    }

    /// Luminance summed texel by texel over `[x0, x1) × [y0, y1)`.
    fn direct_sum(&self, (x0, x1): (i64, i64), (y0, y1): (i64, i64)) -> f64 {
        let mut sum = 0.0;
        for y in y0..y1 {
            for x in x0..x1 {
                sum += self.texel_lum(x, y);
            }
        }
        sum
    }

    /// Sum and texel count over `[x0, x1) × [y0, y1)` (inside the texture),
    /// or over the blocks covering it.
    fn rect(&self, (x0, x1): (i64, i64), (y0, y1): (i64, i64)) -> (f64, f64) {
        if (x1 - x0) * (y1 - y0) <= DIRECT_TEXELS {
            let sum = self.direct_sum((x0, x1), (y0, y1));
            return (sum, ((x1 - x0) * (y1 - y0)) as f64);
        }
        let (stride, sat) = self.blocks();
        let (bx0, bx1) = (x0 / BLOCK, (x1 + BLOCK - 1) / BLOCK);
        let (by0, by1) = (y0 / BLOCK, (y1 + BLOCK - 1) / BLOCK);
        let at = |by: i64, bx: i64| sat[by as usize * stride + bx as usize];
        let sum = at(by1, bx1) - at(by0, bx1) - at(by1, bx0) + at(by0, bx0);
        let (w, h) = (self.texture.width as i64, self.texture.height as i64);
        let count = ((bx1 * BLOCK).min(w) - bx0 * BLOCK) * ((by1 * BLOCK).min(h) - by0 * BLOCK);
        (sum.max(0.0), count as f64)
    }

    /// Mean luminance over every texel a triangle with texture coordinates
    /// `uvs` (after the texture transform) can read, wrap modes and bilinear
    /// filtering included, with one texel of margin for rounding; `None` for
    /// non-finite coordinates.
    fn triangle_mean(&self, uvs: [Vec2; 3]) -> Option<f32> {
        if !uvs.iter().all(|uv| uv.is_finite()) {
            return None;
        }
        let lo = uvs[0].min(uvs[1]).min(uvs[2]);
        let hi = uvs[0].max(uvs[1]).max(uvs[2]);
        let t = self.texture;
        let xs = axis_runs(lo.x, hi.x, t.width as i64, t.wrap_s);
        let ys = axis_runs(lo.y, hi.y, t.height as i64, t.wrap_t);
        let (mut sum, mut count) = (0.0, 0.0);
        for &x in &xs {
            for &y in &ys {
                let (s, c) = self.rect(x, y);
                sum += s;
                count += c;
            }
        }
        Some((sum / count.max(1.0)) as f32)
    }
}

/// The texel index runs `[start, end)` along one axis of `n` texels that
/// lookups at coordinates in `[lo, hi]` can read: bilinear filtering reads
/// `floor(c·n − ½)` and the next texel, plus a margin of one texel each side;
/// then the wrap mode maps indices into the texture (repeat: up to two runs;
/// mirrored: the hull of what the run folds onto; clamp: clamped).
fn axis_runs(lo: f32, hi: f32, n: i64, mode: crate::scene::WrapMode) -> Vec<(i64, i64)> {
    use crate::scene::WrapMode;
    // f64 then saturating casts: coordinates far outside the texture give
    // runs longer than the axis, which cover all of it.
    let i0 = ((lo as f64 * n as f64 - 0.5).floor() as i64).saturating_sub(1);
    let i1 = ((hi as f64 * n as f64 - 0.5).floor() as i64).saturating_add(2);
    let len = i1.saturating_sub(i0).saturating_add(1);
    match mode {
        WrapMode::ClampToEdge => vec![(i0.clamp(0, n - 1), i1.clamp(0, n - 1) + 1)],
        _ if len >= n => vec![(0, n)],
        WrapMode::Repeat => {
            let s = i0.rem_euclid(n);
            if s + len <= n {
                vec![(s, s + len)]
            } else {
                vec![(s, n), (0, s + len - n)]
            }
        }
        WrapMode::MirroredRepeat => {
            let fold = |i: i64| {
                let p = i.rem_euclid(2 * n);
                if p < n {
                    p
                } else {
                    2 * n - 1 - p
                }
            };
            let (a, b) = (fold(i0), fold(i1));
            let (mut lo, mut hi) = (a.min(b), a.max(b));
            // A run shorter than the axis crosses at most one fold, at texel
            // 0 (even multiples of n) or n − 1 (odd ones).
            if i0.div_euclid(n) != i1.div_euclid(n) {
                let edge = if i1.div_euclid(n).rem_euclid(2) == 0 {
                    0
                } else {
                    n - 1
                };
                lo = lo.min(edge);
                hi = hi.max(edge);
            }
            vec![(lo, hi + 1)]
        }
    }
}

impl LightList {
    pub fn build(scene: &Scene) -> LightList {
        // Texture means are computed once per texture, not once per triangle.
        let tex_mean: Vec<std::sync::OnceLock<Vec3>> = scene
            .textures
            .iter()
            .map(|_| std::sync::OnceLock::new())
            .collect();
        let emissive: Vec<u32> = (0..scene.tri_material.len() as u32)
            .filter(|&t| scene.materials[scene.tri_material[t as usize] as usize].is_emissive())
            .collect();
        let footprints: Vec<TexelMeans> = scene.textures.iter().map(TexelMeans::new).collect();
        // Each light on its own (a textured one sums the texels it can read:
        // ToyCar's 88,837 took 49–69 ms on one thread), in triangle order
        // whatever the thread count.
        let light = |&t: &u32| {
            let t = t as usize;
            let mat = &scene.materials[scene.tri_material[t] as usize];
            let mut mean = Vec3::from(mat.emission);
            let mut lum_estimate = None;
            if let Some(tex) = &mat.emissive_texture {
                let i = tex.texture as usize;
                mean *= *tex_mean[i].get_or_init(|| scene.textures[i].mean().truncate());
                let uvs = if tex.texcoord == 1 {
                    &scene.uv1
                } else {
                    &scene.uv0
                };
                let uv = scene.indices[t].map(|v| tex.transform(Vec2::from(uvs[v as usize])));
                lum_estimate = footprints[i]
                    .triangle_mean(uv)
                    .map(|m| luminance(Vec3::from(mat.emission)) * m);
            }
            let texture_lum = luminance(mean);
            if !(texture_lum > 0.0) {
                return None;
            }
            // A textured emitter is weighted by the mean of every texel it can
            // read, so NEE rarely picks the black parts of an emissive texture,
            // and a bright spot inside a triangle is never missed (point samples
            // of the texture missed them, and those triangles, picked at the
            // floor weight, were fireflies: ToyCar's 8-spp relMSE varied 8× between
            // seeds). The weight never falls below a small fraction of the whole
            // texture's mean, so no light gets probability zero.
            let lum = lum_estimate.map_or(texture_lum, |e| e.max(TEXTURED_FLOOR * texture_lum));
            let [p0, p1, p2] = scene.triangle(t);
            // In f64: a tiny or huge triangle's f32 cross product under- or overflows.
            let area = crate::scene::triangle_area(p0, p1, p2);
            let normal = crate::scene::triangle_normal(p0, p1, p2);
            if !(area > 0.0) || !area.is_finite() || normal == Vec3::ZERO {
                return None;
            }
            let sides = if mat.double_sided { 2.0 } else { 1.0 };
            Some(Light {
                tri: t as u32,
                p0,
                e1: p1 - p0,
                e2: p2 - p0,
                normal,
                area,
                double_sided: mat.double_sided,
                luminance: lum,
                centroid: (p0 + p1 + p2) / 3.0,
                power: std::f32::consts::PI * lum * area * sides,
                slot: u32::MAX,
            })
        };
        let lights: Vec<Light> = crate::bvh::par_map(&emissive, light)
            .into_iter()
            .flatten()
            .collect();
        let power_dist = Distribution1D::new(&lights.iter().map(|l| l.power).collect::<Vec<_>>());
        let mut list = LightList {
            lights,
            power_dist,
            clusters: Vec::new(),
            cluster_order: Vec::new(),
        };
        if list.lights.len() > MAX_CANDIDATES {
            list.build_clusters();
        }
        list
    }

    pub fn len(&self) -> usize {
        self.lights.len()
    }

    pub fn is_empty(&self) -> bool {
        self.lights.is_empty()
    }

    /// Splits the lights into [`MAX_CANDIDATES`] spatially coherent groups by
    /// recursive median splits of their centroids along the widest axis.
    fn build_clusters(&mut self) {
        let mut order: Vec<u32> = (0..self.lights.len() as u32).collect();
        let mut ranges = vec![(0usize, order.len())];
        while ranges.len() < MAX_CANDIDATES {
            // Split the largest range.
            let (k, &(lo, hi)) = ranges
                .iter()
                .enumerate()
                .max_by_key(|(_, (lo, hi))| hi - lo)
                .expect("ranges is never empty");
            if hi - lo < 2 {
                break;
            }
            let slice = &mut order[lo..hi];
            let (mut min, mut max) = (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY));
            for &i in slice.iter() {
                min = min.min(self.lights[i as usize].centroid);
                max = max.max(self.lights[i as usize].centroid);
            }
            let e = max - min;
            let axis = if e.x >= e.y && e.x >= e.z {
                0
            } else if e.y >= e.z {
                1
            } else {
                2
            };
            let mid = slice.len() / 2;
            let lights = &self.lights;
            slice.select_nth_unstable_by(mid, |a, b| {
                let ca = lights[*a as usize].centroid[axis];
                let cb = lights[*b as usize].centroid[axis];
                ca.total_cmp(&cb).then(a.cmp(b))
            });
            ranges[k] = (lo, lo + mid);
            ranges.push((lo + mid, hi));
        }
        ranges.sort_unstable();
        for (lo, hi) in ranges {
            let members = &order[lo..hi];
            let powers: Vec<f32> = members
                .iter()
                .map(|&i| self.lights[i as usize].power)
                .collect();
            let Some(dist) = Distribution1D::new(&powers) else {
                continue;
            };
            let mut min = Vec3::splat(f32::INFINITY);
            let mut max = Vec3::splat(f32::NEG_INFINITY);
            for &i in members {
                let l = &self.lights[i as usize];
                for p in [l.p0, l.p0 + l.e1, l.p0 + l.e2] {
                    min = min.min(p);
                    max = max.max(p);
                }
            }
            let center = 0.5 * (min + max);
            self.clusters.push(Cluster {
                center,
                radius2: (0.5 * (max - min)).length_squared(),
                power: dist.total as f32,
                first: lo as u32,
                count: (hi - lo) as u32,
                dist,
            });
        }
        for (slot, &i) in order.iter().enumerate() {
            self.lights[i as usize].slot = slot as u32;
        }
        self.cluster_order = order;
    }

    /// The seed's potential contribution `I·SA` of light `l` at `p`, zero when
    /// `p` sees only the light's back. For a planar light the facing test is exact.
    #[inline]
    fn potential(l: &Light, p: Vec3) -> f32 {
        let d = l.centroid - p;
        let d2 = d.length_squared().max(1e-30);
        let cos_l = -l.normal.dot(d) / d2.sqrt();
        let cos_l = if l.double_sided { cos_l.abs() } else { cos_l };
        if !(cos_l > 0.0) {
            return 0.0;
        }
        let solid_angle = (l.area * cos_l / d2).min(2.0 * std::f32::consts::PI);
        l.luminance * solid_angle
    }

    /// Picks a light for shading point `p`; returns its index and probability.
    /// `None` when no light can contribute.
    #[inline]
    pub fn pick(&self, mode: LightPick, p: Vec3, u: f32) -> Option<(usize, f32)> {
        let n = self.lights.len();
        if n == 0 {
            return None;
        }
        match mode {
            LightPick::Uniform => {
                let i = ((u * n as f32) as usize).min(n - 1);
                Some((i, 1.0 / n as f32))
            }
            LightPick::Power => {
                // `find`, not `sample_discrete`: the remapped `u` is not
                // needed, and out of line its division is still paid.
                let d = self.power_dist.as_ref()?;
                let i = d.find(u);
                Some((i, d.pmf(i)))
            }
            LightPick::Contribution => {
                if self.clusters.is_empty() {
                    self.pick_by_contribution(p, u)
                } else {
                    self.pick_clustered(p, u)
                }
            }
        }
    }

    /// The running sum of the lights' potentials at `p` (at most
    /// [`MAX_CANDIDATES`] lights), built on the stack: the CDF of `contribution`.
    fn contribution_sums(&self, p: Vec3) -> [f32; MAX_CANDIDATES] {
        let mut sums = [0f32; MAX_CANDIDATES];
        let mut total = 0.0f32;
        for (i, l) in self.lights.iter().enumerate() {
            total += Self::potential(l, p);
            sums[i] = total;
        }
        sums
    }

    /// The running sum of the clusters' weights `Φ_c / max(d², r²)` at `p`.
    fn cluster_sums(&self, p: Vec3) -> [f32; MAX_CANDIDATES] {
        let mut sums = [0f32; MAX_CANDIDATES];
        let mut total = 0.0f32;
        for (k, c) in self.clusters.iter().enumerate() {
            let d2 = (c.center - p).length_squared();
            total += c.power / d2.max(c.radius2).max(1e-30);
            sums[k] = total;
        }
        sums
    }

    fn pick_by_contribution(&self, p: Vec3, u: f32) -> Option<(usize, f32)> {
        let sums = self.contribution_sums(p);
        let (i, pmf, _) = pick_running_sum(&sums[..self.lights.len()], u)?;
        Some((i, pmf))
    }

    fn pick_clustered(&self, p: Vec3, u: f32) -> Option<(usize, f32)> {
        let sums = self.cluster_sums(p);
        let (k, pk, u2) = pick_running_sum(&sums[..self.clusters.len()], u)?;
        let c = &self.clusters[k];
        // u, rescaled within the chosen cluster's span, picks the light inside it.
        let (j, pj, _) = c.dist.sample_discrete(u2);
        let light = self.cluster_order[(c.first as usize) + j] as usize;
        Some((light, pk * pj))
    }

    /// The light made of triangle `tri`, if it is one (lights are in triangle
    /// order; an emissive triangle with no area is not a light).
    pub fn light_of_tri(&self, tri: u32) -> Option<usize> {
        self.lights.binary_search_by_key(&tri, |l| l.tri).ok()
    }

    /// The probability that [`LightList::pick`] at `p` returns light `i`
    /// (the pmf it returns with `i`, bit for bit: the same running sums;
    /// zero where it cannot pick `i`). MIS needs it for lights that a bounce
    /// ray hit.
    #[inline]
    pub fn pmf(&self, mode: LightPick, p: Vec3, i: usize) -> f32 {
        let n = self.lights.len();
        match mode {
            LightPick::Uniform => 1.0 / n as f32,
            LightPick::Power => self.power_dist.as_ref().map_or(0.0, |d| d.pmf(i)),
            LightPick::Contribution if self.clusters.is_empty() => {
                running_sum_pmf(&self.contribution_sums(p)[..n], i)
            }
            LightPick::Contribution => {
                let slot = self.lights[i].slot;
                let Some(k) = self
                    .clusters
                    .iter()
                    .position(|c| (c.first..c.first + c.count).contains(&slot))
                else {
                    return 0.0;
                };
                let c = &self.clusters[k];
                let pk = running_sum_pmf(&self.cluster_sums(p)[..self.clusters.len()], k);
                pk * c.dist.pmf((slot - c.first) as usize)
            }
        }
    }

    /// A uniform point on light `i`: returns the point and its barycentrics `(b1, b2)`.
    #[inline]
    pub fn sample_point(&self, i: usize, u: f32, v: f32) -> (Vec3, Vec2) {
        let l = &self.lights[i];
        let b = crate::sampling::uniform_triangle(u, v);
        (light_point(l.p0, l.e1, l.e2, b), b)
    }
}

/// The point at barycentrics `b` of the light triangle with corner `p0` and
/// edges `e1`, `e2`: [`LightList::sample_point`]'s, and the CPU lane
/// loop's, which holds the lights' fields in arrays.
#[inline(always)]
pub fn light_point(p0: Vec3, e1: Vec3, e2: Vec3, b: Vec2) -> Vec3 {
    p0 + b.x * e1 + b.y * e2
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::{Texture, WrapMode};

    fn spot_texture(n: u32, spot: (u32, u32), wrap: WrapMode) -> Texture {
        let mut texels = vec![[0.0f32, 0.0, 0.0, 1.0]; (n * n) as usize];
        texels[(spot.1 * n + spot.0) as usize] = [100.0, 100.0, 100.0, 1.0];
        Texture {
            width: n,
            height: n,
            texels: texels.into(),
            wrap_s: wrap,
            wrap_t: wrap,
            nearest: false,
            name: "spot".into(),
        }
    }

    #[test]
    fn axis_runs_cover_every_texel_a_lookup_can_read() {
        // Brute force: every texel index the bilinear lookup of `sample` can
        // touch, for coordinates across the range, lies in the runs.
        let n = 8i64;
        for mode in [
            WrapMode::Repeat,
            WrapMode::MirroredRepeat,
            WrapMode::ClampToEdge,
        ] {
            for (lo, hi) in [
                (0.1f32, 0.2f32),
                (0.9, 1.15),
                (-0.3, -0.1),
                (1.9, 2.2),
                (-3.0, 5.0),
                (0.0, 0.0),
            ] {
                let runs = axis_runs(lo, hi, n, mode);
                let covered = |i: i64| runs.iter().any(|&(s, e)| (s..e).contains(&i));
                assert!(
                    runs.iter().all(|&(s, e)| 0 <= s && s < e && e <= n),
                    "{mode:?} {runs:?}"
                );
                for k in 0..=200 {
                    let c = lo + (hi - lo) * k as f32 / 200.0;
                    let t = spot_texture(n as u32, (0, 0), mode);
                    // Which texels does a lookup at c read? Probe with one
                    // bright texel at a time.
                    for i in 0..n {
                        let mut probe = t.clone();
                        let mut texels = vec![[0.0; 4]; (n * n) as usize];
                        for y in 0..n {
                            texels[(y * n + i) as usize] = [1.0; 4];
                        }
                        probe.texels = texels.into();
                        if probe.sample(Vec2::new(c, 0.5)).x > 0.0 {
                            assert!(
                                covered(i),
                                "{mode:?}: c = {c} reads texel {i}, runs {runs:?}"
                            );
                        }
                    }
                }
            }
        }
        // Coordinates far outside the texture cover the whole axis.
        assert_eq!(axis_runs(-1e30, 1e30, n, WrapMode::Repeat), vec![(0, n)]);
        assert_eq!(axis_runs(0.9, 1.1, n, WrapMode::Repeat).len(), 2);
    }

    #[test]
    fn a_bright_texel_inside_a_triangle_is_never_missed() {
        // One 100-unit texel in a black texture inside a triangle: the
        // footprint mean sees it wherever it is, summed texel by texel (small
        // footprint) or through the blocks (large).
        for (n, spot, uvs) in [
            (
                64u32,
                (20u32, 9u32),
                [
                    Vec2::new(0.25, 0.1),
                    Vec2::new(0.4, 0.1),
                    Vec2::new(0.25, 0.2),
                ],
            ),
            (
                256,
                (200, 37),
                [
                    Vec2::new(0.0, 0.0),
                    Vec2::new(1.0, 0.0),
                    Vec2::new(0.0, 1.0),
                ],
            ),
        ] {
            let t = spot_texture(n, spot, WrapMode::Repeat);
            let m = TexelMeans::new(&t).triangle_mean(uvs).unwrap();
            // The bright texel's luminance spread over at most the footprint.
            assert!(m > 0.0, "missed: {m}");
            let texels =
                ((uvs[1].x - uvs[0].x) * n as f32 + 4.0) * ((uvs[2].y - uvs[0].y) * n as f32 + 4.0);
            assert!(
                m >= 100.0 / (texels * 1.5),
                "n {n}: mean {m} below 100 / {texels}"
            );
        }
        // The whole texture through the blocks is its exact mean.
        let t = spot_texture(256, (3, 250), WrapMode::ClampToEdge);
        let m = TexelMeans::new(&t)
            .triangle_mean([
                Vec2::new(-1.0, -1.0),
                Vec2::new(2.0, -1.0),
                Vec2::new(-1.0, 2.0),
            ])
            .unwrap();
        assert!((m - 100.0 / 65536.0).abs() < 1e-9, "{m}");
        assert_eq!(TexelMeans::new(&t).triangle_mean([Vec2::NAN; 3]), None);
    }
}
