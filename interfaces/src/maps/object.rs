use nalgebra::Matrix3;
use serde::{Deserialize, Serialize};

use crate::geometry::Pose2D;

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

/// The object map: landmarks the Localizer uses and AutoMapping updates.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct ObjectMap {
    /// The objects, any order; ids are unique.
    pub objects: Vec<MapObject>,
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
}
