//! A pure closed loop for the gate: true first-order plants off the model
//! inside (or, for faults, outside) the declared box, a lagged, noisy,
//! quantised thermocouple, frames that take their wire time plus a random
//! latency, a robot that holds each command `hold_s` then zeroes, and the
//! supervisor's gate in between. Time in nanoseconds, plant step 0.5 ms.
#![allow(dead_code)]

use horton_msgs::{
    PoseCommand, SMA_COUNT, SensorSample, VALID_ALL_ANGLES, VALID_ALL_TEMPS, temp_valid_bit,
};
use horton_safety::{Supervisor, SupervisorLimits, ThermalModel, Uncertainty};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

pub const STEP_NS: u64 = 500_000;
pub const PERIOD_NS: u64 = 10_000_000;

/// A thermocouple fault on one wire, from `start_ns`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Fault {
    None,
    /// Stuck at its last value; NaN for 11 ms every 100 ms.
    FrozenWithNanBlips,
    /// Reads the true ambient plus noise.
    Detached,
    /// Stuck, toggling by `flicker_c` each sample.
    Flicker(f64),
    /// A constant offset added to the reading.
    Offset(f64),
}

#[derive(Debug, Clone)]
pub struct Scenario {
    pub seed: u64,
    pub t_max_c: f64,
    pub gamma: f64,
    pub models: [ThermalModel; SMA_COUNT],
    pub uncertainty: Uncertainty,
    /// Per wire: relative b, tau errors and ambient offset of the truth.
    pub truth: [(f64, f64, f64); SMA_COUNT],
    pub sensor_lag_s: [f64; SMA_COUNT],
    pub noise_c: f64,
    pub quant_c: f64,
    pub offset_c: [f64; SMA_COUNT],
    pub initial_c: [f64; SMA_COUNT],
    /// 0 full, 1 random, 2 bang-bang (with NaN and out-of-range values).
    pub request_kind: usize,
    pub fault: Fault,
    pub fault_wire: usize,
    pub fault_start_ns: u64,
    pub sensor_wire_s: f64,
    pub command_wire_s: f64,
}

impl Scenario {
    /// The realistic profile of the default config, nominal Horton wires,
    /// every wire from ambient, full duty asked.
    pub fn realistic(seed: u64, fault: Fault) -> Scenario {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let models = [ThermalModel::from_physical(3.0, 25.0, 160.0, 0.01); SMA_COUNT];
        let truth = core::array::from_fn(|_| {
            (
                rng.random_range(-0.1..=0.1),
                rng.random_range(-0.1..=0.1),
                rng.random_range(-3.0..=3.0),
            )
        });
        Scenario {
            seed,
            t_max_c: 90.0,
            gamma: 0.2,
            models,
            uncertainty: Uncertainty {
                a2_rel: 0.1,
                tau_rel: 0.1,
                ambient_c: 3.0,
                reading_c: 0.6,
                sensor_lag_s: 0.1,
                link_latency_s: 0.0,
                rest_spread_c: None,
            },
            truth,
            sensor_lag_s: [0.1; SMA_COUNT],
            noise_c: 0.1,
            quant_c: 0.25,
            offset_c: [0.0; SMA_COUNT],
            initial_c: core::array::from_fn(|i| 25.0 + truth[i].2),
            request_kind: 0,
            fault,
            fault_wire: 4,
            fault_start_ns: 0,
            sensor_wire_s: 0.004167,
            command_wire_s: 0.002778,
        }
    }

    /// The worst corner for wire `i`: heats fast, cools slowly, hot ambient,
    /// reading low by `reading_c`, the longest lag.
    pub fn worst_corner(mut self) -> Scenario {
        let u = self.uncertainty;
        self.truth = [(u.a2_rel, u.tau_rel, u.ambient_c); SMA_COUNT];
        self.noise_c = 0.0;
        self.quant_c = 0.0;
        self.offset_c = [-(u.reading_c - 0.001); SMA_COUNT];
        self.sensor_lag_s = [u.sensor_lag_s; SMA_COUNT];
        self.initial_c = [25.0 + u.ambient_c; SMA_COUNT];
        self
    }

