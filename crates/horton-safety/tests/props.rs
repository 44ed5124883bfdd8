//! Property tests of the robust guarantee (issue 7): the gate in closed loop
//! with TRUE plants anywhere in the declared box (its corners and inside),
//! from any temperature at or below `T_max`, a first-order thermocouple
//! lagging up to the declared lag, noise, a constant offset and quantisation
//! within `reading_c`, random link delays up to the horizon, and hostile
//! requests (full, random, bang-bang; NaN and out-of-range values too):
//! the true temperature never exceeds `T_max`, sampled every 0.5 ms.
//!
//! Ten wires per case, each its own plant: `CASES` cases are `10 * CASES`
//! random plants in the suite. The 10^5 is `#[ignore]`d there and
//! `.ci/run` runs it after the suite, split over the cores (about 100 s).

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

/// The 10^5 random plants (10^4 cases of ten wires), split over
/// the machine's cores (each runner draws its own cases): the count is the
/// issue's, the wall time about half on CI's two cores. Not in the suite:
/// beside the system tests it would take both cores from them.
#[test]
#[ignore = "10^5 plants: about 100 s on two cores; .ci/run runs it after the suite"]
fn one_hundred_thousand_plants() {
    const TOTAL_CASES: u32 = 10_000;
    let runners = std::thread::available_parallelism()
        .map_or(1, |n| n.get() as u32)
        .min(4);
    std::thread::scope(|scope| {
        for i in 0..runners {
            let cases = TOTAL_CASES / runners + u32::from(i < TOTAL_CASES % runners);
            scope.spawn(move || {
                let mut runner =
                    proptest::test_runner::TestRunner::new(ProptestConfig::with_cases(cases));
                runner
                    .run(&scenario(), |s| {
                        let out = run_scenario(&s, 1_000);
                        prop_assert!(out.peak_c <= s.t_max_c, "{:?}: peak {}", s, out.peak_c);
                        Ok(())
                    })
                    .unwrap();
            });
        }
    });
}
