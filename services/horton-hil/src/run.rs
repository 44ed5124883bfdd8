//! The harness's loop: run a slice of MCU cycles, integrate the plant under
//! the outputs the firmware held (sampled every 10 us), feed the sensors,
//! wait for the wall clock to reach the slice's end, then exchange bytes
//! with the pty.
//!
//! Time: MCU cycle c is the instant `boot_ns + slip_ns + c / f` on
//! CLOCK_MONOTONIC. A byte the firmware writes to UDR0 at cycle c reaches the
//! host when its stop bit ends, c + one byte time; it is written to the pty
//! at the first slice end at or after that instant (never early, at most a
//! slice late). Bytes read from the pty enter simavr's UART FIFO at the
//! present cycle, and simavr clocks them into the MCU at the UART's baud.
//! A harness that falls behind the wall clock (descheduled: a VM's vCPU
//! stolen by its host for a few ms is common on CI machines) runs slices
//! back to back until it has caught up, at its 2-3x real-time speed: frames
//! reach the host late meanwhile (the driver sees them as old, as they are),
//! and the MCU's clock keeps its anchor, so nothing stays stale after. Only
//! a lag beyond SLIP_AFTER_NS (a harness slower than real time, or a stall
//! that long) makes it say so and re-anchor (slip_ns grows): the plant then
//! has not evolved over the gap, the robot's clock has fallen behind the
//! host's, and a run with slips is not a faithful one.

use std::collections::VecDeque;
use std::fs::OpenOptions;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicI32, Ordering};
use std::sync::mpsc;

use horton_msgs::{LIMB_COUNT, SMA_COUNT};
use horton_plant::{Plant, Sensors};
use horton_protocol::{DELIMITER, Decoder, HostFrame};
use horton_sim::faults::{LineFaults, STREAM_RX, STREAM_TX, SensorFaults};
use horton_sim::link::{LinkChange, LinkMonitor};
use horton_sim::params::{RobotSettings, plant_params};
use horton_sim::truth::{self, TruthRow};

use crate::Cli;
use crate::elf;
use crate::feed::{RxLine, bend_mv, max31855_word};
use crate::lockstep::Stepper;
use crate::mcu::{DutyEvent, Mcu};
use crate::port_open::PortOpens;
use crate::pty::{Pty, Read, Wait};

const F_CPU_HZ: u32 = 16_000_000;
const PTY_LINK: &str = "robot.pty";
const SLIP_AFTER_NS: u64 = 100_000_000;
const REPORT_EVERY_NS: u64 = 5_000_000_000;
const CHUNK_EVERY_NS: u64 = 50_000_000;
/// Data-space addresses of UART0's baud registers (ATmega2560).
const UBRR0_ADDR: u32 = 0xC4;
const UCSR0A_ADDR: u32 = 0xC0;
/// Timer 1's TOP (ICR1): every PWM timer has the same (firmware/src/pwm.c).
const ICR1_ADDR: u32 = 0x86;

type Failure = (u8, String);

static STOP_SIGNAL: AtomicI32 = AtomicI32::new(0);
extern "C" fn on_signal(sig: libc::c_int) {
    STOP_SIGNAL.store(sig, Ordering::SeqCst);
}

fn install_signals() {
    for sig in [libc::SIGTERM, libc::SIGINT] {
        // SAFETY: a handler that only stores an atomic.
        unsafe {
            let mut sa: libc::sigaction = std::mem::zeroed();
            sa.sa_sigaction = on_signal as *const () as libc::sighandler_t;
            libc::sigemptyset(&mut sa.sa_mask);
            libc::sigaction(sig, &sa, std::ptr::null_mut());
        }
    }
}

fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes into the timespec we own.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

fn sleep_until_ns(t: u64) {
    let ts = libc::timespec {
        tv_sec: (t / 1_000_000_000) as libc::time_t,
        tv_nsec: (t % 1_000_000_000) as libc::c_long,
    };
    // SAFETY: an absolute sleep on CLOCK_MONOTONIC; EINTR just returns early.
    unsafe {
        libc::clock_nanosleep(
            libc::CLOCK_MONOTONIC,
            libc::TIMER_ABSTIME,
            &ts,
            std::ptr::null_mut(),
        )
    };
}

