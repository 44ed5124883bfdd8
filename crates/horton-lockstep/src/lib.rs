//! The virtual clock of a lockstep run (`horton up --lockstep`,
//! docs/ARCHITECTURE.md section 11): one page of a file in the run's log
//! directory, mapped shared by every process of the run. Only the simulator
//! moves the time; every process reads "now" from it through
//! `horton_bus::monotonic_ns()` (horton-sim through its own copy), so that a
//! run takes as long as its computation.
//!
//! Before the simulator starts the run (the pre-run, while the processes
//! start and connect) the clock follows CLOCK_MONOTONIC, offset to end just
//! before [`EPOCH_NS`]; from the start on it is exactly what the simulator
//! wrote: simulated time 0 of every run is [`EPOCH_NS`], so that two runs
//! with the same seed write the same ground truth.
//!
//! Two futex words let processes sleep until something changes:
//! `generation` (the time moved: participants wake) and `ack` (a participant
//! updated its slot: the simulator wakes). A participant with timed work
//! (the trajectory player) keeps its next deadline in a slot, and the
//! simulator hands the host the robot's bytes of a step at or past a
//! deadline only once that deadline is served.

use std::fs::OpenOptions;
use std::io;
use std::path::Path;
use std::sync::OnceLock;
use std::sync::atomic::{AtomicU32, AtomicU64, Ordering};

/// The environment variable the launcher sets for every child: the clock file's path.
pub const CLOCK_ENV: &str = "HORTON_LOCKSTEP_CLOCK";
/// The clock file's name in the run's log directory.
pub const FILE_NAME: &str = "lockstep.clock";
/// Simulated time 0 of every lockstep run, as the clock reads it (10 000 s).
pub const EPOCH_NS: u64 = 10_000_000_000_000;
/// The pre-run's clock starts this long before the epoch (it never reaches it).
pub const PRERUN_SPAN_NS: u64 = 1_000_000_000_000;
/// No limit on how far the simulator may move the time.
pub const NO_LIMIT: u64 = u64::MAX;
/// The longest step the time mover takes (the simulator's truth file and
/// link monitor run per step; a participant's catch-up must cover it).
pub const STEP_MAX_NS: u64 = 50_000_000;

const MAGIC: u64 = u64::from_le_bytes(*b"HRTNLCK1");
const PAGE: usize = 4096;
const OFF_MAGIC: usize = 0;
const OFF_NOW: usize = 8;
const OFF_UNTIL: usize = 16;
const OFF_PRERUN_BASE: usize = 24;
const OFF_GENERATION: usize = 32;
const OFF_ACK: usize = 36;
const OFF_EXPECTED: usize = 40;
const OFF_SLOTS: usize = 64;
const SLOT_BYTES: usize = 16;

/// The processes that take part in the clock, each with a slot.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Slot {
    /// Has timed work: its next deadline is in the slot.
    Trajectory = 0,
    /// Ready once it has heard the launcher's arm state.
    Supervisor = 1,
    /// Ready once it holds a setpoint (the stock controller only).
    Controller = 2,
    /// Ready once it has subscribed to every topic, so that its recording
    /// holds every sample of the run from the first.
    Logger = 3,
}

impl Slot {
    pub const ALL: [Slot; 4] = [
        Slot::Trajectory,
        Slot::Supervisor,
        Slot::Controller,
        Slot::Logger,
    ];

    pub fn bit(self) -> u32 {
        1 << (self as u32)
    }
    pub fn name(self) -> &'static str {
        match self {
            Slot::Trajectory => "trajectory",
            Slot::Supervisor => "supervisor",
            Slot::Controller => "controller",
            Slot::Logger => "logger",
        }
    }
}

/// CLOCK_MONOTONIC nanoseconds, the wall clock every wait is bounded by.
pub fn real_monotonic_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes into the timespec we own.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// A mapped clock file.
pub struct Clock {
    base: *mut u8,
}

// SAFETY: the mapping lives as long as the value and is only accessed
// through atomics.
unsafe impl Send for Clock {}
unsafe impl Sync for Clock {}

impl Drop for Clock {
    fn drop(&mut self) {
        // SAFETY: unmapping the page this value mapped.
        unsafe { libc::munmap(self.base.cast(), PAGE) };
    }
}

