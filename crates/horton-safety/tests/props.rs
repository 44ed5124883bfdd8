//! Property tests of the robust guarantee (issue 7): the gate in closed loop
//! with TRUE plants anywhere in the declared box (its corners and inside),
//! from any temperature at or below `T_max`, a first-order thermocouple
//! lagging up to the declared lag, noise, a constant offset and quantisation
//! within `reading_c`, random link delays up to the horizon, and hostile
//! requests (full, random, bang-bang; NaN and out-of-range values too):
//! the true temperature never exceeds `T_max`, sampled every 0.5 ms.
//!
//! Ten wires per case, each its own plant: `TOTAL_CASES` cases are 10^5
//! random plants, the count, in the suite itself.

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

/// The 10^5 random plants: 10^4 cases of ten wires.
const TOTAL_CASES: u32 = 10_000;

/// Split over the machine's cores (each runner draws its own cases): the
/// count is the issue's, the wall time about 110 s on CI's two cores.
#[test]
fn no_plant_in_the_box_passes_t_max() {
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
                        prop_assert!(
                            out.peak_c <= s.t_max_c,
                            "{:?}: peak {} C on wire {}",
                            s,
                            out.peak_c,
                            out.peak_wire
                        );
                        Ok(())
                    })
                    .unwrap();
            });
        }
    });
}
