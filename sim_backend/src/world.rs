//! The world the robot drives in: the static map with its closable regions,
//! the ground-truth objects, and the people.

use interfaces::geometry::Pose2D;
use interfaces::maps::{Footprint, GridMap};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::occupancy::{CellRect, Occupancy, UnknownCells};
use crate::shapes::Shape;

/// A ground-truth object.
#[derive(Debug, Clone, PartialEq)]
pub struct SimObject {
    /// Id.
    pub id: u32,
    /// Class label.
    pub label: String,
    /// Pose in the map frame.
    pub pose: Pose2D,
    /// Footprint.
    pub footprint: Footprint,
    /// The footprint placed at the pose.
    pub shape: Shape,
}

/// How far clear of what stopped them a person must be for a contact to end.
const CONTACT_CLEARANCE: f64 = 0.3;

/// How long a person on a route waits for a robot in their way before
/// stepping round it, seconds. Without it a person and a robot that meet
/// head on in a corridor would each wait for the other for ever.
pub const SIDESTEP_AFTER_S: f64 = 2.0;

/// How far a person steps round the robot in one contact before they wait
/// instead, metres: about half-way round it. Someone whose way ends where
/// the robot stands would otherwise circle it for ever.
pub const SIDESTEP_MOST_M: f64 = 2.5;

/// How a person moves.
#[derive(Debug, Clone, PartialEq)]
pub enum Behaviour {
    /// Stands still.
    Stand,
    /// Walks the waypoints in a loop; the index is the next one.
    Loop(Vec<(f64, f64)>, usize),
    /// Walks to random points of the area (x0, y0, x1, y1).
    Random((f64, f64, f64, f64), (f64, f64)),
    /// Sets off at the time through the points in order, and stands at the
    /// last; the index is the next point.
    GoTo(f64, Vec<(f64, f64)>, usize),
}

/// A person: a disc with a behaviour.
#[derive(Debug, Clone)]
pub struct Person {
    /// Id.
    pub id: u32,
    /// Position.
    pub x: f64,
    /// Position.
    pub y: f64,
    /// Disc radius.
    pub radius: f64,
    /// Walking speed.
    pub speed: f64,
    /// What they do.
    pub behaviour: Behaviour,
    rng: ChaCha8Rng,
    /// What stopped them last step, if anything.
    blocked_by: Option<String>,
    /// How long the robot has held them up in this contact, seconds.
    held_s: f64,
    /// How far they have stepped round it in this contact, metres.
    sidestepped_m: f64,
}

impl Person {
    /// A person at `(x, y)`; `seed` drives a random walk.
    pub fn new(
        id: u32,
        x: f64,
        y: f64,
        radius: f64,
        speed: f64,
        behaviour: Behaviour,
        seed: u64,
    ) -> Self {
        let mut p = Self {
            id,
            x,
            y,
            radius,
            speed,
            behaviour,
            rng: ChaCha8Rng::seed_from_u64(seed),
            blocked_by: None,
            held_s: 0.0,
            sidestepped_m: 0.0,
        };
        if let Behaviour::Random(area, _) = p.behaviour {
            let t = p.random_point(area);
            p.behaviour = Behaviour::Random(area, t);
        }
        p
    }

    fn random_point(&mut self, (x0, y0, x1, y1): (f64, f64, f64, f64)) -> (f64, f64) {
        (self.rng.gen_range(x0..=x1), self.rng.gen_range(y0..=y1))
    }

    /// Moves towards `(tx, ty)` by at most `d`; true once there.
    fn walk(&mut self, (tx, ty): (f64, f64), d: f64) -> bool {
        let (dx, dy) = (tx - self.x, ty - self.y);
        let len = dx.hypot(dy);
        if len <= d {
            self.x = tx;
            self.y = ty;
            true
        } else {
            self.x += dx / len * d;
            self.y += dy / len * d;
            false
        }
    }

