//! Scripted thermocouple faults: during `[start_s, end_s)` of the run, one
//! wire's reading is NaN, out of the supervisor's range, frozen at what it
//! read when the fault began (optionally flickering), off its wire (the true
//! ambient plus the sensor's noise), or off by a constant; the true plant
//! goes on.
//!
//! Two kinds change what the thermocouple measures and go through its noise
//! and quantisation ([`SensorFaults::conditions`]): `detached` and `offset`.
//! The others replace the reading afterwards ([`SensorFaults::apply`]), in
//! list order (a later fault wins on one wire).

use horton_msgs::SMA_COUNT;
use horton_plant::ThermocoupleCondition;

/// What a fault does to its wire's reading.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SensorFaultEffect {
    Nan,
    OutOfRange,
    /// Stuck at the reading at the fault's first sample, plus `flicker_c` on
    /// every other sample after it (0: plain stuck).
    Frozen {
        flicker_c: f64,
    },
    /// Off its wire: measures the true ambient.
    Detached,
    /// `offset_c` added to what it measures.
    Offset {
        offset_c: f64,
    },
}

/// One scripted fault.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SensorFault {
    pub wire: usize,
    pub start_s: f64,
    pub end_s: f64,
    pub effect: SensorFaultEffect,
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
    /// Each frozen fault's stuck reading and the samples since it began.
    frozen: Vec<Option<(f64, u64)>>,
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

    /// How each thermocouple sits at run time `t_s`: detached, and the sum
    /// of the active offsets.
    pub fn conditions(&self, t_s: f64) -> [ThermocoupleCondition; SMA_COUNT] {
        let mut c = [ThermocoupleCondition::default(); SMA_COUNT];
        for f in self.faults.iter().filter(|f| f.active(t_s)) {
            match f.effect {
                SensorFaultEffect::Detached => c[f.wire].detached = true,
                SensorFaultEffect::Offset { offset_c } => c[f.wire].offset_c += offset_c,
                _ => {}
            }
        }
        c
    }

    /// Overwrites the readings `temps_c` (measured at run time `t_s`, one
    /// call per sample) with the replacing faults active then.
    pub fn apply(&mut self, t_s: f64, temps_c: &mut [f64; SMA_COUNT]) {
        for (f, frozen) in self.faults.iter().zip(self.frozen.iter_mut()) {
            if !f.active(t_s) {
                *frozen = None;
                continue;
            }
            let reading = &mut temps_c[f.wire];
            *reading = match f.effect {
                SensorFaultEffect::Nan => f64::NAN,
                SensorFaultEffect::OutOfRange => self.out_of_range_c,
                SensorFaultEffect::Frozen { flicker_c } => {
                    let (stuck, n) = frozen.get_or_insert((*reading, 0));
                    let v = if *n % 2 == 1 {
                        *stuck + flicker_c
                    } else {
                        *stuck
                    };
                    *n += 1;
                    v
                }
                SensorFaultEffect::Detached | SensorFaultEffect::Offset { .. } => *reading,
            };
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fault(wire: usize, start_s: f64, end_s: f64, effect: SensorFaultEffect) -> SensorFault {
        SensorFault {
            wire,
            start_s,
            end_s,
            effect,
        }
    }

    #[test]
    fn out_of_range_is_outside_the_range_and_representable() {
        assert_eq!(out_of_range_value_c(-20.0, 400.0), -100.0);
        assert_eq!(out_of_range_value_c(-300.0, 200.0), 280.0);
        assert_eq!(out_of_range_value_c(-300.0, 300.0), 1000.0);
    }

    fn at(s: &mut SensorFaults, t: f64, v: f64) -> [f64; SMA_COUNT] {
        let mut temps = [v; SMA_COUNT];
        s.apply(t, &mut temps);
        temps
    }

    #[test]
    fn each_kind_on_its_wire_and_interval_only() {
        let mut s = SensorFaults::new(
            vec![
                fault(1, 1.0, 2.0, SensorFaultEffect::Nan),
                fault(2, 1.0, 2.0, SensorFaultEffect::OutOfRange),
                fault(3, 1.0, 2.0, SensorFaultEffect::Frozen { flicker_c: 0.0 }),
            ],
            -100.0,
        );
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
        assert_eq!(
            s.conditions(1.5),
            [ThermocoupleCondition::default(); SMA_COUNT]
        );
    }

    #[test]
    fn a_flickering_frozen_reading_toggles_every_sample() {
        let mut s = SensorFaults::new(
            vec![fault(
                4,
                3.0,
                9.0,
                SensorFaultEffect::Frozen { flicker_c: 0.5 },
            )],
            -100.0,
        );
        let got: Vec<f64> = (0..8)
            .map(|k| at(&mut s, 3.0 + k as f64 * 0.01, 50.0 + k as f64)[4])
            .collect();
        assert_eq!(got, [50.0, 50.5, 50.0, 50.5, 50.0, 50.5, 50.0, 50.5]);
        assert_eq!(at(&mut s, 9.0, 77.0)[4], 77.0, "thawed at end_s");
    }

    #[test]
    fn detached_and_offset_are_conditions_of_the_measurement_not_replacements() {
        let s = SensorFaults::new(
            vec![
                fault(0, 1.0, 2.0, SensorFaultEffect::Detached),
                fault(5, 1.0, 2.0, SensorFaultEffect::Offset { offset_c: -1.5 }),
                fault(5, 1.5, 2.0, SensorFaultEffect::Offset { offset_c: 0.5 }),
            ],
            -100.0,
        );
        assert_eq!(
            s.conditions(0.5),
            [ThermocoupleCondition::default(); SMA_COUNT]
        );
        let c = s.conditions(1.0);
        assert!(c[0].detached && !c[5].detached);
        assert_eq!((c[0].offset_c, c[5].offset_c), (0.0, -1.5));
        assert_eq!(s.conditions(1.7)[5].offset_c, -1.0, "offsets add");
        assert_eq!(
            s.conditions(2.0),
            [ThermocoupleCondition::default(); SMA_COUNT]
        );
        let mut s = s;
        assert_eq!(
            at(&mut s, 1.2, 42.0),
            [42.0; SMA_COUNT],
            "apply leaves them alone"
        );
    }
}
