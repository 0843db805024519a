//! Scenes embedded in the binary, addressed as `builtin:NAME`:
//!
//! * `cornell` — the classic Cornell box (measured geometry of the Cornell
//!   Program of Computer Graphics, in metres), one quad light under the ceiling.
//!   It is what `hemi render` renders when no scene is given.
//! * `cornell-multilight` — the same box lit by five lights of different sizes,
//!   colours and powers, for testing light selection.
//! * `furnace` — a closed geodesic sphere, albedo 0.5 and emission 1 on every face, seen
//!   from inside: every pixel's expected radiance is `Le/(1−a) = 2`.

use super::{Camera, Enclosure, Material, Scene, SceneError};
use glam::Vec3;

pub const NAMES: [&str; 4] = ["cornell", "cornell-multilight", "furnace", "furnace-cube"];

pub fn by_name(name: &str) -> Result<Scene, SceneError> {
    match name {
        "cornell" => Ok(cornell_box()),
        "cornell-multilight" => Ok(cornell_multilight()),
        "furnace" => Ok(furnace(0.5, 1.0)),
        "furnace-cube" => Ok(furnace_cube(0.5, 1.0)),
        _ => Err(SceneError::Invalid(format!(
            "unknown built-in scene '{name}' (known: {})",
            NAMES.join(", ")
        ))),
    }
}

/// Accumulates triangles with per-triangle materials into a [`Scene`]
/// (also used by the stress suite's scenes).
pub(crate) struct Builder {
    pub(crate) scene: Scene,
}

impl Builder {
    pub(crate) fn new(source: &str) -> Builder {
        Builder {
            scene: Scene {
                source: source.into(),
                ..Scene::default()
            },
        }
    }

    pub(crate) fn material(&mut self, m: Material) -> u32 {
        self.scene.materials.push(m);
        (self.scene.materials.len() - 1) as u32
    }

    pub(crate) fn vertex(&mut self, p: Vec3) -> u32 {
        let s = &mut self.scene;
        s.positions.push(p.into());
        s.uv0.push([0.0; 2]);
        s.uv1.push([0.0; 2]);
        s.colors.push([1.0; 4]);
        (s.positions.len() - 1) as u32
    }

    /// One triangle of existing vertices, in the given (counter-clockwise front) order.
    pub(crate) fn triangle(&mut self, ids: [u32; 3], material: u32) {
        self.scene.indices.push(ids);
        self.scene.tri_material.push(material);
    }

    /// A planar quad `a b c d` (in order around its edge), wound so that its front
    /// face points along `front` (the side it emits from, if it emits).
    pub(crate) fn quad(&mut self, corners: [Vec3; 4], front: Vec3, material: u32) {
        let [a, b, c, d] = corners;
        let n = (b - a).cross(c - a);
        let (a, b, c, d) = if n.dot(front) >= 0.0 {
            (a, b, c, d)
        } else {
            (a, d, c, b)
        };
        let ids = [a, b, c, d].map(|p| self.vertex(p));
        self.scene.indices.push([ids[0], ids[1], ids[2]]);
        self.scene.indices.push([ids[0], ids[2], ids[3]]);
        self.scene.tri_material.extend([material, material]);
    }

    /// The scene with `camera`; its enclosure is its bounding box, open through
    /// the faces in `open_faces` (bits as in [`Enclosure::open_faces`]).
    pub(crate) fn finish(mut self, camera: Camera, open_faces: u8) -> Scene {
        self.scene.camera = camera;
        self.scene.enclosure = Some(Enclosure::new(self.scene.bounds(), open_faces));
        self.scene
    }
}

fn diffuse(name: &str, rgb: [f32; 3]) -> Material {
    Material {
        name: name.into(),
        base_color: [rgb[0], rgb[1], rgb[2], 1.0],
        ..Material::default()
    }
}

fn emitter(name: &str, radiance: [f32; 3]) -> Material {
    Material {
        name: name.into(),
        base_color: [0.0, 0.0, 0.0, 1.0],
        emission: radiance,
        ..Material::default()
    }
}

