//! `horton-hil`: firmware in the loop. The real firmware (firmware/horton.elf,
//! unmodified) runs on a simulated ATmega2560 (libsimavr), paced to the wall
//! clock (or, in a lockstep run, moving the run's clock: src/lockstep.rs);
//! its UART0 is a pseudo-terminal at `<log-dir>/robot.pty` that the
//! driver opens as it would the Mega's /dev/ttyACM0; its ten PWM outputs,
//! read back from the timers, heat the same true plant as horton-sim's
//! (horton-plant, `[[sma]]` and `[sim]` of the config), whose readings feed
//! its MAX31855 (SPI) and bend-sensor (ADC) inputs; the plant's ground truth
//! goes to `<log-dir>/sim_truth.csv` in horton-sim's format.

#[cfg(simavr)]
mod elf;
#[cfg_attr(not(simavr), allow(dead_code))]
mod feed;
#[cfg(simavr)]
mod lockstep;
#[cfg(simavr)]
mod mcu;
#[cfg(simavr)]
mod port_open;
#[cfg(simavr)]
// The robot's end of the link, the same pseudo-terminal as horton-sim's
// (that module belongs to the simulator's binary, so it is included here by
// path rather than copied); only a lockstep run uses its poll-based wait.
#[allow(dead_code)]
#[path = "../../horton-sim/src/shell/pty.rs"]
mod pty;
#[cfg(simavr)]
mod run;

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Parser;

#[derive(Parser, Debug)]
#[cfg_attr(not(simavr), allow(dead_code))]
#[command(
    name = "horton-hil",
    about = "Firmware in the loop: firmware/horton.elf on a simulated ATmega2560, its UART at \
             <log-dir>/robot.pty, its sensors fed by the true plant, the ground truth in \
             <log-dir>/sim_truth.csv"
)]
pub struct Cli {
    /// Where robot.pty and sim_truth.csv go [default: $HORTON_LOG_DIR, else .]
    #[arg(long, value_name = "DIR")]
    log_dir: Option<PathBuf>,
    /// The config file [default: $HORTON_CONFIG, else config/horton.toml]
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// The firmware [default: $HORTON_FIRMWARE, else firmware/horton.elf in
    /// the current directory or beside the workspace of this binary]
    #[arg(long, value_name = "FILE")]
    elf: Option<PathBuf>,
    /// Stop cleanly after this many seconds of wall time
    #[arg(long, value_name = "SECS")]
    duration: Option<f64>,
    /// The MCU runs this many microseconds ahead, then waits for the wall
    /// clock (in a lockstep run: then moves the run's clock)
    #[arg(long, value_name = "US", default_value_t = 500)]
    slice_us: u32,
    /// Do not reset the MCU when another process opens the port (a Mega
    /// with 10 uF between RESET and GND, or its RESET-EN jumper cut)
    #[arg(long)]
    no_reset_on_open: bool,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    #[cfg(simavr)]
    {
        match run::run(cli) {
            Ok(()) => ExitCode::SUCCESS,
            Err((code, why)) => {
                eprintln!("horton-hil: {why}");
                ExitCode::from(code)
            }
        }
    }
    #[cfg(not(simavr))]
    {
        let _ = cli;
        eprintln!(
            "horton-hil: built without libsimavr; install it (apt-get install gcc-avr avr-libc \
             simavr libsimavr-dev libelf-dev) and rebuild"
        );
        ExitCode::from(78)
    }
}
