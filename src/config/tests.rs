//! Tests of config loading: presets, base chains, overrides, validation messages and the
//! reference page docs/config.md.

use super::*;

fn err(text: &str) -> String {
    Config::parse("c.toml", text).unwrap_err().to_string()
}

#[test]
fn every_preset_loads_and_validates() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("configs");
    let mut n = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "toml") {
            let text = std::fs::read_to_string(&path).unwrap();
            assert!(text.starts_with('#'), "{}: a preset says what it is for", path.display());
            Config::load(&path).unwrap_or_else(|e| panic!("{e}"));
            n += 1;
        }
    }
    assert!(n >= 10, "{n} presets");
}

/// docs/config.md lists every key with the code's default: a file setting a key to its
/// documented default parses to the default config, and no key of the code is missing.
#[test]
fn reference_doc_matches_the_code() {
    let doc = include_str!("../../docs/config.md");
    let keys = doc.split("## Keys").nth(1).and_then(|s| s.split("\n## ").next()).expect("a Keys section");
    let mut documented = Vec::new();
    for row in keys.lines().filter(|l| l.starts_with("| `")) {
        let cells: Vec<&str> = row.split(" | ").collect();
        let key = cells[0].trim_start_matches("| `").trim_end_matches('`');
        let (section, name) = key.rsplit_once('.').expect("section.key");
        let value = if cells[1] == "none" { "1.0" } else { cells[1] };
        let text = format!("[{section}]\n{name} = {value}\n");
        let cfg = Config::parse("doc.toml", &text).unwrap_or_else(|e| panic!("{key}: {e}"));
        if cells[1] != "none" {
            assert_eq!(cfg, Config::default(), "{key}: the documented default {} is not the code's", cells[1]);
        }
        documented.push(key.to_string());
    }
    fn leaves(t: &toml::Table, prefix: &str, out: &mut Vec<String>) {
        for (k, v) in t {
            match v {
                toml::Value::Table(sub) => leaves(sub, &format!("{prefix}{k}."), out),
                _ => out.push(format!("{prefix}{k}")),
            }
        }
    }
    let mut code = Vec::new();
    leaves(&toml::from_str(&Config::default().to_toml()).unwrap(), "", &mut code);
    for key in &code {
        assert!(documented.contains(key), "docs/config.md does not document `{key}`");
    }
    // + lr_end_factor and actor_output_init (none)
    assert_eq!(documented.len(), code.len() + 2, "documented keys: {documented:?}");
}

/// The embedded presets are the files of configs/, and a bare name finds them.
#[test]
fn presets_are_embedded_and_found_by_name() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("configs");
    let files = std::fs::read_dir(&dir)
        .unwrap()
        .filter(|e| e.as_ref().unwrap().path().extension().is_some_and(|x| x == "toml"));
    assert_eq!(files.count(), PRESETS.len(), "every preset file is embedded");
    for (name, text) in PRESETS {
        assert_eq!(std::fs::read_to_string(dir.join(format!("{name}.toml"))).unwrap(), text);
        let by_name = Config::load(Path::new(name)).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(by_name, Config::load(&dir.join(format!("{name}.toml"))).unwrap(), "{name}");
    }
    assert!(Config::load(Path::new("no_such_preset")).is_err());
    let machines = std::fs::read_dir(dir.join("machines")).unwrap().count();
    assert_eq!(machines, MACHINES.len(), "every machine file is embedded");
    for (name, text) in MACHINES {
        assert_eq!(std::fs::read_to_string(dir.join(format!("machines/{name}.toml"))).unwrap(), text);
        let by_name = Config::load(&Path::new("machines").join(name)).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(by_name, Config::load(Path::new(name)).unwrap());
    }
}

#[test]
fn overrides_set_keys_and_are_validated() {
    let set = |s: &[&str]| Config::default().with_overrides(&s.iter().map(|x| x.to_string()).collect::<Vec<_>>());
    let c = set(&["agent.gamma=0.9", "reward.kind=euclidean", "env.obs.features=[\"tip\", \"target\"]"]).unwrap();
    assert_eq!(
        (c.agent.gamma, c.reward.kind, c.env.obs.obs_dim()),
        (0.9, crate::task::reward::RewardKind::Euclidean, 6)
    );
    assert_eq!(set(&["agent.actor_adam.lr=1e-4"]).unwrap().agent.actor_adam.lr, 1e-4);
    let e = |s: &str| set(&[s]).unwrap_err().to_string();
    assert!(e("agent.gama=0.9").contains("--set agent.gama=0.9: unknown field `gama`"), "{}", e("agent.gama=0.9"));
    assert!(e("agent.gamma").contains("expected section.key=value"));
    assert!(e("gamma=0.9").contains("the key must be section.key"));
    assert!(e("agent.gamma=2").contains("--set: [agent.gamma] must be in [0, 1], got 2"), "{}", e("agent.gamma=2"));
    assert!(
        e("agent.batch_size=many").contains("--set agent.batch_size=many: invalid type"),
        "{}",
        e("agent.batch_size=many")
    );
}

