//! Eval worlds whose failures were traced to a cause in the stack, run as
//! the eval runs them: each pins down the behaviour its fix gave. A world
//! is a function of its family, map and seed, so a change to the world
//! generator may draw another world for the same seed; the test then says
//! which and what it did.

use std::path::PathBuf;

use petrinav::eval::worlds::{self, Family};
use petrinav::eval::{self, EvalPolicy};
use petrinav::stack::RunConfig;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn run(family: Family, map: &str, seed: u64, policy: EvalPolicy) -> eval::RunRecord {
    let base = RunConfig::load(&root().join("config/default.toml")).expect("the shipped config");
    let sites = eval::load_sites(
        &[map.to_string()],
        &root().join("config/maps/office.yaml"),
        &root().join("../shared/maps/nav2"),
        &base,
    )
    .expect("the map loads");
    let world = worlds::draw(&sites[0], family, seed).expect("the world");
    eval::run_world(&base, 0, &world, policy, 0)
}

#[test]
fn a_detour_round_a_person_off_the_ways_middle_is_kept_until_the_person_is_seen_gone() {
    // A person stands in an office corridor a little off its middle. The
    // path beside them was blocked by their cells, but the blocked path
    // point itself was free floor: the detour's "short way seen clear"
    // looked at that point, took the short way again at once, found it
    // blocked by the same person, and shuttled t11 t12 25 times until the
    // time ran out. Waiting to see the blocking cell clear keeps the
    // detour.
    let r = run(
        Family::PermanentBlocking,
        "office",
        9_941_515_878_664_706_522,
        EvalPolicy::Gspn,
    );
    assert_eq!(r.error, None);
    assert!(r.success, "{r:?}");
    assert!(!r.ended_in_cycle, "{:?}", r.cycle);
}

#[test]
fn a_robot_on_a_map_open_to_its_edge_does_not_drive_off_it() {
    // Nav2's warehouse has no wall along its lower edge, which the
    // simulator counts as one. A door shut across the way left a gap by
    // the edge that the planner took, and a pose estimate 0.13 m off put
    // the robot into the edge, which its lidar never saw: both policies
    // collided. Now the planner inflates the edge and the lidar sees it.
    for policy in [EvalPolicy::Gspn, EvalPolicy::Bt] {
        let r = run(
            Family::StaleGridMap,
            "warehouse",
            10_505_953_944_502_246_143,
            policy,
        );
        assert_eq!(r.error, None);
        assert_eq!(r.collisions, 0, "{policy:?}: {r:?}");
    }
}

#[test]
fn small_landmarks_by_a_corridor_are_not_taken_for_people_who_close_it() {
    // Bins and extinguishers against a 2 m corridor's walls, passed at
    // close range: the tracker took glancing views of three returns for
    // people who had come there, gave each a person's room, and the
    // planner found no way through (ContourTracking then wall-followed a
    // side room to the limit), or the robot shuttled between two of them.
    for (family, seed) in [
        (Family::StaleGridMap, 10_912_339_749_955_522_306),
        (Family::PermanentBlocking, 14_241_326_765_918_142_331),
    ] {
        let r = run(family, "office", seed, EvalPolicy::Gspn);
        assert_eq!(r.error, None);
        assert!(r.success, "{family:?} {seed}: {r:?}");
    }
}