impl Clock {
    /// Creates (or replaces) the clock file: pre-run from now, the simulator
    /// stops moving the time at `until_ns`, and starts the run only once the
    /// participants in `expected` (a mask of [`Slot::bit`]) are ready.
    pub fn create(path: &Path, until_ns: u64, expected: u32) -> io::Result<Clock> {
        let tmp = path.with_extension("tmp");
        let file = OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(true)
            .open(&tmp)?;
        file.set_len(PAGE as u64)?;
        let clock = Self::map(&file)?;
        clock.u64_at(OFF_UNTIL).store(until_ns, Ordering::SeqCst);
        clock
            .u64_at(OFF_PRERUN_BASE)
            .store(real_monotonic_ns(), Ordering::SeqCst);
        clock.u32_at(OFF_EXPECTED).store(expected, Ordering::SeqCst);
        clock.u64_at(OFF_MAGIC).store(MAGIC, Ordering::SeqCst);
        std::fs::rename(&tmp, path)?;
        Ok(clock)
    }

    /// Opens the clock file a launcher created.
    pub fn open(path: &Path) -> io::Result<Clock> {
        let file = OpenOptions::new().read(true).write(true).open(path)?;
        if file.metadata()?.len() < PAGE as u64 {
            return Err(io::Error::other(format!(
                "{}: not a lockstep clock (shorter than {PAGE} bytes)",
                path.display()
            )));
        }
        let clock = Self::map(&file)?;
        if clock.u64_at(OFF_MAGIC).load(Ordering::SeqCst) != MAGIC {
            return Err(io::Error::other(format!(
                "{}: not a lockstep clock (bad magic)",
                path.display()
            )));
        }
        Ok(clock)
    }

    fn map(file: &std::fs::File) -> io::Result<Clock> {
        use std::os::fd::AsRawFd;
        // SAFETY: a shared read-write mapping of one page of a file we opened
        // read-write; the fd may be closed afterwards.
        let base = unsafe {
            libc::mmap(
                std::ptr::null_mut(),
                PAGE,
                libc::PROT_READ | libc::PROT_WRITE,
                libc::MAP_SHARED,
                file.as_raw_fd(),
                0,
            )
        };
        if base == libc::MAP_FAILED {
            return Err(io::Error::last_os_error());
        }
        Ok(Clock { base: base.cast() })
    }

    fn u64_at(&self, off: usize) -> &AtomicU64 {
        // SAFETY: `off` is 8-aligned inside the page-aligned mapping, which
        // outlives the reference.
        unsafe { &*self.base.add(off).cast::<AtomicU64>() }
    }
    fn u32_at(&self, off: usize) -> &AtomicU32 {
        // SAFETY: as above, 4-aligned.
        unsafe { &*self.base.add(off).cast::<AtomicU32>() }
    }

    /// Now: the simulator's time once the run has started, else the pre-run's.
    pub fn now_ns(&self) -> u64 {
        match self.u64_at(OFF_NOW).load(Ordering::SeqCst) {
            0 => {
                let base = self.u64_at(OFF_PRERUN_BASE).load(Ordering::SeqCst);
                let since = real_monotonic_ns().saturating_sub(base);
                (EPOCH_NS - PRERUN_SPAN_NS + since).min(EPOCH_NS - 1)
            }
            t => t,
        }
    }

    /// Whether the simulator has started the run (the time is its own).
    pub fn started(&self) -> bool {
        self.u64_at(OFF_NOW).load(Ordering::SeqCst) != 0
    }

    /// The simulator moves the time (never back). It wakes the waiters only
    /// when a ready participant's deadline is due by then: a participant
    /// sleeps through the steps before its deadline instead of waking at
    /// every one for nothing (its slot says when it must wake). A
    /// participant not ready yet waits in slices of wall time, and so sees
    /// the time move at the end of one.
    pub fn set_now(&self, t_ns: u64) {
        self.u64_at(OFF_NOW).fetch_max(t_ns, Ordering::SeqCst);
        self.u32_at(OFF_GENERATION).fetch_add(1, Ordering::SeqCst);
        if self.earliest_due_ns() <= t_ns {
            futex_wake(self.u32_at(OFF_GENERATION));
        }
    }

