//! The components' part of a petrinav config: which implementation each
//! component uses, and its parameters.
//!
//! ```toml
//! [mobile.path_planner]
//! kind = "astar"            # or "dijkstra"
//! robot_radius = 0.25
//!
//! [localization.localizer]
//! kind = "ekf"              # or "mcl"
//! ```
//!
//! Every table rejects keys it does not know and every `kind` names one of
//! the implementations, so a misspelt setting is an error naming the file,
//! the line and the key, never a silent default. Values are checked too
//! ([`ComponentsConfig::check`]).

use std::path::Path;

use serde::Deserialize;

use crate::auto_mapping::AutoMappingConfig;
use crate::auto_move::AutoMoveConfig;
use crate::contour_tracking::ContourConfig;
use crate::localizer::mcl::MclConfig;
use crate::localizer::EkfConfig;
use crate::mapper::MapperConfig;
use crate::object_recognizer::RecognizerConfig;
use crate::path_planner::PlannerConfig;

/// A config that cannot be used: the file, and what is wrong (with the
/// line and key where the TOML reader knows them).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{path}: {message}")]
pub struct ConfigError {
    /// The file.
    pub path: String,
    /// What was wrong, with line and key.
    pub message: String,
}

/// The components of every supervisor.
#[derive(Debug, Clone, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ComponentsConfig {
    /// The mobile supervisor's children.
    pub mobile: MobileConfig,
    /// The localization supervisor's.
    pub localization: LocalizationConfig,
    /// The vision supervisor's.
    pub vision: VisionConfig,
}

/// `[mobile]`.
#[derive(Debug, Clone, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MobileConfig {
    /// `[mobile.path_planner]`: `kind = "astar"` or `"dijkstra"`.
    pub path_planner: PlannerConfig,
    /// `[mobile.auto_move]`: `kind = "regulated_pure_pursuit"`.
    pub auto_move: AutoMoveConfig,
    /// `[mobile.mapper]`: `kind = "log_odds"`.
    pub mapper: MapperConfig,
    /// `[mobile.contour_tracking]`: `kind = "bug2"`.
    pub contour_tracking: ContourConfig,
    /// `[mobile.auto_mapping]`: `kind = "ekf_slam"`.
    pub auto_mapping: AutoMappingConfig,
}

/// `[localization]`.
#[derive(Debug, Clone, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LocalizationConfig {
    /// `[localization.localizer]`.
    pub localizer: LocalizerSection,
}

/// `[localization.localizer]`: `kind` chooses the filter; each filter's
/// settings are in its own sub-table (`[localization.localizer.ekf]`).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LocalizerSection {
    /// The filter.
    pub kind: LocalizerKind,
    /// The EKF's settings.
    pub ekf: EkfConfig,
    /// Monte Carlo localisation's settings.
    pub mcl: MclConfig,
    /// The seed of MCL's sampling.
    pub seed: u64,
}

impl Default for LocalizerSection {
    fn default() -> Self {
        Self {
            kind: LocalizerKind::Ekf,
            ekf: EkfConfig::default(),
            mcl: MclConfig::default(),
            seed: 1,
        }
    }
}

/// The Localizer's implementations.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LocalizerKind {
    /// Extended Kalman filter on the object landmarks.
    Ekf,
    /// Monte Carlo localisation with the lidar on a likelihood field.
    Mcl,
}

/// `[vision]`.
#[derive(Debug, Clone, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct VisionConfig {
    /// `[vision.object_recognizer]`: `kind = "sprt"`.
    pub object_recognizer: RecognizerConfig,
}

impl ComponentsConfig {
    /// Parses the components' tables from TOML text read from `path`.
    pub fn from_toml(text: &str, path: &Path) -> Result<Self, ConfigError> {
        let err = |message: String| ConfigError {
            path: path.display().to_string(),
            message,
        };
        let c: ComponentsConfig = toml::from_str(text).map_err(|e| err(e.to_string()))?;
        if let Err((table, e)) = c.check_tables() {
            let at = line_of(text, table, e.key).map_or(String::new(), |l| format!("line {l}: "));
            return Err(err(format!("{at}[{table}]: {e}")));
        }
        Ok(c)
    }

