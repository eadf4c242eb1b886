//! When the root supervisor gives up, the program exits with the reason
//! and a non-zero code. The test runs itself as a child process that builds
//! a failing tree, so what is checked is a real process exit.

mod common;

use std::process::Command;
use std::time::Duration;

use common::{Log, Msg, Probe};
use runtime::{ChildSpec, Clock, SupervisorSpec, System};

const CHILD: &str = "PETRINAV_EXIT_CODE_CHILD";

/// In the child: a root that allows no restart, and a child that fails.
fn child_main() -> ! {
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .unwrap();
    let code = rt.block_on(async {
        let log = Log::default();
        let spec = SupervisorSpec::new("root")
            .intensity(0, Duration::from_secs(60))
            .child(ChildSpec::worker(
                "auto_move",
                4,
                Probe::spec("auto_move", &log),
            ));
        let sys = System::start(spec, Clock::realtime()).await.unwrap();
        sys.addr("/root/auto_move")
            .unwrap()
            .tell(Msg::Fail)
            .await
            .unwrap();
        sys.exit_code().await
    });
    // ExitCode has no accessor; FAILURE is 1 on every platform Rust supports.
    std::process::exit(if code == std::process::ExitCode::SUCCESS {
        0
    } else {
        1
    })
}

#[test]
fn root_giving_up_exits_the_program_with_the_reason() {
    if std::env::var_os(CHILD).is_some() {
        child_main();
    }
    let out = Command::new(std::env::current_exe().unwrap())
        .args([
            "--exact",
            "root_giving_up_exits_the_program_with_the_reason",
            "--nocapture",
        ])
        .env(CHILD, "1")
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("error: the root supervisor gave up: /root: reached max restart intensity"),
        "{err}"
    );
    assert!(
        err.contains("/root/auto_move: handling `Fail`: asked to fail"),
        "{err}"
    );
}
