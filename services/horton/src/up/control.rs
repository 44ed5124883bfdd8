//! The control channel from a second terminal to a running `horton up`: a
//! Unix stream socket at `<run dir>/control.sock` (`horton_bus::run_state`), one JSON
//! request line and one JSON reply line per connection. Clients are served on
//! their own threads; the launcher's tick takes the requests that have
//! arrived (see `ControlServer`). The CLI (`horton arm`, `disarm`, `estop`, `swap`) is the client.

use super::state_file;
use super::wakeup::Waker;
use serde::{Deserialize, Serialize};
use std::io::{BufRead, BufReader, Write};
use std::os::unix::net::{UnixListener, UnixStream};
use std::path::PathBuf;
use std::sync::mpsc;
use std::time::Duration;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "cmd", rename_all = "snake_case")]
pub enum Request {
    Arm,
    Disarm,
    Estop,
    /// Stop `service` and start `argv` in its place.
    Swap {
        service: String,
        argv: Vec<String>,
    },
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Reply {
    pub ok: bool,
    pub message: String,
}

impl Reply {
    pub fn ok(message: impl Into<String>) -> Self {
        Self {
            ok: true,
            message: message.into(),
        }
    }
    pub fn err(message: impl Into<String>) -> Self {
        Self {
            ok: false,
            message: message.into(),
        }
    }
}

pub fn socket_path(namespace: &str) -> Result<PathBuf, String> {
    Ok(state_file::dir(namespace)
        .map_err(|e| e.to_string())?
        .join("control.sock"))
}

/// One request from a client and the way back to it.
pub struct Pending {
    pub request: Request,
    reply_to: mpsc::Sender<Reply>,
}

impl Pending {
    /// Answers the client (a client that hung up is no error of ours).
    pub fn answer(self, reply: Reply) {
        let _ = self.reply_to.send(reply);
    }
}

/// The listening socket. A thread accepts connections and gives each client
/// its own thread, so that a slow client never holds up the launcher's tick:
/// the tick only takes finished requests from [`ControlServer::try_next`].
pub struct ControlServer {
    requests: mpsc::Receiver<Pending>,
    path: PathBuf,
}

/// How long a client may take to send its request line.
const CLIENT_READ_TIMEOUT: Duration = Duration::from_secs(1);
/// How long a client thread waits for the launcher's answer (a swap waits
/// for the old controller to stop, up to its 3 s grace, then for the new one
/// to stay up for machine::SWAP_SETTLE).
const ANSWER_TIMEOUT: Duration = Duration::from_secs(12);

impl ControlServer {
    /// Binds the namespace's socket (a stale one from a killed launcher is
    /// replaced); `waker` wakes the launcher when a request has arrived.
    pub fn bind(namespace: &str, waker: Waker) -> Result<Self, String> {
        let path = horton_bus::run_state::create_run_dir(namespace)
            .map_err(|e| e.to_string())?
            .join("control.sock");
        let _ = std::fs::remove_file(&path);
        let listener = UnixListener::bind(&path)
            .map_err(|e| format!("cannot listen on {}: {e}", path.display()))?;
        let (tx, requests) = mpsc::channel();
        let waker = std::sync::Arc::new(waker);
        std::thread::Builder::new()
            .name("control-accept".into())
            .spawn(move || {
                for stream in listener.incoming() {
                    let Ok(stream) = stream else { continue };
                    let tx = tx.clone();
                    let waker = waker.clone();
                    let _ = std::thread::Builder::new()
                        .name("control-client".into())
                        .spawn(move || serve_one(stream, &tx, &waker));
                }
            })
            .map_err(|e| format!("cannot start the control thread: {e}"))?;
        Ok(Self { requests, path })
    }

    /// The next request that has fully arrived, without blocking.
    pub fn try_next(&self) -> Option<Pending> {
        self.requests.try_recv().ok()
    }
}

fn serve_one(
    stream: UnixStream,
    requests: &mpsc::Sender<Pending>,
    waker: &Waker,
) -> std::io::Result<()> {
    stream.set_read_timeout(Some(CLIENT_READ_TIMEOUT))?;
    let mut line = String::new();
    BufReader::new(&stream).read_line(&mut line)?;
    let reply = match serde_json::from_str::<Request>(line.trim()) {
        Ok(request) => {
            let (reply_to, answer) = mpsc::channel();
            if requests.send(Pending { request, reply_to }).is_err() {
                return Ok(()); // the launcher is going away
            }
            waker.wake();
            answer
                .recv_timeout(ANSWER_TIMEOUT)
                .unwrap_or_else(|_| Reply::err("the launcher did not answer in time"))
        }
        Err(e) => Reply::err(format!("bad request {:?}: {e}", line.trim())),
    };
    let mut out = serde_json::to_string(&reply).expect("reply serialises");
    out.push('\n');
    (&stream).write_all(out.as_bytes())
}

impl Drop for ControlServer {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.path);
    }
}

