//! Keeping the CPUs out of deep idle while a lockstep run lasts
//! (docs/ARCHITECTURE.md section 11): a Linux PM QoS request of 0 us
//! wake-up latency, held open on `/dev/cpu_dma_latency` (the interface
//! cyclictest uses) and withdrawn by the kernel when the file is closed.
//!
//! Why: a lockstep step is a chain of seven wake-ups, each on a CPU that
//! has just gone idle. On a VM an idle vCPU halts, and waking it costs a
//! trip through the hypervisor; with the request the idle CPUs poll, and a
//! wake-up is a flag the polling CPU sees. Measured here (2-core VM): the
//! 130-s scenario in 1.1-1.4 s of wall time with it, 3.2-4.1 s without.
//! Polling burns the idle CPUs for the run's few seconds, so only lockstep
//! asks for it, and `horton up --let-cpus-sleep` does without.

use std::fs::{File, OpenOptions};
use std::io::Write;

/// The kernel's PM QoS device for the CPUs' wake-up latency.
pub const DEVICE: &str = "/dev/cpu_dma_latency";

/// The request, in force while this lives.
#[derive(Debug)]
pub struct CpusKeptAwake {
    _device: File,
}

/// Asks the kernel to keep every CPU able to wake within 0 us (idle
/// polling) until the returned value is dropped. The error names the
/// device and, for a permission error, what would grant it.
pub fn keep_cpus_awake() -> Result<CpusKeptAwake, String> {
    let mut device = OpenOptions::new()
        .write(true)
        .open(DEVICE)
        .map_err(|e| match e.kind() {
            std::io::ErrorKind::PermissionDenied => {
                format!("{DEVICE}: {e} (needs root or write access to it)")
            }
            _ => format!("{DEVICE}: {e}"),
        })?;
    // The device takes the latency as a binary s32 in microseconds.
    device
        .write_all(&0i32.to_ne_bytes())
        .map_err(|e| format!("{DEVICE}: writing the request: {e}"))?;
    Ok(CpusKeptAwake { _device: device })
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Read;

    /// The wake-up latency now in force for every CPU, in microseconds (the
    /// least of all requests held): what reading the device gives.
    fn latency_in_force_us() -> Result<i32, String> {
        let mut bytes = [0u8; 4];
        File::open(DEVICE)
            .and_then(|mut f| f.read_exact(&mut bytes))
            .map_err(|e| format!("{DEVICE}: {e}"))?;
        Ok(i32::from_ne_bytes(bytes))
    }

    #[test]
    fn the_request_is_in_force_while_it_lives() {
        // Whether this process may open it at all (root, or granted).
        let may_open = OpenOptions::new().write(true).open(DEVICE).is_ok();
        match keep_cpus_awake() {
            Ok(hold) => {
                assert_eq!(latency_in_force_us(), Ok(0));
                drop(hold);
            }
            Err(why) => {
                assert!(!may_open, "the device opens, yet the request failed: {why}");
                assert!(why.starts_with(DEVICE), "{why}");
            }
        }
    }
}
