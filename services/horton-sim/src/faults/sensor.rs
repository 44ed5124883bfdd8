//! Scripted thermocouple faults: during `[start_s, end_s)` of the run, one
//! wire's reading is NaN, out of the supervisor's range, or frozen at what
//! it read when the fault began, while the true plant goes on.

use horton_config::SensorFaultKind;
use horton_msgs::SMA_COUNT;

/// One scripted fault.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SensorFault {
    pub wire: usize,
    pub start_s: f64,
    pub end_s: f64,
    pub kind: SensorFaultKind,
}

impl SensorFault {
    pub fn active(&self, t_s: f64) -> bool {
        self.start_s <= t_s && t_s < self.end_s
    }
}

/// The reading an `out_of_range` fault sends: 80 C below the supervisor's
/// lowest valid reading when the protocol's +-327.67 C can carry it (a
/// thermocouple amplifier's open-circuit reading looks like that), else 80 C
/// above the highest, else 1000 C (sent saturated, which the host treats as
/// out of range by the protocol's rule).
pub fn out_of_range_value_c(temp_min_c: f64, temp_max_c: f64) -> f64 {
    const FIXED_LIMIT_C: f64 = 327.0;
    let below = temp_min_c - 80.0;
    let above = temp_max_c + 80.0;
    if below > -FIXED_LIMIT_C {
        below
    } else if above < FIXED_LIMIT_C {
        above
    } else {
        1000.0
    }
}

#[derive(Debug, Clone)]
pub struct SensorFaults {
    faults: Vec<SensorFault>,
    /// The frozen reading of each fault, taken when it became active.
    frozen: Vec<Option<f64>>,
    out_of_range_c: f64,
}

impl SensorFaults {
    pub fn new(faults: Vec<SensorFault>, out_of_range_c: f64) -> Self {
        let frozen = vec![None; faults.len()];
        Self {
            faults,
            frozen,
            out_of_range_c,
        }
    }

    pub fn out_of_range_c(&self) -> f64 {
        self.out_of_range_c
    }

    /// Overwrites the readings `temps_c` (measured at run time `t_s`) with
    /// the faults active then; a later fault in the list wins on one wire.
    pub fn apply(&mut self, t_s: f64, temps_c: &mut [f64; SMA_COUNT]) {
        for (f, frozen) in self.faults.iter().zip(self.frozen.iter_mut()) {
            if !f.active(t_s) {
                *frozen = None;
                continue;
            }
            let reading = &mut temps_c[f.wire];
            *reading = match f.kind {
                SensorFaultKind::Nan => f64::NAN,
                SensorFaultKind::OutOfRange => self.out_of_range_c,
                SensorFaultKind::Frozen => *frozen.get_or_insert(*reading),
            };
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fault(wire: usize, start_s: f64, end_s: f64, kind: SensorFaultKind) -> SensorFault {
        SensorFault {
            wire,
            start_s,
            end_s,
            kind,
        }
    }

    #[test]
    fn out_of_range_is_outside_the_range_and_representable() {
        assert_eq!(out_of_range_value_c(-20.0, 400.0), -100.0);
        assert_eq!(out_of_range_value_c(-300.0, 200.0), 280.0);
        assert_eq!(out_of_range_value_c(-300.0, 300.0), 1000.0);
    }

    #[test]
    fn each_kind_on_its_wire_and_interval_only() {
        let mut s = SensorFaults::new(
            vec![
                fault(1, 1.0, 2.0, SensorFaultKind::Nan),
                fault(2, 1.0, 2.0, SensorFaultKind::OutOfRange),
                fault(3, 1.0, 2.0, SensorFaultKind::Frozen),
            ],
            -100.0,
        );
        let at = |s: &mut SensorFaults, t: f64, v: f64| {
            let mut temps = [v; SMA_COUNT];
            s.apply(t, &mut temps);
            temps
        };
        assert_eq!(at(&mut s, 0.999, 30.0), [30.0; SMA_COUNT]);
        let t = at(&mut s, 1.0, 40.0);
        assert!(t[1].is_nan());
        assert_eq!((t[0], t[2], t[3], t[4]), (40.0, -100.0, 40.0, 40.0));
        // Frozen: the plant heats, the reading stays.
        let t = at(&mut s, 1.5, 70.0);
        assert_eq!((t[3], t[4]), (40.0, 70.0));
        assert_eq!(at(&mut s, 2.0, 80.0), [80.0; SMA_COUNT]);
        // A second activation freezes afresh.
        let t = at(&mut s, 1.2, 55.0);
        assert_eq!(t[3], 55.0);
    }
}
