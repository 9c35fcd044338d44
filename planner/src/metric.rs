//! Metric functions `M(·)` that map a pose's Fisher information to a scalar (paper,
//! "Scoring Metric Functions for Localizability Evaluation").
//!
//! ```text
//! logdet   M(F) = ln det(1 + F)       D-optimality, shifted so that M(0) = 0
//! trace    M(F) = tr F                A-optimality of the information (linear in F)
//! mineig   M(F) = λ_min(F)            E-optimality
//! area     M   = Σ image area of the detected tags, px²   (the non-FIM metric, linear)
//! ```
//!
//! F is the 6×6 FIM of Eq. 14 in the vehicle frame (ρ block px²/m², φ block px²/rad²). The
//! linear metrics (trace, area) satisfy `M(Σ F_j) = Σ M(F_j)`, which the fitness uses to turn
//! their utility into a sum of per-gene weights. All three FIM metrics are monotone in the
//! positive semi-definite order, so the utility with every option occupied bounds them.

use nalgebra::Matrix6;
use serde::{Deserialize, Serialize};

use crate::math::{Mat6, Real, Vec2};

/// Which metric function scores a pose.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Metric {
    /// `ln det(1 + F)`.
    Logdet,
    /// `tr F`.
    Trace,
    /// `λ_min(F)`.
    Mineig,
    /// Summed image area of the detected tags.
    Area,
}

impl Metric {
    /// All metrics, in the paper's order.
    pub const ALL: [Metric; 4] = [Metric::Logdet, Metric::Trace, Metric::Mineig, Metric::Area];

    /// Lower-case name, as on the command line.
    pub fn name(&self) -> &'static str {
        match self {
            Metric::Logdet => "logdet",
            Metric::Trace => "trace",
            Metric::Mineig => "mineig",
            Metric::Area => "area",
        }
    }

    /// Whether `M(Σ F_j) = Σ M(F_j)` (trace and area).
    pub fn is_linear(&self) -> bool {
        matches!(self, Metric::Trace | Metric::Area)
    }

    /// The metric of a full information matrix (for the non-linear metrics and trace).
    pub fn of_fim(&self, fim: &Mat6) -> Real {
        match self {
            Metric::Logdet => logdet_1p(fim),
            Metric::Trace => fim.trace(),
            Metric::Mineig => fim.symmetric_eigenvalues().min().max(0.0),
            Metric::Area => panic!("area is not a function of the FIM"),
        }
    }
}

impl std::str::FromStr for Metric {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s.to_ascii_lowercase().as_str() {
            "logdet" => Ok(Metric::Logdet),
            "trace" => Ok(Metric::Trace),
            "mineig" => Ok(Metric::Mineig),
            "area" => Ok(Metric::Area),
            _ => Err(format!(
                "unknown metric `{s}`: use logdet, trace, mineig or area"
            )),
        }
    }
}

