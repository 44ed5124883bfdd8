//! The Python ctypes mirror (`python/horton_msgs.py`) matches the Rust layout:
//! size, alignment, every field's name and offset, and the type name.

use std::path::Path;
use std::process::Command;

#[test]
fn python_ctypes_mirror_matches_rust_layout() {
    let module = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../python/horton_msgs.py");
    let out = Command::new("python3")
        .arg(&module)
        .output()
        .expect("python3 must be installed to check the ctypes mirror");
    assert!(
        out.status.success(),
        "{} failed: {}",
        module.display(),
        String::from_utf8_lossy(&out.stderr)
    );
    let py: serde_json::Value =
        serde_json::from_slice(&out.stdout).expect("the mirror prints JSON");
    let py = py.as_array().expect("a list of types");

    let rust = horton_msgs::layout::describe();
    assert_eq!(
        py.len(),
        rust.len(),
        "the mirror must describe every type in layout::describe()"
    );
    for ((name, size, fields), p) in rust.iter().zip(py) {
        assert_eq!(p["type_name"], *name, "type name");
        assert_eq!(p["size"], *size, "size of {name}");
        assert_eq!(p["align"], 8, "alignment of {name}");
        let p_fields: Vec<(String, usize)> = p["fields"]
            .as_array()
            .unwrap()
            .iter()
            .map(|f| {
                (
                    f[0].as_str().unwrap().to_string(),
                    f[1].as_u64().unwrap() as usize,
                )
            })
            .collect();
        let r_fields: Vec<(String, usize)> =
            fields.iter().map(|(f, o)| (f.to_string(), *o)).collect();
        assert_eq!(p_fields, r_fields, "fields and offsets of {name}");
    }
}
