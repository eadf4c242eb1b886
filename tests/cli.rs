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
    let dir = std::env::temp_dir().join(format!("petrinav-cli-sim-hostile-{}", std::process::id()));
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

/// Runs petrinav, killing it after `secs` seconds: a hang is a failure,
/// not a test that never ends.
fn petrinav_within(secs: u64, args: &[&str]) -> (Option<i32>, String, String) {
    use std::time::{Duration, Instant};
    let mut child = Command::new(env!("CARGO_BIN_EXE_petrinav"))
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("the binary runs");
    let t0 = Instant::now();
    loop {
        if let Some(_status) = child.try_wait().expect("wait") {
            let out = child.wait_with_output().expect("output");
            return (
                out.status.code(),
                String::from_utf8_lossy(&out.stdout).into_owned(),
                String::from_utf8_lossy(&out.stderr).into_owned(),
            );
        }
        if t0.elapsed() > Duration::from_secs(secs) {
            child.kill().ok();
            panic!("{args:?} did not finish within {secs} s");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[test]
fn hostile_input_ends_within_seconds_with_an_answer_or_exit_2_and_a_clear_message() {
    let dir = std::env::temp_dir().join(format!("petrinav-cli-hostile-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let write = |name: &str, text: &str| {
        let p = dir.join(name);
        std::fs::write(&p, text).unwrap();
        p.display().to_string()
    };
    let zero_pivot = write(
        "zero_pivot.toml",
        "name = \"zp\"\n[[place]]\nname = \"P0\"\ninitial = 64\n[[place]]\nname = \"P1\"\n[[place]]\nname = \"P2\"\n\
         [[transition]]\nname = \"fast\"\nrate = 3.0\ninputs = [\"P0\"]\noutputs = [\"P1\"]\n\
         [[transition]]\nname = \"slow\"\nrate = 1.0\ninputs = [\"P0\"]\noutputs = [\"P1\"]\n\
         [[transition]]\nname = \"hop\"\nkind = \"immediate\"\ninputs = [\"P1\"]\noutputs = [\"P2\"]\n\
         [[transition]]\nname = \"back\"\nrate = 2.0\ninputs = [\"P2\"]\noutputs = [\"P0\"]\n",
    );
    let trap = write(
        "trap.toml",
        "name = \"trap\"\n[[place]]\nname = \"R0\"\ninitial = 300\n[[place]]\nname = \"R1\"\n[[place]]\nname = \"R2\"\n\
         [[transition]]\nname = \"a\"\nkind = \"immediate\"\ninputs = [\"R0\"]\noutputs = [\"R1\"]\n\
         [[transition]]\nname = \"b\"\nkind = \"immediate\"\ninputs = [\"R1\"]\noutputs = [\"R2\"]\n\
         [[transition]]\nname = \"c\"\nkind = \"immediate\"\ninputs = [\"R2\"]\noutputs = [\"R0\"]\n",
    );
    let abc = write(
        "abc.toml",
        "name = \"abc\"\n[[place]]\nname = \"A\"\n[[place]]\nname = \"B\"\n[[place]]\nname = \"C\"\n\
         [[transition]]\nname = \"src\"\nrate = 1.0\noutputs = [\"A\", \"B\", \"C\"]\n",
    );
    let wrap = write(
        "wrap.toml",
        "name = \"wrap\"\n[[place]]\nname = \"A\"\ninitial = 4294967295\n\
         [[transition]]\nname = \"src\"\nrate = 1.0\noutputs = [\"A\"]\n",
    );
    let net = "config/nets/error_recoverer.toml";
    let deep = format!("m={}P0{}", "(".repeat(6000), ")".repeat(6000));
    // (args, expected exit code, what stderr must contain)
    let cases: Vec<(Vec<&str>, i32, Vec<&str>)> = vec![
        (
            vec!["gspn", "analyze", net, "--measure", "m=€"],
            2,
            vec!["`m`", "€", "column 1"],
        ),
        (
            vec!["gspn", "analyze", net, "--measure", "m=P(Ä > 0)"],
            2,
            vec!["`Ä`"],
        ),
        (
            vec!["gspn", "analyze", net, "--measure", &deep],
            2,
            vec!["`m`", "deep"],
        ),
        (vec!["gspn", "analyze", &zero_pivot], 0, vec![]),
        (
            vec!["gspn", "analyze", &zero_pivot, "--method", "direct"],
            0,
            vec![],
        ),
        (
            vec!["gspn", "analyze", &trap],
            2,
            vec!["trap.toml", "timeless trap", "45451"],
        ),
        (vec!["gspn", "simulate", net, "--horizon", "10"], 0, vec![]),
        (vec!["gspn", "simulate", net, "--horizon", "5"], 0, vec![]),
        (
            vec![
                "gspn",
                "simulate",
                net,
                "--horizon",
                "1e300",
                "--max-firings",
                "100000",
            ],
            2,
            vec!["--max-firings"],
        ),
        (
            vec![
                "gspn",
                "simulate",
                net,
                "--horizon",
                "10",
                "--batches",
                "100000000",
            ],
            2,
            vec!["batches"],
        ),
        (
            vec!["gspn", "analyze", &abc, "--max-states", "10000"],
            2,
            vec!["exceeds --max-states 10000"],
        ),
        (
            vec!["gspn", "analyze", &wrap],
            2,
            vec!["wrap.toml", "`A`", "2^31"],
        ),
        (
            vec!["gspn", "simulate", &wrap, "--horizon", "10"],
            2,
            vec!["`A`", "2^31"],
        ),
        (
            vec![
                "gspn",
                "analyze",
                net,
                "--tolerance",
                "0",
                "--method",
                "iterative",
            ],
            2,
            vec!["--tolerance"],
        ),
        (
            vec!["gspn", "transient", net, "--time", "1", "--epsilon", "0"],
            2,
            vec!["epsilon"],
        ),
        (
            vec!["gspn", "transient", net, "--time", "1", "--epsilon", "NaN"],
            2,
            vec!["epsilon"],
        ),
    ];
    for (args, code, needles) in cases {
        let shown: Vec<String> = args.iter().map(|a| a.chars().take(40).collect()).collect();
        let (got, _, err) = petrinav_within(30, &args);
        assert_eq!(got, Some(code), "{shown:?}: {err}");
        assert!(!err.contains("panicked"), "{shown:?}: {err}");
        if code == 2 {
            assert!(err.starts_with("error: "), "{shown:?}: {err}");
        }
        for n in needles {
            assert!(err.contains(n), "{shown:?}: `{n}` not in {err}");
        }
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn thirty_source_fed_places_stop_at_max_memory_with_exit_2_within_seconds() {
    let dir = std::env::temp_dir().join(format!("petrinav-cli-mem-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let mut toml = String::from("name = \"thirty\"\n");
    for i in 0..30 {
        toml += &format!("[[place]]\nname = \"p{i}\"\n");
    }
    for i in 0..30 {
        toml += &format!("[[transition]]\nname = \"src{i}\"\nrate = 1.0\noutputs = [\"p{i}\"]\n");
    }
    let net = dir.join("thirty.toml");
    std::fs::write(&net, toml).unwrap();
    let net = net.to_str().unwrap();
    for (budget, shown) in [("64M", "67108864"), ("67108864", "67108864")] {
        let (code, _, err) = petrinav_within(30, &["gspn", "analyze", net, "--max-memory", budget]);
        assert_eq!(code, Some(2), "{err}");
        assert!(err.starts_with("error: "), "{err}");
        assert!(
            err.contains(&format!("exceeds --max-memory {shown} bytes")),
            "{err}"
        );
        assert!(!err.contains("panicked"), "{err}");
    }
    for bad in ["0", "lots", "64X", "99999999999T"] {
        let (code, _, err) = petrinav_within(30, &["gspn", "analyze", net, "--max-memory", bad]);
        assert_eq!(code, Some(2), "{bad}: {err}");
        assert!(err.contains("--max-memory"), "{bad}: {err}");
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_closed_pipe_ends_the_output_quietly_not_with_a_panic() {
    use std::process::Stdio;
    let mut child = Command::new(env!("CARGO_BIN_EXE_petrinav"))
        .args([
            "gspn",
            "analyze",
            "config/nets/error_recoverer.toml",
            "--json",
        ])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("the binary runs");
    // Close the reading end before it writes: like `| head -c 0`.
    drop(child.stdout.take());
    let out = child.wait_with_output().expect("it ends");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!err.contains("panicked"), "{err}");
}

#[test]
fn a_run_config_with_an_unknown_key_exits_2_naming_file_line_and_key() {
    let dir = std::env::temp_dir().join(format!("petrinav-cli-run-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    // The log of the run before, in the same folder, survives the failure.
    std::fs::write(dir.join("log.jsonl"), "the previous run's log\n").unwrap();
    let bad = dir.join("bad.toml");
    std::fs::write(
        &bad,
        "scenario = \"x.toml\"\n\n[mobile.path_planner]\nkindd = \"astar\"\n",
    )
    .unwrap();
    let out = petrinav(&[
        "run",
        "--config",
        bad.to_str().unwrap(),
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("bad.toml") && err.contains("line 4") && err.contains("kindd"),
        "{err}"
    );
    assert!(!err.contains("panicked"), "{err}");
    assert_eq!(
        std::fs::read_to_string(dir.join("log.jsonl")).unwrap(),
        "the previous run's log\n"
    );
    assert!(
        dir.join("log.jsonl.failed").is_file(),
        "the failed run's own log is kept apart"
    );
    // A missing scenario is named too.
    std::fs::write(&bad, "scenario = \"nowhere.toml\"\n").unwrap();
    let out = petrinav(&[
        "run",
        "--config",
        bad.to_str().unwrap(),
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("nowhere.toml"));
    // A net file that is not one, and a scenario whose map is missing:
    // exit 2, naming the file, never a panic.
    let root = env!("CARGO_MANIFEST_DIR");
    let net = dir.join("net.toml");
    std::fs::write(&net, "name = \"broken\"\n[[place]]\nname = 3\n").unwrap();
    let scenario = dir.join("no_map.toml");
    let text = std::fs::read_to_string(format!("{root}/config/scenarios/path_blocking.toml"))
        .unwrap()
        .replace(
            "map = \"../maps/office.yaml\"",
            "map = \"../maps/gone.yaml\"",
        );
    std::fs::write(&scenario, text).unwrap();
    for (config, names) in [
        (
            format!("scenario = \"{root}/config/scenarios/path_blocking.toml\"\n[recovery]\nnet = \"net.toml\"\n"),
            "net.toml",
        ),
        ("scenario = \"no_map.toml\"\n".to_string(), "gone.yaml"),
    ] {
        std::fs::write(&bad, config).unwrap();
        let out = petrinav(&["run", "--config", bad.to_str().unwrap(), "--out", dir.to_str().unwrap()]);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{err}");
        assert!(err.contains(names) && !err.contains("panicked"), "{err}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn run_writes_the_summary_the_trajectory_its_plot_and_the_log_into_out() {
    let dir = std::env::temp_dir().join(format!("petrinav-run-out-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let d = dir.to_str().expect("a UTF-8 temp dir");
    let out = petrinav(&["run", "--out", d, "--trace"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["goal_reached"][0]["reached"], true);
    let csv = std::fs::read_to_string(dir.join("trajectory.csv")).unwrap();
    let mut lines = csv.lines();
    assert_eq!(
        lines.next(),
        Some("t_s,x,y,theta,est_x,est_y,est_theta,std_xy_m,std_theta_rad,behavior")
    );
    // Every tick names its behaviour, and both of §5.3's appear in order.
    let behaviours: Vec<&str> = lines.map(|l| l.rsplit(',').next().unwrap_or("")).collect();
    let first_ct = behaviours.iter().position(|b| *b == "contour_tracking");
    assert!(first_ct.is_some_and(|i| behaviours[..i].iter().all(|b| *b == "auto_move")));
    let svg = std::fs::read_to_string(dir.join("trajectory.svg")).unwrap();
    assert!(svg.starts_with("<svg") && svg.contains("contour_tracking"));
    // The log has the firings, each a JSON line.
    let log = std::fs::read_to_string(dir.join("log.jsonl")).unwrap();
    let fired: Vec<serde_json::Value> = log
        .lines()
        .map(|l| serde_json::from_str(l).expect("a JSON line"))
        .filter(|v: &serde_json::Value| v["fields"]["message"] == "fired")
        .collect();
    let names: Vec<&str> = fired
        .iter()
        .filter_map(|v| v["fields"]["transition"].as_str())
        .collect();
    assert_eq!(
        names,
        summary["firings"]
            .as_array()
            .unwrap()
            .iter()
            .filter_map(|v| v.as_str())
            .collect::<Vec<_>>()
    );
    assert!(dir.join("trace.json").is_file());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn experiments_write_their_summary_fields_and_plots() {
    let dir = std::env::temp_dir().join(format!("petrinav-experiments-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let read = |name: &str| -> serde_json::Value {
        let out_dir = dir.join(name);
        let out = petrinav(&["experiment", name, "--out", out_dir.to_str().unwrap()]);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        serde_json::from_str(&std::fs::read_to_string(out_dir.join("summary.json")).unwrap())
            .unwrap()
    };
    let pose = read("pose-uncertainty");
    for key in ["mean_position_std_m", "mean_heading_std_rad"] {
        let (c, s) = (
            pose[key]["coincident"].as_f64(),
            pose[key]["stale"].as_f64(),
        );
        assert!(c.zip(s).is_some_and(|(c, s)| s > c), "{key}: {pose}");
    }
    for plot in ["position_std.svg", "heading_std.svg"] {
        let svg = std::fs::read_to_string(dir.join("pose-uncertainty").join(plot)).unwrap();
        assert!(
            svg.contains("coincident") && svg.contains("stale"),
            "{plot}"
        );
    }
    let map = read("map-update");
    assert!(
        map["moved_object_error_m"]
            .as_f64()
            .is_some_and(|e| e < 0.15),
        "{map}"
    );
    let tasks = map["rates_after_each_task"].as_array().unwrap();
    // §5.2: once the moved object is seen, λ3 overtakes λ1.
    assert!(tasks
        .iter()
        .any(|t| t["rates"]["t3"].as_f64() > t["rates"]["t1"].as_f64()));
    assert!(map["firings"].as_array().is_some_and(|f| !f.is_empty()));
    assert!(
        dir.join("map-update/rates.md").is_file()
            && dir.join("map-update/object_map.svg").is_file()
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn logs_prints_the_timeline_and_filters_by_actor_time_and_level() {
    let dir = std::env::temp_dir().join(format!("petrinav-logs-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let d = dir.to_str().unwrap();
    assert!(petrinav(&["run", "--out", d]).status.success());
    let log = dir.join("log.jsonl");
    let log = log.to_str().unwrap();
    let text = |args: &[&str]| {
        let out = petrinav(args);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        String::from_utf8(out.stdout).unwrap()
    };
    // §5.3's firings and switches, in order, with their simulated times.
    let timeline = text(&["logs", log, "--timeline"]);
    let fires: Vec<&str> = timeline
        .lines()
        .filter_map(|l| l.split("fire ").nth(1)?.split_whitespace().next())
        .collect();
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    let firings: Vec<&str> = summary["firings"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(|v| v.as_str())
        .collect();
    assert_eq!(fires, firings, "{timeline}");
    assert!(
        fires.contains(&"t11") && fires.contains(&"t13"),
        "{timeline}"
    );
    assert!(
        timeline.contains("behaviour contour_tracking"),
        "{timeline}"
    );
    // The mobile framework's events after 1 s: AutoMove's no-path reports.
    let mobile = text(&["logs", log, "--actor", "/root/mobile", "--since", "1"]);
    assert!(
        !mobile.is_empty() && mobile.lines().all(|l| l.contains("/root/mobile/")),
        "{mobile}"
    );
    let none = text(&["logs", log, "--event", "fired", "--since", "100000"]);
    assert_eq!(none, "");
    let warn = text(&["logs", log, "--level", "error"]);
    assert!(!warn.contains("INFO"), "{warn}");
    // A line that is not JSON: exit 2, naming the file and the line.
    let bad = dir.join("bad.jsonl");
    std::fs::write(&bad, "{\"level\":\"INFO\",\"fields\":{}}\nnot json\n").unwrap();
    let out = petrinav(&["logs", bad.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("bad.jsonl: line 2"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_fault_at_a_time_too_large_for_a_duration_exits_2_naming_the_key_not_a_panic() {
    let dir = std::env::temp_dir().join(format!("petrinav-cli-fault-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let config = dir.join("huge.toml");
    std::fs::write(
        &config,
        format!(
            "scenario = \"{}/config/scenarios/path_blocking.toml\"\n\
             [recovery]\nnet = \"{}/config/nets/error_recoverer.toml\"\n\
             [[faults]]\nactor = \"/root/mobile/auto_move\"\nat_s = 1e300\n",
            env!("CARGO_MANIFEST_DIR"),
            env!("CARGO_MANIFEST_DIR")
        ),
    )
    .unwrap();
    let out = petrinav(&[
        "run",
        "--config",
        config.to_str().unwrap(),
        "--out",
        dir.join("out").to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("huge.toml") && err.contains("at_s") && !err.contains("panicked"),
        "{err}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_thread_count_out_of_range_exits_2_instead_of_spawning_it() {
    // A million worker threads or eval jobs took gigabytes and the machine
    // before a run even began.
    for args in [
        &["bench", "stack", "--workers", "1000000"][..],
        &["bench", "stack", "--workers", "257"],
        &["eval", "--jobs", "100000", "--scenarios", "1"],
        &["eval", "--jobs", "0", "--scenarios", "1"],
    ] {
        let out = petrinav(args);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains("is not in"), "{args:?}: {err}");
    }
}
