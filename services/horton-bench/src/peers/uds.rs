//! The chain over Unix domain stream sockets: each process listens for its
//! upstream, connects to its downstream, and blocks in read(2).

use super::{Hop, PeerArgs, Role, from_bytes};
use anyhow::Context;
use horton_msgs::{PoseCommand, SafeCommand, SensorSample};
use std::io::{ErrorKind, Read, Write};
use std::marker::PhantomData;
use std::os::unix::net::{UnixListener, UnixStream};
use std::path::Path;
use std::time::{Duration, Instant};

struct UdsHop<In, Out> {
    down: UnixStream,
    up: UnixStream,
    buf: Vec<u8>,
    _marker: PhantomData<(In, Out)>,
}

impl<In: Copy, Out: Copy> Hop<In, Out> for UdsHop<In, Out> {
    fn send(&mut self, value: &Out) -> anyhow::Result<()> {
        Ok(self.down.write_all(super::bytes_of(value))?)
    }

    fn recv(&mut self, timeout: Duration) -> anyhow::Result<Option<In>> {
        self.up
            .set_read_timeout(Some(timeout.max(Duration::from_micros(1))))?;
        self.buf.resize(size_of::<In>(), 0);
        match self.up.read_exact(&mut self.buf) {
            Ok(()) => Ok(Some(from_bytes(&self.buf)?)),
            Err(e) if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) => Ok(None),
            Err(e) => Err(e.into()),
        }
    }
}

fn socket(dir: &Path, role: &str) -> std::path::PathBuf {
    dir.join(format!("{role}.sock"))
}

fn open<In: Copy, Out: Copy>(dir: &Path, me: &str, next: &str) -> anyhow::Result<UdsHop<In, Out>> {
    let listener = UnixListener::bind(socket(dir, me))
        .with_context(|| format!("cannot listen on {}", socket(dir, me).display()))?;
    let deadline = Instant::now() + Duration::from_secs(20);
    let down = loop {
        match UnixStream::connect(socket(dir, next)) {
            Ok(s) => break s,
            Err(_) if Instant::now() < deadline => std::thread::sleep(Duration::from_millis(5)),
            Err(e) => return Err(e).context(format!("cannot connect to the {next} peer")),
        }
    };
    let (up, _) = listener.accept()?;
    Ok(UdsHop {
        down,
        up,
        buf: Vec::new(),
        _marker: PhantomData,
    })
}

pub fn run(args: &PeerArgs) -> anyhow::Result<()> {
    let dir = &args.dir;
    match args.role {
        Role::Driver => {
            let mut hop = open::<SafeCommand, SensorSample>(dir, "driver", "controller")?;
            super::run_driver(args, &mut hop)
        }
        Role::Controller => {
            let mut hop = open::<SensorSample, PoseCommand>(dir, "controller", "supervisor")?;
            super::relay(args, &mut hop, super::controller_answer)
        }
        Role::Supervisor => {
            let mut hop = open::<PoseCommand, SafeCommand>(dir, "supervisor", "driver")?;
            super::relay(args, &mut hop, super::supervisor_answer)
        }
    }
}
