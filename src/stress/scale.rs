//! Scale and translation invariance: the Cornell box scaled by 10⁻⁴ … 10⁴
//! (camera with it) or moved 10³ … 10⁶ from the origin must render the same
//! image as the original, within statistical error.
//!
//! Each case is an independent render (its own seed) compared with one
//! reference render of the unmoved box by the image-mean z and by per-pixel,
//! per-channel z-tests. The f32 budget of each case is reported too: the ulp of
//! the largest coordinate, the gap between the light and the ceiling in those
//! ulps, and the spawn offset relative to the box. Where the gap is below one
//! ulp the light and the ceiling can round onto one plane: the scene itself
//! is no longer the Cornell box, and the case is reported as an f32 limit
//! instead of failing.

use super::backend::StressBackend;
use super::scenes::{transformed, ulp};
use super::stats::{mean_z, pixel_z, sidak_critical_z};
use super::{render_on, require_clean, Case, CheckReport, StressOptions, ALPHA};
use crate::geometry::{gamma, OFFSET_GAMMA_N};
use crate::render::{PreparedScene, RenderSettings};
use crate::scene::builtin;

/// `(name, scale, translation along (1, 1, 1))`.
pub const CASES: [(&str, f64, f64); 8] = [
    ("scale 1e-4", 1e-4, 0.0),
    ("scale 1e-2", 1e-2, 0.0),
    ("scale 1", 1.0, 0.0),
    ("scale 1e2", 1e2, 0.0),
    ("scale 1e4", 1e4, 0.0),
    ("move 1e3", 1.0, 1e3),
    ("move 1e5", 1.0, 1e5),
    ("move 1e6", 1.0, 1e6),
];

pub fn run(b: &dyn StressBackend, o: &StressOptions) -> CheckReport {
    let (size, spp, ref_spp) = if o.quick {
        (24, 256, 1024)
    } else {
        (48, 512, 2048)
    };
    let n = CASES.len();
    // Family-wise α over all cases: the image means (n tests, all against one
    // reference, hence positively correlated: Šidák stays conservative), and
    // the pixels, whose critical z is set once the number of tests is known.
    let z_mean = sidak_critical_z(ALPHA, n);
    let mut report = CheckReport::new(
        "scale",
        b,
        format!(
            "Cornell box {size}x{size}, {spp} spp per case against a {ref_spp}-spp reference: \
             |z| of the image mean < {z_mean:.2} and every pixel-channel |z| below the Šidák \
             critical value (family-wise α = {ALPHA} over all cases), no NaN/Inf sample, \
             self-hit or leak"
        ),
    );
    let base = builtin::cornell_box();
    let settings = |spp: u32, seed: u32| RenderSettings {
        width: size,
        height: size,
        spp,
        seed,
        ..RenderSettings::default()
    };
    let (reference, _) = render_on(
        b,
        &PreparedScene::new(base.clone()),
        o,
        settings(ref_spp, 1),
    );
    // The light hangs this far under the ceiling: the smallest feature of the box.
    let light_y = (0..base.triangle_count())
        .find(|&t| base.materials[base.tri_material[t] as usize].is_emissive())
        .map(|t| base.triangle(t)[0].y)
        .expect("the Cornell box has a light");
    let gap = base.bounds().max.y - light_y;
    let width = base.bounds().diagonal().x;
    let mut pixel_tests = 0usize;
    let mut pending = Vec::new();
    for (i, &(name, s, t)) in CASES.iter().enumerate() {
        let scene = transformed(&base, s, [t; 3]);
        let b_max = scene.bounds();
        let max_coord = b_max.min.abs().max(b_max.max.abs()).max_element();
        let ps = PreparedScene::new(scene);
        let (acc, r) = render_on(b, &ps, o, settings(spp, 100 + i as u32));
        let pz = pixel_z(&acc, &reference);
        pixel_tests += pz.tests;
        let mut case = Case::new(name);
        let (mean, se) = acc.image_mean();
        let coord_ulp = ulp(max_coord);
        let gap_ulps = gap as f64 * s / coord_ulp as f64;
        let offset = gamma(OFFSET_GAMMA_N) as f64 * max_coord as f64;
        let zm = mean_z(&acc, &reference);
        case.fig("mean", mean)
            .fig("se", se)
            .require("z_mean", zm, zm.abs() < z_mean);
        require_clean(&mut case, &r);
        case.fig("coord_ulp", coord_ulp)
            .fig("gap_ulps", gap_ulps)
            .fig("offset_rel", offset / (width as f64 * s));
        if gap_ulps < 1.0 {
            case.expected_to_hold = false;
            case.note = Some(format!(
                "at |x| ≈ {max_coord:.3e} one f32 ulp is {coord_ulp:.3e}, but the light hangs \
                 {:.1e} under the ceiling ({gap_ulps:.3} ulp) and the box is {:.0} ulp wide: \
                 the rounded scene is no longer the Cornell box, so its image cannot match",
                gap as f64 * s,
                width as f64 * s / coord_ulp as f64
            ));
        }
        pending.push((case, pz));
    }
    report.push_pixel_family(pending, pixel_tests);
    report
}
