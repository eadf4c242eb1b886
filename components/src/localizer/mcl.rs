//! Monte Carlo localisation: a particle filter over the robot's pose,
//! predicted with odometry and corrected with the lidar against the grid
//! map (*Probabilistic Robotics* §8.3, with the likelihood field of §6.4).
//! It is the Localizer's second implementation, with the EKF's outputs: a
//! pose and its covariance.
//!
//! - **Prediction** moves every particle by the odometry increment with
//!   noise drawn from the EKF's model: variance `translation_var_per_m·|d|`
//!   along and across, `heading_var_per_m·|d| + heading_var_per_rad·|Δθ|`
//!   in heading. The defaults are wider than the odometry's true noise: a
//!   particle filter must spread at least as fast as the truth can drift.
//! - **Lazily, as in AMCL** (`lazy_motion`, the default): the odometry
//!   is composed as it comes, and the particles are moved by the whole
//!   increment, with the summed noise, only when a scan is integrated
//!   (with `lazy_motion = false`, at every odometry step).
//!   Between scans the estimate is the last one's mean and covariance
//!   carried forward by the same motion model, as an EKF predicts (AMCL's
//!   pose between updates is the last update's, carried by the odometry
//!   frame). A filter fed at 20 Hz then costs one pass over its particles
//!   per update, not two per tick.
//! - **Likelihood field.** The distance from every cell to the nearest
//!   obstacle surface is computed once, with interfaces' exact distance
//!   transform, and turned into a table of per-beam log-likelihoods: a
//!   beam whose end point lies `d` from the nearest obstacle has likelihood
//!   `z_hit·N(d; 0, σ_hit) + z_rand/range_max`. Scoring a particle is then
//!   one table look-up per beam, with no ray casting; on x86-64 with AVX2,
//!   eight particles' look-ups are one gathered load (the sums are the
//!   portable loop's to the bit: `likelihood_sweep`).
//! - **Beams.** Every `beam_step`-th beam is used (and never more than
//!   [`crate::sweep::MAX_BEAMS`]); beams with no return
//!   (infinite, or at the range limit), dropouts (NaN) and ranges below the
//!   minimum carry no end point and are skipped. Neighbouring beams are not
//!   independent (they see the same wall, through the same map errors), so
//!   a scan's log-likelihood is scaled to count as at most
//!   `effective_beams` independent ones. Without this, one scan would
//!   collapse the particles far tighter than the map's accuracy warrants,
//!   and the covariance would understate the error.
//! - **Updates** need motion: as in AMCL, a scan is integrated only after
//!   the robot has moved `update_min_d` or turned `update_min_a` since the
//!   last one, so that a robot standing still does not resample its
//!   particles down to one. The defaults, 0.05 m and 0.05 rad, are well
//!   below Nav2's 0.25 m and 0.2 rad: with lazy motion the heading drifts
//!   with the odometry between updates. Along the office corridor with the
//!   simulator's wheels, Nav2's values let it drift to 0.07 rad, 0.1 m and
//!   0.1 rad to 0.042 rad, these to 0.026 rad; at 5 m, 0.07 rad puts a
//!   wall 0.35 m from where it is in the Mapper. Over 500 mixed worlds
//!   (seed 2) the recoverer reached 491 goals with 0.1 m against 495 with
//!   0.05 m (both lazy, with KLD sampling).
//! - **Resampling** is low-variance (systematic) and happens only when the
//!   effective sample size `1/Σw²` falls below `resample_threshold·N`.
//! - **KLD sampling** (Fox 2003, as in AMCL): at resampling, the new
//!   particles are drawn one by one until there are enough that the
//!   sample's error, in Kullback–Leibler divergence, is below `kld_err`
//!   with probability given by the normal quantile `kld_z`. The count
//!   needed grows with the number `k` of (x, y, θ) bins the particles fill
//!   (`kld_bin_m`, `kld_bin_rad`): `(k−1)/(2ε)·(1 − 2/(9(k−1)) +
//!   z·√(2/(9(k−1))))³`, within `min_particles` and `particles`. A filter
//!   that knows where it is runs on `min_particles`; one that is unsure
//!   goes back up. The draws come from a systematic sample of `particles`
//!   in random order, so that a set cut short is still a fair sample.
//!   (AMCL puts 0.99 itself where the quantile, 2.33, belongs.) While
//!   the particles fill a single bin their spread is unknown, and the full
//!   count is kept (AMCL's `pf_resample_limit` does the same). A set cut
//!   below `particles` is resampled at every update, as AMCL resamples,
//!   so that it can grow again once the robot is unsure. Off by default:
//!   without `min_particles` the count stays at `particles`.
//! - **Why both are off.** Over the mixed worlds of `petrinav eval
//!   --family mix --scenarios 500` lazy motion alone keeps the recoverer's
//!   record (496 and 495 goals, seeds 1 and 2, against 495 and 495, no
//!   collision), but the default run takes another course: its first
//!   replan comes before the second person is seen, and the robot goes
//!   round the ring (157 s, not 41.5 s), which the §5.3 story does not.
//!   With KLD sampling down to 500 particles as well, 491 goals of 500
//!   (seed 1) with 4 collisions; before KLD resampled a cut set at every
//!   update, 490 and 495. In one world lost (office, seed
//!   12496042725943646148) the filter is sure to within 1 cm of a pose
//!   0.2 m off; the eager 2000-particle filter is as wrong for a while
//!   there, and finds its way back.
//! - **Augmented MCL** (§8.3.5), off by default as in AMCL: short- and
//!   long-term averages of the scan likelihood (`alpha_fast`,
//!   `alpha_slow`); when the short one falls below the long one, a fraction
//!   `1 − w_fast/w_slow` of the particles is replaced at resampling by poses
//!   drawn uniformly on the map's free cells, so that a filter that has lost
//!   the robot can find it again. The average is taken per beam, so the
//!   fraction does not depend on how many beams a scan has.
//!
//! The filter owns a seeded ChaCha generator: the same seed, map and inputs
//! give the same estimates.

use super::likelihood_sweep::{self, Frames, Padded};
use super::MotionNoise;
use crate::config::{above_zero, count, within, Invalid};
use interfaces::geometry::{normalize_angle, sin_cos, sin_cos_into, Pose2D};
use interfaces::maps::distance::distance_transform;
use interfaces::maps::{GridError, GridMap, UNKNOWN};
use interfaces::messages::LaserScan;
use nalgebra::{Matrix3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The filter's parameters: `[localization.localizer.mcl]`.
#[derive(Debug, Clone, Copy, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MclConfig {
    /// Number of particles at most, and at the start (AMCL's
    /// `max_particles`).
    pub particles: usize,
    /// Number of particles at least, after KLD resampling (AMCL's
    /// `min_particles`); at most `particles`, which it is taken as when
    /// above or absent (KLD sampling off, whatever `particles` is).
    pub min_particles: Option<usize>,
    /// KLD sampling: the error bound (AMCL's `pf_err`).
    pub kld_err: f64,
    /// KLD sampling: the upper standard normal quantile of the confidence
    /// (2.33 for 99%).
    pub kld_z: f64,
    /// KLD sampling: the bins' size in x and y, m.
    pub kld_bin_m: f64,
    /// KLD sampling: the bins' size in heading, rad.
    pub kld_bin_rad: f64,
    /// Motion noise: variance per metre of travel, along and across, m²/m.
    pub translation_var_per_m: f64,
    /// Motion noise: heading variance per metre of travel, rad²/m.
    pub heading_var_per_m: f64,
    /// Motion noise: heading variance per radian turned, rad²/rad.
    pub heading_var_per_rad: f64,
    /// Standard deviation of a beam end point about the nearest obstacle, m.
    pub sigma_hit: f64,
    /// Weight of the Gaussian "hit" part of the beam model.
    pub z_hit: f64,
    /// Weight of the uniform "random" part (a person, a map error).
    pub z_rand: f64,
    /// Use every `beam_step`-th beam of a scan (1: all of them).
    pub beam_step: usize,
    /// A scan counts as at most this many independent beams.
    pub effective_beams: f64,
    /// The likelihood field is flat beyond this distance from obstacles, m.
    pub max_distance: f64,
    /// Cells with occupancy above this are obstacles.
    pub occupied_threshold: i8,
    /// Resample when the effective sample size falls below this fraction
    /// of the particles.
    pub resample_threshold: f64,
    /// Integrate a scan only after this much travel since the last, m.
    pub update_min_d: f64,
    /// Move the particles at integrated scans only, by the odometry since
    /// (AMCL's way), instead of at every odometry step.
    pub lazy_motion: bool,
    /// ... or this much turning, rad.
    pub update_min_a: f64,
    /// Rate of the long-term likelihood average (0: no random injection).
    pub alpha_slow: f64,
    /// Rate of the short-term likelihood average (0: no random injection).
    pub alpha_fast: f64,
}