    /// Where the simulator stops moving the time (the launcher's `--duration`).
    pub fn until_ns(&self) -> u64 {
        self.u64_at(OFF_UNTIL).load(Ordering::SeqCst)
    }

    /// The participants the simulator waits for before it starts the run.
    pub fn expected(&self) -> u32 {
        self.u32_at(OFF_EXPECTED).load(Ordering::SeqCst)
    }

    /// Changes each time the time moves; pass it to [`wait_generation`](Self::wait_generation).
    pub fn generation(&self) -> u32 {
        self.u32_at(OFF_GENERATION).load(Ordering::SeqCst)
    }

    /// Sleeps until the time moves past generation `seen`, or `max_wall_ns`
    /// of wall time (a signal may end it sooner).
    pub fn wait_generation(&self, seen: u32, max_wall_ns: u64) {
        futex_wait(self.u32_at(OFF_GENERATION), seen, max_wall_ns);
    }

    fn slot_due(&self, slot: Slot) -> &AtomicU64 {
        self.u64_at(OFF_SLOTS + slot as usize * SLOT_BYTES)
    }
    fn slot_flag(&self, slot: Slot) -> &AtomicU32 {
        self.u32_at(OFF_SLOTS + slot as usize * SLOT_BYTES + 8)
    }

    /// A participant is ready and has served every deadline before `due_ns`
    /// (its next one; [`NO_LIMIT`] for none); wakes the simulator.
    pub fn report(&self, slot: Slot, due_ns: u64) {
        self.slot_due(slot).store(due_ns, Ordering::SeqCst);
        self.slot_flag(slot).store(1, Ordering::SeqCst);
        self.u32_at(OFF_ACK).fetch_add(1, Ordering::SeqCst);
        futex_wake(self.u32_at(OFF_ACK));
    }

    pub fn is_ready(&self, slot: Slot) -> bool {
        self.slot_flag(slot).load(Ordering::SeqCst) != 0
    }

    /// The expected participants not ready yet.
    pub fn not_ready(&self) -> Vec<Slot> {
        let expected = self.expected();
        Slot::ALL
            .into_iter()
            .filter(|s| expected & s.bit() != 0 && !self.is_ready(*s))
            .collect()
    }

    /// The earliest deadline of a ready participant ([`NO_LIMIT`] if none).
    pub fn earliest_due_ns(&self) -> u64 {
        Slot::ALL
            .into_iter()
            .filter(|s| self.is_ready(*s))
            .map(|s| self.slot_due(s).load(Ordering::SeqCst))
            .min()
            .unwrap_or(NO_LIMIT)
    }

    /// Changes each time a participant reports; pass it to [`wait_ack`](Self::wait_ack).
    pub fn ack(&self) -> u32 {
        self.u32_at(OFF_ACK).load(Ordering::SeqCst)
    }

    /// Sleeps until a participant reports after `seen`, or `max_wall_ns`.
    pub fn wait_ack(&self, seen: u32, max_wall_ns: u64) {
        futex_wait(self.u32_at(OFF_ACK), seen, max_wall_ns);
    }

    /// The time mover's wait before the run: until every expected
    /// participant is ready, `stopped()` says stop, or `grace_ns` of wall
    /// time has passed; it looks at `stopped` at least every `slice_ns`.
    pub fn wait_ready(
        &self,
        grace_ns: u64,
        slice_ns: u64,
        stopped: &dyn Fn() -> bool,
    ) -> Readiness {
        let since = real_monotonic_ns();
        loop {
            if stopped() {
                return Readiness::Stopped;
            }
            let missing = self.not_ready();
            if missing.is_empty() {
                return Readiness::Ready;
            }
            if real_monotonic_ns() - since >= grace_ns {
                return Readiness::TimedOut(missing);
            }
            let seen = self.ack();
            if self.not_ready().len() == missing.len() {
                self.wait_ack(seen, slice_ns);
            }
        }
    }
}

/// How [`Clock::wait_ready`] ended.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Readiness {
    Ready,
    Stopped,
    /// The grace ran out; these were still not ready.
    TimedOut(Vec<Slot>),
}

