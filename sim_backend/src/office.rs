//! The office map of the shipped scenarios, after the paper's Fig. 9:
//! 30 m × 20 m at 5 cm, rooms off a corridor that runs in a ring (a loop,
//! so every corridor point can be reached two ways), doors one metre wide,
//! and a middle room with doors on both sides (a second loop).
//!
//! `petrinav sim office-map -o config/maps/office.yaml` writes it as a ROS
//! map_server YAML + PGM pair; `config/maps/office.*` were made that way.
//!
//! Layout, in metres (walls 0.15 m thick):
//!
//! ```text
//!  y=20 +-------+-------+-------+-------+
//!       |  N1   |  N2   |  N3   |  N4   |   north rooms, doors at y=16
//!  y=16 +--d----+--d----+---d---+----d--+
//!       | W2  |       corridor       | E2 |
//!  y=10 +     d  +-----+--d--+-----+  d   +   west/east rooms, doors at x=4 / x=26
//!       | W1  d  | I1  | I2  | I3  |  d E1|   inner rooms I1..I3 (x 6..24, y 6..14)
//!  y=4  +--d----+--d----+---d---+----d--+   inner doors at y=6; I2 also at y=14
//!       |  S1   |  S2   |  S3   |  S4   |   south rooms, doors at y=4
//!  y=0  +-------+-------+-------+-------+
//!       x=0                            x=30
//! ```

use interfaces::geometry::Pose2D;
use interfaces::maps::{GridMap, FREE, OCCUPIED};

/// Width in metres.
pub const WIDTH_M: f64 = 30.0;
/// Height in metres.
pub const HEIGHT_M: f64 = 20.0;
/// Metres per cell.
pub const RESOLUTION: f64 = 0.05;
const WALL: f64 = 0.15;
const DOOR: f64 = 1.0;

/// A horizontal wall at `y` from `x0` to `x1`, or a vertical one.
enum Wall {
    H { y: f64, x0: f64, x1: f64 },
    V { x: f64, y0: f64, y1: f64 },
}

fn walls() -> Vec<Wall> {
    use Wall::{H, V};
    let mut w = vec![
        // The building.
        H {
            y: 0.0,
            x0: 0.0,
            x1: WIDTH_M,
        },
        H {
            y: HEIGHT_M,
            x0: 0.0,
            x1: WIDTH_M,
        },
        V {
            x: 0.0,
            y0: 0.0,
            y1: HEIGHT_M,
        },
        V {
            x: WIDTH_M,
            y0: 0.0,
            y1: HEIGHT_M,
        },
        // The corridor ring's outer walls.
        H {
            y: 4.0,
            x0: 0.0,
            x1: WIDTH_M,
        },
        H {
            y: 16.0,
            x0: 0.0,
            x1: WIDTH_M,
        },
        V {
            x: 4.0,
            y0: 4.0,
            y1: 16.0,
        },
        V {
            x: 26.0,
            y0: 4.0,
            y1: 16.0,
        },
        // West and east rooms split at y = 10.
        H {
            y: 10.0,
            x0: 0.0,
            x1: 4.0,
        },
        H {
            y: 10.0,
            x0: 26.0,
            x1: WIDTH_M,
        },
        // The inner block and its three rooms.
        H {
            y: 6.0,
            x0: 6.0,
            x1: 24.0,
        },
        H {
            y: 14.0,
            x0: 6.0,
            x1: 24.0,
        },
        V {
            x: 6.0,
            y0: 6.0,
            y1: 14.0,
        },
        V {
            x: 24.0,
            y0: 6.0,
            y1: 14.0,
        },
        V {
            x: 12.0,
            y0: 6.0,
            y1: 14.0,
        },
        V {
            x: 18.0,
            y0: 6.0,
            y1: 14.0,
        },
    ];
    // South and north rooms split every 7.5 m.
    for x in [7.5, 15.0, 22.5] {
        w.push(V {
            x,
            y0: 0.0,
            y1: 4.0,
        });
        w.push(V {
            x,
            y0: 16.0,
            y1: HEIGHT_M,
        });
    }
    w
}

/// Door centres: (x, y, horizontal wall?).
fn doors() -> Vec<(f64, f64, bool)> {
    let mut d = Vec::new();
    for x in [5.75, 11.25, 18.75, 24.25] {
        d.push((x, 4.0, true));
        d.push((x, 16.0, true));
    }
    for y in [7.0, 13.0] {
        d.push((4.0, y, false));
        d.push((26.0, y, false));
    }
    for x in [9.0, 15.0, 21.0] {
        d.push((x, 6.0, true));
    }
    d.push((15.0, 14.0, true));
    d
}

/// The door centres, for scenarios that close one.
pub fn door_centres() -> Vec<(f64, f64)> {
    doors().into_iter().map(|(x, y, _)| (x, y)).collect()
}

