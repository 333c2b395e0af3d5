//! The controller files shipped in `assets/controllers/`, embedded so `beamtwin demo` runs on
//! a fresh checkout with no paths to give.

/// (name, TOML) of every shipped controller.
pub const CONTROLLERS: [(&str, &str); 6] = [
    ("apf", include_str!("../../assets/controllers/apf.toml")),
    (
        "apf_no_delay",
        include_str!("../../assets/controllers/apf_no_delay.toml"),
    ),
    (
        "vsc_switching",
        include_str!("../../assets/controllers/vsc_switching.toml"),
    ),
    (
        "vsc_saturated",
        include_str!("../../assets/controllers/vsc_saturated.toml"),
    ),
    (
        "apf_vsc",
        include_str!("../../assets/controllers/apf_vsc.toml"),
    ),
    ("ppf", include_str!("../../assets/controllers/ppf.toml")),
];

/// A shipped controller's TOML by name.
pub fn controller(name: &str) -> Option<&'static str> {
    CONTROLLERS
        .iter()
        .find(|(n, _)| *n == name)
        .map(|(_, t)| *t)
}
