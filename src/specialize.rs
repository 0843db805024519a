//! Scene-driven specialisation: skip whatever a scene does not need.
//!
//! [`FeatureSet::analyse`] looks at a prepared scene and the render settings
//! once, before any sample is taken: how many lights, what is textured, whether
//! vertex colours matter, whether a sky can be seen at all (a watertight scene
//! around the camera hides it), which faces are double-sided, whether any
//! emitter lies in the camera's view. [`Specialization::choose`] turns that into
//! the set of [`Skip`]s a render uses; each one removes work whose result the
//! scene makes zero or constant, so no skip changes the answer
//! (`tests/specialize.rs` checks each one by a per-pixel z-test on every backend).
//!
//! How the skips reach the kernels:
//! * CPU: the six data skips ([`Skip::COMPILED`]) are a const generic of
//!   `cpu::kernel::trace_path`; [`crate::cpu::kernel::path_kernel`] picks the
//!   monomorphised kernel once per render, so the skipped code is not in the
//!   loop at all. The three per-sample early-outs ([`Skip::ShadowCull`],
//!   [`Skip::ZeroThroughput`], [`Skip::LastBounce`]) are tests on values that
//!   only exist per sample; there, "general" means the test is not made.
//! * GPU: every skip is a boolean specialisation constant (`constant_id` =
//!   the skip's index, see `shaders/kernel.glsl`), fixed when the pipeline is
//!   created, so the driver compiles the skipped code out.
//!
//! `--skips none` renders with the general kernel (every skip off), `--skips
//! LIST` allows only the named ones, and `--explain` prints what was found and
//! chosen.

use crate::cpu::kernel::{Estimator, KernelParams};
use crate::geometry::intersect::{intersect_triangle, RayPrecomp};
use crate::geometry::Ray;
use crate::render::PreparedScene;
use crate::scene::Scene;
use glam::Vec3;
use serde::Serialize;
use std::time::Instant;

/// One piece of work a scene can make unnecessary. The discriminant is the bit
/// in a [`SkipSet`] and the GPU's specialisation constant id.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Skip {
    /// Next-event estimation and its shadow rays: no emitters, or `--estimator naive`.
    Nee = 0,
    /// The light CDF search: exactly one light, picked with probability 1.
    LightCdf = 1,
    /// UV interpolation and texture fetches: nothing is textured.
    Textures = 2,
    /// Vertex-colour interpolation: no COLOR_0, or all of it white.
    VertexColors = 3,
    /// The sky lookup for escaped rays: no sky, or a closed scene around the camera.
    Sky = 4,
    /// Emission lookups at path vertices: no emitter can be seen (none exist,
    /// or with NEE none lies in the camera's view).
    HitEmission = 5,
    /// The shadow ray whose light point faces away, whose emission is zero,
    /// or whose `f·cosθ` is zero.
    ShadowCull = 6,
    /// Continuing a path whose throughput is zero (a black surface).
    ZeroThroughput = 7,
    /// The bounce ray from the last vertex whose hit could still add light
    /// (with NEE and no sky the next hit adds nothing).
    LastBounce = 8,
}

impl Skip {
    pub const ALL: [Skip; 9] = [
        Skip::Nee,
        Skip::LightCdf,
        Skip::Textures,
        Skip::VertexColors,
        Skip::Sky,
        Skip::HitEmission,
        Skip::ShadowCull,
        Skip::ZeroThroughput,
        Skip::LastBounce,
    ];
    /// The skips the CPU compiles in or out (a const generic); the others are
    /// per-sample tests.
    pub const COMPILED: u32 = 0b11_1111;

    pub const fn bit(self) -> u32 {
        1 << self as u32
    }

    /// The `--skips` name.
    pub fn name(self) -> &'static str {
        match self {
            Skip::Nee => "nee",
            Skip::LightCdf => "light-cdf",
            Skip::Textures => "textures",
            Skip::VertexColors => "vertex-colors",
            Skip::Sky => "sky",
            Skip::HitEmission => "hit-emission",
            Skip::ShadowCull => "shadow-cull",
            Skip::ZeroThroughput => "zero-throughput",
            Skip::LastBounce => "last-bounce",
        }
    }

    /// The GLSL name of the specialisation constant.
    pub fn glsl_name(self) -> String {
        format!("SKIP_{}", self.name().replace('-', "_").to_uppercase())
    }

    /// What the skip leaves out, for `--explain`.
    pub fn what(self) -> &'static str {
        match self {
            Skip::Nee => "next-event estimation and shadow rays",
            Skip::LightCdf => "light CDF search",
            Skip::Textures => "UV interpolation and texture fetches",
            Skip::VertexColors => "vertex-colour interpolation",
            Skip::Sky => "sky lookup for escaped rays",
            Skip::HitEmission => "emission lookup at path vertices",
            Skip::ShadowCull => "shadow rays that cannot carry light",
            Skip::ZeroThroughput => "paths after their throughput is zero",
            Skip::LastBounce => "the last bounce ray when its hit cannot add light",
        }
    }
}

