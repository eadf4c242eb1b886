//! AutoMapping, the general component that builds and updates the maps
//! (the paper's t3, "start AutoMapping"): EKF-SLAM over the object
//! landmarks jointly with the robot's pose, and occupancy mapping of the
//! grid map from the corrected poses (*Probabilistic Robotics* §10.2 and
//! §9.2).
//!
//! - **State**: the robot's pose and every landmark's pose,
//!   `[x, y, θ, l₁x, l₁y, l₁θ, …]`, with their joint covariance. The
//!   landmark heading comes from the detection's relative yaw.
//! - **Prior**: the object map the run starts from: its poses, and its
//!   joint covariance when it has one (a map AutoMapping saved), otherwise
//!   the objects' own covariances. The robot starts uncorrelated with them.
//! - **Prediction** composes the odometry increment onto the pose, with the
//!   EKF localizer's motion noise; landmarks do not move.
//! - **Correction** uses a detection's range, bearing and relative yaw,
//!   with the detection's own variances. Data association is known: the
//!   recognizer's ids. A detection whose squared Mahalanobis distance
//!   exceeds the gate (χ²₃(0.99) = 11.34) is rejected, so a wrong id or a
//!   phantom does not pull the map. Non-finite or degenerate detections are
//!   ignored.
//! - **A moved landmark** must be re-estimated, not pulled back towards its
//!   old pose: [`AutoMapping::forget`] drops what the filter knew of it (its
//!   mean, variance and correlations), and the next detection initialises
//!   it afresh by the inverse observation model, correlated with the robot
//!   as it should be. Without being told, a landmark whose detections are
//!   gated [`AutoMappingConfig::relocate_after`] times in a row, at places
//!   that agree with one another within
//!   [`AutoMappingConfig::relocate_radius`], is taken to have moved and is
//!   forgotten the same way. (That inference trusts the robot's pose: if
//!   every landmark is gated at once, the robot is lost, not the map.)
//! - **Unknown ids** become new landmarks, initialised the same way.
//! - **Grid map**: log-odds occupancy from each lidar sweep at the current
//!   (corrected) pose; the prior grid map's cells start at ±
//!   [`AutoMappingConfig::prior_log_odds`], so a wall that is no longer
//!   there, or an object that moved, is overturned by a few sweeps.
//!
//! [`AutoMapping::save`] writes the grid map (map_server YAML + PGM) and the
//! object map with its joint covariance (JSON), each atomically;
//! [`AutoMapping::load`] starts the next run from them.

use std::collections::{HashMap, VecDeque};
use std::path::Path;

use crate::config::{above_zero, count, within, Invalid};
use interfaces::geometry::{normalize_angle, Pose2D};
use interfaces::map_server::{self, MapError, MapMode};
use interfaces::maps::{
    Footprint, GridError, GridMap, JointCovariance, MapObject, ObjectMap, ObjectMapError, FREE,
    OCCUPIED, UNKNOWN,
};
use interfaces::messages::{LaserScan, ObjectDetection};
use nalgebra::{DMatrix, DVector, Matrix3, Matrix3x6, Vector3};

/// χ² with 3 degrees of freedom at 0.99.
pub const GATE_99_3: f64 = 11.34;

/// The grid map's file in a map folder (its image sits beside it).
pub const GRID_FILE: &str = "map.yaml";
/// The object map's file in a map folder.
pub const OBJECTS_FILE: &str = "objects.json";

/// The variance an entry is written with while it is forgotten and not
/// seen again: 10 m standard deviation, which any gate or filter reading
/// the map treats as "anywhere".
pub const FORGOTTEN_VARIANCE: f64 = 100.0;

/// AutoMapping's implementations, chosen in config.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AutoMappingKind {
    /// EKF-SLAM over the object landmarks, with occupancy mapping.
    #[default]
    EkfSlam,
}

/// The filter's and the occupancy mapping's parameters: the
/// `[mobile.auto_mapping]` table.
#[derive(Debug, Clone, Copy, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AutoMappingConfig {
    /// The implementation.
    pub kind: AutoMappingKind,
    /// Keep the filter running from the start of the run, and commit its
    /// maps when a map update is asked for: what the robot saw while the
    /// error recoverer was still learning that the map is stale (the moved
    /// object of §5.2, seen on an earlier task) is in the update. Off: the
    /// filter starts at `StartMapping` and sees only what comes after.
    pub background: bool,
    /// How much wider than given an absolute pose fix is taken
    /// ([`AutoMapping::observe_pose`]).
    pub fix_inflation: f64,
    /// Motion noise: variance per metre of travel, along and across, m²/m.
    pub translation_var_per_m: f64,
    /// Motion noise: heading variance per metre of travel, rad²/m.
    pub heading_var_per_m: f64,
    /// Motion noise: heading variance per radian turned, rad²/rad.
    pub heading_var_per_rad: f64,
    /// The gate on a detection's squared Mahalanobis distance.
    pub gate: f64,
    /// Forget a landmark after this many gated detections in a row that
    /// agree with one another (0: never; only [`AutoMapping::forget`]).
    pub relocate_after: usize,
    /// How close (m) those detections must be to their mean.
    pub relocate_radius: f64,
    /// Ids the map does not have become new landmarks.
    pub add_new_landmarks: bool,
    /// The most landmarks the filter holds, the prior's included: an id
    /// beyond is ignored. Each one adds three rows and columns to the
    /// covariance, and a detection's update costs their square: 3 000
    /// phantom ids took 516 s and 650 MB.
    pub max_landmarks: usize,
    /// A sweep is traced into the grid only once the robot has moved this
    /// far since the last one traced (or turned `scan_min_turn_rad`), as
    /// slam_toolbox's `minimum_travel_distance`: a robot standing still
    /// adds nothing new, and 360 beams of 12 m cost as much as the rest of
    /// the filter, metres. 0: every sweep.
    pub scan_min_travel_m: f64,
    /// ... or turned this much, rad.
    pub scan_min_turn_rad: f64,
    /// Log-odds added to the cell a beam ends in.
    pub hit: f32,
    /// Log-odds added to each cell a beam crosses.
    pub miss: f32,
    /// Log-odds stay within ±this.
    pub clamp: f32,
    /// Log-odds the prior grid map's free and occupied cells start at.
    pub prior_log_odds: f32,
    /// Above this log-odds a cell is written occupied (0.62: map_saver's
    /// 0.65).
    pub occupied_log_odds: f32,
    /// Below this it is written free (−1.41: map_saver's 0.196); between
    /// the two, unknown.
    pub free_log_odds: f32,
}

impl Default for AutoMappingConfig {
    fn default() -> Self {
        Self {
            kind: AutoMappingKind::EkfSlam,
            background: true,
            fix_inflation: 4.0,
            translation_var_per_m: 5e-5,
            heading_var_per_m: 1.25e-3,
            heading_var_per_rad: 1e-3,
            gate: GATE_99_3,
            relocate_after: 5,
            relocate_radius: 0.3,
            add_new_landmarks: true,
            max_landmarks: 256,
            scan_min_travel_m: 0.1,
            scan_min_turn_rad: 0.1,
            hit: 0.85,
            miss: -0.4,
            clamp: 4.0,
            prior_log_odds: 2.0,
            occupied_log_odds: 0.62,
            free_log_odds: -1.41,
        }
    }
}

