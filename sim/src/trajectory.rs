//! The three planar trajectories of Figure 9 as smooth, time-parameterized paths with bounded
//! speed, acceleration and yaw rate.
//!
//! A path is a closed loop of corners `c_0 … c_{n−1}` in plan view at one altitude (explicit
//! `[flight] waypoints` for every phase, else the phase's `[flight] phase_waypoints`, else the
//! bounding box of the phase's first active ROI shrunk by `margin_m`, counter-clockwise from its
//! south-west corner). Roll and pitch are 0.
//!
//! ```text
//! timeline     hover(hover_s) · [turn · leg] per corner · turn back to the start yaw · hover(hover_s)
//! leg i        c_i → c_{i+1}, a trapezoidal speed profile: accelerate at accel_mps2 up to
//!              speed_mps (or a triangle when the leg is short), cruise, decelerate to a full
//!              stop at the corner
//! turn         in place, a trapezoidal yaw-rate profile up to yaw_rate_dps with the yaw
//!              acceleration yaw_rate / YAW_RAMP_S; by the shortest signed angle
//! yaw on leg i CWK  ψ_i = heading_i − 90° (counter-clockwise loop) or + 90° (clockwise):
//!                   the camera (vehicle +x) looks out of the loop, at the wall being passed
//!              LSA  ψ_i = heading_i: the camera looks along the direction of travel
//!              SPN  no turns at the corners; from the end of the first hover to the last
//!                   corner the vehicle yaws counter-clockwise with a trapezoidal rate profile
//!                   up to spin_rate_dps (acceleration spin_rate / YAW_RAMP_S)
//! start, end   the same pose: the first corner at the yaw of the first leg (the known start
//!              pose, for which the paper used an extra tag)
//! ```
//!
//! So the speed never exceeds `speed_mps`, the acceleration `accel_mps2`, and the yaw rate
//! `yaw_rate_dps` (SPN: `max(yaw_rate_dps, spin_rate_dps)`); position is C¹ (piecewise
//! quadratic), yaw is C¹. Ground truth is sampled from the path at `ground_truth_rate_hz`.

use planner::geometry::{signed_area2, Aabb2};
use planner::math::{world_from_vehicle_planar, Iso3, Pt2, Pt3, Real};
use planner::scenario::{FlightParams, Scenario};

use crate::flight::{GroundTruth, Trajectory};

/// Time to reach the full yaw rate from rest (turns and spin), seconds: the yaw acceleration
/// limit is `rate / YAW_RAMP_S`. `[flight]` has no yaw acceleration parameter; this is it.
pub const YAW_RAMP_S: Real = 0.5;

/// Legs shorter than this are skipped (repeated waypoints), metres.
const MIN_LEG_M: Real = 1e-9;

/// A path that cannot be built from `[flight]`, and what to change.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TrajectoryError {
    /// No waypoints and no active ROI to derive the loop from.
    #[error("phase `{phase}` has no active ROI to derive the loop from: give [flight] waypoints = [[x, y], ...]")]
    NoLoop {
        /// Phase name.
        phase: String,
    },
    /// The margin leaves no loop inside the ROI's bounding box.
    #[error(
        "ROI `{roi}` is {width_m:.2} m × {height_m:.2} m: a [flight] margin_m of {margin_m} m leaves no loop inside it; lower margin_m below {max_margin_m:.2} m or give [flight] waypoints"
    )]
    MarginTooLarge {
        /// ROI id.
        roi: String,
        /// Width of its bounding box, metres.
        width_m: Real,
        /// Height of its bounding box, metres.
        height_m: Real,
        /// The margin given, metres.
        margin_m: Real,
        /// Half the smaller side: margins must stay below it.
        max_margin_m: Real,
    },
    /// Fewer than two distinct waypoints.
    #[error("{list} has {count} distinct point(s): a loop needs at least two")]
    TooFewWaypoints {
        /// Which list: `[flight] waypoints` or `[flight] phase_waypoints.<phase>`.
        list: String,
        /// Distinct points given.
        count: usize,
    },
}

