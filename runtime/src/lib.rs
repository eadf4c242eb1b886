//! The actor core of petrinav: actors, bounded mailboxes, supervision trees
//! that follow Erlang/OTP, the clock every timer goes through, and the
//! tracing setup.
//!
//! # Where this sits
//!
//! This is the "runtime" box under every framework of Fig. 3 of the paper.
//! Every primitive module and general component (PathPlanner, AutoMove,
//! ErrorRecoverer, …) is an [`Actor`]; every control component is a
//! supervisor built from a [`SupervisorSpec`]. The crate depends on tokio,
//! crossbeam-channel and tracing only; it knows nothing of robots.
//! `components` and `supervisors` build on it.
//!
//! # Components reach only their supervisor
//!
//! An actor is handed a [`Context`], never an [`Addr`]. The context can send a
//! message to exactly one place: the actor's supervisor, whose *router*
//! decides where it goes (a sibling, the supervisor's own parent, or nowhere).
//! Child specs are built before any child exists and children are spawned by
//! the supervisor, so a component has no way to obtain a sibling's address:
//! the separation of Fig. 1b is a property of the types, not a convention.
//! [`Addr`]s exist only outside the tree ([`System::addr`]), for the
//! simulator or a robot driver to inject sensor data.
//!
//! ```compile_fail
//! use runtime::{Context, Message};
//! struct Note;
//! impl Message for Note {}
//! // A component holding only its context cannot look a sibling up:
//! fn reach_sibling(ctx: &Context<Note>) {
//!     let _ = ctx.addr("/root/mobile/path_planner");
//! }
//! ```
//!
//! Routing happens in the sender's own task: the router is the supervisor's
//! function, shared by its children, so a routed message costs one mailbox
//! hop like a direct one (see `petrinav bench runtime`).
//!
//! # Supervision semantics
//!
//! These mirror OTP's `supervisor` module; each line has a test in
//! `tests/supervision.rs` named for it.
//!
//! | situation | what happens | test |
//! |---|---|---|
//! | start | children start one after another, in spec order | `children_start_in_order_and_stop_in_reverse` |
//! | stop | children are stopped in reverse start order; each gets its `stopping` hook | `children_start_in_order_and_stop_in_reverse` |
//! | child misses its shutdown timeout | it is aborted and the stop goes on | `child_missing_shutdown_timeout_is_aborted` |
//! | failure under `one_for_one` | only the failed child is restarted | `one_for_one_restarts_only_the_failed_child` |
//! | failure under `one_for_all` | the others are stopped in reverse order, then all start again in order | `one_for_all_restarts_every_sibling` |
//! | failure under `rest_for_one` | the children started after it are stopped in reverse order, then it and they start again | `rest_for_one_restarts_younger_siblings_only` |
//! | a handler panics | a failure; the message is dropped as a dead letter with the path and panic text, never retried | `poison_message_is_dead_lettered_not_retried` |
//! | a handler returns `Err` | a failure, like a panic | `returned_error_is_a_failure` |
//! | `permanent` child exits normally | restarted (OTP: permanent children always are) | `permanent_child_restarted_after_normal_exit` |
//! | `transient` child exits normally | not restarted | `transient_child_not_restarted_after_normal_exit` |
//! | `transient` child fails | restarted | `transient_child_restarted_after_failure` |
//! | `temporary` child fails | never restarted, not even by a sibling's `one_for_all` | `temporary_child_never_restarted` |
//! | more than `intensity` restarts within `period` | all children stopped in reverse order, the supervisor fails, its parent handles that failure | `intensity_exceeded_escalates_to_parent` |
//! | restarts spread wider than `period` | no escalation: old restarts fall out of the window | `restarts_outside_the_period_do_not_escalate` |
//! | the root gives up | [`System::wait`] returns the reason; [`System::exit_code`] prints it and the program exits with code 1 | `root_giving_up_ends_the_system_with_the_reason`, `root_giving_up_exits_the_program_with_the_reason` |
//! | messages sent while a child restarts | wait in its mailbox and are delivered to the new instance | `messages_sent_during_restart_are_delivered` |
//! | a restarted child | receives the failure reason in its `restarted` hook | `restarted_hook_receives_the_failure_reason` |
//!
//! Every restart, escalation and dead letter is a `tracing` event at `warn`
//! or `error` with the actor path, for example `/root/mobile/auto_move`.
//!
//! # Time
//!
//! All timers go through [`Clock`]: [`Clock::realtime`] follows the wall
//! clock; [`Clock::lockstep`] is simulated time that moves only when the
//! simulator says so. See [`clock`] for the tick handshake between the
//! simulator thread and the actors. Shutdown timeouts are the one exception:
//! they bound how long the *process* waits, so they use the wall clock even
//! in lockstep mode, where simulated time may never advance again.

mod actor;
pub mod clock;
mod mailbox;
mod panic;
mod supervisor;
mod system;
pub mod telemetry;

pub use actor::{Actor, Context, Failure, Flow, Message, Timer};
pub use clock::Clock;
pub use mailbox::{Addr, AskError, Reply, TellError};
pub use supervisor::{
    ChildSpec, Names, Restart, Route, RouteFrom, SpecError, Strategy, SupervisorSpec,
};
pub use system::{DeadLetter, System, SystemError};
pub use telemetry::ActorStats;