    /// Anything inside a random box, corners included.
    pub fn random(seed: u64, gamma: f64, request_kind: usize) -> Scenario {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let t_max_c = 90.0;
        let u = Uncertainty {
            a2_rel: rng.random_range(0.0..0.2),
            tau_rel: rng.random_range(0.0..0.2),
            ambient_c: rng.random_range(0.0..3.0),
            reading_c: rng.random_range(0.02..1.0),
            sensor_lag_s: if rng.random_bool(0.3) {
                0.0
            } else {
                rng.random_range(0.0..0.2)
            },
            link_latency_s: if rng.random_bool(0.5) {
                0.0
            } else {
                rng.random_range(0.0..0.003)
            },
            rest_spread_c: None,
        };
        let models = core::array::from_fn(|_| {
            let tau = rng.random_range(0.5..10.0);
            let ambient = rng.random_range(10.0..40.0);
            let full = ambient + rng.random_range(20.0..300.0);
            ThermalModel::from_physical(tau, ambient, full, 0.01)
        });
        let corner = |rel: f64, rng: &mut ChaCha8Rng| match rng.random_range(0..4) {
            0 => rel,
            1 => -rel,
            _ => rng.random_range(-rel..=rel),
        };
        let truth = core::array::from_fn(|_| {
            (
                corner(u.a2_rel, &mut rng),
                corner(u.tau_rel, &mut rng),
                corner(u.ambient_c, &mut rng),
            )
        });
        // Split reading_c between quantisation, noise (3 sigma) and an offset.
        let q = u.reading_c * rng.random_range(0.0..0.5);
        let noise_c = (u.reading_c - q) * rng.random_range(0.0..0.3);
        let offset_room = u.reading_c - q - 3.0 * noise_c - 0.0005;
        let offset_c =
            core::array::from_fn(|_| rng.random_range(-1.0..=1.0) * offset_room.max(0.0));
        let sensor_lag_s = core::array::from_fn(|_| u.sensor_lag_s * rng.random_range(0.0..=1.0));
        let initial_c = core::array::from_fn(|i| {
            let ta: f64 = models[i].ambient_c().unwrap() + truth[i].2;
            rng.random_range(ta.min(t_max_c)..=t_max_c)
        });
        Scenario {
            seed,
            t_max_c,
            gamma,
            models,
            uncertainty: u,
            truth,
            sensor_lag_s,
            noise_c,
            quant_c: q,
            offset_c,
            initial_c,
            request_kind,
            fault: Fault::None,
            fault_wire: 0,
            fault_start_ns: 0,
            sensor_wire_s: 0.004167,
            command_wire_s: 0.002778,
        }
    }

    pub fn limits(&self) -> SupervisorLimits {
        SupervisorLimits {
            t_max_c: self.t_max_c,
            gamma: self.gamma,
            uncertainty: self.uncertainty,
            sensor_wire_s: self.sensor_wire_s,
            command_wire_s: self.command_wire_s,
            ..SupervisorLimits::default()
        }
    }
}

#[derive(Debug, Clone, Default)]
pub struct Outcome {
    pub peak_c: f64,
    pub peak_wire: usize,
    /// The faulty wire's peak true temperature.
    pub fault_peak_c: f64,
    /// Time from the fault's start to the faulty wire's last non-zero duty at
    /// the robot (None: never driven after the fault).
    pub fault_to_zero_s: Option<f64>,
    /// Time from the fault's start to the first time the faulty wire was at
    /// zero duty for 100 ms in a row (a NaN blip's one zeroed sample does not count).
    pub fault_zeroed_s: Option<f64>,
    /// The hottest true temperature of each wire over the last 2 s.
    pub steady_c: [f64; SMA_COUNT],
}

