//! What the harness puts on the simulated board's inputs, from the plant's
//! readings: pure conversions, unit-tested.

/// The MAX31855's word for a thermocouple at `temp_c`: D31..D18 the
/// temperature in 0.25 C, the cold junction (D15..D4) at 25 C, no fault.
///
/// The reading is truncated DOWN to the converter's 0.25 C step, as the
/// chip does and as horton-sim's sensors do (`temp_quant_c`): the
/// supervisor's declared `reading_c` covers the step (config/simavr.toml is
/// on the realistic profile). NaN reads as the open-circuit fault.
pub fn max31855_word(temp_c: f64) -> u32 {
    const COLD_JUNCTION: u32 = (25 * 16) << 4;
    if temp_c.is_nan() {
        return 0x0001_0001 | COLD_JUNCTION; // fault, OC
    }
    let quarter = (temp_c * 4.0).floor().clamp(-8192.0, 8191.0) as i32;
    ((quarter as u32 & 0x3FFF) << 18) | COLD_JUNCTION
}

/// Millivolts of an analog bend sensor at tip angle `alpha_deg`: 2.5 V at
/// 0, +-2.5 V over +-90 deg (firmware/src/angle_adc.c reads it back).
pub fn bend_mv(alpha_deg: f64) -> u32 {
    if alpha_deg.is_nan() {
        return 0; // a rail: the firmware marks it invalid
    }
    (2500.0 + alpha_deg * 5000.0 / 180.0)
        .round()
        .clamp(0.0, 5000.0) as u32
}

/// When each byte given to the simulated UART has fully arrived at the MCU:
/// one byte time (10 bits at the UART's baud) after the line became free.
#[derive(Debug, Clone, Copy)]
pub struct RxLine {
    byte_cycles: u64,
    free_at: u64,
}

impl RxLine {
    pub fn new(byte_cycles: u64) -> Self {
        Self {
            byte_cycles,
            free_at: 0,
        }
    }
    /// The UART's byte time as the firmware set its baud.
    pub fn with_byte_cycles(self, byte_cycles: u64) -> Self {
        Self {
            byte_cycles,
            ..self
        }
    }
    /// A byte handed over at `cycle`; returns the cycle its stop bit ends.
    pub fn push(&mut self, cycle: u64) -> u64 {
        self.free_at = self.free_at.max(cycle) + self.byte_cycles;
        self.free_at
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn decode(word: u32) -> f64 {
        f64::from(((word >> 16) as u16 as i16) >> 2) * 0.25
    }

    #[test]
    fn thermocouple_words_truncate_down_to_the_step() {
        assert_eq!(decode(max31855_word(25.0)), 25.0);
        assert_eq!(decode(max31855_word(25.24)), 25.0);
        assert_eq!(decode(max31855_word(89.99)), 89.75);
        assert_eq!(decode(max31855_word(-1.1)), -1.25);
        assert_eq!(decode(max31855_word(5000.0)), 2047.75);
        assert_eq!(
            max31855_word(25.0) & 0x0003_000F,
            0,
            "no fault or reserved bit"
        );
        assert_ne!(max31855_word(f64::NAN) & 0x0001_0000, 0);
        for k in 0..1000 {
            let t = -20.0 + k as f64 * 0.137;
            let r = decode(max31855_word(t));
            assert!(r <= t && t - r < 0.25, "{t} read {r}");
        }
    }

    #[test]
    fn bend_voltages() {
        assert_eq!(bend_mv(0.0), 2500);
        assert_eq!(bend_mv(90.0), 5000);
        assert_eq!(bend_mv(-90.0), 0);
        assert_eq!(bend_mv(500.0), 5000);
        assert_eq!(bend_mv(f64::NAN), 0);
    }

    #[test]
    fn bytes_queue_on_the_line() {
        let mut l = RxLine::new(1360);
        assert_eq!(l.push(100), 1460);
        assert_eq!(l.push(100), 2820, "the second waits for the first");
        assert_eq!(l.push(10_000), 11_360, "an idle line starts at once");
    }
}
