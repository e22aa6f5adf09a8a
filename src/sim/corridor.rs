//! A plain corridor longer than the laser's reach, between two furnished rooms
//! (`maps/corridor`).
//!
//! Two 10 m × 10 m rooms with pillars and furniture, joined by a corridor 2 m wide and 60 m
//! long whose walls have no door, pilaster or niche. In the corridor a scan sees two
//! parallel lines and nothing ahead that tells how far the robot has gone: the scans fix
//! the robot's position across the corridor and its heading, never its position along it.
//! Only the odometry knows the corridor's length, so a mapper that lets the scans overrule
//! the odometry there maps it short or long (the README's "featureless corridors").

use super::world::{blank_world, draw_rect_walls, draw_wall, fill_rect};
use crate::export::{CellState, OccupancyImage};
use crate::geometry::Point2;

/// Side of the two square rooms, metres.
const ROOM_M: f64 = 10.0;
/// Length of the corridor between the rooms (wall line to wall line), metres.
pub const CORRIDOR_LENGTH_M: f64 = 60.0;
/// The corridor's wall lines lie at y = 4 and y = 6 m (centre line y = 5 m).
const CORRIDOR_Y: (f64, f64) = (4.0, 6.0);

const fn p(x: f64, y: f64) -> Point2 {
    Point2::new(x, y)
}

/// West end (x) of the corridor: the east wall of the west room, metres.
pub const CORRIDOR_START_X_M: f64 = ROOM_M;

/// The corridor world (see the module docs). It spans `[0, 80] × [0, 10]` m (the rooms at
/// `[0, 10]` and `[70, 80]` in x, the corridor between them); the image adds 1 m of
/// `Unknown` margin, and everything outside the rooms and the corridor is `Unknown`.
pub fn corridor_world() -> OccupancyImage {
    let east = CORRIDOR_START_X_M + CORRIDOR_LENGTH_M;
    let width = east + ROOM_M;
    let mut img = blank_world(width, ROOM_M, 1.0);
    let (y0, y1) = CORRIDOR_Y;
    fill_rect(&mut img, p(0.0, 0.0), p(ROOM_M, ROOM_M), CellState::Free);
    fill_rect(&mut img, p(east, 0.0), p(width, ROOM_M), CellState::Free);
    fill_rect(&mut img, p(ROOM_M, y0), p(east, y1), CellState::Free);
    draw_rect_walls(&mut img, p(0.0, 0.0), p(ROOM_M, ROOM_M));
    draw_rect_walls(&mut img, p(east, 0.0), p(width, ROOM_M));
    draw_wall(&mut img, p(ROOM_M, y0), p(east, y0), super::world::WALL_M);
    draw_wall(&mut img, p(ROOM_M, y1), p(east, y1), super::world::WALL_M);
    // The corridor's mouths in the rooms' walls.
    let half = 0.5 * super::world::WALL_M;
    for x in [ROOM_M, east] {
        fill_rect(
            &mut img,
            p(x - 0.2, y0 + half),
            p(x + 0.2, y1 - half),
            CellState::Free,
        );
    }
    // Furniture and pillars, so that both rooms pin the robot's pose in every direction.
    let furniture = [
        (1.0, 0.3, 3.0, 1.2),
        (0.3, 6.0, 1.1, 8.5),
        (4.5, 8.8, 7.0, 9.7),
        (7.5, 0.3, 8.5, 2.0),
        (5.8, 2.8, 6.3, 3.3),
        (5.8, 6.7, 6.3, 7.2),
        (8.8, 8.0, 9.7, 9.0),
        (east + 1.0, 0.3, east + 2.5, 1.5),
        (east + 3.7, 2.7, east + 4.2, 3.2),
        (east + 3.7, 6.8, east + 4.2, 7.3),
        (east + 6.0, 8.6, east + 8.5, 9.7),
        (east + 8.9, 1.0, east + 9.7, 4.0),
        (east + 8.9, 6.5, east + 9.7, 7.5),
    ];
    for (x0, ya, x1, yb) in furniture {
        fill_rect(&mut img, p(x0, ya), p(x1, yb), CellState::Occupied);
    }
    img
}

/// The route of [`corridor_world`], 74.5 m: from the west room along the corridor's centre
/// line into the east room.
pub fn corridor_route() -> Vec<Point2> {
    let east = CORRIDOR_START_X_M + CORRIDOR_LENGTH_M;
    let yc = 0.5 * (CORRIDOR_Y.0 + CORRIDOR_Y.1);
    vec![p(2.0, yc), p(east + 6.5, yc)]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::{follow_route, MotionConfig, Route};

    #[test]
    fn the_corridor_walls_are_plain_for_its_whole_length() {
        let img = corridor_world();
        let (y0, y1) = CORRIDOR_Y;
        let mut x = CORRIDOR_START_X_M + 0.3;
        while x < CORRIDOR_START_X_M + CORRIDOR_LENGTH_M - 0.3 {
            assert_eq!(img.state_at(x, y0), CellState::Occupied, "x {x}");
            assert_eq!(img.state_at(x, y1), CellState::Occupied, "x {x}");
            for y in [y0 + 0.1, 5.0, y1 - 0.1] {
                assert_eq!(img.state_at(x, y), CellState::Free, "({x}, {y})");
            }
            assert_eq!(img.state_at(x, y0 - 0.2), CellState::Unknown, "x {x}");
            x += 0.05;
        }
    }

    #[test]
    fn the_corridor_route_runs_on_free_floor_from_room_to_room() {
        let img = corridor_world();
        let route = Route::new(corridor_route()).unwrap();
        assert!(route.length_m() > CORRIDOR_LENGTH_M + 10.0);
        for q in follow_route(&route, &MotionConfig::default()) {
            for (dx, dy) in [(0.0, 0.0), (0.5, 0.0), (-0.5, 0.0), (0.0, 0.5), (0.0, -0.5)] {
                assert_eq!(img.state_at(q.x + dx, q.y + dy), CellState::Free, "{q:?}");
            }
        }
    }
}