/// The firmware's `horton_stats` (firmware/src/main.c), read from SRAM.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct FirmwareStats {
    pub boots: u32,
    pub reset_cause: u8,
    pub rx_ok: u32,
    pub rx_oversize: u32,
    pub rx_malformed: u32,
    pub rx_bad_crc: u32,
    pub rx_bad_version: u32,
    pub rx_overruns: u32,
    pub commands: u32,
    pub hold_expiries: u32,
    pub backstop_trips: u32,
    pub sensor_frames: u32,
    pub frames_skipped: u32,
    pub tx_full: u32,
    /// Protocol 2's own bound (firmware/src/main.c).
    pub model_frames: u32,
    pub model_held: u32,
    pub bound_expiries: u32,
    pub caps_cut: u32,
}

impl FirmwareStats {
    const SIZE: usize = 72;
    fn parse(b: &[u8]) -> Self {
        let w = |o: usize| u32::from_le_bytes(b[o..o + 4].try_into().expect("4 bytes"));
        Self {
            boots: w(0),
            reset_cause: b[4],
            rx_ok: w(8),
            rx_oversize: w(12),
            rx_malformed: w(16),
            rx_bad_crc: w(20),
            rx_bad_version: w(24),
            rx_overruns: w(28),
            commands: w(32),
            hold_expiries: w(36),
            backstop_trips: w(40),
            sensor_frames: w(44),
            frames_skipped: w(48),
            tx_full: w(52),
            model_frames: w(56),
            model_held: w(60),
            bound_expiries: w(64),
            caps_cut: w(68),
        }
    }
    fn line(&self) -> String {
        format!(
            "firmware: boots {} (reset cause {:#04x}), rx ok {}, dropped: bad crc {}, malformed {}, \
             oversize {}, bad version {}, overruns {}; commands {}, hold expiries {}, backstop trips {}, \
             sensor frames {} ({} skipped, {} not sent: tx full); onboard bound: model frames {}, \
             model held {}, caps cut {}, bound expiries {}",
            self.boots,
            self.reset_cause,
            self.rx_ok,
            self.rx_bad_crc,
            self.rx_malformed,
            self.rx_oversize,
            self.rx_bad_version,
            self.rx_overruns,
            self.commands,
            self.hold_expiries,
            self.backstop_trips,
            self.sensor_frames,
            self.frames_skipped,
            self.tx_full,
            self.model_frames,
            self.model_held,
            self.caps_cut,
            self.bound_expiries
        )
    }
}

fn find_elf(cli: Option<PathBuf>) -> PathBuf {
    if let Some(p) = cli {
        return p;
    }
    if let Some(p) = std::env::var_os("HORTON_FIRMWARE").filter(|p| !p.is_empty()) {
        return PathBuf::from(p);
    }
    let here = PathBuf::from("firmware/horton.elf");
    if here.exists() {
        return here;
    }
    // target/<profile>/horton-hil -> the workspace root.
    std::env::current_exe()
        .ok()
        .and_then(|e| Some(e.parent()?.parent()?.parent()?.join("firmware/horton.elf")))
        .filter(|p| p.exists())
        .unwrap_or(here)
}

/// The plant on the MCU's clock, with its ground-truth rows.
struct PlantClock {
    plant: Plant,
    duty: [f32; SMA_COUNT],
    /// Integrated up to this MCU time.
    at_ns: u64,
    next_row_ns: u64,
    step_ns: u64,
    /// Non-zero outputs went all to zero at this MCU cycle (last time).
    zeroed_at_cycle: Option<u64>,
}

struct Timeline {
    boot_ns: u64,
    slip_ns: u64,
    run_start_ns: u64,
}

