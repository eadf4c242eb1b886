//! The ObjectRecognizer's shell. Stage 1: it places the tick's detections
//! with the Localizer's pose of the same tick.

use std::sync::Arc;

use interfaces::messages::{ComponentEvent, Detections};
use interfaces::tree::{PoseEstimate, Tick, TreeMsg};
use runtime::{Actor, Context, Failure, Flow};

use crate::object_recognizer::{ObjectRecognizer, Verdict};

/// The ObjectRecognizer as an actor: every detection goes into the
/// object's sequential test, and a decided verdict is emitted to the
/// supervisor as `PoseChanged` (t4) or `PoseUnchanged` (t5).
#[derive(Debug)]
pub struct ObjectRecognizerActor {
    recognizer: ObjectRecognizer,
    pose: Option<PoseEstimate>,
    frame: Option<Arc<Detections>>,
    tick: Tick,
}

impl ObjectRecognizerActor {
    /// A shell around `recognizer`.
    pub fn new(recognizer: ObjectRecognizer, tick: Tick) -> Self {
        Self {
            recognizer,
            pose: None,
            frame: None,
            tick,
        }
    }

    async fn observe(&mut self, ctx: &Context<TreeMsg>) -> Result<(), Failure> {
        let (Some(frame), Some(pose)) = (self.frame.take(), self.pose) else {
            return Ok(());
        };
        for d in super::detections(&frame, ctx.path()) {
            let event = match self.recognizer.observe(d, pose.pose, &pose.covariance) {
                Some(Verdict::Changed { id, observed, .. }) => ComponentEvent::PoseChanged {
                    object: id,
                    observed,
                },
                Some(Verdict::Unchanged { id }) => ComponentEvent::PoseUnchanged { object: id },
                None => continue,
            };
            super::emit(ctx, event).await?;
        }
        Ok(())
    }
}

impl Actor for ObjectRecognizerActor {
    type Routed = TreeMsg;
    type Msg = TreeMsg;

    async fn handle(&mut self, msg: TreeMsg, ctx: &mut Context<TreeMsg>) -> Result<Flow, Failure> {
        match msg {
            TreeMsg::Detections(d) => {
                self.frame = Some(d);
                if self.tick.is_none() {
                    self.observe(ctx).await?;
                }
            }
            TreeMsg::Pose(p) => self.pose = Some(p),
            TreeMsg::MapsUpdated(m) => self.recognizer.set_map((*m.objects).clone()),
            TreeMsg::EndOfTick(t) => {
                self.observe(ctx).await?;
                super::done(&self.tick, t);
            }
            _ => {}
        }
        Ok(Flow::Continue)
    }
}