/// A trapezoidal profile of a scalar (distance along a leg, or a yaw angle): ramp up at a
/// constant rate of change, cruise at `peak_rate`, ramp down to rest.
///
/// ```text
/// s(τ) = ½ a τ²                          0 ≤ τ < r            (a = peak_rate / r)
///      = ½ a r² + peak_rate (τ − r)       r ≤ τ < r + c
///      = distance − ½ a (T − τ)²          r + c ≤ τ < T        (T = 2r + c)
///      = distance                         τ ≥ T
/// ```
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Trapezoid {
    /// Total change (metres or radians), ≥ 0.
    pub distance: Real,
    /// Highest rate reached (m/s or rad/s).
    pub peak_rate: Real,
    /// Duration of each ramp, seconds.
    pub ramp_s: Real,
    /// Duration of the cruise, seconds.
    pub cruise_s: Real,
}

impl Trapezoid {
    /// The fastest profile covering `distance ≥ 0` with rate ≤ `max_rate` and rate of change
    /// ≤ `max_accel` (a triangle when the distance is too short to reach `max_rate`).
    pub fn for_distance(distance: Real, max_rate: Real, max_accel: Real) -> Trapezoid {
        let full_ramps = max_rate * max_rate / max_accel;
        if distance >= full_ramps {
            Trapezoid {
                distance,
                peak_rate: max_rate,
                ramp_s: max_rate / max_accel,
                cruise_s: (distance - full_ramps) / max_rate,
            }
        } else {
            let peak_rate = (distance * max_accel).sqrt();
            Trapezoid {
                distance,
                peak_rate,
                ramp_s: peak_rate / max_accel,
                cruise_s: 0.0,
            }
        }
    }

    /// The profile lasting `duration_s` that goes as far as the limits allow.
    pub fn for_duration(duration_s: Real, max_rate: Real, max_accel: Real) -> Trapezoid {
        let full_ramp_s = max_rate / max_accel;
        if duration_s >= 2.0 * full_ramp_s {
            let cruise_s = duration_s - 2.0 * full_ramp_s;
            Trapezoid {
                distance: max_rate * (full_ramp_s + cruise_s),
                peak_rate: max_rate,
                ramp_s: full_ramp_s,
                cruise_s,
            }
        } else {
            let ramp_s = 0.5 * duration_s.max(0.0);
            let peak_rate = max_accel * ramp_s;
            Trapezoid {
                distance: peak_rate * ramp_s,
                peak_rate,
                ramp_s,
                cruise_s: 0.0,
            }
        }
    }

    /// Total duration, seconds.
    pub fn duration_s(&self) -> Real {
        2.0 * self.ramp_s + self.cruise_s
    }

    /// The change reached `tau_s` after the start (clamped to `[0, distance]`).
    pub fn at(&self, tau_s: Real) -> Real {
        if self.ramp_s <= 0.0 || tau_s <= 0.0 {
            return if tau_s <= 0.0 { 0.0 } else { self.distance };
        }
        let a = self.peak_rate / self.ramp_s;
        let total = self.duration_s();
        if tau_s < self.ramp_s {
            0.5 * a * tau_s * tau_s
        } else if tau_s < self.ramp_s + self.cruise_s {
            0.5 * a * self.ramp_s * self.ramp_s + self.peak_rate * (tau_s - self.ramp_s)
        } else if tau_s < total {
            let rest = total - tau_s;
            self.distance - 0.5 * a * rest * rest
        } else {
            self.distance
        }
    }
}

/// One piece of the translation track, starting at `t0_s`.
#[derive(Clone, Debug, PartialEq)]
enum Translation {
    /// Stay at a point.
    Hold(Pt2),
    /// Move along a straight leg with a trapezoidal profile (then stay at `to`).
    Leg {
        from: Pt2,
        to: Pt2,
        profile: Trapezoid,
    },
}

/// One piece of the yaw track, starting at `t0_s`.
#[derive(Clone, Debug, PartialEq)]
enum Yaw {
    /// Keep a yaw.
    Hold(Real),
    /// Sweep from `from_rad` by `sign · profile` (then keep the end yaw).
    Sweep {
        from_rad: Real,
        sign: Real,
        profile: Trapezoid,
    },
}

/// A time-parameterized planar path at a fixed altitude: `world_from_vehicle(t)`.
#[derive(Clone, Debug, PartialEq)]
pub struct Path {
    /// Which of the three trajectories.
    pub trajectory: Trajectory,
    /// Flight altitude (vehicle origin), metres.
    pub altitude_m: Real,
    /// The loop corners, in flight order (the first is the start).
    pub corners: Vec<Pt2>,
    /// Total duration, seconds.
    pub duration_s: Real,
    translation: Vec<(Real, Translation)>,
    yaw: Vec<(Real, Yaw)>,
}