/// Sends `request` to the launcher of `namespace` and returns its reply.
pub fn send(namespace: &str, request: &Request) -> Result<Reply, String> {
    let path = socket_path(namespace)?;
    let stream = UnixStream::connect(&path).map_err(|e| {
        format!(
            "no horton up is answering in namespace {namespace} ({}: {e})",
            path.display()
        )
    })?;
    // A swap waits for the old controller to stop (up to a few seconds).
    stream
        .set_read_timeout(Some(Duration::from_secs(15)))
        .map_err(|e| e.to_string())?;
    let mut line = serde_json::to_string(request).expect("request serialises");
    line.push('\n');
    (&stream)
        .write_all(line.as_bytes())
        .map_err(|e| format!("cannot send to {}: {e}", path.display()))?;
    let mut reply = String::new();
    BufReader::new(&stream)
        .read_line(&mut reply)
        .map_err(|e| format!("no reply from the launcher: {e}"))?;
    serde_json::from_str(reply.trim()).map_err(|e| format!("bad reply {reply:?}: {e}"))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::up::wakeup::Wakeup;

    #[test]
    fn requests_round_trip_as_json_lines() {
        for r in [
            Request::Arm,
            Request::Disarm,
            Request::Estop,
            Request::Swap {
                service: "controller".into(),
                argv: vec!["python3".into(), "x.py".into()],
            },
        ] {
            let text = serde_json::to_string(&r).unwrap();
            assert!(!text.contains('\n'));
            assert_eq!(serde_json::from_str::<Request>(&text).unwrap(), r);
        }
        assert_eq!(
            serde_json::to_string(&Request::Estop).unwrap(),
            r#"{"cmd":"estop"}"#
        );
    }

    #[test]
    fn a_silent_client_does_not_hold_up_the_next_one() {
        let ns = format!("control_slow_{}", std::process::id());
        let wakeup = Wakeup::new().unwrap();
        let server = ControlServer::bind(&ns, wakeup.waker().unwrap()).unwrap();
        // Connects and never sends a line.
        let _silent = UnixStream::connect(socket_path(&ns).unwrap()).unwrap();
        let client = std::thread::spawn({
            let ns = ns.clone();
            move || send(&ns, &Request::Arm)
        });
        let started = std::time::Instant::now();
        let pending = loop {
            if let Some(p) = server.try_next() {
                break p;
            }
            assert!(
                started.elapsed() < CLIENT_READ_TIMEOUT,
                "the second client waited behind the silent one"
            );
            std::thread::sleep(Duration::from_millis(1));
        };
        assert_eq!(pending.request, Request::Arm);
        pending.answer(Reply::ok("armed"));
        assert_eq!(client.join().unwrap().unwrap(), Reply::ok("armed"));
        drop(server);
        state_file::remove(&ns);
    }

    #[test]
    fn a_server_answers_a_client_and_wakes_the_launcher_once_the_request_is_queued() {
        let ns = format!("control_test_{}", std::process::id());
        let wakeup = Wakeup::new().unwrap();
        let server = ControlServer::bind(&ns, wakeup.waker().unwrap()).unwrap();
        let client = std::thread::spawn({
            let ns = ns.clone();
            move || send(&ns, &Request::Estop)
        });
        // Sleeps as the launcher does: on the wake-up, not polling the queue.
        let deadline = std::time::Instant::now() + Duration::from_secs(5);
        let pending = loop {
            let mut poll = libc::pollfd {
                fd: wakeup.raw_fd(),
                events: libc::POLLIN,
                revents: 0,
            };
            // SAFETY: one valid pollfd.
            assert_eq!(
                unsafe { libc::poll(&mut poll, 1, 5000) },
                1,
                "no wake-up came"
            );
            wakeup.drain();
            // A child of another test may have woken it (SIGCHLD): look again.
            if let Some(p) = server.try_next() {
                break p;
            }
            assert!(std::time::Instant::now() < deadline, "no request arrived");
        };
        assert_eq!(pending.request, Request::Estop);
        pending.answer(Reply::ok("stopped"));
        assert_eq!(client.join().unwrap().unwrap(), Reply::ok("stopped"));
        drop(server);
        assert!(!socket_path(&ns).unwrap().exists());
        state_file::remove(&ns);
    }
}
