//! The command line as other tools see it: stable JSON keys, exit code 2 on
//! bad input, never a panic.

use std::process::Command;

fn petrinav(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_petrinav"))
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("the binary runs")
}

/// Runs a command that must succeed and print one JSON object.
fn petrinav_json(args: &[&str]) -> serde_json::Value {
    let out = petrinav(args);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("one JSON object")
}

#[test]
fn analyze_json_has_the_stable_keys() {
    let v = petrinav_json(&[
        "gspn",
        "analyze",
        "config/nets/error_recoverer.toml",
        "--measure",
        "ready=P(P0 > 0)",
        "--json",
    ]);
    for key in [
        "reachable",
        "tangible",
        "vanishing",
        "dead",
        "place_marked",
        "mean_tokens",
        "throughput",
        "measures",
        "method",
        "residual",
        "timing_s",
        "steady_state",
    ] {
        assert!(v.get(key).is_some(), "missing {key}");
    }
    assert_eq!(v["reachable"], 8);
    assert_eq!(v["tangible"], 6);
    assert!(v["measures"]["U_AutoMove"].is_number());
    assert!(v["measures"]["ready"].is_number());
    assert!(v["timing_s"]["explore"].is_number() && v["timing_s"]["solve"].is_number());
    assert_eq!(v["steady_state"].as_array().unwrap().len(), 6);
    // Exploration holds at least a table slot and the packed marking per state.
    let per_marking = v["exploration_bytes_per_marking"].as_f64().unwrap();
    assert!(per_marking >= 16.0, "{per_marking}");
    assert!(v["markings_per_s"].as_f64().unwrap() > 0.0);
    if cfg!(target_os = "linux") {
        let cpu = &v["reachability_cpu_s"];
        for part in ["user", "system"] {
            assert!(cpu[part].as_f64().is_some_and(|s| s >= 0.0), "{cpu}");
        }
    }
}

