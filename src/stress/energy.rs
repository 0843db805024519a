//! Energy under stress: furnaces (closed scenes with one albedo `a` and one
//! emitted radiance `Le` on every surface, whose radiance is `Le/(1 − a)`
//! everywhere) built to provoke NaN, Inf and lost or invented energy:
//! emission 10⁶, lights of area ~10⁻⁶ (the sphere scaled by 10⁻²) and ~10⁶
//! (scaled by 10⁴), and a cube cluttered with a panel touching the floor, a
//! panel 10⁻⁵ from a wall, a needle and tiny triangles, seen at grazing angles
//! ([`super::scenes::cluttered_furnace`]).
//!
//! Every render must have no NaN/Inf sample, no self-hit and no leak, and its
//! image mean must match `Le/(1 − a)` (|z| below the Šidák critical value over
//! all renders of the check). One exception, stated in the report: NEE in the
//! cluttered cube. Where two surfaces meet at an angle (the cube's edges, the
//! panel on the floor) the NEE integrand `cosθ·cosθ_l/d²` is unbounded and its
//! variance infinite; the sample mean then converges slowly and from below,
//! and its standard error is unreliable. There only the upper side is tested
//! (energy stays bounded: z below the critical value), while the naive
//! estimator, whose samples are bounded, gets the two-sided test.

use super::backend::StressBackend;
use super::scenes::{cluttered_furnace, transformed};
use super::stats::{mean_z_against, sidak_critical_z};
use super::{render_on, require_clean, Case, CheckReport, StressOptions, ALPHA};
use crate::cpu::kernel::Estimator;
use crate::lights::LightPick;
use crate::render::{PreparedScene, RenderSettings};
use crate::scene::{builtin, Scene};

struct Config {
    name: &'static str,
    scene: Scene,
    estimator: Estimator,
    le: f64,
    /// Whether the estimator has finite variance here (two-sided test).
    finite_variance: bool,
}

pub fn run(b: &dyn StressBackend, o: &StressOptions) -> CheckReport {
    let a = 0.5f32;
    let (size, spp) = if o.quick { (16, 128) } else { (32, 512) };
    let sphere = builtin::furnace(a, 1.0);
    let mut configs = Vec::new();
    for (estimator, name) in [
        (Estimator::Nee, "sphere Le=1e6 nee"),
        (Estimator::Naive, "sphere Le=1e6 naive"),
    ] {
        configs.push(Config {
            name,
            scene: builtin::furnace(a, 1e6),
            estimator,
            le: 1e6,
            finite_variance: true,
        });
    }
    configs.push(Config {
        name: "sphere ×1e-2 (lights ~1e-6) nee",
        scene: transformed(&sphere, 1e-2, [0.0; 3]),
        estimator: Estimator::Nee,
        le: 1.0,
        finite_variance: true,
    });
    configs.push(Config {
        name: "sphere ×1e4 (lights ~1e6) nee",
        scene: transformed(&sphere, 1e4, [0.0; 3]),
        estimator: Estimator::Nee,
        le: 1.0,
        finite_variance: true,
    });
    for (le, n_name, v_name, m_name) in [
        (
            1.0f32,
            "cluttered cube naive",
            "cluttered cube nee",
            "cluttered cube mis",
        ),
        (
            1e6,
            "cluttered cube Le=1e6 naive",
            "cluttered cube Le=1e6 nee",
            "cluttered cube Le=1e6 mis",
        ),
    ] {
        if o.quick && le != 1.0 {
            continue;
        }
        configs.push(Config {
            name: n_name,
            scene: cluttered_furnace(a, le),
            estimator: Estimator::Naive,
            le: le as f64,
            finite_variance: true,
        });
        configs.push(Config {
            name: v_name,
            scene: cluttered_furnace(a, le),
            estimator: Estimator::Nee,
            le: le as f64,
            finite_variance: false,
        });
        // The power heuristic caps every light sample, so MIS has finite
        // variance where NEE alone does not.
        configs.push(Config {
            name: m_name,
            scene: cluttered_furnace(a, le),
            estimator: Estimator::Mis,
            le: le as f64,
            finite_variance: true,
        });
    }
    let z_crit = sidak_critical_z(ALPHA, configs.len());
    let mut report = CheckReport::new(
        "energy",
        b,
        format!(
            "furnaces, albedo {a}, {size}x{size} at {spp} spp (naive: 4x): no NaN/Inf sample, \
             self-hit or leak; image mean against Le/(1-a): |z| < {z_crit:.2} (Šidák, α = {ALPHA} \
             over {} renders), upper side only for NEE in the cluttered cube (infinite variance)",
            configs.len()
        ),
    );
    for (i, c) in configs.into_iter().enumerate() {
        let expected = c.le / (1.0 - a as f64);
        let ps = PreparedScene::new(c.scene);
        let spp = if c.estimator == Estimator::Naive {
            4 * spp
        } else {
            spp
        };
        let (acc, r) = render_on(
            b,
            &ps,
            o,
            RenderSettings {
                width: size,
                height: size,
                spp,
                seed: 200 + i as u32,
                estimator: c.estimator.into(),
                light_pick: LightPick::Power,
                max_depth: 200,
                ..RenderSettings::default()
            },
        );
        let (mean, se) = acc.image_mean();
        let z = mean_z_against(&acc, expected);
        let mut case = Case::new(c.name);
        case.fig("expected", expected)
            .fig("mean", mean)
            .fig("rel_err", mean / expected - 1.0)
            .fig("se_rel", se / expected);
        let ok = if c.finite_variance {
            z.abs() < z_crit
        } else {
            z < z_crit
        };
        case.require("z", z, ok);
        if !c.finite_variance {
            case.note = Some(
                "NEE's variance is infinite where surfaces meet at an angle: only z < critical is required"
                    .into(),
            );
        }
        require_clean(&mut case, &r);
        report.push(case);
    }
    report
}
