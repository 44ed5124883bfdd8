//! The exit codes every Horton process uses (README.md, "Exit codes").
//!
//! The launcher restarts a service per its policy after 0, 1, 3 or a
//! signal; never after [`BAD_CONFIG`] or [`REFUSED`], because the same
//! config or robot would be refused again.

/// Success: the process did what it was asked, or stopped when told to.
pub const OK: i32 = 0;
/// `horton verify` (and `horton up` before it starts anything): a safety
/// condition fails. Also any other failure of a tool that has no code below.
pub const VERIFY_FAILED: i32 = 1;
/// The config does not parse or validate (syntax, a missing or unknown key,
/// a value out of range): the error names the file and the key.
pub const BAD_CONFIG: i32 = 2;
/// The bus or a service failed: iceoryx2 refused a port, a service could not
/// start, or the driver, supervisor or simulator failed and `horton up` stopped.
pub const SERVICE_FAILED: i32 = 3;
/// The service loaded its config but refuses it or its robot (it fails
/// verification, the robot's hello does not match, a second publisher of
/// `safe_cmd`). `EX_CONFIG` from sysexits.h. Never restarted.
pub const REFUSED: i32 = 78;

/// Whether the launcher may restart a service that exited with `code`.
pub fn restartable(code: i32) -> bool {
    code != BAD_CONFIG && code != REFUSED
}

/// `code` as a process exit status byte.
pub fn byte(code: i32) -> u8 {
    u8::try_from(code).unwrap_or(1)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn codes_are_distinct_and_fit_a_status_byte() {
        let all = [OK, VERIFY_FAILED, BAD_CONFIG, SERVICE_FAILED, REFUSED];
        for (i, a) in all.iter().enumerate() {
            assert_eq!(i32::from(byte(*a)), *a);
            for b in &all[i + 1..] {
                assert_ne!(a, b);
            }
        }
    }

    #[test]
    fn refused_and_unparsable_configs_are_not_restartable() {
        assert!(!restartable(REFUSED));
        assert!(!restartable(BAD_CONFIG));
        for code in [OK, VERIFY_FAILED, SERVICE_FAILED, 101] {
            assert!(restartable(code), "{code}");
        }
    }
}
