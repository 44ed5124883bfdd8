//! The simulated ATmega2560 (csrc/shim.c over libsimavr), behind a safe
//! wrapper. One per process (the shim's state is static).

use std::ffi::{CString, c_char, c_int};
use std::path::Path;

use horton_msgs::SMA_COUNT;

#[repr(C)]
struct HilT {
    _opaque: [u8; 0],
}

unsafe extern "C" {
    fn hil_new(elf: *const c_char, freq_hz: u32, err: *mut c_char, err_len: usize) -> *mut HilT;
    fn hil_run_until(h: *mut HilT, cycle: u64) -> c_int;
    fn hil_state_done(state: c_int) -> c_int;
    fn hil_cycle(h: *const HilT) -> u64;
    fn hil_uart_take(h: *mut HilT, bytes: *mut u8, cycles: *mut u64, max: usize) -> usize;
    fn hil_uart_ready(h: *const HilT) -> c_int;
    fn hil_uart_send(h: *mut HilT, byte: u8);
    fn hil_set_thermocouple(h: *mut HilT, i: c_int, word: u32);
    fn hil_set_adc_mv(h: *mut HilT, j: c_int, mv: u32);
    fn hil_next_duty_event(
        h: *mut HilT,
        cycle: *mut u64,
        high: *mut u32,
        period: *mut u32,
    ) -> c_int;
    fn hil_read_data(h: *const HilT, addr: u32) -> u8;
    fn hil_external_reset(h: *mut HilT);
    fn hil_counts(
        h: *const HilT,
        tx_lost: *mut u32,
        ev_lost: *mut u32,
        spi_unselected: *mut u32,
        spi_untimed: *mut u32,
    );
}

/// An output change: from `cycle` on, output i is high `high[i]` of every
/// `period[i]` ticks.
#[derive(Debug, Clone, Copy)]
pub struct DutyEvent {
    pub cycle: u64,
    pub duty: [f64; SMA_COUNT],
}

pub struct Mcu {
    h: *mut HilT,
}

impl Mcu {
    /// Loads `elf` into a new ATmega2560 at `freq_hz`, at reset.
    pub fn new(elf: &Path, freq_hz: u32) -> Result<Self, String> {
        let c = CString::new(elf.as_os_str().as_encoded_bytes())
            .map_err(|_| format!("{}: a path with a NUL byte", elf.display()))?;
        let mut err = [0 as c_char; 256];
        // SAFETY: a NUL-terminated path and an error buffer we own, its length.
        let h = unsafe { hil_new(c.as_ptr(), freq_hz, err.as_mut_ptr(), err.len()) };
        if h.is_null() {
            // SAFETY: the shim wrote a NUL-terminated message into err.
            let msg = unsafe { std::ffi::CStr::from_ptr(err.as_ptr()) };
            return Err(msg.to_string_lossy().into_owned());
        }
        Ok(Self { h })
    }

    /// Runs the MCU up to `cycle`; `false` when the core stopped (crashed or
    /// done: the firmware ran off its end).
    pub fn run_until(&mut self, cycle: u64) -> bool {
        // SAFETY: h is the shim's live MCU.
        unsafe { hil_state_done(hil_run_until(self.h, cycle)) == 0 }
    }

    pub fn cycle(&self) -> u64 {
        // SAFETY: as above.
        unsafe { hil_cycle(self.h) }
    }

    /// The bytes the firmware wrote to UDR0 since the last call, each with
    /// the cycle of the write (the start of its wire time).
    pub fn take_uart(&mut self, out: &mut Vec<(u8, u64)>) {
        let mut bytes = [0u8; 256];
        let mut cycles = [0u64; 256];
        loop {
            // SAFETY: two buffers of 256 we own.
            let n = unsafe {
                hil_uart_take(self.h, bytes.as_mut_ptr(), cycles.as_mut_ptr(), bytes.len())
            };
            out.extend(bytes[..n].iter().copied().zip(cycles[..n].iter().copied()));
            if n < bytes.len() {
                break;
            }
        }
    }

    /// Whether simavr's receive FIFO takes another byte now.
    pub fn uart_ready(&self) -> bool {
        // SAFETY: as above.
        unsafe { hil_uart_ready(self.h) != 0 }
    }

    pub fn uart_send(&mut self, byte: u8) {
        // SAFETY: as above.
        unsafe { hil_uart_send(self.h, byte) }
    }

    pub fn set_thermocouple(&mut self, wire: usize, word: u32) {
        // SAFETY: as above; the shim ignores an index out of range.
        unsafe { hil_set_thermocouple(self.h, wire as c_int, word) }
    }

    pub fn set_adc_mv(&mut self, channel: usize, mv: u32) {
        // SAFETY: as above.
        unsafe { hil_set_adc_mv(self.h, channel as c_int, mv) }
    }

    pub fn next_duty_event(&mut self) -> Option<DutyEvent> {
        let mut cycle = 0;
        let mut high = [0u32; SMA_COUNT];
        let mut period = [1u32; SMA_COUNT];
        // SAFETY: buffers of SMA_COUNT we own, as the shim writes.
        let got = unsafe {
            hil_next_duty_event(self.h, &mut cycle, high.as_mut_ptr(), period.as_mut_ptr())
        };
        (got != 0).then(|| DutyEvent {
            cycle,
            duty: std::array::from_fn(|i| f64::from(high[i]) / f64::from(period[i].max(1))),
        })
    }

    /// `len` bytes of SRAM from data address `addr`.
    pub fn read(&self, addr: u32, len: usize) -> Vec<u8> {
        // SAFETY: as above; the shim bounds-checks the address.
        (0..len as u32)
            .map(|k| unsafe { hil_read_data(self.h, addr + k) })
            .collect()
    }

    /// An external reset (the RESET pin pulsed, as DTR does when the port
    /// opens): the firmware restarts from its reset vector, SRAM kept,
    /// MCUSR's EXTRF set.
    pub fn external_reset(&mut self) {
        // SAFETY: as above.
        unsafe { hil_external_reset(self.h) }
    }

    /// (UART bytes lost by the harness, output samples lost, SPI transfers
    /// with no single chip select, SPI bytes left at simavr's own 100 us):
    /// all should stay 0.
    pub fn shim_counts(&self) -> (u32, u32, u32, u32) {
        let (mut a, mut b, mut c, mut d) = (0, 0, 0, 0);
        // SAFETY: four u32 we own.
        unsafe { hil_counts(self.h, &mut a, &mut b, &mut c, &mut d) };
        (a, b, c, d)
    }
}
