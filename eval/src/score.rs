//! Scoring an estimate against ground truth, TUM trajectory files, the ROS pose covariance,
//! and the χ² quantiles the filter's gate and the consistency tests use.
//!
//! # Association (identical to `evo_ape`)
//!
//! `evo_ape mcap OUT.mcap /ground_truth /ekf/pose` associates the two trajectories by
//! timestamp with `max_diff = 0.01 s`, no offset and no alignment (evo `core/sync.py`,
//! `associate_trajectories` and `matching_time_indices`, evo 1.38.1): for every stamp of the
//! *shorter* trajectory it takes the stamp of the longer one with the smallest `|Δt|` (by
//! binary search on sorted stamps, ties broken as evo breaks them) and keeps the pair if
//! `|Δt| ≤ max_diff`. [`associate`] does exactly that (a test runs evo's own function on the
//! same stamps), so the position statistics here equal evo's APE (`translation_part`, the
//! default) to rounding.
//!
//! Ground truth is sampled at ≥ 100 Hz and the estimate at the 30 Hz camera frames; if the
//! ground truth has no sample at a frame time the nearest one is up to 5 ms away, and that time
//! offset is part of evo's error (5 mm at 1 m/s). [`Score::max_time_offset_s`] reports it; the
//! sim should put a ground-truth sample at every camera-frame time so that it is 0.
//!
//! # Metrics
//!
//! ```text
//! position error      e_p = ‖r_true − r_est‖            r: the vehicle origin in the world,
//!                                                       the translation of world_from_vehicle
//! rotation error      e_C = ‖log(C_true⁻¹ C_est)‖ (deg) (evo's angle_deg relation)
//! RMSE                sqrt(mean e²);  mean, median (mean of the two middle values), max
//! NEES (6 dof)        ε = log(T_true T_est⁻¹),  T = T_vw = vehicle_from_world,
//!                     i.e. T_true = exp(ε^) T_est: the left perturbation the filter's
//!                     covariance P describes;  NEES = εᵀ P⁻¹ ε,  averaged over samples.
//!                     For a consistent filter E[NEES] = 6; the mean of N independent NEES
//!                     values lies in [χ²₆ₙ(0.025), χ²₆ₙ(0.975)] / N with 95% probability,
//!                     which [`monte_carlo_nees`] applies at each time step over N runs
//!                     (the samples of one run are correlated in time, so its time average
//!                     is not such a mean).
//! detection share     frames with ≥ 1 detection / frames processed (FilterStats)
//! ```
//!
//! Position and rotation errors use evo's association. NEES uses the ground truth at the
//! estimate's own time, interpolated on SE(3) between the two neighbouring samples
//! (`T(t) = exp(α log(T_b T_a⁻¹)) T_a`, exact when a sample has that time): a consistency test
//! must not charge the filter for a sampling offset. [`Score::position_rmse_interpolated_m`]
//! is the position RMSE against the same interpolated ground truth.
//!
//! # ROS covariance
//!
//! The filter's covariance is that of the left perturbation ε of `T_vw`. ROS
//! `PoseWithCovariance` (of `world_from_vehicle`, in the parent = world frame) orders
//! `(x, y, z, rot X, rot Y, rot Z)`: the error of the position r and a small rotation about the
//! fixed world axes, `C_wv = exp(δφ^) C̄_wv`. From `T_wv = T_vw⁻¹ = T̄_wv exp(−ε^)`:
//!
//! ```text
//! δr = −C_wv ρ,   δφ = −C_wv φ        ⇒   Σ_ros = B Σ Bᵀ,  B = diag(C_wv, C_wv)
//! ```
//!
//! The left perturbation of `T_wv` itself is `δ = −Ad(T_wv) ε` (covariance
//! [`left_covariance_of_world_from_vehicle`] `= Ad Σ Adᵀ`); its translation part is not the
//! position error (`δr = ρ_δ + φ_δ × r`), so the ROS matrix is `B Σ Bᵀ`, which differs from
//! `Ad Σ Adᵀ` by that lever arm. Both are checked by finite differences and Monte Carlo.

