# Horton control stack. Install just with `pip install rust-just` (or `cargo install just --locked`).

# Start the whole stack against the simulated robot (pass e.g. --duration 30).
up *ARGS:
    cargo run --release -p horton -- up {{ARGS}}

# Check the supervisor's safety conditions for a config.
verify CONFIG="config/horton.toml":
    cargo run --release -p horton -- verify --config {{CONFIG}}

# Run every test (the same command CI runs).
test:
    cargo test --workspace

# Format and lint as CI does.
check:
    cargo fmt --all -- --check
    cargo clippy --workspace --all-targets -- -D warnings
