//! The baked normal maps' table in docs/PERFORMANCE.md: one grammar
//! plant's levels of detail rendered close up with and without their
//! baked maps, against the full level at the same view.
//!
//! ```sh
//! cargo run --release --example lod_normal_maps -- ecosystems/plants/shrub.lsys 7
//! cargo run --release --example lod_normal_maps -- ecosystems/plants/shrub.lsys 7 whitted 0.12 0.2
//! ```
//!
//! Arguments: the grammar (default the conifer), the derivation seed
//! (default 1), `whitted` (16 spp, nearly noise-free) or `path` (64 spp),
//! and the view's aim (height up the plant's bounds, 0.5) and zoom (1: the
//! whole plant fills the frame; 0.25 a quarter of that distance).

use std::time::Instant;
use sylva::bench::lod_maps::{CloseUp, compare_levels};
use sylva::lod::LodChain;
use sylva::lsystem::LSystem;
use sylva::render::IntegratorKind;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let grammar = args
        .first()
        .map_or("ecosystems/plants/conifer.lsys", String::as_str);
    let seed: u64 = args.get(1).map_or(Ok(1), |s| s.parse())?;
    let mut view = CloseUp::default();
    if args.get(2).is_some_and(|a| a == "path") {
        view.integrator = IntegratorKind::Path;
        view.spp = 64;
        view.max_depth = 4;
    }
    if let (Some(aim), Some(zoom)) = (args.get(3), args.get(4)) {
        (view.aim, view.zoom) = (aim.parse()?, zoom.parse()?);
    }
    let lsys = LSystem::parse_file(grammar)?;
    let string = lsys.derive(None, seed)?;
    let start = Instant::now();
    let chain = LodChain::from_lsystem(&lsys, &string, 6)?;
    let chain_s = start.elapsed().as_secs_f64();
    let start = Instant::now();
    let maps = chain.bake_normal_maps();
    let bake_s = start.elapsed().as_secs_f64();
    println!(
        "{grammar} seed {seed}: chain {chain_s:.2} s, maps baked in {bake_s:.2} s; {}x{} px, {} spp, {:?}",
        view.width, view.height, view.spp, view.integrator
    );
    let meshes: Vec<_> = chain.levels.iter().map(|l| l.mesh.clone()).collect();
    println!(
        "| level | triangles | map | MAE without | MAE with | RMSE without | RMSE with | samples/s with / without |"
    );
    println!("|---|---|---|---|---|---|---|---|");
    for r in compare_levels(&meshes, &maps, &view) {
        let map = match &maps[r.level] {
            Some(m) => format!(
                "{}x{}, {} KiB, {:.1} -> {:.1} deg",
                m.width(),
                m.height(),
                r.map_bytes / 1024,
                m.stats.error_without_degrees,
                m.stats.error_with_degrees
            ),
            None => "-".into(),
        };
        println!(
            "| {} | {} | {map} | {:.5} | {:.5} | {:.5} | {:.5} | {:.3} |",
            r.level,
            r.triangles,
            r.without.mean_abs,
            r.with.mean_abs,
            r.without.rmse,
            r.with.rmse,
            r.samples_per_s_with / r.samples_per_s_without
        );
    }
    Ok(())
}