use std::path::Path;

use planner::math::{adjoint, se3_exp, se3_log, Iso3, Mat6, Real, Vec6};
use serde::{Deserialize, Serialize};
use sim::flight::GroundTruth;

use crate::estimate::{Estimate, FilterStats};

/// evo's default `max_diff` for timestamp association, seconds.
pub const EVO_MAX_DIFF_S: Real = 0.01;

/// Two stamps closer than this are the same instant (ground truth at the frame time), seconds.
pub const SAME_TIME_S: Real = 1e-9;

/// Why a score cannot be computed.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum ScoreError {
    /// The estimate has no samples.
    #[error("the estimate has no samples")]
    EmptyEstimate,
    /// The ground truth has no samples.
    #[error("the ground truth has no samples")]
    EmptyGroundTruth,
    /// No estimate sample has a ground-truth sample within `max_diff_s`.
    #[error("no estimate sample has a ground-truth sample within {max_diff_s} s")]
    NoAssociation {
        /// The association window, seconds.
        max_diff_s: Real,
    },
}

/// The scores of one estimated trajectory.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Score {
    /// Associated (estimate, ground truth) pairs, evo's way.
    pub pairs: usize,
    /// Estimate samples.
    pub estimate_samples: usize,
    /// Largest `|t_est − t_gt|` over the associated pairs, seconds (0 when the ground truth has
    /// a sample at every estimate time).
    pub max_time_offset_s: Real,
    /// Position RMSE, metres (equals `evo_ape`'s default APE RMSE).
    pub position_rmse_m: Real,
    /// Mean position error, metres.
    pub position_mean_m: Real,
    /// Median position error, metres.
    pub position_median_m: Real,
    /// Largest position error, metres.
    pub position_max_m: Real,
    /// Rotation RMSE, degrees (evo's `angle_deg`).
    pub rotation_rmse_deg: Real,
    /// Largest rotation error, degrees.
    pub rotation_max_deg: Real,
    /// Position RMSE against ground truth interpolated at the estimate times, metres.
    pub position_rmse_interpolated_m: Real,
    /// Average NEES (6 dof) over `nees_samples`; 6 for a consistent filter.
    pub nees_mean: Real,
    /// Samples in `nees_mean` (inside the ground truth's time span, invertible covariance).
    pub nees_samples: usize,
    /// Share of camera frames with at least one tag detection, in [0, 1].
    pub detection_share: Real,
    /// The filter's counters.
    pub stats: FilterStats,
}

/// evo's `associate_trajectories` (max_diff, no offset): pairs `(i_reference, i_estimate)`.
///
/// The shorter trajectory's stamps are matched to the longer one's (the reference when both
/// have the same length) by `nearest_as_evo`, kept when `|Δt| ≤ max_diff_s`; the pairs are
/// in the order of the shorter trajectory.
pub fn associate(
    reference_t_s: &[Real],
    estimate_t_s: &[Real],
    max_diff_s: Real,
) -> Vec<(usize, usize)> {
    let estimate_longer = estimate_t_s.len() > reference_t_s.len();
    let (short, long) = if estimate_longer {
        (reference_t_s, estimate_t_s)
    } else {
        (estimate_t_s, reference_t_s)
    };
    let mut pairs = Vec::with_capacity(short.len());
    for (i_short, &ts) in short.iter().enumerate() {
        let Some(i_long) = nearest_as_evo(long, ts, max_diff_s) else {
            continue;
        };
        pairs.push(if estimate_longer {
            (i_short, i_long)
        } else {
            (i_long, i_short)
        });
    }
    pairs
}

