//! Per-pixel accumulation of radiance samples: sum and sum of squares in f64,
//! so that the mean stays exact to well past 10⁵ samples per pixel and every
//! pixel carries its own variance estimate (the statistical tests' z-scores).

use glam::Vec3;

#[derive(Clone, Debug, PartialEq)]
pub struct Accumulator {
    pub width: u32,
    pub height: u32,
    pub sum: Vec<[f64; 3]>,
    pub sum_sq: Vec<[f64; 3]>,
    /// Samples per pixel accumulated so far (the same for every pixel).
    pub spp: u32,
}

impl Accumulator {
    pub fn new(width: u32, height: u32) -> Accumulator {
        let n = width as usize * height as usize;
        Accumulator {
            width,
            height,
            sum: vec![[0.0; 3]; n],
            sum_sq: vec![[0.0; 3]; n],
            spp: 0,
        }
    }

    #[inline]
    pub fn add(&mut self, pixel: usize, sum: [f64; 3], sum_sq: [f64; 3]) {
        for c in 0..3 {
            self.sum[pixel][c] += sum[c];
            self.sum_sq[pixel][c] += sum_sq[c];
        }
    }

    /// The per-pixel mean, the image.
    pub fn mean(&self) -> Vec<[f32; 3]> {
        let inv = if self.spp > 0 {
            1.0 / self.spp as f64
        } else {
            0.0
        };
        self.sum
            .iter()
            .map(|s| {
                [
                    (s[0] * inv) as f32,
                    (s[1] * inv) as f32,
                    (s[2] * inv) as f32,
                ]
            })
            .collect()
    }

    /// Unbiased sample variance of one sample of pixel `i`, channel `c`.
    pub fn sample_variance(&self, i: usize, c: usize) -> f64 {
        let n = self.spp as f64;
        if n < 2.0 {
            return f64::INFINITY;
        }
        let mean = self.sum[i][c] / n;
        ((self.sum_sq[i][c] - n * mean * mean) / (n - 1.0)).max(0.0)
    }

    /// Variance of pixel `i`'s mean in channel `c`.
    pub fn variance_of_mean(&self, i: usize, c: usize) -> f64 {
        self.sample_variance(i, c) / self.spp.max(1) as f64
    }

    /// Mean over all pixels and channels, and a standard error for it. Pixels are
    /// independent, so within a channel the variances of their means add; the
    /// three channels of one path are correlated (fully, in a grey scene), so
    /// their standard errors are averaged rather than added in quadrature,
    /// which bounds the true one from above.
    pub fn image_mean(&self) -> (f64, f64) {
        let pixels = self.sum.len() as f64;
        let spp = self.spp.max(1) as f64;
        let mean: f64 = self.sum.iter().flatten().sum::<f64>() / spp / (3.0 * pixels);
        let mut se = 0.0;
        for c in 0..3 {
            let var: f64 = (0..self.sum.len())
                .map(|i| self.variance_of_mean(i, c))
                .sum();
            se += var.sqrt() / pixels / 3.0;
        }
        (mean, se)
    }

    pub fn pixel_mean(&self, i: usize) -> Vec3 {
        let inv = 1.0 / self.spp.max(1) as f64;
        let s = self.sum[i];
        Vec3::new(
            (s[0] * inv) as f32,
            (s[1] * inv) as f32,
            (s[2] * inv) as f32,
        )
    }
}
