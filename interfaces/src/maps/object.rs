use std::path::{Path, PathBuf};

use nalgebra::{DMatrix, Matrix3};
use serde::{Deserialize, Serialize};

use crate::geometry::Pose2D;

/// Why an object map could not be read or written.
#[derive(Debug, thiserror::Error)]
pub enum ObjectMapError {
    /// The file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// The JSON does not parse or does not fit the format.
    #[error("{path}: {message}")]
    Format {
        /// The file.
        path: PathBuf,
        /// What was wrong, with line and column.
        message: String,
    },
}

/// The shape an object occupies.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum Footprint {
    /// A disc of this radius, metres.
    Disc {
        /// Radius.
        radius: f64,
    },
    /// A box centred on the pose, axis-aligned with it.
    Box {
        /// Extent along the object's x axis.
        length: f64,
        /// Extent along its y axis.
        width: f64,
    },
}

/// One recognised object of the object map.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MapObject {
    /// Object id, matched by detections.
    pub id: u32,
    /// Class label.
    pub label: String,
    /// Pose in the map frame.
    pub pose: Pose2D,
    /// Covariance of (x, y, θ).
    pub covariance: Matrix3<f64>,
    /// Its shape, when known.
    pub footprint: Option<Footprint>,
}

/// The joint covariance of the objects' poses, as EKF-SLAM keeps it: a
/// 3n × 3n matrix over (x, y, θ) of the objects in `ids` order, so that the
/// correlations between landmarks survive a save and a load.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct JointCovariance {
    /// The objects the rows and columns stand for, three each.
    pub ids: Vec<u32>,
    /// The matrix.
    pub matrix: DMatrix<f64>,
}

/// The object map: landmarks the Localizer uses and AutoMapping updates.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObjectMap {
    /// The objects, any order; ids are unique.
    pub objects: Vec<MapObject>,
    /// Their joint covariance, when a SLAM filter produced the map.
    #[serde(default)]
    pub joint: Option<JointCovariance>,
}

impl ObjectMap {
    /// The object with this id.
    pub fn get(&self, id: u32) -> Option<&MapObject> {
        self.objects.iter().find(|o| o.id == id)
    }

    /// Inserts the object, replacing any with the same id.
    pub fn upsert(&mut self, object: MapObject) {
        match self.objects.iter_mut().find(|o| o.id == object.id) {
            Some(o) => *o = object,
            None => self.objects.push(object),
        }
    }

    /// Reads a map written by [`ObjectMap::save`] (JSON). A joint
    /// covariance whose size does not match its ids, or duplicate ids, are
    /// format errors.
    pub fn load(path: &Path) -> Result<Self, ObjectMapError> {
        let text = std::fs::read_to_string(path).map_err(|source| ObjectMapError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        let format = |message: String| ObjectMapError::Format {
            path: path.to_path_buf(),
            message,
        };
        let map: ObjectMap = serde_json::from_str(&text).map_err(|e| format(e.to_string()))?;
        let mut ids = std::collections::HashSet::new();
        for o in &map.objects {
            if !ids.insert(o.id) {
                return Err(format(format!("object id {} appears twice", o.id)));
            }
        }
        if let Some(j) = &map.joint {
            let n = 3 * j.ids.len();
            if j.matrix.nrows() != n || j.matrix.ncols() != n {
                return Err(format(format!(
                    "the joint covariance is {} × {} for {} objects; it must be {n} × {n}",
                    j.matrix.nrows(),
                    j.matrix.ncols(),
                    j.ids.len()
                )));
            }
        }
        Ok(map)
    }

    /// Writes the map as JSON, through a temporary file (synced, then
    /// renamed over the old one), so a failed save leaves the old file
    /// intact and no temporary behind.
    pub fn save(&self, path: &Path) -> Result<(), ObjectMapError> {
        let io = |source| ObjectMapError::Io {
            path: path.to_path_buf(),
            source,
        };
        let text = serde_json::to_string_pretty(self).map_err(|e| ObjectMapError::Format {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        crate::map_server::replace_file(path, text.as_bytes()).map_err(io)
    }

    /// Moves object `id` to `pose` with `covariance`. False if it is unknown.
    pub fn update_pose(&mut self, id: u32, pose: Pose2D, covariance: Matrix3<f64>) -> bool {
        match self.objects.iter_mut().find(|o| o.id == id) {
            Some(o) => {
                o.pose = pose;
                o.covariance = covariance;
                true
            }
            None => false,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn upsert_replaces_an_object_with_the_same_id() {
        let mut m = ObjectMap::default();
        let o = |x: f64| MapObject {
            id: 3,
            label: "cabinet".into(),
            pose: Pose2D::new(x, 0.0, 0.0),
            covariance: Matrix3::identity() * 0.01,
            footprint: None,
        };
        m.upsert(o(1.0));
        m.upsert(o(2.0));
        assert_eq!(m.objects.len(), 1);
        assert_eq!(m.get(3).unwrap().pose.x, 2.0);
        assert!(!m.update_pose(4, Pose2D::default(), Matrix3::zeros()));
    }

    #[test]
    fn an_object_map_with_its_joint_covariance_survives_a_save_and_a_load() {
        let dir = std::env::temp_dir().join(format!("petrinav-objmap-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("objects.json");
        let mut m = ObjectMap::default();
        for id in [1u32, 2] {
            m.upsert(MapObject {
                id,
                label: format!("l{id}"),
                pose: Pose2D::new(f64::from(id), 0.5, 0.25),
                covariance: Matrix3::identity() * 0.01,
                footprint: Some(Footprint::Disc { radius: 0.2 }),
            });
        }
        let mut joint = DMatrix::identity(6, 6) * 0.01;
        joint[(0, 3)] = 0.004;
        joint[(3, 0)] = 0.004;
        m.joint = Some(JointCovariance {
            ids: vec![1, 2],
            matrix: joint,
        });
        m.save(&path).unwrap();
        assert_eq!(ObjectMap::load(&path).unwrap(), m);
        // A joint covariance of the wrong size is a clear error.
        let text = std::fs::read_to_string(&path).unwrap().replacen(
            "\"ids\": [\n      1,\n      2\n    ]",
            "\"ids\": [1]",
            1,
        );
        std::fs::write(&path, text).unwrap();
        let err = ObjectMap::load(&path).unwrap_err().to_string();
        assert!(
            err.contains("objects.json") && err.contains("6 × 6 for 1 objects"),
            "{err}"
        );
        std::fs::write(&path, "{ \"objects\": [], \"extra\": 1 }").unwrap();
        let err = ObjectMap::load(&path).unwrap_err().to_string();
        assert!(err.contains("unknown field `extra`"), "{err}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
