//! PSKL: the power-spectrum KL divergence of accelerations between two motion datasets
//! (LEMO appendix B.3, Eq. 10–11, after Hernandez et al. 2019).
//!
//! For a dataset C of N sequences of T frames and M points (markers or joints):
//! 1. accelerations by second differences at the frame rate,
//!    `a[n, t, f] = (x[n, t+2, f] − 2 x[n, t+1, f] + x[n, t, f]) · fps²` (m/s²), `t = 0 … L−1`, `L = T − 2`,
//!    for each of the F = 3M features f (x, y, z of each point);
//! 2. the power spectrum of each feature sequence, `PS(s_f)[e] = |DFT_t(a[n, ·, f])[e]|²`, over all
//!    E = L bins of the two-sided DFT (no window, no padding);
//! 3. the dataset's spectrum, averaged over sequences: `PS(C|f) = (1/N) Σ_n PS(s_f)` (Eq. 10);
//! 4. `S[e, f] = PS(C|f)[e] + ε` and the normalisation along frequency, `p[e, f] = S[e, f] / Σ_e S[e, f]`;
//! 5. `PSKL(C, D) = (1/F) Σ_f Σ_e p^C[e, f] · ln(p^C[e, f] / p^D[e, f])` (Eq. 11), natural log.
//!
//! ε (default [`DEFAULT_PSKL_EPS`] = 1e-8, in (m/s²)² like the power) only keeps every bin strictly
//! positive, so the logarithm is finite for static features (zero acceleration: the spectrum becomes
//! uniform) and exactly-zero bins. Human motion at 30 fps has per-feature power of order 1e-2 to 1e4
//! (m/s²)² per bin, so ε shifts the normalised spectra by well under 1e-6 relative. It is the constant
//! of the reference implementation the appendix follows; there it is added to the sum over sequences,
//! here to the mean (the appendix's Eq. 10), which makes the result independent of N.

use std::sync::Arc;

use rustfft::{Fft, FftPlanner, num_complex::Complex};
use serde::{Deserialize, Serialize};

use crate::array::{Sample, Sequences};
use crate::error::{MetricsError, Result, check_positive};

/// The ε added to every averaged power-spectrum bin before normalisation (see the module docs).
pub const DEFAULT_PSKL_EPS: f64 = 1e-8;

/// PSKL settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PsklConfig {
    /// Frame rate of both datasets (frames per second).
    pub fps: f64,
    /// ε added to each averaged power bin (in (m/s²)²) before normalisation.
    pub eps: f64,
    /// Worker threads; 0 = one per available core.
    pub threads: usize,
}

impl Default for PsklConfig {
    fn default() -> Self {
        PsklConfig {
            fps: 30.0,
            eps: DEFAULT_PSKL_EPS,
            threads: 0,
        }
    }
}

impl PsklConfig {
    pub fn validate(&self) -> Result<()> {
        check_positive("fps", self.fps)?;
        if !(self.eps.is_finite() && self.eps > 0.0) {
            return Err(MetricsError::InvalidParameter {
                name: "eps".into(),
                message: format!(
                    "must be finite and > 0 (it keeps the logarithm finite), got {}",
                    self.eps
                ),
            });
        }
        Ok(())
    }
}

/// Per-feature power spectra of one dataset, `[F, E]` feature-major: either the raw average over
/// sequences (Eq. 10, in (m/s²)²) or, after [`PowerSpectrum::normalised`], one probability
/// distribution over frequency bins per feature.
#[derive(Debug, Clone, PartialEq)]
pub struct PowerSpectrum {
    features: usize,
    bins: usize,
    fps: f64,
    normalised: bool,
    data: Vec<f64>,
}