impl Timeline {
    fn mono_ns(&self, mcu_ns: u64) -> u64 {
        self.boot_ns + self.slip_ns + mcu_ns
    }
    fn time_s(&self, mono_ns: u64) -> f64 {
        (i128::from(mono_ns) - i128::from(self.run_start_ns)) as f64 * 1e-9
    }
}

fn cycles_to_ns(c: u64) -> u64 {
    (u128::from(c) * 1_000_000_000 / u128::from(F_CPU_HZ)) as u64
}
fn ns_to_cycles(ns: u64) -> u64 {
    (u128::from(ns) * u128::from(F_CPU_HZ) / 1_000_000_000) as u64
}

impl PlantClock {
    /// Integrates to `t_ns` (MCU time), emitting a row at each step boundary
    /// before it (`inclusive`: also at it).
    fn advance(&mut self, t_ns: u64, inclusive: bool, tl: &Timeline, rows: &mut Vec<TruthRow>) {
        while self.next_row_ns < t_ns || (inclusive && self.next_row_ns == t_ns) {
            self.step_to(self.next_row_ns, tl);
            let mono = tl.mono_ns(self.next_row_ns);
            rows.push(TruthRow {
                mono_ns: mono,
                time_s: tl.time_s(mono),
                temps_c: self.plant.temps_c(),
                duty: self.plant.applied_duty(),
                angles_deg: self.plant.angles_deg(),
            });
            self.next_row_ns += self.step_ns;
        }
        self.step_to(t_ns, tl);
    }
    fn step_to(&mut self, t_ns: u64, tl: &Timeline) {
        if t_ns > self.at_ns {
            let t_s = tl.time_s(tl.mono_ns(self.at_ns));
            self.plant
                .step(&self.duty, (t_ns - self.at_ns) as f64 * 1e-9, t_s);
            self.at_ns = t_ns;
        }
    }
    fn apply(&mut self, e: &DutyEvent, tl: &Timeline) {
        let was_on = self.duty.iter().any(|&d| d > 0.0);
        self.duty = e.duty.map(|d| d as f32);
        // A zero-length step records the duty as the applied one.
        self.plant
            .step(&self.duty, 0.0, tl.time_s(tl.mono_ns(self.at_ns)));
        if was_on && self.duty.iter().all(|&d| d == 0.0) {
            self.zeroed_at_cycle = Some(e.cycle);
        }
    }
}

