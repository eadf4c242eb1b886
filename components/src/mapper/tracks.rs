//! The Mapper's tracker of what it sees that the grid map lacks: which of
//! those things move.
//!
//! Nav2's obstacle layer keeps a mark until a ray passes through its cell,
//! which is right for a shut door or a cabinet, and wrong for a person who
//! has walked out of sight: the mark stays where they were last seen. The
//! paper's probability map is for what moves. So each sweep's hits on
//! cells the grid map has free are grouped into segments (consecutive
//! beams whose returns lie close together, as a leg or person detector
//! groups them), each segment is matched to the nearest track of the last
//! second, and a track whose centre has gone faster than
//! [`TrackerConfig::mover_speed_mps`] over the last
//! [`TrackerConfig::window_s`] is *moving*:
//!
//! - a track that is moving when last seen is a person walking: its cells
//!   fade (the Mapper's half-life) once they are out of sight;
//! - a track that was ever seen moving is a *person*, and the planner
//!   gives it room (`dynamic_margin_m`): it may step out again, and the
//!   lidar sees only its near side. So is one that stands where the beams
//!   had seen nothing: most of a view's returns, five or more
//!   ([`CAME_RETURNS`]), *arrived* (below).
//!   It came there while the robot was not looking, a person who walked
//!   up beyond the lidar's range;
//! - a track never seen moving, on cells never seen free, stays until the
//!   lidar sees its cells free: a shut door, a cabinet.
//!
//! A segment's centre shifts as the robot sees more or less of a still
//! thing: a cabinet's long face seen from a robot driving along it slides
//! at half the robot's pace, and a landmark correction of the EKF jumps
//! every return by 0.2 m at once. So a track moves only if both:
//!
//! - its centre went faster than the threshold over most of the window
//!   (a walker's pace is 0.5 m/s and up in the evaluation's worlds);
//! - a quarter of its returns over the window *arrived*: the cell a
//!   body's depth past each (inside what the beam hit) had been seen free
//!   (beams through it five times more than ended there). Inside a still
//!   thing no beam has passed, from whatever side; its surface will not
//!   do, for the beams grazing a small landmark's outline cross the cells
//!   of it; where a walker stands there was nobody a moment ago;
//! - it left where it was: at most a fifth of the cells its newest returns
//!   fell on are among those of its oldest in the window. A still face
//!   seen from another side keeps most of its cells.
//!
//! Returns further than [`TrackerConfig::max_range_m`] are not tracked: a
//! wall seen at a glancing angle from afar, through a heading error of a
//! hundredth of a radian, puts returns a few decimetres off it, and they
//! slide along it as the robot drives.

use std::collections::VecDeque;

/// How the tracker tells what moves: the Mapper's `[mobile.mapper]`
/// table holds these.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct TrackerConfig {
    /// A track whose centre moves faster than this is moving, m/s.
    pub(super) mover_speed_mps: f64,
    /// Over this long, seconds.
    pub(super) window_s: f64,
    /// Returns of neighbouring beams this close belong to one thing,
    /// metres (at least what the beams' spacing at that range needs).
    pub(super) segment_gap_m: f64,
    /// Returns further than this are not tracked, metres.
    pub(super) max_range_m: f64,
}

/// A return on a cell the grid map has free.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Hit {
    /// The beam's index in the sweep.
    pub(super) beam: usize,
    /// Where it ended, grid frame, metres.
    pub(super) at: (f64, f64),
    /// How far from the robot, metres.
    pub(super) range: f64,
    /// The angle between neighbouring beams times the range: how far
    /// apart neighbouring returns of one surface may be, metres.
    pub(super) spacing: f64,
    /// The cell it marks.
    pub(super) cell: usize,
    /// The cell a body's depth past it had been seen free before this
    /// return: what it hit stands where the beams saw nothing.
    pub(super) arrived: bool,
}

