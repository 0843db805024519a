//! Error of an image against a reference, and the convergence summaries of
//! `hemi bench`: a least-squares slope in log-log and the time to reach a
//! target error, interpolated in log-log.

use serde::Serialize;

/// The `ε` of relative MSE, `(x − ref)² / (ref² + ε)`: keeps black pixels from dividing by zero.
pub const REL_MSE_EPSILON: f64 = 0.01;

/// Errors of one image against a reference, over every pixel and channel.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct ErrorMetrics {
    pub rmse: f64,
    /// Mean of `(x − ref)² / (ref² + 0.01)`.
    pub rel_mse: f64,
    /// Mean of `|x − ref|`.
    pub mae: f64,
    /// Mean of `x − ref`: a bias estimate.
    pub mean_error: f64,
    /// Standard error of `mean_error`. Pixels are independent (each has its own
    /// samples) but a pixel's three channels share paths, so the standard error
    /// is that of the per-pixel channel means.
    pub mean_error_se: f64,
}

/// Errors of `image` against `reference` (same size, linear RGB). Sums are in f64.
pub fn error_metrics(image: &[[f32; 3]], reference: &[[f32; 3]]) -> ErrorMetrics {
    assert_eq!(
        image.len(),
        reference.len(),
        "image and reference sizes differ"
    );
    let n = image.len().max(1) as f64;
    let (mut se, mut rel, mut abs, mut sum, mut sum_px2) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for (x, r) in image.iter().zip(reference) {
        let mut px = 0.0;
        for c in 0..3 {
            let (x, r) = (x[c] as f64, r[c] as f64);
            let d = x - r;
            se += d * d;
            rel += d * d / (r * r + REL_MSE_EPSILON);
            abs += d.abs();
            sum += d;
            px += d / 3.0;
        }
        sum_px2 += px * px;
    }
    let mean_error = sum / (3.0 * n);
    // Unbiased variance of the per-pixel mean differences.
    let var = if n > 1.0 {
        ((sum_px2 - n * mean_error * mean_error) / (n - 1.0)).max(0.0)
    } else {
        0.0
    };
    ErrorMetrics {
        rmse: (se / (3.0 * n)).sqrt(),
        rel_mse: rel / (3.0 * n),
        mae: abs / (3.0 * n),
        mean_error,
        mean_error_se: (var / n).sqrt(),
    }
}

/// A line `ln y = intercept + slope · ln x` fitted by least squares.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct LogLogFit {
    pub slope: f64,
    pub intercept: f64,
    pub points: usize,
}

impl LogLogFit {
    /// The `x` at which the fitted line reaches `y`.
    pub fn x_at(&self, y: f64) -> f64 {
        ((y.ln() - self.intercept) / self.slope).exp()
    }
}

/// Least-squares fit of `ln y` against `ln x`; points with a non-positive or
/// non-finite coordinate are skipped. `None` with fewer than two distinct x.
pub fn fit_loglog(points: &[(f64, f64)]) -> Option<LogLogFit> {
    let pts: Vec<(f64, f64)> = points
        .iter()
        .filter(|(x, y)| *x > 0.0 && *y > 0.0 && x.is_finite() && y.is_finite())
        .map(|(x, y)| (x.ln(), y.ln()))
        .collect();
    let n = pts.len() as f64;
    if pts.len() < 2 {
        return None;
    }
    let mx = pts.iter().map(|p| p.0).sum::<f64>() / n;
    let my = pts.iter().map(|p| p.1).sum::<f64>() / n;
    let sxx: f64 = pts.iter().map(|p| (p.0 - mx).powi(2)).sum();
    let sxy: f64 = pts.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
    if !(sxx > 1e-12) {
        return None;
    }
    let slope = sxy / sxx;
    Some(LogLogFit {
        slope,
        intercept: my - slope * mx,
        points: pts.len(),
    })
}

