//! Scenes and meshes built for the stress checks: moved and scaled copies of a
//! scene, closed meshes with their topology checked, and a cluttered furnace.

use crate::geometry::{Aabb, Ray};
use crate::scene::builtin::{furnace_material, icosphere, Builder};
use crate::scene::{Camera, Material, Scene};
use glam::{DVec3, Vec3};
use std::collections::HashMap;

/// `scene` after `p ↦ scale·p + offset` (in f64, then rounded to f32), camera
/// included; its enclosure keeps its open faces around the new bounds.
pub fn transformed(scene: &Scene, scale: f64, offset: [f64; 3]) -> Scene {
    let map = |p: Vec3| -> Vec3 { (p.as_dvec3() * scale + DVec3::from(offset)).as_vec3() };
    let mut s = scene.clone();
    for p in &mut s.positions {
        *p = map(Vec3::from(*p)).to_array();
    }
    s.camera.origin = map(s.camera.origin);
    s.source = format!("{} ×{scale:e} +{:e}", scene.source, offset[0]);
    s.drop_degenerate_triangles();
    s.enclosure = scene.enclosure.map(|e| e.with_bounds(s.bounds()));
    s
}

/// The spacing of f32 values at `x` (`ulp(x)`).
pub fn ulp(x: f32) -> f32 {
    let a = x.abs();
    crate::geometry::next_float_up(a) - a
}

/// A triangle mesh with shared vertices.
#[derive(Clone, Debug, Default)]
pub struct Mesh {
    pub verts: Vec<Vec3>,
    pub tris: Vec<[u32; 3]>,
}

impl Mesh {
    /// The mesh as a scene: one grey, non-emissive material, lit by the sky.
    pub fn to_scene(&self, name: &str) -> Scene {
        let mut b = Builder::new(name);
        let m = b.material(Material {
            base_color: [0.5, 0.5, 0.5, 1.0],
            ..Material::default()
        });
        let ids: Vec<u32> = self.verts.iter().map(|&p| b.vertex(p)).collect();
        for t in &self.tris {
            b.triangle(t.map(|i| ids[i as usize]), m);
        }
        let bounds = b.scene.bounds();
        b.finish(Camera::framing(bounds.min, bounds.max), 0)
    }

    pub fn transformed(&self, scale: f32, offset: Vec3) -> Mesh {
        Mesh {
            verts: self.verts.iter().map(|&p| p * scale + offset).collect(),
            tris: self.tris.clone(),
        }
    }

    pub fn bounds(&self) -> Aabb {
        let mut b = Aabb::EMPTY;
        for &p in &self.verts {
            b.grow(p);
        }
        b
    }

    /// Every edge once, as vertex index pairs `(lo, hi)`.
    pub fn edges(&self) -> Vec<(u32, u32)> {
        let mut e: Vec<(u32, u32)> = self
            .tris
            .iter()
            .flat_map(|t| (0..3).map(move |k| (t[k].min(t[(k + 1) % 3]), t[k].max(t[(k + 1) % 3]))))
            .collect();
        e.sort_unstable();
        e.dedup();
        e
    }
}

/// The scene's triangles as one mesh whose vertices are welded by exact
/// position (glTF files split vertices at UV and normal seams).
pub fn welded_mesh(scene: &Scene) -> Mesh {
    let mut index: HashMap<[u32; 3], u32> = HashMap::new();
    let mut mesh = Mesh::default();
    for t in 0..scene.triangle_count() {
        let tri = scene.triangle(t).map(|p| {
            let key = p.to_array().map(|c| (c + 0.0).to_bits()); // −0 and +0 weld
            *index.entry(key).or_insert_with(|| {
                mesh.verts.push(p);
                (mesh.verts.len() - 1) as u32
            })
        });
        mesh.tris.push(tri);
    }
    mesh
}

/// Edge manifoldness of a mesh: closed (watertight) when every edge has
/// exactly two triangles, traversing it in opposite directions.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct Topology {
    pub triangles: usize,
    pub edges: usize,
    /// Edges used by one triangle only (holes).
    pub boundary_edges: usize,
    /// Edges used by more than two triangles, or twice in the same direction.
    pub non_manifold_edges: usize,
    /// Connected components (through shared edges).
    pub components: usize,
}

impl Topology {
    pub fn is_closed(&self) -> bool {
        self.boundary_edges == 0 && self.non_manifold_edges == 0 && self.triangles > 0
    }
}

