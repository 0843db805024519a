//! The `hemi integrate` experiment: every estimator on Equations 3 and 5 over
//! a sweep of sample counts, the mean absolute error over independent runs,
//! the document's printed numbers beside ours, the light-picking example, and
//! the output as a table, JSON or a log-log plot.

use std::collections::BTreeMap;
use std::path::Path;

use rayon::prelude::*;
use serde::Serialize;

use super::estimators::{self as est, Interval};
use super::functions::{self, Reference};
use super::pdf::{Pdf1, Pdf2, SeventyThirty, Tabulated1, Tabulated2};
use super::stats::SampleStats;
use crate::sampling::rng::{pcg4d, SeqRng};
use crate::sampling::Distribution1D;

/// Sample counts for Equation 3: doublings from 2 to 1024 plus the document's 50, 100, 200.
pub const N_1D: [usize; 13] = [2, 4, 8, 16, 32, 50, 64, 100, 128, 200, 256, 512, 1024];
/// Grid sides for Equation 5 (`n = m²`), including the document's 20×20.
pub const M_2D: [usize; 7] = [2, 4, 8, 16, 20, 32, 64];
/// Bins of the tabulated pdf for Equation 3.
pub const TAB_BINS_1D: usize = 32;
/// Cells per axis of the tabulated pdf for Equation 5.
pub const TAB_CELLS_2D: usize = 16;
/// Floor of the tabulated pdfs, as a fraction of the mean weight (keeps the support full).
pub const TAB_FLOOR: f64 = 0.01;
/// The seed's light contributions (Importance Sampling Lights).
pub const LIGHTS: [f64; 4] = [0.01, 5.02, 2.77, 0.59];

/// How the experiment is run.
#[derive(Clone, Copy, Debug)]
pub struct Config {
    /// Independent runs per stochastic row.
    pub runs: usize,
    pub seed: u32,
    /// Light picks for the light-sampling example.
    pub light_picks: usize,
}

impl Default for Config {
    fn default() -> Config {
        Config {
            runs: 1000,
            seed: 1,
            light_picks: 1_000_000,
        }
    }
}

/// A reference integral as reported.
#[derive(Clone, Debug, Serialize)]
pub struct FunctionInfo {
    pub reference: f64,
    pub reference_error_bound: f64,
    pub formula: &'static str,
    /// One interval per dimension.
    pub domain: Vec<Interval>,
    /// Equation 5 only: the formula exactly as printed (`sin(x²/6)`) and its integral.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub as_printed: Option<AsPrinted>,
}

#[derive(Clone, Debug, Serialize)]
pub struct AsPrinted {
    pub formula: &'static str,
    pub reference: f64,
    pub reference_error_bound: f64,
}

/// One estimator at one sample count.
#[derive(Clone, Debug, Serialize)]
pub struct Row {
    pub function: &'static str,
    pub method: &'static str,
    pub n: usize,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub strata: Option<usize>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub pdf: Option<&'static str>,
    pub runs: usize,
    pub mean_abs_error: f64,
    /// Standard error of `mean_abs_error` over the runs (0 for deterministic rows).
    #[serde(skip)]
    pub std_error: f64,
    /// The plot line this row belongs to.
    #[serde(skip)]
    pub series: String,
}

/// The light-picking example of the seed.
#[derive(Clone, Debug, Serialize)]
pub struct LightsExample {
    pub contributions: Vec<f64>,
    pub sum: f64,
    pub pdf: Vec<f64>,
    /// Inclusive CDF as the seed prints it: `cdf[i] = Σ_{j ≤ i} pdf[j]`.
    pub cdf: Vec<f64>,
    /// `Distribution1D::cdf` (exclusive, `n + 1` entries, f32).
    pub distribution_cdf: Vec<f32>,
    pub picks: usize,
    /// Frequencies of `Distribution1D::sample_discrete` over `picks` draws.
    pub frequencies: Vec<f64>,
    /// Pearson's statistic of the counts against `pdf` (3 degrees of freedom).
    pub chi_square: f64,
    /// The printed loop `while (cdf[i] > r) i++`: frequency of stopping at each
    /// index, and of running past the array end (index 4).
    pub literal_loop_frequencies: Vec<f64>,
}

/// Everything `hemi integrate` prints.
#[derive(Clone, Debug, Serialize)]
pub struct Report {
    pub functions: BTreeMap<&'static str, FunctionInfo>,
    pub rows: Vec<Row>,
    pub lights: LightsExample,
    /// The document's printed numbers beside hemi's.
    pub document: Vec<DocComparison>,
}