#[test]
fn defaults_are_valid_and_round_trip() {
    let c = Config::parse("c.toml", "").unwrap();
    assert_eq!(c, Config::default());
    assert_eq!(Config::parse("r.toml", &c.to_toml()).unwrap(), c);
}

#[test]
fn base_files_merge_and_errors_name_the_file() {
    let dir = std::env::temp_dir().join(format!("exrl-config-base-{}", std::process::id()));
    std::fs::create_dir_all(dir.join("sub")).unwrap();
    let write = |name: &str, text: &str| {
        std::fs::write(dir.join(name), text).unwrap();
        dir.join(name)
    };
    write("a.toml", "[env]\nepisode_steps = 100\n[env.targets]\njump_max_m = 0.5\n[agent]\nactor_hidden = [8, 8, 8]\n");
    let b = write("sub/b.toml", "base = \"../a.toml\"\n[env.targets]\njump_max_m = 2.0\n[agent]\nactor_hidden = [4]\n");
    let c = Config::load(&b).unwrap();
    assert_eq!((c.env.episode_steps, c.env.targets.jump_max_m), (100, 2.0));
    assert_eq!(c.agent.actor_hidden, [4], "arrays replace");
    assert_eq!(c.base, None);
    assert!(!c.to_toml().contains("base"));
    let msg = |p: &Path| Config::load(p).unwrap_err().to_string();
    let e = msg(&write("typo.toml", "base = \"a.toml\"\n[env]\njump_max = 1\n"));
    assert!(e.contains("typo.toml") && e.contains("line 3") && e.contains("unknown field `jump_max`"), "{e}");
    let e = msg(&write("bad.toml", "base = \"a.toml\"\n[env]\nepisode_steps = 0\n"));
    assert!(e.contains("bad.toml: [env.episode_steps]"), "{e}");
    let e = msg(&write("gone.toml", "base = \"nowhere.toml\"\n"));
    assert!(e.contains("nowhere.toml: cannot read"), "{e}");
    write("l1.toml", "base = \"l2.toml\"\n");
    let e = msg(&write("l2.toml", "base = \"l1.toml\"\n"));
    assert!(e.contains("`base` chain loops back to"), "{e}");
    assert!(err("base = \"a.toml\"\n").contains("[base] is resolved by reading a config file"));
    std::fs::remove_dir_all(&dir).unwrap();
}