/// The index of `v` that evo 1.38.1's `matching_time_indices` pairs with the stamp `t`, or
/// `None` when it pairs none (no stamp within `max_diff`, an empty `v`, a NaN `t`).
///
/// On sorted stamps (evo's binary search) the candidates are `v[i]` and `v[i − 1]` with `i` the
/// insertion point after equal values (`np.searchsorted(side="right")`, clamped to the last
/// index): the upper one is taken when strictly nearer, else the lower one. So a tie between
/// two neighbours goes to the earlier stamp, and of several stamps equal to the nearest value
/// at or before `t` the last one is taken. On unsorted stamps evo falls back to
/// `np.argmin(|v − t|)`: the first index of the smallest difference.
fn nearest_as_evo(v: &[Real], t: Real, max_diff: Real) -> Option<usize> {
    if v.is_empty() || t.is_nan() {
        return None;
    }
    if !v.windows(2).all(|w| w[0] <= w[1]) {
        let mut best = 0;
        for i in 1..v.len() {
            if (v[i] - t).abs() < (v[best] - t).abs() {
                best = i;
            }
        }
        return ((v[best] - t).abs() <= max_diff).then_some(best);
    }
    if t < v[0] - max_diff || t > v[v.len() - 1] + max_diff {
        return None;
    }
    let i = v.partition_point(|&x| x <= t).min(v.len() - 1);
    let diff_ub = v[i] - t;
    let diff_lb = if i > 0 { t - v[i - 1] } else { Real::INFINITY };
    if diff_ub <= max_diff && diff_ub < diff_lb {
        Some(i)
    } else if diff_lb <= max_diff && diff_lb <= diff_ub {
        Some(i - 1)
    } else {
        None
    }
}

/// Ground truth `world_from_vehicle` at `t_s`, interpolated on SE(3) between the neighbouring
/// samples (left form on `T_vw`), or the sample itself when one is within [`SAME_TIME_S`];
/// `None` outside the sampled span.
pub fn ground_truth_at(ground_truth: &[GroundTruth], t_s: Real) -> Option<Iso3> {
    let first = ground_truth.first()?;
    let last = ground_truth.last()?;
    if !(t_s >= first.t_s - SAME_TIME_S && t_s <= last.t_s + SAME_TIME_S) {
        return None;
    }
    let k = ground_truth.partition_point(|g| g.t_s < t_s);
    for i in [k.saturating_sub(1), k.min(ground_truth.len() - 1)] {
        if (ground_truth[i].t_s - t_s).abs() <= SAME_TIME_S {
            return Some(ground_truth[i].world_from_vehicle);
        }
    }
    let (a, b) = (&ground_truth[k - 1], &ground_truth[k]);
    let alpha = (t_s - a.t_s) / (b.t_s - a.t_s);
    let (ta, tb) = (
        a.world_from_vehicle.inverse(),
        b.world_from_vehicle.inverse(),
    );
    let xi = se3_log(&(tb * ta.inverse()));
    Some((se3_exp(&(xi * alpha)) * ta).inverse())
}

/// The 6-dof NEES of one sample: `εᵀ P⁻¹ ε` with `ε = log(T_true T_est⁻¹)`, `T = T_vw`;
/// `None` if the covariance is not positive definite.
pub fn nees(
    true_world_from_vehicle: &Iso3,
    estimated_world_from_vehicle: &Iso3,
    covariance: &Mat6,
) -> Option<Real> {
    let eps = nees_error(true_world_from_vehicle, estimated_world_from_vehicle);
    let chol = covariance.cholesky()?;
    let value = eps.dot(&chol.solve(&eps));
    value.is_finite().then_some(value)
}

/// The NEES of every estimate sample inside the ground truth's time span whose covariance is
/// positive definite, against the ground truth interpolated at its time: `(t_s, NEES)`.
pub fn nees_series(estimate: &Estimate, ground_truth: &[GroundTruth]) -> Vec<(Real, Real)> {
    estimate
        .samples
        .iter()
        .filter_map(|s| {
            let g = ground_truth_at(ground_truth, s.t_s)?;
            Some((s.t_s, nees(&g, &s.world_from_vehicle, &s.covariance)?))
        })
        .collect()
}