/// Something seen: where, and whether it moves.
#[derive(Debug, Clone)]
pub(super) struct Track {
    pub(super) id: u32,
    /// The sweeps that saw it over the window, oldest first: when, its
    /// centre, and how many of its returns there were and had arrived.
    history: VecDeque<Glimpse>,
    last_seen: f64,
    /// Its centre moved fast over the last window.
    pub(super) moving: bool,
    /// It was seen moving at some time.
    pub(super) person: bool,
    /// The cells it marked lately, for flagging them when it turns out to
    /// move.
    pub(super) cells: VecDeque<usize>,
}

/// One sweep's view of a track.
#[derive(Debug, Clone)]
struct Glimpse {
    t: f64,
    centre: (f64, f64),
    arrived: usize,
    /// The cells its returns fell on.
    cells: Vec<usize>,
}

/// The most cells a track remembers having marked: a person at a metre
/// marks about 20 a sweep.
const CELLS_KEPT: usize = 512;

/// A track not seen for this long is dropped, seconds.
const TRACK_TIMEOUT_S: f64 = 1.0;

/// The most tracks kept at once: scores of people in a crowd, a few
/// hundred segments of clutter.
const MAX_TRACKS: usize = 512;

/// The tracks.
#[derive(Debug, Clone)]
pub(super) struct Tracker {
    config: TrackerConfig,
    pub(super) tracks: Vec<Track>,
    next_id: u32,
}

/// What one segment of a sweep was matched to.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct Seen {
    /// The hits of the sweep that make it up (indices into the hits).
    pub(super) hits: Vec<usize>,
    /// The track's index in [`Tracker::tracks`].
    pub(super) track: usize,
    /// The track turned person with this sweep: its earlier cells are a
    /// person's too.
    pub(super) became_person: bool,
}

/// The share of a solid view's returns that must have arrived on cells
/// seen free for what stands there to be a person who came there. A
/// person who came has all of theirs so. A landmark of 0.12 m seen at 3 m
/// through a centimetre's wobble of the estimate still has three of five
/// (its outer beams graze it); at 0.8 it did not, but the two people of
/// §5.3's run then each closed the corridor beside them by a centimetre,
/// the handback never came, and Bug2 did not find the goal's door.
const ARRIVED_SHARE: f64 = 0.6;

/// The widest a person is, metres: a thing that came where the beams saw
/// nothing and is wider (a wall seen from a pose gone 0.3 m astray) is no
/// person.
const PERSON_WIDTH_M: f64 = 0.8;

impl Tracker {
    pub(super) fn new(config: TrackerConfig) -> Self {
        Self {
            config,
            tracks: Vec::new(),
            next_id: 1,
        }
    }

    /// Forgets every track.
    pub(super) fn clear(&mut self) {
        self.tracks.clear();
    }

