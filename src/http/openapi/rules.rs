//! Rules the server checks that the derived schemas do not state: fixed-length pairs and
//! triples, non-blank names, the shapes of a correction target and of a prediction's rows. With them
//! a request the schema allows is one the server takes, but for the rules JSON Schema cannot
//! say (one entry per joint of the robot named, `min < max`, a reachable target), which each
//! operation's description lists and which are answered with 422.

use serde_json::{Value, json};

/// A UUID as `POST /api/datasets` and `POST /api/jobs` give them (JSON Schema's `format` is
/// only an annotation to many validators; the pattern is a rule).
pub const UUID: &str =
    "^[0-9a-fA-F]{8}-[0-9a-fA-F]{4}-[0-9a-fA-F]{4}-[0-9a-fA-F]{4}-[0-9a-fA-F]{12}$";

/// A finite number within `limit` in magnitude.
fn number(limit: f64) -> Value {
    json!({ "type": "number", "minimum": -limit, "maximum": limit })
}

/// An array of exactly `n` items of `item`.
fn tuple(n: usize, item: Value) -> Value {
    json!({ "type": "array", "items": item, "minItems": n, "maxItems": n })
}

/// `[min, max]` joint limits in degrees.
fn limit_pair() -> Value {
    tuple(2, number(crate::calib::robots::MAX_ANGLE_DEG))
}

/// A name with something in it besides blanks, at most `max` characters.
fn name(max: usize) -> Value {
    json!({ "type": "string", "minLength": 1, "maxLength": max, "pattern": "\\S" })
}

fn nullable(mut v: Value) -> Value {
    if let Some(t) = v["type"].as_str() {
        v["type"] = json!([t, "null"]);
    }
    v
}

/// Applies the rules to the document's component schemas.
pub fn apply(doc: &mut Value) {
    let s = &mut doc["components"]["schemas"];
    let mm = crate::calib::robots::MAX_LENGTH_MM;
    let deg = crate::calib::robots::MAX_ANGLE_DEG;
    s["RobotRef"]["oneOf"][0] = name(crate::job::request::MAX_NAME_CHARS);
    let robot = &mut s["RobotSpec"]["properties"];
    robot["name"] = name(64);
    robot["limits"]["items"] = limit_pair();
    robot["pulses_per_rev"]["items"] = json!({
        "type": "number", "exclusiveMinimum": 0,
        "maximum": crate::calib::robots::MAX_PULSES_PER_REV
    });
    let plan = &mut s["PlanRequest"]["properties"];
    let described = |v: &Value, mut with: Value| {
        with["description"] = v["description"].clone();
        with
    };
    plan["robot"] = described(
        &plan["robot"],
        json!({ "$ref": "#/components/schemas/RobotRef" }),
    );
    plan["limits"]["additionalProperties"] = limit_pair();
    plan["limits"]["propertyNames"] = json!({ "type": "string", "pattern": "^q([1-9]|1[0-2])$" });
    plan["workspace"] = described(&plan["workspace"], nullable(tuple(3, tuple(2, number(mm)))));
    plan["encoder"] = described(&plan["encoder"], nullable(tuple(3, number(mm))));
    let joints = json!({ "type": "array", "items": number(deg), "minItems": 1,
                         "maxItems": crate::calib::robots::MAX_JOINTS });
    let xyz = |extra: &[&str]| {
        let mut props = serde_json::Map::new();
        let mut required = vec![];
        for f in ["x", "y", "z"] {
            props.insert(f.into(), number(mm));
            required.push(f);
        }
        for f in extra {
            props.insert((*f).into(), number(deg));
            required.push(f);
        }
        props.insert("seed".into(), joints.clone());
        json!({ "type": "object", "properties": props, "required": required,
                "additionalProperties": false })
    };
    s["CorrectRequest"]["properties"]["targets"]["items"] = json!({ "oneOf": [
        { "type": "object", "properties": { "q": joints.clone() }, "required": ["q"],
          "additionalProperties": false,
          "description": "joint values (degrees) for the nominal controller" },
        xyz(&[]),
        xyz(&["rx", "ry", "rz"]),
    ] });
    s["CorrectRequest"]["properties"]["targets"]["minItems"] = json!(1);
    let rows = &mut s["PredictRequest"]["properties"]["joints"];
    *rows = described(
        rows,
        json!({ "type": "array", "items": joints, "minItems": 1,
                "maxItems": crate::job::predict::MAX_PREDICT_ROWS }),
    );
    s["UploadForm"]["additionalProperties"] = json!(false);
    for (schema, field) in [
        ("JobRequest", "dataset_id"),
        ("JobRequest", "validation_dataset_id"),
        ("ValidateRequest", "dataset_id"),
    ] {
        s[schema]["properties"][field]["pattern"] = json!(UUID);
    }
}