fn mm(x: f32, y: f32, z: f32) -> Vec3 {
    Vec3::new(x, y, z) * 0.001
}

/// The box without its light: walls, floor, ceiling and the two blocks.
fn cornell_shell(b: &mut Builder) {
    let white = b.material(diffuse("white", [0.725, 0.71, 0.68]));
    let red = b.material(diffuse("red", [0.63, 0.065, 0.05]));
    let green = b.material(diffuse("green", [0.14, 0.45, 0.091]));
    let up = Vec3::Y;
    let quads: [([Vec3; 4], Vec3, u32); 5] = [
        (
            [
                mm(552.8, 0.0, 0.0),
                mm(0.0, 0.0, 0.0),
                mm(0.0, 0.0, 559.2),
                mm(549.6, 0.0, 559.2),
            ],
            up,
            white,
        ),
        (
            [
                mm(556.0, 548.8, 0.0),
                mm(556.0, 548.8, 559.2),
                mm(0.0, 548.8, 559.2),
                mm(0.0, 548.8, 0.0),
            ],
            -up,
            white,
        ),
        (
            [
                mm(549.6, 0.0, 559.2),
                mm(0.0, 0.0, 559.2),
                mm(0.0, 548.8, 559.2),
                mm(556.0, 548.8, 559.2),
            ],
            -Vec3::Z,
            white,
        ),
        (
            [
                mm(0.0, 0.0, 559.2),
                mm(0.0, 0.0, 0.0),
                mm(0.0, 548.8, 0.0),
                mm(0.0, 548.8, 559.2),
            ],
            Vec3::X,
            green,
        ),
        (
            [
                mm(552.8, 0.0, 0.0),
                mm(549.6, 0.0, 559.2),
                mm(556.0, 548.8, 559.2),
                mm(556.0, 548.8, 0.0),
            ],
            -Vec3::X,
            red,
        ),
    ];
    for (q, front, m) in quads {
        b.quad(q, front, m);
    }
    // Blocks: the top face and four sides, each wound to face outwards from the block centre.
    let blocks: [[[f32; 2]; 4]; 2] = [
        [[130.0, 65.0], [82.0, 225.0], [240.0, 272.0], [290.0, 114.0]],
        [
            [423.0, 247.0],
            [265.0, 296.0],
            [314.0, 456.0],
            [472.0, 406.0],
        ],
    ];
    for (footprint, height) in blocks.iter().zip([165.0f32, 330.0]) {
        let center = footprint
            .iter()
            .fold(Vec3::ZERO, |acc, p| acc + mm(p[0], height * 0.5, p[1]))
            / 4.0;
        let top = footprint.map(|p| mm(p[0], height, p[1]));
        b.quad(top, up, white);
        for i in 0..4 {
            let [x0, z0] = footprint[i];
            let [x1, z1] = footprint[(i + 1) % 4];
            let side = [
                mm(x0, 0.0, z0),
                mm(x0, height, z0),
                mm(x1, height, z1),
                mm(x1, 0.0, z1),
            ];
            let mid = (side[0] + side[2]) * 0.5;
            let outward = (mid - center) * Vec3::new(1.0, 0.0, 1.0);
            b.quad(side, outward, white);
        }
    }
}

/// The Cornell box is open towards the camera: its face at z = 0 (minimum z).
pub const CORNELL_OPEN_FACES: u8 = 1 << 4;

fn cornell_camera() -> Camera {
    // The measured camera: 35 mm focal length on a 25 mm film back.
    let yfov = 2.0 * (12.5f32 / 35.0).atan();
    let mut cam = Camera::look_at(
        mm(278.0, 273.0, -800.0),
        mm(278.0, 273.0, 0.0),
        Vec3::Y,
        yfov,
    );
    cam.name = "cornell".into();
    cam
}