/// A set of [`Skip`]s, as bits.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
pub struct SkipSet(pub u32);

impl SkipSet {
    pub const NONE: SkipSet = SkipSet(0);
    pub const ALL: SkipSet = SkipSet((1 << Skip::ALL.len()) - 1);

    pub fn has(self, s: Skip) -> bool {
        self.0 & s.bit() != 0
    }

    pub fn with(self, s: Skip) -> SkipSet {
        SkipSet(self.0 | s.bit())
    }

    pub fn without(self, s: Skip) -> SkipSet {
        SkipSet(self.0 & !s.bit())
    }

    pub fn iter(self) -> impl Iterator<Item = Skip> {
        Skip::ALL.into_iter().filter(move |&s| self.has(s))
    }

    /// `all`, `none`, or a comma-separated list of skip names.
    pub fn parse(s: &str) -> Result<SkipSet, String> {
        match s.trim() {
            "all" => return Ok(SkipSet::ALL),
            "none" => return Ok(SkipSet::NONE),
            _ => {}
        }
        let mut set = SkipSet::NONE;
        for name in s.split(',').map(str::trim).filter(|n| !n.is_empty()) {
            let skip = Skip::ALL
                .into_iter()
                .find(|k| k.name() == name)
                .ok_or_else(|| {
                    let names: Vec<_> = Skip::ALL.iter().map(|k| k.name()).collect();
                    format!(
                        "unknown skip `{name}`: expected all, none or a comma-separated list of {}",
                        names.join(", ")
                    )
                })?;
            set = set.with(skip);
        }
        Ok(set)
    }

    pub fn names(self) -> Vec<&'static str> {
        self.iter().map(Skip::name).collect()
    }
}

/// How many lights, in the classes the kernels care about.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum LightClass {
    None,
    One,
    /// Up to [`crate::lights::MAX_CANDIDATES`]: contribution picking scores each one.
    Few,
    /// More: contribution picking goes through clusters.
    Many,
}

/// Which faces of the scene's materials are double-sided.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Sides {
    Single,
    Double,
    Mixed,
}

/// What a scene (with its render settings) uses.
#[derive(Clone, Debug, Serialize)]
pub struct FeatureSet {
    pub triangles: usize,
    pub lights: usize,
    pub light_class: LightClass,
    pub base_color_textures: bool,
    pub emissive_textures: bool,
    /// COLOR_0 present with some vertex not white.
    pub vertex_colors: bool,
    /// The TEXCOORD sets a texture reads.
    pub uv_sets: Vec<u32>,
    /// A sky with non-zero radiance is on.
    pub sky: bool,
    /// Every edge is shared by an even number of triangles and the camera is
    /// inside (odd crossing parity): no ray from the camera or a surface can
    /// escape to the sky. `None` when not analysed (no sky to hide).
    pub closed: Option<bool>,
    pub sides: Sides,
    /// Some emitter's emitting face intersects the camera's view cone.
    pub emitters_in_view: bool,
    pub analysis_seconds: f64,
}

impl FeatureSet {
    pub fn analyse(ps: &PreparedScene, p: &KernelParams) -> FeatureSet {
        let start = Instant::now();
        let scene = &ps.scene;
        let lights = ps.lights.len();
        let light_class = match lights {
            0 => LightClass::None,
            1 => LightClass::One,
            n if n <= crate::lights::MAX_CANDIDATES => LightClass::Few,
            _ => LightClass::Many,
        };
        let base_color_textures = scene
            .materials
            .iter()
            .any(|m| m.base_color_texture.is_some());
        let emissive_textures = scene
            .materials
            .iter()
            .any(|m| m.is_emissive() && m.emissive_texture.is_some());
        let uv_sets = uv_sets_read(scene);
        let vertex_colors = vertex_colors_vary(scene);
        let sky = p.sky.is_some_and(|s| s != Vec3::ZERO);
        let doubles = scene.materials.iter().filter(|m| m.double_sided).count();
        let sides = match doubles {
            0 => Sides::Single,
            d if d == scene.materials.len() => Sides::Double,
            _ => Sides::Mixed,
        };
        FeatureSet {
            triangles: scene.triangle_count(),
            lights,
            light_class,
            base_color_textures,
            emissive_textures,
            vertex_colors,
            uv_sets,
            sky,
            closed: sky.then(|| ps.is_closed()),
            sides,
            emitters_in_view: emitters_in_view(ps, p),
            analysis_seconds: start.elapsed().as_secs_f64(),
        }
    }
}

