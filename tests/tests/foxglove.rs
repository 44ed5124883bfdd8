//! The live Foxglove view (services/horton-foxglove): `horton up` with
//! `[services.foxglove] enabled = true` serves every topic on a WebSocket
//! (the ws-protocol, subprotocol foxglove.sdk.v1). A client in Python (`websockets`,
//! speaking the protocol itself: advertise, subscribe, binary message data)
//! sees every topic advertised with its JSON schema from crates/horton-json
//! and receives sensor samples whose values are those the local bus carried
//! (the logger's recording). Killed, the service is restarted by the
//! launcher (its `[services.foxglove]` restart keys) and serves again.
//! It prints the path's latency and the service's CPU.

use horton_msgs::{SMA_COUNT, SensorSample};
use horton_system_tests::*;
use serde_json::Value;
use std::collections::HashMap;
use std::process::Command;
use std::time::Duration;

/// Connects to argv[1], prints the advertised channels as one JSON line
/// (`advertise ...`), subscribes to all of them and for argv[2] seconds
/// prints each /sensor message as `sensor <CLOCK_MONOTONIC ns> <json>` and
/// a count per topic at the end (`counts {...}`).
const CLIENT: &str = r#"
import json, struct, sys, time
from websockets.sync.client import connect
url, seconds = sys.argv[1], float(sys.argv[2])
with connect(url, subprotocols=["foxglove.sdk.v1"], max_size=None) as ws:
    assert ws.subprotocol == "foxglove.sdk.v1", ws.subprotocol
    channels = {}
    deadline = time.monotonic() + 10
    while len(channels) < 7 and time.monotonic() < deadline:
        msg = ws.recv(timeout=10)
        if isinstance(msg, str):
            m = json.loads(msg)
            if m.get("op") == "advertise":
                for c in m["channels"]:
                    channels[c["id"]] = c
    print("advertise " + json.dumps(list(channels.values())), flush=True)
    subs = [{"id": i, "channelId": cid} for i, cid in enumerate(channels)]
    ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
    topic_of = {s["id"]: channels[s["channelId"]]["topic"] for s in subs}
    counts = {}
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        try:
            msg = ws.recv(timeout=max(0.01, end - time.monotonic()))
        except TimeoutError:
            break
        if isinstance(msg, str):
            continue
        recv_ns = time.clock_gettime_ns(time.CLOCK_MONOTONIC)
        assert msg[0] == 1, f"opcode {msg[0]}"
        sub_id, _log_time = struct.unpack_from("<IQ", msg, 1)
        topic = topic_of[sub_id]
        counts[topic] = counts.get(topic, 0) + 1
        if topic == "/sensor":
            print(f"sensor {recv_ns} {msg[13:].decode()}", flush=True)
    print("counts " + json.dumps(counts), flush=True)
"#;

/// Runs [`CLIENT`] against `url` for `seconds`; its stdout.
fn run_client(url: &str, seconds: &str) -> String {
    let out = Command::new(python3())
        .args(["-c", CLIENT, url, seconds])
        .output()
        .expect("python3");
    let stdout = String::from_utf8_lossy(&out.stdout).to_string();
    assert!(
        out.status.success(),
        "the WebSocket client failed (is `websockets` installed? `cargo xtask setup`):\n{}\n{}",
        stdout.lines().take(5).collect::<Vec<_>>().join("\n"),
        String::from_utf8_lossy(&out.stderr)
    );
    stdout
}

/// The client's /sensor messages: (CLOCK_MONOTONIC at receipt, JSON).
fn sensor_lines(client: &str) -> impl Iterator<Item = (u64, Value)> + '_ {
    client
        .lines()
        .filter_map(|l| l.strip_prefix("sensor "))
        .map(|line| {
            let (recv, json) = line.split_once(' ').expect("sensor <ns> <json>");
            (
                recv.parse().expect("a receipt time"),
                serde_json::from_str(json).expect("a sensor message is JSON"),
            )
        })
}

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .expect("a free port on 127.0.0.1")
}