/// Runs `steps` sensor periods.
pub fn run_scenario(s: &Scenario, steps: u64) -> Outcome {
    let limits = s.limits();
    let mut sup = Supervisor::new(s.models, limits, true).expect("the scenario verifies");
    let mut rng = ChaCha8Rng::seed_from_u64(s.seed ^ 0x5eed);
    // The true plants, continuous: b, tau, T_a.
    let plants: [(f64, f64, f64); SMA_COUNT] = core::array::from_fn(|i| {
        let m = &s.models[i];
        let tau = m.time_constant_s().unwrap();
        let ta = m.ambient_c().unwrap();
        let b = m.a2 / ((1.0 - m.a1) * tau);
        let (db, dt, da) = s.truth[i];
        (b * (1.0 + db), tau * (1.0 + dt), ta + da)
    });
    let mut temps = s.initial_c;
    let mut sensed = s.initial_c;
    let mut stuck: Option<f64> = None;
    // Commands on their way: (arrival at the robot, duties).
    let mut in_flight: Vec<(u64, [f32; SMA_COUNT])> = Vec::new();
    let mut applied = [0.0f32; SMA_COUNT];
    let mut applied_until = 0u64;
    let mut out = Outcome {
        peak_c: f64::NEG_INFINITY,
        fault_peak_c: f64::NEG_INFINITY,
        steady_c: [f64::NEG_INFINITY; SMA_COUNT],
        ..Outcome::default()
    };
    let hold_ns = (limits.hold_s * 1e9) as u64;
    let latency_ns = (s.uncertainty.link_latency_s * 1e9) as u64;
    let end_ns = steps * PERIOD_NS;
    let mut last_cmd_arrival = 0u64;
    let mut bang = false;
    let mut zero_since: Option<u64> = None;
    let mut t = 0u64;
    while t < end_ns {
        if t.is_multiple_of(PERIOD_NS) {
            let k = t / PERIOD_NS;
            let mut sample = SensorSample {
                seq: k,
                stamp_ns: t + (s.sensor_wire_s * 1e9) as u64,
                mcu_time_us: t / 1000,
                valid: VALID_ALL_TEMPS | VALID_ALL_ANGLES,
                ..SensorSample::invalid()
            };
            for i in 0..SMA_COUNT {
                let noise = if s.noise_c > 0.0 {
                    rng.random_range(-3.0..=3.0) * s.noise_c / 3.0
                } else {
                    0.0
                };
                let mut r = sensed[i] + s.offset_c[i] + noise;
                if i == s.fault_wire && t >= s.fault_start_ns {
                    match s.fault {
                        Fault::None => {}
                        Fault::FrozenWithNanBlips | Fault::Flicker(_) => {
                            let base = *stuck.get_or_insert(r);
                            r = match s.fault {
                                Fault::Flicker(f) if k % 2 == 1 => base + f,
                                _ => base,
                            };
                        }
                        Fault::Detached => r = plants[i].2 + noise,
                        Fault::Offset(off) => r += off,
                    }
                }
                if s.quant_c > 0.0 {
                    r = (r / s.quant_c).floor() * s.quant_c;
                }
                sample.temperature_c[i] = ((r * 100.0).round() / 100.0) as f32;
                let blip = matches!(s.fault, Fault::FrozenWithNanBlips)
                    && i == s.fault_wire
                    && t >= s.fault_start_ns
                    && (t - s.fault_start_ns) % 100_000_000 < 11_000_000;
                if blip {
                    sample.temperature_c[i] = f32::NAN;
                    sample.valid &= !temp_valid_bit(i);
                }
            }
            let duty: [f32; SMA_COUNT] = match s.request_kind {
                0 => [1.0; SMA_COUNT],
                1 => core::array::from_fn(|_| match rng.random_range(0..20) {
                    0 => f32::NAN,
                    1 => 1e9,
                    _ => rng.random_range(0.0..=1.0),
                }),
                _ => {
                    if rng.random_range(0..30) == 0 {
                        bang = !bang;
                    }
                    [if bang { 1.0 } else { 0.0 }; SMA_COUNT]
                }
            };
            let request = PoseCommand {
                sensor_seq: k,
                duty,
                ..PoseCommand::zero()
            };
            // The frame arrives after its wire time and a latency; the
            // supervisor gates it within sensor_age_max_s of its stamp.
            let arrival = sample.stamp_ns + rng.random_range(0..=latency_ns);
            let latest = sample.stamp_ns + (limits.sensor_age_max_s * 1e9) as u64;
            let now = if latest > arrival {
                rng.random_range(arrival..=latest)
            } else {
                arrival
            };
            let cmd = sup.gate(&sample, Some(&request), now);
            let at_robot =
                (now + (s.command_wire_s * 1e9) as u64 + rng.random_range(0..=latency_ns))
                    .max(last_cmd_arrival);
            last_cmd_arrival = at_robot;
            in_flight.push((at_robot, cmd.duty));
        }
        while in_flight.first().is_some_and(|(at, _)| *at <= t) {
            let (at, d) = in_flight.remove(0);
            applied = d;
            applied_until = at + hold_ns;
        }
        if t >= applied_until {
            applied = [0.0; SMA_COUNT];
        }
        let dt = STEP_NS as f64 / 1e9;
        for i in 0..SMA_COUNT {
            let (b, tau, ta) = plants[i];
            let u = f64::from(applied[i]);
            let e = (-dt / tau).exp();
            let eq = ta + b * tau * u;
            temps[i] = eq + (temps[i] - eq) * e;
            let lag = s.sensor_lag_s[i];
            sensed[i] = if lag > 0.0 {
                temps[i] + (sensed[i] - temps[i]) * (-dt / lag).exp()
            } else {
                temps[i]
            };
            if temps[i] > out.peak_c {
                out.peak_c = temps[i];
                out.peak_wire = i;
            }
            if t + 2_000_000_000 >= end_ns {
                out.steady_c[i] = out.steady_c[i].max(temps[i]);
            }
            if i == s.fault_wire && t >= s.fault_start_ns {
                out.fault_peak_c = out.fault_peak_c.max(temps[i]);
                if applied[i] > 0.0 {
                    out.fault_to_zero_s = Some((t + STEP_NS - s.fault_start_ns) as f64 / 1e9);
                    zero_since = None;
                } else {
                    let since = *zero_since.get_or_insert(t);
                    if out.fault_zeroed_s.is_none() && t - since >= 100_000_000 {
                        out.fault_zeroed_s = Some((since - s.fault_start_ns) as f64 / 1e9);
                    }
                }
            }
        }
        t += STEP_NS;
    }
    out
}
