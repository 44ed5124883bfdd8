//! The excitation: per wire in turn, a few held duty steps, each cut short at
//! the calibration ceiling, then a cool-down; every other wire at zero.
//!
//! A pure state machine: the caller passes the time and the wire's reading
//! with every sensor sample and sends the duties it returns. The supervisor
//! still gates them; the fit uses what it applied, not what was asked.

use horton_msgs::SMA_COUNT;
use horton_safety::ThermalModel;

/// One held duty of a wire's excitation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Step {
    /// The duty as a multiple of the wire's ceiling duty (the duty whose
    /// equilibrium under the prior model is the ceiling); clamped to [0, 1].
    pub ceiling_fraction: f64,
    /// How long it is held at most.
    pub hold_s: f64,
}

/// What the excitation does with every wire it calibrates.
#[derive(Debug, Clone, PartialEq)]
pub struct ExcitationPlan {
    /// The wires, in the order they are excited.
    pub wires: Vec<usize>,
    /// No step is held once the wire reads this or more (C); below `T_max`.
    pub ceiling_c: f64,
    /// The steps after the rest, in order. A step with a duty ends early
    /// at the ceiling.
    pub steps: Vec<Step>,
    /// The zero-duty rest before the first step, s: the reading it ends on
    /// is the wire's starting temperature.
    pub rest_s: f64,
    /// The cool-down after the last step is done when the wire reads within
    /// this of its starting temperature (C) ...
    pub cooldown_c: f64,
    /// ... or after this long at most (s).
    pub cooldown_max_s: f64,
}

/// The first wire's rest at least: the supervisor's rest check
/// (crates/horton-safety/src/rest.rs: unpowered this long, then its window)
/// and half a second to spare.
const FIRST_REST_MIN_S: f64 = horton_safety::REST_UNPOWERED_S + horton_safety::REST_WINDOW_S + 0.5;

impl ExcitationPlan {
    /// The default excitation: heat quickly towards the ceiling, cool, hold
    /// a lower duty, cool down. Two duty levels and three zero-duty spans
    /// give the fit the heating rate, the time constant and the ambient,
    /// each from curves several seconds long.
    pub fn standard(wires: Vec<usize>, ceiling_c: f64) -> Self {
        Self {
            wires,
            ceiling_c,
            steps: vec![
                Step {
                    ceiling_fraction: 1.5,
                    hold_s: 5.0,
                },
                Step {
                    ceiling_fraction: 0.0,
                    hold_s: 2.5,
                },
                Step {
                    ceiling_fraction: 0.6,
                    hold_s: 3.5,
                },
            ],
            rest_s: 0.5,
            cooldown_c: 4.0,
            cooldown_max_s: 30.0,
        }
    }

    /// Problems with the plan, each naming the value.
    pub fn problems(&self, t_max_c: f64) -> Vec<String> {
        let mut out = Vec::new();
        if self.wires.is_empty() {
            out.push("no wires to calibrate".to_string());
        }
        if !(self.ceiling_c.is_finite() && self.ceiling_c < t_max_c) {
            out.push(format!(
                "ceiling_c = {} must be finite and below t_max_c = {t_max_c}",
                self.ceiling_c
            ));
        }
        for (i, s) in self.steps.iter().enumerate() {
            if !(s.ceiling_fraction.is_finite() && s.ceiling_fraction >= 0.0) {
                out.push(format!("step {i}: ceiling_fraction must be >= 0"));
            }
            if !(s.hold_s.is_finite() && s.hold_s > 0.0) {
                out.push(format!("step {i}: hold_s must be > 0"));
            }
        }
        for (name, v) in [
            ("rest_s", self.rest_s),
            ("cooldown_c", self.cooldown_c),
            ("cooldown_max_s", self.cooldown_max_s),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                out.push(format!("{name} = {v} must be finite and >= 0"));
            }
        }
        out
    }

    /// The longest the excitation can take, s (every step held in full and
    /// every cool-down timing out).
    pub fn longest_s(&self) -> f64 {
        let per_wire =
            self.rest_s + self.steps.iter().map(|s| s.hold_s).sum::<f64>() + self.cooldown_max_s;
        let first_rest_extra = (FIRST_REST_MIN_S - self.rest_s).max(0.0);
        per_wire * self.wires.len() as f64 + first_rest_extra
    }
}