/// The classic Cornell box. The light sits 0.1 mm under the ceiling so the two
/// coplanar surfaces of the measured data don't overlap.
pub fn cornell_box() -> Scene {
    let mut b = Builder::new("builtin:cornell");
    cornell_shell(&mut b);
    let light = b.material(emitter("light", [17.0, 12.0, 4.0]));
    let y = 548.7;
    b.quad(
        [
            mm(343.0, y, 227.0),
            mm(343.0, y, 332.0),
            mm(213.0, y, 332.0),
            mm(213.0, y, 227.0),
        ],
        -Vec3::Y,
        light,
    );
    b.finish(cornell_camera(), CORNELL_OPEN_FACES)
}

/// The Cornell box lit by five lights spanning two orders of magnitude in power.
pub fn cornell_multilight() -> Scene {
    let mut b = Builder::new("builtin:cornell-multilight");
    cornell_shell(&mut b);
    let y = 548.7;
    let lights: [([f32; 3], [f32; 4]); 4] = [
        ([40.0, 30.0, 10.0], [100.0, 160.0, 100.0, 160.0]),
        ([2.0, 4.0, 12.0], [380.0, 500.0, 380.0, 500.0]),
        ([0.5, 0.5, 0.5], [250.0, 310.0, 200.0, 400.0]),
        ([60.0, 10.0, 10.0], [420.0, 440.0, 60.0, 80.0]),
    ];
    for (i, (rgb, [x0, x1, z0, z1])) in lights.into_iter().enumerate() {
        let m = b.material(emitter(&format!("light{i}"), rgb));
        b.quad(
            [mm(x0, y, z0), mm(x1, y, z0), mm(x1, y, z1), mm(x0, y, z1)],
            -Vec3::Y,
            m,
        );
    }
    // A small double-sided panel on the back wall facing the camera.
    let m = b.material(Material {
        double_sided: true,
        ..emitter("panel", [3.0, 6.0, 3.0])
    });
    let z = 558.0;
    b.quad(
        [
            mm(60.0, 380.0, z),
            mm(160.0, 380.0, z),
            mm(160.0, 460.0, z),
            mm(60.0, 460.0, z),
        ],
        -Vec3::Z,
        m,
    );
    b.finish(cornell_camera(), CORNELL_OPEN_FACES)
}

/// A closed geodesic sphere of radius 1 (an icosahedron subdivided
/// `FURNACE_SUBDIVISIONS` times: 1280 triangles, so the clustered light picker is
/// exercised too), every triangle wound to face the centre, with albedo `albedo`
/// and emitted radiance `emission` everywhere, viewed from its centre. The
/// radiance in every direction is `emission / (1 − albedo)`.
///
/// A sphere rather than a cube: at a cube's edges and corners the NEE integrand
/// `cosθ·cosθ_l/d²` is singular, its variance is infinite, and a finite-sample
/// mean sits visibly below the true one. On a finely tessellated sphere adjacent
/// faces are nearly coplanar, which suppresses that singularity (`furnace_cube`
/// keeps the cube for the stress suite).
pub fn furnace(albedo: f32, emission: f32) -> Scene {
    furnace_subdivided(albedo, emission, FURNACE_SUBDIVISIONS)
}

/// [`furnace`] with the icosahedron subdivided `subdivisions` times (20·4ⁿ triangles).
pub fn furnace_subdivided(albedo: f32, emission: f32, subdivisions: u32) -> Scene {
    let mut b = Builder::new("builtin:furnace");
    let m = b.material(furnace_material(albedo, emission));
    let (verts, tris) = icosphere(subdivisions);
    let ids: Vec<u32> = verts.iter().map(|&p| b.vertex(p)).collect();
    for [i, j, k] in tris {
        // icosphere() winds outwards; swap to face the centre.
        b.scene
            .indices
            .push([ids[i as usize], ids[k as usize], ids[j as usize]]);
        b.scene.tri_material.push(m);
    }
    let cam = Camera::look_at(
        Vec3::ZERO,
        Vec3::new(0.3, 0.2, -1.0),
        Vec3::Y,
        90f32.to_radians(),
    );
    b.finish(cam, 0)
}

pub const FURNACE_SUBDIVISIONS: u32 = 3;

pub(crate) fn furnace_material(albedo: f32, emission: f32) -> Material {
    Material {
        name: "furnace".into(),
        base_color: [albedo, albedo, albedo, 1.0],
        emission: [emission; 3],
        ..Material::default()
    }
}

