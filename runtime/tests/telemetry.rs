//! `telemetry::init` writes JSON lines and a Chrome trace, and restarts,
//! escalations and dead letters appear in them with the actor path.

mod common;

use std::time::Duration;

use common::{Log, Msg, Probe};
use runtime::telemetry::{init, TelemetryConfig};
use runtime::{ChildSpec, Clock, SupervisorSpec, System};

#[test]
fn restarts_and_dead_letters_are_traced_with_the_actor_path() {
    let dir = std::env::temp_dir().join(format!("petrinav-telemetry-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let json = dir.join("trace.jsonl");
    let chrome = dir.join("trace.chrome.json");
    let guard = init(&TelemetryConfig {
        default_filter: "trace".into(),
        file_filter: "trace".into(),
        console: false,
        json_file: Some(json.clone()),
        chrome_file: Some(chrome.clone()),
    })
    .unwrap();
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .unwrap();
    rt.block_on(async {
        let log = Log::default();
        let inner = SupervisorSpec::new("mobile")
            .intensity(0, Duration::from_secs(60))
            .child(ChildSpec::worker(
                "auto_move",
                8,
                Probe::spec("auto_move", &log),
            ));
        let spec = SupervisorSpec::new("root")
            .intensity(5, Duration::from_secs(60))
            .child(ChildSpec::supervisor(inner));
        let sys = System::start(spec, Clock::realtime()).await.unwrap();
        let am = sys.addr("/root/mobile/auto_move").unwrap();
        am.tell(Msg::Ping(1)).await.unwrap();
        am.tell(Msg::Panic).await.unwrap();
        log.wait_for("start auto_move", 2).await;
        sys.shutdown().await.unwrap();
    });
    drop(rt);
    drop(guard);
    let text = std::fs::read_to_string(&json).unwrap();
    let lines: Vec<serde_json::Value> = text
        .lines()
        .map(|l| serde_json::from_str(l).expect("every line is JSON"))
        .collect();
    let find = |msg: &str, level: &str| {
        lines
            .iter()
            .find(|v| v["fields"]["message"] == msg && v["level"] == level)
    };
    let dead = find("dead letter", "WARN").expect("a dead-letter event");
    assert_eq!(dead["fields"]["actor"], "/root/mobile/auto_move");
    assert_eq!(dead["fields"]["kind"], "Panic");
    let gave_up = find("giving up; escalating to parent", "ERROR").expect("an escalation event");
    assert_eq!(gave_up["fields"]["actor"], "/root/mobile");
    let restart = find("restarting", "WARN").expect("a restart event");
    assert_eq!(restart["fields"]["actor"], "/root/mobile");
    // Handled messages are events inside the actor's span.
    let handled = lines
        .iter()
        .find(|v| v["fields"]["message"] == "handle" && v["fields"]["kind"] == "Ping")
        .expect("a handled-message event");
    assert_eq!(handled["span"]["path"], "/root/mobile/auto_move");
    // The Chrome trace is one JSON array of events Perfetto can open.
    let chrome: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&chrome).unwrap()).unwrap();
    let events = chrome.as_array().expect("an array of trace events");
    assert!(
        events.iter().any(|e| e["name"] == "actor"),
        "no actor span in the Chrome trace"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}
