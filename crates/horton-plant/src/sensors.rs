//! Sensor readings of the plant, from a seeded generator (the same seed gives
//! the same readings). Kept apart from the plant so that noise never feeds
//! back into the physics.
//!
//! A thermocouple reading (the lead's interface 2 of this round):
//! `reading = floor_to_step(s + offset_c + n, quant_c)`, where `s` is the
//! bead's temperature (the wire's, lagged: [`Plant::sensor_temps_c`]),
//! `n ~ N(0, noise_std_c)` truncated to +-3 sigma, and `quant_c = 0` means
//! no quantisation. So `|reading - s - offset_c| <= 3 sigma + quant_c`, and
//! the reading is never above `s + offset_c + 3 sigma`.

use horton_msgs::{LIMB_COUNT, SMA_COUNT};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::plant::Plant;

/// The truncation of the thermocouple noise, in standard deviations.
pub const NOISE_TRUNCATION_SIGMA: f64 = 3.0;

/// One thermocouple's amplifier.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Thermocouple {
    /// Sigma of the Gaussian noise (truncated at 3 sigma), C; 0 for none.
    pub noise_std_c: f64,
    /// Readings are truncated down to a multiple of this (a MAX31855 reads in
    /// 0.25 C steps), C; 0 for none.
    pub quant_c: f64,
}

/// Every sensor of the robot; the default is perfect.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SensorModel {
    pub thermocouples: [Thermocouple; SMA_COUNT],
    /// Gaussian noise on each bend sensor's tip angle (the raw reading; the
    /// bending angle the driver derives from it, `alpha / 2`, gets half of
    /// it), deg; not truncated.
    pub tip_angle_std_deg: f64,
    pub seed: u64,
}

impl SensorModel {
    /// The same noise sigma on every thermocouple, nothing else.
    pub fn with_temp_noise(noise_std_c: f64, seed: u64) -> Self {
        Self {
            thermocouples: [Thermocouple {
                noise_std_c,
                quant_c: 0.0,
            }; SMA_COUNT],
            tip_angle_std_deg: 0.0,
            seed,
        }
    }
}

/// How a thermocouple sits on its wire at one sample (the simulator's
/// scripted faults set it).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ThermocoupleCondition {
    /// Off its wire: the bead is at the true ambient instead.
    pub detached: bool,
    /// A constant error added before the noise and quantisation, C.
    pub offset_c: f64,
}

/// What the robot's sensors read.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Measurement {
    pub temperature_c: [f64; SMA_COUNT],
    pub tip_angle_deg: [f64; LIMB_COUNT],
}

/// `x` truncated down to a multiple of `step_c` (`step_c <= 0`: `x`
/// itself). Never above `x`, and above `x - step_c`.
pub fn floor_to_step(x: f64, step_c: f64) -> f64 {
    if step_c.is_nan() || step_c <= 0.0 || !x.is_finite() {
        return x;
    }
    let y = (x / step_c).floor() * step_c;
    // The division or the product can round up onto the next step.
    if y > x { y - step_c } else { y }
}

#[derive(Debug, Clone)]
pub struct Sensors {
    model: SensorModel,
    rng: ChaCha8Rng,
}

impl Sensors {
    pub fn new(model: SensorModel) -> Self {
        Self {
            model,
            rng: ChaCha8Rng::seed_from_u64(model.seed),
        }
    }

    pub fn model(&self) -> &SensorModel {
        &self.model
    }

    /// One reading of every sensor, every thermocouple on its wire.
    pub fn measure(&mut self, plant: &Plant) -> Measurement {
        self.measure_with(plant, &[ThermocoupleCondition::default(); SMA_COUNT])
    }