/// A unit icosphere: vertices on the sphere, triangles wound counter-clockwise seen from outside.
pub fn icosphere(subdivisions: u32) -> (Vec<Vec3>, Vec<[u32; 3]>) {
    let t = (1.0 + 5f32.sqrt()) / 2.0;
    let mut verts: Vec<Vec3> = [
        (-1.0, t, 0.0),
        (1.0, t, 0.0),
        (-1.0, -t, 0.0),
        (1.0, -t, 0.0),
        (0.0, -1.0, t),
        (0.0, 1.0, t),
        (0.0, -1.0, -t),
        (0.0, 1.0, -t),
        (t, 0.0, -1.0),
        (t, 0.0, 1.0),
        (-t, 0.0, -1.0),
        (-t, 0.0, 1.0),
    ]
    .iter()
    .map(|&(x, y, z)| Vec3::new(x, y, z).normalize())
    .collect();
    let mut tris: Vec<[u32; 3]> = vec![
        [0, 11, 5],
        [0, 5, 1],
        [0, 1, 7],
        [0, 7, 10],
        [0, 10, 11],
        [1, 5, 9],
        [5, 11, 4],
        [11, 10, 2],
        [10, 7, 6],
        [7, 1, 8],
        [3, 9, 4],
        [3, 4, 2],
        [3, 2, 6],
        [3, 6, 8],
        [3, 8, 9],
        [4, 9, 5],
        [2, 4, 11],
        [6, 2, 10],
        [8, 6, 7],
        [9, 8, 1],
    ];
    for _ in 0..subdivisions {
        let mut mid = std::collections::HashMap::new();
        let mut midpoint = |a: u32, b: u32, verts: &mut Vec<Vec3>| -> u32 {
            *mid.entry((a.min(b), a.max(b))).or_insert_with(|| {
                verts.push((verts[a as usize] + verts[b as usize]).normalize());
                (verts.len() - 1) as u32
            })
        };
        let mut next = Vec::with_capacity(tris.len() * 4);
        for [a, b, c] in tris {
            let ab = midpoint(a, b, &mut verts);
            let bc = midpoint(b, c, &mut verts);
            let ca = midpoint(c, a, &mut verts);
            next.extend([[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]);
        }
        tris = next;
    }
    (verts, tris)
}

/// The closed unit cube version of [`furnace`], kept for the stress suite: its
/// edges make the NEE estimator's variance infinite (see [`furnace`]).
pub fn furnace_cube(albedo: f32, emission: f32) -> Scene {
    let mut b = Builder::new("builtin:furnace-cube");
    let m = b.material(furnace_material(albedo, emission));
    let c = |x: f32, y: f32, z: f32| Vec3::new(x, y, z) - Vec3::splat(0.5);
    let faces = [
        (
            [c(0., 0., 0.), c(1., 0., 0.), c(1., 0., 1.), c(0., 0., 1.)],
            Vec3::Y,
        ),
        (
            [c(0., 1., 0.), c(1., 1., 0.), c(1., 1., 1.), c(0., 1., 1.)],
            -Vec3::Y,
        ),
        (
            [c(0., 0., 0.), c(0., 1., 0.), c(0., 1., 1.), c(0., 0., 1.)],
            Vec3::X,
        ),
        (
            [c(1., 0., 0.), c(1., 1., 0.), c(1., 1., 1.), c(1., 0., 1.)],
            -Vec3::X,
        ),
        (
            [c(0., 0., 0.), c(1., 0., 0.), c(1., 1., 0.), c(0., 1., 0.)],
            Vec3::Z,
        ),
        (
            [c(0., 0., 1.), c(1., 0., 1.), c(1., 1., 1.), c(0., 1., 1.)],
            -Vec3::Z,
        ),
    ];
    for (q, inward) in faces {
        b.quad(q, inward, m);
    }
    let cam = Camera::look_at(
        Vec3::ZERO,
        Vec3::new(0.3, 0.2, -1.0),
        Vec3::Y,
        90f32.to_radians(),
    );
    b.finish(cam, 0)
}
