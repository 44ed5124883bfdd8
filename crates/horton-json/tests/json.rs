//! Every topic round-trips through JSON, the typed and the byte paths agree,
//! and each schema accepts its JSON (and refuses what it must).

use horton_json::{
    JsonError, TOPICS, ToJson, examples, sample_bytes, sample_json, sample_size, schema,
    type_name_of_topic,
};
use horton_msgs::{
    ArmState, DriverStats, PoseCommand, SafeCommand, SensorSample, Setpoint, SupervisorState,
};
use serde_json::{Value, json};

/// The bytes of a `#[repr(C)]` sample. Every message type has explicit
/// padding (`_pad`), so there are no uninitialised bytes to read.
fn bytes_of<T: Copy>(value: &T) -> Vec<u8> {
    let size = core::mem::size_of::<T>();
    // SAFETY: T is a plain #[repr(C)] struct of integers and floats with no
    // implicit padding (its size is the sum of its fields'), so every byte is
    // initialised; the slice lives only while `value` is borrowed.
    unsafe { core::slice::from_raw_parts((value as *const T).cast::<u8>(), size).to_vec() }
}

/// A JSON Schema checker for the keywords these schemas use.
fn validate(schema: &Value, value: &Value, path: &str) -> Result<(), String> {
    if let Some(types) = schema.get("type") {
        let names: Vec<&str> = match types {
            Value::String(s) => vec![s.as_str()],
            Value::Array(a) => a.iter().map(|t| t.as_str().unwrap()).collect(),
            other => return Err(format!("{path}: bad type keyword {other}")),
        };
        let ok = names.iter().any(|t| match *t {
            "object" => value.is_object(),
            "array" => value.is_array(),
            "integer" => value.is_u64() || value.is_i64(),
            "number" => value.is_number(),
            "null" => value.is_null(),
            _ => false,
        });
        if !ok {
            return Err(format!("{path}: {value} is not of type {types}"));
        }
    }
    if let (Some(min), Some(v)) = (schema.get("minimum"), value.as_f64())
        && v < min.as_f64().unwrap()
    {
        return Err(format!("{path}: {v} < minimum {min}"));
    }
    if let (Some(max), Some(v)) = (schema.get("maximum"), value.as_u64())
        && v > max.as_u64().unwrap()
    {
        return Err(format!("{path}: {v} > maximum {max}"));
    }
    if let Some(items) = value.as_array() {
        let n = items.len() as u64;
        if schema
            .get("minItems")
            .is_some_and(|m| n < m.as_u64().unwrap())
            || schema
                .get("maxItems")
                .is_some_and(|m| n > m.as_u64().unwrap())
        {
            return Err(format!("{path}: {n} items"));
        }
        if let Some(item_schema) = schema.get("items") {
            for (i, item) in items.iter().enumerate() {
                validate(item_schema, item, &format!("{path}[{i}]"))?;
            }
        }
    }
    if let Some(object) = value.as_object() {
        let properties = schema.get("properties").and_then(Value::as_object);
        for name in schema
            .get("required")
            .and_then(Value::as_array)
            .into_iter()
            .flatten()
        {
            if !object.contains_key(name.as_str().unwrap()) {
                return Err(format!("{path}: required {name} is missing"));
            }
        }
        for (key, field) in object {
            match properties.and_then(|p| p.get(key)) {
                Some(field_schema) => validate(field_schema, field, &format!("{path}.{key}"))?,
                None if schema.get("additionalProperties") == Some(&Value::Bool(false)) => {
                    return Err(format!("{path}: {key} is not allowed"));
                }
                None => {}
            }
        }
    }
    Ok(())
}

#[test]
fn every_topic_round_trips_between_bytes_and_json() {
    let examples = examples();
    assert_eq!(examples.len(), TOPICS.len());
    for (topic, (type_name, value, bytes)) in TOPICS.iter().zip(&examples) {
        assert_eq!(topic.type_name, *type_name);
        assert_eq!(type_name_of_topic(topic.topic), Some(*type_name));
        assert_eq!(Some(bytes.len()), sample_size(type_name));
        let back = sample_json(type_name, bytes).unwrap();
        assert_eq!(&back, value, "{type_name}: bytes -> JSON");
        assert_eq!(
            &sample_bytes(type_name, &back).unwrap(),
            bytes,
            "{type_name}: JSON -> bytes"
        );
        let has_wire_array = back
            .as_object()
            .unwrap()
            .values()
            .any(|v| v.as_array().is_some_and(|a| a.len() == 10));
        assert_eq!(
            back.to_string().contains("null"),
            has_wire_array,
            "{type_name}: the example's NaN (in every wire array) is null"
        );
    }
}