pub fn topology(mesh: &Mesh) -> Topology {
    let mut directed: HashMap<(u32, u32), (u32, u32)> = HashMap::new(); // (lo,hi) -> (forward, backward)
    for t in &mesh.tris {
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            let e = directed.entry((a.min(b), a.max(b))).or_default();
            if a < b {
                e.0 += 1;
            } else {
                e.1 += 1;
            }
        }
    }
    let mut top = Topology {
        triangles: mesh.tris.len(),
        edges: directed.len(),
        ..Topology::default()
    };
    for &(f, b) in directed.values() {
        match (f, b) {
            (1, 1) => {}
            (1, 0) | (0, 1) => top.boundary_edges += 1,
            _ => top.non_manifold_edges += 1,
        }
    }
    top.components = component_of_triangles(mesh)
        .iter()
        .max()
        .map_or(0, |&c| c as usize + 1);
    top
}

/// The connected component (through shared edges) of every triangle, numbered from 0.
pub fn component_of_triangles(mesh: &Mesh) -> Vec<u32> {
    let n = mesh.tris.len();
    let mut parent: Vec<usize> = (0..n).collect();
    fn find(p: &mut [usize], mut i: usize) -> usize {
        while p[i] != i {
            p[i] = p[p[i]];
            i = p[i];
        }
        i
    }
    let mut first: HashMap<(u32, u32), usize> = HashMap::new();
    for (i, t) in mesh.tris.iter().enumerate() {
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            let key = (a.min(b), a.max(b));
            match first.get(&key) {
                Some(&j) => {
                    let (ri, rj) = (find(&mut parent, i), find(&mut parent, j));
                    parent[ri] = rj;
                }
                None => {
                    first.insert(key, i);
                }
            }
        }
    }
    let mut label: HashMap<usize, u32> = HashMap::new();
    (0..n)
        .map(|i| {
            let r = find(&mut parent, i);
            let next = label.len() as u32;
            *label.entry(r).or_insert(next)
        })
        .collect()
}

/// The triangles of one component, as their own mesh (vertices renumbered).
pub fn component_mesh(mesh: &Mesh, comp: &[u32], which: u32) -> Mesh {
    let mut remap: HashMap<u32, u32> = HashMap::new();
    let mut out = Mesh::default();
    for (t, &c) in mesh.tris.iter().zip(comp) {
        if c != which {
            continue;
        }
        let tri = t.map(|i| {
            *remap.entry(i).or_insert_with(|| {
                out.verts.push(mesh.verts[i as usize]);
                (out.verts.len() - 1) as u32
            })
        });
        out.tris.push(tri);
    }
    out
}

/// The geodesic sphere of `builtin:furnace` with `subdivisions` levels, as a mesh.
pub fn icosphere_mesh(subdivisions: u32) -> Mesh {
    let (verts, tris) = icosphere(subdivisions);
    Mesh { verts, tris }
}

/// The cube `[−½, ½]³` with every face an `n × n` grid of quads, vertices shared
/// along the cube's edges (grid coordinates are exact binary fractions for
/// `n` a power of two), wound outwards.
pub fn grid_cube(n: u32) -> Mesh {
    let mut index: HashMap<[i64; 3], u32> = HashMap::new();
    let mut mesh = Mesh::default();
    let mut vid = |g: [i64; 3], mesh: &mut Mesh| -> u32 {
        *index.entry(g).or_insert_with(|| {
            mesh.verts
                .push(Vec3::from(g.map(|c| c as f32 / n as f32 - 0.5)));
            (mesh.verts.len() - 1) as u32
        })
    };
    let n_i = n as i64;
    for axis in 0..3 {
        for side in [0i64, n_i] {
            let (u_ax, v_ax) = ((axis + 1) % 3, (axis + 2) % 3);
            for i in 0..n_i {
                for j in 0..n_i {
                    let corner = |di: i64, dj: i64| {
                        let mut g = [0i64; 3];
                        g[axis] = side;
                        g[u_ax] = i + di;
                        g[v_ax] = j + dj;
                        g
                    };
                    let q = [corner(0, 0), corner(1, 0), corner(1, 1), corner(0, 1)];
                    let ids = q.map(|g| vid(g, &mut mesh));
                    // (u, v, axis) is right-handed, so u×v points along +axis:
                    // counter-clockwise seen from +axis for the far side.
                    let (a, b, c, d) = if side == n_i {
                        (ids[0], ids[1], ids[2], ids[3])
                    } else {
                        (ids[0], ids[3], ids[2], ids[1])
                    };
                    mesh.tris.push([a, b, c]);
                    mesh.tris.push([a, c, d]);
                }
            }
        }
    }
    mesh
}