/// The TEXCOORD sets some texture reads (an emissive texture only counts on
/// an emissive material: the kernels never read it otherwise).
pub fn uv_sets_read(scene: &Scene) -> Vec<u32> {
    let mut sets: Vec<u32> = scene
        .materials
        .iter()
        .flat_map(|m| {
            let e = m.emissive_texture.as_ref().filter(|_| m.is_emissive());
            [m.base_color_texture.as_ref(), e]
        })
        .flatten()
        .map(|t| t.texcoord)
        .collect();
    sets.sort_unstable();
    sets.dedup();
    sets
}

/// Whether the scene has COLOR_0 with some vertex not white (alpha is ignored).
pub fn vertex_colors_vary(scene: &Scene) -> bool {
    scene.features.vertex_colors && scene.colors.iter().any(|c| c[..3] != [1.0; 3])
}

/// The skips a render uses, and why each of the others is not used.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct Specialization {
    pub skips: SkipSet,
}

impl Specialization {
    /// The general kernel: every skip off.
    pub const GENERAL: Specialization = Specialization {
        skips: SkipSet::NONE,
    };

    /// Every skip in `allowed` that `f` and `p` make harmless.
    pub fn choose(f: &FeatureSet, p: &KernelParams, allowed: SkipSet) -> Specialization {
        let skips = Skip::ALL
            .into_iter()
            .filter(|&s| allowed.has(s) && applies(s, f, p).is_ok())
            .fold(SkipSet::NONE, SkipSet::with);
        Specialization { skips }
    }

    /// [`FeatureSet::analyse`] then [`Specialization::choose`]: what a render
    /// of `ps` with `p` (whose own `spec` is ignored) uses.
    pub fn for_scene(ps: &PreparedScene, p: &KernelParams, allowed: SkipSet) -> Specialization {
        Specialization::choose(&FeatureSet::analyse(ps, p), p, allowed)
    }

    pub fn has(self, s: Skip) -> bool {
        self.skips.has(s)
    }

    /// The const-generic mask of the CPU kernel.
    pub fn compiled_mask(self) -> u32 {
        self.skips.0 & Skip::COMPILED
    }
}

/// `Ok(reason)` when skip `s` is harmless for this scene and these settings,
/// `Err(reason)` when the work is needed.
pub fn applies(s: Skip, f: &FeatureSet, p: &KernelParams) -> Result<String, String> {
    let nee = p.estimator != Estimator::Naive && f.lights > 0;
    let mis = p.estimator == Estimator::Mis && f.lights > 0;
    let sky_seen = f.sky && f.closed != Some(true);
    let yes = |c: bool, ok: &str, no: &str| if c { Ok(ok.into()) } else { Err(no.into()) };
    match s {
        Skip::Nee => yes(
            !nee,
            if f.lights == 0 {
                "no emitters"
            } else {
                "--estimator naive"
            },
            "the scene has emitters and the estimator is NEE or MIS",
        ),
        Skip::LightCdf => yes(
            f.lights == 1,
            "one light",
            if f.lights == 0 {
                "no lights to pick"
            } else {
                "more than one light"
            },
        ),
        Skip::Textures => yes(
            !f.base_color_textures && !f.emissive_textures,
            "nothing is textured",
            "textures are read",
        ),
        Skip::VertexColors => yes(
            !f.vertex_colors,
            "no COLOR_0, or all of it white",
            "vertex colours vary",
        ),
        Skip::Sky => match (f.sky, f.closed) {
            (false, _) => Ok("no sky".into()),
            (true, Some(true)) => Ok("the scene is closed around the camera".into()),
            _ => Err("a sky can be seen".into()),
        },
        Skip::HitEmission => {
            if f.lights == 0 {
                Ok("no emitters".into())
            } else if mis {
                Err("MIS counts emitters where bounces hit them".into())
            } else if nee && !f.emitters_in_view {
                Ok("NEE, and no emitter faces the camera's view".into())
            } else if nee {
                Err("an emitter lies in the camera's view".into())
            } else {
                Err("the naive estimator counts emitters where paths hit them".into())
            }
        }
        Skip::ShadowCull => yes(nee, "NEE traces shadow rays", "no shadow rays are traced"),
        Skip::ZeroThroughput => Ok("always harmless".into()),
        Skip::LastBounce => yes(
            nee && !mis && !sky_seen,
            "NEE, and no sky can be seen",
            if nee && !mis {
                "a sky can be seen"
            } else {
                "the last hit's emission counts"
            },
        ),
    }
}

