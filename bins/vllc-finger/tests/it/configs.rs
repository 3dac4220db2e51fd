//! Every shipped config under `config/` parses, validates, and builds the VLLC of every
//! finger of the shipped robot.

use handarm_model::HandArm;
use handarm_vllc_finger::{Config, FingerVllc};

#[test]
fn every_shipped_config_loads() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("config");
    let model = HandArm::load_shipped().expect("shipped robot");
    let mut n = 0;
    for entry in std::fs::read_dir(&dir).expect("config dir") {
        let path = entry.expect("entry").path();
        if path.extension().and_then(|e| e.to_str()) != Some("toml") {
            continue;
        }
        let cfg = Config::load(&path).unwrap_or_else(|e| panic!("{}: {e:?}", path.display()));
        for finger in 0..4 {
            FingerVllc::from_model(&model, finger, &cfg)
                .unwrap_or_else(|e| panic!("{} finger {finger}: {e:?}", path.display()));
        }
        n += 1;
    }
    assert!(n >= 1, "no config shipped in {}", dir.display());
}

#[test]
fn the_shipped_default_config_is_the_builtin_default() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("config/vllc-finger.toml");
    assert_eq!(Config::load(&path).expect("loads"), Config::default());
}
