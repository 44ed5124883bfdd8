//! The exit codes every Horton process uses (README.md, "Exit codes").
//!
//! The launcher restarts a service per its policy after 0, 1, 3 or a
//! signal; never after [`BAD_CONFIG`] or [`REFUSED`], because the same
//! config or robot would be refused again.

/// Success: the process did what it was asked, or stopped when told to.
pub const OK: u8 = 0;
/// `horton verify` (and `horton up` before it starts anything): a safety
/// condition fails. Also any other failure of a tool that has no code below.
pub const VERIFY_FAILED: u8 = 1;
/// The config does not parse or validate (syntax, a missing or unknown key,
/// a value out of range): the error names the file and the key.
pub const BAD_CONFIG: u8 = 2;
/// The bus or a service failed: iceoryx2 refused a port, a service could not
/// start, or the driver, supervisor or simulator failed and `horton up` stopped.
pub const SERVICE_FAILED: u8 = 3;
/// The service loaded its config but refuses it or its robot (it fails
/// verification, the robot's hello does not match, a second publisher of
/// `safe_cmd`). `EX_CONFIG` from sysexits.h. Never restarted.
pub const REFUSED: u8 = 78;

/// Whether the launcher may restart a service that exited with `code`
/// (an `i32`, as `std::process::ExitStatus::code` gives it).
pub fn restartable(code: i32) -> bool {
    code != i32::from(BAD_CONFIG) && code != i32::from(REFUSED)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn codes_are_distinct() {
        let all = [OK, VERIFY_FAILED, BAD_CONFIG, SERVICE_FAILED, REFUSED];
        for (i, a) in all.iter().enumerate() {
            for b in &all[i + 1..] {
                assert_ne!(a, b);
            }
        }
    }

    #[test]
    fn refused_and_unparsable_configs_are_not_restartable() {
        assert!(!restartable(78));
        assert!(!restartable(2));
        for code in [0, 1, 3, 101, -1] {
            assert!(restartable(code), "{code}");
        }
    }
}
