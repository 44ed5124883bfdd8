//! The launcher's once-a-second status line and the run's summary, from what
//! it sees on the bus: sensor samples, safe commands and the driver's stats.

use horton_msgs::{
    DriverStats, SMA_COUNT, SMA_NAMES, SafeCommand, SensorSample, SupervisorState, fault_names,
};
use std::time::Duration;

/// Counts sequence gaps of one publisher, accepting a restart (seq back to 0).
#[derive(Debug, Default, Clone, Copy)]
pub struct GapCounter {
    last: Option<u64>,
    pub gaps: u64,
    pub restarts: u64,
}

impl GapCounter {
    pub fn observe(&mut self, seq: u64) {
        match self.last {
            Some(last) if seq > last + 1 => self.gaps += seq - last - 1,
            Some(last) if seq <= last => self.restarts += 1,
            _ => {}
        }
        self.last = Some(seq);
    }
}

#[derive(Debug, Default)]
pub struct Window {
    pub sensor_samples: u64,
    pub limited: u32,
    pub faults: u32,
    pub max_temp_c: f32,
    /// The largest |reading - prediction| of the supervisor's envelope, and its wire.
    pub worst_residual: Option<(usize, f32)>,
}

#[derive(Debug, Default)]
pub struct Status {
    pub window: Window,
    pub sensor_gaps: GapCounter,
    pub safe_cmd_gaps: GapCounter,
    pub driver: Option<DriverStats>,
    pub total_sensor_samples: u64,
    pub total_safe_cmds: u64,
    pub limited_ever: u32,
    pub worst_p99_ns: u64,
    pub worst_max_ns: u64,
    /// Lockstep: the clock stands still while the stack computes, so the
    /// driver's latencies read zero and are not shown as if measured.
    pub on_virtual_clock: bool,
}

fn ms(ns: u64) -> String {
    format!("{:.2}", ns as f64 / 1e6)
}

pub fn wire_list(bits: u32) -> String {
    let names: Vec<&str> = (0..SMA_COUNT)
        .filter(|i| bits & (1 << i) != 0)
        .map(|i| SMA_NAMES[i])
        .collect();
    if names.is_empty() {
        "-".to_string()
    } else {
        names.join(",")
    }
}

impl Status {
    pub fn on_sensor(&mut self, s: &SensorSample) {
        self.window.sensor_samples += 1;
        self.total_sensor_samples += 1;
        // mcu_seq is the robot's own frame counter: a gap is a frame lost on the link.
        self.sensor_gaps.observe(u64::from(s.mcu_seq));
        for t in s.temperature_c {
            if t.is_finite() && t > self.window.max_temp_c {
                self.window.max_temp_c = t;
            }
        }
    }

    pub fn on_safe_cmd(&mut self, c: &SafeCommand) {
        self.total_safe_cmds += 1;
        self.safe_cmd_gaps.observe(c.seq);
        self.window.limited |= c.limited;
        self.limited_ever |= c.limited;
        self.window.faults |= c.faults;
    }

    pub fn on_supervisor_state(&mut self, v: &SupervisorState) {
        for (i, r) in v.residual_c.iter().enumerate() {
            let worse = match self.window.worst_residual {
                Some((_, w)) => r.abs() > w.abs(),
                None => r.is_finite(),
            };
            if r.is_finite() && worse {
                self.window.worst_residual = Some((i, *r));
            }
        }
    }

    pub fn on_driver_stats(&mut self, d: &DriverStats) {
        self.worst_p99_ns = self.worst_p99_ns.max(d.latency_p99_ns);
        self.worst_max_ns = self.worst_max_ns.max(d.latency_max_ns);
        self.driver = Some(*d);
    }

    /// One compact line for the window that just ended; resets the window.
    pub fn line(&mut self, elapsed_s: f64, window: Duration, services: &str) -> String {
        let w = std::mem::take(&mut self.window);
        let rate = w.sensor_samples as f64 / window.as_secs_f64().max(1e-9);
        let latency = match &self.driver {
            Some(d) if d.window_cycles > 0 && self.on_virtual_clock => {
                format!("lat - (virtual clock) | missed {} so far", d.missed_total)
            }
            Some(d) if d.window_cycles > 0 => format!(
                "lat p50 {} p99 {} p99.9 {} max {} ms | missed {} so far",
                ms(d.latency_p50_ns),
                ms(d.latency_p99_ns),
                ms(d.latency_p999_ns),
                ms(d.latency_max_ns),
                d.missed_total
            ),
            Some(d) if d.link_up == 0 => "link down".to_string(),
            _ => "lat -".to_string(),
        };
        let faults = if w.faults == 0 {
            String::new()
        } else {
            format!(" | faults {}", fault_names(w.faults).join(","))
        };
        let residual = match w.worst_residual {
            Some((i, r)) => format!("{} {r:+.2} C", SMA_NAMES[i]),
            None => "-".to_string(),
        };
        format!(
            "[{elapsed_s:6.1}s] loop {rate:5.1} Hz | {latency} | limited {} | hottest {:.1} C | residual {residual} | gaps sensor {} cmd {}{faults} | up {services}",
            wire_list(w.limited),
            w.max_temp_c,
            self.sensor_gaps.gaps,
            self.safe_cmd_gaps.gaps,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gap_counter_counts_gaps_and_accepts_restarts() {
        let mut g = GapCounter::default();
        for s in [0, 1, 2, 5, 6, 0, 1, 3] {
            g.observe(s);
        }
        assert_eq!(g.gaps, 2 + 1);
        assert_eq!(g.restarts, 1);
    }

    #[test]
    fn the_worst_residual_is_named_with_its_wire() {
        let mut st = Status::default();
        let mut v = SupervisorState::empty();
        v.residual_c[2] = 0.4;
        v.residual_c[7] = -1.25;
        st.on_supervisor_state(&v);
        v.residual_c = [0.1; SMA_COUNT];
        st.on_supervisor_state(&v);
        let line = st.line(1.0, Duration::from_secs(1), "all");
        assert!(line.contains("residual S1- -1.25 C"), "{line}");
        // The window was reset.
        let line = st.line(2.0, Duration::from_secs(1), "all");
        assert!(line.contains("residual -"), "{line}");
    }

    #[test]
    fn on_the_virtual_clock_the_rate_is_over_the_window_and_no_latency_is_shown() {
        let mut st = Status {
            on_virtual_clock: true,
            ..Status::default()
        };
        st.on_driver_stats(&DriverStats {
            window_cycles: 150,
            ..DriverStats::default()
        });
        for _ in 0..150 {
            st.on_sensor(&SensorSample::invalid());
        }
        let line = st.line(2.5, Duration::from_millis(1500), "all");
        assert!(line.contains("loop 100.0 Hz"), "{line}");
        assert!(
            line.contains("lat - (virtual clock) | missed 0 so far"),
            "{line}"
        );
        st.on_virtual_clock = false;
        let line = st.line(3.5, Duration::from_secs(1), "all");
        assert!(line.contains("lat p50 0.00"), "{line}");
    }

    #[test]
    fn wire_list_names_wires() {
        assert_eq!(wire_list(0), "-");
        assert_eq!(wire_list(1 << 4 | 1 << 7), "L3+,S1-");
    }
}