/// The duty whose equilibrium under `model` is `target_c` (0 when the
/// target is at or below the model's ambient; may exceed 1).
pub fn duty_for_equilibrium(model: &ThermalModel, target_c: f64) -> f64 {
    let u = ((1.0 - model.a1) * target_c - model.a3) / model.a2;
    if u.is_finite() { u.max(0.0) } else { 0.0 }
}

/// Where the excitation of one wire is.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Phase {
    /// Not started: the first sample starts it.
    Idle,
    Rest,
    Step(usize),
    CoolDown,
    /// Every wire is done.
    Done,
}

/// What to send for one sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Output {
    /// The requested duty of every wire (zero but the one being excited).
    pub duty: [f64; SMA_COUNT],
    /// The wire being excited, by its index in the plan.
    pub wire_in_plan: Option<usize>,
    pub phase: Phase,
}

/// Something the caller may want to report (a progress line, a warning).
#[derive(Debug, Clone, PartialEq)]
pub enum Event {
    WireStarted {
        wire: usize,
    },
    /// A step ended at the ceiling before its hold time.
    CeilingReached {
        wire: usize,
        step: usize,
        reading_c: f64,
    },
    /// The cool-down gave up waiting for the wire to come back.
    CoolDownTimedOut {
        wire: usize,
        reading_c: f64,
    },
    WireDone {
        wire: usize,
    },
}

/// The excitation state machine.
#[derive(Debug, Clone)]
pub struct Excitation {
    plan: ExcitationPlan,
    /// The duty of each step of each wire (index: position in the plan).
    step_duty: Vec<Vec<f64>>,
    index: usize,
    phase: Phase,
    phase_start_s: f64,
    start_reading_c: f64,
    events: Vec<Event>,
}

impl Excitation {
    /// `prior[w]` is wire w's model as the config has it: the steps' duties
    /// come from it (a prior off by 25 % only shifts where a step heads;
    /// the ceiling still caps it).
    pub fn new(plan: ExcitationPlan, prior: &[ThermalModel; SMA_COUNT]) -> Self {
        let step_duty = plan
            .wires
            .iter()
            .map(|&w| {
                let u_ceiling = duty_for_equilibrium(&prior[w], plan.ceiling_c);
                plan.steps
                    .iter()
                    .map(|s| (s.ceiling_fraction * u_ceiling).clamp(0.0, 1.0))
                    .collect()
            })
            .collect();
        Self {
            plan,
            step_duty,
            index: 0,
            phase: Phase::Idle,
            phase_start_s: 0.0,
            start_reading_c: f64::NAN,
            events: Vec::new(),
        }
    }

    pub fn plan(&self) -> &ExcitationPlan {
        &self.plan
    }

    pub fn phase(&self) -> Phase {
        self.phase
    }

    pub fn is_done(&self) -> bool {
        self.phase == Phase::Done
    }

    /// How many wires are done.
    pub fn wires_done(&self) -> usize {
        if self.is_done() {
            self.plan.wires.len()
        } else {
            self.index
        }
    }

    /// The duties of each step of the wire at `position` in the plan.
    pub fn step_duties(&self, position: usize) -> &[f64] {
        &self.step_duty[position]
    }

    /// The current wire's rest. The first one is at least long enough for
    /// the supervisor's rest check (crates/horton-safety/src/rest.rs: 2 s
    /// unpowered, then a 1-s window), so that a thermocouple that disagrees
    /// with the room is distrusted before anything is fitted to it.
    fn rest_s(&self) -> f64 {
        if self.index == 0 {
            self.plan.rest_s.max(FIRST_REST_MIN_S)
        } else {
            self.plan.rest_s
        }
    }

    /// What happened since the last call.
    pub fn take_events(&mut self) -> Vec<Event> {
        std::mem::take(&mut self.events)
    }