/// One number the document prints and what hemi measures for it.
#[derive(Clone, Debug, Serialize)]
pub struct DocComparison {
    pub quantity: String,
    pub document: String,
    pub hemi: f64,
}

fn row_seed(seed: u32, function: u32, series: &str, n: usize) -> u32 {
    let h = series.bytes().fold(2_166_136_261u32, |h, b| {
        (h ^ b as u32).wrapping_mul(16_777_619)
    });
    pcg4d([seed, function, h, n as u32])[0]
}

/// Mean absolute error of `estimate(rng)` over `runs` independent streams.
fn stochastic<E>(runs: usize, seed: u32, reference: f64, estimate: E) -> (f64, f64)
where
    E: Fn(&mut SeqRng) -> f64 + Sync,
{
    let errs: Vec<f64> = (0..runs)
        .into_par_iter()
        .map(|r| {
            let mut rng = SeqRng::new(r as u32, seed);
            (estimate(&mut rng) - reference).abs()
        })
        .collect();
    let s = SampleStats::from_slice(&errs);
    (s.mean(), s.std_error().unwrap_or(0.0))
}

struct RowSpec {
    method: &'static str,
    strata: Option<usize>,
    pdf: Option<&'static str>,
    series: String,
}

fn spec(
    method: &'static str,
    strata: Option<usize>,
    pdf: Option<&'static str>,
    series: &str,
) -> RowSpec {
    RowSpec {
        method,
        strata,
        pdf,
        series: series.to_string(),
    }
}

fn push_row(
    rows: &mut Vec<Row>,
    function: &'static str,
    n: usize,
    runs: usize,
    s: RowSpec,
    (e, se): (f64, f64),
) {
    rows.push(Row {
        function,
        method: s.method,
        n,
        strata: s.strata,
        pdf: s.pdf,
        runs,
        mean_abs_error: e,
        std_error: se,
        series: s.series,
    });
}

