//! The actor core of petrinav: actors, bounded mailboxes, supervision trees
//! that follow Erlang/OTP, the clock every timer goes through, and the
//! tracing setup.
//!
//! # Where this sits
//!
//! This is the "runtime" box under every framework of Fig. 3 of the paper.
//! Every primitive module and general component (PathPlanner, AutoMove,
//! ErrorRecoverer, …) is an [`Actor`]; every control component is a
//! supervisor built from a [`SupervisorSpec`]. The crate depends on tokio
//! and tracing only; it knows nothing of robots.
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
//! These mirror OTP's `supervisor` module, with the few rules a robot needs
//! that OTP does not have (marked *beyond OTP*). Each line has a test named
//! for it, in `tests/supervision.rs`, `tests/failure_paths.rs`,
//! `tests/hostile_cases.rs` or `tests/component_api.rs`.
//!
//! | situation | what happens | test |
//! |---|---|---|
//! | start | children start one after another, in spec order | `children_start_in_order_and_stop_in_reverse` |
//! | stop | children are stopped in reverse start order; each gets its `stopping` hook | `children_start_in_order_and_stop_in_reverse` |
//! | an actor asked to stop has messages queued | as an OTP process that traps exits, it handles those first, then `stopping` runs; sends from `stopping` wait for room (within the shutdown timeout) | `an_event_emitted_from_stopping_waits_for_room_in_a_running_control_actor` |
//! | a stop request while failures keep coming | honoured between restart rounds: a child that fails to restart for ever cannot starve shutdown | `shutdown_is_not_starved_by_a_child_that_keeps_failing_to_restart` |
//! | child misses its shutdown timeout | it is aborted and the stop goes on | `child_missing_shutdown_timeout_is_aborted` |
//! | child blocks its thread past the timeout | abort cannot reach it; after a short grace the supervisor logs it as not stopped and goes on without it (blocking work belongs on [`Context::blocking`]); when the thread wakes it handles nothing more, and what is queued goes to the next instance or, if none will run, becomes dead letters (queued asks fail with `Dropped`) | `shutdown_goes_on_without_a_child_that_blocks_its_thread`, `blocking_work_on_the_blocking_pool_keeps_the_actor_stoppable`, `a_request_queued_for_a_child_abandoned_at_shutdown_is_dropped_not_left_waiting`, `messages_queued_for_an_abandoned_child_of_a_subtree_given_up_on_become_dead_letters` |
//! | a child fails to start at boot (factory, `restarted` or `started` fails or panics) | OTP's `failed_to_start_child`: no later child starts, the started ones stop in reverse order, [`System::start`] returns [`SystemError::FailedToStart`] with the innermost path | `a_child_failing_in_started_fails_the_boot_with_its_path` |
//! | a child does not start within its start timeout (*beyond OTP*) | an actor is aborted, a supervisor is asked to stop (so the children it started stop properly); the start fails as above | `a_child_hanging_in_started_fails_the_boot_at_its_start_timeout`, `a_subtree_missing_its_start_timeout_still_stops_the_children_it_started` |
//! | a restarted child fails to start | a failure of that child, counted in the intensity; the rest of the round waits for it | `a_child_failing_to_restart_counts_as_a_failure_and_escalates` |
//! | a start hook sends to a sibling not started yet, whose mailbox is full, or that stops running while it waits (*beyond OTP*) | the send fails at once with [`TellError::Full`] instead of deadlocking the start | `a_start_hook_flooding_a_younger_sibling_fails_fast_instead_of_deadlocking`, `a_start_hook_waiting_on_a_sibling_that_fails_meanwhile_does_not_deadlock_the_restart` |
//! | an ask that cannot be answered in time: to the asker itself (OTP's `calling_self`), or from a start hook to a sibling not started yet | fails at once with `NotDelivered` | `an_ask_routed_back_to_the_asker_fails_at_once`, `a_start_hook_asking_a_sibling_not_started_yet_does_not_hold_up_the_boot` |
//! | an actor is asked to stop while it waits for a reply | the ask ends with `AskError::Stopping`, so `stopping` runs | `an_actor_waiting_for_a_reply_at_shutdown_still_runs_stopping` |
//! | failure under `one_for_one` | only the failed child is restarted | `one_for_one_restarts_only_the_failed_child` |
//! | failure under `one_for_all` | the others are stopped in reverse order, then all start again in order | `one_for_all_restarts_every_sibling` |
//! | failure under `rest_for_one` | the children started after it are stopped in reverse order, then it and they start again | `rest_for_one_restarts_younger_siblings_only` |
//! | a child in the round fails while the round stops its siblings | part of that round: one round, not one per failure | `failure_while_a_one_for_all_round_stops_siblings_is_absorbed_into_it` |
//! | a child outside the round fails meanwhile | handled after the round, as a round of its own | `failure_of_a_child_outside_the_round_gets_a_round_of_its_own` |
//! | a handler panics | a failure; the message is dropped as a dead letter with the path and panic text, never retried | `poison_message_is_dead_lettered_not_retried` |
//! | a handler returns `Err` | a failure, like a panic | `returned_error_is_a_failure` |
//! | a handler fails or panics | `stopping` runs on that instance first (OTP's `terminate/2`) | `stopping_runs_when_a_handler_fails_or_panics` |
//! | `stopping` panics | traced at `error`; after [`Flow::Stop`] the exit is a failure (a transient child is restarted) | `a_panic_in_stopping_after_a_normal_exit_is_a_failure` |
//! | an actor is stopped while its send waits for room | the send returns [`TellError::Stopping`], so the handler returns and `stopping` runs | `a_sender_waiting_on_a_stopped_sibling_still_runs_stopping_at_shutdown` |
//! | `permanent` child exits normally | restarted (OTP: permanent children always are) | `permanent_child_restarted_after_normal_exit` |
//! | `transient` child exits normally | not restarted, but kept: a sibling's `one_for_all`/`rest_for_one` round starts it again | `transient_child_not_restarted_after_normal_exit`, `one_for_all_starts_a_normally_exited_transient_child_again` |
//! | `transient` child fails | restarted | `transient_child_restarted_after_failure` |
//! | `temporary` child fails | never restarted, not even by a sibling's `one_for_all` | `temporary_child_never_restarted` |
//! | more than `intensity` restarts within `period` | all children stopped in reverse order, the supervisor fails, its parent handles that failure | `intensity_exceeded_escalates_to_parent` |
//! | restarts spread wider than `period` | no escalation: old restarts fall out of the window | `restarts_outside_the_period_do_not_escalate` |
//! | intensity on a lockstep clock | `period` is simulated time: a crash loop escalates however fast simulated time runs | `a_crash_loop_escalates_when_simulated_time_runs_fast` |
//! | the root gives up | [`System::wait`] returns the reason; [`System::exit_code`] prints it and the program exits with code 1 | `root_giving_up_ends_the_system_with_the_reason`, `root_giving_up_exits_the_program_with_the_reason` |
//! | messages sent while a child restarts | wait in its mailbox and are delivered to the new instance | `messages_sent_during_restart_are_delivered` |
//! | a child will not run again (temporary ended, transient exited normally, subtree given up on) | its mailbox closes: queued messages and later sends are dead letters, `tell` and `ask` fail at once with `Closed`, waiting senders wake | `tell_to_a_dead_temporary_child_is_refused_as_a_dead_letter`, `sibling_routing_to_a_dead_child_gets_closed_at_once`, `ask_to_a_dead_child_fails_at_once_even_on_a_frozen_lockstep_clock` |
//! | the system shuts down or the root gives up | every mailbox closes: waiting senders finish with `Closed`, later `tell`/`try_tell` are refused | `after_shutdown_sends_are_closed_and_waiting_senders_finish` |
//! | a restarted child | receives the failure reason in its `restarted` hook | `restarted_hook_receives_the_failure_reason` |
//! | a control actor fails | it alone is restarted, counted in the intensity | `a_failing_control_actor_is_restarted_alone` |
//! | two children with one name, a `/` in a name, capacity 0 or beyond what a channel holds, a restart period of zero, a router naming no child | [`System::start`] returns [`SystemError::InvalidSpec`] before anything starts | `duplicate_child_names_are_rejected`, `a_zero_capacity_mailbox_is_rejected`, `a_mailbox_capacity_too_large_for_tokio_is_rejected_not_a_panic`, `a_zero_restart_period_is_rejected_or_still_stops_a_crash_loop`, `a_router_naming_an_unknown_child_fails_the_start` |
//! | timers | `send_after` counts from when it is armed; an `interval` ends rather than spin once time reaches `Duration::MAX` | `send_after_counts_its_delay_from_when_it_is_armed`, `an_interval_does_not_spin_once_lockstep_time_reaches_duration_max` |
//!
//! # What components get
//!
//! - **Timers on the clock**: [`Context::send_after`] and
//!   [`Context::interval`] (real or lockstep time; they end with the
//!   instance). See `examples/timers.rs`.
//! - **Request and reply inside the tree**: [`Context::ask`] routes a request
//!   carrying a [`Reply`] and awaits it with a timeout on the clock. See
//!   `examples/ask_in_tree.rs`.
//! - **Supervisors that act**: [`SupervisorSpec::control`] gives a supervisor
//!   a control actor; [`Context::emit`] sends an event to it in one call, and
//!   it commands its children through the router. See
//!   `examples/control_actor.rs`.
//! - **Routers by name**: [`SupervisorSpec::routes`] resolves child names
//!   once, when the system starts; an unknown name fails the start.
//! - **Heavy work off the workers**: [`Context::blocking`] and
//!   [`Context::blocking_within`] (a wall-clock deadline).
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
//! in lockstep mode, where simulated time may never advance again; start
//! timeouts and [`Context::blocking_within`] deadlines do too. All time
//! arithmetic saturates: `Duration::MAX` means "for ever", never a panic.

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