/// One line per skip: chosen or not, and why; for `--explain` and `--json`.
#[derive(Clone, Debug, Serialize)]
pub struct SkipReport {
    pub skip: &'static str,
    pub what: &'static str,
    pub used: bool,
    pub reason: String,
}

#[derive(Clone, Debug, Serialize)]
pub struct SpecializationReport {
    pub features: FeatureSet,
    /// The skips allowed by `--skips`.
    pub allowed: Vec<&'static str>,
    pub skips: Vec<SkipReport>,
    /// Backend-specific notes: what was built, uploaded or left out.
    pub notes: Vec<String>,
}

impl SpecializationReport {
    pub fn new(
        f: &FeatureSet,
        p: &KernelParams,
        allowed: SkipSet,
        spec: Specialization,
    ) -> SpecializationReport {
        let skips = Skip::ALL
            .into_iter()
            .map(|s| {
                let reason = match applies(s, f, p) {
                    Ok(r) if !allowed.has(s) => format!("{r}, but not allowed by --skips"),
                    Ok(r) | Err(r) => r,
                };
                SkipReport {
                    skip: s.name(),
                    what: s.what(),
                    used: spec.has(s),
                    reason,
                }
            })
            .collect();
        SpecializationReport {
            features: f.clone(),
            allowed: allowed.names(),
            skips,
            notes: Vec::new(),
        }
    }

    /// The `--explain` text.
    pub fn text(&self) -> String {
        let f = &self.features;
        let yn = |b: bool| if b { "yes" } else { "no" };
        let mut s = String::from("scene features:\n");
        s += &format!("  triangles          {}\n", f.triangles);
        s += &format!("  lights             {} ({:?})\n", f.lights, f.light_class);
        s += &format!(
            "  textures           base colour: {}, emission: {}, UV sets read: {:?}\n",
            yn(f.base_color_textures),
            yn(f.emissive_textures),
            f.uv_sets
        );
        s += &format!("  vertex colours     {}\n", yn(f.vertex_colors));
        let closed = match f.closed {
            Some(c) => yn(c),
            None => "not analysed (no sky)",
        };
        s += &format!("  sky                {}, closed: {closed}\n", yn(f.sky));
        s += &format!("  sides              {:?}\n", f.sides);
        s += &format!("  emitters in view   {}\n", yn(f.emitters_in_view));
        s += &format!("  analysis           {:.3} ms\n", f.analysis_seconds * 1e3);
        s += "code paths:\n";
        for k in &self.skips {
            let state = if k.used { "skipped " } else { "compiled" };
            s += &format!("  {state}  {:<16} {} — {}\n", k.skip, k.what, k.reason);
        }
        for n in &self.notes {
            s += &format!("  note: {n}\n");
        }
        s
    }
}

/// Whether the camera can see some emitter's emitting face: each emitter's
/// bounding sphere against a cone around the view frustum (widened a little,
/// so rounding never hides a visible one), and its plane against the camera.
fn emitters_in_view(ps: &PreparedScene, p: &KernelParams) -> bool {
    let cam = &ps.scene.camera;
    let forward = -cam.world_from_camera.z_axis;
    let tan_half = cam.tan_half_yfov;
    let aspect = p.width as f32 / p.height as f32;
    // The frustum's corner ray makes the widest angle with the forward axis.
    let cone = (tan_half * (1.0 + aspect * aspect).sqrt()).atan() + 1e-3;
    ps.lights.lights.iter().any(|l| {
        let (a, b, c) = (l.p0, l.p0 + l.e1, l.p0 + l.e2);
        let center = (a + b + c) / 3.0;
        let radius = [a, b, c]
            .iter()
            .map(|v| v.distance(center))
            .fold(0.0, f32::max)
            * (1.0 + 1e-4);
        let to = center - cam.origin;
        let dist = to.length();
        // The camera on the back side of a one-sided emitter's plane sees
        // none of it (with a margin of rounding, counted as in front).
        let facing = l.double_sided || l.normal.dot(cam.origin - a) >= -1e-5 * (dist + radius);
        if !facing {
            return false;
        }
        if dist <= radius {
            return true;
        }
        let angle = (to.dot(forward) / dist).clamp(-1.0, 1.0).acos();
        angle <= cone + (radius / dist).min(1.0).asin()
    })
}