/// The Equation 3 rows.
pub fn rows_eq3(cfg: &Config, reference: f64) -> Vec<Row> {
    let d = functions::DOMAIN;
    let f = functions::eq3;
    let seventy = SeventyThirty(d);
    let tab = Tabulated1::from_function(d, TAB_BINS_1D, TAB_FLOOR, f).expect("eq3 is not all zero");
    let runs = cfg.runs;
    let mut rows = Vec::new();
    for &n in &N_1D {
        let det = |v: f64| ((v - reference).abs(), 0.0);
        push_row(
            &mut rows,
            "eq3",
            n,
            1,
            spec("riemann_left", None, None, "Riemann left"),
            det(est::riemann_left(f, d, n)),
        );
        push_row(
            &mut rows,
            "eq3",
            n,
            1,
            spec("riemann_midpoint", None, None, "Riemann midpoint"),
            det(est::riemann_midpoint(f, d, n)),
        );
        let sd = |series: &str| row_seed(cfg.seed, 3, series, n);
        push_row(
            &mut rows,
            "eq3",
            n,
            runs,
            spec("mc_uniform", None, None, "MC uniform"),
            stochastic(runs, sd("MC uniform"), reference, |r| {
                est::mc_uniform(f, d, n, r)
            }),
        );
        for (strata, series) in [
            (n, "stratified S = n"),
            (8, "stratified S = 8"),
            (20, "stratified S = 20"),
        ] {
            if n % strata == 0 {
                push_row(
                    &mut rows,
                    "eq3",
                    n,
                    runs,
                    spec("mc_stratified", Some(strata), None, series),
                    stochastic(runs, sd(series), reference, |r| {
                        est::mc_stratified(f, d, n, strata, r).expect("n is a multiple of S")
                    }),
                );
            }
        }
        let pdfs: [(&'static str, &dyn Pdf1); 2] =
            [("seventy_thirty", &seventy), ("tabulated_32", &tab)];
        for (name, pdf) in pdfs {
            let series = format!("importance {name}");
            push_row(
                &mut rows,
                "eq3",
                n,
                runs,
                spec("mc_importance", None, Some(name), &series),
                stochastic(runs, sd(&series), reference, |r| {
                    est::mc_importance(f, pdf, n, r)
                }),
            );
        }
    }
    rows
}

/// The Equation 5 rows (`n = m²`).
pub fn rows_eq5(cfg: &Config, reference: f64) -> Vec<Row> {
    let d = functions::DOMAIN_2D;
    let f = functions::eq5;
    let tab = Tabulated2::from_function(d, TAB_CELLS_2D, TAB_CELLS_2D, TAB_FLOOR, f)
        .expect("eq5 is not all zero");
    let runs = cfg.runs;
    let mut rows = Vec::new();
    for &m in &M_2D {
        let n = m * m;
        let det = |v: f64| ((v - reference).abs(), 0.0);
        push_row(
            &mut rows,
            "eq5",
            n,
            1,
            spec("riemann_left", None, None, "Riemann left"),
            det(est::riemann_left_2d(f, d, m)),
        );
        push_row(
            &mut rows,
            "eq5",
            n,
            1,
            spec("riemann_midpoint", None, None, "Riemann midpoint"),
            det(est::riemann_midpoint_2d(f, d, m)),
        );
        let sd = |series: &str| row_seed(cfg.seed, 5, series, n);
        push_row(
            &mut rows,
            "eq5",
            n,
            runs,
            spec("mc_uniform", None, None, "MC uniform"),
            stochastic(runs, sd("MC uniform"), reference, |r| {
                est::mc_uniform_2d(f, d, n, r)
            }),
        );
        for (strata, series) in [(n, "stratified S = n"), (16, "stratified S = 16 (4x4)")] {
            if n % strata == 0 {
                push_row(
                    &mut rows,
                    "eq5",
                    n,
                    runs,
                    spec("mc_stratified", Some(strata), None, series),
                    stochastic(runs, sd(series), reference, |r| {
                        est::mc_stratified_2d(f, d, n, strata, r)
                            .expect("S is square and divides n")
                    }),
                );
            }
        }
        let pdf: &dyn Pdf2 = &tab;
        let series = "importance tabulated_16x16";
        push_row(
            &mut rows,
            "eq5",
            n,
            runs,
            spec("mc_importance", None, Some("tabulated_16x16"), series),
            stochastic(runs, sd(series), reference, |r| {
                est::mc_importance_2d(f, pdf, n, r)
            }),
        );
    }
    rows
}

/// The light-picking example: pdf, CDF, sampled frequencies.
pub fn lights_example(picks: usize, seed: u32) -> LightsExample {
    let sum: f64 = LIGHTS.iter().sum();
    let pdf: Vec<f64> = LIGHTS.iter().map(|c| c / sum).collect();
    let cdf: Vec<f64> = pdf
        .iter()
        .scan(0.0, |acc, p| {
            *acc += p;
            Some(*acc)
        })
        .collect();
    let weights: Vec<f32> = LIGHTS.iter().map(|&c| c as f32).collect();
    let dist = Distribution1D::new(&weights).expect("positive contributions");
    let mut counts = [0usize; 4];
    let mut literal = [0usize; 5];
    let mut rng = SeqRng::new(0, seed);
    for _ in 0..picks {
        let r = rng.next_f32();
        counts[dist.sample_discrete(r).0] += 1;
        // The loop as printed, guarded against running off the array.
        let mut i = 0;
        while i < 4 && (cdf[i] as f32) > r {
            i += 1;
        }
        literal[i] += 1;
    }
    let chi_square = counts
        .iter()
        .zip(&pdf)
        .map(|(&c, &p)| {
            let e = p * picks as f64;
            (c as f64 - e).powi(2) / e
        })
        .sum();
    LightsExample {
        contributions: LIGHTS.to_vec(),
        sum,
        pdf,
        cdf,
        distribution_cdf: dist.cdf.clone(),
        picks,
        frequencies: counts.iter().map(|&c| c as f64 / picks as f64).collect(),
        chi_square,
        literal_loop_frequencies: literal.iter().map(|&c| c as f64 / picks as f64).collect(),
    }
}

fn find<'a>(
    rows: &'a [Row],
    function: &str,
    method: &str,
    n: usize,
    strata: Option<usize>,
    pdf: Option<&str>,
) -> Option<&'a Row> {
    rows.iter().find(|r| {
        r.function == function
            && r.method == method
            && r.n == n
            && r.strata == strata
            && r.pdf == pdf
    })
}

