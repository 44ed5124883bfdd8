//! The Zenoh session from `[services.zenoh]`.

use horton_config::ZenohService;
use zenoh::Wait;

fn json(value: serde_json::Value) -> String {
    value.to_string()
}

/// Opens the session: mode, listen and connect endpoints from the config,
/// multicast scouting off (only the peers the config names).
pub fn open(z: &ZenohService) -> Result<zenoh::Session, String> {
    let mut config = zenoh::Config::default();
    let set = |config: &mut zenoh::Config, key: &str, value: String| {
        config
            .insert_json5(key, &value)
            .map_err(|e| format!("zenoh config {key} = {value}: {e}"))
    };
    set(&mut config, "mode", json(z.mode.clone().into()))?;
    set(
        &mut config,
        "listen/endpoints",
        json(z.listen.clone().into()),
    )?;
    set(
        &mut config,
        "connect/endpoints",
        json(z.connect.clone().into()),
    )?;
    set(&mut config, "scouting/multicast/enabled", "false".into())?;
    zenoh::open(config).wait().map_err(|e| {
        format!(
            "cannot open the Zenoh session (services.zenoh listen {:?}, connect {:?}): {e}",
            z.listen, z.connect
        )
    })
}

/// Closes the session, so that peers see it leave at once.
pub fn close(session: zenoh::Session) {
    if let Err(e) = session.close().wait() {
        eprintln!("{}: closing the Zenoh session: {e}", crate::NAME);
    }
}
