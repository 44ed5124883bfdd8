//! Property tests of the robust guarantee (issue 7): the gate in closed loop
//! with TRUE plants anywhere in the declared box (its corners and inside),
//! from any temperature at or below `T_max`, a first-order thermocouple
//! lagging up to the declared lag, noise, a constant offset and quantisation
//! within `reading_c`, random link delays up to the horizon, and hostile
//! requests (full, random, bang-bang; NaN and out-of-range values too):
//! the true temperature never exceeds `T_max`, sampled every 0.5 ms.
//!
//! Ten wires per case, each its own plant: `CASES` cases are `10 * CASES`
//! random plants. The 10^5-plant run is `#[ignore]`d (see the report in
//! crates/horton-safety/SAFETY_PROOF.md for its time).

mod support;

use proptest::prelude::*;
use support::{Scenario, run_scenario};

fn scenario() -> impl Strategy<Value = Scenario> {
    (
        any::<u64>(),
        0.05f64..0.95,
        prop::sample::select(vec![0usize, 1, 2]),
    )
        .prop_map(|(seed, gamma, request_kind)| Scenario::random(seed, gamma, request_kind))
}

const CASES: u32 = 2_000;

proptest! {
    #![proptest_config(ProptestConfig::with_cases(CASES))]

    #[test]
    fn no_plant_in_the_box_passes_t_max(s in scenario()) {
        let out = run_scenario(&s, 1_000);
        prop_assert!(out.peak_c <= s.t_max_c, "{:?}: peak {} C on wire {}", s, out.peak_c, out.peak_wire);
    }
}

/// The 10^5 random plants (10^4 cases of ten wires).
#[test]
#[ignore = "10^5 plants: about a minute in the debug profile; run with --ignored"]
fn one_hundred_thousand_plants() {
    let mut runner = proptest::test_runner::TestRunner::new(ProptestConfig::with_cases(10_000));
    runner
        .run(&scenario(), |s| {
            let out = run_scenario(&s, 1_000);
            prop_assert!(out.peak_c <= s.t_max_c, "{:?}: peak {}", s, out.peak_c);
            Ok(())
        })
        .unwrap();
}
