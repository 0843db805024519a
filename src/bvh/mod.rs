//! TEMPORARY brute-force stand-in with the BVH's API, replaced by the binned-SAH BVH.
use crate::geometry::{intersect_triangle, Ray, RayPrecomp};
use glam::Vec3;

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hit {
    pub t: f32,
    pub tri: u32,
    pub b1: f32,
    pub b2: f32,
}
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct BvhStats {
    pub nodes: usize,
    pub leaves: usize,
    pub max_depth: usize,
    pub sah_cost: f32,
    pub max_leaf_size: usize,
}
pub struct Bvh {
    tris: Vec<[Vec3; 3]>,
}
impl Bvh {
    pub fn build(tris: &[[Vec3; 3]]) -> Bvh {
        Bvh {
            tris: tris.to_vec(),
        }
    }
    pub fn stats(&self) -> BvhStats {
        BvhStats::default()
    }
    pub fn intersect(&self, ray: &Ray) -> Option<Hit> {
        let r = RayPrecomp::new(ray);
        let mut best: Option<Hit> = None;
        let mut tmax = ray.t_max;
        for (i, t) in self.tris.iter().enumerate() {
            if let Some(h) = intersect_triangle(&r, t[0], t[1], t[2], tmax) {
                tmax = h.t;
                best = Some(Hit {
                    t: h.t,
                    tri: i as u32,
                    b1: h.b1,
                    b2: h.b2,
                });
            }
        }
        best
    }
    pub fn occluded(&self, ray: &Ray) -> bool {
        let r = RayPrecomp::new(ray);
        self.tris
            .iter()
            .any(|t| intersect_triangle(&r, t[0], t[1], t[2], ray.t_max).is_some())
    }
}