impl PowerSpectrum {
    pub fn features(&self) -> usize {
        self.features
    }
    /// E = T − 2 two-sided DFT bins.
    pub fn bins(&self) -> usize {
        self.bins
    }
    pub fn is_normalised(&self) -> bool {
        self.normalised
    }
    /// The `[F, E]` values, feature-major.
    pub fn data(&self) -> &[f64] {
        &self.data
    }
    /// Feature `f`'s spectrum over the E bins.
    pub fn feature(&self, f: usize) -> &[f64] {
        &self.data[f * self.bins..(f + 1) * self.bins]
    }
    /// Bin `e`'s frequency in Hz (`e · fps / E`; bins above E/2 are the negative frequencies).
    pub fn frequencies_hz(&self) -> Vec<f64> {
        (0..self.bins)
            .map(|e| e as f64 * self.fps / self.bins as f64)
            .collect()
    }
    /// The spectrum averaged over features (for plots).
    pub fn mean_over_features(&self) -> Vec<f64> {
        let mut out = vec![0.0; self.bins];
        for f in 0..self.features {
            for (o, v) in out.iter_mut().zip(self.feature(f)) {
                *o += v;
            }
        }
        out.iter_mut().for_each(|o| *o /= self.features as f64);
        out
    }
    /// Adds `eps` to every bin and normalises each feature along frequency (step 4).
    pub fn normalised(&self, eps: f64) -> Result<PowerSpectrum> {
        if !(eps.is_finite() && eps > 0.0) {
            return Err(MetricsError::InvalidParameter {
                name: "eps".into(),
                message: format!("must be > 0, got {eps}"),
            });
        }
        let mut data = self.data.clone();
        for row in data.chunks_exact_mut(self.bins) {
            row.iter_mut().for_each(|v| *v += eps);
            let sum: f64 = row.iter().sum();
            row.iter_mut().for_each(|v| *v /= sum);
        }
        Ok(PowerSpectrum {
            data,
            normalised: true,
            ..*self
        })
    }
}

/// Both directions of PSKL.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PsklResult {
    /// PSKL(A, B) = mean_f KL(p^A_f ‖ p^B_f).
    pub pskl_ab: f64,
    /// PSKL(B, A).
    pub pskl_ba: f64,
}

/// The raw power spectrum of a dataset averaged over its sequences (Eq. 10, before ε and normalisation).
/// Needs T ≥ 3 frames.
pub fn mean_power_spectrum<S: Sample>(
    seqs: &Sequences<'_, S>,
    cfg: &PsklConfig,
) -> Result<PowerSpectrum> {
    cfg.validate()?;
    if seqs.frames() < 3 {
        return Err(MetricsError::TooFewFrames {
            input: seqs.name().to_string(),
            frames: seqs.frames(),
            min: 3,
        });
    }
    let l = seqs.frames() - 2;
    let f = seqs.features();
    let n = seqs.num_sequences();
    let fft: Arc<dyn Fft<f64>> = FftPlanner::new().plan_fft_forward(l);
    let threads = if cfg.threads == 0 {
        std::thread::available_parallelism()
            .map(|t| t.get())
            .unwrap_or(1)
    } else {
        cfg.threads
    }
    .clamp(1, n);
    let fps2 = cfg.fps * cfg.fps;
    let per = n.div_ceil(threads);
    let partials: Vec<Vec<f64>> = std::thread::scope(|s| {
        let handles: Vec<_> = (0..threads)
            .map(|k| {
                let fft = Arc::clone(&fft);
                let range = (k * per).min(n)..((k + 1) * per).min(n);
                s.spawn(move || accumulate(seqs, range, l, fps2, fft.as_ref()))
            })
            .collect();
        // A worker can only stop by panicking on a bug of ours; pass such a panic on unchanged.
        handles
            .into_iter()
            .map(|h| h.join().unwrap_or_else(|e| std::panic::resume_unwind(e)))
            .collect()
    });
    let mut data = vec![0.0; f * l];
    for p in &partials {
        for (d, v) in data.iter_mut().zip(p) {
            *d += v;
        }
    }
    let inv_n = 1.0 / n as f64;
    data.iter_mut().for_each(|d| *d *= inv_n);
    Ok(PowerSpectrum {
        features: f,
        bins: l,
        fps: cfg.fps,
        normalised: false,
        data,
    })
}