fn doc_comparisons(
    eq3: Reference,
    eq5: Reference,
    eq5_printed: Reference,
    rows: &[Row],
) -> Vec<DocComparison> {
    let mut out = vec![
        DocComparison {
            quantity: "∫ eq3 over [-2.5, 2.5]".into(),
            document: "3.12970".into(),
            hemi: eq3.value,
        },
        DocComparison {
            quantity: "∫∫ eq5 over [-2.5, 2.5]², sin(3/5·x²)".into(),
            document: "6.8685".into(),
            hemi: eq5.value,
        },
        DocComparison {
            quantity: "∫∫ eq5 as printed, sin(x²/6)".into(),
            document: "(6.8685)".into(),
            hemi: eq5_printed.value,
        },
    ];
    let mut add = |q: &str, doc: &str, f: &str, m: &str, n: usize, s: Option<usize>| {
        if let Some(r) = find(rows, f, m, n, s, None) {
            out.push(DocComparison {
                quantity: q.into(),
                document: doc.into(),
                hemi: r.mean_abs_error,
            });
        }
    };
    add(
        "eq3 Riemann midpoint, n = 50",
        "~2e-3",
        "eq3",
        "riemann_midpoint",
        50,
        None,
    );
    add(
        "eq3 Riemann left, n = 50",
        "~2e-3",
        "eq3",
        "riemann_left",
        50,
        None,
    );
    add(
        "eq3 Riemann midpoint, n = 100",
        "~3e-4",
        "eq3",
        "riemann_midpoint",
        100,
        None,
    );
    add(
        "eq3 Riemann left, n = 100",
        "~3e-4",
        "eq3",
        "riemann_left",
        100,
        None,
    );
    add(
        "eq3 Riemann midpoint, n = 200",
        "0.0002 (and 'another order' below 3e-4)",
        "eq3",
        "riemann_midpoint",
        200,
        None,
    );
    add(
        "eq3 Riemann left, n = 200",
        "0.0002",
        "eq3",
        "riemann_left",
        200,
        None,
    );
    add(
        "eq3 MC uniform, n = 200 (mean |error|)",
        "0.13",
        "eq3",
        "mc_uniform",
        200,
        None,
    );
    add(
        "eq3 stratified, n = 200, 8 strata",
        "0.05",
        "eq3",
        "mc_stratified",
        200,
        Some(8),
    );
    add(
        "eq3 stratified, n = 200, 20 strata",
        "0.07",
        "eq3",
        "mc_stratified",
        200,
        Some(20),
    );
    add(
        "eq3 stratified, n = 200, 200 strata",
        "0.002",
        "eq3",
        "mc_stratified",
        200,
        Some(200),
    );
    add(
        "eq5 Riemann midpoint, n = 400 (20x20)",
        "0.043",
        "eq5",
        "riemann_midpoint",
        400,
        None,
    );
    add(
        "eq5 Riemann left, n = 400 (20x20)",
        "0.043",
        "eq5",
        "riemann_left",
        400,
        None,
    );
    add(
        "eq5 MC uniform, n = 400 (mean |error|)",
        "0.33",
        "eq5",
        "mc_uniform",
        400,
        None,
    );
    out
}

/// Runs the whole experiment.
pub fn build(cfg: &Config) -> Report {
    let eq3 = functions::eq3_reference();
    let eq5 = functions::eq5_reference();
    let eq5p = functions::eq5_as_printed_reference();
    let mut functions = BTreeMap::new();
    functions.insert(
        "eq3",
        FunctionInfo {
            reference: eq3.value,
            reference_error_bound: eq3.error_bound,
            formula: "|sin(x/2 + pi/2) tan(x/27) + sin(3/5 x^2) + 4/(x + pi + 1) - 1|",
            domain: vec![functions::DOMAIN],
            as_printed: None,
        },
    );
    functions.insert("eq5", FunctionInfo {
        reference: eq5.value,
        reference_error_bound: eq5.error_bound,
        formula: "|sin(x/2 + pi/2) tan(x/27) + sin(3/5 x^2) + 4/(x + pi + 1) - 1| |sin(1.1 y) cos(2.3 x)|",
        domain: vec![functions::DOMAIN, functions::DOMAIN],
        as_printed: Some(AsPrinted {
            formula: "|sin(x/2 + pi/2) tan(x/27) + sin(1/6 x^2) + 4/(x + pi + 1) - 1| |sin(1.1 y) cos(2.3 x)|",
            reference: eq5p.value,
            reference_error_bound: eq5p.error_bound,
        }),
    });
    let mut rows = rows_eq3(cfg, eq3.value);
    rows.extend(rows_eq5(cfg, eq5.value));
    let document = doc_comparisons(eq3, eq5, eq5p, &rows);
    Report {
        functions,
        rows,
        lights: lights_example(cfg.light_picks, cfg.seed),
        document,
    }
}