    /// Advances the person over `dt` ending at time `t`, unless the step
    /// would take them into something: `blocked(x, y, r)` names what a disc
    /// there would overlap (a wall, an object, the robot). Then they stay
    /// where they are (a random walker picks another target), and the first
    /// step of each such contact returns what they met.
    pub fn update(
        &mut self,
        t: f64,
        dt: f64,
        blocked: impl Fn(f64, f64, f64) -> Option<String>,
    ) -> Option<String> {
        let (x0, y0, plan) = (self.x, self.y, self.behaviour.clone());
        self.step(t, dt);
        if (self.x, self.y) == (x0, y0) {
            return None;
        }
        // Along the step, not only at its end, so a fast walker cannot pass
        // through a thin wall: points no further apart than half a radius.
        let (dx, dy) = (self.x - x0, self.y - y0);
        let n = (dx.hypot(dy) / (0.5 * self.radius))
            .ceil()
            .clamp(1.0, 1000.0) as usize;
        let hit = (1..=n).find_map(|k| {
            let f = k as f64 / n as f64;
            blocked(x0 + f * dx, y0 + f * dy, self.radius)
        });
        let Some(what) = hit else {
            // A contact ends once the person is clear of it by a margin, so
            // that following something that slowly moves off is one contact.
            if blocked(self.x, self.y, self.radius + CONTACT_CLEARANCE).is_none() {
                self.blocked_by = None;
                self.held_s = 0.0;
                self.sidestepped_m = 0.0;
            }
            return None;
        };
        (self.x, self.y, self.behaviour) = (x0, y0, plan);
        if let Behaviour::Random(area, _) = self.behaviour {
            let next = self.random_point(area);
            self.behaviour = Behaviour::Random(area, next);
        }
        let first = self.blocked_by.as_deref() != Some(what.as_str());
        // Someone on a route, held up by the robot for a while, steps round
        // it, as people do: sideways off their way until it is clear.
        let on_route = matches!(self.behaviour, Behaviour::GoTo(..) | Behaviour::Loop(..));
        if what == "robot" && on_route {
            self.held_s += dt;
            if self.held_s >= SIDESTEP_AFTER_S && self.sidestepped_m < SIDESTEP_MOST_M {
                if let Some((x, y)) = self.side_step((dx, dy), &blocked) {
                    self.sidestepped_m += (x - self.x).hypot(y - self.y);
                    (self.x, self.y) = (x, y);
                }
            }
        }
        self.blocked_by = Some(what.clone());
        first.then_some(what)
    }

    /// The step `(dx, dy)` turned off its way by 60° or 90°, to the right
    /// first (people keep right), along which nothing blocks; none if each
    /// is blocked (a robot in a doorway is waited for).
    fn side_step(
        &self,
        (dx, dy): (f64, f64),
        blocked: &impl Fn(f64, f64, f64) -> Option<String>,
    ) -> Option<(f64, f64)> {
        use std::f64::consts::{FRAC_PI_2, FRAC_PI_3};
        let n = (dx.hypot(dy) / (0.5 * self.radius))
            .ceil()
            .clamp(1.0, 1000.0) as usize;
        [-FRAC_PI_3, FRAC_PI_3, -FRAC_PI_2, FRAC_PI_2]
            .iter()
            .find_map(|&turn| {
                let (s, c) = f64::sin_cos(turn);
                let (sx, sy) = (c * dx - s * dy, s * dx + c * dy);
                let free = (1..=n).all(|k| {
                    let f = k as f64 / n as f64;
                    blocked(self.x + f * sx, self.y + f * sy, self.radius).is_none()
                });
                free.then_some((self.x + sx, self.y + sy))
            })
    }

    /// The step `update` would take with nothing in the way.
    fn step(&mut self, t: f64, dt: f64) {
        let d = self.speed * dt;
        match self.behaviour.clone() {
            Behaviour::Stand => {}
            Behaviour::Loop(wps, i) => {
                if !wps.is_empty() && self.walk(wps[i], d) {
                    self.behaviour = Behaviour::Loop(wps.clone(), (i + 1) % wps.len());
                }
            }
            Behaviour::Random(area, target) => {
                if self.walk(target, d) {
                    let next = self.random_point(area);
                    self.behaviour = Behaviour::Random(area, next);
                }
            }
            Behaviour::GoTo(at, path, next) => {
                if t >= at && next < path.len() && self.walk(path[next], d) && next + 1 < path.len()
                {
                    self.behaviour = Behaviour::GoTo(at, path.clone(), next + 1);
                }
            }
        }
    }

    /// The person's disc.
    pub fn shape(&self) -> Shape {
        Shape::Disc {
            x: self.x,
            y: self.y,
            r: self.radius,
        }
    }
}

/// Everything the sensors see and the robot can hit.
#[derive(Debug, Clone)]
pub struct World {
    /// The map as loaded.
    pub map: GridMap,
    /// Walls: the map plus closed regions.
    pub occupancy: Occupancy,
    /// Closed regions by name.
    pub regions: Vec<(String, CellRect)>,
    /// Ground-truth objects.
    pub objects: Vec<SimObject>,
    /// People.
    pub people: Vec<Person>,
    /// What unknown map cells are.
    pub unknown: UnknownCells,
}

