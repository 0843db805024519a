use hemi::render::*;
fn main() {
    let ps = PreparedScene::new(hemi::scene::builtin::cornell_box());
    let s = |spp, seed| RenderSettings { width: 32, height: 32, spp, seed, ..Default::default() };
    let a = render(&ps, &s(64, 1), &mut NoProgress).unwrap().0;
    let b = render(&ps, &s(1024, 2), &mut NoProgress).unwrap().0;
    for i in [126usize] { for c in 0..3 { println!("{c}: test {} var {} | ref {} var {}", a.sum[i][c]/64.0, a.sample_variance(i,c), b.sum[i][c]/1024.0, b.sample_variance(i,c)); } }
}
