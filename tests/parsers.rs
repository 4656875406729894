//! Property tests: no input panics the trajectory, config or model-file parsers; each either
//! parses or returns an input error naming its file.

use excavator_rl::config::Config;
use excavator_rl::sim::ExcavatorParams;
use excavator_rl::store::policy::{load_policy, migrate_v1};
use excavator_rl::task::traj::Trajectory;
use proptest::prelude::*;

/// Lines that look like trajectory rows: numbers of every size, words, empty fields.
fn csv_field() -> impl Strategy<Value = String> {
    prop_oneof![
        any::<f64>().prop_map(|x| x.to_string()),
        (-10.0f64..10.0).prop_map(|x| format!("{x:.3}")),
        "[a-z]{0,5}",
        Just(String::new()),
        Just("1e308".to_string()),
        Just("nan".to_string()),
    ]
}

fn csv_text() -> impl Strategy<Value = String> {
    let row = prop::collection::vec(csv_field(), 0..6).prop_map(|f| f.join(","));
    (prop_oneof![Just("t,x,y,z".to_string()), "[a-z,]{0,12}"], prop::collection::vec(row, 0..12))
        .prop_map(|(h, rows)| format!("{h}\n{}\n", rows.join("\n")))
}

/// TOML-ish text: real keys with random values, random keys, broken syntax.
fn config_text() -> impl Strategy<Value = String> {
    let key = prop_oneof![
        Just("[env]\ncontrol_dt_s"),
        Just("[actuator]\ndead_time_s"),
        Just("[actuator]\nsubsteps"),
        Just("[agent]\nactor_hidden"),
        Just("[train]\nbuffer_size"),
        Just("[env.obs]\nfeatures"),
        Just("[eval]\nsettle_s"),
        Just("base"),
        Just("[x]\ny"),
    ];
    let value = prop_oneof![
        any::<i64>().prop_map(|x| x.to_string()),
        any::<f64>().prop_map(|x| format!("{x:?}")),
        Just("[1, 100000, 0]".to_string()),
        Just("[\"tip\", \"tip\"]".to_string()),
        "\"[a-z./]{0,8}\"",
        "[\\[\\]{}=\"a-z0-9]{0,10}",
    ];
    prop::collection::vec((key, value), 0..4)
        .prop_map(|kv| kv.into_iter().map(|(k, v)| format!("{k} = {v}\n")).collect::<String>())
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 512, ..ProptestConfig::default() })]

    #[test]
    fn trajectories_parse_or_name_the_file(text in csv_text()) {
        if let Err(e) = Trajectory::parse("p.csv", &text, &ExcavatorParams::default()) {
            let msg = e.to_string();
            prop_assert!(msg.starts_with("p.csv:"), "{}", msg);
        }
    }

    #[test]
    fn configs_parse_or_name_the_file(text in config_text()) {
        if let Err(e) = Config::parse("c.toml", &text) {
            let msg = e.to_string();
            prop_assert!(msg.starts_with("c.toml:"), "{}", msg);
        }
        // the v1 migration of a model file's config never panics either
        let _ = migrate_v1(&text);
    }

    #[test]
    fn model_files_load_or_name_the_file(bytes in prop::collection::vec(any::<u8>(), 0..256), header in 0u64..300) {
        // a safetensors header length, then random bytes (often a JSON start)
        let mut file = header.to_le_bytes().to_vec();
        file.extend(b"{\"__metadata__\":{");
        file.extend(bytes);
        let path = std::env::temp_dir().join(format!("exrl-prop-{}.safetensors", std::process::id()));
        std::fs::write(&path, &file).unwrap();
        if let Err(e) = load_policy(&path) {
            prop_assert!(e.to_string().contains("exrl-prop-"), "{}", e);
        }
    }
}

/// A real policy file with each metadata value replaced by hostile text loads or is refused
/// by name.
#[test]
fn corrupted_metadata_of_a_real_model_is_refused_by_name() {
    let src = concat!(env!("CARGO_MANIFEST_DIR"), "/models/td3_independent.safetensors");
    let bytes = std::fs::read(src).unwrap();
    let n = u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
    let header: serde_json::Value = serde_json::from_slice(&bytes[8..8 + n]).unwrap();
    let keys: Vec<String> = header["__metadata__"].as_object().unwrap().keys().cloned().collect();
    let dir = std::env::temp_dir().join(format!("exrl-meta-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    for key in &keys {
        for bad in ["", "x", "-1", "99999999999999999999", "[env]\nbogus = 1", "excavator-rl/policy-v9"] {
            let mut h = header.clone();
            h["__metadata__"][key] = serde_json::Value::String(bad.to_string());
            let mut json = serde_json::to_vec(&h).unwrap();
            while !(json.len() + 8).is_multiple_of(8) {
                json.push(b' ');
            }
            let mut file = (json.len() as u64).to_le_bytes().to_vec();
            file.extend(&json);
            file.extend(&bytes[8 + n..]);
            let path = dir.join(format!("{key}.safetensors"));
            std::fs::write(&path, &file).unwrap();
            match load_policy(&path) {
                Ok(_) => assert!(["action"].contains(&key.as_str()), "{key} = {bad:?} was accepted"),
                Err(e) => assert!(e.to_string().contains(&format!("{key}.safetensors")), "{e}"),
            }
        }
    }
    std::fs::remove_dir_all(&dir).unwrap();
}