/// Bar-Shalom's Monte Carlo consistency test of a filter over runs of the same truth with
/// independent noise: at each time step the NEES averaged over the N runs, `ε̄_k`, is
/// `χ²(dof · N) / N` distributed for a consistent filter, so about `confidence` of the steps
/// fall inside that band; a filter whose covariance is too small puts them above it, one whose
/// covariance is too large below it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MonteCarloNees {
    /// Runs averaged.
    pub runs: usize,
    /// Time steps present in every run.
    pub steps: usize,
    /// The band of `ε̄_k`.
    pub band: (Real, Real),
    /// Share of the steps with `ε̄_k` inside the band.
    pub inside: Real,
    /// Share above it (the filter overconfident there).
    pub above: Real,
    /// Share below it (the filter too cautious there).
    pub below: Real,
    /// The mean of `ε̄_k` over the steps.
    pub mean: Real,
    /// The largest `ε̄_k`: where the filter is most overconfident.
    pub max: Real,
}

/// [`MonteCarloNees`] of `runs` NEES series ([`nees_series`] of each run), matched by time
/// stamp to the nanosecond; `None` if fewer than two runs or no step is common to all.
pub fn monte_carlo_nees(
    runs: &[Vec<(Real, Real)>],
    dof: usize,
    confidence: Real,
) -> Option<MonteCarloNees> {
    if runs.len() < 2 {
        return None;
    }
    let mut by_step: std::collections::BTreeMap<i64, (usize, Real)> = Default::default();
    for run in runs {
        for &(t_s, v) in run {
            let e = by_step.entry((t_s * 1e9).round() as i64).or_default();
            e.0 += 1;
            e.1 += v;
        }
    }
    let n = runs.len();
    let averages: Vec<Real> = by_step
        .values()
        .filter(|(count, _)| *count == n)
        .map(|&(_, sum)| sum / n as Real)
        .collect();
    if averages.is_empty() {
        return None;
    }
    let band = nees_band(dof, n, confidence);
    let share = |f: &dyn Fn(Real) -> bool| {
        averages.iter().filter(|&&v| f(v)).count() as Real / averages.len() as Real
    };
    Some(MonteCarloNees {
        runs: n,
        steps: averages.len(),
        band,
        inside: share(&|v| v >= band.0 && v <= band.1),
        above: share(&|v| v > band.1),
        below: share(&|v| v < band.0),
        mean: averages.iter().sum::<Real>() / averages.len() as Real,
        max: averages.iter().copied().fold(Real::NEG_INFINITY, Real::max),
    })
}

/// `ε = log(T_true T_est⁻¹)` for `T = T_vw`, from the two `world_from_vehicle` poses.
pub fn nees_error(true_world_from_vehicle: &Iso3, estimated_world_from_vehicle: &Iso3) -> Vec6 {
    se3_log(&(true_world_from_vehicle.inverse() * estimated_world_from_vehicle))
}

fn median(values: &mut [Real]) -> Real {
    values.sort_by(|a, b| a.total_cmp(b));
    let n = values.len();
    if n % 2 == 1 {
        values[n / 2]
    } else {
        0.5 * (values[n / 2 - 1] + values[n / 2])
    }
}

fn rms(values: &[Real]) -> Real {
    (values.iter().map(|e| e * e).sum::<Real>() / values.len() as Real).sqrt()
}