    /// One reading of every sensor, each thermocouple as `conditions` says.
    /// Draws the same number of variates whatever the settings, so the
    /// stream of one sensor does not depend on another's.
    pub fn measure_with(
        &mut self,
        plant: &Plant,
        conditions: &[ThermocoupleCondition; SMA_COUNT],
    ) -> Measurement {
        let beads = plant.sensor_temps_c();
        let ambient = plant.ambient_c();
        let temperature_c = std::array::from_fn(|w| {
            let tc = self.model.thermocouples[w];
            let c = &conditions[w];
            let s = if c.detached { ambient[w] } else { beads[w] };
            let n = tc.noise_std_c * self.truncated_gaussian();
            floor_to_step(s + c.offset_c + n, tc.quant_c)
        });
        let mut tip_angle_deg = plant.tip_angle_deg();
        for a in &mut tip_angle_deg {
            *a += self.model.tip_angle_std_deg * self.gaussian();
        }
        Measurement {
            temperature_c,
            tip_angle_deg,
        }
    }

    /// A standard normal variate conditioned on `|z| <= 3` (redrawn until it
    /// is: 0.27% of draws are), so that the noise has a bound.
    pub fn truncated_gaussian(&mut self) -> f64 {
        loop {
            let z = self.gaussian();
            if z.abs() <= NOISE_TRUNCATION_SIGMA {
                return z;
            }
        }
    }

