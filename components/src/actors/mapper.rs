//! The Mapper's shell. Where it sits in a tick depends on the Localizer
//! ([`Placement`]): beside it in stage 0 behind MCL, after it in stage 1
//! behind the EKF.

use std::collections::VecDeque;
use std::sync::Arc;
use std::time::Duration;

use interfaces::geometry::Pose2D;
use interfaces::messages::LaserScan;
use interfaces::tree::{Command, DynamicObstacles, PoseEstimate, Tick, TreeMsg};
use runtime::{Actor, Context, Failure, Flow};

use crate::config::LocalizerKind;
use crate::mapper::Mapper;

/// Odometry readings kept to carry an estimate forward: 3.2 s at 20 Hz.
const ODOMETRY_KEPT: usize = 64;
/// Estimates kept: in real time the Localizer publishes one per odometry
/// message, and a sweep may be stamped at its start, well before the
/// latest (1.3 s at 50 Hz).
const POSES_KEPT: usize = 64;

/// Which estimate a lockstep sweep is placed from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Placement {
    /// The Localizer's estimate of the tick before, carried to the sweep by
    /// the odometry since, as a ROS costmap looks the pose up in tf (map →
    /// odom from the last correction, odom → base from the odometry). The
    /// Mapper needs nothing of this tick from the Localizer and runs in
    /// stage 0, beside it.
    ///
    /// Behind MCL: weighing the same sweep is the tick's heaviest work, and
    /// its correction of a tick is small (along the default run 0.5 mm and
    /// 0.0015 rad on average, at most 1.4 cm and 0.018 rad), which the
    /// placement then lacks.
    CarriedEstimate,
    /// The Localizer's estimate of the sweep's own tick: stage 1, after
    /// the Localizer.
    ///
    /// Behind the EKF, whose landmark corrections come in jumps (0.2 m and
    /// 0.16 rad on the default run's detour); its work is light, and the
    /// Mapper waiting for it costs nothing.
    TickEstimate,
}

impl Placement {
    /// The placement behind the Localizer `kind`.
    pub fn behind(kind: LocalizerKind) -> Self {
        match kind {
            LocalizerKind::Mcl => Placement::CarriedEstimate,
            LocalizerKind::Ekf => Placement::TickEstimate,
        }
    }

    /// The lockstep stage the Mapper is in with this placement.
    pub fn stage(self) -> usize {
        match self {
            Placement::CarriedEstimate => 0,
            Placement::TickEstimate => 1,
        }
    }
}

/// The Mapper as an actor: each sweep is integrated from the pose the
/// robot had when it was taken, and the dynamic obstacles are published
/// after it. The pose is the Localizer's latest estimate from before the
/// sweep (or of its own tick, as [`Placement`] says; in real time, where
/// nothing waits, at or before it), carried forward by the odometry from
/// the estimate's time to the sweep's.
///
/// In lockstep with [`Placement::CarriedEstimate`] the estimate is the
/// previous tick's whatever the threads do: the Localizer publishes its
/// estimate of a tick while the Mapper integrates that tick's sweep, and
/// one of the same tick, if it comes first, is kept for the next.
#[derive(Debug)]
pub struct MapperActor {
    mapper: Mapper,
    placement: Placement,
    /// The Localizer's latest estimates, newest last.
    poses: VecDeque<PoseEstimate>,
    /// The latest odometry readings (time, pose in the odometry frame),
    /// newest last.
    odometry: VecDeque<(Duration, Pose2D)>,
    scan: Option<Arc<LaserScan>>,
    tick: Tick,
}

impl MapperActor {
    /// A shell around `mapper`, placing sweeps as `placement` says.
    pub fn new(mapper: Mapper, placement: Placement, tick: Tick) -> Self {
        Self {
            mapper,
            placement,
            poses: VecDeque::new(),
            odometry: VecDeque::new(),
            scan: None,
            tick,
        }
    }