/// Scores an estimate against ground truth (see the module docs for every definition).
pub fn score(estimate: &Estimate, ground_truth: &[GroundTruth]) -> Result<Score, ScoreError> {
    if estimate.samples.is_empty() {
        return Err(ScoreError::EmptyEstimate);
    }
    if ground_truth.is_empty() {
        return Err(ScoreError::EmptyGroundTruth);
    }
    let gt_t: Vec<Real> = ground_truth.iter().map(|g| g.t_s).collect();
    let est_t: Vec<Real> = estimate.samples.iter().map(|s| s.t_s).collect();
    let pairs = associate(&gt_t, &est_t, EVO_MAX_DIFF_S);
    if pairs.is_empty() {
        return Err(ScoreError::NoAssociation {
            max_diff_s: EVO_MAX_DIFF_S,
        });
    }
    let mut position_err = Vec::with_capacity(pairs.len());
    let mut rotation_err_deg = Vec::with_capacity(pairs.len());
    let mut max_offset: Real = 0.0;
    for &(i_gt, i_est) in &pairs {
        let g = &ground_truth[i_gt].world_from_vehicle;
        let e = &estimate.samples[i_est].world_from_vehicle;
        max_offset = max_offset.max((gt_t[i_gt] - est_t[i_est]).abs());
        position_err.push((g.translation.vector - e.translation.vector).norm());
        rotation_err_deg.push(g.rotation.angle_to(&e.rotation).to_degrees());
    }
    let interp_err: Vec<Real> = estimate
        .samples
        .iter()
        .filter_map(|s| {
            let g = ground_truth_at(ground_truth, s.t_s)?;
            Some((g.translation.vector - s.world_from_vehicle.translation.vector).norm())
        })
        .collect();
    let nees_values = nees_series(estimate, ground_truth);
    let nees_samples = nees_values.len();
    let nees_sum: Real = nees_values.iter().map(|&(_, v)| v).sum();
    let stats = estimate.stats;
    Ok(Score {
        pairs: pairs.len(),
        estimate_samples: estimate.samples.len(),
        max_time_offset_s: max_offset,
        position_rmse_m: rms(&position_err),
        position_mean_m: position_err.iter().sum::<Real>() / position_err.len() as Real,
        position_median_m: median(&mut position_err.clone()),
        position_max_m: position_err.iter().copied().fold(0.0, Real::max),
        rotation_rmse_deg: rms(&rotation_err_deg),
        rotation_max_deg: rotation_err_deg.iter().copied().fold(0.0, Real::max),
        position_rmse_interpolated_m: if interp_err.is_empty() {
            0.0
        } else {
            rms(&interp_err)
        },
        nees_mean: if nees_samples > 0 {
            nees_sum / nees_samples as Real
        } else {
            0.0
        },
        nees_samples,
        detection_share: if stats.frames > 0 {
            stats.frames_with_detection as Real / stats.frames as Real
        } else {
            0.0
        },
        stats,
    })
}

// ---------------------------------------------------------------------------------------------
// TUM files

/// One TUM line `timestamp tx ty tz qx qy qz qw` of a `world_from_vehicle` pose (quaternion
/// with `qw ≥ 0`), nanosecond time and sub-nanometre resolution.
pub fn tum_line(t_s: Real, world_from_vehicle: &Iso3) -> String {
    let r = world_from_vehicle.translation.vector;
    let mut q = *world_from_vehicle.rotation.quaternion();
    if q.w < 0.0 {
        q = -q;
    }
    format!(
        "{:.9} {:.9} {:.9} {:.9} {:.12} {:.12} {:.12} {:.12}\n",
        t_s, r.x, r.y, r.z, q.i, q.j, q.k, q.w
    )
}

/// TUM text of a sequence of `(t_s, world_from_vehicle)`.
pub fn tum_text(poses: impl IntoIterator<Item = (Real, Iso3)>) -> String {
    poses.into_iter().map(|(t, p)| tum_line(t, &p)).collect()
}

/// Writes the estimate as a TUM file (atomically: a temporary file renamed into place).
pub fn write_tum_estimate(path: &Path, estimate: &Estimate) -> std::io::Result<()> {
    let text = tum_text(
        estimate
            .samples
            .iter()
            .map(|s| (s.t_s, s.world_from_vehicle)),
    );
    planner::plan::write_atomically(path, text.as_bytes())
}

