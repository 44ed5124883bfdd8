//! The control channel from a second terminal to a running `horton up`: a
//! Unix stream socket at `/tmp/horton-run/<ns>/control.sock`, one JSON
//! request line and one JSON reply line per connection. The launcher polls
//! it every tick; the CLI (`horton arm`, `disarm`, `estop`, `swap`) is the client.

use super::state_file;
use serde::{Deserialize, Serialize};
use std::io::{BufRead, BufReader, Write};
use std::os::unix::net::{UnixListener, UnixStream};
use std::path::PathBuf;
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

pub fn socket_path(namespace: &str) -> PathBuf {
    state_file::dir(namespace).join("control.sock")
}

pub struct ControlServer {
    listener: UnixListener,
    path: PathBuf,
}

impl ControlServer {
    /// Binds the namespace's socket (a stale one from a killed launcher is replaced).
    pub fn bind(namespace: &str) -> Result<Self, String> {
        let path = socket_path(namespace);
        std::fs::create_dir_all(state_file::dir(namespace))
            .map_err(|e| format!("cannot create {}: {e}", path.display()))?;
        let _ = std::fs::remove_file(&path);
        let listener = UnixListener::bind(&path)
            .map_err(|e| format!("cannot listen on {}: {e}", path.display()))?;
        listener.set_nonblocking(true).map_err(|e| e.to_string())?;
        Ok(Self { listener, path })
    }

    /// Serves every pending request with `handle`, without blocking when none is.
    pub fn serve_pending(&self, mut handle: impl FnMut(Request) -> Reply) {
        while let Ok((stream, _)) = self.listener.accept() {
            let _ = serve_one(stream, &mut handle);
        }
    }
}

fn serve_one(stream: UnixStream, handle: &mut impl FnMut(Request) -> Reply) -> std::io::Result<()> {
    stream.set_nonblocking(false)?;
    stream.set_read_timeout(Some(Duration::from_secs(1)))?;
    let mut line = String::new();
    BufReader::new(&stream).read_line(&mut line)?;
    let reply = match serde_json::from_str::<Request>(line.trim()) {
        Ok(request) => handle(request),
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
    let path = socket_path(namespace);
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
    fn a_server_answers_a_client() {
        let ns = format!("control_test_{}", std::process::id());
        let server = ControlServer::bind(&ns).unwrap();
        let client = std::thread::spawn({
            let ns = ns.clone();
            move || send(&ns, &Request::Estop)
        });
        let mut seen = None;
        let deadline = std::time::Instant::now() + Duration::from_secs(5);
        while seen.is_none() && std::time::Instant::now() < deadline {
            server.serve_pending(|r| {
                seen = Some(r);
                Reply::ok("stopped")
            });
            std::thread::sleep(Duration::from_millis(5));
        }
        assert_eq!(seen, Some(Request::Estop));
        assert_eq!(client.join().unwrap().unwrap(), Reply::ok("stopped"));
        drop(server);
        assert!(!socket_path(&ns).exists());
        state_file::remove(&ns);
    }
}