/// Builds the office grid: walls occupied, everything else free.
pub fn generate() -> GridMap {
    let (w, h) = (
        (WIDTH_M / RESOLUTION).round() as usize,
        (HEIGHT_M / RESOLUTION).round() as usize,
    );
    let mut g = GridMap::unknown(w, h, RESOLUTION, Pose2D::default());
    g.cells.iter_mut().for_each(|c| *c = FREE);
    let mut fill = |x0: f64, y0: f64, x1: f64, y1: f64, v: i8| {
        let c0 = (x0 / RESOLUTION).floor().max(0.0) as usize;
        let r0 = (y0 / RESOLUTION).floor().max(0.0) as usize;
        let c1 = ((x1 / RESOLUTION).ceil() as usize).min(w);
        let r1 = ((y1 / RESOLUTION).ceil() as usize).min(h);
        for r in r0..r1 {
            for c in c0..c1 {
                g.cells[r * w + c] = v;
            }
        }
    };
    let half = WALL / 2.0;
    for wall in walls() {
        match wall {
            Wall::H { y, x0, x1 } => fill(x0 - half, y - half, x1 + half, y + half, OCCUPIED),
            Wall::V { x, y0, y1 } => fill(x - half, y0 - half, x + half, y1 + half, OCCUPIED),
        }
    }
    for (x, y, horizontal) in doors() {
        if horizontal {
            fill(
                x - DOOR / 2.0,
                y - half - 0.01,
                x + DOOR / 2.0,
                y + half + 0.01,
                FREE,
            );
        } else {
            fill(
                x - half - 0.01,
                y - DOOR / 2.0,
                x + half + 0.01,
                y + DOOR / 2.0,
                FREE,
            );
        }
    }
    g
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::VecDeque;

    /// Free cells reachable from `start` by 4-neighbour steps.
    fn reachable(g: &GridMap, start: (usize, usize)) -> Vec<bool> {
        let mut seen = vec![false; g.cells.len()];
        let mut q = VecDeque::from([start]);
        seen[start.1 * g.width + start.0] = true;
        while let Some((c, r)) = q.pop_front() {
            for (dc, dr) in [(1i64, 0i64), (-1, 0), (0, 1), (0, -1)] {
                let (nc, nr) = (c as i64 + dc, r as i64 + dr);
                if nc < 0 || nr < 0 || nc >= g.width as i64 || nr >= g.height as i64 {
                    continue;
                }
                let i = nr as usize * g.width + nc as usize;
                if !seen[i] && g.cells[i] == FREE {
                    seen[i] = true;
                    q.push_back((nc as usize, nr as usize));
                }
            }
        }
        seen
    }

    fn cell(g: &GridMap, x: f64, y: f64) -> (usize, usize) {
        g.world_to_cell(x, y).unwrap()
    }

    #[test]
    fn office_is_thirty_by_twenty_metres_at_five_centimetres() {
        let g = generate();
        assert_eq!((g.width, g.height), (600, 400));
        assert_eq!(g.resolution, 0.05);
    }

    #[test]
    fn every_room_opens_onto_the_corridor() {
        let g = generate();
        let seen = reachable(&g, cell(&g, 5.0, 10.0));
        for (name, x, y) in [
            ("S1", 2.0, 2.0),
            ("S4", 28.0, 2.0),
            ("N2", 11.0, 18.0),
            ("W1", 2.0, 7.0),
            ("E2", 28.0, 13.0),
            ("I1", 9.0, 10.0),
            ("I2", 15.0, 10.0),
            ("I3", 21.0, 10.0),
        ] {
            let (c, r) = cell(&g, x, y);
            assert!(seen[r * g.width + c], "room {name} is cut off");
        }
    }

    fn block(g: &mut GridMap, x0: f64, x1: f64, y0: f64, y1: f64) {
        for r in 0..g.height {
            for c in 0..g.width {
                let (x, y) = g.cell_to_world((c, r));
                if (x0..x1).contains(&x) && (y0..y1).contains(&y) {
                    g.set((c, r), OCCUPIED);
                }
            }
        }
    }

    fn connected(g: &GridMap, from: (f64, f64), to: (f64, f64)) -> bool {
        let seen = reachable(g, cell(g, from.0, from.1));
        let (c, r) = cell(g, to.0, to.1);
        seen[r * g.width + c]
    }

    #[test]
    fn the_corridor_is_a_loop() {
        let (west, east) = ((5.0, 5.0), (25.0, 5.0));
        // A blocked south corridor leaves the north one.
        let mut g = generate();
        block(&mut g, 9.9, 10.1, 4.0, 6.0);
        assert!(connected(&g, west, east));
        // Both blocked west of every inner door: cut off.
        block(&mut g, 9.9, 10.1, 14.0, 16.0);
        assert!(!connected(&g, west, east));
    }

    #[test]
    fn the_middle_room_is_a_second_loop() {
        let (west, east) = ((5.0, 5.0), (25.0, 5.0));
        // South blocked east of the middle room's door, north blocked west of
        // its other door: the way left runs through the room.
        let mut g = generate();
        block(&mut g, 16.9, 17.1, 4.0, 6.0);
        block(&mut g, 12.9, 13.1, 14.0, 16.0);
        assert!(connected(&g, west, east));
        block(&mut g, 14.0, 16.0, 13.8, 14.2);
        assert!(!connected(&g, west, east));
    }
}