impl std::fmt::Display for Metric {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// `ln det(1 + F)` of a full matrix (F positive semi-definite).
pub fn logdet_1p(fim: &Mat6) -> Real {
    logdet_1p_packed(&pack(fim))
}

/// `ln det(1 + F)` of a packed upper triangle, by an LDLᵀ factorization of the positive
/// definite `1 + F` without square roots: `det = Π D_i`, one logarithm. The hot loop of the
/// GA with the logdet metric, so written out in full (`l{i}{j}` = L_ij, `d{j}` = D_j):
///
/// ```text
/// D_j  = (1 + F)_jj − Σ_{k<j} L_jk L_jk D_k
/// L_ij = ((1 + F)_ij − Σ_{k<j} L_ik L_jk D_k) / D_j      (i > j)
/// ```
///
/// each sum taken in ascending k (a test checks the bits against those loops).
pub fn logdet_1p_packed(u: &[f64; 21]) -> Real {
    let d0 = u[0] + 1.0;
    let l10 = u[1] / d0;
    let l20 = u[2] / d0;
    let l30 = u[3] / d0;
    let l40 = u[4] / d0;
    let l50 = u[5] / d0;
    let d1 = (u[6] + 1.0) - l10 * l10 * d0;
    let l21 = (u[7] - l20 * l10 * d0) / d1;
    let l31 = (u[8] - l30 * l10 * d0) / d1;
    let l41 = (u[9] - l40 * l10 * d0) / d1;
    let l51 = (u[10] - l50 * l10 * d0) / d1;
    let d2 = (u[11] + 1.0) - l20 * l20 * d0 - l21 * l21 * d1;
    let l32 = (u[12] - l30 * l20 * d0 - l31 * l21 * d1) / d2;
    let l42 = (u[13] - l40 * l20 * d0 - l41 * l21 * d1) / d2;
    let l52 = (u[14] - l50 * l20 * d0 - l51 * l21 * d1) / d2;
    let d3 = (u[15] + 1.0) - l30 * l30 * d0 - l31 * l31 * d1 - l32 * l32 * d2;
    let l43 = (u[16] - l40 * l30 * d0 - l41 * l31 * d1 - l42 * l32 * d2) / d3;
    let l53 = (u[17] - l50 * l30 * d0 - l51 * l31 * d1 - l52 * l32 * d2) / d3;
    let d4 = (u[18] + 1.0) - l40 * l40 * d0 - l41 * l41 * d1 - l42 * l42 * d2 - l43 * l43 * d3;
    let l54 = (u[19] - l50 * l40 * d0 - l51 * l41 * d1 - l52 * l42 * d2 - l53 * l43 * d3) / d4;
    let d5 = (u[20] + 1.0)
        - l50 * l50 * d0
        - l51 * l51 * d1
        - l52 * l52 * d2
        - l53 * l53 * d3
        - l54 * l54 * d4;
    if !(d0 > 0.0 && d1 > 0.0 && d2 > 0.0 && d3 > 0.0 && d4 > 0.0 && d5 > 0.0) {
        // Only reachable for an F that is not PSD (a bug upstream).
        return logdet_1p_by_lu(u);
    }
    (d0 * d1 * d2 * d3 * d4 * d5).ln()
}

/// `ln det(1 + F)` by LU, for a packed F whose `1 + F` is not positive definite.
fn logdet_1p_by_lu(u: &[f64; 21]) -> Real {
    (Matrix6::<f64>::identity() + unpack(u))
        .determinant()
        .max(Real::MIN_POSITIVE)
        .ln()
}

/// Area of the quadrilateral of four pixels (shoelace), px².
pub fn quad_area_px2(corners_px: &[Vec2; 4]) -> Real {
    let mut s = 0.0;
    for k in 0..4 {
        let a = corners_px[k];
        let b = corners_px[(k + 1) % 4];
        s += a.x * b.y - b.x * a.y;
    }
    0.5 * s.abs()
}

/// A symmetric 6×6 matrix packed as its 21 upper-triangle entries (row-major), f64: the
/// lookup table's compact FIM.
pub type PackedFim = [f64; 21];

/// Packs the upper triangle.
pub fn pack(m: &Mat6) -> PackedFim {
    let mut p = [0f64; 21];
    let mut k = 0;
    for r in 0..6 {
        for c in r..6 {
            p[k] = m[(r, c)];
            k += 1;
        }
    }
    p
}

/// Adds a packed FIM into an f64 accumulator.
#[inline]
pub fn accumulate(acc: &mut [f64; 21], p: &PackedFim) {
    for k in 0..21 {
        acc[k] += p[k];
    }
}

/// Unpacks an accumulator into a full symmetric matrix.
pub fn unpack(acc: &[f64; 21]) -> Mat6 {
    let mut m = Mat6::zeros();
    let mut k = 0;
    for r in 0..6 {
        for c in r..6 {
            m[(r, c)] = acc[k];
            m[(c, r)] = acc[k];
            k += 1;
        }
    }
    m
}

#[cfg(test)]
mod tests {
    use super::*;

    fn psd(seed: u64) -> Mat6 {
        // A deterministic PSD matrix: BᵀB with B from a simple LCG.
        let mut x = seed;
        let mut b = Mat6::zeros();
        for v in b.iter_mut() {
            x = x
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            *v = ((x >> 33) as f64 / (1u64 << 31) as f64) - 0.5;
        }
        b.transpose() * b * 10.0
    }