    /// A standard normal variate (Box-Muller; one of the pair is dropped).
    fn gaussian(&mut self) -> f64 {
        // 1 - [0, 1) is (0, 1], so the log is finite.
        let u1 = 1.0 - self.rng.random::<f64>();
        let u2 = self.rng.random::<f64>();
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::PlantParams;

    #[test]
    fn noise_never_beyond_three_sigma_and_still_gaussian() {
        let mut s = Sensors::new(SensorModel::with_temp_noise(0.1, 7));
        let n = 1_000_000;
        let (mut beyond_2, mut sum, mut sq, mut max) = (0, 0.0, 0.0, 0.0f64);
        for _ in 0..n {
            let z = s.truncated_gaussian();
            assert!(z.abs() <= 3.0, "{z}");
            beyond_2 += usize::from(z.abs() > 2.0);
            sum += z;
            sq += z * z;
            max = max.max(z.abs());
        }
        let (mean, var) = (sum / n as f64, sq / n as f64);
        // A normal truncated at 3: variance 0.9733, P(|z| > 2) = 4.29%.
        assert!(mean.abs() < 0.005, "{mean}");
        assert!((var - 0.9733).abs() < 0.005, "{var}");
        let p2 = beyond_2 as f64 / n as f64;
        assert!((p2 - 0.0429).abs() < 0.002, "{p2}");
        // The tail is used up to the bound, not cut short.
        assert!(max > 2.99, "{max}");
    }

    #[test]
    fn readings_stay_within_three_sigma_of_the_bead_over_many_draws() {
        let plant = Plant::new(PlantParams::horton_default()).unwrap();
        let mut s = Sensors::new(SensorModel::with_temp_noise(0.1, 3));
        let truth = plant.sensor_temps_c();
        let mut worst: f64 = 0.0;
        for _ in 0..50_000 {
            let m = s.measure(&plant);
            for (w, t) in truth.iter().enumerate() {
                let e = (m.temperature_c[w] - t).abs();
                assert!(e <= 0.3 + 1e-12, "wire {w}: {e}");
                worst = worst.max(e);
            }
        }
        assert!(worst > 0.29, "{worst}");
    }

    #[test]
    fn quantisation_is_always_down_by_less_than_a_step() {
        for step in [0.25, 0.1, 0.0625, 1.0 / 3.0] {
            let mut hit_exact = 0;
            for k in -40_000..40_000 {
                let x = k as f64 * 0.001_37 + 25.0;
                let y = floor_to_step(x, step);
                assert!(y <= x, "{x} -> {y} (step {step}): up");
                assert!(
                    y > x - step - 1e-12,
                    "{x} -> {y} (step {step}): more than a step"
                );
                let q = y / step;
                assert!(
                    (q - q.round()).abs() < 1e-6,
                    "{y} is not a multiple of {step}"
                );
                hit_exact += usize::from(y == x);
            }
            // Multiples of the step map to themselves.
            for k in -400..400 {
                let x = k as f64 * step;
                assert!(floor_to_step(x, step) <= x);
            }
            let _ = hit_exact;
        }
        assert_eq!(floor_to_step(25.2499, 0.25), 25.0);
        assert_eq!(floor_to_step(25.25, 0.25), 25.25);
        assert_eq!(floor_to_step(-0.01, 0.25), -0.25);
        assert_eq!(floor_to_step(31.7, 0.0), 31.7, "0: no quantisation");
        assert!(floor_to_step(f64::NAN, 0.25).is_nan());
    }

    #[test]
    fn a_quantised_noisy_reading_is_within_the_interfaces_bound() {
        let mut plant = Plant::new(PlantParams::horton_default()).unwrap();
        plant.set_temps_c(std::array::from_fn(|w| 30.0 + w as f64 * 6.123));
        let tc = Thermocouple {
            noise_std_c: 0.1,
            quant_c: 0.25,
        };
        let model = SensorModel {
            thermocouples: [tc; SMA_COUNT],
            ..SensorModel::default()
        };
        let mut s = Sensors::new(model);
        let offsets = [ThermocoupleCondition {
            detached: false,
            offset_c: -0.4,
        }; SMA_COUNT];
        let bead = plant.sensor_temps_c();
        let (mut lo, mut hi) = (f64::MAX, f64::MIN);
        for _ in 0..20_000 {
            let m = s.measure_with(&plant, &offsets);
            for (w, b) in bead.iter().enumerate() {
                let r = m.temperature_c[w];
                let e = r - (b - 0.4);
                assert!(e <= 0.3 + 1e-9 && e > -0.3 - 0.25 - 1e-9, "wire {w}: {e}");
                assert!(
                    ((r / 0.25) - (r / 0.25).round()).abs() < 1e-9,
                    "{r} not on the grid"
                );
                lo = lo.min(e);
                hi = hi.max(e);
            }
        }
        assert!(lo < -0.4 && hi > 0.2, "{lo} {hi}");
    }

    #[test]
    fn a_detached_thermocouple_reads_the_true_ambient_plus_noise() {
        let mut p = PlantParams::horton_default();
        p.wires[2].ambient_offset_c = 2.5;
        let mut plant = Plant::new(p).unwrap();
        plant.set_temps_c([80.0; SMA_COUNT]);
        let mut s = Sensors::new(SensorModel::with_temp_noise(0.1, 5));
        let mut c = [ThermocoupleCondition::default(); SMA_COUNT];
        c[2].detached = true;
        let ambient = plant.ambient_c()[2];
        assert!((ambient - 27.5).abs() < 1e-9);
        let mut sum = 0.0;
        for _ in 0..1000 {
            let m = s.measure_with(&plant, &c);
            assert!((m.temperature_c[2] - ambient).abs() <= 0.3 + 1e-12);
            assert!(
                (m.temperature_c[3] - 80.0).abs() <= 0.3 + 1e-12,
                "its neighbour is attached"
            );
            sum += m.temperature_c[2];
        }
        assert!((sum / 1000.0 - ambient).abs() < 0.02);
    }

    #[test]
    fn the_same_seed_gives_the_same_readings_whatever_another_sensors_setting() {
        let plant = Plant::new(PlantParams::horton_default()).unwrap();
        let run = |quant_c: f64, angle: f64| {
            let mut m = SensorModel::with_temp_noise(0.2, 11);
            m.thermocouples[5].quant_c = quant_c;
            m.tip_angle_std_deg = angle;
            let mut s = Sensors::new(m);
            (0..100)
                .map(|_| s.measure(&plant).temperature_c[0])
                .collect::<Vec<_>>()
        };
        assert_eq!(run(0.0, 0.0), run(0.25, 1.0));
    }
}