impl Default for MclConfig {
    fn default() -> Self {
        Self {
            particles: 2000,
            min_particles: None,
            kld_err: 0.05,
            kld_z: 2.33,
            kld_bin_m: 0.5,
            kld_bin_rad: 10f64.to_radians(),
            translation_var_per_m: 3e-4,
            heading_var_per_m: 2e-3,
            heading_var_per_rad: 2e-3,
            sigma_hit: 0.1,
            z_hit: 0.9,
            z_rand: 0.1,
            beam_step: 6,
            effective_beams: 40.0,
            max_distance: 1.0,
            occupied_threshold: 50,
            resample_threshold: 0.5,
            update_min_d: 0.05,
            update_min_a: 0.05,
            lazy_motion: true,
            alpha_slow: 0.0,
            alpha_fast: 0.0,
        }
    }
}

impl MclConfig {
    /// The fewest particles KLD sampling keeps: `min_particles` within
    /// `particles`, or `particles` itself (no sampling) without one.
    pub fn kld_floor(&self) -> usize {
        self.min_particles
            .map_or(self.particles, |m| m.min(self.particles))
    }

    /// Checks the values, each within its range.
    pub fn check(&self) -> Result<(), Invalid> {
        count("particles", self.particles as u64, 1, 1_000_000)?;
        if let Some(m) = self.min_particles {
            count("min_particles", m as u64, 1, 1_000_000)?;
        }
        above_zero("kld_err", self.kld_err, 1.0)?;
        within("kld_z", self.kld_z, 0.0, 10.0)?;
        // Bins below a millimetre (or a milliradian) say nothing more, and
        // far below it a coordinate's bin index saturates, every particle
        // sharing one bin.
        within("kld_bin_m", self.kld_bin_m, 1e-3, 1000.0)?;
        within("kld_bin_rad", self.kld_bin_rad, 1e-3, std::f64::consts::TAU)?;
        within(
            "translation_var_per_m",
            self.translation_var_per_m,
            0.0,
            100.0,
        )?;
        within("heading_var_per_m", self.heading_var_per_m, 0.0, 100.0)?;
        within("heading_var_per_rad", self.heading_var_per_rad, 0.0, 100.0)?;
        above_zero("sigma_hit", self.sigma_hit, 100.0)?;
        within("z_hit", self.z_hit, 0.0, 1e6)?;
        above_zero("z_rand", self.z_rand, 1e6)?;
        count("beam_step", self.beam_step as u64, 1, 1_000_000)?;
        above_zero("effective_beams", self.effective_beams, 1e6)?;
        above_zero("max_distance", self.max_distance, 100.0)?;
        within(
            "occupied_threshold",
            f64::from(self.occupied_threshold),
            0.0,
            100.0,
        )?;
        within("resample_threshold", self.resample_threshold, 0.0, 1.0)?;
        within("update_min_d", self.update_min_d, 0.0, 1000.0)?;
        within("update_min_a", self.update_min_a, 0.0, 1000.0)?;
        within("alpha_slow", self.alpha_slow, 0.0, 1.0)?;
        within("alpha_fast", self.alpha_fast, 0.0, 1.0)
    }
}

/// Why a filter could not be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MclError {
    /// The grid map is malformed.
    #[error("the grid map: {0}")]
    Grid(#[from] GridError),
    /// The initial pose or covariance is not finite.
    #[error("the initial pose and covariance must be finite")]
    Initial,
    /// A parameter is out of its range.
    #[error("MCL parameter `{0}` is out of range")]
    Config(&'static str),
    /// The grid map has more cells than the likelihood field indexes, or
    /// a side longer than an `f32` counts cells exactly.
    #[error("the grid map is {0} × {1} cells; MCL takes at most 2³¹ cells, and sides shorter than 2²⁴ cells")]
    TooLarge(usize, usize),
}

/// What a scan correction did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ScanCorrection {
    /// Weighed the particles with this many beams; `n_eff` is the effective
    /// sample size after weighing, and `injected` the number of random
    /// particles resampling put in (when it ran).
    Applied {
        /// Beams used.
        beams: usize,
        /// Effective sample size after weighing, before any resampling.
        n_eff: f64,
        /// Whether the particles were resampled.
        resampled: bool,
        /// Particles replaced by random ones (augmented MCL).
        injected: usize,
    },
    /// Not integrated: the robot has not moved enough since the last one.
    Skipped,
    /// No usable beam (all without a return, dropouts, or a malformed scan).
    Ignored,
}

/// The likelihood field of a grid map.
#[derive(Debug, Clone)]
struct Field {
    width: usize,
    height: usize,
    inv_resolution: f64,
    resolution: f64,
    /// Map frame to the grid's own frame.
    to_grid: Pose2D,
    /// The origin, for the way back.
    origin: Pose2D,
    /// Metres from each cell to the nearest obstacle surface, at most
    /// `max_distance`.
    distance: Vec<f32>,
    /// Per-beam log-likelihood of an end point in each cell, in a grid one
    /// cell larger all round whose border holds the value off the map: a
    /// point clamped into it needs no bounds test.
    table: Vec<f32>,
    /// ... the value off the map.
    off_map: f32,
    /// The `range_max` the table was made for.
    table_range_max: f64,
    /// Free cells, for random particles.
    free: Vec<u32>,
}

impl Field {
    fn new(grid: &GridMap, config: &MclConfig) -> Result<Self, MclError> {
        grid.validate()?;
        let padded = grid
            .width
            .checked_add(2)
            .zip(grid.height.checked_add(2))
            .and_then(|(w, h)| w.checked_mul(h));
        // End points are clamped to the padded grid in f32, which counts
        // cells exactly only below 2²⁴: past it a clamp bound rounds up,
        // and a point could land beyond its row.
        let exact = likelihood_sweep::counted_exactly(grid.width, grid.height);
        if !exact || padded.is_none_or(|n| n > i32::MAX as usize) {
            return Err(MclError::TooLarge(grid.width, grid.height));
        }
        let walls: Vec<bool> = grid
            .cells
            .iter()
            .map(|&v| v != UNKNOWN && v > config.occupied_threshold)
            .collect();
        let cells = distance_transform(&walls, grid.width, grid.height);
        // Centre-to-centre distance in cells; a wall's surface is half a
        // cell nearer than its centre.
        let max = config.max_distance as f32;
        let res = grid.resolution as f32;
        let distance = cells
            .iter()
            .map(|&d| ((d - 0.5).max(0.0) * res).min(max))
            .collect();
        let free = grid
            .cells
            .iter()
            .enumerate()
            // map_server's free_thresh of 0.196: below 20 is free.
            .filter(|(_, &v)| (0..20).contains(&v))
            .filter_map(|(i, _)| u32::try_from(i).ok())
            .collect();
        // The table waits for the first sweep's `range_max`.
        Ok(Self {
            width: grid.width,
            height: grid.height,
            inv_resolution: 1.0 / grid.resolution,
            resolution: grid.resolution,
            to_grid: grid.origin.inverse(),
            origin: grid.origin,
            distance,
            table: Vec::new(),
            off_map: 0.0,
            table_range_max: f64::NAN,
            free,
        })
    }

    /// The per-beam log-likelihood of an end point `d` from an obstacle.
    fn log_likelihood(config: &MclConfig, range_max: f64, d: f64) -> f32 {
        let s = config.sigma_hit;
        let hit = (-0.5 * d * d / (s * s)).exp() / (s * (std::f64::consts::TAU).sqrt());
        (config.z_hit * hit + config.z_rand / range_max).ln() as f32
    }

    fn tabulate(&mut self, config: &MclConfig, range_max: f64) {
        self.off_map = Self::log_likelihood(config, range_max, config.max_distance);
        let pw = self.width + 2;
        self.table = vec![self.off_map; pw * (self.height + 2)];
        // An exact distance transform has few distinct distances within
        // `max_distance` (square roots of whole numbers of cells), and
        // every cell beyond it has `max_distance` itself: each value's
        // exponential and logarithm are taken once, not once per cell.
        const WAYS: usize = 1024;
        let mut memo = [(f32::NAN.to_bits(), 0.0f32); WAYS];
        for r in 0..self.height {
            for c in 0..self.width {
                let d = self.distance[r * self.width + c];
                let key = d.to_bits();
                let slot = &mut memo[(key ^ (key >> 13)) as usize % WAYS];
                if slot.0 != key {
                    *slot = (key, Self::log_likelihood(config, range_max, f64::from(d)));
                }
                self.table[(r + 1) * pw + c + 1] = slot.1;
            }
        }
        self.table_range_max = range_max;
    }
}

/// Three independent standard normal draws, by the ziggurat (rand_distr):
/// the motion model draws three per particle per odometry step, and
/// Box–Muller's logarithm, root and sine-cosine made it a tenth of a run.
fn normals3(rng: &mut ChaCha8Rng) -> [f64; 3] {
    use rand_distr::{Distribution, StandardNormal};
    [
        StandardNormal.sample(rng),
        StandardNormal.sample(rng),
        StandardNormal.sample(rng),
    ]
}

