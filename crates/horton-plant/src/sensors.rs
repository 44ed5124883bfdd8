//! Sensor readings of the plant, with optional Gaussian noise from a seeded
//! generator (the same seed gives the same readings). Kept apart from the
//! plant so that noise never feeds back into the physics.

use horton_msgs::{LIMB_COUNT, SMA_COUNT};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::plant::Plant;

/// Standard deviations of the noise; 0 for a perfect sensor.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SensorNoise {
    /// On each thermocouple reading.
    pub temp_std_c: f64,
    /// On each bend sensor's tip angle (the raw reading; the bending angle
    /// the driver derives from it, `alpha / 2`, gets half of it).
    pub tip_angle_std_deg: f64,
    pub seed: u64,
}

/// What the robot's sensors read.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Measurement {
    pub temperature_c: [f64; SMA_COUNT],
    pub tip_angle_deg: [f64; LIMB_COUNT],
}

#[derive(Debug, Clone)]
pub struct Sensors {
    noise: SensorNoise,
    rng: ChaCha8Rng,
}

impl Sensors {
    pub fn new(noise: SensorNoise) -> Self {
        Self {
            noise,
            rng: ChaCha8Rng::seed_from_u64(noise.seed),
        }
    }

    /// One reading of every sensor. Draws the same number of variates
    /// whatever the deviations, so the stream of one sensor does not depend
    /// on the other's setting.
    pub fn measure(&mut self, plant: &Plant) -> Measurement {
        let mut temperature_c = plant.temps_c();
        let mut tip_angle_deg = plant.tip_angle_deg();
        for t in &mut temperature_c {
            *t += self.noise.temp_std_c * self.gaussian();
        }
        for a in &mut tip_angle_deg {
            *a += self.noise.tip_angle_std_deg * self.gaussian();
        }
        Measurement {
            temperature_c,
            tip_angle_deg,
        }
    }

    /// A standard normal variate (Box-Muller; one of the pair is dropped
    /// to keep the draw count fixed per reading).
    fn gaussian(&mut self) -> f64 {
        // 1 - [0, 1) is (0, 1], so the log is finite.
        let u1 = 1.0 - self.rng.random::<f64>();
        let u2 = self.rng.random::<f64>();
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }
}