/// The limits a path is built with (from `[flight]`, SI units inside).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PathLimits {
    /// Cruise speed, m/s.
    pub speed_mps: Real,
    /// Acceleration limit, m/s².
    pub accel_mps2: Real,
    /// Yaw rate limit of turns in place, rad/s.
    pub yaw_rate_radps: Real,
    /// SPN's yaw rate, rad/s.
    pub spin_rate_radps: Real,
    /// Hover at the start and at the end, seconds.
    pub hover_s: Real,
}

impl PathLimits {
    /// From `[flight]`, whose numbers [`Scenario::load`] has checked.
    pub fn from_flight(f: &FlightParams) -> PathLimits {
        PathLimits {
            speed_mps: f.speed_mps,
            accel_mps2: f.accel_mps2,
            yaw_rate_radps: f.yaw_rate_dps.to_radians(),
            spin_rate_radps: f.spin_rate_dps.to_radians(),
            hover_s: f.hover_s,
        }
    }

    /// The highest yaw rate a path of `trajectory` reaches, rad/s.
    pub fn max_yaw_rate_radps(&self, trajectory: Trajectory) -> Real {
        match trajectory {
            Trajectory::Spn => self.yaw_rate_radps.max(self.spin_rate_radps),
            Trajectory::Cwk | Trajectory::Lsa => self.yaw_rate_radps,
        }
    }
}

/// `a` wrapped into `(−π, π]`.
pub fn wrap_angle(a: Real) -> Real {
    let two_pi = std::f64::consts::TAU;
    let mut w = a.rem_euclid(two_pi);
    if w > std::f64::consts::PI {
        w -= two_pi;
    }
    w
}

/// The flight altitude of `[flight]`: `altitude_m`, or the first planning altitude.
pub fn flight_altitude_m(scenario: &Scenario) -> Real {
    scenario
        .flight
        .altitude_m
        .unwrap_or(scenario.planning.altitudes_m[0])
}

/// The loop corners of `[flight]` in phase `phase`: the explicit waypoints (`waypoints` for
/// every phase, else the phase's `phase_waypoints`; a repeated closing point dropped), or the
/// bounding box of the first active ROI shrunk by `margin_m`, counter-clockwise from its
/// south-west corner.
pub fn loop_corners(scenario: &Scenario, phase: usize) -> Result<Vec<Pt2>, TrajectoryError> {
    let f = &scenario.flight;
    let phase_name = &scenario.phases[phase].name;
    let explicit = match (&f.waypoints, f.phase_waypoints.get(phase_name)) {
        (Some(w), _) => Some((w, "[flight] waypoints".to_string())),
        (None, Some(w)) => Some((w, format!("[flight] phase_waypoints.{phase_name}"))),
        (None, None) => None,
    };
    if let Some((w, list)) = explicit {
        let mut pts: Vec<Pt2> = Vec::new();
        for p in w {
            let q = Pt2::new(p[0], p[1]);
            if pts.last().is_none_or(|l| (l - q).norm() > MIN_LEG_M) {
                pts.push(q);
            }
        }
        if pts.len() > 2 && (pts[0] - pts[pts.len() - 1]).norm() <= MIN_LEG_M {
            pts.pop();
        }
        if pts.len() < 2 {
            return Err(TrajectoryError::TooFewWaypoints {
                list,
                count: pts.len(),
            });
        }
        return Ok(pts);
    }
    let Some(roi) = scenario.active_rois(phase).next() else {
        return Err(TrajectoryError::NoLoop {
            phase: scenario.phases[phase].name.clone(),
        });
    };
    let m = f.margin_m;
    let b = Aabb2::of(roi.polygon.iter().copied());
    let (w, h) = (b.max.x - b.min.x, b.max.y - b.min.y);
    if 2.0 * m >= w.min(h) {
        return Err(TrajectoryError::MarginTooLarge {
            roi: roi.id.clone(),
            width_m: w,
            height_m: h,
            margin_m: m,
            max_margin_m: 0.5 * w.min(h),
        });
    }
    let (x0, y0, x1, y1) = (b.min.x + m, b.min.y + m, b.max.x - m, b.max.y - m);
    Ok(vec![
        Pt2::new(x0, y0),
        Pt2::new(x1, y0),
        Pt2::new(x1, y1),
        Pt2::new(x0, y1),
    ])
}