/// The particles KLD sampling asks for when they fill `k` bins: the
/// Wilson–Hilferty approximation of the χ² quantile with `k − 1` degrees
/// of freedom, over `2ε`. One bin gives no degree of freedom and says
/// nothing of the spread: every draw is asked for, as in AMCL.
fn kld_bound(k: usize, err: f64, z: f64) -> f64 {
    if k <= 1 {
        return f64::INFINITY;
    }
    let dof = (k - 1) as f64;
    let a = 2.0 / (9.0 * dof);
    dof / (2.0 * err) * (1.0 - a + a.sqrt() * z).powi(3)
}

/// Two independent standard normal draws (Box–Muller).
fn normal_pair(rng: &mut ChaCha8Rng) -> (f64, f64) {
    let u: f64 = rng.gen_range(f64::MIN_POSITIVE..1.0);
    let v: f64 = rng.gen();
    let r = (-2.0 * u.ln()).sqrt();
    let (s, c) = (std::f64::consts::TAU * v).sin_cos();
    (r * c, r * s)
}

/// The Monte Carlo localizer.
#[derive(Debug, Clone)]
pub struct MclLocalizer {
    config: MclConfig,
    field: Field,
    rng: ChaCha8Rng,
    xs: Vec<f64>,
    ys: Vec<f64>,
    thetas: Vec<f64>,
    /// `sin_cos(thetas[i])` ([`interfaces::geometry::sin_cos`]), kept
    /// beside each heading: the motion, the mean and the beam sweep each
    /// need it, and libm's `sincos` was an eighth of a whole run's time
    /// when each took it afresh. After a motion all of them are taken at
    /// once, a vector of headings at a time.
    trig: Vec<(f64, f64)>,
    /// Normalised weights.
    weights: Vec<f64>,
    /// Scratch: per-particle log-likelihoods, then new weights.
    scratch: Vec<f64>,
    /// Scratch: the used beams' end points in the robot frame.
    beams: Vec<(f32, f32)>,
    /// Scratch: each particle's frame in grid cells (x, y, cos, sin).
    frames: Frames,
    /// Scratch: each particle's summed beam log-likelihoods.
    sums: Vec<f32>,
    /// Scratch: the KLD bins filled so far at resampling.
    bins: std::collections::HashSet<(i64, i64, i64)>,
    /// Travel and turning since the last integrated scan.
    moved: (f64, f64),
    /// The odometry since the particles last moved, composed (in the frame
    /// the robot had then), and its summed variances (along and across,
    /// heading): applied to the particles at the next integrated scan.
    pending: Pose2D,
    pending_var: (f64, f64),
    /// Whether `pending` holds motion the particles have not taken.
    has_pending: bool,
    /// The particles moved without `shown` following (eager motion): the
    /// estimate is taken from them when asked.
    dirty: bool,
    /// The particles' mean and covariance when they last changed, carried
    /// forward by the pending odometry: what [`Self::estimate`] reports.
    shown: (Pose2D, Matrix3<f64>),
    /// No scan integrated yet.
    first: bool,
    w_slow: f64,
    w_fast: f64,
}

impl MclLocalizer {
    /// Particles drawn from a Gaussian about `pose` with `covariance`, to
    /// localise on `grid`, with their own generator seeded by `seed`.
    pub fn new(
        grid: &GridMap,
        pose: Pose2D,
        covariance: Matrix3<f64>,
        config: MclConfig,
        seed: u64,
    ) -> Result<Self, MclError> {
        // The same ranges as the config file's: a filter built in code
        // cannot ask for a billion particles either.
        config.check().map_err(|e| MclError::Config(e.key))?;
        let field = Field::new(grid, &config)?;
        let n = config.particles;
        let mut mcl = Self {
            config,
            field,
            rng: ChaCha8Rng::seed_from_u64(seed),
            xs: vec![0.0; n],
            ys: vec![0.0; n],
            thetas: vec![0.0; n],
            trig: vec![(0.0, 1.0); n],
            weights: vec![1.0 / n as f64; n],
            scratch: vec![0.0; n],
            beams: Vec::new(),
            frames: Frames::default(),
            sums: Vec::new(),
            bins: std::collections::HashSet::new(),
            moved: (0.0, 0.0),
            pending: Pose2D::default(),
            pending_var: (0.0, 0.0),
            has_pending: false,
            dirty: false,
            shown: (pose, covariance),
            first: true,
            w_slow: 0.0,
            w_fast: 0.0,
        };
        mcl.reset(pose, covariance)?;
        Ok(mcl)
    }

    /// Draws the particles afresh about `pose` with `covariance` (a new
    /// initial guess, as from RViz's "2D Pose Estimate").
    pub fn reset(&mut self, pose: Pose2D, covariance: Matrix3<f64>) -> Result<(), MclError> {
        if !super::finite_start(pose, &covariance) {
            return Err(MclError::Initial);
        }
        let sym = (covariance + covariance.transpose()) * 0.5;
        // A covariance that is not positive definite (a zero variance, say)
        // falls back to its diagonal.
        let l = sym.cholesky().map(|c| c.l()).unwrap_or_else(|| {
            Matrix3::from_diagonal(&Vector3::new(
                sym[(0, 0)].max(0.0).sqrt(),
                sym[(1, 1)].max(0.0).sqrt(),
                sym[(2, 2)].max(0.0).sqrt(),
            ))
        });
        // A fresh guess gets the full count back, whatever KLD sampling
        // had cut it to.
        let n = self.config.particles;
        for v in [
            &mut self.xs,
            &mut self.ys,
            &mut self.thetas,
            &mut self.scratch,
        ] {
            v.resize(n, 0.0);
        }
        self.weights.resize(n, 0.0);
        self.trig.resize(n, (0.0, 1.0));
        for i in 0..n {
            let (a, b) = normal_pair(&mut self.rng);
            let (c, _) = normal_pair(&mut self.rng);
            let e = l * Vector3::new(a, b, c);
            self.xs[i] = pose.x + e[0];
            self.ys[i] = pose.y + e[1];
            self.thetas[i] = normalize_angle(pose.theta + e[2]);
        }
        sin_cos_into(&self.thetas, &mut self.trig);
        self.weights.fill(1.0 / n as f64);
        self.moved = (0.0, 0.0);
        self.pending = Pose2D::default();
        self.pending_var = (0.0, 0.0);
        self.has_pending = false;
        self.first = true;
        self.w_slow = 0.0;
        self.w_fast = 0.0;
        self.refresh();
        Ok(())
    }

    /// The motion model, in the EKF's terms.
    fn noise(&self) -> MotionNoise {
        MotionNoise {
            translation_var_per_m: self.config.translation_var_per_m,
            heading_var_per_m: self.config.heading_var_per_m,
            heading_var_per_rad: self.config.heading_var_per_rad,
        }
    }

    /// The estimate taken afresh from the particles, which have just
    /// changed (and carry no pending odometry).
    fn refresh(&mut self) {
        let m = self.particle_mean();
        self.shown = (m, self.covariance_about(m));
        self.dirty = false;
    }

    /// Replaces the grid map (after AutoMapping updated it).
    pub fn set_map(&mut self, grid: &GridMap) -> Result<(), MclError> {
        self.field = Field::new(grid, &self.config)?;
        Ok(())
    }

    /// The parameters.
    pub fn config(&self) -> &MclConfig {
        &self.config
    }

    /// Takes the odometry increment `delta` (robot frame: forward, left,
    /// turn). The particles take it at once, with sampled noise; with
    /// `lazy_motion` it is composed onto the pending motion, which they
    /// take at the next integrated scan, and the estimate moves by it at
    /// once. Non-finite increments, and increments longer than
    /// [`super::MAX_STEP_M`], are ignored.
    pub fn predict(&mut self, delta: Pose2D) {
        if !super::plausible_step(delta) {
            return;
        }
        let noise = self.noise();
        let (vt, vh) = noise.variances(delta);
        if self.config.lazy_motion {
            self.pending = self.pending.compose(&delta);
            self.pending_var.0 += vt;
            self.pending_var.1 += vh;
            self.shown = noise.propagate(self.shown.0, &self.shown.1, delta);
            self.has_pending = true;
        } else {
            self.pending = delta;
            self.pending_var = (vt, vh);
            self.has_pending = true;
            self.apply_motion();
            self.dirty = true;
        }
        self.moved.0 += delta.x.hypot(delta.y);
        self.moved.1 += delta.theta.abs();
    }

    /// Moves every particle by the pending odometry, with noise of its
    /// summed variances: AMCL's odometry model, sampled once per update.
    fn apply_motion(&mut self) {
        if !self.has_pending {
            return;
        }
        let delta = self.pending;
        let (sd_t, sd_h) = (self.pending_var.0.sqrt(), self.pending_var.1.sqrt());
        self.pending = Pose2D::default();
        self.pending_var = (0.0, 0.0);
        self.has_pending = false;
        for i in 0..self.xs.len() {
            let [a, b, c] = normals3(&mut self.rng);
            let (dx, dy, dt) = (
                delta.x + sd_t * a,
                delta.y + sd_t * b,
                delta.theta + sd_h * c,
            );
            let (s, co) = self.trig[i];
            self.xs[i] += co * dx - s * dy;
            self.ys[i] += s * dx + co * dy;
            self.thetas[i] = normalize_angle(self.thetas[i] + dt);
        }
        sin_cos_into(&self.thetas, &mut self.trig);
    }