    /// Takes a sweep's hits at time `t` (in beam order, from a sweep of
    /// `beams` beams): segments them, matches each segment to a track (or
    /// starts one) and updates whether each moves. `stride` is the step
    /// between the beams read.
    pub(super) fn update(
        &mut self,
        t: f64,
        hits: &[Hit],
        beams: usize,
        stride: usize,
    ) -> Vec<Seen> {
        self.tracks.retain(|tr| t - tr.last_seen <= TRACK_TIMEOUT_S);
        let near: Vec<usize> = (0..hits.len())
            .filter(|&h| hits[h].range <= self.config.max_range_m)
            .collect();
        let segments = segment(hits, &near, beams, stride, self.config.segment_gap_m);
        let centres: Vec<(f64, f64)> = segments.iter().map(|s| centre(hits, s)).collect();
        // Nearest pairs first, each track and segment used once.
        let mut pairs = Vec::new();
        for (s, c) in centres.iter().enumerate() {
            for (k, tr) in self.tracks.iter().enumerate() {
                let Some(last) = tr.history.back() else {
                    continue;
                };
                let d = dist(*c, last.centre);
                // A walker covers 1.5 m/s at most, plus the shift of a
                // segment seen from another side.
                let gate = 0.4 + 1.5 * (t - tr.last_seen).max(0.0);
                if d <= gate {
                    pairs.push((d, s, k));
                }
            }
        }
        pairs.sort_by(|a, b| a.0.total_cmp(&b.0));
        let mut track_of = vec![None; segments.len()];
        let mut taken = vec![false; self.tracks.len()];
        for (_, s, k) in pairs {
            if track_of[s].is_none() && !taken[k] {
                track_of[s] = Some(k);
                taken[k] = true;
            }
        }
        let mut out = Vec::with_capacity(segments.len());
        for (s, hits_of) in segments.into_iter().enumerate() {
            let k = match track_of[s] {
                Some(k) => k,
                // Past the cap, what is new is not tracked (its cells stay
                // as still things do): a sweep of thousands of scattered
                // returns must not cost thousands squared a sweep.
                None if self.tracks.len() >= MAX_TRACKS => continue,
                None => {
                    self.tracks.push(Track {
                        id: self.next_id,
                        history: VecDeque::new(),
                        last_seen: t,
                        moving: false,
                        person: false,
                        cells: VecDeque::new(),
                    });
                    self.next_id = self.next_id.wrapping_add(1).max(1);
                    self.tracks.len() - 1
                }
            };
            let window = self.config.window_s;
            let speed = self.config.mover_speed_mps;
            let tr = &mut self.tracks[k];
            tr.last_seen = t;
            tr.history.push_back(Glimpse {
                t,
                centre: centres[s],
                arrived: hits_of.iter().filter(|&&h| hits[h].arrived).count(),
                cells: hits_of.iter().map(|&h| hits[h].cell).collect(),
            });
            while tr.history.front().is_some_and(|g| t - g.t > window) {
                tr.history.pop_front();
            }
            // Wider than a person, it is no walker, however its centre
            // shifts: a shut door seen from 10 m away shows more of itself
            // as the robot comes, its centre moves, and it was taken for
            // a person whose marks fade; the robot went round, came back
            // once they had, and was blocked again, every 32 s (a
            // stale-map warehouse world, seed 14512709889030097288).
            let narrow = extent(hits, &hits_of) <= PERSON_WIDTH_M;
            tr.moving = narrow && moves(&tr.history, window, speed);
            let came = hits_of.len() >= CAME_RETURNS
                && narrow
                && tr
                    .history
                    .back()
                    .is_some_and(|g| g.arrived as f64 >= ARRIVED_SHARE * g.cells.len() as f64);
            let became_person = (tr.moving || came) && !tr.person;
            if became_person {
                let (x, y) = centres[s];
                let (returns, arrived) = tr
                    .history
                    .back()
                    .map_or((0, 0), |g| (g.cells.len(), g.arrived));
                tracing::debug!(
                    t,
                    track = tr.id,
                    x,
                    y,
                    moving = tr.moving,
                    came,
                    returns,
                    arrived,
                    "a person"
                );
            }
            tr.person |= tr.moving || came;
            for &h in &hits_of {
                if tr.cells.len() == CELLS_KEPT {
                    tr.cells.pop_front();
                }
                tr.cells.push_back(hits[h].cell);
            }
            out.push(Seen {
                hits: hits_of,
                track: k,
                became_person,
            });
        }
        out
    }
}

/// The fewest returns of one view that can tell a thing came where the
/// beams had seen nothing. A small still thing passed at close range or
/// seen at a glancing angle shows three or four returns on cells along
/// its outline that beams grazing it from before had crossed, and two or
/// three of them "arrived": with [`SOLID_RETURNS`] (3) enough, every bin
/// and cabinet of the §5.3 run became a person at some point (12 tracks,
/// none of them walking), was given a person's room, and in the
/// evaluation's corridors closed them to the planner (stale_grid_map
/// office world 10912339749955522306: "no way through"; permanent_blocking
/// office 14241326765918142331: shuttling between two landmarks). A
/// person of 0.3 m radius shows five returns or more out to 6 m.
const CAME_RETURNS: usize = 5;

/// The fewest returns a sweep must have of a thing for its view to tell
/// whether it moves: one or two returns are a glancing view of a face (a
/// box against a wall seen along it), and land anywhere along it. A
/// person half a metre wide has three at 10 m.
const SOLID_RETURNS: usize = 3;