// Directions with no simple relation to axis-aligned or symmetric geometry.
const DIRS: [[f32; 3]; 6] = [
    [0.5773, 0.6163, 0.5358],
    [-0.4131, 0.7247, -0.5516],
    [0.8101, -0.3533, 0.4679],
    [-0.2977, -0.6712, 0.6786],
    [0.1183, 0.2371, -0.9642],
    [-0.7429, -0.1861, -0.6431],
];

/// Whether the scene is closed around the camera: every edge (vertices welded
/// by position) is shared by an even number of triangles, and rays from the
/// camera cross the surface an odd number of times. Rays that pass within a
/// rounding margin of an edge are not counted; two clean rays must agree.
pub fn closed_around_camera(ps: &PreparedScene) -> bool {
    let scene = &ps.scene;
    let origin = scene.camera.origin;
    let dir = |d: [f32; 3]| Vec3::from(d).normalize();
    // Cheap first: a ray from the camera that escapes (through the BVH) ends
    // it for the usual open scene, before any work proportional to its size.
    if DIRS.iter().any(|&d| {
        ps.bvh
            .intersect(&Ray {
                origin,
                dir: dir(d),
                t_max: f32::INFINITY,
            })
            .is_none()
    }) {
        return false;
    }
    // Weld vertices by position (sorting, not hashing: a million triangles
    // take tens of milliseconds), then count each undirected edge.
    let key = |i: usize| scene.positions[i].map(|c| (c + 0.0).to_bits());
    let mut order: Vec<u32> = (0..scene.positions.len() as u32).collect();
    order.sort_unstable_by_key(|&i| key(i as usize));
    let mut ids = vec![0u32; scene.positions.len()];
    let mut next = 0u32;
    for (k, &i) in order.iter().enumerate() {
        if k > 0 && key(order[k - 1] as usize) != key(i as usize) {
            next += 1;
        }
        ids[i as usize] = next;
    }
    let mut edges: Vec<u64> = Vec::with_capacity(3 * scene.indices.len());
    for tri in &scene.indices {
        let v = tri.map(|i| ids[i as usize]);
        for (a, b) in [(v[0], v[1]), (v[1], v[2]), (v[2], v[0])] {
            edges.push(((a.min(b) as u64) << 32) | a.max(b) as u64);
        }
    }
    edges.sort_unstable();
    if edges.chunk_by(|a, b| a == b).any(|run| run.len() % 2 != 0) {
        return false;
    }
    let mut parities = Vec::new();
    for d in DIRS {
        let ray = Ray {
            origin,
            dir: dir(d),
            t_max: f32::INFINITY,
        };
        let r = RayPrecomp::new(&ray);
        let mut crossings = 0u32;
        let mut clean = true;
        for t in 0..scene.triangle_count() {
            let [a, b, c] = scene.triangle(t);
            if let Some(h) = intersect_triangle(&r, a, b, c, f32::INFINITY) {
                let b0 = 1.0 - h.b1 - h.b2;
                if b0.min(h.b1).min(h.b2) < 1e-4 {
                    clean = false;
                    break;
                }
                crossings += 1;
            }
        }
        if clean {
            parities.push(crossings % 2);
            if parities.len() == 2 {
                break;
            }
        }
    }
    parities.len() == 2 && parities.iter().all(|&c| c == 1)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn skip_names_parse_back() {
        for s in Skip::ALL {
            assert_eq!(SkipSet::parse(s.name()).unwrap(), SkipSet::NONE.with(s));
        }
        assert_eq!(SkipSet::parse("all").unwrap(), SkipSet::ALL);
        assert_eq!(SkipSet::parse("none").unwrap(), SkipSet::NONE);
        assert_eq!(
            SkipSet::parse("sky, nee").unwrap(),
            SkipSet::NONE.with(Skip::Sky).with(Skip::Nee)
        );
        let e = SkipSet::parse("nee,warp").unwrap_err();
        assert!(e.contains("warp") && e.contains("light-cdf"), "{e}");
        for (i, s) in Skip::ALL.into_iter().enumerate() {
            assert_eq!(s as usize, i, "ALL is in discriminant order");
        }
        assert_eq!(Skip::COMPILED, (0..6).map(|i| 1 << i).sum::<u32>());
    }
}