/// When a curve first reaches a target error.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
#[serde(tag = "kind", content = "seconds", rename_all = "snake_case")]
pub enum TimeToTarget {
    /// Between two measured points, interpolated linearly in log-log.
    Interpolated(f64),
    /// Already below the target at the first point (the time of that point: an upper bound).
    AtMost(f64),
    /// Never reached within the sweep; the time is the fitted line's, extrapolated.
    Extrapolated(f64),
    /// Never reached and no usable fit.
    NotReached,
}

impl TimeToTarget {
    pub fn seconds(&self) -> Option<f64> {
        match *self {
            TimeToTarget::Interpolated(s)
            | TimeToTarget::AtMost(s)
            | TimeToTarget::Extrapolated(s) => Some(s),
            TimeToTarget::NotReached => None,
        }
    }

    /// The same kind of result `extra` seconds later (a setup cost added).
    pub fn plus(self, extra: f64) -> TimeToTarget {
        match self {
            TimeToTarget::Interpolated(s) => TimeToTarget::Interpolated(s + extra),
            TimeToTarget::AtMost(s) => TimeToTarget::AtMost(s + extra),
            TimeToTarget::Extrapolated(s) => TimeToTarget::Extrapolated(s + extra),
            TimeToTarget::NotReached => TimeToTarget::NotReached,
        }
    }

    /// For tables: `1.23`, `≤1.23`, `~1.23 (fit)` or `—`.
    pub fn display(&self) -> String {
        match *self {
            TimeToTarget::Interpolated(s) => format!("{s:.3}"),
            TimeToTarget::AtMost(s) => format!("<={s:.3}"),
            TimeToTarget::Extrapolated(s) => format!("~{s:.3} (fit)"),
            TimeToTarget::NotReached => "-".into(),
        }
    }
}

