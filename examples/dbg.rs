use hemi::render::*;
fn main() {
    let ps = PreparedScene::new(hemi::scene::builtin::cornell_box());
    let s = |spp, seed| RenderSettings { width: 24, height: 24, spp, seed, ..Default::default() };
    for k in 0..8u32 {
    let a = render(&ps, &s(256, 10+2*k), &mut NoProgress).unwrap().0;
    let b = render(&ps, &s(2048, 11+2*k), &mut NoProgress).unwrap().0;
    let mut maxz: f64 = 0.0;
    for i in 0..a.sum.len() { for c in 0..3 {
        let (nt, nr) = (256.0, 2048.0);
        let var = ((nt - 1.0) * a.sample_variance(i, c) + (nr - 1.0) * b.sample_variance(i, c)) / (nt + nr - 2.0);
        if var == 0.0 { continue; }
        let z = (a.sum[i][c]/nt - b.sum[i][c]/nr) / (var * (1.0/nt + 1.0/nr)).sqrt();
        maxz = maxz.max(z.abs());
    }}
    println!("seed {k}: max |z| = {maxz:.2}  (Sidak 0.01 over 1728 -> |z| < 4.86)");
    }
}