impl Path {
    /// The path of `trajectory` in phase `phase` from the scenario's `[flight]` section.
    pub fn from_scenario(
        scenario: &Scenario,
        phase: usize,
        trajectory: Trajectory,
    ) -> Result<Path, TrajectoryError> {
        let corners = loop_corners(scenario, phase)?;
        let limits = PathLimits::from_flight(&scenario.flight);
        Ok(Path::around_loop(
            trajectory,
            &corners,
            flight_altitude_m(scenario),
            &limits,
        ))
    }

    /// The path of `trajectory` around the closed loop `corners` (the loop returns to the
    /// first) at `altitude_m`.
    ///
    /// # Panics
    ///
    /// If `corners` has fewer than two distinct points ([`loop_corners`] never returns such).
    pub fn around_loop(
        trajectory: Trajectory,
        corners: &[Pt2],
        altitude_m: Real,
        limits: &PathLimits,
    ) -> Path {
        let n = corners.len();
        let legs: Vec<(Pt2, Pt2)> = (0..n)
            .map(|i| (corners[i], corners[(i + 1) % n]))
            .filter(|(a, b)| (b - a).norm() > MIN_LEG_M)
            .collect();
        assert!(legs.len() >= 2, "a loop needs two distinct corners");
        // Outward is to the right of travel on a counter-clockwise loop, to the left on a
        // clockwise one (a two-point loop has no inside: right).
        let ccw = signed_area2(corners) >= 0.0;
        let camera_offset_rad = match trajectory {
            Trajectory::Cwk if ccw => -std::f64::consts::FRAC_PI_2,
            Trajectory::Cwk => std::f64::consts::FRAC_PI_2,
            Trajectory::Lsa | Trajectory::Spn => 0.0,
        };
        let heading = |(a, b): &(Pt2, Pt2)| (b.y - a.y).atan2(b.x - a.x);
        let yaw0 = wrap_angle(heading(&legs[0]) + camera_offset_rad);

        let yaw_accel = limits.yaw_rate_radps / YAW_RAMP_S;
        let mut translation = vec![(0.0, Translation::Hold(legs[0].0))];
        let mut yaw = vec![(0.0, Yaw::Hold(yaw0))];
        let mut t = limits.hover_s;
        let mut current_yaw = yaw0;
        let turn_to =
            |target: Real, t: &mut Real, current: &mut Real, yaw: &mut Vec<(Real, Yaw)>| {
                let delta = wrap_angle(target - *current);
                if delta.abs() <= 1e-12 {
                    return;
                }
                let profile =
                    Trapezoid::for_distance(delta.abs(), limits.yaw_rate_radps, yaw_accel);
                yaw.push((
                    *t,
                    Yaw::Sweep {
                        from_rad: *current,
                        sign: delta.signum(),
                        profile,
                    },
                ));
                *t += profile.duration_s();
                *current += delta;
                yaw.push((*t, Yaw::Hold(*current)));
            };
        let leg_profile = |leg: &(Pt2, Pt2)| {
            Trapezoid::for_distance((leg.1 - leg.0).norm(), limits.speed_mps, limits.accel_mps2)
        };
        match trajectory {
            Trajectory::Cwk | Trajectory::Lsa => {
                for leg in &legs {
                    turn_to(
                        heading(leg) + camera_offset_rad,
                        &mut t,
                        &mut current_yaw,
                        &mut yaw,
                    );
                    let profile = leg_profile(leg);
                    translation.push((
                        t,
                        Translation::Leg {
                            from: leg.0,
                            to: leg.1,
                            profile,
                        },
                    ));
                    t += profile.duration_s();
                }
            }
            Trajectory::Spn => {
                let t_start = t;
                for leg in &legs {
                    let profile = leg_profile(leg);
                    translation.push((
                        t,
                        Translation::Leg {
                            from: leg.0,
                            to: leg.1,
                            profile,
                        },
                    ));
                    t += profile.duration_s();
                }
                let spin = Trapezoid::for_duration(
                    t - t_start,
                    limits.spin_rate_radps,
                    limits.spin_rate_radps / YAW_RAMP_S,
                );
                yaw.push((
                    t_start,
                    Yaw::Sweep {
                        from_rad: yaw0,
                        sign: 1.0,
                        profile: spin,
                    },
                ));
                current_yaw = yaw0 + spin.distance;
                yaw.push((t, Yaw::Hold(current_yaw)));
            }
        }
        turn_to(yaw0, &mut t, &mut current_yaw, &mut yaw);
        t += limits.hover_s;
        Path {
            trajectory,
            altitude_m,
            corners: corners.to_vec(),
            duration_s: t,
            translation,
            yaw,
        }
    }