    /// One sample: `now_s` on any clock that does not step back,
    /// `readings_c` every wire's reading (NaN when invalid). Returns the
    /// duties to request until the next sample.
    pub fn on_sample(&mut self, now_s: f64, readings_c: &[f64; SMA_COUNT]) -> Output {
        if self.phase == Phase::Idle {
            if self.plan.wires.is_empty() {
                self.phase = Phase::Done;
            } else {
                self.enter(Phase::Rest, now_s);
                self.events.push(Event::WireStarted {
                    wire: self.plan.wires[0],
                });
            }
        }
        // Advance through every phase that is over by now (several at once
        // only after a long gap between samples).
        loop {
            let Some(&wire) = self.plan.wires.get(self.index) else {
                self.phase = Phase::Done;
                break;
            };
            let reading = readings_c[wire];
            let elapsed = now_s - self.phase_start_s;
            let next = match self.phase {
                Phase::Rest if elapsed >= self.rest_s() => {
                    // Only a valid reading can be the starting temperature.
                    if reading.is_finite() {
                        self.start_reading_c = reading;
                        Some(self.after_step(None))
                    } else {
                        None
                    }
                }
                Phase::Step(i) => {
                    let at_ceiling = self.step_duty[self.index][i] > 0.0
                        && reading.is_finite()
                        && reading >= self.plan.ceiling_c;
                    if at_ceiling {
                        self.events.push(Event::CeilingReached {
                            wire,
                            step: i,
                            reading_c: reading,
                        });
                    }
                    (at_ceiling || elapsed >= self.plan.steps[i].hold_s)
                        .then(|| self.after_step(Some(i)))
                }
                Phase::CoolDown => {
                    let cool = reading.is_finite()
                        && reading <= self.start_reading_c + self.plan.cooldown_c;
                    let timed_out = elapsed >= self.plan.cooldown_max_s;
                    if timed_out && !cool {
                        self.events.push(Event::CoolDownTimedOut {
                            wire,
                            reading_c: reading,
                        });
                    }
                    (cool || timed_out).then_some(Phase::Idle)
                }
                _ => None,
            };
            match next {
                None => break,
                Some(Phase::Idle) => {
                    // This wire is done; the next one starts with its rest.
                    self.events.push(Event::WireDone { wire });
                    self.index += 1;
                    match self.plan.wires.get(self.index) {
                        Some(&w) => {
                            self.enter(Phase::Rest, now_s);
                            self.events.push(Event::WireStarted { wire: w });
                        }
                        None => {
                            self.phase = Phase::Done;
                            break;
                        }
                    }
                }
                Some(p) => self.enter(p, now_s),
            }
        }

        let mut duty = [0.0; SMA_COUNT];
        if let Phase::Step(i) = self.phase {
            let wire = self.plan.wires[self.index];
            let reading = readings_c[wire];
            // Fail safe: an invalid reading, or one at the ceiling, gets zero.
            if reading.is_finite() && reading < self.plan.ceiling_c {
                duty[wire] = self.step_duty[self.index][i];
            }
        }
        Output {
            duty,
            wire_in_plan: (self.phase != Phase::Done).then_some(self.index),
            phase: self.phase,
        }
    }

    fn after_step(&self, step: Option<usize>) -> Phase {
        let next = step.map_or(0, |i| i + 1);
        if next < self.plan.steps.len() {
            Phase::Step(next)
        } else {
            Phase::CoolDown
        }
    }