#[test]
fn every_schema_accepts_its_topic_and_refuses_wrong_shapes() {
    for (type_name, value, _) in examples() {
        let schema = schema(type_name).unwrap_or_else(|| panic!("no schema for {type_name}"));
        assert_eq!(schema["$id"], type_name);
        validate(&schema, &value, type_name).unwrap();
        let object = value.as_object().unwrap();
        let properties = schema["properties"].as_object().unwrap();
        let mut schema_fields: Vec<_> = properties.keys().collect();
        let mut json_fields: Vec<_> = object.keys().collect();
        schema_fields.sort();
        json_fields.sort();
        assert_eq!(schema_fields, json_fields, "{type_name}: same fields");
        assert!(
            !json_fields.iter().any(|f| f.starts_with('_')),
            "no _pad fields"
        );

        // The checker can fail: a missing field, a string, a short array, an extra field.
        let first = json_fields[0].clone();
        let mut missing = value.clone();
        missing.as_object_mut().unwrap().remove(&first);
        assert!(validate(&schema, &missing, type_name).is_err());
        let mut wrong = value.clone();
        wrong[&first] = json!("forty");
        assert!(validate(&schema, &wrong, type_name).is_err());
        let mut extra = value.clone();
        extra["_pad"] = json!(0);
        assert!(validate(&schema, &extra, type_name).is_err());
        if let Some((name, _)) = object.iter().find(|(_, v)| v.is_array()) {
            let mut short = value.clone();
            short[name].as_array_mut().unwrap().pop();
            assert!(validate(&schema, &short, type_name).is_err());
            assert!(matches!(
                sample_bytes(type_name, &short),
                Err(JsonError::BadField { .. })
            ));
        }
    }
}

#[test]
fn typed_and_byte_paths_agree_for_every_type() {
    let nan = f32::NAN;
    let sensor = SensorSample {
        seq: 1,
        stamp_ns: u64::MAX - 5,
        mcu_time_us: 77,
        temperature_c: [20.0, 21.5, nan, 23.25, 24.0, 25.0, 26.0, 27.0, 28.0, 89.75],
        angle_deg: [-1.0, 2.0, -3.5, 4.0, f32::INFINITY],
        valid: 0x1f_03ff,
        mcu_seq: 9,
        _pad: 0,
    };
    let setpoint = Setpoint {
        seq: 2,
        stamp_ns: 3,
        angle_deg: [5.0, -5.0, 10.0, 0.0, 0.5],
        _pad: 0,
    };
    let pose = PoseCommand {
        seq: 4,
        stamp_ns: 5,
        sensor_seq: 1,
        duty: [0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0],
    };
    let safe = SafeCommand {
        seq: 6,
        stamp_ns: 7,
        sensor_seq: 1,
        duty: [0.0, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 0.25],
        u_max: [1.0; 10],
        requested: [nan; 10],
        limited: 0b11,
        faults: 1 << 16,
    };
    let stats = DriverStats {
        seq: 8,
        latency_max_ns: 12345,
        link_up: 1,
        ..DriverStats::default()
    };
    let arm = ArmState {
        seq: 10,
        stamp_ns: 11,
        armed: 1,
        estop: 1,
    };
    let mut state = SupervisorState::empty();
    state.seq = 12;
    state.u_max[4] = 0.375;
    state.distrusted = 0b100;
    let cases: Vec<(&str, Value, Vec<u8>)> = vec![
        (TOPICS[0].type_name, sensor.to_json(), bytes_of(&sensor)),
        (TOPICS[1].type_name, setpoint.to_json(), bytes_of(&setpoint)),
        (TOPICS[2].type_name, pose.to_json(), bytes_of(&pose)),
        (TOPICS[3].type_name, safe.to_json(), bytes_of(&safe)),
        (TOPICS[4].type_name, stats.to_json(), bytes_of(&stats)),
        (TOPICS[5].type_name, state.to_json(), bytes_of(&state)),
        (TOPICS[6].type_name, arm.to_json(), bytes_of(&arm)),
    ];
    for (type_name, typed, bytes) in cases {
        assert_eq!(
            sample_json(type_name, &bytes).unwrap(),
            typed,
            "{type_name}"
        );
        validate(&schema(type_name).unwrap(), &typed, type_name).unwrap();
    }
    let json = sensor.to_json();
    assert_eq!(json["stamp_ns"], json!(u64::MAX - 5), "u64 exact");
    assert_eq!(json["temperature_c"][2], Value::Null, "NaN is null");
    assert_eq!(json["angle_deg"][4], Value::Null, "infinity is null");
    assert_eq!(json["temperature_c"][9], json!(89.75));
    assert_eq!(json["valid"], json!(0x1f_03ff));
}

#[test]
fn bad_input_is_named() {
    let err = sample_json("horton.SensorSample.v1", &[0u8; 95]).unwrap_err();
    assert_eq!(
        err,
        JsonError::WrongSize {
            type_name: "horton.SensorSample.v1",
            expected: 96,
            got: 95
        }
    );
    assert!(err.to_string().contains("96"));
    assert!(matches!(
        sample_json("horton.Nope.v1", &[]),
        Err(JsonError::UnknownType(_))
    ));
    assert!(schema("horton.Nope.v1").is_none());
    let err = sample_bytes(
        "horton.ArmState.v1",
        &json!({"seq": 1, "stamp_ns": 2, "armed": -1}),
    )
    .unwrap_err();
    assert!(err.to_string().contains("armed"), "{err}");
}
