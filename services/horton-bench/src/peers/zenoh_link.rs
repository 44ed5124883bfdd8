//! The chain over Zenoh: three peer-mode sessions on loopback TCP, each
//! listening on its own port and connecting to the other two (no
//! multicast scouting), express publishers (no batching delay), FIFO
//! subscribers read with a blocking recv. With `shm`, samples are written
//! into Zenoh shared-memory buffers and only their descriptors cross TCP.

use super::{Hop, PeerArgs, Role, from_bytes};
use anyhow::anyhow;
use horton_msgs::{PoseCommand, SafeCommand, SensorSample};
use std::marker::PhantomData;
use std::time::Duration;
use zenoh::Wait;
use zenoh::handlers::FifoChannelHandler;
use zenoh::pubsub::{Publisher, Subscriber};
use zenoh::sample::Sample;
use zenoh::shm::{
    BlockOn, GarbageCollect, PosixShmProviderBackend, ShmProvider, ShmProviderBuilder,
};

struct ZenohHop<'a, In, Out> {
    publisher: Publisher<'a>,
    subscriber: Subscriber<FifoChannelHandler<Sample>>,
    shm: Option<ShmProvider<PosixShmProviderBackend>>,
    _marker: PhantomData<(In, Out)>,
}

fn zerr(e: zenoh::Error) -> anyhow::Error {
    anyhow!("zenoh: {e}")
}

impl<In: Copy, Out: Copy> Hop<In, Out> for ZenohHop<'_, In, Out> {
    fn send(&mut self, value: &Out) -> anyhow::Result<()> {
        let bytes = super::bytes_of(value);
        match &self.shm {
            Some(provider) => {
                let mut buf = provider
                    .alloc(bytes.len())
                    .with_policy::<BlockOn<GarbageCollect>>()
                    .wait()
                    .map_err(|e| anyhow!("zenoh shm alloc: {e:?}"))?;
                buf[..].copy_from_slice(bytes);
                self.publisher.put(buf).wait().map_err(zerr)
            }
            None => self.publisher.put(bytes.to_vec()).wait().map_err(zerr),
        }
    }

    fn recv(&mut self, timeout: Duration) -> anyhow::Result<Option<In>> {
        match self.subscriber.recv_timeout(timeout) {
            Ok(Some(sample)) => Ok(Some(from_bytes(&sample.payload().to_bytes())?)),
            Ok(None) => Ok(None),
            Err(e) => Err(zerr(e)),
        }
    }
}

fn endpoint(tag: u32, i: usize) -> String {
    // Three ports per chain, away from Zenoh's default 7447.
    let base = 20_000 + (tag % 14_000) * 3;
    format!("tcp/127.0.0.1:{}", base as usize + i)
}

fn open<'a, In: Copy, Out: Copy>(
    session: &'a zenoh::Session,
    args: &PeerArgs,
    shm: bool,
    input: &str,
    output: &str,
) -> anyhow::Result<ZenohHop<'a, In, Out>> {
    let key = |topic: &str| format!("hbench/{}/{topic}", args.tag);
    let publisher = session
        .declare_publisher(key(output))
        .express(true)
        .wait()
        .map_err(zerr)?;
    let subscriber = session
        .declare_subscriber(key(input))
        .wait()
        .map_err(zerr)?;
    let shm = if shm {
        Some(
            ShmProviderBuilder::default_backend(64 * 1024)
                .wait()
                .map_err(|e| anyhow!("zenoh shm provider: {e}"))?,
        )
    } else {
        None
    };
    Ok(ZenohHop {
        publisher,
        subscriber,
        shm,
        _marker: PhantomData,
    })
}

pub fn run(args: &PeerArgs, shm: bool) -> anyhow::Result<()> {
    let me = args.role as usize;
    let mut config = zenoh::Config::default();
    let set = |config: &mut zenoh::Config, key: &str, value: String| {
        config
            .insert_json5(key, &value)
            .map_err(|e| anyhow!("zenoh config {key}: {e}"))
    };
    set(&mut config, "mode", "\"peer\"".into())?;
    set(
        &mut config,
        "listen/endpoints",
        format!("[\"{}\"]", endpoint(args.tag, me)),
    )?;
    let others: Vec<String> = (0..super::Role::ALL.len())
        .filter(|&i| i != me)
        .map(|i| format!("\"{}\"", endpoint(args.tag, i)))
        .collect();
    set(
        &mut config,
        "connect/endpoints",
        format!("[{}]", others.join(",")),
    )?;
    set(&mut config, "scouting/multicast/enabled", "false".into())?;
    set(
        &mut config,
        "transport/shared_memory/enabled",
        shm.to_string(),
    )?;
    if shm {
        set(
            &mut config,
            "transport/shared_memory/mode",
            "\"init\"".into(),
        )?;
    }
    let session = zenoh::open(config).wait().map_err(zerr)?;
    let result = match args.role {
        Role::Driver => {
            let mut hop =
                open::<SafeCommand, SensorSample>(&session, args, shm, "safe_cmd", "sensor")?;
            super::run_driver(args, &mut hop)
        }
        Role::Controller => {
            let mut hop =
                open::<SensorSample, PoseCommand>(&session, args, shm, "sensor", "pose_cmd")?;
            super::relay(args, &mut hop, super::controller_answer)
        }
        Role::Supervisor => {
            let mut hop =
                open::<PoseCommand, SafeCommand>(&session, args, shm, "pose_cmd", "safe_cmd")?;
            super::relay(args, &mut hop, super::supervisor_answer)
        }
    };
    let _ = session.close().wait();
    result
}