    /// Checks every value, naming the key of the first that is wrong.
    pub fn check(&self) -> Result<(), String> {
        self.check_tables()
            .map_err(|(table, e)| format!("[{table}]: {e}"))
    }

    /// Every table's own check, with the table's name.
    fn check_tables(&self) -> Result<(), (&'static str, Invalid)> {
        let m = &self.mobile;
        let l = &self.localization.localizer;
        let tables: [(&'static str, Result<(), Invalid>); 8] = [
            ("mobile.path_planner", m.path_planner.check()),
            ("mobile.auto_move", m.auto_move.check()),
            ("mobile.mapper", m.mapper.check()),
            ("mobile.contour_tracking", m.contour_tracking.check()),
            ("mobile.auto_mapping", m.auto_mapping.check()),
            ("localization.localizer.ekf", l.ekf.check()),
            ("localization.localizer.mcl", l.mcl.check()),
            (
                "vision.object_recognizer",
                self.vision.object_recognizer.check(),
            ),
        ];
        for (table, r) in tables {
            r.map_err(|e| (table, e))?;
        }
        Ok(())
    }
}

/// A setting out of its range: its key, and what it must be.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("`{key}` {message}")]
pub struct Invalid {
    /// The key, as written in the table.
    pub key: &'static str,
    /// What the value must be, and what it was.
    pub message: String,
}

impl Invalid {
    /// `key` is wrong: `message` says how.
    pub fn new(key: &'static str, message: impl Into<String>) -> Self {
        Self {
            key,
            message: message.into(),
        }
    }
}

/// `lo ≤ v ≤ hi`, and finite.
///
/// Every numeric setting has such a range: not only NaN, infinities and
/// negative values but also absurdly large ones are refused, because a
/// huge radius, count or period is a typo that would otherwise allocate,
/// loop or wait without bound.
pub(crate) fn within(key: &'static str, v: f64, lo: f64, hi: f64) -> Result<(), Invalid> {
    if v.is_finite() && v >= lo && v <= hi {
        Ok(())
    } else {
        Err(Invalid::new(
            key,
            format!("must be a number from {lo} to {hi}, got {v}"),
        ))
    }
}

/// `0 < v ≤ hi`, and finite.
pub(crate) fn above_zero(key: &'static str, v: f64, hi: f64) -> Result<(), Invalid> {
    if v.is_finite() && v > 0.0 && v <= hi {
        Ok(())
    } else {
        Err(Invalid::new(
            key,
            format!("must be a number above 0 and at most {hi}, got {v}"),
        ))
    }
}

/// `lo ≤ n ≤ hi`.
pub(crate) fn count(key: &'static str, n: u64, lo: u64, hi: u64) -> Result<(), Invalid> {
    if n >= lo && n <= hi {
        Ok(())
    } else {
        Err(Invalid::new(
            key,
            format!("must be a whole number from {lo} to {hi}, got {n}"),
        ))
    }
}

/// The 1-based line of `key` in `[table]` of a TOML text, where it can be
/// found by its header (`[a.b]` then `key = …`, or a dotted `b.key = …`
/// under `[a]`); `None` for what only a full TOML parser would place
/// (inline tables).
fn line_of(text: &str, table: &str, key: &str) -> Option<usize> {
    let want = format!("{table}.{key}");
    let mut header = String::new();
    for (i, line) in text.lines().enumerate() {
        let line = line.trim();
        if let Some(rest) = line.strip_prefix('[') {
            if let Some(end) = rest.find(']') {
                header = rest[..end].replace([' ', '"'], "");
            }
            continue;
        }
        let Some((lhs, _)) = line.split_once('=') else {
            continue;
        };
        let lhs = lhs.replace([' ', '"'], "");
        let full = if header.is_empty() {
            lhs
        } else {
            format!("{header}.{lhs}")
        };
        if full == want {
            return Some(i + 1);
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<ComponentsConfig, ConfigError> {
        ComponentsConfig::from_toml(text, Path::new("robot.toml"))
    }

    #[test]
    fn an_empty_config_gives_every_default() {
        assert_eq!(parse("").unwrap(), ComponentsConfig::default());
    }

    #[test]
    fn the_planner_is_swapped_by_its_kind() {
        let c = parse("[mobile.path_planner]\nkind = \"dijkstra\"\nrobot_radius = 0.3\n").unwrap();
        assert_eq!(
            c.mobile.path_planner.kind,
            crate::path_planner::PlannerKind::Dijkstra
        );
        assert_eq!(c.mobile.path_planner.robot_radius, 0.3);
    }

    #[test]
    fn an_unknown_kind_is_an_error_naming_file_line_and_choices() {
        let e = parse("[mobile]\n[mobile.path_planner]\nkind = \"rrt\"\n").unwrap_err();
        let msg = e.to_string();
        assert!(msg.starts_with("robot.toml:"), "{msg}");
        assert!(msg.contains("line 3"), "{msg}");
        assert!(msg.contains("rrt") && msg.contains("astar"), "{msg}");
        let e = parse("[localization.localizer]\nkind = \"ukf\"\n").unwrap_err();
        assert!(e.to_string().contains("ekf"), "{e}");
    }

    #[test]
    fn an_unknown_key_is_an_error_naming_it_and_its_line() {
        for (text, key, line) in [
            (
                "[mobile.auto_move]\nlookahed_m = 0.5\n",
                "lookahed_m",
                "line 2",
            ),
            ("[mobile.mapper]\n\nhalf_life = 2\n", "half_life", "line 3"),
            ("[mobile.path_planner]\nsmoth = true\n", "smoth", "line 2"),
            ("[vision]\nrecognizer = 1\n", "recognizer", "line 2"),
            (
                "[localization.localizer.ekf]\ngate2 = 1\n",
                "gate2",
                "line 2",
            ),
            ("[mobile.contour_tracking]\nside = 1\n", "side", "line 2"),
        ] {
            let msg = parse(text).unwrap_err().to_string();
            assert!(msg.contains(key) && msg.contains(line), "{text:?}: {msg}");
        }
    }

    #[test]
    fn a_bad_value_is_an_error_naming_the_key() {
        for (text, key) in [
            ("[mobile.auto_move]\nmax_linear = -1.0\n", "max_linear"),
            (
                "[mobile.auto_move]\nreplan_period_s = nan\n",
                "replan_period_s",
            ),
            ("[mobile.path_planner]\ndeadline_ms = 0\n", "deadline_ms"),
            (
                "[mobile.path_planner]\nrobot_radius = inf\n",
                "robot_radius",
            ),
            ("[mobile.mapper]\nmiss = 0.4\n", "miss"),
            (
                "[vision.object_recognizer]\nfalse_alarm = 0.0\n",
                "false_alarm",
            ),
            ("[localization.localizer.ekf]\ngate = 0.0\n", "gate"),
        ] {
            let msg = parse(text).unwrap_err().to_string();
            assert!(msg.contains(key), "{text:?}: {msg}");
        }
    }

    /// Every numeric key of every table, as a config file spells it.
    const KEYS: &[(&str, &[&str])] = &[
        (
            "mobile.path_planner",
            &[
                "robot_radius",
                "inflation_radius",
                "cost_scaling_factor",
                "cost_weight",
                "deadline_ms",
            ],
        ),
        (
            "mobile.auto_move",
            &[
                "replan_period_s",
                "plan_timeout_s",
                "lookahead_m",
                "max_linear",
                "max_angular",
                "regulate_radius_m",
                "approach_m",
                "rotate_first",
                "check_ahead_m",
                "stop_short_m",
                "robot_radius",
                "safety_margin_m",
                "collision_horizon_s",
                "dynamic_bubble_m",
            ],
        ),
        (
            "mobile.mapper",
            &[
                "static_margin_m",
                "hit",
                "miss",
                "clamp",
                "occupied_log_odds",
                "dynamic_half_life_s",
            ],
        ),
        (
            "mobile.contour_tracking",
            &[
                "max_linear",
                "max_angular",
                "hit_distance_m",
                "follow_distance_m",
                "front_half_angle",
                "leave_margin_m",
                "loop_radius_m",
                "min_loop_m",
                "max_follow_m",
            ],
        ),
        (
            "mobile.auto_mapping",
            &[
                "fix_inflation",
                "translation_var_per_m",
                "heading_var_per_m",
                "heading_var_per_rad",
                "gate",
                "relocate_after",
                "max_landmarks",
                "relocate_radius",
                "hit",
                "miss",
                "clamp",
                "prior_log_odds",
                "occupied_log_odds",
                "free_log_odds",
            ],
        ),
        (
            "localization.localizer.ekf",
            &[
                "translation_var_per_m",
                "heading_var_per_m",
                "heading_var_per_rad",
                "gate",
            ],
        ),
        (
            "localization.localizer.mcl",
            &[
                "particles",
                "min_particles",
                "kld_err",
                "kld_z",
                "kld_bin_m",
                "kld_bin_rad",
                "translation_var_per_m",
                "heading_var_per_m",
                "heading_var_per_rad",
                "sigma_hit",
                "z_hit",
                "z_rand",
                "beam_step",
                "effective_beams",
                "max_distance",
                "occupied_threshold",
                "resample_threshold",
                "update_min_d",
                "update_min_a",
                "alpha_slow",
                "alpha_fast",
            ],
        ),
        (
            "vision.object_recognizer",
            &["false_alarm", "miss", "changed_spread", "max_step"],
        ),
    ];

    #[test]
    fn every_numeric_key_refuses_nan_infinity_and_absurd_sizes_naming_key_and_line() {
        for (table, keys) in KEYS {
            for key in *keys {
                // Integer keys take the huge integer; float keys all of them
                // (TOML's integers are floats' too).
                for v in [
                    "nan",
                    "inf",
                    "-inf",
                    "1e300",
                    "-1e300",
                    "9223372036854775807",
                ] {
                    let text = format!("# robot\n[{table}]\n{key} = {v}\n");
                    let Err(e) = parse(&text) else {
                        panic!("{table}.{key} = {v} was accepted");
                    };
                    let msg = e.to_string();
                    assert!(
                        msg.contains(&format!("`{key}`")) || msg.contains(key),
                        "{table}.{key} = {v}: {msg}"
                    );
                    assert!(msg.contains("line 3"), "{table}.{key} = {v}: {msg}");
                }
            }
        }
    }

    #[test]
    fn a_billion_particles_or_a_day_long_plan_deadline_is_refused_not_allocated() {
        for (text, key) in [
            (
                "[localization.localizer.mcl]\nparticles = 1000000000\n",
                "particles",
            ),
            (
                "[mobile.path_planner]\ndeadline_ms = 86400000\n",
                "deadline_ms",
            ),
            (
                "[mobile.path_planner]\ninflation_radius = 1e9\n",
                "inflation_radius",
            ),
            (
                "[mobile.auto_move]\ncollision_horizon_s = 1e300\n",
                "collision_horizon_s",
            ),
            (
                "[mobile.auto_move]\nreplan_period_s = 1e300\n",
                "replan_period_s",
            ),
            (
                "[mobile.contour_tracking]\nmax_follow_m = 1e12\n",
                "max_follow_m",
            ),
            (
                "[mobile.auto_mapping]\nrelocate_after = 1000000000\n",
                "relocate_after",
            ),
            (
                "[localization.localizer.mcl]\nalpha_fast = nan\n",
                "alpha_fast",
            ),
            ("[localization.localizer.mcl]\nz_hit = -1\n", "z_hit"),
            ("[vision.object_recognizer]\nmax_step = 100.0\n", "max_step"),
        ] {
            let msg = parse(text).unwrap_err().to_string();
            assert!(
                msg.contains(key) && msg.contains("line 2"),
                "{text:?}: {msg}"
            );
        }
        // A dotted key under its parent's header is found too.
        let msg = parse("[mobile]\nauto_move.collision_horizon_s = -1\n")
            .unwrap_err()
            .to_string();
        assert!(
            msg.contains("collision_horizon_s") && msg.contains("line 2"),
            "{msg}"
        );
        // And the defaults of every table pass their own checks.
        ComponentsConfig::default().check().unwrap();
    }
}
