//! Sleeping until a subscriber's event, a readable file descriptor (the
//! serial port), a timeout, or SIGINT/SIGTERM. No busy polling.

use crate::{BusError, BusSubscriber, Service, TopicSample};
use iceoryx2::prelude::*;
use iceoryx2::waitset::{WaitSet, WaitSetGuard, WaitSetRunResult};
use iceoryx2_bb_posix::file_descriptor::{FileDescriptor, FileDescriptorBased};
use iceoryx2_bb_posix::file_descriptor_set::SynchronousMultiplexing;
use iceoryx2_bb_posix::signal::SignalHandler;
use std::cell::Cell;
use std::time::Duration;

/// Why a wait returned.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Wake {
    /// Something attached is ready, or the timeout passed: look at inputs and clocks.
    Ready,
    /// SIGINT or SIGTERM: shut down cleanly.
    Stop,
}

/// Whether SIGINT or SIGTERM came (for a loop that sleeps elsewhere than in
/// a [`Waiter`], e.g. on the lockstep clock). The first call installs the
/// handlers, so call it once before sleeping.
pub fn termination_requested() -> bool {
    SignalHandler::termination_requested()
}

/// A file descriptor (not owned) that a [`Waiter`] can sleep on.
#[derive(Debug)]
pub struct WakeFd(FileDescriptor);

impl WakeFd {
    /// Wraps a raw descriptor that stays open while this value lives.
    pub fn new(raw_fd: i32) -> Result<Self, BusError> {
        FileDescriptor::non_owning_new(raw_fd)
            .map(WakeFd)
            .ok_or_else(|| BusError::new(format!("file descriptor {raw_fd} is not open")))
    }
}

impl FileDescriptorBased for WakeFd {
    fn file_descriptor(&self) -> &FileDescriptor {
        &self.0
    }
}
impl SynchronousMultiplexing for WakeFd {}

/// A WaitSet: attach subscribers (and file descriptors) once, then `wait`.
pub struct Waiter {
    waitset: WaitSet<Service>,
}

/// Keeps an attachment alive; detaches when dropped.
pub struct Attachment<'w, 'a> {
    guard: WaitSetGuard<'w, 'a, Service>,
    /// The attached subscriber's count of waiters (none for a file descriptor).
    waiters: Option<&'a Cell<u32>>,
}

impl Drop for Attachment<'_, '_> {
    fn drop(&mut self) {
        if let Some(w) = self.waiters {
            w.set(w.get().saturating_sub(1));
        }
    }
}

impl Waiter {
    pub fn new() -> Result<Self, BusError> {
        let waitset = WaitSetBuilder::new()
            .signal_handling_mode(SignalHandlingMode::HandleTerminationRequests)
            .create::<Service>()
            .map_err(|e| BusError::new(format!("cannot create a WaitSet: {e:?}")))?;
        Ok(Self { waitset })
    }

    /// Wakes the waiter whenever `subscriber`'s topic is notified.
    pub fn attach<'w, 'a, T: TopicSample>(
        &'w self,
        subscriber: &'a BusSubscriber<T>,
    ) -> Result<Attachment<'w, 'a>, BusError> {
        let guard = self
            .waitset
            .attach_notification(&subscriber.listener)
            .map_err(|e| {
                BusError::new(format!(
                    "cannot attach {} to the WaitSet: {e:?}",
                    subscriber.name()
                ))
            })?;
        subscriber.waiters.set(subscriber.waiters.get() + 1);
        Ok(Attachment {
            guard,
            waiters: Some(&subscriber.waiters),
        })
    }

    /// Wakes the waiter whenever `fd` is readable (or hung up).
    pub fn attach_fd<'w, 'a>(&'w self, fd: &'a WakeFd) -> Result<Attachment<'w, 'a>, BusError> {
        let guard = self.waitset.attach_notification(fd).map_err(|e| {
            BusError::new(format!(
                "cannot attach a file descriptor to the WaitSet: {e:?}"
            ))
        })?;
        Ok(Attachment {
            guard,
            waiters: None,
        })
    }

    /// Sleeps until an attachment is ready or `timeout` passes.
    pub fn wait(&self, timeout: Duration) -> Result<Wake, BusError> {
        self.wait_watching(timeout, None).map(|(wake, _)| wake)
    }

    /// [`wait`](Self::wait), and whether `watched` was among the ready
    /// attachments: a loop that wakes for several inputs can then skip the
    /// syscalls of one that did not fire. The attachments are level-triggered,
    /// so an input that becomes ready after the wait returned wakes the next.
    pub fn wait_watching(
        &self,
        timeout: Duration,
        watched: Option<&Attachment<'_, '_>>,
    ) -> Result<(Wake, bool), BusError> {
        // A WaitSet refuses to wait on nothing, and attaching a tick for each
        // wait costs four syscalls (iceoryx2 reads the epoll limit from
        // /proc each time): a waiter used only as a signal-aware sleep
        // (launcher, trajectory player, logger) sleeps in nanosleep, which a
        // signal cuts short as it does epoll_wait.
        if self.waitset.is_empty() {
            return Ok((signal_aware_sleep(timeout), false));
        }
        let mut watched_ready = false;
        let result = self
            .waitset
            .wait_and_process_once_with_timeout(
                |id| {
                    if watched.is_some_and(|a| id.has_event_from(&a.guard)) {
                        watched_ready = true;
                    }
                    CallbackProgression::Continue
                },
                timeout,
            )
            .map_err(|e| BusError::new(format!("WaitSet failed: {e:?}")))?;
        let wake = match result {
            WaitSetRunResult::TerminationRequest => Wake::Stop,
            // `Interrupt` is any EINTR, e.g. the SIGCONT that ends a SIGSTOP
            // (signal(7)): only SIGINT or SIGTERM mean stop; anything else is
            // a spurious wake-up.
            WaitSetRunResult::Interrupt if SignalHandler::termination_requested() => Wake::Stop,
            _ => Wake::Ready,
        };
        Ok((wake, watched_ready))
    }
}

/// Sleeps for `timeout` or until a signal comes; `Stop` for SIGINT/SIGTERM.
/// As with the WaitSet, a signal between the check and the sleep is seen
/// when the sleep ends.
fn signal_aware_sleep(timeout: Duration) -> Wake {
    if SignalHandler::termination_requested() {
        return Wake::Stop;
    }
    let ts = libc::timespec {
        tv_sec: timeout.as_secs().min(i32::MAX as u64) as libc::time_t,
        tv_nsec: libc::c_long::from(timeout.subsec_nanos() as i32),
    };
    // SAFETY: a valid timespec; the remainder is not wanted.
    unsafe { libc::nanosleep(&ts, std::ptr::null_mut()) };
    if SignalHandler::termination_requested() {
        Wake::Stop
    } else {
        Wake::Ready
    }
}