impl AutoMappingConfig {
    /// Checks the values, each within its range.
    pub fn check(&self) -> Result<(), Invalid> {
        above_zero("fix_inflation", self.fix_inflation, 1e6)?;
        above_zero("translation_var_per_m", self.translation_var_per_m, 100.0)?;
        above_zero("heading_var_per_m", self.heading_var_per_m, 100.0)?;
        above_zero("heading_var_per_rad", self.heading_var_per_rad, 100.0)?;
        above_zero("gate", self.gate, 1e6)?;
        count("relocate_after", self.relocate_after as u64, 0, 1000)?;
        count("max_landmarks", self.max_landmarks as u64, 0, 10_000)?;
        above_zero("relocate_radius", self.relocate_radius, 100.0)?;
        within("scan_min_travel_m", self.scan_min_travel_m, 0.0, 100.0)?;
        within("scan_min_turn_rad", self.scan_min_turn_rad, 0.0, 10.0)?;
        above_zero("hit", f64::from(self.hit), 100.0)?;
        within("miss", f64::from(self.miss), -100.0, 0.0)?;
        if self.miss == 0.0 {
            return Err(Invalid::new("miss", "must be below 0, got 0"));
        }
        above_zero("clamp", f64::from(self.clamp), 100.0)?;
        above_zero("prior_log_odds", f64::from(self.prior_log_odds), 100.0)?;
        let (free, occupied, clamp) = (
            f64::from(self.free_log_odds),
            f64::from(self.occupied_log_odds),
            f64::from(self.clamp),
        );
        within("occupied_log_odds", occupied, -clamp, clamp)?;
        within("free_log_odds", free, -clamp, clamp)?;
        if occupied >= clamp {
            return Err(Invalid::new(
                "occupied_log_odds",
                format!("({occupied}) must be below `clamp` ({clamp}), or no cell is ever written occupied"),
            ));
        }
        if !(free > -clamp && free < occupied) {
            return Err(Invalid::new(
                "free_log_odds",
                format!("({free}) must be above −`clamp` ({clamp}) and below `occupied_log_odds` ({occupied})"),
            ));
        }
        Ok(())
    }
}

