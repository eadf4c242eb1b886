//! Hostile cases for `petrinav sim run` and the lockstep bridge: a
//! gigahertz control rate, memory over a long run, a map error printed
//! once, a bridge nobody can answer. Each failed before its fix.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use interfaces::messages::{Detections, LaserScan, Odometry};
use petrinav::bridge::{LockstepBridge, SensorMessages};
use runtime::{Clock, Message};

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn scenario(name: &str, body: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("petrinav-review-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join(format!("{name}.toml"));
    let map = repo().join("config/maps/office.yaml");
    std::fs::write(
        &path,
        format!(
            "name = \"{name}\"\nmap = {:?}\nseed = 1\n{body}",
            map.display().to_string()
        ),
    )
    .unwrap();
    path
}

fn sim_run(path: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_petrinav"))
        .args(["sim", "run"])
        .arg(path)
        .args(args)
        .output()
        .unwrap()
}

/// Peak resident memory (KB) of `petrinav sim run path args`, by GNU time.
fn peak_kb(path: &Path, args: &[&str]) -> u64 {
    let out = Command::new("/usr/bin/time")
        .args(["-f", "PEAK %M"])
        .arg(env!("CARGO_BIN_EXE_petrinav"))
        .args(["sim", "run"])
        .arg(path)
        .args(args)
        .output()
        .expect("/usr/bin/time");
    assert!(out.status.success(), "{out:?}");
    let err = String::from_utf8_lossy(&out.stderr);
    err.lines()
        .filter_map(|l| l.strip_prefix("PEAK "))
        .next_back()
        .and_then(|v| v.trim().parse().ok())
        .unwrap_or_else(|| panic!("no peak in {err}"))
}

#[test]
fn sim_run_memory_does_not_grow_with_the_simulated_time() {
    // `--seconds` up to a year is accepted, but every control tick's row
    // (about 220 bytes) is kept until the end, with or without --record:
    // a simulated day is ~380 MB, a year ~140 GB.
    let path = scenario(
        "long",
        "[robot]\nstart = [5.0, 5.0, 0.0]
[[people]]
id = 1
start = [8.0, 5.0]
waypoints = [[8.0, 5.0], [20.0, 5.0]]
[[objects]]
id = 1
label = \"post\"
pose = [10.0, 4.5, 0.0]
disc = 0.1
",
    );
    let short = peak_kb(&path, &["--seconds", "600"]);
    let long = peak_kb(&path, &["--seconds", "10800"]);
    assert!(
        long < short + 10_000,
        "peak memory {short} KB for 10 simulated minutes, {long} KB for 3 hours"
    );
}

#[test]
fn a_control_rate_of_a_gigahertz_is_refused() {
    // 1e9 divides 1e9, so it is accepted; each simulated second is then
    // 1e9 steps and 1e9 trajectory rows (0.05 s took 32 s and 7 GB).
    let path = scenario(
        "ghz",
        "[rates]\ncontrol_hz = 1000000000\nlidar_hz = 1\ncamera_hz = 1\nodometry_hz = 1
[robot]\nstart = [5.0, 5.0, 0.0]\n",
    );
    let t0 = Instant::now();
    let out = sim_run(&path, &["--seconds", "0.001"]);
    let took = t0.elapsed();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        out.status.code() == Some(2) && err.contains("rates.control_hz"),
        "accepted ({:?}, {took:?} for 1 ms simulated): {}{err}",
        out.status,
        String::from_utf8_lossy(&out.stdout)
    );
}

#[test]
fn a_map_error_is_printed_once() {
    let dir = std::env::temp_dir().join(format!("petrinav-review-cli-map-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("t.pgm"), b"P5\n100 100\n255\n\xfe\xfe").unwrap();
    std::fs::write(
        dir.join("t.yaml"),
        "image: t.pgm\nresolution: 0.05\norigin: [0.0, 0.0, 0.0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n",
    )
    .unwrap();
    let path = dir.join("t.toml");
    std::fs::write(
        &path,
        format!(
            "name = \"t\"\nmap = {:?}\nseed = 1\n[robot]\nstart = [1.0, 1.0, 0.0]\n",
            dir.join("t.yaml").display().to_string()
        ),
    )
    .unwrap();
    let out = sim_run(&path, &[]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(err.matches("truncated").count(), 1, "{err}");
}

// --------------------------------------------------------------- bridge

#[derive(Debug)]
enum Msg {
    Scan,
    Odom,
    Seen,
    Bump,
    End,
}

impl Message for Msg {
    fn kind(&self) -> &'static str {
        match self {
            Msg::Scan => "Scan",
            Msg::Odom => "Odom",
            Msg::Seen => "Seen",
            Msg::Bump => "Bump",
            Msg::End => "End",
        }
    }
}

impl SensorMessages for Msg {
    fn scan(_: LaserScan) -> Self {
        Msg::Scan
    }
    fn odometry(_: Odometry) -> Self {
        Msg::Odom
    }
    fn detections(_: Detections) -> Self {
        Msg::Seen
    }
    fn bumper(_: String) -> Self {
        Msg::Bump
    }
    fn end_of_tick(_: Duration) -> Self {
        Msg::End
    }
}

#[test]
fn a_bridge_nobody_can_answer_fails_at_once_instead_of_waiting_for_ever() {
    // No participant (or every participant's port dropped): nobody can end
    // the tick. The bridge keeps a reply port of its own, so the channel
    // never reports the actors gone; with no deadline the step never returns.
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        let (_clock, driver) = Clock::lockstep();
        let mut bridge = LockstepBridge::<Msg>::new(driver, Duration::MAX);
        drop(bridge.port_for("/root/controller"));
        let frames = sim_backend::Frames::default();
        let rt = tokio::runtime::Builder::new_current_thread()
            .enable_time()
            .build()
            .unwrap();
        let r = rt
            .block_on(bridge.step(&frames))
            .map(|_| ())
            .map_err(|e| e.to_string());
        let _ = tx.send(r);
    });
    match rx.recv_timeout(Duration::from_secs(10)) {
        Ok(r) => assert!(r.is_err(), "{r:?}"),
        Err(_) => panic!("LockstepBridge::step with no one to answer: no result after 10 s (hang)"),
    }
}