/// Writes the ground truth as a TUM file (atomically).
pub fn write_tum_ground_truth(path: &Path, ground_truth: &[GroundTruth]) -> std::io::Result<()> {
    let text = tum_text(ground_truth.iter().map(|g| (g.t_s, g.world_from_vehicle)));
    planner::plan::write_atomically(path, text.as_bytes())
}

// ---------------------------------------------------------------------------------------------
// Covariance conversions

/// Covariance of the left perturbation `δ = −Ad(T_wv) ε` of `T_wv = world_from_vehicle`:
/// `Ad(T_wv) Σ Ad(T_wv)ᵀ`, ordered `[ρ; φ]` in the world frame.
pub fn left_covariance_of_world_from_vehicle(
    world_from_vehicle: &Iso3,
    covariance_vw: &Mat6,
) -> Mat6 {
    let ad = adjoint(world_from_vehicle);
    let mut m = ad * covariance_vw * ad.transpose();
    planner::math::symmetrize(&mut m);
    m
}

/// The ROS `PoseWithCovariance.covariance` of `world_from_vehicle` (row-major 6×6, order
/// x, y, z, rot X, rot Y, rot Z; position error and rotation about the fixed world axes) from
/// the covariance of the left perturbation of `T_vw`: `B Σ Bᵀ`, `B = diag(C_wv, C_wv)`.
pub fn ros_pose_covariance(world_from_vehicle: &Iso3, covariance_vw: &Mat6) -> [f64; 36] {
    let c = world_from_vehicle
        .rotation
        .to_rotation_matrix()
        .into_inner();
    let mut b = Mat6::zeros();
    b.fixed_view_mut::<3, 3>(0, 0).copy_from(&c);
    b.fixed_view_mut::<3, 3>(3, 3).copy_from(&c);
    let mut m = b * covariance_vw * b.transpose();
    planner::math::symmetrize(&mut m);
    let mut out = [0.0; 36];
    for r in 0..6 {
        for col in 0..6 {
            out[6 * r + col] = m[(r, col)];
        }
    }
    out
}

// ---------------------------------------------------------------------------------------------
// χ² distribution

/// `ln Γ(x)` for `x > 0` (Lanczos, g = 7, 9 terms; relative error ≈ 1e-15).
pub fn ln_gamma(x: Real) -> Real {
    const G: Real = 7.0;
    const C: [Real; 9] = [
        0.999_999_999_999_809_9,
        676.520_368_121_885_1,
        -1_259.139_216_722_402_8,
        771.323_428_777_653_1,
        -176.615_029_162_140_6,
        12.507_343_278_686_905,
        -0.138_571_095_265_720_12,
        9.984_369_578_019_572e-6,
        1.505_632_735_149_311_6e-7,
    ];
    if x < 0.5 {
        // Reflection: Γ(x) Γ(1−x) = π / sin(πx).
        let pi = std::f64::consts::PI;
        return (pi / (pi * x).sin()).ln() - ln_gamma(1.0 - x);
    }
    let x = x - 1.0;
    let mut a = C[0];
    let t = x + G + 0.5;
    for (i, c) in C.iter().enumerate().skip(1) {
        a += c / (x + i as Real);
    }
    0.5 * (2.0 * std::f64::consts::PI).ln() + (x + 0.5) * t.ln() - t + a.ln()
}

/// The regularized lower incomplete gamma function `P(a, x)` (series for `x < a + 1`, Lentz's
/// continued fraction otherwise; Numerical Recipes §6.2).
pub fn regularized_gamma_p(a: Real, x: Real) -> Real {
    if x <= 0.0 {
        return 0.0;
    }
    let ln_prefactor = -x + a * x.ln() - ln_gamma(a);
    if x < a + 1.0 {
        let mut ap = a;
        let mut term = 1.0 / a;
        let mut sum = term;
        for _ in 0..100_000 {
            ap += 1.0;
            term *= x / ap;
            sum += term;
            if term.abs() < sum.abs() * 1e-16 {
                break;
            }
        }
        (sum.ln() + ln_prefactor).exp().min(1.0)
    } else {
        let tiny = 1e-300;
        let mut b = x + 1.0 - a;
        let mut c = 1.0 / tiny;
        let mut d = 1.0 / b;
        let mut h = d;
        for i in 1..100_000 {
            let an = -(i as Real) * (i as Real - a);
            b += 2.0;
            d = an * d + b;
            if d.abs() < tiny {
                d = tiny;
            }
            c = b + an / c;
            if c.abs() < tiny {
                c = tiny;
            }
            d = 1.0 / d;
            let del = d * c;
            h *= del;
            if (del - 1.0).abs() < 1e-16 {
                break;
            }
        }
        (1.0 - (h.ln() + ln_prefactor).exp()).max(0.0)
    }
}

