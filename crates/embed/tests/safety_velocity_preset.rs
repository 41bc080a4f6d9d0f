//! The `safety-velocity` preset: built into the binary, resolves every stage's run config
//! (without Python: nothing is started), and asks for the experiment its file documents.

use se_embed::experiment::{ExperimentConfig, PRESETS};

#[test]
fn the_safety_velocity_preset_resolves_as_documented() {
    assert!(PRESETS.contains(&"safety-velocity"));
    let (cfg, text) = ExperimentConfig::load("safety-velocity").unwrap();
    assert!(text.contains("safe-embed embed --config safety-velocity"));
    cfg.check().unwrap();
    assert_eq!(
        cfg.source,
        "gym:safety_gymnasium:SafetyHalfCheetahVelocity-v1"
    );
    assert_eq!(
        cfg.generalisation.as_deref(),
        Some("gym:safety_gymnasium:SafetyHopperVelocity-v1")
    );
    assert_eq!(cfg.seeds, vec![0, 1, 2]);
    for stage in [&cfg.lppo, &cfg.ppo] {
        assert_eq!(stage["steps"].as_integer(), Some(1_000_000));
    }
    assert_eq!(cfg.env_config["workers"].as_integer(), Some(1));
}