    /// Whether [`Self::correct_scan`] would integrate a scan now: the
    /// first one, and then one after enough motion. A caller that moves the
    /// filter to another thread for a sweep can skip the trip when not.
    pub fn scan_due(&self) -> bool {
        self.first
            || self.moved.0 >= self.config.update_min_d
            || self.moved.1 >= self.config.update_min_a
    }

    /// Weighs the particles by how well `scan` fits the map from each, and
    /// resamples when the weights have degenerated (or random particles are
    /// due). The first scan is always integrated; later ones only after
    /// enough motion.
    pub fn correct_scan(&mut self, scan: &LaserScan) -> ScanCorrection {
        if !self.scan_due() {
            return ScanCorrection::Skipped;
        }
        let cfg = self.config;
        if !crate::sweep::well_formed(scan) {
            return ScanCorrection::Ignored;
        }
        self.beams.clear();
        // Every `beam_step`-th beam, and never more than the sweep module's
        // cap: a sweep's cost is beams × particles.
        for (k, r) in crate::sweep::beams(scan, cfg.beam_step) {
            // NaN fails every comparison; ∞ and the range limit are "no
            // return".
            if r >= scan.range_min && r < scan.range_max {
                let (s, c) = scan.bearing(k).sin_cos();
                self.beams.push(((r * c) as f32, (r * s) as f32));
            }
        }
        if self.beams.is_empty() {
            return ScanCorrection::Ignored;
        }
        if self.field.table_range_max != scan.range_max {
            self.field.tabulate(&cfg, scan.range_max);
        }
        // The scan is weighed: the particles first take the motion since
        // the last one (lazily), and the estimate is theirs again after.
        self.apply_motion();
        let outcome = self.weigh();
        if self.config.lazy_motion {
            self.refresh();
        } else {
            self.dirty = true;
        }
        outcome
    }

    /// Weighs the particles (already moved) with the beams in
    /// `self.beams`, and resamples when due.
    fn weigh(&mut self) -> ScanCorrection {
        let cfg = self.config;
        let used = self.beams.len();
        let scale = (cfg.effective_beams / used as f64).min(1.0);
        let f = &self.field;
        let n = self.xs.len();
        // Each particle's frame in grid cells: position, and the rotation
        // scaled by cells per metre.
        self.frames.clear();
        // `Pose2D::transform_point`'s arithmetic, with the grid frame's
        // sine and cosine taken once rather than per particle.
        let g = f.to_grid;
        let (gs, gc) = g.theta.sin_cos();
        for i in 0..n {
            let (x, y) = (self.xs[i], self.ys[i]);
            let (gx, gy) = (g.x + gc * x - gs * y, g.y + gs * x + gc * y);
            // A map without rotation (nearly every ROS map) leaves the
            // particle's own heading, whose sine and cosine are kept.
            let (s, c) = if f.to_grid.theta == 0.0 {
                self.trig[i]
            } else {
                (self.thetas[i] + f.to_grid.theta).sin_cos()
            };
            let k = f.inv_resolution;
            self.frames.push(
                (gx * k) as f32,
                (gy * k) as f32,
                (c * k) as f32,
                (s * k) as f32,
            );
        }
        self.sums.clear();
        self.sums.resize(n, 0.0);
        let table = Padded {
            values: &f.table,
            width: f.width,
            height: f.height,
        };
        likelihood_sweep::accumulate(table, &self.frames, &self.beams, &mut self.sums);
        let mut best = f64::NEG_INFINITY;
        for i in 0..n {
            let ll = scale * f64::from(self.sums[i]);
            self.scratch[i] = ll;
            best = best.max(ll);
        }
        // w ← w·exp(ll), scaled by exp(−best) to stay in range.
        let mut total = 0.0;
        for i in 0..self.xs.len() {
            let v = self.weights[i] * (self.scratch[i] - best).exp();
            self.scratch[i] = v;
            total += v;
        }
        if !(total > 0.0 && total.is_finite()) {
            // Every particle scored −∞ or NaN: the scan says nothing usable.
            return ScanCorrection::Ignored;
        }
        // The scan's likelihood given the past, per beam, for augmented MCL.
        let per_beam = ((best + total.ln()) / (scale * used as f64)).exp();
        let mut sum_sq = 0.0;
        for i in 0..self.xs.len() {
            let v = self.scratch[i] / total;
            self.weights[i] = v;
            sum_sq += v * v;
        }
        let n_eff = 1.0 / sum_sq;
        let mut inject = 0.0;
        if cfg.alpha_slow > 0.0 && cfg.alpha_fast > 0.0 {
            if self.w_slow == 0.0 {
                // Both averages start at the first scan's likelihood, not
                // at 0: from 0 the slow one would take 1/alpha_slow scans
                // to catch up, and inject nothing meanwhile.
                (self.w_slow, self.w_fast) = (per_beam, per_beam);
            }
            self.w_slow += cfg.alpha_slow * (per_beam - self.w_slow);
            self.w_fast += cfg.alpha_fast * (per_beam - self.w_fast);
            if self.w_slow > 0.0 {
                inject = (1.0 - self.w_fast / self.w_slow).max(0.0);
            }
        }
        let n = self.xs.len();
        // A fraction of the full count: the lost filter resamples to it.
        let max = cfg.particles;
        let injected = if self.field.free.is_empty() {
            0
        } else {
            ((inject * max as f64).round() as usize).min(max)
        };
        // A set KLD sampling has cut is resampled at every update, as AMCL
        // resamples: by the effective sample size alone, a small set of
        // near-equal weights would never be drawn again and never grow.
        let cut = n < max;
        let resampled = n_eff < cfg.resample_threshold * n as f64 || injected > 0 || cut;
        if resampled {
            self.resample(injected);
        }
        self.moved = (0.0, 0.0);
        self.first = false;
        ScanCorrection::Applied {
            beams: used,
            n_eff,
            resampled,
            injected: if resampled { injected } else { 0 },
        }
    }

    /// Low-variance resampling: `injected` uniform particles on free cells
    /// and the rest drawn from the weights, `particles` in all; or, when
    /// none is injected, as many as KLD sampling asks for.
    fn resample(&mut self, injected: usize) {
        let n = self.xs.len();
        let max = self.config.particles;
        let injected = injected.min(max);
        let keep = max - injected;
        // A systematic sample of `keep` particles, as indices.
        let mut picks = Vec::with_capacity(keep);
        if keep > 0 {
            let step = 1.0 / keep as f64;
            let mut u = self.rng.gen::<f64>() * step;
            let (mut i, mut c) = (0, self.weights[0]);
            for _ in 0..keep {
                while u > c && i + 1 < n {
                    i += 1;
                    c += self.weights[i];
                }
                picks.push(i);
                u += step;
            }
        }
        if injected == 0 && self.config.kld_floor() < max {
            // Drawn in random order, so that the first m of them are a fair
            // sample of the weights, until KLD sampling has enough.
            use rand::seq::SliceRandom;
            picks.shuffle(&mut self.rng);
            let m = self.kld_count(&picks);
            picks.truncate(m);
        }
        let total = picks.len() + injected;
        let (mut xs, mut ys, mut ts, mut trig) = (
            Vec::with_capacity(total),
            Vec::with_capacity(total),
            Vec::with_capacity(total),
            Vec::with_capacity(total),
        );
        for &i in &picks {
            xs.push(self.xs[i]);
            ys.push(self.ys[i]);
            ts.push(self.thetas[i]);
            trig.push(self.trig[i]);
        }
        let f = &self.field;
        for _ in 0..injected {
            let cell = f.free[self.rng.gen_range(0..f.free.len())] as usize;
            let (col, row) = (cell % f.width, cell / f.width);
            let lx = (col as f64 + self.rng.gen::<f64>()) * f.resolution;
            let ly = (row as f64 + self.rng.gen::<f64>()) * f.resolution;
            let (x, y) = f.origin.transform_point(lx, ly);
            xs.push(x);
            ys.push(y);
            let theta = self
                .rng
                .gen_range(-std::f64::consts::PI..std::f64::consts::PI);
            ts.push(theta);
            trig.push(sin_cos(theta));
        }
        self.xs = xs;
        self.ys = ys;
        self.thetas = ts;
        self.trig = trig;
        self.weights.clear();
        self.weights.resize(total, 1.0 / total as f64);
        self.scratch.resize(total, 0.0);
    }