pub fn run(cli: Cli) -> Result<(), Failure> {
    let config_path = horton_config::resolve_path(cli.config.as_deref());
    let config = horton_config::load(&config_path).map_err(|e| (2, e.to_string()))?;
    let duration_ns = match cli.duration {
        Some(s) if s.is_finite() && s > 0.0 => Some((s * 1e9) as u64),
        Some(s) => return Err((2, format!("--duration {s}: must be a positive number"))),
        None => None,
    };
    if !(50..=5000).contains(&cli.slice_us) {
        return Err((2, format!("--slice-us {}: must be 50..=5000", cli.slice_us)));
    }
    let log_dir = cli
        .log_dir
        .or_else(|| {
            std::env::var_os("HORTON_LOG_DIR")
                .filter(|d| !d.is_empty())
                .map(PathBuf::from)
        })
        .unwrap_or_else(|| PathBuf::from("."));
    std::fs::create_dir_all(&log_dir)
        .map_err(|e| (1, format!("cannot create {}: {e}", log_dir.display())))?;
    let elf_path = find_elf(cli.elf);
    let elf_bytes = std::fs::read(&elf_path).map_err(|e| {
        (
            1,
            format!(
                "{}: {e} (build the firmware with `make -C firmware`)",
                elf_path.display()
            ),
        )
    })?;
    let stats_sym = elf::data_symbol(&elf_bytes, "horton_stats").ok_or_else(|| {
        (
            1,
            format!(
                "{}: no horton_stats symbol: not the Horton firmware",
                elf_path.display()
            ),
        )
    })?;

    // On the lockstep clock the MCU boots when the run starts, at the epoch.
    let mut stepper = Stepper::from_env().map_err(|e| (1, e))?;
    let boot_ns = match stepper {
        Some(_) => horton_lockstep::EPOCH_NS,
        None => monotonic_ns(),
    };
    let run_start_ns = std::env::var("HORTON_RUN_START_NS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(boot_ns);
    let settings =
        RobotSettings::from_config(&config, run_start_ns, boot_ns).map_err(|e| (1, e))?;
    let params = plant_params(&config);
    let plant = Plant::new(params).map_err(|e| (1, e.to_string()))?;
    let mut sensors = Sensors::new(settings.sensors);
    let mut tx_faults = LineFaults::new(
        settings.bit_flip_rate,
        settings.garbage_rate,
        settings.seed,
        STREAM_TX,
    );
    let mut rx_faults = LineFaults::new(
        settings.bit_flip_rate,
        settings.garbage_rate,
        settings.seed,
        STREAM_RX,
    );
    let mut sensor_faults =
        SensorFaults::new(settings.sensor_faults.clone(), settings.out_of_range_c);
    install_signals();
    // The MCU is paced to the wall clock in 0.5 ms slices: ask for a little
    // more of the CPU than the builds beside it (as root; else it says so).
    // SAFETY: setpriority on this process.
    if unsafe { libc::setpriority(libc::PRIO_PROCESS, 0, -5) } != 0 {
        println!(
            "horton-hil: cannot raise its priority (nice -5); it may fall behind on a busy machine"
        );
    }

    let mut mcu = Mcu::new(&elf_path, F_CPU_HZ).map_err(|e| (1, e))?;
    let pty = Pty::open(&log_dir.join(PTY_LINK))
        .map_err(|e| (1, format!("cannot create the pseudo-terminal: {e}")))?;
    // The board resets when the port opens (DTR), unless told it does not.
    let port_opens = if cli.no_reset_on_open {
        None
    } else {
        match PortOpens::watch(pty.slave_path()) {
            Ok(w) => Some(w),
            Err(e) => {
                println!(
                    "horton-hil: warning: cannot watch {} for opens ({e}): the board will not reset when the port opens",
                    pty.slave_path().display()
                );
                None
            }
        }
    };
    let mut resets_on_open = 0u64;
    let truth_path = log_dir.join(truth::FILE_NAME);
    let (to_writer, writer) = truth_writer(&truth_path)?;

    println!(
        "horton-hil: {} on a simulated ATmega2560 at {} MHz; UART0 on {} ({}); config {}; \
         slice {} us; ground truth {}",
        elf_path.display(),
        F_CPU_HZ / 1_000_000,
        pty.slave_path().display(),
        log_dir.join(PTY_LINK).display(),
        config_path.display(),
        cli.slice_us,
        truth_path.display()
    );
    println!(
        "horton-hil: the firmware's hold and period are compile-time (firmware/src/config.h); \
         the config expects hold {} ms, period {} ms (the driver checks the hello)",
        settings.hello.hold_ms, settings.hello.period_ms
    );
    if tx_faults.is_active() {
        println!(
            "horton-hil: injecting line faults both ways: bit flips {} per byte, garbage {} per frame",
            settings.bit_flip_rate, settings.garbage_rate
        );
    }
    if !settings.sensor_faults.is_empty() {
        println!(
            "horton-hil: {} scripted thermocouple fault(s) ([[sim.faults.sensor]]) on the MAX31855 inputs",
            settings.sensor_faults.len()
        );
    }
    if settings.command_delay_max_ns > 0 || !settings.hold_back_ns.is_empty() {
        println!(
            "horton-hil: warning: [sim.faults] command_delay_max_s and [[sim.faults.hold_back]] are horton-sim's; not injected here"
        );
    }

    let tl_init = Timeline {
        boot_ns,
        slip_ns: 0,
        run_start_ns,
    };
    let mut tl = tl_init;
    let mut pc = PlantClock {
        plant,
        duty: [0.0; SMA_COUNT],
        at_ns: 0,
        next_row_ns: 0,
        step_ns: settings.step_ns,
        zeroed_at_cycle: None,
    };
    let slice_cycles = ns_to_cycles(u64::from(cli.slice_us) * 1000);
    let mut target = 0u64;
    let mut rows: Vec<TruthRow> = Vec::new();
    let mut chunk = String::new();
    let wall_start_ns = monotonic_ns();
    let mut last_chunk_ns = wall_start_ns;
    let mut out_bytes: Vec<(u8, u64)> = Vec::new();
    let mut out_due: VecDeque<(u8, u64)> = VecDeque::new();
    let mut in_queue: VecDeque<u8> = VecDeque::new();
    let mut rx_line = RxLine::new(ns_to_cycles(86_806));
    let mut host_decoder: Decoder<HostFrame> = Decoder::new();
    // The latest valid commands: (MCU cycle their last byte arrives, whether
    // they asked for a duty the PWM shows). A zero is judged against the one
    // in force when it happened (bytes queued at a slice's end arrive in the
    // next): one that asked for duty did not ask for the zero, so the
    // firmware did it, however soon after it came.
    let mut commands: VecDeque<(u64, bool)> = VecDeque::new();
    let mut link = LinkMonitor::default();
    let mut read_buf = [0u8; 1024];
    let mut scratch = Vec::new();
    let mut stats = FirmwareStats::default();
    let mut last_report_ns = wall_start_ns;
    let mut busy_ns = 0u64;
    let (mut slips, mut slipped_ns, mut max_lag_ns, mut late_slices) = (0u64, 0u64, 0u64, 0u64);
    let mut tx_written = 0u64;
    let mut tx_dropped = 0u64;
    let mut need_delimiter = false;

    let stopped = || STOP_SIGNAL.load(Ordering::SeqCst) != 0;
    if let Some(s) = stepper.as_mut() {
        if !s.start(&stopped) {
            println!("horton-hil: stopped before the lockstep run started");
            return Ok(());
        }
        // The epoch, or where a restarted harness finds the run's clock.
        tl.boot_ns = s.now_ns();
    }

    let stop_reason = loop {
        match STOP_SIGNAL.load(Ordering::SeqCst) {
            0 => {}
            libc::SIGTERM => break "SIGTERM".to_string(),
            _ => break "SIGINT".to_string(),
        }
        let now0 = monotonic_ns();
        if duration_ns.is_some_and(|d| now0 >= wall_start_ns + d) {
            break "the end of --duration".to_string();
        }

        // 1. The MCU runs the slice: on the lockstep clock never past a
        // participant's deadline or the run's end (at the end the time
        // stands still until the launcher stops us).
        let mut slice_end = target + slice_cycles;
        if let Some(s) = stepper.as_ref() {
            if s.ended() {
                // The time stands still; what the host still writes is read
                // (and dropped), so that it never blocks on a full pty.
                while let Read::Bytes(_) = pty.read(&mut read_buf) {}
                pty.wait(crate::lockstep::WAIT_SLICE_NS, false);
                continue;
            }
            let limit = ns_to_cycles(s.limit_ns().saturating_sub(tl.mono_ns(0)));
            slice_end = slice_end.min(limit.max(target + 1));
        }
        target = slice_end;
        let t0 = monotonic_ns();
        if !mcu.run_until(target) {
            return Err((
                1,
                format!("the simulated MCU stopped at cycle {}", mcu.cycle()),
            ));
        }
        busy_ns += monotonic_ns() - t0;

        // 2. The plant follows the outputs it held, in order.
        while let Some(e) = mcu.next_duty_event() {
            pc.advance(cycles_to_ns(e.cycle), false, &tl, &mut rows);
            pc.apply(&e, &tl);
        }
        let slice_end_ns = cycles_to_ns(target);
        pc.advance(slice_end_ns, true, &tl, &mut rows);
        for r in rows.drain(..) {
            truth::format_row(&r, &mut chunk);
        }

        // 3. The sensors read the plant as it is now, through the scripted
        // faults active now. A frozen fault's state (its stuck reading, its
        // flicker) advances once per firmware pass, as it does per sample in
        // horton-sim: this slice's copy is kept only if a pass ends (7.).
        let t_s = tl.time_s(tl.mono_ns(slice_end_ns));
        let m = sensors.measure_with(&pc.plant, &sensor_faults.conditions(t_s));
        let mut temps_c = m.temperature_c;
        let mut faults_this_slice = sensor_faults.clone();
        faults_this_slice.apply(t_s, &mut temps_c);
        for (i, t) in temps_c.iter().enumerate() {
            mcu.set_thermocouple(i, max31855_word(*t));
        }
        for j in 0..LIMB_COUNT {
            mcu.set_adc_mv(j, bend_mv(m.tip_angle_deg[j]));
        }

        // 4. What the firmware sent is due when its stop bit ends.
        let baud_div = if mcu.read(UCSR0A_ADDR, 1)[0] & 0x02 != 0 {
            8
        } else {
            16
        };
        let ubrr = u16::from_le_bytes(mcu.read(UBRR0_ADDR, 2).try_into().expect("2 bytes"));
        let byte_cycles = 10 * baud_div * (u64::from(ubrr) + 1);
        rx_line = rx_line.with_byte_cycles(byte_cycles);
        mcu.take_uart(&mut out_bytes);
        for (b, c) in out_bytes.drain(..) {
            out_due.push_back((b, c + byte_cycles));
        }

        // 5. Wait for the wall clock; on the lockstep clock move it instead.
        let deadline = tl.mono_ns(slice_end_ns);
        let now = monotonic_ns();
        if let Some(s) = stepper.as_mut() {
            s.advance_to(deadline, &stopped);
        } else if now > deadline {
            let lag = now - deadline;
            max_lag_ns = max_lag_ns.max(lag);
            if lag > 1_000_000 {
                late_slices += 1;
            }
            if lag > SLIP_AFTER_NS {
                slips += 1;
                slipped_ns += lag;
                tl.slip_ns += lag;
                eprintln!(
                    "horton-hil: cannot keep the MCU in step with real time: {:.1} ms behind at MCU t = {:.3} s; \
                     re-anchored ({} slips, {:.1} ms in all): the plant stood still over the gap",
                    lag as f64 * 1e-6,
                    slice_end_ns as f64 * 1e-9,
                    slips,
                    slipped_ns as f64 * 1e-6
                );
            }
        } else {
            sleep_until_ns(deadline);
        }

        // 6. The port opened: the board resets (DTR) before anything the
        // opener sent arrives; what the old boot had not yet shifted out is
        // lost with it. Then bytes out to the pty, bytes in to the UART.
        resets_on_open += u64::from(reset_if_port_opened(
            port_opens.as_ref(),
            &mut mcu,
            &mut out_bytes,
            &mut out_due,
            &mut stepper,
            slice_end_ns,
        ));
        scratch.clear();
        while let Some(&(b, due)) = out_due.front() {
            if due > target {
                break;
            }
            scratch.push(b);
            out_due.pop_front();
        }
        if !scratch.is_empty() {
            let mut line = Vec::with_capacity(scratch.len() + 8);
            if need_delimiter {
                line.push(DELIMITER);
            }
            tx_faults.receive(&scratch, &mut line);
            let sent = pty.write(&line);
            if let Some(s) = stepper.as_mut() {
                s.on_tx(&line[..sent]);
            }
            need_delimiter = sent < line.len();
            tx_written += sent as u64;
            tx_dropped += (line.len() - sent) as u64;
        }
        // On the lockstep clock the MCU runs on only once the host has
        // answered (the time stands still meanwhile).
        loop {
            while let Read::Bytes(n) = pty.read(&mut read_buf) {
                if let Some(s) = stepper.as_mut() {
                    s.on_rx(&read_buf[..n]);
                }
                let mut got = Vec::with_capacity(n + 8);
                rx_faults.receive(&read_buf[..n], &mut got);
                in_queue.extend(got);
            }
            let Some(wait_ns) = stepper.as_mut().and_then(|s| s.wait_for_host_ns()) else {
                break;
            };
            if stopped() {
                break;
            }
            if let Wait::HangUp = pty.wait(wait_ns, true) {
                pty.wait(1_000_000, false);
            }
            resets_on_open += u64::from(reset_if_port_opened(
                port_opens.as_ref(),
                &mut mcu,
                &mut out_bytes,
                &mut out_due,
                &mut stepper,
                slice_end_ns,
            ));
        }
        while let Some(&b) = in_queue.front() {
            if !mcu.uart_ready() {
                break;
            }
            mcu.uart_send(b);
            in_queue.pop_front();
            let arrives = rx_line.push(mcu.cycle());
            host_decoder.push(&[b]);
            while let Some(f) = host_decoder.next_frame() {
                if let HostFrame::Command(c) = f {
                    // Counts the firmware floors to no PWM tick (below
                    // 10000 / (ICR1 + 1)) ask for nothing.
                    let top =
                        u16::from_le_bytes(mcu.read(ICR1_ADDR, 2).try_into().expect("2 bytes"));
                    let ticks = |d: u16| u64::from(d) * (u64::from(top) + 1) / 10_000;
                    commands.push_back((arrives, c.duty_counts.iter().any(|&d| ticks(d) > 0)));
                    if commands.len() > 64 {
                        commands.pop_front();
                    }
                }
            }
        }

        // 7. What the firmware says about itself.
        let now = monotonic_ns();
        let s = FirmwareStats::parse(&mcu.read(stats_sym.0, FirmwareStats::SIZE));
        // Right after a reset the C runtime has zeroed the stats and main()
        // has not yet written this boot's count and cause: wait for them.
        let written = s.boots != 0 || stats.boots == 0;
        if written && s.boots != stats.boots && stats.boots != 0 {
            println!(
                "horton-hil: the firmware rebooted at MCU t = {:.3} s: boot {}, MCUSR {:#04x}{}",
                slice_end_ns as f64 * 1e-9,
                s.boots,
                s.reset_cause,
                if s.reset_cause & 0x08 != 0 {
                    " (watchdog reset)"
                } else if s.reset_cause & 0x02 != 0 {
                    " (external reset: the port was opened)"
                } else {
                    ""
                }
            );
        }
        // Outputs that went to zero though the command in force asked for
        // duty, or more than 5 ms after it arrived (a command is applied
        // within ~0.2 ms of its last byte): the firmware's hold, horizon,
        // caps or backstop did it.
        let in_force = |z: u64| commands.iter().rev().find(|&&(a, _)| a <= z).copied();
        if let Some(z) = pc.zeroed_at_cycle.take()
            && let Some((a, asked_duty)) = in_force(z)
            && (asked_duty || z > a + ns_to_cycles(5_000_000))
        {
            println!(
                "horton-hil: outputs zeroed by the firmware {:.3} ms (MCU clock) after the last valid \
                 command fully arrived (hold expiries {}, bound expiries {}, backstop trips {})",
                cycles_to_ns(z.saturating_sub(a)) as f64 * 1e-6,
                s.hold_expiries,
                s.bound_expiries,
                s.backstop_trips
            );
        }
        if written {
            if s.sensor_frames != stats.sensor_frames {
                sensor_faults = faults_this_slice;
            }
            stats = s;
        }
        let link_now = stepper.as_ref().map_or(now, Stepper::now_ns);
        match link.update(link_now, host_decoder.stats().frames_ok) {
            Some(LinkChange::Connected) => println!("horton-hil: driver connected"),
            Some(LinkChange::Lost) => {
                println!("horton-hil: link lost (no valid frame from the host for 500 ms)");
                if let Err(e) = pty.release_exclusive() {
                    eprintln!("horton-hil: cannot clear the port's exclusive flag: {e}");
                }
            }
            None => {}
        }
        if now - last_chunk_ns >= CHUNK_EVERY_NS && !chunk.is_empty() {
            last_chunk_ns = now;
            let _ = to_writer.send(std::mem::take(&mut chunk));
        }
        if now - last_report_ns >= REPORT_EVERY_NS {
            last_report_ns = now;
            println!(
                "horton-hil: MCU t = {:.1} s, {:.1}x real time when running; max lag {:.2} ms, {} late slices, {} slips; {}",
                slice_end_ns as f64 * 1e-9,
                slice_end_ns as f64 / busy_ns.max(1) as f64,
                max_lag_ns as f64 * 1e-6,
                late_slices,
                slips,
                stats.line()
            );
        }
    };

    let _ = to_writer.send(std::mem::take(&mut chunk));
    drop(to_writer);
    if let Ok(Err(e)) = writer.join() {
        eprintln!("horton-hil: writing {}: {e}", truth_path.display());
    }
    pty.remove_link();
    let mcu_ns = cycles_to_ns(mcu.cycle());
    let (lost_tx, lost_ev, spi_odd, spi_untimed) = mcu.shim_counts();
    println!(
        "horton-hil: stopped on {stop_reason}: MCU ran {:.3} s in {:.3} s of CPU ({:.1}x real time); \
         max lag behind the wall clock {:.2} ms, {late_slices} slices over 1 ms late, {slips} slips; \
         {tx_written} bytes to the host ({tx_dropped} dropped), {resets_on_open} resets on port open, harness losses: uart {lost_tx}, \
         output samples {lost_ev}, spi {spi_odd}, spi bytes at simavr's 100 us {spi_untimed}",
        mcu_ns as f64 * 1e-9,
        busy_ns as f64 * 1e-9,
        mcu_ns as f64 / busy_ns.max(1) as f64,
        max_lag_ns as f64 * 1e-6,
    );
    println!("horton-hil: {}", stats.line());
    if let Some(s) = &stepper {
        println!("horton-hil: {}", s.summary());
    }
    Ok(())
}

/// The board's reset when a host has opened the port (DTR) since the last
/// look: what the old boot had not yet shifted out is lost with it, and a
/// lockstep run's exchange starts over. Whether it reset.
fn reset_if_port_opened(
    port_opens: Option<&PortOpens>,
    mcu: &mut Mcu,
    out_bytes: &mut Vec<(u8, u64)>,
    out_due: &mut VecDeque<(u8, u64)>,
    stepper: &mut Option<Stepper>,
    at_ns: u64,
) -> bool {
    if port_opens.is_none_or(|w| w.take() == 0) {
        return false;
    }
    mcu.external_reset();
    mcu.take_uart(out_bytes);
    out_bytes.clear();
    out_due.clear();
    if let Some(s) = stepper.as_mut() {
        s.on_board_reset();
    }
    println!(
        "horton-hil: the port was opened: the board resets (DTR) at MCU t = {:.3} s",
        at_ns as f64 * 1e-9
    );
    true
}

type Writer = (
    mpsc::Sender<String>,
    std::thread::JoinHandle<std::io::Result<()>>,
);

/// Appends rows to the ground truth from a thread (a write to the page cache
/// can block for tens of ms; the MCU's pacing cannot wait).
fn truth_writer(path: &Path) -> Result<Writer, Failure> {
    let fail = |e: std::io::Error| (1, format!("cannot open {}: {e}", path.display()));
    let mut file = OpenOptions::new()
        .create(true)
        .append(true)
        .open(path)
        .map_err(fail)?;
    let last = std::fs::read(path).map_err(fail)?.last().copied();
    match truth::append_start(last) {
        truth::AppendStart::Header => writeln!(file, "{}", truth::header()).map_err(fail)?,
        truth::AppendStart::NewLine => writeln!(file).map_err(fail)?,
        truth::AppendStart::Continue => {}
    }
    let (tx, rx) = mpsc::channel::<String>();
    let handle = std::thread::Builder::new()
        .name("truth-writer".into())
        .spawn(move || {
            for chunk in rx {
                file.write_all(chunk.as_bytes())?;
            }
            Ok(())
        })
        .map_err(fail)?;
    Ok((tx, handle))
}