/// Whether the glimpses of a track over the window show it moving: over
/// most of the window (so that one jump of a still thing is not a pace),
/// between its first and last solid views, its centre went faster than
/// `speed`, a quarter of its returns had arrived on cells seen free, and
/// it left the cells it was on.
fn moves(history: &VecDeque<Glimpse>, window: f64, speed: f64) -> bool {
    let solid = |g: &&Glimpse| g.cells.len() >= SOLID_RETURNS;
    let (Some(a), Some(b)) = (history.iter().find(solid), history.iter().rev().find(solid)) else {
        return false;
    };
    let span = b.t - a.t;
    if span < 0.75 * window || dist(a.centre, b.centre) <= speed * span {
        return false;
    }
    let returns: usize = history.iter().map(|g| g.cells.len()).sum();
    let arrived: usize = history.iter().map(|g| g.arrived).sum();
    let stayed = b.cells.iter().filter(|c| a.cells.contains(c)).count();
    4 * arrived >= returns && 5 * stayed <= b.cells.len()
}

fn dist(a: (f64, f64), b: (f64, f64)) -> f64 {
    (a.0 - b.0).hypot(a.1 - b.1)
}

/// The distance between the ends of a segment, metres.
fn extent(hits: &[Hit], s: &[usize]) -> f64 {
    match (s.first(), s.last()) {
        (Some(&a), Some(&b)) => dist(hits[a].at, hits[b].at),
        _ => 0.0,
    }
}

fn centre(hits: &[Hit], s: &[usize]) -> (f64, f64) {
    let n = s.len().max(1) as f64;
    let (x, y) = s.iter().fold((0.0, 0.0), |(x, y), &h| {
        (x + hits[h].at.0, y + hits[h].at.1)
    });
    (x / n, y / n)
}