    /// Position in plan view and yaw at `t_s` (clamped to the path's time span).
    pub fn planar_at(&self, t_s: Real) -> (Pt2, Real) {
        fn piece<T>(track: &[(Real, T)], t: Real) -> &(Real, T) {
            let i = track.partition_point(|(t0, _)| *t0 <= t);
            &track[i.saturating_sub(1)]
        }
        let t = t_s.clamp(0.0, self.duration_s);
        let p = match piece(&self.translation, t) {
            (_, Translation::Hold(p)) => *p,
            (t0, Translation::Leg { from, to, profile }) => {
                let d = to - from;
                from + d * (profile.at(t - t0) / profile.distance)
            }
        };
        let yaw_rad = match piece(&self.yaw, t) {
            (_, Yaw::Hold(y)) => *y,
            (
                t0,
                Yaw::Sweep {
                    from_rad,
                    sign,
                    profile,
                },
            ) => from_rad + sign * profile.at(t - t0),
        };
        (p, yaw_rad)
    }

    /// The true pose at `t_s`, `world_from_vehicle` (roll = pitch = 0).
    pub fn world_from_vehicle_at(&self, t_s: Real) -> Iso3 {
        let (p, yaw_rad) = self.planar_at(t_s);
        world_from_vehicle_planar(&Pt3::new(p.x, p.y, self.altitude_m), yaw_rad)
    }

    /// The known start pose (= the end pose).
    pub fn start_pose(&self) -> Iso3 {
        self.world_from_vehicle_at(0.0)
    }

    /// Ground truth at `rate_hz`: `t_j = j / rate_hz` for `j = 0 … ⌊duration · rate⌋`.
    pub fn ground_truth(&self, rate_hz: Real) -> Vec<GroundTruth> {
        let n = (self.duration_s * rate_hz + 1e-9).floor() as usize;
        (0..=n)
            .map(|j| {
                let t_s = j as Real / rate_hz;
                GroundTruth {
                    t_s,
                    world_from_vehicle: self.world_from_vehicle_at(t_s),
                }
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn trapezoid_reaches_its_distance_with_bounded_rate() {
        for (d, v, a) in [
            (3.0, 0.5, 0.5),
            (0.1, 0.5, 0.5),
            (0.0, 1.0, 1.0),
            (std::f64::consts::FRAC_PI_2, 0.78, 1.57),
        ] {
            let p = Trapezoid::for_distance(d, v, a);
            assert!((p.at(p.duration_s()) - d).abs() < 1e-12);
            assert!(p.peak_rate <= v + 1e-12);
            let n = 1000;
            let dt = p.duration_s().max(1e-9) / n as Real;
            for k in 0..n {
                let rate = (p.at((k + 1) as Real * dt) - p.at(k as Real * dt)) / dt;
                assert!(rate <= v * (1.0 + 1e-9) + 1e-12, "{rate}");
            }
        }
        let spin = Trapezoid::for_duration(10.0, 0.5, 1.0);
        assert!((spin.duration_s() - 10.0).abs() < 1e-12);
        assert!((spin.distance - 0.5 * 9.5).abs() < 1e-12);
    }

    #[test]
    fn wrap_angle_lands_in_half_open_interval() {
        assert!((wrap_angle(3.0 * std::f64::consts::PI) - std::f64::consts::PI).abs() < 1e-12);
        assert!(
            (wrap_angle(-std::f64::consts::FRAC_PI_2) + std::f64::consts::FRAC_PI_2).abs() < 1e-12
        );
        assert!((wrap_angle(2.0 * std::f64::consts::TAU + 0.1) - 0.1).abs() < 1e-12);
    }
}
