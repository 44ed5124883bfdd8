# Horton control stack. Install just with `pip install rust-just` (or `cargo install just --locked`).

# Start the whole stack against the simulated robot (pass e.g. --duration 30).
up *ARGS:
    cargo run --release -p horton -- up {{ARGS}}

# Check the supervisor's safety conditions for a config.
verify CONFIG="config/horton.toml":
    cargo run --release -p horton -- verify --config {{CONFIG}}

# Run every test (the same command CI runs), with its set-up (xtask/).
test *ARGS:
    cargo xtask test {{ARGS}}

# Format and lint as CI does.
check:
    cargo fmt --all -- --check
    cargo clippy --workspace --all-targets -- -D warnings

# Operate a running stack from a second terminal.
ps *ARGS:
    cargo run --release -q -p horton -- ps {{ARGS}}

# Fault injection by hand, e.g. `just kill supervisor --signal STOP`.
kill SERVICE *ARGS:
    cargo run --release -q -p horton -- kill {{SERVICE}} {{ARGS}}

# Swap the pose controller, e.g. `just swap python3 python/horton_controller.py`.
swap +CMD:
    cargo run --release -q -p horton -- swap controller -- {{CMD}}

arm:
    cargo run --release -q -p horton -- arm

disarm:
    cargo run --release -q -p horton -- disarm

estop:
    cargo run --release -q -p horton -- estop

# The default scenario against the real firmware under simavr (pass e.g. --duration 30).
hil *ARGS:
    make -C firmware
    cargo run --release -p horton -- up --config config/simavr.toml {{ARGS}}

# The paper's balancing-and-push test (130 s, the push on L3 from 40 to 77 s), then its
# Fig. 4 (fig4.png) and paper.md (the paper's outcomes beside this run's) in runs/paper-<time>/.
# ARGS go to `horton up`, e.g. --let-cpus-sleep.
paper *ARGS:
    #!/usr/bin/env bash
    set -euo pipefail
    dir="runs/paper-$(date -u +%Y%m%dT%H%M%SZ)"
    cargo run --release -p horton -- up --lockstep --duration 130 --log-dir "$dir" {{ARGS}}
    cargo run --release -q -p horton -- plot "$dir/horton.hlog" --out "$dir/fig4.png"
    cargo run --release -q -p horton -- paper "$dir"
