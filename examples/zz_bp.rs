use hemi::bvh::Bvh;
fn main() {
    let path = std::env::args().nth(1).unwrap();
    let n: usize = std::env::args().nth(2).map_or(3, |s| s.parse().unwrap());
    let scene = hemi::scene::load(&path, &Default::default()).unwrap();
    let mut best = f64::INFINITY;
    for _ in 0..n {
        let t = std::time::Instant::now();
        let b = Bvh::build_indexed(&scene.positions, &scene.indices);
        let dt = t.elapsed().as_secs_f64() * 1e3;
        best = best.min(dt);
        std::hint::black_box(b);
    }
    eprintln!("best {best:.2} ms");
}