#[test]
fn bad_input_exits_2_with_a_message_naming_the_file() {
    let dir = std::env::temp_dir().join(format!("petrinav-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let bad = dir.join("bad.toml");
    std::fs::write(&bad, "name = \"x\"\n[[place]]\nname = \"p\"\ntokens = 1\n").unwrap();
    let cases: Vec<Vec<String>> = vec![
        vec!["gspn".into(), "analyze".into(), bad.display().to_string()],
        vec![
            "gspn".into(),
            "analyze".into(),
            "does/not/exist.toml".into(),
        ],
        vec!["gspn".into(), "analyze".into(), "README.md".into()],
        vec![
            "gspn".into(),
            "analyze".into(),
            "config/nets/error_recoverer.toml".into(),
            "--measure".into(),
            "m=P(nowhere > 1)".into(),
        ],
    ];
    for args in cases {
        let refs: Vec<&str> = args.iter().map(String::as_str).collect();
        let out = petrinav(&refs);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.starts_with("error: "), "{err}");
        assert!(!err.contains("panicked"), "{err}");
    }
    let out = petrinav(&["gspn", "analyze", &bad.display().to_string()]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("bad.toml") && err.contains("tokens"), "{err}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn unbounded_net_is_a_clear_error_not_out_of_memory() {
    let dir = std::env::temp_dir().join(format!("petrinav-cli-ub-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let net = dir.join("unbounded.toml");
    std::fs::write(
        &net,
        "name = \"u\"\n[[place]]\nname = \"p\"\n[[transition]]\nname = \"t\"\nrate = 1.0\noutputs = [\"p\"]\n",
    )
    .unwrap();
    let out = petrinav(&[
        "gspn",
        "analyze",
        &net.display().to_string(),
        "--max-states",
        "5000",
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("--max-states 5000"), "{err}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn bench_runtime_json_has_the_stable_keys() {
    let v = petrinav_json(&[
        "bench",
        "runtime",
        "--messages",
        "20000",
        "--repeat",
        "1",
        "--json",
    ]);
    for key in [
        "routed_msgs_per_s",
        "direct_msgs_per_s",
        "throughput_ratio",
        "routed_p99_us",
        "direct_p99_us",
    ] {
        let x = v[key].as_f64();
        assert!(x.is_some_and(|x| x > 0.0), "{key}: {:?}", v[key]);
    }
}

#[test]
fn bench_runtime_rejects_a_zero_repeat_with_exit_code_2() {
    let out = petrinav(&["bench", "runtime", "--repeat", "0"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--repeat"));
}

#[test]
fn bench_sim_json_reports_the_realtime_factor_and_scaling() {
    let v = petrinav_json(&["bench", "sim", "--seconds", "5", "--repeat", "1", "--json"]);
    assert!(v["realtime_factor"].as_f64().is_some_and(|f| f > 1.0));
    assert_eq!(v["beam_scaling"].as_array().map(Vec::len), Some(5));
    assert_eq!(v["people_scaling"].as_array().map(Vec::len), Some(5));
}

#[test]
fn sim_run_on_a_bad_scenario_exits_2_naming_the_key() {
    let dir = std::env::temp_dir().join(format!("petrinav-cli-sim-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let bad = dir.join("bad.toml");
    let map = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("config/maps/office.yaml");
    std::fs::write(
        &bad,
        format!(
            "map = {:?}\nseed = 1\n[robot]\nstart = [5.0, 5.0, 0.0]\n[[goals]]\npose = [99.0, 5.0, 0.0]\n",
            map.display().to_string()
        ),
    )
    .unwrap();
    let out = petrinav(&["sim", "run", bad.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("bad.toml") && err.contains("`goals[0].pose`"),
        "{err}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn sim_run_refuses_hostile_arguments_and_values_with_exit_2() {
    let dir = std::env::temp_dir().join(format!("petrinav-cli-hostile-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let map = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("config/maps/office.yaml");
    let nan = dir.join("nan.toml");
    std::fs::write(
        &nan,
        format!(
            "map = {:?}\nseed = 1\n[robot]\nstart = [5.0, 5.0, nan]\n",
            map.display().to_string()
        ),
    )
    .unwrap();
    let scenario = "config/scenarios/path_blocking.toml";
    for (args, want) in [
        (vec!["sim", "run", nan.to_str().unwrap()], "`robot.start`"),
        (
            vec!["sim", "run", scenario, "--seconds", "1e20"],
            "--seconds",
        ),
        (
            vec!["sim", "run", scenario, "--seconds", "nan"],
            "--seconds",
        ),
        (
            vec!["sim", "run", scenario, "--realtime", "inf"],
            "--realtime",
        ),
    ] {
        let out = petrinav(&args);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(want), "{args:?}: {err}");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn sim_run_without_goals_runs_the_whole_time_with_another_seed() {
    let out = petrinav(&["sim", "run", "/dev/null"]);
    assert_eq!(out.status.code(), Some(2));
    let dir = std::env::temp_dir().join(format!("petrinav-cli-nogoal-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let map = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("config/maps/office.yaml");
    let s = dir.join("idle.toml");
    std::fs::write(
        &s,
        format!(
            "name = \"idle\"\nmap = {:?}\nseed = 1\n[robot]\nstart = [5.0, 5.0, 0.0]\n",
            map.display().to_string()
        ),
    )
    .unwrap();
    let out = petrinav(&[
        "sim",
        "run",
        s.to_str().unwrap(),
        "--seconds",
        "3",
        "--seed",
        "9",
    ]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(text.contains("idle: 3.0 s simulated"), "{text}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn sim_run_records_a_trajectory() {
    let dir = std::env::temp_dir().join(format!("petrinav-cli-rec-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let csv = dir.join("run.csv");
    let out = petrinav(&[
        "sim",
        "run",
        "config/scenarios/pose_uncertainty.toml",
        "--variant",
        "stale_map",
        "--seconds",
        "10",
        "--record",
        csv.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = std::fs::read_to_string(&csv).unwrap();
    let mut lines = text.lines();
    let header = lines.next().unwrap();
    // The robot, then the five objects' poses (the scenario has no people).
    assert!(
        header.starts_with("t,x,y,theta,est_x,est_y,est_theta,events,o1_x,o1_y,o1_theta,o2_x"),
        "{header}"
    );
    let first: Vec<&str> = lines.next().unwrap().split(',').collect();
    assert_eq!(first.len(), 8 + 5 * 3, "{first:?}");
    assert_eq!(first[8], "8.0000", "object 1's x: {first:?}");
    // The dead-reckoning estimate is recorded beside the truth.
    assert!(first[4].parse::<f64>().is_ok(), "{first:?}");
    // One row per tick of 10 s at 20 Hz, and the state after the last.
    assert_eq!(lines.count(), 200);
    std::fs::remove_dir_all(&dir).unwrap();
}