fn label(r: &Row) -> String {
    match (r.strata, r.pdf) {
        (Some(s), _) => format!("{} S={}", r.method, s),
        (_, Some(p)) => format!("{} {}", r.method, p),
        _ => r.method.to_string(),
    }
}

/// The human-readable table.
pub fn format_table(rep: &Report) -> String {
    use std::fmt::Write;
    let mut s = String::new();
    for (name, info) in &rep.functions {
        let _ = writeln!(s, "{name}: {}", info.formula);
        let _ = writeln!(
            s,
            "  reference = {:.12} (error bound {:.1e})",
            info.reference, info.reference_error_bound
        );
        if let Some(p) = &info.as_printed {
            let _ = writeln!(
                s,
                "  as printed, {}: {:.12} (error bound {:.1e})",
                p.formula, p.reference, p.reference_error_bound
            );
        }
    }
    let _ = writeln!(s);
    let _ = writeln!(
        s,
        "{:<5} {:<34} {:>6} {:>6} {:>14} {:>10}",
        "fn", "method", "n", "runs", "mean |error|", "± s.e."
    );
    for r in &rep.rows {
        let _ = writeln!(
            s,
            "{:<5} {:<34} {:>6} {:>6} {:>14.4e} {:>10.1e}",
            r.function,
            label(r),
            r.n,
            r.runs,
            r.mean_abs_error,
            r.std_error
        );
    }
    let _ = writeln!(s);
    let _ = writeln!(s, "The document's numbers beside hemi's:");
    for d in &rep.document {
        let _ = writeln!(
            s,
            "  {:<46} document {:<40} hemi {:.6}",
            d.quantity, d.document, d.hemi
        );
    }
    let l = &rep.lights;
    let _ = writeln!(s);
    let _ = writeln!(
        s,
        "Importance sampling lights: contributions {:?}, sum {:.2}",
        l.contributions, l.sum
    );
    let _ = writeln!(
        s,
        "  {:<6} {:>8} {:>10} {:>10} {:>14}",
        "light", "contrib", "pdf", "cdf", "frequency"
    );
    for i in 0..l.pdf.len() {
        let _ = writeln!(
            s,
            "  {:<6} {:>8.2} {:>10.6} {:>10.6} {:>14.6}",
            i + 1,
            l.contributions[i],
            l.pdf[i],
            l.cdf[i],
            l.frequencies[i]
        );
    }
    let _ = writeln!(
        s,
        "  {} picks through Distribution1D; chi-square = {:.3} (3 dof)",
        l.picks, l.chi_square
    );
    let _ = writeln!(
        s,
        "  the loop as printed, `while (cdf[i] > r) i++`: stops at index 0..3 / overruns: {:?}",
        l.literal_loop_frequencies
    );
    s
}

/// Draws mean |error| against n on log-log axes, one panel per function and
/// one line per estimator configuration.
pub fn write_plot(rep: &Report, path: &Path) -> anyhow::Result<()> {
    use crate::plot::{loglog_panel, Axes, Series};
    use plotters::prelude::*;
    crate::plot::register_font()?;
    let root = BitMapBackend::new(path, (1600, 720)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| anyhow::anyhow!("{e}"))?;
    let panels = root.split_evenly((1, 2));
    for (area, name) in panels.iter().zip(["eq3", "eq5"]) {
        let mut series: Vec<Series> = Vec::new();
        for r in rep
            .rows
            .iter()
            .filter(|r| r.function == name && r.mean_abs_error > 0.0)
        {
            let p = (r.n as f64, r.mean_abs_error);
            match series.iter_mut().find(|s| s.label == r.series) {
                Some(s) => s.points.push(p),
                None => series.push(Series {
                    label: r.series.clone(),
                    points: vec![p],
                    markers: true,
                }),
            }
        }
        let title = if name == "eq3" {
            "Equation 3 on [-2.5, 2.5]"
        } else {
            "Equation 5 on [-2.5, 2.5]²"
        };
        let axes = Axes {
            title,
            x_desc: "n (samples)",
            y_desc: "mean |error|",
            x_fmt: &|v| format!("{v:.0}"),
            legend: SeriesLabelPosition::LowerLeft,
        };
        loglog_panel(area, &axes, &series)?;
    }
    root.present().map_err(|e| anyhow::anyhow!("{e}"))?;
    Ok(())
}
