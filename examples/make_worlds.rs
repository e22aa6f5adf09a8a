//! Writes the simulator's built-in worlds and routes into `maps/` (map_server YAML + PGM
//! and a waypoints file). The bundled logs are then made with `gridslam simulate`; see
//! "The bundled worlds and logs" in the README.
//!
//! The 1 km loop's worlds (`maps/long_loop`, `maps/open_ground` and
//! `maps/plain_corridor_loop`, 7260 × 3260 cells) and the hall's (`maps/hall`,
//! 1840 × 1320 cells) are written as PNGs (the
//! preview writer's grey levels are map_server's), which compresses its courtyard and
//! margins to a small file; `load_map` reads PGM and PNG alike.
//!
//! Run: `cargo run --release --example make_worlds`

use gridslam::export::{save_map, save_preview, write_bytes_atomically};
use gridslam::sim::{
    corridor_route, corridor_world, hall_route, hall_world, long_loop_route, long_loop_world,
    loop_route, loop_world, office_route, office_world, open_ground_world,
    plain_corridor_loop_world, twin_rooms_route, twin_rooms_world, Route,
};
use std::path::Path;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    for (name, world, route) in [
        ("office", office_world(), office_route()),
        ("loop", loop_world(), loop_route()),
        ("long_loop", long_loop_world(), long_loop_route()),
        ("open_ground", open_ground_world(), long_loop_route()),
        (
            "plain_corridor_loop",
            plain_corridor_loop_world(),
            long_loop_route(),
        ),
        ("twin_rooms", twin_rooms_world(), twin_rooms_route()),
        ("hall", hall_world(), hall_route()),
        ("corridor", corridor_world(), corridor_route()),
    ] {
        let dir = Path::new("maps").join(name);
        std::fs::create_dir_all(&dir)?;
        let (pgm, yaml) = (dir.join("world.pgm"), dir.join("world.yaml"));
        save_map(&world, &pgm, &yaml)?;
        if ["long_loop", "open_ground", "plain_corridor_loop", "hall"].contains(&name) {
            save_preview(&world, &[], &dir.join("world.png"), 1)?;
            let text = std::fs::read_to_string(&yaml)?.replace("world.pgm", "world.png");
            write_bytes_atomically(&yaml, text.as_bytes())?;
            std::fs::remove_file(&pgm)?;
        }
        let route = Route::new(route)?;
        write_bytes_atomically(&dir.join("route.txt"), route.to_text().as_bytes())?;
        println!(
            "{}: {}×{} cells, route {:.0} m",
            dir.display(),
            world.width,
            world.height,
            route.length_m()
        );
    }
    Ok(())
}
