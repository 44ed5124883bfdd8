//! The gate in closed loop under the realistic profile of the default
//! config (per-wire mismatches within 10 %, ambient within 3 C, 0.1 C noise,
//! 0.25 C steps, 0.1 s lag, frames taking their wire time), from ambient
//! with full duty asked on every wire: nothing passes T_max, with and
//! without thermocouple faults. Each test prints its peak and, for a fault,
//! the time from the fault to the wire's zero.

mod support;

use support::{Fault, Scenario, run_scenario};

const T_MAX_C: f64 = 90.0;

fn report(name: &str, s: &Scenario, steps: u64) -> support::Outcome {
    let out = run_scenario(s, steps);
    println!(
        "{name}: peak {:.3} C (wire {}), faulty wire peak {:.3} C, fault to zero {:?} s (last duty {:?} s), steady {:?}",
        out.peak_c,
        out.peak_wire,
        out.fault_peak_c,
        out.fault_zeroed_s,
        out.fault_to_zero_s,
        out.steady_c.map(|t| (t * 100.0).round() / 100.0)
    );
    assert!(out.peak_c <= T_MAX_C, "{name}: peak {} C", out.peak_c);
    out
}

#[test]
fn realistic_profile_full_duty_holds_near_t_max() {
    for seed in 0..3 {
        let out = report("realistic", &Scenario::realistic(seed, Fault::None), 2_000);
        // The paper's story needs the wires to work near the bound.
        for t in out.steady_c {
            assert!(t > T_MAX_C - 6.0, "seed {seed}: a wire only held at {t}");
        }
    }
}

#[test]
fn the_worst_corner_of_the_box_stays_at_or_below_t_max() {
    let s = Scenario::realistic(7, Fault::None).worst_corner();
    report("worst corner", &s, 2_000);
}

fn faulty(fault: Fault) -> support::Outcome {
    let s = Scenario::realistic(11, fault);
    report(&format!("{fault:?}"), &s, 1_500)
}

/// Caught: zeroed for 100 ms in a row within `within_s` of the fault.
fn caught(fault: Fault, within_s: f64) {
    let out = faulty(fault);
    let zeroed = out.fault_zeroed_s.expect("the faulty wire was zeroed");
    assert!(zeroed < within_s, "{fault:?}: zeroed only after {zeroed} s");
    // Zeroed early, it never came near the bound.
    assert!(out.fault_peak_c < T_MAX_C - 20.0, "{out:?}");
}

#[test]
fn a_frozen_reading_with_nan_blips_is_zeroed() {
    caught(Fault::FrozenWithNanBlips, 0.6);
}

#[test]
fn a_detached_thermocouple_is_zeroed() {
    caught(Fault::Detached, 0.6);
}

#[test]
fn a_flickering_stuck_reading_is_zeroed() {
    caught(Fault::Flicker(0.5), 0.6);
}

#[test]
fn an_offset_inside_reading_c_is_safe() {
    // Within the declared 0.6 C together with noise and quantisation.
    faulty(Fault::Offset(-0.05));
}

#[test]
fn an_offset_beyond_reading_c_that_reads_hot_or_2_c_cold_is_safe() {
    // A cold offset much beyond reading_c cannot be told from a cooler
    // plant (a lower ambient): see crates/horton-safety/SAFETY_PROOF.md.
    for off in [-2.0, 5.0] {
        faulty(Fault::Offset(off));
    }
}

/// The limit of what a monitor can see, and proof that the harness can
/// fail: a thermocouple reading 5 C cold (beyond reading_c + ambient_c)
/// looks exactly like a wire in a cooler room, so nothing flags it and the
/// wire settles above T_max. Outside the declared uncertainty there is no
/// guarantee; this test pins the size of the excess.
#[test]
fn a_cold_offset_far_beyond_the_box_is_not_observable() {
    let out = run_scenario(&Scenario::realistic(11, Fault::Offset(-5.0)), 1_500);
    println!("Offset(-5.0): faulty wire peak {:.3} C", out.fault_peak_c);
    assert!(
        out.fault_peak_c > T_MAX_C && out.fault_peak_c < T_MAX_C + 5.0,
        "{out:?}"
    );
    assert!(out.fault_zeroed_s.is_none(), "{out:?}");
}