impl World {
    /// A world on `map` with no objects or people; unknown cells are solid.
    pub fn new(map: GridMap) -> Self {
        Self::with_unknown(map, UnknownCells::Blocked)
    }

    /// [`World::new`], with unknown cells as `unknown` says.
    pub fn with_unknown(map: GridMap, unknown: UnknownCells) -> Self {
        let occupancy = Occupancy::with_unknown(&map, &[], unknown);
        Self {
            map,
            occupancy,
            regions: Vec::new(),
            objects: Vec::new(),
            people: Vec::new(),
            unknown,
        }
    }

    /// Adds a static obstacle region (a closed door). Returns false when it
    /// lies off the map.
    pub fn close_region(&mut self, name: &str, min: (f64, f64), max: (f64, f64)) -> bool {
        let Some(rect) = self.occupancy.cell_rect(min.0, min.1, max.0, max.1) else {
            return false;
        };
        self.regions.retain(|(n, _)| n != name);
        self.regions.push((name.to_string(), rect));
        self.rebuild();
        true
    }

    /// Removes a region by name. Returns false when there is none.
    pub fn open_region(&mut self, name: &str) -> bool {
        let before = self.regions.len();
        self.regions.retain(|(n, _)| n != name);
        let changed = self.regions.len() != before;
        if changed {
            self.rebuild();
        }
        changed
    }

    /// Closed regions are kept beside the grid, not baked into it: only
    /// the short list changes.
    fn rebuild(&mut self) {
        let rects: Vec<CellRect> = self.regions.iter().map(|(_, r)| *r).collect();
        self.occupancy.set_regions(&rects);
    }

    /// Moves object `id`. Returns false when there is no such object.
    pub fn move_object(&mut self, id: u32, pose: Pose2D) -> bool {
        match self.objects.iter_mut().find(|o| o.id == id) {
            Some(o) => {
                o.pose = pose;
                o.shape = Shape::placed(o.footprint, pose);
                true
            }
            None => false,
        }
    }