/// An f32 of the contract as horton-json writes it: a number, or null for NaN.
fn same_f32(json: &Value, want: f32) -> bool {
    match json {
        Value::Null => !want.is_finite(),
        v => v.as_f64().is_some_and(|x| x as f32 == want),
    }
}

fn matches_sample(json: &Value, s: &SensorSample) -> bool {
    json["seq"] == s.seq
        && json["stamp_ns"] == s.stamp_ns
        && json["mcu_time_us"] == s.mcu_time_us
        && json["valid"] == s.valid
        && json["mcu_seq"] == s.mcu_seq
        && (0..SMA_COUNT).all(|i| same_f32(&json["temperature_c"][i], s.temperature_c[i]))
        && (0..s.angle_deg.len()).all(|j| same_f32(&json["angle_deg"][j], s.angle_deg[j]))
}

#[test]
fn a_websocket_client_sees_every_topic_and_the_sensor_samples_the_bus_carried() {
    let _shared = untimed();
    bin_dir();
    let ns = namespace("foxglove");
    let dir = run_dir("foxglove");
    let port = free_port();
    let config = write_config(&dir, &ns, |t| {
        // A restart key of its own, to see the launcher apply it.
        t + &format!(
            "\n[services.foxglove]\nenabled = true\naddress = \"127.0.0.1:{port}\"\nbackoff_s = 0.3\n"
        )
    });
    let up = Up::start(&ns, &dir, &config, &["--duration", "30"]);
    let log_dir = up.log_dir();
    wait_until(
        Duration::from_secs(30),
        "the Foxglove server to start",
        || up.service_log("foxglove").contains("serving ws://"),
    );
    wait_until(Duration::from_secs(30), "the robot to be driven", || {
        last_truth(&log_dir).is_some_and(|r| r.time_s > 1.0 && !all_zero(&r))
    });
    let (pid, _, _) = service_status(&ns, "foxglove").expect("the state file lists foxglove");
    let pid = pid.expect("foxglove runs");

    let url = format!("ws://127.0.0.1:{port}");
    let idle_cpu = cpu_and_age_s(pid);
    let client = run_client(&url, "2.0");
    let busy_cpu = cpu_and_age_s(pid);

    // The launcher restarts it (restart = "always" by default, after its
    // backoff_s) and the new one serves the same address.
    let (_, killed_ns) = signal_service(&ns, "foxglove", libc::SIGKILL);
    let new_pid = wait_restarted(&ns, "foxglove", pid);
    wait_until(
        Duration::from_secs(20),
        "the restarted Foxglove server to serve",
        || up.service_log("foxglove").matches("serving ws://").count() >= 2,
    );
    let again = run_client(&url, "0.5");
    let again_sensor: Vec<Value> = sensor_lines(&again).map(|(_, j)| j).collect();
    assert!(
        !again_sensor.is_empty(),
        "no sensor sample from the restarted server (pid {new_pid}):\n{again}"
    );
    assert!(
        again_sensor
            .iter()
            .all(|j| j["stamp_ns"].as_u64().is_some_and(|t| t > killed_ns)),
        "the restarted server sent a sample stamped before the kill"
    );

    // Every process's CPU over its life, to set the view's share beside the loop's.
    let per_service: Vec<String> = SERVICES
        .iter()
        .chain(&["foxglove"])
        .filter_map(|name| {
            let (pid, _, _) = service_status(&ns, name)?;
            let (cpu, age) = cpu_and_age_s(pid?)?;
            Some(format!("{name} {:.1} %", 100.0 * cpu / age))
        })
        .collect();
    println!(
        "CPU per process over its life (% of one core): {}",
        per_service.join(", ")
    );
    let output = up.interrupt(Duration::from_secs(30));
    let text = describe(&output);
    assert!(output.status.success(), "horton up failed: {text}");
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(
        stdout.contains("horton: foxglove ended (killed by SIGKILL); restarting in 300 ms"),
        "the launcher restarts foxglove after its backoff_s = 0.3: {text}"
    );
    let restarts = summary_restarts(&stdout);
    assert!(
        restarts.contains(&("foxglove".to_string(), 1)),
        "the summary shows foxglove restarted once: {restarts:?}"
    );
    println!(
        "foxglove.log:\n{}",
        std::fs::read_to_string(log_dir.join("foxglove.log")).unwrap_or_default()
    );

    // Every topic advertised, with horton-json's schema.
    let advertised: Vec<Value> = client
        .lines()
        .find_map(|l| l.strip_prefix("advertise "))
        .map(|j| serde_json::from_str(j).unwrap())
        .expect("the client's advertise line");
    for t in horton_json::TOPICS {
        let topic = format!("/{}", t.topic);
        let c = advertised
            .iter()
            .find(|c| c["topic"] == topic.as_str())
            .unwrap_or_else(|| panic!("{topic} is not advertised: {advertised:?}"));
        assert_eq!(c["encoding"], "json", "{topic}");
        assert_eq!(c["schemaName"], t.type_name, "{topic}");
        assert_eq!(c["schemaEncoding"], "jsonschema", "{topic}");
        let schema: Value = serde_json::from_str(c["schema"].as_str().unwrap()).unwrap();
        assert_eq!(
            Some(schema),
            horton_json::schema(t.type_name),
            "{topic}'s schema"
        );
    }
    let counts = client
        .lines()
        .find_map(|l| l.strip_prefix("counts "))
        .expect("counts");
    println!("messages received per topic in 2 s: {counts}");

    // The sensor samples are the bus's, value for value.
    let log = LogData::of_run(&log_dir);
    let logged: HashMap<u64, (u64, &SensorSample)> = log
        .samples
        .iter()
        .filter_map(|(recv, s)| match s {
            horton_log::Sample::Sensor(v) => Some((v.stamp_ns, (*recv, v))),
            _ => None,
        })
        .collect();
    let mut remote_ns = Vec::new();
    let mut local_ns = Vec::new();
    for (recv, json) in sensor_lines(&client).chain(sensor_lines(&again)) {
        let stamp = json["stamp_ns"].as_u64().expect("stamp_ns is an integer");
        let (logger_recv, bus) = logged.get(&stamp).unwrap_or_else(|| {
            panic!("a sensor sample received over the WebSocket is not in the log: {json}")
        });
        assert!(
            matches_sample(&json, bus),
            "sample differs: WebSocket {json}, bus {bus:?}"
        );
        remote_ns.push(recv.saturating_sub(stamp));
        local_ns.push(logger_recv.saturating_sub(stamp));
    }
    // 2 s at the robot's period, less what a loaded machine may lose.
    let period_s = Scenario::load(&config).period_ns as f64 / 1e9;
    let expected = (2.0 / period_s) as usize;
    assert!(
        remote_ns.len() * 2 >= expected,
        "only {} sensor samples in 2 s (expected about {expected})",
        remote_ns.len()
    );
    println!(
        "{}",
        remote_latency_line(
            "WebSocket client (bus + foxglove + python)",
            &remote_ns,
            &local_ns
        )
    );
    if let (Some((cpu0, age0)), Some((cpu1, age1))) = (idle_cpu, busy_cpu) {
        println!(
            "horton-foxglove CPU: {:.1} % of one core while a client subscribed to every topic \
             ({:.2} s in {:.1} s), {:.1} % before with no client ({cpu0:.2} s in {age0:.1} s); load {}",
            100.0 * (cpu1 - cpu0) / (age1 - age0),
            cpu1 - cpu0,
            age1 - age0,
            100.0 * cpu0 / age0,
            std::fs::read_to_string("/proc/loadavg")
                .unwrap_or_default()
                .trim()
        );
    }
    // Other untimed tests may run meanwhile: judge only this run's processes.
    let left = processes_in_namespace(&ns);
    assert!(
        left.is_empty(),
        "processes of namespace {ns} left running: {left:?}"
    );
}