    /// Where the robot was at `t`: the latest estimate it may use (see
    /// [`MapperActor`]) carried forward by the odometry between the two
    /// times. Without odometry over that span, or across a jump in it,
    /// the estimate as it is.
    fn pose_at(&self, t: Duration) -> Option<(Pose2D, (f64, f64))> {
        let real_time = self.tick.is_none();
        let own_tick = real_time || self.placement == Placement::TickEstimate;
        let before = self
            .poses
            .iter()
            .rev()
            .find(|p| p.stamp < t || (own_tick && p.stamp == t));
        // In real time a sweep older than every estimate kept is placed
        // from the oldest, carried back; in lockstep that cannot happen
        // but at the start, and would depend on the threads.
        let base = match before {
            Some(p) => p,
            None if real_time => self.poses.front()?,
            None => return None,
        };
        let c = base.covariance;
        let std = ((0.5 * (c[(0, 0)] + c[(1, 1)])).sqrt(), c[(2, 2)].sqrt());
        let reading = |at: Duration| self.odometry.iter().rev().find(|(s, _)| *s <= at);
        let carried = match (reading(base.stamp), reading(t)) {
            (Some(&(t0, from)), Some(&(t1, to))) if t1 != t0 => {
                super::odometry_moved(&from, &to, t1.abs_diff(t0).as_secs_f64())
                    .then(|| base.pose.compose(&from.inverse().compose(&to)))
            }
            _ => None,
        };
        Some((carried.unwrap_or(base.pose), std))
    }

    async fn integrate(&mut self, t: Duration, ctx: &Context<TreeMsg>) -> Result<(), Failure> {
        let Some(scan) = self.scan.take() else {
            return Ok(());
        };
        let Some((pose, std)) = self.pose_at(scan.stamp) else {
            return Ok(());
        };
        let now = super::seconds(t);
        self.mapper.integrate_from(&scan, pose, std, now);
        let seen = self.mapper.dynamic_obstacles(now);
        super::send(
            ctx,
            TreeMsg::Obstacles(Arc::new(DynamicObstacles {
                stamp: t,
                cells: seen.still,
                people: seen.people,
            })),
        )
        .await
    }
}

impl Actor for MapperActor {
    type Routed = TreeMsg;
    type Msg = TreeMsg;

    async fn handle(&mut self, msg: TreeMsg, ctx: &mut Context<TreeMsg>) -> Result<Flow, Failure> {
        match msg {
            TreeMsg::Scan(s) => {
                let stamp = s.stamp;
                self.scan = Some(s);
                if self.tick.is_none() {
                    self.integrate(stamp, ctx).await?;
                }
            }
            TreeMsg::Pose(p) => keep(&mut self.poses, p, POSES_KEPT),
            TreeMsg::Odometry(o) => {
                if let Some(p) = super::finite_odometry(&o) {
                    keep(&mut self.odometry, (o.stamp, p), ODOMETRY_KEPT);
                }
            }
            TreeMsg::Command(_, Command::ClearMap) => {
                tracing::info!(actor = %ctx.path(), t = ctx.now().as_secs_f64(), "probability map cleared");
                self.mapper.clear();
            }
            TreeMsg::MapsUpdated(m) => {
                // A new grid's distance transform is heavy work (0.2 s for
                // Nav2's 2000 × 2000 benchmark map, 1.3 s at 6000 × 6000):
                // off the workers.
                let config = *self.mapper.config();
                match ctx.blocking(move || Mapper::new(&m.grid, config)).await? {
                    Ok(mapper) => self.mapper = mapper,
                    Err(e) => super::refuse_grid(ctx, &e).await?,
                }
            }
            TreeMsg::EndOfTick(t) => {
                self.integrate(t, ctx).await?;
                super::done(&self.tick, t);
            }
            _ => {}
        }
        Ok(Flow::Continue)
    }
}

/// Appends `item`, dropping the oldest beyond `kept`.
fn keep<T>(items: &mut VecDeque<T>, item: T, kept: usize) {
    if items.len() == kept {
        items.pop_front();
    }
    items.push_back(item);
}

#[cfg(test)]
mod tests {
    use super::*;
    use interfaces::maps::GridMap;
    use nalgebra::Matrix3;

    #[derive(Debug)]
    struct Lockstep;

    impl interfaces::tree::TickSink for Lockstep {
        fn done(&self, _: Duration) {}
        fn command(&self, _: Duration, _: interfaces::geometry::Twist, _: Option<Pose2D>) {}
    }

    fn shell(placement: Placement, tick: Tick) -> MapperActor {
        let grid = GridMap::unknown(10, 10, 0.1, Pose2D::default());
        let mapper = Mapper::new(&grid, crate::mapper::MapperConfig::default()).unwrap();
        MapperActor::new(mapper, placement, tick)
    }

    fn estimate(ms: u64, x: f64, y: f64, theta: f64) -> PoseEstimate {
        PoseEstimate {
            stamp: Duration::from_millis(ms),
            pose: Pose2D::new(x, y, theta),
            covariance: Matrix3::identity() * 1e-4,
        }
    }