    /// How many of `picks` (in order) KLD sampling takes: until their
    /// count reaches the bound for the bins they fill, and at least
    /// `min_particles`.
    fn kld_count(&mut self, picks: &[usize]) -> usize {
        let cfg = &self.config;
        let floor = cfg.kld_floor();
        self.bins.clear();
        let mut needed = 0.0;
        for (taken, &i) in picks.iter().enumerate() {
            // Saturating casts: a particle far off the map has a bin too.
            let bin = (
                (self.xs[i] / cfg.kld_bin_m).floor() as i64,
                (self.ys[i] / cfg.kld_bin_m).floor() as i64,
                (self.thetas[i] / cfg.kld_bin_rad).floor() as i64,
            );
            if self.bins.insert(bin) {
                needed = kld_bound(self.bins.len(), cfg.kld_err, cfg.kld_z);
            }
            let taken = taken + 1;
            if taken >= floor && taken as f64 >= needed {
                return taken;
            }
        }
        picks.len()
    }

    /// The weighted mean of the particles, with the circular mean of the
    /// headings.
    fn particle_mean(&self) -> Pose2D {
        let (mut x, mut y, mut s, mut c) = (0.0, 0.0, 0.0, 0.0);
        for i in 0..self.xs.len() {
            let w = self.weights[i];
            x += w * self.xs[i];
            y += w * self.ys[i];
            let (si, ci) = self.trig[i];
            s += w * si;
            c += w * ci;
        }
        Pose2D::new(x, y, s.atan2(c))
    }

    /// The pose estimate: the particles' weighted mean, with the circular
    /// mean of the headings (with `lazy_motion`, the mean when they last
    /// changed, moved by the odometry since).
    pub fn pose(&self) -> Pose2D {
        if self.dirty {
            self.particle_mean()
        } else {
            self.shown.0
        }
    }

    /// The weighted sample covariance of (x, y, θ) about the particles'
    /// mean, with heading differences wrapped (with `lazy_motion`, carried
    /// forward by the odometry since as [`Self::pose`] is).
    pub fn covariance(&self) -> Matrix3<f64> {
        self.estimate().1
    }

    /// [`Self::pose`] and [`Self::covariance`] in one.
    pub fn estimate(&self) -> (Pose2D, Matrix3<f64>) {
        if self.dirty {
            let m = self.particle_mean();
            (m, self.covariance_about(m))
        } else {
            self.shown
        }
    }

    fn covariance_about(&self, m: Pose2D) -> Matrix3<f64> {
        let mut cov = Matrix3::zeros();
        for i in 0..self.xs.len() {
            let e = Vector3::new(
                self.xs[i] - m.x,
                self.ys[i] - m.y,
                normalize_angle(self.thetas[i] - m.theta),
            );
            cov += self.weights[i] * e * e.transpose();
        }
        cov
    }