/// `controller_machine` reads another file's machine sections into `[controller]`: the
/// saved config holds them, a base's controller is replaced whole, errors name the file.
#[test]
fn controller_machine_is_read_into_the_config() {
    let dir = std::env::temp_dir().join(format!("exrl-config-ctl-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let write = |name: &str, text: &str| {
        std::fs::write(dir.join(name), text).unwrap();
        dir.join(name)
    };
    write("m.toml", "[excavator]\nboom_m = 5.9\n[actuator]\ndeadband = 0.19\n[sensor]\ndelay_s = 0.05\n");
    let c =
        Config::load(&write("p.toml", "controller_machine = \"m.toml\"\n[actuator]\nvalve_exponent = 1.6\n")).unwrap();
    let m = c.controller.as_ref().expect("a controller machine");
    assert_eq!((m.excavator.boom_m, m.actuator.deadband.of(1), m.sensor.delay_s), (5.9, 0.19, 0.05));
    assert_eq!(
        (c.actuator.valve_exponent, c.excavator.boom_m, c.env.episode_steps),
        (1.6, 5.7, 2048),
        "the plant's own"
    );
    assert_eq!(c.controller_machine, None);
    assert_eq!(Config::parse("saved.toml", &c.to_toml()).unwrap(), c, "the saved config carries the machine");
    // a base's controller is replaced, not merged key by key
    write("m2.toml", "[actuator]\nlag_s = 0.4\n");
    let d = Config::load(&write("q.toml", "base = \"p.toml\"\ncontroller_machine = \"m2.toml\"\n")).unwrap();
    let m = d.controller.unwrap();
    assert_eq!((m.excavator.boom_m, m.actuator.deadband.of(1), m.actuator.lag(1)), (5.7, 0.05, 0.4));
    let msg = |p: &Path| Config::load(p).unwrap_err().to_string();
    assert!(msg(&write("gone.toml", "controller_machine = \"none.toml\"\n")).contains("none.toml: cannot read"));
    // a file with more than a machine (a training config) is refused, not half read
    write("full.toml", "[actuator]\nlag_s = 0.4\n[env]\nepisode_steps = 7\n");
    let e = msg(&write("f.toml", "controller_machine = \"full.toml\"\n"));
    assert!(
        e.contains("f.toml: controller_machine = \"full.toml\": ") && e.contains("full.toml: [env] is not a machine's"),
        "{e}"
    );
    assert!(
        Config::load_machine(Path::new("quick")).unwrap_err().to_string().contains("quick: [env] is not a machine's")
    );
    assert_eq!(Config::load_machine(Path::new("machines/nominal")).unwrap(), Machine::default());
    let both = "controller_machine = \"m.toml\"\n[controller.actuator]\nlag_s = 0.3\n";
    assert!(msg(&write("both.toml", both)).contains("both.toml: [controller] is given by `controller_machine`"));
    let episode = "base = \"p.toml\"\n[env]\nresidual = true\nresidual_model = \"episode\"\n\
                   [env.obs]\nfeatures = [\"tip\", \"target\", \"reference_action\"]\n[randomize]\nlag_factor = [1.0, 2.0]\n";
    assert!(
        msg(&write("ep.toml", episode)).contains("ep.toml: [controller] fixes the machine"),
        "{}",
        msg(&dir.join("ep.toml"))
    );
    assert!(
        err("controller_machine = \"m.toml\"\n").contains("[controller_machine] is resolved by reading a config file")
    );
    assert!(err("[controller.actuator]\nlag_s = -1\n").contains("[controller.actuator.lag_s]"));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn errors_name_file_and_key() {
    assert!(err("[env]\nepisode_stepz = 3\n").contains("unknown field `episode_stepz`"));
    assert!(err("[env]\nepisode_steps = \"a\"\n").contains("line 2"));
    assert!(err("[actuator]\ndead_time_s = -0.1\n").contains("c.toml: [actuator.dead_time_s] must be >= 0"));
    assert!(err("[actuator]\nlag_s = -1\n").contains("[actuator.lag_s]"));
    assert!(err("[env]\ncontrol_dt_s = 0\n").contains("[env.control_dt_s] must be in [0.001, 1] s, got 0"));
    assert!(err("[excavator]\narm_speed_rad_s = 0\n").contains("[excavator.arm_speed_rad_s]"));
    assert!(err("[excavator]\nboom_min_rad = 1.2\n").contains("[excavator.boom_min_rad]"));
    assert!(err("[agent]\nactor_hidden = [180, 0]\n").contains("[agent.actor_hidden]"));
    assert!(err("[agent]\ncritic2_hidden = []\n").contains("[agent.critic2_hidden]"));
    assert!(err("[agent.actor_adam]\nlr = 0\n").contains("[agent.actor_adam.lr]"));
    assert!(err("[train]\nbuffer_size = 100\n").contains("[train.buffer_size] must be >= agent.batch_size"));
    assert!(err("[agent]\nn_step = 0\n").contains("[agent.n_step] must be in 1..=1000"));
    assert!(err("[reward]\nc1 = -1\n").contains("[reward.c1]"));
    assert!(err("[env]\nepisode_steps = 0\n").contains("[env.episode_steps]"));
    assert!(err("[env.region]\nreach_max_m = 12\n").contains("[env.region] region corner"));
    assert!(err("[randomize]\nlink_factor = [0.5, 1.0]\n").contains("[randomize.link_factor] region corner"));
    assert!(err("[randomize]\nlag_factor = [2.0, 1.0]\n").contains("[randomize.lag_factor] must be [lo, hi]"));
    assert!(err("[reward]\nkind = \"manhattan\"\n").contains("unknown variant `manhattan`"));
}

/// Per-joint keys take one value or four; the swing's lag is given once.
#[test]
fn per_joint_actuator_keys() {
    let c = Config::parse("c.toml", "[actuator]\ndead_time_s = [0.1, 0.2, 0.25, 0.16]\ndeadband = 0.38\n").unwrap();
    assert_eq!((c.actuator.dead_time(2), c.actuator.deadband.of(3)), (0.25, 0.38));
    assert!(
        err("[actuator]\ndeadband = [0.1, 0.2, 0.3, 1.2]\n").contains("[actuator.deadband] must be in [0, 1), got 1.2")
    );
    assert!(err("[actuator]\nlag_s = [0.1, 0.2]\n").contains("four"));
    let dir = std::env::temp_dir().join(format!("lags-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let f = dir.join("m.toml");
    std::fs::write(&f, "[actuator]\nlag_s = [0.3, 0.31, 0.15, 0.04]\nswing_lag_s = 0.3\n").unwrap();
    let e = Config::load(&f).unwrap_err().to_string();
    assert!(e.contains("m.toml") && e.contains("[actuator.swing_lag_s]") && e.contains("not in both"), "{e}");
    std::fs::write(&f, "[actuator]\nlag_s = [0.3, 0.31, 0.15, 0.04]\n").unwrap();
    let c = Config::load(&f).unwrap();
    assert_eq!((c.actuator.lag(0), c.actuator.lag(3)), (0.3, 0.04));
    // the resolved config of a model file holds both and reads back the same
    assert_eq!(Config::parse("r.toml", &c.to_toml()).unwrap(), c);
    std::fs::remove_dir_all(&dir).unwrap();
}
