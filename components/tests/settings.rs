//! Every component refuses, by key, settings out of range that were built
//! in code (a config file's are checked as they are read), instead of
//! panicking in its arithmetic later: a negative `max_angular` made
//! `f64::clamp` panic at AutoMove's and ContourTracking's first step, a
//! negative `clamp` the Mapper's and AutoMapping's first beam.

use components::auto_mapping::{AutoMapping, AutoMappingConfig, AutoMappingError};
use components::auto_move::{AutoMove, AutoMoveConfig};
use components::contour_tracking::{ContourConfig, ContourTracking};
use components::localizer::mcl::{MclConfig, MclError, MclLocalizer};
use components::localizer::{EkfConfig, EkfLocalizer};
use components::mapper::{Mapper, MapperConfig, MapperError};
use components::object_recognizer::{ObjectRecognizer, RecognizerConfig};
use components::path_planner::{PathPlanner, PlannerConfig};
use interfaces::geometry::Pose2D;
use interfaces::maps::{GridMap, ObjectMap};
use interfaces::messages::NavGoal;
use nalgebra::Matrix3;

fn goal() -> NavGoal {
    NavGoal {
        id: 1,
        pose: Pose2D::new(3.0, 1.0, 0.0),
        tolerance: 0.2,
    }
}

fn room() -> GridMap {
    GridMap::unknown(40, 30, 0.05, Pose2D::default())
}

/// The key a refusal names.
fn key<T: std::fmt::Debug>(r: Result<T, components::config::Invalid>) -> &'static str {
    match r {
        Err(e) => e.key,
        Ok(v) => panic!("accepted: {v:?}"),
    }
}

#[test]
fn each_component_refuses_settings_out_of_range_by_key() {
    let start = Pose2D::new(1.0, 1.0, 0.0);
    let p0 = Matrix3::identity() * 0.01;
    let bad_move = AutoMoveConfig {
        max_angular: -1.0,
        ..AutoMoveConfig::default()
    };
    assert_eq!(key(AutoMove::new(goal(), bad_move)), "max_angular");
    let bad_contour = ContourConfig {
        max_angular: f64::NAN,
        ..ContourConfig::default()
    };
    assert_eq!(
        key(ContourTracking::new(goal(), start, bad_contour)),
        "max_angular"
    );
    assert_eq!(
        key(ContourTracking::from_first_pose(goal(), bad_contour)),
        "max_angular"
    );
    let bad_recognizer = RecognizerConfig {
        max_step: -0.5,
        ..RecognizerConfig::default()
    };
    assert_eq!(
        key(ObjectRecognizer::new(ObjectMap::default(), bad_recognizer)),
        "max_step"
    );
    let bad_planner = PlannerConfig {
        robot_radius: -0.25,
        ..PlannerConfig::default()
    };
    assert_eq!(key(PathPlanner::new(bad_planner)), "robot_radius");
    let bad_ekf = EkfConfig {
        gate: f64::INFINITY,
        ..EkfConfig::default()
    };
    assert_eq!(
        key(EkfLocalizer::new(start, p0, ObjectMap::default(), bad_ekf)),
        "gate"
    );

    let bad_mapping = AutoMappingConfig {
        clamp: -1.0,
        ..AutoMappingConfig::default()
    };
    match AutoMapping::new(start, p0, &ObjectMap::default(), &room(), bad_mapping) {
        Err(AutoMappingError::Config(e)) => assert_eq!(e.key, "clamp"),
        other => panic!("{:?}", other.map(|_| ())),
    }
    let bad_mapper = MapperConfig {
        clamp: -1.0,
        ..MapperConfig::default()
    };
    match Mapper::new(&room(), bad_mapper) {
        Err(MapperError::Config(e)) => assert_eq!(e.key, "clamp"),
        other => panic!("{:?}", other.map(|_| ())),
    }
    let bad_mcl = MclConfig {
        sigma_hit: -0.1,
        ..MclConfig::default()
    };
    assert_eq!(
        MclLocalizer::new(&room(), start, p0, bad_mcl, 1).map(|_| ()),
        Err(MclError::Config("sigma_hit"))
    );
}

#[test]
fn the_default_settings_of_every_component_are_accepted() {
    let start = Pose2D::new(1.0, 1.0, 0.0);
    let p0 = Matrix3::identity() * 0.01;
    assert!(AutoMove::new(goal(), AutoMoveConfig::default()).is_ok());
    assert!(ContourTracking::new(goal(), start, ContourConfig::default()).is_ok());
    assert!(ObjectRecognizer::new(ObjectMap::default(), RecognizerConfig::default()).is_ok());
    assert!(PathPlanner::new(PlannerConfig::default()).is_ok());
    assert!(EkfLocalizer::new(start, p0, ObjectMap::default(), EkfConfig::default()).is_ok());
    assert!(AutoMapping::new(
        start,
        p0,
        &ObjectMap::default(),
        &room(),
        AutoMappingConfig::default()
    )
    .is_ok());
    assert!(Mapper::new(&room(), MapperConfig::default()).is_ok());
}