    /// What a disc of radius `r` at `(x, y)` would hit: `wall`, `object <id>`
    /// or `person <id>`.
    pub fn disc_collision(&self, x: f64, y: f64, r: f64) -> Option<String> {
        if self.occupancy.disc_hits_wall(x, y, r) {
            return Some("wall".into());
        }
        if let Some(o) = self.objects.iter().find(|o| o.shape.overlaps_disc(x, y, r)) {
            return Some(format!("object {}", o.id));
        }
        self.people
            .iter()
            .find(|p| p.shape().overlaps_disc(x, y, r))
            .map(|p| format!("person {}", p.id))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_walker_stops_short_of_what_blocks_it_and_reports_the_contact_once() {
        let mut p = Person::new(
            1,
            0.0,
            0.0,
            0.2,
            1.0,
            Behaviour::GoTo(0.0, vec![(5.0, 0.0)], 0),
            3,
        );
        // Something solid from x = 1 on.
        let wall = |x: f64, _y: f64, r: f64| (x + r > 1.0).then(|| "robot".to_string());
        let mut contacts = Vec::new();
        for k in 0..40 {
            if let Some(c) = p.update(f64::from(k) * 0.1, 0.1, wall) {
                contacts.push(c);
            }
        }
        assert!(p.x + p.radius <= 1.0 && p.x > 0.6, "{}", p.x);
        assert_eq!(contacts, ["robot"]);
        // Free again, it walks on.
        for k in 40..100 {
            p.update(f64::from(k) * 0.1, 0.1, |_, _, _| None);
        }
        assert_eq!((p.x, p.y), (5.0, 0.0));
    }

    #[test]
    fn a_person_on_a_route_held_up_by_the_robot_steps_round_it_after_a_while() {
        let walk = |half_width: f64| {
            let mut p = Person::new(
                1,
                0.0,
                0.0,
                0.25,
                1.0,
                Behaviour::GoTo(0.0, vec![(6.0, 0.0)], 0),
                3,
            );
            // The robot, with the room people leave it, stands at (3, 0)
            // in a corridor.
            let world = |x: f64, y: f64, r: f64| {
                if (x - 3.0).hypot(y) < r + 0.35 {
                    Some("robot".to_string())
                } else if y.abs() + r > half_width {
                    Some("wall".to_string())
                } else {
                    None
                }
            };
            let (mut t, dt, mut contacts) = (0.0, 0.05, 0);
            let mut at_4s = (0.0, 0.0);
            while t < 20.0 {
                contacts += usize::from(p.update(t, dt, world).is_some());
                assert!(world(p.x, p.y, p.radius).is_none(), "inside at {t}");
                t += dt;
                if (t - 4.0).abs() < 1e-9 {
                    at_4s = (p.x, p.y);
                }
            }
            (at_4s, (p.x, p.y), contacts)
        };
        // Held up at 2.4 s, still waiting at 4 s; round it and on after.
        let ((x4, y4), end, contacts) = walk(1.2);
        assert!((x4 - 2.4).abs() < 0.06 && y4 == 0.0, "{x4} {y4}");
        assert_eq!(end, (6.0, 0.0));
        assert_eq!(contacts, 1);
        // A corridor with no room beside the robot: waited in for good.
        let (_, (x, _), _) = walk(0.5);
        assert!(x < 3.0, "{x}");
    }

    #[test]
    fn a_person_whose_way_ends_where_the_robot_stands_steps_half_round_it_and_waits() {
        let mut p = Person::new(
            1,
            0.0,
            0.0,
            0.25,
            1.0,
            Behaviour::GoTo(0.0, vec![(3.0, 0.0)], 0),
            3,
        );
        let robot =
            |x: f64, y: f64, r: f64| ((x - 3.0).hypot(y) < r + 0.35).then(|| "robot".to_string());
        let (mut t, mut walked, mut last) = (0.0, 0.0, (0.0, 0.0));
        let mut late = 0.0;
        while t < 120.0 {
            p.update(t, 0.05, robot);
            let step = (p.x - last.0).hypot(p.y - last.1);
            walked += step;
            if t > 60.0 {
                late += step;
            }
            last = (p.x, p.y);
            t += 0.05;
        }
        // 2.4 m up to it, then at most SIDESTEP_MOST_M round it.
        assert!(walked <= 2.4 + SIDESTEP_MOST_M + 0.1, "{walked} m");
        assert_eq!(late, 0.0, "still circling");
    }

    #[test]
    fn a_loop_walker_cycles_through_its_waypoints() {
        let mut p = Person::new(
            1,
            0.0,
            0.0,
            0.2,
            1.0,
            Behaviour::Loop(vec![(1.0, 0.0), (1.0, 1.0), (0.0, 0.0)], 0),
            1,
        );
        // Steps of 1/8 s add up exactly.
        for _ in 0..8 {
            p.update(0.0, 0.125, |_, _, _| None);
        }
        assert_eq!((p.x, p.y), (1.0, 0.0));
        for _ in 0..8 {
            p.update(0.0, 0.125, |_, _, _| None);
        }
        assert_eq!((p.x, p.y), (1.0, 1.0));
        // √2 m back to the start takes 12 steps of 0.125 m.
        for _ in 0..12 {
            p.update(0.0, 0.125, |_, _, _| None);
        }
        assert!(p.x.hypot(p.y) < 1e-9, "back at the start of the loop");
    }

    #[test]
    fn a_go_to_person_waits_then_walks_and_stays() {
        let mut p = Person::new(
            2,
            0.0,
            0.0,
            0.2,
            1.0,
            Behaviour::GoTo(5.0, vec![(2.0, 0.0)], 0),
            1,
        );
        let mut t = 0.0;
        while t < 5.0 {
            t += 0.1;
            p.update(t, 0.1, |_, _, _| None);
            if t < 4.95 {
                assert_eq!(p.x, 0.0);
            }
        }
        for _ in 0..40 {
            t += 0.1;
            p.update(t, 0.1, |_, _, _| None);
        }
        assert_eq!((p.x, p.y), (2.0, 0.0));
    }

    #[test]
    fn a_random_walk_repeats_with_its_seed_and_stays_in_its_area() {
        let walk = |seed| {
            let mut p = Person::new(
                3,
                1.0,
                1.0,
                0.2,
                1.0,
                Behaviour::Random((0.0, 0.0, 4.0, 3.0), (0.0, 0.0)),
                seed,
            );
            (0..500)
                .map(|k| {
                    p.update(k as f64 * 0.1, 0.1, |_, _, _| None);
                    assert!((0.0..=4.0).contains(&p.x) && (0.0..=3.0).contains(&p.y));
                    (p.x, p.y)
                })
                .collect::<Vec<_>>()
        };
        assert_eq!(walk(9), walk(9));
        assert_ne!(walk(9), walk(10));
    }
}
