//! Setpoint trajectories: piecewise-linear waypoints in time.

use horton_msgs::LIMB_COUNT;

/// One waypoint: at `time_s`, every limb's setpoint is `angle_deg`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Waypoint {
    pub time_s: f64,
    pub angle_deg: [f64; LIMB_COUNT],
}

/// Waypoints with strictly increasing times; before the first and after the
/// last the trajectory holds (or, with `repeat`, starts again).
#[derive(Debug, Clone, PartialEq)]
pub struct Trajectory {
    waypoints: Vec<Waypoint>,
    repeat: bool,
}

impl Trajectory {
    /// Refuses an empty list or times that do not increase strictly.
    pub fn new(waypoints: Vec<Waypoint>, repeat: bool) -> Result<Self, String> {
        if waypoints.is_empty() {
            return Err("a trajectory needs at least one waypoint".into());
        }
        for (k, pair) in waypoints.windows(2).enumerate() {
            if pair[1].time_s <= pair[0].time_s || pair[1].time_s.is_nan() {
                return Err(format!(
                    "waypoint {} time {} s is not after waypoint {k}'s {} s",
                    k + 1,
                    pair[1].time_s,
                    pair[0].time_s
                ));
            }
        }
        if waypoints
            .iter()
            .any(|w| !w.time_s.is_finite() || w.angle_deg.iter().any(|a| !a.is_finite()))
        {
            return Err("waypoint times and angles must be finite".into());
        }
        Ok(Self { waypoints, repeat })
    }

    /// Duration from the first to the last waypoint.
    pub fn span_s(&self) -> f64 {
        self.waypoints.last().unwrap().time_s - self.waypoints[0].time_s
    }

    /// The setpoint at time `t_s` (seconds since the trajectory started).
    pub fn at(&self, t_s: f64) -> [f64; LIMB_COUNT] {
        let first = &self.waypoints[0];
        let last = self.waypoints.last().unwrap();
        let mut t = t_s;
        if self.repeat && self.span_s() > 0.0 && t > last.time_s {
            t = first.time_s + (t - first.time_s).rem_euclid(self.span_s());
        }
        if t <= first.time_s {
            return first.angle_deg;
        }
        if t >= last.time_s {
            return last.angle_deg;
        }
        let k = self.waypoints.partition_point(|w| w.time_s <= t);
        let (a, b) = (&self.waypoints[k - 1], &self.waypoints[k]);
        let f = (t - a.time_s) / (b.time_s - a.time_s);
        std::array::from_fn(|j| a.angle_deg[j] + f * (b.angle_deg[j] - a.angle_deg[j]))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn wp(time_s: f64, a: f64) -> Waypoint {
        Waypoint {
            time_s,
            angle_deg: [a, -a, 2.0 * a, 0.0, a],
        }
    }

    #[test]
    fn interpolates_linearly_and_holds_at_the_ends() {
        let t = Trajectory::new(vec![wp(0.0, 0.0), wp(10.0, 10.0), wp(20.0, 0.0)], false).unwrap();
        assert_eq!(t.at(-1.0)[0], 0.0);
        assert!((t.at(2.5)[0] - 2.5).abs() < 1e-12);
        assert!((t.at(2.5)[1] + 2.5).abs() < 1e-12);
        assert!((t.at(15.0)[2] - 10.0).abs() < 1e-12);
        assert_eq!(t.at(10.0)[0], 10.0);
        assert_eq!(t.at(99.0)[0], 0.0);
    }

    #[test]
    fn repeats_when_asked() {
        let t = Trajectory::new(vec![wp(0.0, 0.0), wp(10.0, 10.0)], true).unwrap();
        assert!((t.at(12.5)[0] - 2.5).abs() < 1e-9);
    }

    #[test]
    fn refuses_bad_waypoints() {
        assert!(Trajectory::new(vec![], false).is_err());
        assert!(Trajectory::new(vec![wp(0.0, 0.0), wp(0.0, 1.0)], false).is_err());
        assert!(Trajectory::new(vec![wp(0.0, f64::NAN)], false).is_err());
    }
}
