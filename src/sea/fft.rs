//! A minimal complex type and an iterative radix-2 FFT, enough to synthesise wave, excitation and
//! drift signals on a uniform time grid (the only transform the simulator needs; no extra dependency).
//! Sign: `inverse_unscaled` computes z_j = sum_k Z_k e^{+2 pi i j k / N}, matching e^{+i omega t}.
use std::ops::{Add, Mul, Sub};

#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Complex {
    pub re: f64,
    pub im: f64,
}

impl Complex {
    pub const ZERO: Complex = Complex { re: 0.0, im: 0.0 };
    pub fn new(re: f64, im: f64) -> Complex {
        Complex { re, im }
    }
    pub fn from_polar(r: f64, phase: f64) -> Complex {
        Complex::new(r * phase.cos(), r * phase.sin())
    }
    pub fn conj(self) -> Complex {
        Complex::new(self.re, -self.im)
    }
    pub fn norm_sqr(self) -> f64 {
        self.re * self.re + self.im * self.im
    }
    pub fn abs(self) -> f64 {
        self.norm_sqr().sqrt()
    }
    pub fn arg(self) -> f64 {
        self.im.atan2(self.re)
    }
    pub fn scale(self, s: f64) -> Complex {
        Complex::new(self.re * s, self.im * s)
    }
    /// Multiplication by i.
    pub fn times_i(self) -> Complex {
        Complex::new(-self.im, self.re)
    }
}

impl Add for Complex {
    type Output = Complex;
    fn add(self, o: Complex) -> Complex {
        Complex::new(self.re + o.re, self.im + o.im)
    }
}
impl Sub for Complex {
    type Output = Complex;
    fn sub(self, o: Complex) -> Complex {
        Complex::new(self.re - o.re, self.im - o.im)
    }
}
impl Mul for Complex {
    type Output = Complex;
    fn mul(self, o: Complex) -> Complex {
        Complex::new(
            self.re * o.re - self.im * o.im,
            self.re * o.im + self.im * o.re,
        )
    }
}

/// Twiddles (stored stage by stage, contiguous) and bit-reversal of one power-of-two length,
/// built once and shared between threads.
#[derive(Debug, Clone)]
pub struct FftPlan {
    n: usize,
    /// For the stage of butterfly span `len`, the `len / 2` twiddles e^{2 pi i k / len} start at
    /// offset `len / 2 - 1` (stages len = 2, 4, ..., n laid end to end).
    twiddles: Vec<Complex>,
    bitrev: Vec<u32>,
}

impl FftPlan {
    /// `n` must be a power of two (checked by the callers that pick the grid).
    pub fn new(n: usize) -> FftPlan {
        assert!(
            n.is_power_of_two() && n >= 2,
            "FFT length must be a power of two"
        );
        let bits = n.trailing_zeros();
        let mut twiddles = Vec::with_capacity(n);
        let mut len = 2;
        while len <= n {
            twiddles.extend((0..len / 2).map(|k| {
                Complex::from_polar(1.0, 2.0 * std::f64::consts::PI * k as f64 / len as f64)
            }));
            len *= 2;
        }
        let bitrev = (0..n as u32)
            .map(|i| i.reverse_bits() >> (32 - bits))
            .collect();
        FftPlan {
            n,
            twiddles,
            bitrev,
        }
    }

    pub fn len(&self) -> usize {
        self.n
    }

    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    /// In place: data_j <- sum_k data_k exp(-2 pi i j k / n), no 1/n factor (the conjugate of the
    /// inverse transform of the conjugate).
    pub fn forward_unscaled(&self, data: &mut [Complex]) {
        data.iter_mut().for_each(|z| *z = z.conj());
        self.inverse_unscaled(data);
        data.iter_mut().for_each(|z| *z = z.conj());
    }

    /// In place: data_j <- sum_k data_k exp(+2 pi i j k / n), no 1/n factor.
    pub fn inverse_unscaled(&self, data: &mut [Complex]) {
        let n = self.n;
        assert_eq!(data.len(), n, "FFT buffer length does not match the plan");
        for i in 0..n {
            let j = self.bitrev[i] as usize;
            if j > i {
                data.swap(i, j);
            }
        }
        // span 2: twiddle 1
        for pair in data.chunks_exact_mut(2) {
            let (a, b) = (pair[0], pair[1]);
            pair[0] = a + b;
            pair[1] = a - b;
        }
        let mut len = 4;
        while len <= n {
            let half = len / 2;
            let tw = &self.twiddles[half - 1..len - 1];
            for block in data.chunks_exact_mut(len) {
                let (lo, hi) = block.split_at_mut(half);
                for ((a, b), w) in lo.iter_mut().zip(hi.iter_mut()).zip(tw) {
                    let t = *b * *w;
                    let u = *a;
                    *a = u + t;
                    *b = u - t;
                }
            }
            len *= 2;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The DFT by its definition: bin j = sum_k x_k exp(sign i 2 pi j k / n).
    fn direct_dft(input: &[Complex], sign: f64) -> Vec<Complex> {
        let n = input.len();
        (0..n)
            .map(|j| {
                input.iter().enumerate().fold(Complex::ZERO, |acc, (k, x)| {
                    let ph = sign * 2.0 * std::f64::consts::PI * (j * k) as f64 / n as f64;
                    acc + *x * Complex::from_polar(1.0, ph)
                })
            })
            .collect()
    }

    fn signal(n: usize, a: f64, b: f64) -> Vec<Complex> {
        (0..n)
            .map(|k| Complex::new((k as f64 * a).sin(), (k as f64 * b).cos()))
            .collect()
    }

    #[test]
    fn matches_direct_sum() {
        let input = signal(16, 0.7, 1.3);
        let mut data = input.clone();
        FftPlan::new(16).inverse_unscaled(&mut data);
        for (want, got) in direct_dft(&input, 1.0).iter().zip(&data) {
            assert!((*want - *got).abs() < 1e-12);
        }
    }

    #[test]
    fn forward_then_inverse_is_n_times_identity() {
        let n = 64;
        let plan = FftPlan::new(n);
        let input = signal(n, 0.3, 0.9);
        let mut data = input.clone();
        plan.forward_unscaled(&mut data);
        // every bin against the direct sum with exp(-i ...)
        for (want, got) in direct_dft(&input, -1.0).iter().zip(&data) {
            assert!((*want - *got).abs() < 1e-10);
        }
        plan.inverse_unscaled(&mut data);
        for (a, b) in data.iter().zip(&input) {
            assert!((a.scale(1.0 / n as f64) - *b).abs() < 1e-12);
        }
    }
}