/// Sums `|DFT(a_f)|²` over the sequences in `range` into a `[F, L]` buffer. Two real features go into one
/// complex DFT (`z = a_f + i a_{f+1}`) and are separated with the conjugate symmetry
/// `A_f[e] = (Z[e] + conj Z[−e]) / 2`, `A_{f+1}[e] = (Z[e] − conj Z[−e]) / 2i`, halving the FFTs. The
/// spectra of real signals are even (`|A[e]| = |A[L−e]|`), so only bins 0 … L/2 are computed and the rest
/// mirrored; the fps² of the accelerations is applied once to the result, as fps⁴ on the power.
fn accumulate<S: Sample>(
    seqs: &Sequences<'_, S>,
    range: std::ops::Range<usize>,
    l: usize,
    fps2: f64,
    fft: &dyn Fft<f64>,
) -> Vec<f64> {
    let f = seqs.features();
    let pairs = f.div_ceil(2);
    let mut acc = vec![0.0; f * l];
    let mut buf = vec![Complex::new(0.0, 0.0); pairs * l];
    let mut scratch = vec![Complex::new(0.0, 0.0); fft.get_inplace_scratch_len()];
    let mut d2 = vec![0.0; f + 1];
    let half = l / 2;
    for i in range {
        let x = seqs.sequence(i);
        for t in 0..l {
            let r0 = &x[t * f..(t + 1) * f];
            let r1 = &x[(t + 1) * f..(t + 2) * f];
            let r2 = &x[(t + 2) * f..(t + 3) * f];
            for (c, d) in d2[..f].iter_mut().enumerate() {
                *d = r2[c].to_f64() - 2.0 * r1[c].to_f64() + r0[c].to_f64();
            }
            for p in 0..pairs {
                buf[p * l + t] = Complex::new(d2[2 * p], d2[2 * p + 1]);
            }
        }
        fft.process_with_scratch(&mut buf, &mut scratch);
        for p in 0..pairs {
            let z = &buf[p * l..(p + 1) * l];
            let c0 = 2 * p;
            let (first, rest) = acc[c0 * l..].split_at_mut(l);
            // DC: Z[0] = A[0] + i B[0] with A[0], B[0] real.
            first[0] += z[0].re * z[0].re;
            if c0 + 1 < f {
                rest[0] += z[0].im * z[0].im;
            }
            for e in 1..=half {
                let zk = z[e];
                let zm = z[l - e].conj();
                first[e] += 0.25 * (zk + zm).norm_sqr();
                if c0 + 1 < f {
                    rest[e] += 0.25 * (zk - zm).norm_sqr();
                }
            }
        }
    }
    let fps4 = fps2 * fps2;
    for row in acc.chunks_exact_mut(l) {
        row[..=half].iter_mut().for_each(|v| *v *= fps4);
        for e in (half + 1)..l {
            row[e] = row[l - e];
        }
    }
    acc
}

/// Mean over features of KL(p_f ‖ q_f) for two normalised spectra of the same size.
pub fn kl_divergence(p: &PowerSpectrum, q: &PowerSpectrum) -> Result<f64> {
    for (name, s) in [("p", p), ("q", q)] {
        if !s.normalised {
            return Err(MetricsError::InvalidParameter {
                name: name.into(),
                message: "power spectrum must be normalised (PowerSpectrum::normalised) before the KL divergence".into(),
            });
        }
    }
    if p.features != q.features || p.bins != q.bins {
        return Err(MetricsError::ShapeMismatch {
            input: "q".into(),
            expected: format!("[{}, {}] (features, bins of p)", p.features, p.bins),
            found: vec![q.features, q.bins],
        });
    }
    let mut total = 0.0;
    for (pv, qv) in p.data.iter().zip(&q.data) {
        total += pv * (pv / qv).ln();
    }
    Ok(total / p.features as f64)
}

/// PSKL in both directions between datasets `a` and `b` (same T and M; N may differ).
pub fn pskl<S: Sample, R: Sample>(
    a: &Sequences<'_, S>,
    b: &Sequences<'_, R>,
    cfg: &PsklConfig,
) -> Result<PsklResult> {
    cfg.validate()?;
    if a.points() != b.points() || a.frames() != b.frames() {
        return Err(MetricsError::ShapeMismatch {
            input: b.name().to_string(),
            expected: format!(
                "[N, {}, {}, 3] (T and M of {})",
                a.frames(),
                a.points(),
                a.name()
            ),
            found: vec![b.num_sequences(), b.frames(), b.points(), 3],
        });
    }
    let pa = mean_power_spectrum(a, cfg)?.normalised(cfg.eps)?;
    let pb = mean_power_spectrum(b, cfg)?.normalised(cfg.eps)?;
    Ok(PsklResult {
        pskl_ab: kl_divergence(&pa, &pb)?,
        pskl_ba: kl_divergence(&pb, &pa)?,
    })
}
