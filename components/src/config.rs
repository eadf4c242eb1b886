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
        c.check().map_err(err)?;
        Ok(c)
    }

    /// Checks every value, naming the key of the first that is wrong.
    pub fn check(&self) -> Result<(), String> {
        let m = &self.mobile;
        m.path_planner
            .check()
            .map_err(|e| format!("[mobile.path_planner]: {e}"))?;
        let c = &m.auto_move;
        positive(
            "mobile.auto_move",
            &[
                ("lookahead_m", c.lookahead_m),
                ("max_linear", c.max_linear),
                ("max_angular", c.max_angular),
                ("regulate_radius_m", c.regulate_radius_m),
                ("approach_m", c.approach_m),
                ("rotate_first", c.rotate_first),
                ("stop_distance_m", c.stop_distance_m),
                ("stop_half_angle", c.stop_half_angle),
                ("stop_time_s", c.stop_time_s),
                ("check_ahead_m", c.check_ahead_m),
                ("replan_period_s", c.replan_period_s),
                ("clearance_m", c.clearance_m),
                ("robot_radius", c.robot_radius),
                ("safety_margin_m", c.safety_margin_m),
                ("collision_horizon_s", c.collision_horizon_s),
                ("dynamic_speed", c.dynamic_speed),
                ("progress_timeout_s", c.progress_timeout_s),
                ("progress_distance_m", c.progress_distance_m),
            ],
        )?;
        let p = &m.mapper;
        positive(
            "mobile.mapper",
            &[
                ("hit", f64::from(p.hit)),
                ("clamp", f64::from(p.clamp)),
                ("occupied_log_odds", f64::from(p.occupied_log_odds)),
                ("dynamic_half_life_s", p.dynamic_half_life_s),
            ],
        )?;
        if !(p.miss.is_finite() && p.miss < 0.0) {
            return Err(format!(
                "[mobile.mapper]: `miss` must be a negative number, got {}",
                p.miss
            ));
        }
        if !(p.static_margin_m.is_finite() && p.static_margin_m >= 0.0) {
            return Err(format!(
                "[mobile.mapper]: `static_margin_m` must be ≥ 0, got {}",
                p.static_margin_m
            ));
        }
        m.contour_tracking
            .check()
            .map_err(|e| format!("[mobile.contour_tracking]: {e}"))?;
        let s = &m.auto_mapping;
        positive(
            "mobile.auto_mapping",
            &[
                ("translation_var_per_m", s.translation_var_per_m),
                ("heading_var_per_m", s.heading_var_per_m),
                ("heading_var_per_rad", s.heading_var_per_rad),
                ("gate", s.gate),
                ("relocate_radius", s.relocate_radius),
                ("fix_inflation", s.fix_inflation),
                ("hit", f64::from(s.hit)),
                ("clamp", f64::from(s.clamp)),
                ("prior_log_odds", f64::from(s.prior_log_odds)),
            ],
        )?;
        if !(s.miss.is_finite() && s.miss < 0.0 && s.free_log_odds < s.occupied_log_odds) {
            return Err(format!(
                "[mobile.auto_mapping]: `miss` must be negative and `free_log_odds` below `occupied_log_odds`, got {}, {} and {}",
                s.miss, s.free_log_odds, s.occupied_log_odds
            ));
        }
        let l = &self.localization.localizer.mcl;
        if l.particles == 0 || l.particles > 1_000_000 || l.beam_step == 0 {
            return Err(format!(
                "[localization.localizer.mcl]: `particles` must be 1..=1000000 and `beam_step` at least 1, got {} and {}",
                l.particles, l.beam_step
            ));
        }
        positive(
            "localization.localizer.mcl",
            &[
                ("sigma_hit", l.sigma_hit),
                ("z_rand", l.z_rand),
                ("effective_beams", l.effective_beams),
                ("max_distance", l.max_distance),
                ("resample_threshold", l.resample_threshold),
            ],
        )?;
        let e = &self.localization.localizer.ekf;
        positive(
            "localization.localizer.ekf",
            &[
                ("translation_var_per_m", e.translation_var_per_m),
                ("heading_var_per_m", e.heading_var_per_m),
                ("heading_var_per_rad", e.heading_var_per_rad),
                ("gate", e.gate),
            ],
        )?;
        let r = &self.vision.object_recognizer;
        for (key, v) in [("false_alarm", r.false_alarm), ("miss", r.miss)] {
            if !(v > 0.0 && v < 0.5) {
                return Err(format!(
                    "[vision.object_recognizer]: `{key}` must be in (0, 0.5), got {v}"
                ));
            }
        }
        positive(
            "vision.object_recognizer",
            &[
                ("changed_spread", r.changed_spread),
                ("max_step", r.max_step),
            ],
        )?;
        if r.changed_spread <= 1.0 {
            return Err(format!(
                "[vision.object_recognizer]: `changed_spread` must be above 1, got {}",
                r.changed_spread
            ));
        }
        Ok(())
    }
}

/// Every value finite and above zero.
fn positive(table: &str, values: &[(&str, f64)]) -> Result<(), String> {
    for &(key, v) in values {
        if !(v.is_finite() && v > 0.0) {
            return Err(format!(
                "[{table}]: `{key}` must be a finite number above 0, got {v}"
            ));
        }
    }
    Ok(())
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
}