/// CDF of the χ² distribution with `dof` degrees of freedom.
pub fn chi2_cdf(x: Real, dof: Real) -> Real {
    regularized_gamma_p(0.5 * dof, 0.5 * x)
}

/// Quantile of the χ² distribution: the `x` with `chi2_cdf(x, dof) = p`, by bisection to
/// 1e-12 relative; `p` is clamped to `[0, 1)` (0 → 0).
pub fn chi2_quantile(p: Real, dof: Real) -> Real {
    assert!(
        dof > 0.0,
        "χ² needs a positive number of degrees of freedom, got {dof}"
    );
    if p.is_nan() || p <= 0.0 {
        return 0.0;
    }
    let p = p.min(1.0 - 1e-16);
    let mut lo = 0.0;
    let mut hi = dof + 10.0 * (2.0 * dof).sqrt() + 50.0;
    while chi2_cdf(hi, dof) < p {
        hi *= 2.0;
    }
    for _ in 0..300 {
        let mid = 0.5 * (lo + hi);
        if chi2_cdf(mid, dof) < p {
            lo = mid;
        } else {
            hi = mid;
        }
        if hi - lo <= 1e-12 * hi {
            break;
        }
    }
    0.5 * (lo + hi)
}

/// The two-sided `confidence` band of the mean of `samples` independent NEES values of
/// `dof` dimensions each: `[χ²(α/2), χ²(1 − α/2)] / samples` with `samples · dof` degrees of
/// freedom.
pub fn nees_band(dof: usize, samples: usize, confidence: Real) -> (Real, Real) {
    let n = (dof * samples) as Real;
    let alpha = 1.0 - confidence;
    (
        chi2_quantile(0.5 * alpha, n) / samples as Real,
        chi2_quantile(1.0 - 0.5 * alpha, n) / samples as Real,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn chi2_quantiles_match_published_tables() {
        // (p, dof, value) from standard χ² tables (e.g. NIST/SEMATECH e-Handbook 1.3.6.7.4).
        let table = [
            (0.999, 8.0, 26.124),
            (0.99, 8.0, 20.090),
            (0.95, 8.0, 15.507),
            (0.975, 6.0, 14.449),
            (0.025, 6.0, 1.237),
            (0.5, 1.0, 0.455),
            (0.95, 100.0, 124.342),
            (0.05, 100.0, 77.929),
        ];
        assert!(table.len() >= 8);
        for (p, dof, value) in table {
            let q = chi2_quantile(p, dof);
            assert!(
                (q - value).abs() < 1.5e-3,
                "χ²({p}; {dof}) = {q}, table {value}"
            );
            assert!((chi2_cdf(q, dof) - p).abs() < 1e-10);
        }
    }

    #[test]
    fn chi2_even_dof_matches_the_poisson_closed_form() {
        // P(χ²_{2m} ≤ x) = 1 − e^{−x/2} Σ_{i<m} (x/2)^i / i!
        for m in [1usize, 3, 4, 10] {
            for x in [0.3, 2.0, 8.0, 26.0] {
                let l: Real = 0.5 * x;
                let mut term = 1.0;
                let mut sum = 0.0;
                for i in 0..m {
                    if i > 0 {
                        term *= l / i as Real;
                    }
                    sum += term;
                }
                let closed = 1.0 - (-l).exp() * sum;
                assert!(
                    (chi2_cdf(x, 2.0 * m as Real) - closed).abs() < 1e-13,
                    "m {m} x {x}"
                );
            }
        }
    }

    #[test]
    fn nees_band_for_many_samples_is_narrow_around_the_dof() {
        let (lo, hi) = nees_band(6, 1000, 0.95);
        // Normal approximation: 6 ± 1.96 sqrt(12/1000) = 6 ± 0.2147
        assert!((lo - (6.0 - 0.2147)).abs() < 0.01, "{lo}");
        assert!((hi - (6.0 + 0.2147)).abs() < 0.01, "{hi}");
    }

    #[test]
    fn monte_carlo_nees_finds_consistent_overconfident_and_cautious_filters() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        // χ²₆ draws: χ²₂ is −2 ln U (two squared normals by Box-Muller), three of them summed.
        let mut chi2_6 = || -> Real {
            (0..3)
                .map(|_| -2.0 * (1.0 - rng.random::<Real>()).ln())
                .sum()
        };
        let runs: Vec<Vec<(Real, Real)>> = (0..10)
            .map(|_| (0..3000).map(|k| (k as Real / 30.0, chi2_6())).collect())
            .collect();
        let scaled = |f: Real| -> Vec<Vec<(Real, Real)>> {
            runs.iter()
                .map(|r| r.iter().map(|&(t, v)| (t, v * f)).collect())
                .collect()
        };
        let ok = monte_carlo_nees(&runs, 6, 0.95).unwrap();
        assert_eq!((ok.runs, ok.steps), (10, 3000));
        assert!((ok.inside - 0.95).abs() < 0.02, "{ok:?}");
        assert!((ok.mean - 6.0).abs() < 0.05, "{ok:?}");
        // A covariance 35 % too small or too large moves a quarter or more of the steps out of
        // the band, on its side (five times the 5 % a consistent filter leaves out).
        let over = monte_carlo_nees(&scaled(1.35), 6, 0.95).unwrap();
        assert!(over.inside < 0.75 && over.above > 0.25, "{over:?}");
        let cautious = monte_carlo_nees(&scaled(1.0 / 1.35), 6, 0.95).unwrap();
        assert!(
            cautious.inside < 0.75 && cautious.below > 0.25,
            "{cautious:?}"
        );
        // Steps missing from one run are not averaged; one run is no Monte Carlo test.
        let mut gappy = runs.clone();
        gappy[4].retain(|&(t, _)| t > 10.0);
        assert_eq!(monte_carlo_nees(&gappy, 6, 0.95).unwrap().steps, 3000 - 301);
        assert!(monte_carlo_nees(&runs[..1], 6, 0.95).is_none());
    }

    #[test]
    fn association_is_evos_nearest_within_max_diff() {
        let gt = [0.0, 0.01, 0.02, 0.03, 0.04, 0.05, 0.06];
        // 0.005 is a tie between 0.00 and 0.01: numpy's argmin keeps the first (0.00).
        // 0.2 is too far from everything.
        let est = [0.005, 0.0333, 0.0601, 0.2];
        let pairs = associate(&gt, &est, EVO_MAX_DIFF_S);
        assert_eq!(pairs, vec![(0, 0), (3, 1), (6, 2)]);
        // When the estimate is the longer one, the reference is iterated.
        let pairs = associate(&[0.031], &gt, EVO_MAX_DIFF_S);
        assert_eq!(pairs, vec![(0, 3)]);
        // Of equal stamps at or before the estimate's, evo's binary search takes the last one;
        // of equal stamps after it, the first one.
        let gt = [0.0, 0.01, 0.01, 0.02, 0.03, 0.03, 0.04];
        let pairs = associate(&gt, &[0.012, 0.028], EVO_MAX_DIFF_S);
        assert_eq!(pairs, vec![(2, 0), (4, 1)]);
    }
}