impl Readiness {
    /// What the time mover `who` says when the grace of `grace_ns` ran out.
    pub fn late_warning(&self, who: &str, grace_ns: u64) -> Option<String> {
        let Readiness::TimedOut(missing) = self else {
            return None;
        };
        let names: Vec<_> = missing.iter().map(|s| s.name()).collect();
        Some(format!(
            "{who}: lockstep: {} not ready after {} s; starting the run anyway",
            names.join(", "),
            grace_ns / 1_000_000_000
        ))
    }
}

fn futex_wait(word: &AtomicU32, seen: u32, timeout_ns: u64) {
    let ts = libc::timespec {
        tv_sec: (timeout_ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (timeout_ns % 1_000_000_000) as libc::c_long,
    };
    // SAFETY: FUTEX_WAIT on a word of a shared mapping (not PRIVATE: other
    // processes wake it) with a relative timeout we own. Returns at once if
    // the word is no longer `seen`; EINTR and ETIMEDOUT just return.
    unsafe {
        libc::syscall(
            libc::SYS_futex,
            word.as_ptr(),
            libc::FUTEX_WAIT,
            seen,
            &ts as *const libc::timespec,
            std::ptr::null::<u32>(),
            0u32,
        )
    };
}

fn futex_wake(word: &AtomicU32) {
    // SAFETY: FUTEX_WAKE of every waiter on a word of a shared mapping.
    unsafe {
        libc::syscall(
            libc::SYS_futex,
            word.as_ptr(),
            libc::FUTEX_WAKE,
            i32::MAX,
            std::ptr::null::<libc::timespec>(),
            std::ptr::null::<u32>(),
            0u32,
        )
    };
}

static GLOBAL: OnceLock<Option<Clock>> = OnceLock::new();

/// This process's lockstep clock: the file `$HORTON_LOCKSTEP_CLOCK` names
/// (opened on first use), or the one [`install`]ed; `None` in a real-time run.
///
/// Panics if the variable names a file that is not a clock: a process of a
/// lockstep run on the wall clock would silently break the run.
pub fn global() -> Option<&'static Clock> {
    GLOBAL
        .get_or_init(|| {
            let path = std::env::var_os(CLOCK_ENV).filter(|p| !p.is_empty())?;
            match Clock::open(Path::new(&path)) {
                Ok(c) => Some(c),
                Err(e) => panic!(
                    "${CLOCK_ENV} = {}: cannot open the lockstep clock: {e}",
                    Path::new(&path).display()
                ),
            }
        })
        .as_ref()
}

/// Makes `clock` this process's clock (the launcher, which created it).
/// Fails if the clock was already read.
pub fn install(clock: Clock) -> Result<(), String> {
    GLOBAL
        .set(Some(clock))
        .map_err(|_| "the clock was read before the lockstep clock was installed".to_string())
}

