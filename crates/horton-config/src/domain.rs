//! The config as the pure crates' parameter types.

use crate::Config;
use horton_msgs::SMA_COUNT;
use horton_protocol::{command_frame_wire_s, sensor_frame_wire_s};
use horton_safety::{SupervisorLimits, ThermalModel, Uncertainty};

impl Config {
    /// The supervisor's wire models, at their fit step, in wire order.
    pub fn thermal_models(&self) -> [ThermalModel; SMA_COUNT] {
        std::array::from_fn(|i| {
            let s = &self.sma[i];
            ThermalModel {
                a1: s.a1,
                a2: s.a2,
                a3: s.a3,
                dt_s: s.dt_s,
            }
        })
    }

    /// The supervisor's limits: `[supervisor]`, its uncertainty table, and
    /// both frames' time on the wire at `robot.baud`.
    pub fn supervisor_limits(&self) -> SupervisorLimits {
        let s = &self.supervisor;
        let u = &s.uncertainty;
        SupervisorLimits {
            t_max_c: s.t_max_c,
            gamma: s.gamma,
            margin_c: s.margin_c,
            hold_s: s.hold_s,
            sensor_age_max_s: s.sensor_age_max_s,
            temp_min_c: s.temp_min_c,
            temp_max_c: s.temp_max_c,
            frozen_window_s: s.frozen_window_s,
            frozen_threshold_c: s.frozen_threshold_c,
            uncertainty: Uncertainty {
                a2_rel: u.a2_rel,
                tau_rel: u.tau_rel,
                ambient_c: u.ambient_c,
                reading_c: u.reading_c,
                sensor_lag_s: u.sensor_lag_s,
                link_latency_s: u.link_latency_s,
                rest_spread_c: u.rest_spread_c,
            },
            sensor_wire_s: sensor_frame_wire_s(self.robot.baud),
            command_wire_s: command_frame_wire_s(self.robot.baud),
        }
    }

    /// `horton verify`'s report for this config.
    pub fn verify(&self) -> horton_safety::VerifyReport {
        horton_safety::verify(&self.thermal_models(), &self.supervisor_limits())
    }

    /// What the declared uncertainty costs per wire, in closed loop on the
    /// nominal plant (None when the config fails verification).
    pub fn conservatism(&self) -> Option<Vec<horton_safety::WireConservatism>> {
        horton_safety::conservatism(
            &self.thermal_models(),
            &self.supervisor_limits(),
            self.robot.period_s(),
        )
    }
}

impl Config {
    /// PIAW gains per limb, in limb order.
    pub fn piaw_gains(&self) -> [horton_control::PiawGains; horton_msgs::LIMB_COUNT] {
        std::array::from_fn(|j| {
            let l = &self.controller.limb[j];
            horton_control::PiawGains {
                k_p: l.k_p,
                k_i: l.k_i,
                k_a: l.k_a,
            }
        })
    }

    pub fn anti_windup(&self) -> horton_control::AntiWindupSource {
        match self.controller.anti_windup {
            crate::AntiWindupSource::OwnSaturation => {
                horton_control::AntiWindupSource::OwnSaturation
            }
            crate::AntiWindupSource::AppliedDuty => horton_control::AntiWindupSource::AppliedDuty,
        }
    }

    /// The setpoint trajectory (validated at load, so this cannot fail then).
    pub fn trajectory(&self) -> Result<horton_control::Trajectory, String> {
        let waypoints = self
            .trajectory
            .waypoint
            .iter()
            .map(|w| horton_control::Waypoint {
                time_s: w.time_s,
                angle_deg: std::array::from_fn(|j| w.angle_deg[j]),
            })
            .collect();
        horton_control::Trajectory::new(waypoints, self.trajectory.repeat)
    }
}