    fn odometry(m: &mut MapperActor, ms: u64, x: f64, y: f64, theta: f64) {
        m.odometry
            .push_back((Duration::from_millis(ms), Pose2D::new(x, y, theta)));
    }

    fn close(a: Pose2D, b: Pose2D) -> bool {
        a.distance(&b) < 1e-12 && (a.theta - b.theta).abs() < 1e-12
    }

    #[test]
    fn in_lockstep_a_sweep_is_placed_from_the_last_ticks_estimate_carried_by_odometry() {
        let mut m = shell(Placement::CarriedEstimate, Some(Arc::new(Lockstep)));
        let t = Duration::from_millis(100);
        // Nothing from before the sweep: it is not placed at all.
        m.poses.push_back(estimate(100, 9.0, 9.0, 0.0));
        assert_eq!(m.pose_at(t), None);
        m.poses.clear();
        m.poses
            .push_back(estimate(50, 1.0, 2.0, std::f64::consts::FRAC_PI_2));
        odometry(&mut m, 50, 3.0, 0.0, 0.0);
        odometry(&mut m, 100, 3.1, 0.0, 0.05);
        // The Localizer's estimate of the sweep's own tick, come first, is
        // not used: it would be there or not as the threads ran.
        m.poses.push_back(estimate(100, 9.0, 9.0, 0.0));
        let expected = Pose2D::new(1.0, 2.1, std::f64::consts::FRAC_PI_2 + 0.05);
        assert!(
            close(m.pose_at(t).unwrap().0, expected),
            "{:?}",
            m.pose_at(t)
        );
    }

    #[test]
    fn without_odometry_or_across_a_jump_in_it_the_estimate_is_taken_as_it_is() {
        let mut m = shell(Placement::CarriedEstimate, Some(Arc::new(Lockstep)));
        let t = Duration::from_millis(100);
        m.poses.push_back(estimate(50, 1.0, 2.0, 0.3));
        assert!(close(m.pose_at(t).unwrap().0, Pose2D::new(1.0, 2.0, 0.3)));
        odometry(&mut m, 50, 0.0, 0.0, 0.0);
        odometry(&mut m, 100, 40.0, 0.0, 0.0);
        assert!(close(m.pose_at(t).unwrap().0, Pose2D::new(1.0, 2.0, 0.3)));
    }

    #[test]
    fn in_real_time_a_sweep_stamped_before_the_latest_estimates_is_still_placed() {
        // From the review: odometry and estimates at 50 Hz, a sweep stamped
        // at its start, 60 ms before the latest estimate.
        let mut m = shell(Placement::CarriedEstimate, None);
        for k in 0..=5u64 {
            let x = 0.01 * k as f64;
            odometry(&mut m, 20 * k, x, 0.0, 0.0);
            m.poses.push_back(estimate(20 * k, 1.0 + x, 2.0, 0.0));
        }
        let at = m.pose_at(Duration::from_millis(40)).unwrap().0;
        assert!(close(at, Pose2D::new(1.02, 2.0, 0.0)), "{at:?}");
        // Older than every estimate: from the oldest, carried back.
        m.poses.pop_front();
        let at = m.pose_at(Duration::from_millis(0)).unwrap().0;
        assert!(close(at, Pose2D::new(1.0, 2.0, 0.0)), "{at:?}");
    }

    #[test]
    fn in_real_time_or_behind_the_ekf_the_estimate_of_the_sweeps_own_time_is_used() {
        for (placement, tick) in [
            (Placement::CarriedEstimate, None),
            (Placement::TickEstimate, None),
            (
                Placement::TickEstimate,
                Some(Arc::new(Lockstep) as Arc<dyn interfaces::tree::TickSink>),
            ),
        ] {
            let mut m = shell(placement, tick);
            m.poses.push_back(estimate(50, 1.0, 2.0, 0.0));
            m.poses.push_back(estimate(100, 4.0, 4.0, 0.0));
            odometry(&mut m, 50, 0.0, 0.0, 0.0);
            odometry(&mut m, 100, 0.5, 0.0, 0.0);
            let at = m.pose_at(Duration::from_millis(100)).unwrap().0;
            assert!(
                close(at, Pose2D::new(4.0, 4.0, 0.0)),
                "{placement:?}: {at:?}"
            );
        }
        assert_eq!(Placement::behind(LocalizerKind::Mcl).stage(), 0);
        assert_eq!(Placement::behind(LocalizerKind::Ekf).stage(), 1);
    }
}