/// Now: the lockstep clock's time in a lockstep run, else CLOCK_MONOTONIC.
pub fn now_ns() -> u64 {
    match global() {
        Some(c) => c.now_ns(),
        None => real_monotonic_ns(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn temp(name: &str) -> std::path::PathBuf {
        let dir =
            std::env::temp_dir().join(format!("horton-lockstep-{}-{name}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        dir.join(FILE_NAME)
    }

    #[test]
    fn pre_run_follows_the_wall_clock_below_the_epoch_then_the_simulator_owns_the_time() {
        let path = temp("prerun");
        let a = Clock::create(&path, EPOCH_NS + 5, Slot::Trajectory.bit()).unwrap();
        let b = Clock::open(&path).unwrap();
        let t0 = b.now_ns();
        assert!((EPOCH_NS - PRERUN_SPAN_NS..EPOCH_NS).contains(&t0), "{t0}");
        std::thread::sleep(std::time::Duration::from_millis(5));
        let t1 = b.now_ns();
        assert!(
            t1 >= t0 + 4_000_000 && t1 < EPOCH_NS,
            "pre-run follows the wall clock"
        );
        assert!(!b.started());
        assert_eq!((b.until_ns(), b.expected()), (EPOCH_NS + 5, 1));
        let g = b.generation();
        a.set_now(EPOCH_NS);
        assert!(b.started());
        assert_eq!(b.now_ns(), EPOCH_NS);
        assert_ne!(b.generation(), g);
        std::thread::sleep(std::time::Duration::from_millis(2));
        assert_eq!(
            b.now_ns(),
            EPOCH_NS,
            "the time stands still until the simulator moves it"
        );
        a.set_now(EPOCH_NS - 1);
        assert_eq!(b.now_ns(), EPOCH_NS, "never back");
    }

    #[test]
    fn slots_report_readiness_and_deadlines_and_waits_end_on_change() {
        let path = temp("slots");
        let sim = Clock::create(
            &path,
            NO_LIMIT,
            Slot::Trajectory.bit() | Slot::Supervisor.bit(),
        )
        .unwrap();
        let part = Clock::open(&path).unwrap();
        assert_eq!(sim.not_ready(), vec![Slot::Trajectory, Slot::Supervisor]);
        assert_eq!(sim.earliest_due_ns(), NO_LIMIT);
        let seen = sim.ack();
        let waiter = std::thread::spawn(move || {
            let t = real_monotonic_ns();
            sim.wait_ack(seen, 5_000_000_000);
            (sim, real_monotonic_ns() - t)
        });
        std::thread::sleep(std::time::Duration::from_millis(20));
        part.report(Slot::Trajectory, EPOCH_NS + 20);
        let (sim, waited) = waiter.join().unwrap();
        assert!(
            waited < 2_000_000_000,
            "the report woke the waiter: {waited} ns"
        );
        assert_eq!(sim.not_ready(), vec![Slot::Supervisor]);
        part.report(Slot::Supervisor, NO_LIMIT);
        assert!(sim.not_ready().is_empty());
        assert_eq!(sim.earliest_due_ns(), EPOCH_NS + 20);
        // A wait on a generation already past returns at once.
        let g = part.generation();
        sim.set_now(EPOCH_NS);
        let t = real_monotonic_ns();
        part.wait_generation(g, 5_000_000_000);
        assert!(real_monotonic_ns() - t < 1_000_000_000);
    }

    #[test]
    fn a_participant_sleeps_through_steps_before_its_deadline_and_wakes_at_it() {
        let path = temp("due");
        let sim = Clock::create(&path, NO_LIMIT, Slot::Trajectory.bit()).unwrap();
        let part = Clock::open(&path).unwrap();
        sim.set_now(EPOCH_NS);
        part.report(Slot::Trajectory, EPOCH_NS + 20);
        let seen = part.generation();
        let (tid_tx, tid_rx) = std::sync::mpsc::channel();
        let sleeper = std::thread::spawn(move || {
            // SAFETY: gettid has no preconditions.
            tid_tx.send(unsafe { libc::gettid() }).unwrap();
            let t = real_monotonic_ns();
            part.wait_generation(seen, 10_000_000_000);
            real_monotonic_ns() - t
        });
        // Step only once the participant sleeps (else the wait sees the
        // moved generation and returns at once, as it must).
        let tid = tid_rx.recv().unwrap();
        let stat = format!("/proc/self/task/{tid}/stat");
        let asleep_by = real_monotonic_ns() + 5_000_000_000;
        while !std::fs::read_to_string(&stat).is_ok_and(|s| {
            s.rsplit(')')
                .next()
                .is_some_and(|r| r.trim_start().starts_with('S'))
        }) {
            assert!(
                real_monotonic_ns() < asleep_by,
                "the participant thread never went to sleep"
            );
            std::thread::yield_now();
        }
        sim.set_now(EPOCH_NS + 10);
        std::thread::sleep(std::time::Duration::from_millis(300));
        assert!(
            !sleeper.is_finished(),
            "a step before the deadline woke the participant"
        );
        sim.set_now(EPOCH_NS + 20);
        let waited = sleeper.join().unwrap();
        assert!(
            waited < 5_000_000_000,
            "the step reaching the deadline did not wake the participant ({waited} ns)"
        );
    }

    #[test]
    fn a_file_that_is_not_a_clock_is_refused() {
        let path = temp("bad");
        std::fs::write(&path, vec![0u8; PAGE]).unwrap();
        let e = Clock::open(&path).err().unwrap().to_string();
        assert!(e.contains("bad magic"), "{e}");
        std::fs::write(&path, b"short").unwrap();
        assert!(Clock::open(&path).is_err());
    }
}
