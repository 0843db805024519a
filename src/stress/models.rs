//! Sample models with extreme units: MetalRoughSpheresNoTextures (about
//! 7.5 mm across) and ToyCar (a mesh ~740 units across, scaled down to ~7 cm by
//! its node) must render without artefacts. Objective check: the model as
//! loaded and the same model rescaled to a unit-sized bounding box (a
//! non-power-of-two factor, so every coordinate rounds differently, camera
//! rescaled with it) are independent renders of one image: the image-mean z
//! and every pixel-channel z stay below the Šidák critical values, and neither
//! render has a NaN/Inf sample or a self-hit. An absolute epsilon anywhere
//! (in `t`, in an offset, in a pdf) would show as a difference between the two.

use super::backend::StressBackend;
use super::scenes::transformed;
use super::stats::{mean_z, pixel_z, sidak_critical_z};
use super::{render_on, require_clean, Case, CheckReport, StressOptions, ALPHA};
use crate::render::{PreparedScene, RenderSettings};

pub const MODELS: [(&str, &str); 2] = [
    (
        "MetalRoughSpheresNoTextures",
        "MetalRoughSpheresNoTextures/glTF-Binary/MetalRoughSpheresNoTextures.glb",
    ),
    ("ToyCar", "ToyCar/glTF/ToyCar.gltf"),
];

pub fn run(b: &dyn StressBackend, o: &StressOptions) -> CheckReport {
    let (size, spp) = if o.quick { (24, 64) } else { (48, 256) };
    let n = MODELS.len();
    let z_mean = sidak_critical_z(ALPHA, n);
    let mut report = CheckReport::new(
        "models",
        b,
        format!(
            "{size}x{size} at {spp} spp, as loaded vs rescaled to a unit bounding box: \
             |z| of the image mean < {z_mean:.2}, every pixel-channel |z| below the Šidák \
             critical value (family-wise α = {ALPHA} over both models), no NaN/Inf or self-hit"
        ),
    );
    let mut pending = Vec::new();
    let mut pixel_tests = 0;
    for (i, (name, rel)) in MODELS.iter().enumerate() {
        let mut case = Case::new(*name);
        let path = o.assets.join(rel);
        let scene = match crate::scene::load(&path.to_string_lossy(), &Default::default()) {
            Ok(s) => s,
            Err(e) => {
                case.passed = false;
                case.note = Some(format!("{}: {e}", path.display()));
                report.push(case);
                continue;
            }
        };
        let bounds = scene.bounds();
        let diag = bounds.diagonal().length() as f64;
        let unit = transformed(&scene, 1.0 / diag, [0.0; 3]);
        case.fig("triangles", scene.triangle_count() as f64)
            .fig("size", diag)
            .fig("rescale", 1.0 / diag);
        let settings = |seed: u32| RenderSettings {
            width: size,
            height: size,
            spp,
            seed,
            ..RenderSettings::default()
        };
        let (native, r1) = render_on(b, &PreparedScene::new(scene), o, settings(400 + i as u32));
        let (rescaled, r2) = render_on(b, &PreparedScene::new(unit), o, settings(500 + i as u32));
        let zm = mean_z(&native, &rescaled);
        let pz = pixel_z(&native, &rescaled);
        pixel_tests += pz.tests;
        case.fig("mean", native.image_mean().0)
            .fig("mean_unit", rescaled.image_mean().0)
            .require("z_mean", zm, zm.abs() < z_mean);
        require_clean(&mut case, &r1);
        case.require(
            "unit_nonfinite",
            r2.nonfinite_samples as f64,
            r2.nonfinite_samples == 0,
        )
        .require("unit_self_hits", r2.self_hits as f64, r2.self_hits == 0);
        pending.push((case, pz));
    }
    report.push_pixel_family(pending, pixel_tests);
    report
}