/// Why a map could not be built, saved or loaded.
#[derive(Debug, thiserror::Error)]
pub enum AutoMappingError {
    /// A setting is out of its range (a config built in code: the config
    /// file's are checked as they are read).
    #[error("AutoMapping's settings: {0}")]
    Config(Invalid),
    /// The prior grid map is malformed.
    #[error("the grid map: {0}")]
    Grid(#[from] GridError),
    /// The grid map could not be read or written.
    #[error(transparent)]
    GridFile(#[from] MapError),
    /// The object map could not be read or written.
    #[error(transparent)]
    ObjectFile(#[from] ObjectMapError),
    /// The map folder could not be made.
    #[error("{path}: {source}")]
    Folder {
        /// The folder.
        path: std::path::PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// The start pose, its covariance or a prior object is not finite, or
    /// a covariance has a negative variance.
    #[error("the start pose, its covariance and the prior objects must be finite, with no negative variance")]
    NotFinite,
}

/// What a detection did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Observation {
    /// Used, with this squared Mahalanobis distance.
    Applied(f64),
    /// Rejected by the gate.
    Gated(f64),
    /// Initialised (or re-initialised) the landmark from this detection: a
    /// new id, a forgotten landmark, or one found to have moved.
    Initialised,
    /// Not finite, or degenerate (zero range, non-positive variance), or an
    /// unknown id when new landmarks are not added or the filter holds
    /// [`AutoMappingConfig::max_landmarks`] already.
    Ignored,
}

#[derive(Debug, Clone)]
struct Landmark {
    id: u32,
    label: String,
    footprint: Option<Footprint>,
    /// Its x is at this index of the state.
    slot: usize,
    /// Forgotten and not seen since: its state holds no information.
    forgotten: bool,
    /// Map-frame positions of the gated detections in a row, latest last.
    gated: VecDeque<(f64, f64)>,
}

/// The EKF-SLAM filter and the occupancy grid.
#[derive(Debug, Clone)]
pub struct AutoMapping {
    config: AutoMappingConfig,
    mean: DVector<f64>,
    cov: DMatrix<f64>,
    landmarks: Vec<Landmark>,
    index: HashMap<u32, usize>,
    grid: GridMap,
    log_odds: Vec<f32>,
    /// Where the last sweep was traced from; none yet.
    last_traced: Option<Pose2D>,
}

fn finite(values: &[f64]) -> bool {
    values.iter().all(|v| v.is_finite())
}

impl AutoMapping {
    /// Starts at `pose` with `covariance`, from the prior `objects` and the
    /// prior `grid` (a map of unknown cells to map from scratch; its size
    /// and resolution are the mapped area's).
    pub fn new(
        pose: Pose2D,
        covariance: Matrix3<f64>,
        objects: &ObjectMap,
        grid: &GridMap,
        config: AutoMappingConfig,
    ) -> Result<Self, AutoMappingError> {
        config.check().map_err(AutoMappingError::Config)?;
        grid.validate()?;
        // A covariance with a negative variance (a corrupt objects.json, say)
        // is no covariance: every gate and gain built on it is meaningless.
        let variances = |c: &Matrix3<f64>| finite(c.as_slice()) && (0..3).all(|i| c[(i, i)] >= 0.0);
        let ok = finite(&[pose.x, pose.y, pose.theta])
            && variances(&covariance)
            && objects
                .objects
                .iter()
                .all(|o| finite(&[o.pose.x, o.pose.y, o.pose.theta]) && variances(&o.covariance));
        if !ok {
            return Err(AutoMappingError::NotFinite);
        }
        let n = 3 + 3 * objects.objects.len();
        let mut mean = DVector::zeros(n);
        let mut cov = DMatrix::zeros(n, n);
        mean[0] = pose.x;
        mean[1] = pose.y;
        mean[2] = normalize_angle(pose.theta);
        cov.fixed_view_mut::<3, 3>(0, 0)
            .copy_from(&((covariance + covariance.transpose()) * 0.5));
        let mut landmarks = Vec::new();
        let mut index = HashMap::new();
        for o in &objects.objects {
            if index.contains_key(&o.id) {
                continue;
            }
            let slot = 3 + 3 * landmarks.len();
            mean[slot] = o.pose.x;
            mean[slot + 1] = o.pose.y;
            mean[slot + 2] = normalize_angle(o.pose.theta);
            cov.fixed_view_mut::<3, 3>(slot, slot)
                .copy_from(&((o.covariance + o.covariance.transpose()) * 0.5));
            index.insert(o.id, landmarks.len());
            landmarks.push(Landmark {
                id: o.id,
                label: o.label.clone(),
                footprint: o.footprint,
                slot,
                forgotten: false,
                gated: VecDeque::new(),
            });
        }
        let n = 3 + 3 * landmarks.len();
        let mean = mean.rows(0, n).into_owned();
        let mut cov = cov.view((0, 0), (n, n)).into_owned();
        // A joint covariance over exactly these objects replaces the
        // per-object blocks, with the correlations a previous run found.
        if let Some(j) = &objects.joint {
            let unique: std::collections::HashSet<&u32> = j.ids.iter().collect();
            let same = j.ids.len() == landmarks.len()
                && unique.len() == j.ids.len()
                && j.matrix.nrows() == 3 * j.ids.len()
                && j.matrix.ncols() == 3 * j.ids.len()
                && finite(j.matrix.as_slice())
                && j.ids.iter().all(|id| index.contains_key(id));
            if same {
                for (a, ida) in j.ids.iter().enumerate() {
                    for (b, idb) in j.ids.iter().enumerate() {
                        let (sa, sb) = (landmarks[index[ida]].slot, landmarks[index[idb]].slot);
                        let block = j.matrix.fixed_view::<3, 3>(3 * a, 3 * b).into_owned();
                        cov.fixed_view_mut::<3, 3>(sa, sb).copy_from(&block);
                    }
                }
            }
        }
        let log_odds = grid
            .cells
            .iter()
            .map(|&v| prior_log_odds(v, config.prior_log_odds))
            .collect();
        Ok(Self {
            config,
            mean,
            cov,
            landmarks,
            index,
            grid: grid.clone(),
            log_odds,
            last_traced: None,
        })
    }

    /// Starts from the maps a previous run saved in `dir`.
    pub fn load(
        dir: &Path,
        pose: Pose2D,
        covariance: Matrix3<f64>,
        config: AutoMappingConfig,
    ) -> Result<Self, AutoMappingError> {
        let (grid, objects) = load_maps(dir)?;
        Self::new(pose, covariance, &objects, &grid, config)
    }

    /// The robot's pose estimate.
    pub fn pose(&self) -> Pose2D {
        Pose2D::new(self.mean[0], self.mean[1], self.mean[2])
    }

    /// Its covariance.
    pub fn covariance(&self) -> Matrix3<f64> {
        self.cov.fixed_view::<3, 3>(0, 0).into_owned()
    }

    /// A landmark's pose estimate and covariance (the forgotten-variance
    /// diagonal while it is forgotten and not seen again).
    pub fn landmark(&self, id: u32) -> Option<(Pose2D, Matrix3<f64>)> {
        let l = &self.landmarks[*self.index.get(&id)?];
        let s = l.slot;
        let pose = Pose2D::new(self.mean[s], self.mean[s + 1], self.mean[s + 2]);
        Some((pose, self.cov.fixed_view::<3, 3>(s, s).into_owned()))
    }

    /// Drops what the filter knows of landmark `id` (it is known to have
    /// moved): its next detection initialises it afresh. False if unknown.
    pub fn forget(&mut self, id: u32) -> bool {
        let Some(&k) = self.index.get(&id) else {
            return false;
        };
        let s = self.landmarks[k].slot;
        let n = self.mean.len();
        for i in 0..n {
            for j in s..s + 3 {
                self.cov[(i, j)] = 0.0;
                self.cov[(j, i)] = 0.0;
            }
        }
        for j in s..s + 3 {
            self.cov[(j, j)] = FORGOTTEN_VARIANCE;
        }
        let l = &mut self.landmarks[k];
        l.forgotten = true;
        l.gated.clear();
        true
    }

    /// Moves by the odometry increment `delta` (robot frame: forward, left,
    /// turn). Non-finite increments, and increments longer than
    /// [`crate::localizer::MAX_STEP_M`], are ignored.
    pub fn predict(&mut self, delta: Pose2D) {
        if !crate::localizer::plausible_step(delta) {
            return;
        }
        let cfg = &self.config;
        let noise = crate::localizer::MotionNoise {
            translation_var_per_m: cfg.translation_var_per_m,
            heading_var_per_m: cfg.heading_var_per_m,
            heading_var_per_rad: cfg.heading_var_per_rad,
        };
        let (f, g, q) = noise.jacobians(self.mean[2], delta);
        let n = self.mean.len();
        let prr = self.cov.fixed_view::<3, 3>(0, 0).into_owned();
        let new_rr = f * prr * f.transpose() + g * q * g.transpose();
        if n > 3 {
            let prl = f * self.cov.view((0, 3), (3, n - 3));
            self.cov.view_mut((0, 3), (3, n - 3)).copy_from(&prl);
            self.cov
                .view_mut((3, 0), (n - 3, 3))
                .copy_from(&prl.transpose());
        }
        self.cov.fixed_view_mut::<3, 3>(0, 0).copy_from(&new_rr);
        let p = self.pose().compose(&delta);
        self.mean[0] = p.x;
        self.mean[1] = p.y;
        self.mean[2] = p.theta;
    }

    /// Corrects with one detection.
    pub fn observe(&mut self, d: &ObjectDetection) -> Observation {
        let ok = finite(&[d.range, d.bearing, d.relative_yaw])
            && d.range > 1e-3
            && d.variance.iter().all(|v| *v > 0.0 && v.is_finite());
        if !ok {
            return Observation::Ignored;
        }
        let r_noise =
            Matrix3::from_diagonal(&Vector3::new(d.variance[0], d.variance[1], d.variance[2]));
        let Some(&k) = self.index.get(&d.id) else {
            if !self.config.add_new_landmarks || self.landmarks.len() >= self.config.max_landmarks {
                return Observation::Ignored;
            }
            self.add_landmark(d);
            return self.initialise(self.landmarks.len() - 1, d, &r_noise);
        };
        if self.landmarks[k].forgotten {
            return self.initialise(k, d, &r_noise);
        }
        let s = self.landmarks[k].slot;
        let (x, y, th) = (self.mean[0], self.mean[1], self.mean[2]);
        let (dx, dy) = (self.mean[s] - x, self.mean[s + 1] - y);
        let q = dx * dx + dy * dy;
        if q < 1e-12 {
            return Observation::Ignored;
        }
        let r = q.sqrt();
        let nu = Vector3::new(
            d.range - r,
            normalize_angle(d.bearing - (dy.atan2(dx) - th)),
            normalize_angle(d.relative_yaw - (self.mean[s + 2] - th)),
        );
        // ∂h/∂(robot x, y, θ, landmark x, y, θ).
        #[rustfmt::skip]
        let h = Matrix3x6::new(
            -dx / r, -dy / r, 0.0, dx / r, dy / r, 0.0,
            dy / q, -dx / q, -1.0, -dy / q, dx / q, 0.0,
            0.0, 0.0, -1.0, 0.0, 0.0, 1.0,
        );
        let idx = [0, 1, 2, s, s + 1, s + 2];
        let n = self.mean.len();
        // Σ·Hᵀ touches only six columns of Σ.
        let mut pht = DMatrix::zeros(n, 3);
        for i in 0..n {
            for a in 0..3 {
                let mut v = 0.0;
                for (b, &j) in idx.iter().enumerate() {
                    v += self.cov[(i, j)] * h[(a, b)];
                }
                pht[(i, a)] = v;
            }
        }
        let mut hpht = Matrix3::zeros();
        for a in 0..3 {
            for c in 0..3 {
                let mut v = 0.0;
                for (b, &j) in idx.iter().enumerate() {
                    v += h[(a, b)] * pht[(j, c)];
                }
                hpht[(a, c)] = v;
            }
        }
        let sm = hpht + r_noise;
        let Some(s_inv) = sm.try_inverse() else {
            return Observation::Ignored;
        };
        let d2 = (nu.transpose() * s_inv * nu)[(0, 0)];
        if !d2.is_finite() {
            return Observation::Ignored;
        }
        if d2 > self.config.gate {
            return self.gated(k, d, &r_noise, d2);
        }
        self.landmarks[k].gated.clear();
        // Symmetric, so that K·(Σ·Hᵀ)ᵀ = (Σ·Hᵀ)·S⁻¹·(Σ·Hᵀ)ᵀ is exactly so.
        let s_inv = (s_inv + s_inv.transpose()) * 0.5;
        let s_inv = DMatrix::from_column_slice(3, 3, s_inv.as_slice());
        let gain = &pht * &s_inv;
        let nu_d = DVector::from_column_slice(nu.as_slice());
        self.mean += &gain * nu_d;
        self.wrap_angles();
        // Σ − K·S·Kᵀ = Σ − K·(Σ·Hᵀ)ᵀ, in place: one triangle, mirrored.
        for j in 0..n {
            let (p0, p1, p2) = (pht[(j, 0)], pht[(j, 1)], pht[(j, 2)]);
            for i in 0..=j {
                let v = gain[(i, 0)] * p0 + gain[(i, 1)] * p1 + gain[(i, 2)] * p2;
                let c = self.cov[(i, j)] - v;
                self.cov[(i, j)] = c;
                self.cov[(j, i)] = c;
            }
        }
        Observation::Applied(d2)
    }

    /// Fuses an absolute fix of the robot's pose (the Localizer's estimate
    /// from the lidar, say) with its covariance: where the camera sees no
    /// landmark it trusts, the map still lines up with the walls. The fix
    /// shares the odometry the filter predicted with, so its covariance is
    /// taken `fix_inflation` times wider than given. Gated at χ²₃(0.99)
    /// like a detection.
    pub fn observe_pose(&mut self, pose: Pose2D, covariance: &Matrix3<f64>) -> Observation {
        if !finite(&[pose.x, pose.y, pose.theta]) || !covariance.iter().all(|v| v.is_finite()) {
            return Observation::Ignored;
        }
        let n = self.mean.len();
        let r_noise = covariance * self.config.fix_inflation;
        let nu = Vector3::new(
            pose.x - self.mean[0],
            pose.y - self.mean[1],
            normalize_angle(pose.theta - self.mean[2]),
        );
        let mut hpht = Matrix3::zeros();
        for a in 0..3 {
            for c in 0..3 {
                hpht[(a, c)] = self.cov[(a, c)];
            }
        }
        let Some(s_inv) = (hpht + r_noise).try_inverse() else {
            return Observation::Ignored;
        };
        let d2 = (nu.transpose() * s_inv * nu)[(0, 0)];
        if !d2.is_finite() {
            return Observation::Ignored;
        }
        if d2 > self.config.gate {
            return Observation::Gated(d2);
        }
        let s_inv = (s_inv + s_inv.transpose()) * 0.5;
        let pht = self.cov.columns(0, 3).into_owned();
        let gain = &pht * DMatrix::from_column_slice(3, 3, s_inv.as_slice());
        self.mean += &gain * DVector::from_column_slice(nu.as_slice());
        self.wrap_angles();
        for j in 0..n {
            let (p0, p1, p2) = (pht[(j, 0)], pht[(j, 1)], pht[(j, 2)]);
            for i in 0..=j {
                let v = gain[(i, 0)] * p0 + gain[(i, 1)] * p1 + gain[(i, 2)] * p2;
                let c = self.cov[(i, j)] - v;
                self.cov[(i, j)] = c;
                self.cov[(j, i)] = c;
            }
        }
        Observation::Applied(d2)
    }

    /// A gated detection of landmark `k`: counted, and after enough in a
    /// row at one place the landmark is taken to have moved there.
    fn gated(&mut self, k: usize, d: &ObjectDetection, r: &Matrix3<f64>, d2: f64) -> Observation {
        let cfg = self.config;
        if cfg.relocate_after == 0 {
            return Observation::Gated(d2);
        }
        let a = self.mean[2] + d.bearing;
        let seen = (
            self.mean[0] + d.range * a.cos(),
            self.mean[1] + d.range * a.sin(),
        );
        let l = &mut self.landmarks[k];
        l.gated.push_back(seen);
        while l.gated.len() > cfg.relocate_after {
            l.gated.pop_front();
        }
        if l.gated.len() < cfg.relocate_after {
            return Observation::Gated(d2);
        }
        let m = l.gated.len() as f64;
        let (mx, my) = l
            .gated
            .iter()
            .fold((0.0, 0.0), |(sx, sy), (x, y)| (sx + x / m, sy + y / m));
        let agree = l
            .gated
            .iter()
            .all(|(x, y)| (x - mx).hypot(y - my) <= cfg.relocate_radius);
        if !agree {
            return Observation::Gated(d2);
        }
        let id = l.id;
        self.forget(id);
        self.initialise(k, d, r)
    }

    /// Appends a landmark for a new id, forgotten until initialised.
    fn add_landmark(&mut self, d: &ObjectDetection) {
        let n = self.mean.len();
        let mut mean = DVector::zeros(n + 3);
        mean.rows_mut(0, n).copy_from(&self.mean);
        let mut cov = DMatrix::zeros(n + 3, n + 3);
        cov.view_mut((0, 0), (n, n)).copy_from(&self.cov);
        self.mean = mean;
        self.cov = cov;
        self.index.insert(d.id, self.landmarks.len());
        self.landmarks.push(Landmark {
            id: d.id,
            label: d.label.clone(),
            footprint: None,
            slot: n,
            forgotten: true,
            gated: VecDeque::new(),
        });
    }

    /// Sets landmark `k` from detection `d` by the inverse observation
    /// model: its mean where the detection puts it, its covariance from the
    /// robot's and the detection's, and its correlation with everything
    /// else through the robot's.
    fn initialise(&mut self, k: usize, d: &ObjectDetection, r: &Matrix3<f64>) -> Observation {
        let s = self.landmarks[k].slot;
        let th = self.mean[2];
        let a = th + d.bearing;
        let (sa, ca) = a.sin_cos();
        self.mean[s] = self.mean[0] + d.range * ca;
        self.mean[s + 1] = self.mean[1] + d.range * sa;
        self.mean[s + 2] = normalize_angle(th + d.relative_yaw);
        let gr = Matrix3::new(
            1.0,
            0.0,
            -d.range * sa,
            0.0,
            1.0,
            d.range * ca,
            0.0,
            0.0,
            1.0,
        );
        let gz = Matrix3::new(ca, -d.range * sa, 0.0, sa, d.range * ca, 0.0, 0.0, 0.0, 1.0);
        let n = self.mean.len();
        let grd = DMatrix::from_column_slice(3, 3, gr.as_slice());
        // Rows of the landmark: G_r · Σ(robot, ·).
        let mut rows = &grd * self.cov.view((0, 0), (3, n));
        let prr = self.cov.fixed_view::<3, 3>(0, 0).into_owned();
        let pll = gr * prr * gr.transpose() + gz * r * gz.transpose();
        rows.view_mut((0, s), (3, 3))
            .copy_from(&DMatrix::from_column_slice(3, 3, pll.as_slice()));
        self.cov.view_mut((s, 0), (3, n)).copy_from(&rows);
        self.cov
            .view_mut((0, s), (n, 3))
            .copy_from(&rows.transpose());
        let l = &mut self.landmarks[k];
        l.forgotten = false;
        l.gated.clear();
        Observation::Initialised
    }

    fn wrap_angles(&mut self) {
        self.mean[2] = normalize_angle(self.mean[2]);
        for l in &self.landmarks {
            self.mean[l.slot + 2] = normalize_angle(self.mean[l.slot + 2]);
        }
    }

    /// Adds a lidar sweep taken at the current pose estimate to the grid
    /// map. Beams that returned nothing clear space to the range limit;
    /// dropouts (NaN) and ranges below the minimum add nothing. A sweep that
    /// is not [well formed](crate::sweep::well_formed) adds nothing, and one
    /// of more than [`crate::sweep::MAX_BEAMS`] beams is read decimated.
    pub fn integrate_scan(&mut self, scan: &LaserScan) {
        let pose = self.pose();
        if !(finite(&[pose.x, pose.y, pose.theta]) && crate::sweep::well_formed(scan)) {
            return;
        }
        if let Some(last) = self.last_traced {
            let turned = normalize_angle(pose.theta - last.theta).abs();
            if last.distance(&pose) < self.config.scan_min_travel_m
                && turned < self.config.scan_min_turn_rad
            {
                return;
            }
        }
        self.last_traced = Some(pose);
        let cfg = self.config;
        let (grid, log_odds) = (&self.grid, &mut self.log_odds);
        let add = |log_odds: &mut [f32], i: usize, delta: f32| {
            log_odds[i] = (log_odds[i] + delta).clamp(-cfg.clamp, cfg.clamp);
        };
        // In grid units: the pose once per sweep, and each beam's end.
        let o = grid.to_grid(pose.x, pose.y);
        let heading = pose.theta - grid.origin.theta;
        let cells_per_m = 1.0 / grid.resolution;
        for (k, range) in crate::sweep::beams(scan, 1) {
            if range.is_nan() || range < scan.range_min {
                continue;
            }
            let hit = range < scan.range_max;
            let reach = if hit { range } else { scan.range_max };
            let (uy, ux) = interfaces::geometry::sin_cos(heading + scan.bearing(k));
            let along = reach * cells_per_m;
            let end = (o.0 + along * ux, o.1 + along * uy);
            // A return is where a surface begins: the cell hit lies just
            // beyond it along the beam.
            let end_cell = if hit {
                let past = along + 0.5;
                grid.grid_cell((o.0 + past * ux, o.1 + past * uy))
            } else {
                None
            };
            grid.walk_segment(o, end, |cell, i| {
                if Some(cell) != end_cell {
                    add(log_odds, i, cfg.miss);
                }
            });
            if let Some((c, r)) = end_cell {
                add(log_odds, r * grid.width + c, cfg.hit);
            }
        }
    }

    /// The object map: every landmark's pose and covariance, and their
    /// joint covariance.
    pub fn object_map(&self) -> ObjectMap {
        let mut objects = Vec::with_capacity(self.landmarks.len());
        let m = 3 * self.landmarks.len();
        let mut joint = DMatrix::zeros(m, m);
        for (a, la) in self.landmarks.iter().enumerate() {
            let s = la.slot;
            objects.push(MapObject {
                id: la.id,
                label: la.label.clone(),
                pose: Pose2D::new(self.mean[s], self.mean[s + 1], self.mean[s + 2]),
                covariance: self.cov.fixed_view::<3, 3>(s, s).into_owned(),
                footprint: la.footprint,
            });
            for (b, lb) in self.landmarks.iter().enumerate() {
                joint
                    .view_mut((3 * a, 3 * b), (3, 3))
                    .copy_from(&self.cov.view((s, lb.slot), (3, 3)));
            }
        }
        ObjectMap {
            objects,
            joint: Some(JointCovariance {
                ids: self.landmarks.iter().map(|l| l.id).collect(),
                matrix: joint,
            }),
        }
    }

    /// The grid map: occupied above
    /// [`AutoMappingConfig::occupied_log_odds`], free below
    /// [`AutoMappingConfig::free_log_odds`], unknown between.
    pub fn grid_map(&self) -> GridMap {
        let mut g = self.grid.clone();
        for (v, &l) in g.cells.iter_mut().zip(&self.log_odds) {
            *v = if l > self.config.occupied_log_odds {
                OCCUPIED
            } else if l < self.config.free_log_odds {
                FREE
            } else {
                UNKNOWN
            };
        }
        g
    }

    /// Writes the grid map (`map.yaml` and `map.pgm`, trinary) and the
    /// object map (`objects.json`) into `dir`, made if need be. Each file
    /// is replaced atomically.
    pub fn save(&self, dir: &Path) -> Result<(), AutoMappingError> {
        std::fs::create_dir_all(dir).map_err(|source| AutoMappingError::Folder {
            path: dir.to_path_buf(),
            source,
        })?;
        map_server::save(&self.grid_map(), &dir.join(GRID_FILE), MapMode::Trinary)?;
        self.object_map().save(&dir.join(OBJECTS_FILE))?;
        Ok(())
    }
}

/// The grid map and object map [`AutoMapping::save`] wrote into `dir`.
pub fn load_maps(dir: &Path) -> Result<(GridMap, ObjectMap), AutoMappingError> {
    let (grid, _) = map_server::load(&dir.join(GRID_FILE))?;
    let objects = ObjectMap::load(&dir.join(OBJECTS_FILE))?;
    Ok((grid, objects))
}

/// The log-odds a prior cell starts at: its occupancy's, within ±`prior`.
fn prior_log_odds(v: i8, prior: f32) -> f32 {
    if v == UNKNOWN {
        return 0.0;
    }
    let p = f32::from(v.clamp(0, 100)) / 100.0;
    if p <= 0.0 {
        -prior
    } else if p >= 1.0 {
        prior
    } else {
        (p / (1.0 - p)).ln().clamp(-prior, prior)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;
    use std::path::PathBuf;
    use std::time::Duration;

    fn office() -> GridMap {
        let yaml = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../config/maps/office.yaml");
        map_server::load(&yaml).expect("the office map loads").0
    }

    fn gauss(rng: &mut ChaCha8Rng, sd: f64) -> f64 {
        let (u, v): (f64, f64) = (rng.gen_range(1e-12..1.0), rng.gen());
        sd * (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
    }

    /// The simulator's default camera: σ 2 cm, 0.01 rad, 0.02 rad.
    const VAR: [f64; 3] = [0.02 * 0.02, 0.01 * 0.01, 0.02 * 0.02];

    /// Four landmarks along the south corridor, as the bench's.
    fn landmarks() -> Vec<(u32, Pose2D)> {
        vec![
            (1, Pose2D::new(8.0, 4.25, 0.0)),
            (2, Pose2D::new(12.0, 5.7, 0.0)),
            (3, Pose2D::new(17.0, 4.4, 0.0)),
            (4, Pose2D::new(22.0, 5.75, 0.0)),
        ]
    }

    /// Where landmark 3 really is: 1.0 m from its mapped pose, turned.
    const MOVED: Pose2D = Pose2D {
        x: 17.9,
        y: 4.83,
        theta: 0.3,
    };

    fn prior() -> ObjectMap {
        let mut m = ObjectMap::default();
        for (id, pose) in landmarks() {
            m.upsert(MapObject {
                id,
                label: format!("object {id}"),
                pose,
                covariance: Matrix3::identity() * 1e-4,
                footprint: Some(Footprint::Disc { radius: 0.2 }),
            });
        }
        m
    }

    /// The camera's detections from `truth`: 90° field of view, 6 m, 5%
    /// missed, with the camera's noise.
    fn detect(
        truth: Pose2D,
        world: &[(u32, Pose2D)],
        rng: &mut ChaCha8Rng,
    ) -> Vec<ObjectDetection> {
        let mut out = Vec::new();
        for &(id, l) in world {
            let (dx, dy) = (l.x - truth.x, l.y - truth.y);
            let bearing = normalize_angle(dy.atan2(dx) - truth.theta);
            if dx.hypot(dy) > 6.0 || bearing.abs() > std::f64::consts::FRAC_PI_4 {
                continue;
            }
            if rng.gen::<f64>() < 0.05 {
                continue;
            }
            out.push(ObjectDetection {
                id,
                label: format!("object {id}"),
                range: dx.hypot(dy) + gauss(rng, VAR[0].sqrt()),
                bearing: normalize_angle(bearing + gauss(rng, VAR[1].sqrt())),
                relative_yaw: normalize_angle(l.theta - truth.theta + gauss(rng, VAR[2].sqrt())),
                variance: VAR,
            });
        }
        out
    }

    /// The simulator's default odometry noise on a true increment.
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

    /// 3 cm a step (one camera frame at 0.3 m/s) east along the south
    /// corridor from (5, 5) to (24, 5), weaving gently.
    fn route() -> Vec<Pose2D> {
        (0..633)
            .map(|k| Pose2D::new(0.03, 0.0, 0.004 * (f64::from(k) / 25.0).cos()))
            .collect()
    }

    struct Outcome {
        slam: AutoMapping,
        truth: Pose2D,
        /// Robot-pose NEES every step.
        nees: Vec<f64>,
        gated: usize,
    }

    fn drive(seed: u64, config: AutoMappingConfig, forget: bool) -> Outcome {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let start = Pose2D::new(5.0, 5.0, 0.0);
        let p0 = Matrix3::identity() * 1e-4;
        let mut truth = Pose2D::new(
            start.x + gauss(&mut rng, 0.01),
            start.y + gauss(&mut rng, 0.01),
            gauss(&mut rng, 0.01),
        );
        let mut slam =
            AutoMapping::new(start, p0, &prior(), &office(), config).expect("a valid prior");
        if forget {
            assert!(slam.forget(3));
        }
        // The true landmarks are a draw from the prior's 1 cm (a map is
        // never exact), but for the one that moved.
        let world: Vec<(u32, Pose2D)> = landmarks()
            .into_iter()
            .map(|(id, p)| {
                let sd = 1e-4f64.sqrt();
                let drawn = Pose2D::new(
                    p.x + gauss(&mut rng, sd),
                    p.y + gauss(&mut rng, sd),
                    p.theta + gauss(&mut rng, sd),
                );
                (id, if id == 3 { MOVED } else { drawn })
            })
            .collect();
        let (mut nees, mut gated) = (Vec::new(), 0);
        for step in route() {
            truth = truth.compose(&step);
            slam.predict(odometry(step, &mut rng));
            for d in detect(truth, &world, &mut rng) {
                if let Observation::Gated(_) = slam.observe(&d) {
                    gated += 1;
                }
            }
            let p = slam.pose();
            let e = Vector3::new(
                p.x - truth.x,
                p.y - truth.y,
                normalize_angle(p.theta - truth.theta),
            );
            let c = slam.covariance();
            nees.push(
                c.try_inverse()
                    .map_or(f64::INFINITY, |i| (e.transpose() * i * e)[(0, 0)]),
            );
        }
        Outcome {
            slam,
            truth,
            nees,
            gated,
        }
    }

    fn landmark_error(slam: &AutoMapping, id: u32, truth: Pose2D) -> (f64, f64, Matrix3<f64>) {
        let (p, c) = slam.landmark(id).expect("a landmark");
        let e = Vector3::new(
            p.x - truth.x,
            p.y - truth.y,
            normalize_angle(p.theta - truth.theta),
        );
        let nees = c
            .try_inverse()
            .map_or(f64::INFINITY, |i| (e.transpose() * i * e)[(0, 0)]);
        (p.distance(&truth), nees, c)
    }

    #[test]
    fn a_forgotten_landmark_is_re_estimated_at_its_new_pose() {
        for seed in 0..5 {
            let o = drive(seed, AutoMappingConfig::default(), true);
            // Measured: 0.4 to 1.6 cm off, with σ of about 1 cm.
            let (e, _, c) = landmark_error(&o.slam, 3, MOVED);
            assert!(e < 0.15, "seed {seed}: {e:.3} m from its new pose");
            assert!(
                c[(0, 0)].sqrt() < 0.05 && c[(1, 1)].sqrt() < 0.05 && c[(2, 2)].sqrt() < 0.05,
                "seed {seed}: {c}"
            );
            // The others stay where they were.
            for (id, pose) in landmarks().into_iter().filter(|l| l.0 != 3) {
                assert!(
                    landmark_error(&o.slam, id, pose).0 < 0.05,
                    "seed {seed} id {id}"
                );
            }
            // The last 3 m see no landmark: the robot's error grows, but
            // stays within its covariance (χ²₃ at 0.999).
            let last = o.nees[o.nees.len() - 1];
            assert!(last < 16.27, "seed {seed}: robot NEES {last:.1}");
        }
    }

    #[test]
    fn a_landmark_gated_at_one_new_place_is_relocated_without_being_told() {
        // Measured: relocated after 6 to 9 gated detections (5 that agree),
        // then as good as when told.
        for seed in 0..5 {
            let o = drive(seed, AutoMappingConfig::default(), false);
            let (e, _, c) = landmark_error(&o.slam, 3, MOVED);
            assert!(e < 0.15, "seed {seed}: {e:.3} m");
            assert!(c[(0, 0)].sqrt() < 0.05 && c[(1, 1)].sqrt() < 0.05, "{c}");
        }
        // Never relocating, the gate keeps the landmark at its mapped pose
        // and the map is not pulled: every detection of it is rejected.
        let o = drive(
            0,
            AutoMappingConfig {
                relocate_after: 0,
                ..AutoMappingConfig::default()
            },
            false,
        );
        let (old, _, _) = landmark_error(&o.slam, 3, landmarks()[2].1);
        assert!(old < 0.02, "{old}");
        assert!(o.gated > 50, "{}", o.gated);
        assert!(o.slam.pose().distance(&o.truth) < 0.1);
    }

    #[test]
    fn the_filter_is_consistent_over_seeded_runs() {
        // Robot NEES (3 degrees of freedom) averaged over 30 runs at 12
        // checkpoints: χ²(90)/30 has a 95% interval of [2.24, 3.86].
        // Measured: 2.2 to 3.7, one checkpoint (the first, 1.5 m in)
        // below; the moved landmark's NEES at the end averages 3.5.
        let runs: Vec<Outcome> = (0..30)
            .map(|s| drive(100 + s, AutoMappingConfig::default(), true))
            .collect();
        let mut outside = 0;
        for t in (52..633).step_by(50) {
            let mean = runs.iter().map(|r| r.nees[t]).sum::<f64>() / runs.len() as f64;
            if !(2.24..=3.86).contains(&mean) {
                outside += 1;
            }
        }
        let l3: Vec<f64> = runs
            .iter()
            .map(|r| landmark_error(&r.slam, 3, MOVED).1)
            .collect();
        let l3_mean = l3.iter().sum::<f64>() / l3.len() as f64;
        assert!(outside <= 2, "{outside} of 12 checkpoints outside");
        assert!(
            (2.24..=3.86).contains(&l3_mean),
            "landmark NEES {l3_mean:.2}"
        );
    }

    fn slam() -> AutoMapping {
        AutoMapping::new(
            Pose2D::new(10.0, 5.0, 0.0),
            Matrix3::identity() * 1e-4,
            &prior(),
            &office(),
            AutoMappingConfig::default(),
        )
        .expect("a valid prior")
    }

    #[test]
    fn a_sweep_of_a_million_beams_is_mapped_decimated_within_its_deadline() {
        let mut m = slam();
        let n = 1_000_000;
        let scan = LaserScan {
            stamp: Duration::ZERO,
            angle_min: -std::f64::consts::PI,
            angle_increment: std::f64::consts::TAU / n as f64,
            range_min: 0.05,
            range_max: 12.0,
            ranges: vec![12.0; n],
        };
        let t = std::time::Instant::now();
        m.integrate_scan(&scan);
        // Every beam traced before: seconds, against the shell's 2 s deadline.
        assert!(
            t.elapsed() < std::time::Duration::from_millis(200),
            "{:?}",
            t.elapsed()
        );
        // A negative minimum range is not a sweep: nothing changes.
        let before = m.log_odds.clone();
        m.integrate_scan(&LaserScan {
            range_min: -1.0,
            ranges: vec![-0.5; 360],
            ..scan
        });
        assert_eq!(m.log_odds, before);
    }

    #[test]
    fn an_odometry_step_of_1e300_metres_or_a_prior_with_a_negative_variance_is_refused() {
        let mut m = slam();
        let (mean, cov) = (m.mean.clone(), m.cov.clone());
        m.predict(Pose2D::new(1e300, 0.0, 0.0));
        assert_eq!((&m.mean, &m.cov), (&mean, &cov));
        let mut corrupt = prior();
        corrupt.objects[1].covariance[(0, 0)] = -5.0;
        let r = AutoMapping::new(
            Pose2D::new(10.0, 5.0, 0.0),
            Matrix3::identity() * 1e-4,
            &corrupt,
            &office(),
            AutoMappingConfig::default(),
        );
        assert!(matches!(r, Err(AutoMappingError::NotFinite)));
    }

    #[test]
    fn detections_of_thousands_of_new_ids_stop_adding_landmarks_at_the_cap() {
        let mut m = slam();
        let cap = AutoMappingConfig::default().max_landmarks;
        let d = ObjectDetection {
            id: 1000,
            label: "phantom".into(),
            range: 1.5,
            bearing: 0.2,
            relative_yaw: 0.0,
            variance: VAR,
        };
        let t = std::time::Instant::now();
        let mut added = 0;
        for id in 1000..4000 {
            if m.observe(&ObjectDetection { id, ..d.clone() }) == Observation::Initialised {
                added += 1;
            }
        }
        // The prior's four, and new ones up to the cap; 516 s uncapped.
        assert_eq!(added, cap - 4);
        assert_eq!(m.object_map().objects.len(), cap);
        assert_eq!(m.mean.len(), 3 + 3 * cap);
        assert!(
            t.elapsed() < std::time::Duration::from_secs(10),
            "{:?}",
            t.elapsed()
        );
        // Known ids are still corrected.
        let known = ObjectDetection { id: 1001, ..d };
        assert!(matches!(
            m.observe(&known),
            Observation::Applied(_) | Observation::Gated(_)
        ));
    }

    #[test]
    fn a_pose_fix_pulls_a_drifted_robot_back_and_a_wild_one_is_gated() {
        let mut m = slam();
        let truth = m.pose();
        // Drive a metre with odometry that says 1.1 m: the pose drifts.
        m.predict(Pose2D::new(1.1, 0.0, 0.0));
        let drifted = m.pose();
        let before = m.covariance();
        let fix = Pose2D::new(truth.x + 1.0, truth.y, truth.theta);
        let tight = Matrix3::from_diagonal(&Vector3::new(1e-3, 1e-3, 1e-3));
        assert!(matches!(
            m.observe_pose(fix, &tight),
            Observation::Applied(_)
        ));
        let after = m.pose();
        assert!(
            (after.x - fix.x).abs() < (drifted.x - fix.x).abs(),
            "{after:?}"
        );
        assert!(m.covariance()[(0, 0)] < before[(0, 0)]);
        // Ten metres off with a tight covariance: the fix disagrees, gated.
        let wild = Pose2D::new(after.x + 10.0, after.y, after.theta);
        assert!(matches!(
            m.observe_pose(wild, &tight),
            Observation::Gated(_)
        ));
        assert_eq!(m.pose(), after);
        let nan = Pose2D::new(f64::NAN, 0.0, 0.0);
        assert_eq!(m.observe_pose(nan, &tight), Observation::Ignored);
    }

    #[test]
    fn bad_detections_are_ignored_and_change_nothing() {
        let mut m = slam();
        // Landmark 2 at (12, 5.7), seen from (10, 5).
        let good = ObjectDetection {
            id: 2,
            label: "object 2".into(),
            range: 2.0f64.hypot(0.7),
            bearing: 0.7f64.atan2(2.0),
            relative_yaw: 0.0,
            variance: VAR,
        };
        let (mean, cov) = (m.mean.clone(), m.cov.clone());
        let bad = [
            ObjectDetection {
                range: f64::NAN,
                ..good.clone()
            },
            ObjectDetection {
                bearing: f64::INFINITY,
                ..good.clone()
            },
            ObjectDetection {
                relative_yaw: f64::NAN,
                ..good.clone()
            },
            ObjectDetection {
                range: -1.0,
                ..good.clone()
            },
            ObjectDetection {
                range: 0.0,
                ..good.clone()
            },
            ObjectDetection {
                variance: [0.0, 1e-4, 1e-4],
                ..good.clone()
            },
            ObjectDetection {
                variance: [f64::NAN, 1e-4, 1e-4],
                ..good.clone()
            },
            ObjectDetection {
                variance: [4e-4, f64::INFINITY, 1e-4],
                ..good.clone()
            },
            ObjectDetection {
                variance: [4e-4, 1e-4, -1.0],
                ..good.clone()
            },
        ];
        for d in &bad {
            assert_eq!(m.observe(d), Observation::Ignored, "{d:?}");
        }
        m.predict(Pose2D {
            x: f64::NAN,
            y: 0.0,
            theta: 0.0,
        });
        m.predict(Pose2D::new(0.0, f64::INFINITY, 0.0));
        // A detection 2 m off, or a phantom with another object's id, is
        // gated; fewer than `relocate_after` of them move nothing.
        let far = ObjectDetection {
            range: good.range + 2.0,
            ..good.clone()
        };
        let wrong = ObjectDetection {
            id: 4,
            ..good.clone()
        };
        assert!(matches!(m.observe(&far), Observation::Gated(_)));
        assert!(matches!(m.observe(&wrong), Observation::Gated(_)));
        assert_eq!((&m.mean, &m.cov), (&mean, &cov), "the state is untouched");
        // Unknown ids are ignored when new landmarks are not wanted, and
        // become landmarks when they are.
        let new = ObjectDetection {
            id: 9,
            ..good.clone()
        };
        let mut strict = slam();
        strict.config.add_new_landmarks = false;
        assert_eq!(strict.observe(&new), Observation::Ignored);
        assert_eq!(m.observe(&new), Observation::Initialised);
        let (p, c) = m.landmark(9).expect("added");
        assert!(p.distance(&Pose2D::new(12.0, 5.7, 0.0)) < 1e-9);
        assert!(c[(0, 0)] > 1e-4 && c.iter().all(|v| v.is_finite()));
        // A good detection after all that is used.
        assert!(matches!(m.observe(&good), Observation::Applied(_)));
        assert!(m.mean.iter().chain(m.cov.iter()).all(|v| v.is_finite()));
        assert!(!m.forget(77));
    }

    /// A 360-beam, 12 m sweep of `world` from `pose`, with discs `(x, y,
    /// r)` standing in it and 1 cm of noise.
    fn sweep(
        world: &GridMap,
        pose: Pose2D,
        discs: &[(f64, f64, f64)],
        rng: &mut ChaCha8Rng,
    ) -> LaserScan {
        let n = 360;
        let inc = std::f64::consts::TAU / n as f64;
        let ranges = (0..n)
            .map(|k| {
                let a = pose.theta - std::f64::consts::PI + inc * k as f64;
                let wall = world
                    .raycast(pose.x, pose.y, a, 12.0, 50)
                    .unwrap_or(f64::INFINITY);
                let disc = discs
                    .iter()
                    .filter_map(|&(x, y, r)| {
                        let (dx, dy) = (pose.x - x, pose.y - y);
                        let (ux, uy) = (a.cos(), a.sin());
                        let b = dx * ux + dy * uy;
                        let disc = b * b - (dx * dx + dy * dy - r * r);
                        (disc >= 0.0).then(|| -b - disc.sqrt()).filter(|t| *t > 0.0)
                    })
                    .fold(f64::INFINITY, f64::min);
                let r = wall.min(disc);
                if r.is_finite() {
                    r + gauss(rng, 0.01)
                } else {
                    r
                }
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

    /// Occupied cells of `g` within `radius` of `(x, y)`.
    fn occupied_near(g: &GridMap, (x, y): (f64, f64), radius: f64) -> usize {
        (0..g.height)
            .flat_map(|r| (0..g.width).map(move |c| (c, r)))
            .filter(|&cell| {
                let (cx, cy) = g.cell_to_world(cell);
                (cx - x).hypot(cy - y) <= radius && g.get(cell) == Some(OCCUPIED)
            })
            .count()
    }

    /// Stamps a disc into the grid as occupied.
    fn with_disc(g: &GridMap, (x, y, r): (f64, f64, f64)) -> GridMap {
        let mut g = g.clone();
        for row in 0..g.height {
            for col in 0..g.width {
                let (cx, cy) = g.cell_to_world((col, row));
                if (cx - x).hypot(cy - y) <= r {
                    g.set((col, row), OCCUPIED);
                }
            }
        }
        g
    }

    #[test]
    fn the_grid_map_follows_a_moved_object_and_maps_the_unknown() {
        let old = (17.0, 4.6, 0.2);
        let new = (17.9, 5.4, 0.2);
        // The prior has the object at its old place; the world at its new.
        let prior_grid = with_disc(&office(), old);
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let mut m = AutoMapping::new(
            Pose2D::new(14.0, 5.0, 0.0),
            Matrix3::identity() * 1e-6,
            &ObjectMap::default(),
            &prior_grid,
            AutoMappingConfig::default(),
        )
        .expect("a valid prior");
        let mut truth = Pose2D::new(14.0, 5.0, 0.0);
        let step = Pose2D::new(0.03, 0.0, 0.0);
        for _ in 0..250 {
            truth = truth.compose(&step);
            m.predict(step);
            m.integrate_scan(&sweep(&office(), truth, &[new], &mut rng));
        }
        let g = m.grid_map();
        assert!(occupied_near(&prior_grid, (old.0, old.1), 0.2) > 40);
        assert_eq!(
            occupied_near(&g, (old.0, old.1), 0.2),
            0,
            "the old place is cleared"
        );
        assert!(
            occupied_near(&g, (new.0, new.1), 0.25) >= 12,
            "the new place is marked"
        );
        // The walls the robot saw stay occupied.
        assert_eq!(
            g.get(g.world_to_cell(16.0, 3.98).expect("on the map")),
            Some(OCCUPIED)
        );

        // From an unknown map, the corridor comes out as the office has it.
        let truth_grid = office();
        let blank = GridMap::unknown(truth_grid.width, truth_grid.height, 0.05, truth_grid.origin);
        let mut m = AutoMapping::new(
            Pose2D::new(5.0, 5.0, 0.0),
            Matrix3::identity() * 1e-6,
            &ObjectMap::default(),
            &blank,
            AutoMappingConfig::default(),
        )
        .expect("a valid prior");
        let mut truth = Pose2D::new(5.0, 5.0, 0.0);
        for _ in 0..600 {
            truth = truth.compose(&step);
            m.predict(step);
            m.integrate_scan(&sweep(&truth_grid, truth, &[], &mut rng));
        }
        let g = m.grid_map();
        let (mut known, mut agree) = (0, 0);
        // The corridor and its walls, x 5–23 m, y 3.9–6.1 m.
        for row in 78..122 {
            for col in 100..460 {
                let v = g.get((col, row));
                if v == Some(UNKNOWN) {
                    continue;
                }
                known += 1;
                let occ = |v: Option<i8>| v.is_some_and(|v| v > 50);
                if occ(v) == occ(truth_grid.get((col, row))) {
                    agree += 1;
                }
            }
        }
        // Measured: 90% of the cells known, all but one of them right.
        assert!(known > 44 * 360 * 85 / 100, "{known} cells known");
        assert!(agree as f64 / known as f64 > 0.97, "{agree} of {known}");
    }

    #[test]
    fn a_robot_standing_still_traces_its_sweep_into_the_grid_once() {
        let mut m = slam();
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let at = m.pose();
        m.integrate_scan(&sweep(&office(), at, &[], &mut rng));
        let traced = m.log_odds.clone();
        // Standing still: the same place again adds nothing.
        m.integrate_scan(&sweep(&office(), at, &[], &mut rng));
        assert_eq!(m.log_odds, traced);
        // Once it has moved scan_min_travel_m, the sweep is traced again.
        m.predict(Pose2D::new(0.15, 0.0, 0.0));
        m.integrate_scan(&sweep(&office(), m.pose(), &[], &mut rng));
        assert_ne!(m.log_odds, traced);
    }

    #[test]
    fn a_save_that_fails_leaves_no_temporary_and_a_corrupt_load_is_an_error() {
        let m = slam();
        let dir = std::env::temp_dir().join(format!("petrinav-badsave-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        // The object map's name is taken by a folder with something in it:
        // its rename fails once its temporary is written.
        std::fs::create_dir_all(dir.join(OBJECTS_FILE).join("x")).unwrap();
        assert!(matches!(m.save(&dir), Err(AutoMappingError::ObjectFile(_))));
        // A `objects.json.tmp~` stayed behind before.
        let left: Vec<String> = std::fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .filter(|n| n.ends_with("tmp~"))
            .collect();
        assert_eq!(left, Vec::<String>::new());
        // A folder under a file cannot be made: an error, not a panic.
        let file = dir.join("a-file");
        std::fs::write(&file, "x").unwrap();
        assert!(matches!(
            m.save(&file.join("maps")),
            Err(AutoMappingError::Folder { .. })
        ));
        // Truncated or corrupt files load as errors naming the file.
        let good = dir.join("good");
        m.save(&good).unwrap();
        let objects = std::fs::read_to_string(good.join(OBJECTS_FILE)).unwrap();
        let image = std::fs::read(good.join("map.pgm")).unwrap();
        for (name, bytes) in [
            (
                OBJECTS_FILE,
                objects.as_bytes()[..objects.len() / 2].to_vec(),
            ),
            (OBJECTS_FILE, b"{\"objects\": 3}".to_vec()),
            ("map.pgm", image[..image.len() / 2].to_vec()),
            ("map.pgm", b"P5\n100000 100000\n255\n".to_vec()),
            (GRID_FILE, b"image: map.pgm\nresolution: -1\n".to_vec()),
        ] {
            let bad = dir.join("bad");
            let _ = std::fs::remove_dir_all(&bad);
            std::fs::create_dir_all(&bad).unwrap();
            for f in [GRID_FILE, "map.pgm", OBJECTS_FILE] {
                std::fs::copy(good.join(f), bad.join(f)).unwrap();
            }
            std::fs::write(bad.join(name), &bytes).unwrap();
            let e = load_maps(&bad).expect_err(name).to_string();
            assert!(e.contains(name), "{name}: {e}");
        }
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn saved_maps_load_back_equal_and_start_the_next_run() {
        let o = drive(7, AutoMappingConfig::default(), true);
        let mut m = o.slam;
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        m.integrate_scan(&sweep(&office(), o.truth, &[], &mut rng));
        let dir = std::env::temp_dir().join(format!("petrinav-automapping-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        m.save(&dir).expect("saved");
        let (grid, objects) = load_maps(&dir).expect("loaded");
        assert_eq!(grid, m.grid_map());
        assert_eq!(objects, m.object_map());
        // The moved object's entry has its new pose and a covariance.
        let entry = objects.get(3).expect("object 3");
        assert!(entry.pose.distance(&MOVED) < 0.15);
        assert!(entry.covariance[(0, 0)] < 0.0025 && entry.covariance[(0, 0)] > 0.0);
        assert_eq!(entry.footprint, Some(Footprint::Disc { radius: 0.2 }));
        // The next run starts from them: the same maps, correlations kept.
        let next = AutoMapping::load(
            &dir,
            Pose2D::new(5.0, 5.0, 0.0),
            Matrix3::identity() * 1e-4,
            AutoMappingConfig::default(),
        )
        .expect("a run from the saved maps");
        assert_eq!(next.object_map(), objects);
        assert_eq!(next.grid_map(), grid);
        let joint = objects.joint.as_ref().expect("a joint covariance");
        assert!(
            joint.matrix[(0, 3)].abs() > 0.0,
            "landmarks stay correlated"
        );
        // Saving again replaces the files in place.
        next.save(&dir).expect("saved again");
        assert_eq!(load_maps(&dir).expect("loaded").1, objects);
        std::fs::remove_dir_all(&dir).expect("cleaned up");
        // A folder without maps is an error that names the file.
        let err = load_maps(&dir).expect_err("nothing there").to_string();
        assert!(err.contains("map.yaml"), "{err}");
    }
}