/// Splits the hits `which` (in beam order, read every `stride` of
/// `beams`) where neighbouring ones are not of one surface: more than a
/// beam missing between them, or further apart than `gap` and what the
/// beams' spacing allows. The first and last segments of a full turn join
/// across its seam.
fn segment(
    hits: &[Hit],
    which: &[usize],
    beams: usize,
    stride: usize,
    gap: f64,
) -> Vec<Vec<usize>> {
    let n = beams.max(1);
    let joined = |a: &Hit, b: &Hit| {
        let apart = (b.beam % n + n - a.beam % n) % n;
        apart <= 2 * stride.max(1) && dist(a.at, b.at) <= gap + 2.5 * a.spacing.max(b.spacing)
    };
    let mut out: Vec<Vec<usize>> = Vec::new();
    for &i in which {
        match out.last_mut() {
            Some(s) if joined(&hits[s[s.len() - 1]], &hits[i]) => s.push(i),
            _ => out.push(vec![i]),
        }
    }
    if out.len() > 1 {
        let (first, last) = (&out[0], &out[out.len() - 1]);
        if joined(&hits[last[last.len() - 1]], &hits[first[0]]) {
            let mut tail = out.pop().unwrap_or_default();
            tail.extend_from_slice(&out[0]);
            out[0] = tail;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn config() -> TrackerConfig {
        TrackerConfig {
            mover_speed_mps: 0.3,
            window_s: 1.0,
            segment_gap_m: 0.15,
            max_range_m: 8.0,
        }
    }

    /// Hits of beams `from..to` along a short line from `(x, y)`, on
    /// cells seen free before or not.
    fn seen(from: usize, to: usize, (x, y): (f64, f64), arrived: bool) -> Vec<Hit> {
        (from..to)
            .map(|b| Hit {
                beam: b,
                at: (x + 0.02 * (b - from) as f64, y),
                range: 1.0,
                spacing: 0.02,
                // One cell every 2 cm of the grid frame's x, along the line.
                cell: ((x + 0.02 * (b - from) as f64) * 50.0).round().max(0.0) as usize
                    + 10_000 * (y.max(-100.0) + 100.0).round() as usize,
                arrived,
            })
            .collect()
    }

    /// A still thing's returns: on its own surface.
    fn blob(from: usize, to: usize, at: (f64, f64)) -> Vec<Hit> {
        seen(from, to, at, false)
    }

    /// A walker's returns: where the beams saw nobody before.
    fn walker(from: usize, to: usize, at: (f64, f64)) -> Vec<Hit> {
        seen(from, to, at, true)
    }

    #[test]
    fn a_sweep_of_scattered_clutter_keeps_at_most_the_cap_of_tracks() {
        // 2048 single returns on alternate beams, 0.5 m apart: 2048
        // segments, each new.
        let mut tr = Tracker::new(config());
        for k in 0..3 {
            let hits: Vec<Hit> = (0..2048)
                .flat_map(|i| {
                    blob(
                        2 * i,
                        2 * i + 1,
                        (0.5 * (i % 16) as f64, 0.5 * (i / 16) as f64),
                    )
                })
                .map(|mut h| {
                    h.range = 1.0;
                    h
                })
                .collect();
            tr.update(0.1 * f64::from(k), &hits, 4096, 1);
            assert!(tr.tracks.len() <= MAX_TRACKS, "{}", tr.tracks.len());
        }
    }

    #[test]
    fn a_thing_that_stands_still_is_never_moving_and_a_walker_is_a_person() {
        let mut tr = Tracker::new(config());
        for k in 0..30 {
            let t = 0.1 * f64::from(k);
            // One stands at (2, 0); one walks at 0.8 m/s from (0, 3).
            let mut hits = blob(10, 20, (2.0, 0.0));
            hits.extend(walker(100, 110, (0.08 * f64::from(k), 3.0)));
            // A long face seen sliding as the robot drives along it: its
            // centre moves, but on its own surface.
            hits.extend(blob(200, 210, (0.05 * f64::from(k), -3.0)));
            tr.update(t, &hits, 360, 1);
        }
        assert_eq!(tr.tracks.len(), 3);
        let by_y = |y: f64| {
            tr.tracks
                .iter()
                .find(|t| (t.history[0].centre.1 - y).abs() < 0.5)
                .unwrap()
        };
        assert!(!by_y(0.0).moving && !by_y(0.0).person, "the one standing");
        assert!(by_y(3.0).moving && by_y(3.0).person, "the walker");
        assert!(!by_y(-3.0).moving && !by_y(-3.0).person, "the sliding face");
    }

    #[test]
    fn glancing_returns_scattered_along_a_face_are_no_walker() {
        // A box against a wall seen along its face: a return or two a
        // sweep, landing anywhere along it (some on cells seen free just
        // in front of it), their centre sliding at 0.4 m/s.
        let mut tr = Tracker::new(config());
        for k in 0..30 {
            let t = 0.1 * f64::from(k);
            let x = 10.0 + 0.3 * f64::from(k % 4) + 0.04 * f64::from(k);
            tr.update(t, &seen(10, 11, (x, 15.6), k % 2 == 0), 360, 1);
        }
        assert!(tr.tracks.iter().all(|t| !t.person));
    }

    #[test]
    fn one_standing_where_the_beams_saw_nobody_is_a_person_who_came_there() {
        let mut tr = Tracker::new(config());
        for k in 0..20 {
            let t = 0.1 * f64::from(k);
            tr.update(t, &walker(10, 20, (2.0, 0.0)), 360, 1);
        }
        assert_eq!(tr.tracks.len(), 1);
        assert!(tr.tracks[0].person && !tr.tracks[0].moving);
    }

    #[test]
    fn a_glancing_view_of_three_returns_on_cells_seen_free_is_no_person_who_came() {
        // A bin passed close: three returns a sweep, two of them on cells
        // that beams grazing it from before had crossed.
        let mut tr = Tracker::new(config());
        for k in 0..20 {
            let t = 0.1 * f64::from(k);
            let mut hits = seen(10, 13, (2.0, 0.0), true);
            hits[1].arrived = false;
            tr.update(t, &hits, 360, 1);
        }
        assert_eq!(tr.tracks.len(), 1);
        assert!(!tr.tracks[0].person);
        // Five returns, all on cells seen free: someone came there.
        let mut tr = Tracker::new(config());
        for k in 0..20 {
            let t = 0.1 * f64::from(k);
            tr.update(t, &seen(10, 15, (2.0, 0.0), true), 360, 1);
        }
        assert!(tr.tracks[0].person);
    }

    #[test]
    fn a_door_that_shows_more_of_itself_as_the_robot_comes_is_no_walker() {
        // Seen from 10 m, a shut door shows 16 cm more of itself each
        // sweep, its returns fall on other cells each time (the pose's
        // noise at that range) and on cells grazing beams had crossed: its
        // centre moves at 0.8 m/s as a walker's would. It is 2 m wide.
        let mut tr = Tracker::new(config());
        for k in 0..30 {
            let t = 0.1 * f64::from(k);
            let at = (2.0, 0.5 * f64::from(k % 2));
            tr.update(t, &walker(100, 200 + 8 * k as usize, at), 720, 1);
        }
        assert!(
            tr.tracks.iter().all(|t| !t.person && !t.moving),
            "a door taken for a walker"
        );
        // The same returns from someone 0.2 m wide, walking: a walker.
        let walking = {
            let mut tr = Tracker::new(config());
            for k in 0..30 {
                let t = 0.1 * f64::from(k);
                let at = (2.0 + 0.08 * f64::from(k), 0.5 * f64::from(k % 2));
                tr.update(t, &walker(100, 110, at), 720, 1);
            }
            tr.tracks.iter().any(|t| t.person)
        };
        assert!(walking);
    }

    #[test]
    fn a_wall_that_came_where_the_beams_saw_nothing_is_no_person() {
        // A wall seen from a pose gone astray: a metre of returns on cells
        // seen free.
        let mut tr = Tracker::new(config());
        for k in 0..20 {
            let t = 0.1 * f64::from(k);
            tr.update(t, &walker(10, 60, (2.0, 0.0)), 360, 1);
        }
        assert!(tr.tracks.iter().all(|t| !t.person));
    }

    #[test]
    fn one_jump_of_a_still_thing_is_no_pace() {
        let mut tr = Tracker::new(config());
        for k in 0..30 {
            let t = 0.1 * f64::from(k);
            // The EKF corrects the pose at 1 s: every return jumps 0.2 m,
            // some onto cells seen free.
            let x = if k < 10 { 2.0 } else { 2.2 };
            let mut hits = seen(10, 20, (x, 0.0), false);
            // A third of them onto cells seen free.
            for h in hits.iter_mut().step_by(3) {
                h.arrived = k == 10;
            }
            tr.update(t, &hits, 360, 1);
        }
        assert_eq!(tr.tracks.len(), 1);
        assert!(!tr.tracks[0].person);
    }

    #[test]
    fn a_walker_who_stops_is_no_longer_moving_but_stays_a_person() {
        let mut tr = Tracker::new(config());
        for k in 0..40 {
            let t = 0.1 * f64::from(k);
            let x = 0.08 * f64::from(k.min(15));
            tr.update(t, &walker(100, 110, (x, 3.0)), 360, 1);
        }
        assert_eq!(tr.tracks.len(), 1);
        assert!(!tr.tracks[0].moving && tr.tracks[0].person);
    }

    #[test]
    fn segments_split_at_gaps_and_join_across_the_seam_of_a_full_turn() {
        let mut hits = blob(0, 3, (1.0, 0.0));
        hits.extend(blob(50, 53, (0.0, 1.0)));
        let mut seam = blob(357, 360, (0.94, 0.0));
        hits.append(&mut seam);
        let all: Vec<usize> = (0..hits.len()).collect();
        let s = segment(&hits, &all, 360, 1, 0.15);
        assert_eq!(s.len(), 2, "{s:?}");
        assert_eq!(s[0].len(), 6);
    }

    #[test]
    fn a_track_not_seen_for_a_second_is_dropped() {
        let mut tr = Tracker::new(config());
        tr.update(0.0, &blob(10, 20, (2.0, 0.0)), 360, 1);
        tr.update(0.5, &[], 360, 1);
        assert_eq!(tr.tracks.len(), 1);
        tr.update(1.6, &[], 360, 1);
        assert!(tr.tracks.is_empty());
    }
}