/// Rays from `origin` aimed exactly (up to the rounding of `target − origin`)
/// at every vertex of `mesh`, the midpoint of every edge, and the points a
/// third of the way along it, with unbounded `t_max`.
pub fn rays_at_vertices_and_edges(mesh: &Mesh, origin: Vec3) -> Vec<Ray> {
    let mut targets: Vec<Vec3> = mesh.verts.clone();
    for (a, b) in mesh.edges() {
        let (pa, pb) = (mesh.verts[a as usize], mesh.verts[b as usize]);
        targets.push(0.5 * (pa + pb));
        targets.push(pa + (pb - pa) / 3.0);
    }
    targets
        .into_iter()
        .map(|t| Ray {
            origin,
            dir: t - origin,
            t_max: f32::INFINITY,
        })
        .collect()
}

/// A closed furnace cube `[−½, ½]³` (albedo `albedo`, emission `le` on every
/// face, facing in) with clutter that stresses the geometry, all double-sided
/// with the same albedo and emission, so the radiance is still `le/(1 − albedo)`
/// everywhere:
///
/// * a panel standing on the floor, touching it along an edge (a light touching a surface);
/// * a panel parallel to the back wall, `1e-5` in front of it (grazing paths in the slot);
/// * a triangle touching the right wall with one vertex;
/// * a needle triangle 0.8 long and `1e-4` wide;
/// * 16 tiny triangles of area `1e-6`;
///
/// seen by a camera `1e-3` above the floor looking along it, so that many
/// camera rays graze the floor.
pub fn cluttered_furnace(albedo: f32, le: f32) -> Scene {
    let mut b = Builder::new(&format!("stress:cluttered-furnace(a={albedo}, Le={le:e})"));
    let wall = b.material(furnace_material(albedo, le));
    let inner = b.material(Material {
        double_sided: true,
        ..furnace_material(albedo, le)
    });
    let cube = grid_cube(2);
    let ids: Vec<u32> = cube.verts.iter().map(|&p| b.vertex(p)).collect();
    for t in &cube.tris {
        // grid_cube winds outwards; the furnace faces the centre.
        b.triangle(
            [ids[t[0] as usize], ids[t[2] as usize], ids[t[1] as usize]],
            wall,
        );
    }
    let v = Vec3::new;
    let mut tri = |b: &mut Builder, p: [Vec3; 3]| {
        let ids = p.map(|q| b.vertex(q));
        b.triangle(ids, inner);
    };
    let quad = |b: &mut Builder, q: [Vec3; 4], tri: &mut dyn FnMut(&mut Builder, [Vec3; 3])| {
        tri(b, [q[0], q[1], q[2]]);
        tri(b, [q[0], q[2], q[3]]);
    };
    // Standing on the floor (y = −½) along an edge.
    quad(
        &mut b,
        [
            v(-0.3, -0.5, -0.2),
            v(0.1, -0.5, -0.2),
            v(0.1, -0.1, -0.2),
            v(-0.3, -0.1, -0.2),
        ],
        &mut tri,
    );
    // Parallel to the back wall (z = ½), 1e-5 in front.
    let z = 0.5 - 1e-5;
    quad(
        &mut b,
        [
            v(-0.4, -0.4, z),
            v(0.4, -0.4, z),
            v(0.4, 0.4, z),
            v(-0.4, 0.4, z),
        ],
        &mut tri,
    );
    // Touching the right wall (x = ½) with one vertex.
    tri(
        &mut b,
        [v(0.5, 0.1, 0.1), v(0.2, 0.3, 0.0), v(0.2, -0.1, 0.3)],
    );
    // A needle.
    tri(
        &mut b,
        [v(-0.4, 0.3, -0.3), v(0.4, 0.3, -0.3), v(0.4, 0.3001, -0.3)],
    );
    // Tiny triangles: legs of length √2·10⁻³ give area 10⁻⁶.
    let leg = (2e-6f32).sqrt();
    for i in 0..16 {
        let c = v(
            -0.35 + 0.045 * i as f32,
            0.05 * ((i * 7) % 5) as f32 - 0.1,
            0.2 - 0.03 * i as f32,
        );
        tri(&mut b, [c, c + v(leg, 0.0, 0.0), c + v(0.0, leg, 0.0)]);
    }
    let cam = Camera::look_at(
        v(-0.45, -0.499, 0.05),
        v(0.5, -0.52, 0.0),
        Vec3::Y,
        90f32.to_radians(),
    );
    b.finish(cam, 0)
}