/// The time at which a curve of `(seconds, error)` points (in the order
/// measured, rising cost) first falls to `target`: interpolated in log-log
/// between the last point above and the first at or below it; extrapolated
/// along [`fit_loglog`] when the sweep never gets there.
pub fn time_to_target(points: &[(f64, f64)], target: f64) -> TimeToTarget {
    let valid: Vec<(f64, f64)> = points
        .iter()
        .copied()
        .filter(|(x, y)| *x > 0.0 && *y > 0.0 && x.is_finite() && y.is_finite())
        .collect();
    let Some(&first) = valid.first() else {
        return TimeToTarget::NotReached;
    };
    if first.1 <= target {
        return TimeToTarget::AtMost(first.0);
    }
    for w in valid.windows(2) {
        let ((x0, y0), (x1, y1)) = (w[0], w[1]);
        if y1 <= target {
            let t = (target.ln() - y0.ln()) / (y1.ln() - y0.ln());
            return TimeToTarget::Interpolated((x0.ln() + t * (x1.ln() - x0.ln())).exp());
        }
    }
    match fit_loglog(&valid) {
        Some(f) if f.slope < 0.0 => TimeToTarget::Extrapolated(f.x_at(target)),
        _ => TimeToTarget::NotReached,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn metrics_of_a_known_difference() {
        // Two pixels; reference 1 and 0 in every channel; image off by +0.5 and −0.1.
        let reference = [[1.0f32; 3], [0.0; 3]];
        let image = [[1.5f32; 3], [-0.1; 3]];
        let m = error_metrics(&image, &reference);
        // Squared errors 0.25 (×3) and 0.01 (×3): mean 0.13.
        assert!((m.rmse - 0.13f64.sqrt()).abs() < 1e-7, "{m:?}");
        // (0.25/1.01 + 0.01/0.01) / 2
        let rel = (0.25 / 1.01 + (0.1f32 as f64).powi(2) / 0.01) / 2.0;
        assert!((m.rel_mse - rel).abs() < 1e-7, "{m:?} vs {rel}");
        assert!((m.mae - 0.3).abs() < 1e-7, "{m:?}");
        assert!((m.mean_error - 0.2).abs() < 1e-7, "{m:?}");
        // Per-pixel mean differences 0.5 and −0.1: sample variance 0.18, se = √(0.18/2) = 0.3.
        assert!((m.mean_error_se - 0.3).abs() < 1e-7, "{m:?}");
    }

    #[test]
    fn metrics_are_zero_for_identical_images_and_channels_count_separately() {
        let a = [[0.2f32, 0.4, 0.6]; 5];
        let m = error_metrics(&a, &a);
        assert_eq!(
            (m.rmse, m.rel_mse, m.mae, m.mean_error),
            (0.0, 0.0, 0.0, 0.0)
        );
        // Only the red channel of one pixel differs by 0.3: the means divide by 3·n.
        let mut b = a;
        b[0][0] += 0.3;
        let m = error_metrics(&b, &a);
        assert!((m.mae - 0.3 / 15.0).abs() < 1e-7);
        assert!((m.rel_mse - (0.3f64.powi(2) / (0.04 + 0.01)) / 15.0).abs() < 1e-6);
    }

    #[test]
    fn slope_of_an_exact_power_law() {
        // y = 3 x^-1 and y = 0.5 x^-0.5, with x spanning three decades.
        let pts: Vec<(f64, f64)> = (0..10)
            .map(|i| 2f64.powi(i))
            .map(|x| (x, 3.0 / x))
            .collect();
        let f = fit_loglog(&pts).unwrap();
        assert!((f.slope + 1.0).abs() < 1e-12 && (f.intercept - 3f64.ln()).abs() < 1e-12);
        assert!((f.x_at(3.0 / 64.0) - 64.0).abs() < 1e-9);
        let pts: Vec<(f64, f64)> = (1..8)
            .map(|i| i as f64)
            .map(|x| (x, 0.5 / x.sqrt()))
            .collect();
        assert!((fit_loglog(&pts).unwrap().slope + 0.5).abs() < 1e-12);
    }

    #[test]
    fn slope_is_least_squares_and_skips_unusable_points() {
        // ln-space points (0,0), (1,1), (2,1): least-squares slope 0.5.
        let e = std::f64::consts::E;
        let pts = [(1.0, 1.0), (e, e), (e * e, e), (0.0, 5.0), (2.0, f64::NAN)];
        let f = fit_loglog(&pts).unwrap();
        assert_eq!(f.points, 3);
        assert!((f.slope - 0.5).abs() < 1e-12, "{f:?}");
        assert!(fit_loglog(&[(1.0, 1.0)]).is_none());
        assert!(fit_loglog(&[(2.0, 1.0), (2.0, 3.0)]).is_none());
    }

    #[test]
    fn time_to_target_interpolates_in_log_log() {
        // 1/x: between (2, 0.5) and (8, 0.125) the target 0.25 is at x = 4 exactly in log-log.
        let pts = [(1.0, 1.0), (2.0, 0.5), (8.0, 0.125)];
        match time_to_target(&pts, 0.25) {
            TimeToTarget::Interpolated(s) => assert!((s - 4.0).abs() < 1e-12, "{s}"),
            other => panic!("{other:?}"),
        }
        assert_eq!(time_to_target(&pts, 2.0), TimeToTarget::AtMost(1.0));
        match time_to_target(&pts, 0.0625) {
            TimeToTarget::Extrapolated(s) => assert!((s - 16.0).abs() < 1e-9, "{s}"),
            other => panic!("{other:?}"),
        }
        // A curve that does not fall has no extrapolation.
        assert_eq!(
            time_to_target(&[(1.0, 1.0), (2.0, 1.0)], 0.5),
            TimeToTarget::NotReached
        );
        // Noise: the first crossing counts, not a later one.
        let noisy = [(1.0, 1.0), (2.0, 0.2), (4.0, 0.3), (8.0, 0.1)];
        match time_to_target(&noisy, 0.25) {
            TimeToTarget::Interpolated(s) => assert!(s > 1.0 && s < 2.0, "{s}"),
            other => panic!("{other:?}"),
        }
    }
}