    #[test]
    fn logdet_matches_the_determinant() {
        for s in 0..5 {
            let f = psd(s);
            let direct = (Mat6::identity() + f).determinant().ln();
            assert!((logdet_1p(&f) - direct).abs() < 1e-10);
        }
        assert_eq!(logdet_1p(&Mat6::zeros()), 0.0);
        // Against nalgebra's Cholesky, an independent factorization.
        for s in 10..15 {
            let f = psd(s);
            let ch = (Mat6::identity() + f).cholesky().unwrap();
            let reference: f64 = 2.0 * ch.l().diagonal().iter().map(|d| d.ln()).sum::<f64>();
            assert!((logdet_1p(&f) - reference).abs() < 1e-10);
        }
    }

    #[test]
    fn min_eigenvalue_of_psd_matrices() {
        for s in 20..30 {
            let f = psd(s);
            // Against the full eigen-decomposition (eigenvectors too): another code path.
            let reference = f.symmetric_eigen().eigenvalues.min();
            let got = Metric::Mineig.of_fim(&f);
            assert!(
                (got - reference).abs() < 1e-8 * f.norm(),
                "{got} vs {reference}"
            );
        }
        // Singular: a rank-one matrix has λ_min = 0.
        let v = nalgebra::Vector6::new(1.0, 2.0, 0.5, -1.0, 0.3, 2.0);
        assert!(Metric::Mineig.of_fim(&(v * v.transpose())) < 1e-9);
    }

    #[test]
    fn fim_metrics_are_monotone_in_the_psd_order() {
        for s in 0..5 {
            let a = psd(s);
            let b = a + psd(s + 100);
            for m in [Metric::Logdet, Metric::Trace, Metric::Mineig] {
                assert!(m.of_fim(&b) >= m.of_fim(&a) - 1e-9, "{m}");
            }
        }
    }

    /// The LDLᵀ of [`logdet_1p_packed`] in loops, as its doc writes it.
    fn logdet_1p_by_loops(u: &[f64; 21]) -> f64 {
        let full = unpack(u);
        let a = |r: usize, c: usize| full[(r, c)];
        let (mut l, mut d) = ([[0.0f64; 6]; 6], [0.0f64; 6]);
        for j in 0..6 {
            d[j] = a(j, j) + 1.0;
            for k in 0..j {
                d[j] -= l[j][k] * l[j][k] * d[k];
            }
            for i in j + 1..6 {
                let mut v = a(i, j);
                for k in 0..j {
                    v -= l[i][k] * l[j][k] * d[k];
                }
                l[i][j] = v / d[j];
            }
        }
        d.iter().product::<f64>().ln()
    }

    #[test]
    fn the_written_out_ldl_is_its_loops_bit_for_bit() {
        for s in 0..2000 {
            let scale = [1e-6, 1.0, 1e3, 1e8][s as usize % 4];
            let u = pack(&(psd(100 + s) * scale));
            assert_eq!(
                logdet_1p_packed(&u).to_bits(),
                logdet_1p_by_loops(&u).to_bits(),
                "matrix {s}"
            );
        }
        // 1 + F not positive definite (F not PSD): the LU determinant instead.
        let f = -psd(7) * 0.5;
        let lu = (Mat6::identity() + f)
            .determinant()
            .max(Real::MIN_POSITIVE)
            .ln();
        assert_eq!(logdet_1p_packed(&pack(&f)).to_bits(), lu.to_bits());
    }

    #[test]
    fn packing_round_trips() {
        let f = psd(3);
        let mut acc = [0.0; 21];
        accumulate(&mut acc, &pack(&f));
        assert!((unpack(&acc) - f).norm() < 1e-5 * f.norm());
    }

    #[test]
    fn unit_square_area() {
        let q = [
            Vec2::new(0.0, 0.0),
            Vec2::new(2.0, 0.0),
            Vec2::new(2.0, 2.0),
            Vec2::new(0.0, 2.0),
        ];
        assert_eq!(quad_area_px2(&q), 4.0);
    }
}
