//! Writes the simulator's built-in worlds and routes into `maps/` (map_server YAML + PGM
//! and a waypoints file). The bundled logs are then made with `gridslam simulate`; see
//! "The bundled worlds and logs" in the README.
//!
//! Run: `cargo run --release --example make_worlds`

use gridslam::export::{save_map, write_bytes_atomically};
use gridslam::sim::{loop_route, loop_world, office_route, office_world, Route};
use std::path::Path;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    for (name, world, route) in [
        ("office", office_world(), office_route()),
        ("loop", loop_world(), loop_route()),
    ] {
        let dir = Path::new("maps").join(name);
        std::fs::create_dir_all(&dir)?;
        save_map(&world, &dir.join("world.pgm"), &dir.join("world.yaml"))?;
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