    fn enter(&mut self, phase: Phase, now_s: f64) {
        self.phase = phase;
        self.phase_start_s = now_s;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn prior() -> [ThermalModel; SMA_COUNT] {
        [ThermalModel::from_physical(3.0, 25.0, 160.0, 0.01); SMA_COUNT]
    }

    /// Drives the machine with a first-order wire of its own (exact, no noise).
    /// (time, duties, wire 0's reading) per sample.
    type Trace = Vec<(f64, [f64; SMA_COUNT], f64)>;

    fn run(plan: ExcitationPlan, truth: ThermalModel) -> (Trace, Vec<Event>) {
        let mut ex = Excitation::new(plan, &prior());
        let mut temps = [25.0; SMA_COUNT];
        let mut out = Vec::new();
        let mut events = Vec::new();
        for k in 0..200_000 {
            let now = k as f64 * 0.01;
            let o = ex.on_sample(now, &temps);
            events.extend(ex.take_events());
            out.push((now, o.duty, temps[0]));
            if ex.is_done() {
                break;
            }
            for (t, u) in temps.iter_mut().zip(o.duty) {
                *t = truth.step(*t, u);
            }
        }
        (out, events)
    }

    #[test]
    fn one_wire_at_a_time_never_above_the_ceiling_and_cooled_down_between() {
        let plan = ExcitationPlan::standard(vec![0, 7], 70.0);
        // A wire that heats 25 % faster and cools 25 % slower than its prior.
        let truth = ThermalModel::from_physical(3.75, 25.0, 25.0 + 135.0 * 1.25 * 1.25, 0.01);
        let (out, events) = run(plan.clone(), truth);
        assert!(matches!(events[0], Event::WireStarted { wire: 0 }));
        assert!(events.contains(&Event::WireDone { wire: 0 }));
        assert!(events.contains(&Event::WireDone { wire: 7 }));
        // Wire 0 reached the ceiling in its first step, which was cut short.
        assert!(
            events.iter().any(|e| matches!(
                e,
                Event::CeilingReached {
                    wire: 0,
                    step: 0,
                    ..
                }
            )),
            "{events:?}"
        );
        for (now, duty, reading) in &out {
            let driven: Vec<usize> = (0..SMA_COUNT).filter(|&w| duty[w] > 0.0).collect();
            assert!(driven.len() <= 1, "at {now}: {driven:?}");
            assert!(driven.iter().all(|&w| w == 0 || w == 7));
            if duty[0] > 0.0 {
                assert!(*reading < 70.0, "at {now}: duty at {reading}");
            }
        }
        // Wire 7 starts only once wire 0 read within cooldown_c of its start.
        let first_7 = out.iter().position(|(_, d, _)| d[7] > 0.0).unwrap();
        let last_0 = out.iter().rposition(|(_, d, _)| d[0] > 0.0).unwrap();
        assert!(first_7 > last_0);
        assert!(out[first_7].2 <= 25.0 + plan.cooldown_c);
        // Bounded: no longer than the plan's longest.
        assert!(out.last().unwrap().0 <= plan.longest_s());
    }

    #[test]
    fn an_invalid_reading_gets_zero_and_the_rest_waits_for_a_valid_one() {
        let mut ex = Excitation::new(ExcitationPlan::standard(vec![3], 70.0), &prior());
        let mut r = [25.0; SMA_COUNT];
        r[3] = f64::NAN;
        // Past the first wire's rest (3.5 s: the supervisor's rest check).
        for k in 0..400 {
            let o = ex.on_sample(k as f64 * 0.01, &r);
            assert_eq!(o.duty, [0.0; SMA_COUNT]);
            assert_eq!(o.phase, Phase::Rest, "no start reading yet");
        }
        r[3] = 25.0;
        let o = ex.on_sample(4.0, &r);
        assert_eq!(o.phase, Phase::Step(0));
        assert!(o.duty[3] > 0.0);
        r[3] = f64::NAN;
        assert_eq!(ex.on_sample(4.01, &r).duty, [0.0; SMA_COUNT]);
    }

    #[test]
    fn the_cool_down_times_out_with_an_event() {
        let mut plan = ExcitationPlan::standard(vec![1], 70.0);
        plan.cooldown_max_s = 1.0;
        let mut ex = Excitation::new(plan, &prior());
        let mut r = [25.0; SMA_COUNT];
        let mut t = 0.0;
        // Hot from the last step on (it never cools): the cool-down must time out.
        while ex.phase() != Phase::Step(2) {
            ex.on_sample(t, &r);
            t += 0.01;
            assert!(t < 100.0);
        }
        r[1] = 60.0;
        while !ex.is_done() {
            ex.on_sample(t, &r);
            t += 0.01;
            assert!(t < 100.0);
        }
        assert!(
            ex.take_events()
                .iter()
                .any(|e| matches!(e, Event::CoolDownTimedOut { wire: 1, .. }))
        );
    }

    #[test]
    fn plans_are_checked() {
        let mut p = ExcitationPlan::standard(vec![], 95.0);
        p.steps[1].hold_s = 0.0;
        let problems = p.problems(90.0).join("; ");
        assert!(problems.contains("no wires"), "{problems}");
        assert!(problems.contains("ceiling_c = 95"), "{problems}");
        assert!(problems.contains("step 1: hold_s"), "{problems}");
        assert!(
            ExcitationPlan::standard(vec![0], 70.0)
                .problems(90.0)
                .is_empty()
        );
    }

    #[test]
    fn the_ceiling_duty_holds_the_prior_at_the_ceiling() {
        let m = prior()[0];
        let u = duty_for_equilibrium(&m, 70.0);
        assert!((m.step(70.0, u) - 70.0).abs() < 1e-9);
        assert_eq!(duty_for_equilibrium(&m, 10.0), 0.0);
    }
}