    /// The particles and their weights, each moved by the pending
    /// odometry without noise (the noise is drawn when they take it).
    pub fn particles(&self) -> impl Iterator<Item = (Pose2D, f64)> + '_ {
        (0..self.xs.len()).map(|i| {
            (
                Pose2D::new(self.xs[i], self.ys[i], self.thetas[i]).compose(&self.pending),
                self.weights[i],
            )
        })
    }

    /// The effective sample size, `1/Σw²`.
    pub fn effective_sample_size(&self) -> f64 {
        1.0 / self.weights.iter().map(|w| w * w).sum::<f64>()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::PathBuf;
    use std::time::Duration;

    fn office() -> GridMap {
        let yaml = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../config/maps/office.yaml");
        interfaces::map_server::load(&yaml)
            .expect("the office map loads")
            .0
    }

    fn gauss(rng: &mut ChaCha8Rng, sd: f64) -> f64 {
        sd * normal_pair(rng).0
    }

    /// A 360-beam, 12 m sweep of `grid` from `pose`, with 1 cm of noise.
    fn sweep(grid: &GridMap, pose: Pose2D, rng: &mut ChaCha8Rng) -> LaserScan {
        let n = 360;
        let inc = std::f64::consts::TAU / n as f64;
        let ranges = (0..n)
            .map(|k| {
                let a = pose.theta - std::f64::consts::PI + inc * k as f64;
                grid.raycast(pose.x, pose.y, a, 12.0, 50)
                    .map_or(f64::INFINITY, |r| r + gauss(rng, 0.01))
            })
            .collect();
        LaserScan {
            stamp: Duration::ZERO,
            angle_min: -std::f64::consts::PI,
            angle_increment: inc,
            range_min: 0.05,
            range_max: 12.0,
            ranges,
        }
    }

    /// Odometry as the simulator's default wheels report it: the true
    /// increment with noise of the EKF's (true) model.
    fn odometry(step: Pose2D, rng: &mut ChaCha8Rng) -> Pose2D {
        let d = step.x.hypot(step.y);
        let tv = (5e-5 * d).sqrt();
        let hv = (1.25e-3 * d + 1e-3 * step.theta.abs()).sqrt();
        Pose2D::new(
            step.x + gauss(rng, tv),
            step.y + gauss(rng, tv),
            step.theta + gauss(rng, hv),
        )
    }

    /// 3 cm a step east along the south corridor from (6, 5), a quarter
    /// turn on the spot at (25, 5), then north up the east corridor.
    fn corridor_route() -> (Pose2D, Vec<Pose2D>) {
        let mut steps = vec![Pose2D::new(0.03, 0.0, 0.0); 633];
        steps.extend(vec![Pose2D::new(0.0, 0.0, 0.05); 31]);
        steps.push(Pose2D::new(
            0.0,
            0.0,
            std::f64::consts::FRAC_PI_2 - 31.0 * 0.05,
        ));
        steps.extend(vec![Pose2D::new(0.03, 0.0, 0.0); 300]);
        (Pose2D::new(6.0, 5.0, 0.0), steps)
    }

    struct Run {
        /// Per step: position error, heading error, position NEES.
        steps: Vec<(f64, f64, f64)>,
    }

    fn run(seed: u64, start_error: Pose2D, start_sd: (f64, f64), steps: usize) -> Run {
        run_with(seed, start_error, start_sd, steps, MclConfig::default())
    }

    fn run_with(
        seed: u64,
        start_error: Pose2D,
        start_sd: (f64, f64),
        steps: usize,
        cfg: MclConfig,
    ) -> Run {
        let grid = office();
        let mut rng = ChaCha8Rng::seed_from_u64(1000 + seed);
        let (mut truth, route) = corridor_route();
        let guess = truth.compose(&start_error);
        let p0 = Matrix3::from_diagonal(&Vector3::new(
            start_sd.0 * start_sd.0,
            start_sd.0 * start_sd.0,
            start_sd.1 * start_sd.1,
        ));
        let mut mcl = MclLocalizer::new(&grid, guess, p0, cfg, seed).expect("a valid filter");
        let mut out = Vec::new();
        for step in route.into_iter().take(steps) {
            truth = truth.compose(&step);
            mcl.predict(odometry(step, &mut rng));
            mcl.correct_scan(&sweep(&grid, truth, &mut rng));
            let p = mcl.pose();
            let c = mcl.covariance();
            let e = nalgebra::Vector2::new(p.x - truth.x, p.y - truth.y);
            let cxy = c.fixed_view::<2, 2>(0, 0).into_owned();
            let nees = cxy
                .try_inverse()
                .map_or(f64::INFINITY, |i| (e.transpose() * i * e)[(0, 0)]);
            out.push((e.norm(), normalize_angle(p.theta - truth.theta).abs(), nees));
        }
        Run { steps: out }
    }

    #[test]
    fn converges_in_the_office_corridor_from_a_spread_initial_guess() {
        // σ = 0.5 m and 0.3 rad about a guess 0.46 m and 0.2 rad off.
        for seed in 0..10 {
            let r = run(seed, Pose2D::new(0.35, -0.3, 0.2), (0.5, 0.3), 250);
            let (e, h, _) = r.steps[r.steps.len() - 1];
            assert!(e < 0.15 && h < 0.05, "seed {seed}: {e:.3} m, {h:.3} rad");
            // After 5 m of driving (160 steps) it has converged and stays
            // converged. Measured: at most 0.15 m after the first scan,
            // about 1 cm at the end.
            let worst = r.steps[160..].iter().map(|s| s.0).fold(0.0, f64::max);
            assert!(worst < 0.1, "seed {seed}: {worst:.3} m after converging");
        }
    }

    #[test]
    fn lazy_motion_on_500_particles_tracks_the_route_as_well_as_the_eager_filter() {
        // AMCL's way: lazy motion, KLD sampling down to 500 particles.
        let amcl = MclConfig {
            lazy_motion: true,
            min_particles: Some(500),
            ..MclConfig::default()
        };
        let mean = |cfg: MclConfig| {
            let (mut pos, mut head, mut n) = (0.0, 0.0, 0.0);
            for seed in 0..4 {
                let r = run_with(
                    seed,
                    Pose2D::new(0.05, -0.05, 0.02),
                    (0.1, 0.05),
                    usize::MAX,
                    cfg,
                );
                for &(e, h, _) in &r.steps[50..] {
                    assert!(e < 0.1 && h < 0.05, "seed {seed}: {e:.3} m {h:.3} rad");
                    (pos, head, n) = (pos + e, head + h, n + 1.0);
                }
            }
            (pos / n, head / n)
        };
        let eager = MclConfig {
            lazy_motion: false,
            ..MclConfig::default()
        };
        let (eager, lazy) = (mean(eager), mean(amcl));
        // Measured: 12.5 and 12.6 mm, 4.3 mrad both.
        assert!(
            lazy.0 < 1.5 * eager.0 && lazy.1 < 1.5 * eager.1,
            "{eager:?} {lazy:?}"
        );
    }

    #[test]
    fn stays_consistent_along_a_route_with_a_turn() {
        let (mut inside, mut total, mut nees_sum) = (0, 0, 0.0);
        for seed in 0..5 {
            let r = run(
                seed,
                Pose2D::new(0.05, -0.05, 0.02),
                (0.1, 0.05),
                usize::MAX,
            );
            for (k, &(e, h, nees)) in r.steps.iter().enumerate() {
                assert!(
                    e < 0.1 && h < 0.05,
                    "seed {seed} step {k}: {e:.3} m {h:.3} rad"
                );
                total += 1;
                nees_sum += nees.min(100.0);
                // χ²₂ at 0.99.
                if nees <= 9.21 {
                    inside += 1;
                }
            }
        }
        let frac = inside as f64 / total as f64;
        assert!(frac > 0.97, "within its 99% ellipse {frac:.3} of the time");
        // The position NEES is χ²₂, of mean 2, if the covariance is right.
        // Measured: about 0.95, on the cautious side (the motion noise is
        // wider than the odometry's, on purpose).
        let mean = nees_sum / total as f64;
        assert!((0.25..=4.0).contains(&mean), "mean NEES {mean:.2}");
    }

    fn filter(grid: &GridMap, pose: Pose2D, config: MclConfig, seed: u64) -> MclLocalizer {
        let p0 = Matrix3::from_diagonal(&Vector3::new(0.01, 0.01, 0.0025));
        MclLocalizer::new(grid, pose, p0, config, seed).expect("a valid filter")
    }

    #[test]
    fn a_sweep_of_a_million_beams_is_weighed_well_within_the_sweep_deadline() {
        let grid = office();
        let pose = Pose2D::new(8.0, 5.0, 0.3);
        let mut mcl = filter(
            &grid,
            pose,
            MclConfig {
                beam_step: 1,
                ..MclConfig::default()
            },
            7,
        );
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let base = sweep(&grid, pose, &mut rng);
        let n = 1_000_000;
        let huge = LaserScan {
            angle_increment: base.angle_increment * 360.0 / n as f64,
            ranges: (0..n).map(|k| base.ranges[k * 360 / n]).collect(),
            ..base
        };
        let t = std::time::Instant::now();
        let r = mcl.correct_scan(&huge);
        // About 7 s before (a sweep's cost is beams × particles), against
        // the Localizer's 1 s deadline.
        assert!(
            t.elapsed() < Duration::from_millis(500),
            "{:?}",
            t.elapsed()
        );
        assert!(
            matches!(r, ScanCorrection::Applied { beams, .. } if beams <= crate::sweep::MAX_BEAMS),
            "{r:?}"
        );
    }

    #[test]
    fn an_odometry_step_of_1e300_metres_is_ignored_and_the_covariance_stays_finite() {
        let grid = office();
        let mut mcl = filter(&grid, Pose2D::new(8.0, 5.0, 0.3), MclConfig::default(), 7);
        let (p, c) = (mcl.pose(), mcl.covariance());
        // The particles' spread overflowed to ∞ and NaN before.
        mcl.predict(Pose2D::new(1e300, 1e300, 0.0));
        mcl.predict(Pose2D::new(0.0, super::super::MAX_STEP_M * 2.0, 0.0));
        assert_eq!((mcl.pose(), mcl.covariance()), (p, c));
    }

    #[test]
    fn a_scan_without_returns_or_with_dropouts_changes_nothing() {
        let grid = office();
        let pose = Pose2D::new(8.0, 5.0, 0.3);
        let mut mcl = filter(&grid, pose, MclConfig::default(), 7);
        let (p, c) = (mcl.pose(), mcl.covariance());
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let mut scan = sweep(&grid, pose, &mut rng);
        scan.ranges.iter_mut().for_each(|r| *r = f64::INFINITY);
        assert_eq!(mcl.correct_scan(&scan), ScanCorrection::Ignored);
        scan.ranges.iter_mut().for_each(|r| *r = f64::NAN);
        assert_eq!(mcl.correct_scan(&scan), ScanCorrection::Ignored);
        scan.ranges.clear();
        assert_eq!(mcl.correct_scan(&scan), ScanCorrection::Ignored);
        let mut bad = sweep(&grid, pose, &mut rng);
        bad.angle_increment = f64::NAN;
        assert_eq!(mcl.correct_scan(&bad), ScanCorrection::Ignored);
        bad.angle_increment = scan.angle_increment;
        bad.range_max = 0.0;
        assert_eq!(mcl.correct_scan(&bad), ScanCorrection::Ignored);
        mcl.predict(Pose2D {
            x: f64::NAN,
            y: 0.0,
            theta: 0.0,
        });
        mcl.predict(Pose2D::new(f64::INFINITY, 0.0, 0.0));
        assert_eq!((mcl.pose(), mcl.covariance()), (p, c));
        // Far off the map, every beam ends off it: finite, never a panic.
        let mut lost = filter(
            &grid,
            Pose2D::new(500.0, -300.0, 0.0),
            MclConfig::default(),
            7,
        );
        let scan = sweep(&grid, pose, &mut rng);
        assert!(matches!(
            lost.correct_scan(&scan),
            ScanCorrection::Applied { .. }
        ));
        let (p, c) = (lost.pose(), lost.covariance());
        assert!([p.x, p.y, p.theta]
            .iter()
            .chain(c.iter())
            .all(|v| v.is_finite()));
    }

    #[test]
    fn a_robot_standing_still_keeps_its_particles_spread() {
        let grid = office();
        let pose = Pose2D::new(8.0, 5.0, 0.3);
        let mut mcl = filter(&grid, pose, MclConfig::default(), 3);
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        assert!(matches!(
            mcl.correct_scan(&sweep(&grid, pose, &mut rng)),
            ScanCorrection::Applied { .. }
        ));
        let c = mcl.covariance();
        for _ in 0..100 {
            mcl.predict(Pose2D::default());
            assert_eq!(
                mcl.correct_scan(&sweep(&grid, pose, &mut rng)),
                ScanCorrection::Skipped
            );
        }
        assert_eq!(mcl.covariance(), c);
        // Moving on integrates again, once the motion adds up.
        let step = Pose2D::new(0.4 * mcl.config().update_min_d, 0.0, 0.0);
        let mut truth = pose;
        for applied in [false, false, true] {
            mcl.predict(step);
            truth = truth.compose(&step);
            assert_eq!(mcl.scan_due(), applied);
            let r = mcl.correct_scan(&sweep(&grid, truth, &mut rng));
            assert_eq!(
                matches!(r, ScanCorrection::Applied { .. }),
                applied,
                "{r:?}"
            );
        }
    }

    #[test]
    fn lazily_the_estimate_follows_the_odometry_between_updates_and_its_covariance_grows() {
        let grid = office();
        let pose = Pose2D::new(8.0, 5.0, 0.3);
        let lazy = MclConfig {
            lazy_motion: true,
            ..MclConfig::default()
        };
        let mut mcl = filter(&grid, pose, lazy, 5);
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        assert!(matches!(
            mcl.correct_scan(&sweep(&grid, pose, &mut rng)),
            ScanCorrection::Applied { .. }
        ));
        let (start, c0) = mcl.estimate();
        let before: Vec<Pose2D> = mcl.particles().map(|(p, _)| p).collect();
        // Three steps of 30% of the travel that makes a scan due.
        let d = 0.3 * mcl.config().update_min_d;
        let step = Pose2D::new(d, 0.0, 0.3 * d);
        let mut carried = start;
        let mut trace = c0.trace();
        for _ in 0..3 {
            mcl.predict(step);
            carried = carried.compose(&step);
            // The estimate moves at once, by the odometry, and grows less
            // sure; the particles report the pending motion too.
            assert!(mcl.pose().distance(&carried) < 1e-12);
            assert!(mcl.covariance().trace() > trace);
            trace = mcl.covariance().trace();
            let now: Vec<Pose2D> = mcl.particles().map(|(p, _)| p).collect();
            let pending = start.inverse().compose(&carried);
            for (p, q) in before.iter().zip(&now) {
                let moved = p.compose(&pending);
                assert!(q.distance(&moved) < 1e-9 && (q.theta - moved.theta).abs() < 1e-9);
            }
        }
        // 90%: not yet due, and a scan then is skipped without a change.
        assert!(!mcl.scan_due());
        assert_eq!(
            mcl.correct_scan(&sweep(&grid, carried, &mut rng)),
            ScanCorrection::Skipped
        );
        assert!(mcl.pose().distance(&carried) < 1e-12);
        mcl.predict(step);
        assert!(mcl.scan_due());
        let truth = carried.compose(&step);
        assert!(matches!(
            mcl.correct_scan(&sweep(&grid, truth, &mut rng)),
            ScanCorrection::Applied { .. }
        ));
        // The particles took the motion (with its noise) before weighing.
        let mean = mcl
            .particles()
            .fold((0.0, 0.0), |(x, y), (p, w)| (x + w * p.x, y + w * p.y));
        assert!((mean.0 - mcl.pose().x).abs() < 1e-9 && (mean.1 - mcl.pose().y).abs() < 1e-9);
        assert!(mcl.pose().distance(&truth) < 0.05, "{:?}", mcl.pose());
    }

    #[test]
    fn a_filter_that_knows_where_it_is_runs_on_min_particles_and_an_unsure_one_on_more() {
        let p0 = Matrix3::from_diagonal(&Vector3::new(0.25, 0.25, 0.09));
        // Resampled at every update, after `steps` of the corridor route.
        let counts = |cfg: MclConfig, steps: usize| {
            let r = resampling_along_route(cfg, p0, steps, 9);
            (r.counts, r.mcl, r.truth)
        };
        let always = MclConfig {
            resample_threshold: 1.0,
            min_particles: Some(500),
            ..MclConfig::default()
        };
        // Converged, the filter is on the floor.
        let (on_route, mut mcl, truth) = counts(always, 200);
        assert_eq!(on_route.last(), Some(&500), "{on_route:?}");
        assert!(mcl.pose().distance(&truth) < 0.1);
        // With scans that say little (one beam's worth each), the particles
        // stay spread over 0.5 m and 0.3 rad, and it keeps more of them.
        let vague = MclConfig {
            effective_beams: 0.2,
            ..always
        };
        let (unsure, _, _) = counts(vague, 4);
        assert!(
            !unsure.is_empty() && unsure.iter().all(|&n| n > 1000 && n <= 2000),
            "{unsure:?}"
        );
        // A fresh guess gets the full count back.
        mcl.reset(truth, p0).expect("a finite guess");
        assert_eq!(mcl.particles().count(), 2000);
    }

    /// A filter's run along `steps` of the corridor route from a guess
    /// spread by `p0`.
    struct Resampled {
        /// The particle count after each resampling.
        counts: Vec<usize>,
        /// The worst position error after the first 20 steps.
        worst: f64,
        mcl: MclLocalizer,
        truth: Pose2D,
    }

    fn resampling_along_route(
        cfg: MclConfig,
        p0: Matrix3<f64>,
        steps: usize,
        seed: u64,
    ) -> Resampled {
        let grid = office();
        let (mut truth, route) = corridor_route();
        let mut mcl = MclLocalizer::new(&grid, truth, p0, cfg, seed).expect("a valid filter");
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let (mut counts, mut worst) = (Vec::new(), 0.0f64);
        for (k, step) in route.into_iter().take(steps).enumerate() {
            truth = truth.compose(&step);
            mcl.predict(odometry(step, &mut rng));
            if let ScanCorrection::Applied {
                resampled: true, ..
            } = mcl.correct_scan(&sweep(&grid, truth, &mut rng))
            {
                counts.push(mcl.particles().count());
            }
            // Once the spread guess has had some scans to settle.
            if k >= 20 {
                worst = worst.max(mcl.pose().distance(&truth));
            }
        }
        Resampled {
            counts,
            worst,
            mcl,
            truth,
        }
    }

    #[test]
    fn more_particles_without_min_particles_are_kept_at_resampling() {
        let cfg = MclConfig {
            particles: 3000,
            resample_threshold: 1.0,
            ..MclConfig::default()
        };
        let p0 = Matrix3::from_diagonal(&Vector3::new(0.04, 0.04, 0.01));
        let counts = resampling_along_route(cfg, p0, 30, 21).counts;
        assert!(
            !counts.is_empty() && counts.iter().all(|&n| n == 3000),
            "{counts:?}"
        );
    }

    #[test]
    fn a_floor_of_one_particle_neither_collapses_the_set_nor_freezes_it() {
        let p0 = Matrix3::from_diagonal(&Vector3::new(0.25, 0.25, 0.09));
        for floor in [1, 2, 5] {
            let cfg = MclConfig {
                min_particles: Some(floor),
                ..MclConfig::default()
            };
            let Resampled { counts, worst, .. } = resampling_along_route(cfg, p0, 150, 21);
            // The draws fill bins around the estimate, and KLD keeps what
            // its bound asks for (about a hundred), drawn again at every
            // update.
            assert!(
                counts.len() > 50,
                "floor {floor}: resampled {} times",
                counts.len()
            );
            assert!(counts.iter().all(|&n| n >= 50), "floor {floor}: {counts:?}");
            assert!(worst < 0.15, "floor {floor}: {worst} m off");
        }
    }

    #[test]
    fn the_likelihood_table_holds_each_cells_own_log_likelihood() {
        let grid = office();
        let cfg = MclConfig::default();
        let mut f = Field::new(&grid, &cfg).expect("the office is a grid");
        assert!(
            f.table.is_empty(),
            "tabulated before a sweep gave its range"
        );
        for range_max in [12.0, 3.5] {
            f.tabulate(&cfg, range_max);
            let pw = f.width + 2;
            let mut distinct = std::collections::HashSet::new();
            for r in 0..f.height {
                for c in 0..f.width {
                    let d = f.distance[r * f.width + c];
                    distinct.insert(d.to_bits());
                    let direct = Field::log_likelihood(&cfg, range_max, f64::from(d));
                    assert_eq!(f.table[(r + 1) * pw + c + 1].to_bits(), direct.to_bits());
                }
            }
            assert!(distinct.len() > 50, "{} distances", distinct.len());
            assert_eq!(
                f.table[0],
                Field::log_likelihood(&cfg, range_max, cfg.max_distance)
            );
        }
    }

    #[test]
    fn the_kld_bound_grows_with_the_bins_filled() {
        assert_eq!(kld_bound(1, 0.05, 2.33), f64::INFINITY);
        let b: Vec<f64> = [2, 10, 100, 1000]
            .map(|k| kld_bound(k, 0.05, 2.33))
            .to_vec();
        assert!(b.windows(2).all(|w| w[1] > w[0]), "{b:?}");
        // Fox (2003): about (k − 1)/(2ε) times a factor near 1 + z·√(2/9k).
        let expected = 999.0 / 0.1 * (1.0 - 2.0 / 8991.0 + (2.0f64 / 8991.0).sqrt() * 2.33).powi(3);
        assert!((b[3] - expected).abs() < 1e-9);
        assert!((10_000.0..12_000.0).contains(&b[3]), "{}", b[3]);
    }

    #[test]
    fn each_heading_keeps_its_own_sine_and_cosine_through_motion_resampling_and_injection() {
        let grid = office();
        let cfg = MclConfig {
            particles: 800,
            min_particles: Some(200),
            resample_threshold: 1.0,
            alpha_slow: 0.001,
            alpha_fast: 0.1,
            ..MclConfig::default()
        };
        let p0 = Matrix3::from_diagonal(&Vector3::new(0.25, 0.25, 0.09));
        let (mut truth, route) = corridor_route();
        let mut mcl = MclLocalizer::new(&grid, truth, p0, cfg, 5).expect("a valid filter");
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let kept = |mcl: &MclLocalizer| {
            mcl.thetas.len() == mcl.trig.len()
                && mcl.thetas.iter().zip(&mcl.trig).all(|(t, &(s, c))| {
                    let (ts, tc) = sin_cos(*t);
                    ts.to_bits() == s.to_bits() && tc.to_bits() == c.to_bits()
                })
        };
        let mut injected = 0;
        for (k, step) in route.into_iter().take(120).enumerate() {
            truth = truth.compose(&step);
            mcl.predict(odometry(step, &mut rng));
            // Carried off to the north-west room half-way, for the
            // injection of random particles.
            let seen = if k < 60 {
                truth
            } else {
                Pose2D::new(3.0 + 0.02 * ((k - 60) % 50) as f64, 18.0, 0.0)
            };
            if let ScanCorrection::Applied { injected: i, .. } =
                mcl.correct_scan(&sweep(&grid, seen, &mut rng))
            {
                injected += i;
            }
            assert!(kept(&mcl), "after step {k}");
        }
        mcl.reset(truth, p0).expect("a valid guess");
        assert!(kept(&mcl));
        assert!(mcl.particles().count() == 800);
        assert!(injected > 0, "the kidnapping injected no particle");
    }

    #[test]
    fn a_map_with_a_rotated_origin_tracks_the_route_as_the_upright_one_does() {
        let upright = office();
        let mut turned = upright.clone();
        // The same map turned by 0.4 rad about a point off it: the same
        // ranges from the same place on it.
        let spin = Pose2D::new(1.5, -2.0, 0.4);
        turned.origin = spin.compose(&upright.origin);
        let p0 = Matrix3::from_diagonal(&Vector3::new(0.01, 0.01, 0.0025));
        let (mut truth, route) = corridor_route();
        let cfg = MclConfig::default();
        let mut a = MclLocalizer::new(&upright, truth, p0, cfg, 3).expect("a valid filter");
        let mut b =
            MclLocalizer::new(&turned, spin.compose(&truth), p0, cfg, 3).expect("a valid filter");
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let (mut worst_a, mut worst_b) = (0.0f64, 0.0f64);
        for step in route.into_iter().take(150) {
            truth = truth.compose(&step);
            let odo = odometry(step, &mut rng);
            let scan = sweep(&upright, truth, &mut rng);
            a.predict(odo);
            b.predict(odo);
            a.correct_scan(&scan);
            b.correct_scan(&scan);
            let on_b = spin.compose(&truth);
            worst_a = worst_a.max(a.pose().distance(&truth));
            worst_b = worst_b.max(b.pose().distance(&on_b));
            assert!(normalize_angle(b.pose().theta - on_b.theta).abs() < 0.05);
        }
        assert!(
            worst_a < 0.1 && worst_b < 0.1,
            "upright {worst_a} m, turned {worst_b} m"
        );
    }

    #[test]
    fn a_map_wider_than_an_f32_counts_is_refused_not_misread() {
        let grid = GridMap::unknown((1 << 24) - 1, 1, 0.05, Pose2D::default());
        let r = MclLocalizer::new(
            &grid,
            Pose2D::new(1.0, 0.02, 0.0),
            Matrix3::identity() * 0.01,
            MclConfig::default(),
            1,
        );
        assert!(
            matches!(r, Err(MclError::TooLarge(..))),
            "{:?}",
            r.map(|_| ())
        );
    }

    #[test]
    fn the_same_seed_gives_the_same_estimates() {
        let a = run(4, Pose2D::new(0.3, 0.2, -0.1), (0.5, 0.3), 60);
        let b = run(4, Pose2D::new(0.3, 0.2, -0.1), (0.5, 0.3), 60);
        assert_eq!(a.steps, b.steps);
    }

    #[test]
    fn a_bad_configuration_or_initial_guess_is_refused() {
        let grid = office();
        let p0 = Matrix3::identity() * 0.01;
        let pose = Pose2D::new(8.0, 5.0, 0.0);
        for (cfg, key) in [
            (
                MclConfig {
                    particles: 0,
                    ..MclConfig::default()
                },
                "particles",
            ),
            (
                MclConfig {
                    sigma_hit: 0.0,
                    ..MclConfig::default()
                },
                "sigma_hit",
            ),
            (
                MclConfig {
                    z_rand: 0.0,
                    ..MclConfig::default()
                },
                "z_rand",
            ),
            (
                MclConfig {
                    beam_step: 0,
                    ..MclConfig::default()
                },
                "beam_step",
            ),
            (
                MclConfig {
                    kld_bin_m: 1e-300,
                    ..MclConfig::default()
                },
                "kld_bin_m",
            ),
            (
                MclConfig {
                    kld_bin_rad: 1e-20,
                    ..MclConfig::default()
                },
                "kld_bin_rad",
            ),
            (
                MclConfig {
                    min_particles: Some(0),
                    ..MclConfig::default()
                },
                "min_particles",
            ),
            (
                MclConfig {
                    translation_var_per_m: f64::NAN,
                    ..MclConfig::default()
                },
                "translation_var_per_m",
            ),
            (
                MclConfig {
                    alpha_fast: 2.0,
                    ..MclConfig::default()
                },
                "alpha_fast",
            ),
        ] {
            assert_eq!(
                MclLocalizer::new(&grid, pose, p0, cfg, 0).err(),
                Some(MclError::Config(key))
            );
        }
        let nan = Pose2D {
            x: f64::NAN,
            y: 0.0,
            theta: 0.0,
        };
        assert_eq!(
            MclLocalizer::new(&grid, nan, p0, MclConfig::default(), 0).err(),
            Some(MclError::Initial)
        );
        let mut broken = grid.clone();
        broken.cells.pop();
        assert!(matches!(
            MclLocalizer::new(&broken, pose, p0, MclConfig::default(), 0),
            Err(MclError::Grid(_))
        ));
        // A singular covariance (a known heading) still spreads the rest.
        let singular = Matrix3::from_diagonal(&Vector3::new(0.01, 0.01, 0.0));
        let m = MclLocalizer::new(&grid, pose, singular, MclConfig::default(), 0)
            .expect("a valid filter");
        assert!(m.covariance()[(0, 0)] > 0.005 && m.covariance()[(2, 2)] == 0.0);
    }

    #[test]
    fn a_filter_built_in_code_with_a_billion_particles_is_refused_not_allocated() {
        let grid = office();
        for (cfg, key) in [
            (
                MclConfig {
                    particles: 1_000_000_000,
                    ..MclConfig::default()
                },
                "particles",
            ),
            (
                MclConfig {
                    z_hit: f64::NAN,
                    ..MclConfig::default()
                },
                "z_hit",
            ),
            (
                MclConfig {
                    update_min_d: -1.0,
                    ..MclConfig::default()
                },
                "update_min_d",
            ),
        ] {
            let r = MclLocalizer::new(
                &grid,
                Pose2D::new(8.0, 5.0, 0.0),
                Matrix3::identity() * 0.01,
                cfg,
                0,
            );
            assert_eq!(r.err(), Some(MclError::Config(key)));
        }
    }

    /// The office is mirror-symmetric about x = 15 m and nearly so about
    /// y = 10 m (only some doors differ): a pose and its mirror images look
    /// alike to the lidar.
    fn twins(p: Pose2D) -> [Pose2D; 4] {
        use std::f64::consts::PI;
        [
            p,
            Pose2D::new(30.0 - p.x, p.y, PI - p.theta),
            Pose2D::new(p.x, 20.0 - p.y, -p.theta),
            Pose2D::new(30.0 - p.x, 20.0 - p.y, p.theta + PI),
        ]
    }

    #[test]
    fn augmented_mcl_finds_a_kidnapped_robot_again_in_some_seeded_runs() {
        // Finding a kidnapped robot rests on a random particle landing near
        // it: a chance per run, not a certainty. Measured: 3 of these 12
        // seeds find it within 300 steps and keep it (5 with Box–Muller's
        // draws in the motion model); without the injection its particles
        // could never leave the corridor it was taken from.
        let mut wins = 0;
        for seed in 1..=12u64 {
            let ok = (|| -> bool {
                let grid = office();
                // Updates every 5 cm: the chances of a random particle
                // landing near the robot are per update.
                let cfg = MclConfig {
                    alpha_slow: 0.001,
                    alpha_fast: 0.1,
                    update_min_d: 0.05,
                    update_min_a: 0.05,
                    // Measured on these 12 seeds: eagerly it is found again
                    // in 3 before step 300; lazily (the default) in 2, but
                    // only by step 440.
                    lazy_motion: false,
                    ..MclConfig::default()
                };
                let mut rng = ChaCha8Rng::seed_from_u64(seed);
                let mut truth = Pose2D::new(8.0, 5.0, 0.0);
                let mut mcl = filter(&grid, truth, cfg, seed);
                let step = Pose2D::new(0.03, 0.0, 0.0);
                let mut injected_tracking = 0;
                for _ in 0..100 {
                    truth = truth.compose(&step);
                    mcl.predict(odometry(step, &mut rng));
                    if let ScanCorrection::Applied { injected, .. } =
                        mcl.correct_scan(&sweep(&grid, truth, &mut rng))
                    {
                        injected_tracking += injected;
                    }
                }
                if mcl.pose().distance(&truth) >= 0.1 {
                    return false;
                }
                // While the scans fit, (almost) nothing is injected.
                assert!(injected_tracking < 2000, "seed {seed}: {injected_tracking}");
                // Carried off to the north-west room, unseen by the filter; it
                // drives 1.5 m to and fro.
                truth = Pose2D::new(3.0, 18.0, 0.0);
                let mut injected_lost = 0;
                let mut found = None;
                for k in 0..600 {
                    let step = if k % 100 < 50 {
                        step
                    } else {
                        Pose2D::new(-0.03, 0.0, 0.0)
                    };
                    truth = truth.compose(&step);
                    mcl.predict(odometry(step, &mut rng));
                    if let ScanCorrection::Applied { injected, .. } =
                        mcl.correct_scan(&sweep(&grid, truth, &mut rng))
                    {
                        injected_lost += injected;
                    }
                    let near = |t: &Pose2D| {
                        mcl.pose().distance(t) < 0.15
                            && normalize_angle(mcl.pose().theta - t.theta).abs() < 0.1
                    };
                    if twins(truth).iter().any(near) {
                        found.get_or_insert(k);
                    } else {
                        found = None;
                    }
                }
                assert!(injected_lost > 2000, "seed {seed}: {injected_lost}");
                // Found (the true pose or one of its twins) and kept since.
                if found.is_none_or(|k| k >= 300) {
                    return false;
                }
                let c = mcl.covariance();
                c[(0, 0)] + c[(1, 1)] < 0.01
            })();
            wins += usize::from(ok);
        }
        assert!(wins >= 2, "found in {wins} of 12 runs");
    }
}
