//! ROS map_server loading on the real Nav2 maps in `shared/maps/nav2/`.

use std::path::PathBuf;

use interfaces::map_server::{self, MapMode};
use interfaces::maps::{FREE, OCCUPIED, UNKNOWN};

fn nav2(name: &str) -> PathBuf {
    let shared = match std::env::var_os("PETRINAV_SHARED") {
        Some(p) => PathBuf::from(p),
        None => PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared"),
    };
    shared.join("maps/nav2").join(name)
}

/// Width, height and the raw pixel bytes of a binary PGM, read without the
/// crate's decoder, as an independent reference.
fn pgm_pixels(name: &str) -> (usize, usize, Vec<u8>) {
    let bytes = std::fs::read(nav2(name)).expect("map image (set PETRINAV_SHARED)");
    let mut fields = Vec::new();
    let mut i = 0;
    while fields.len() < 4 {
        if bytes[i] == b'#' {
            while bytes[i] != b'\n' {
                i += 1;
            }
        } else if bytes[i].is_ascii_whitespace() {
            i += 1;
        } else {
            let start = i;
            while !bytes[i].is_ascii_whitespace() {
                i += 1;
            }
            fields.push(String::from_utf8_lossy(&bytes[start..i]).into_owned());
        }
    }
    assert_eq!(fields[0], "P5");
    assert_eq!(fields[3], "255");
    let (w, h) = (fields[1].parse().unwrap(), fields[2].parse().unwrap());
    (w, h, bytes[i + 1..].to_vec())
}

#[test]
fn every_nav2_map_loads_with_its_yaml_metadata() {
    for (name, res, ox, oy) in [
        ("100by100_10", 0.05, 0.0, 0.0),
        ("100by100_20", 0.05, 0.0, 0.0),
        ("depot", 0.05, 0.0, 0.0),
        ("map_circular", 0.05, -10.0, -10.0),
        ("tb3_sandbox", 0.05, -10.0, -10.0),
        ("warehouse", 0.03, -15.1, -25.0),
    ] {
        let (grid, meta) = map_server::load(&nav2(&format!("{name}.yaml"))).unwrap();
        let (w, h, pixels) = pgm_pixels(&format!("{name}.pgm"));
        assert_eq!((grid.width, grid.height), (w, h), "{name}");
        assert_eq!(pixels.len(), w * h, "{name}");
        assert_eq!(grid.resolution, res, "{name}");
        assert_eq!((grid.origin.x, grid.origin.y), (ox, oy), "{name}");
        assert_eq!(meta.mode, MapMode::Trinary, "{name}");
        // Every cell follows the rule of the shared README, from the raw bytes;
        // the image's first row is the grid's top row.
        for row in 0..h {
            for col in 0..w {
                let v = f64::from(pixels[row * w + col]);
                let p = if meta.negate { v } else { 255.0 - v } / 255.0;
                let want = if p > meta.occupied_thresh {
                    OCCUPIED
                } else if p < meta.free_thresh {
                    FREE
                } else {
                    UNKNOWN
                };
                assert_eq!(
                    grid.get((col, h - 1 - row)),
                    Some(want),
                    "{name} pixel ({col}, {row})"
                );
            }
        }
        let (free, occupied, _) = grid.census();
        assert!(
            free > 0 && occupied > 0,
            "{name}: {free} free, {occupied} occupied"
        );
    }
}

#[test]
fn denser_benchmark_field_has_more_obstacles() {
    let (sparse, _) = map_server::load(&nav2("100by100_10.yaml")).unwrap();
    let (dense, _) = map_server::load(&nav2("100by100_20.yaml")).unwrap();
    assert!(dense.census().1 > sparse.census().1);
}

#[test]
fn saving_and_loading_a_map_keeps_every_cell() {
    let (grid, _) = map_server::load(&nav2("depot.yaml")).unwrap();
    let dir = std::env::temp_dir().join(format!("petrinav-map-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let yaml = dir.join("depot_copy.yaml");
    map_server::save(&grid, &yaml, MapMode::Trinary).unwrap();
    let (back, meta) = map_server::load(&yaml).unwrap();
    assert_eq!(meta.image, dir.join("depot_copy.pgm"));
    assert_eq!(back, grid);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_missing_image_is_an_error_naming_the_file() {
    let dir = std::env::temp_dir().join(format!("petrinav-map-missing-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let yaml = dir.join("m.yaml");
    std::fs::write(
        &yaml,
        "image: nowhere.pgm\nresolution: 0.05\norigin: [0, 0, 0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.25\n",
    )
    .unwrap();
    let e = map_server::load(&yaml).unwrap_err().to_string();
    assert!(e.contains("nowhere.pgm"), "{e}");
    std::fs::write(dir.join("bad.pgm"), b"P5\n2 2\n255\n\x00").unwrap();
    std::fs::write(
        &yaml,
        "image: bad.pgm\nresolution: 0.05\norigin: [0, 0, 0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.25\n",
    )
    .unwrap();
    let e = map_server::load(&yaml).unwrap_err().to_string();
    assert!(e.contains("bad.pgm") && e.contains("decode"), "{e}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn raw_and_scale_modes_round_trip_through_files() {
    use interfaces::geometry::Pose2D;
    use interfaces::maps::GridMap;
    let mut grid = GridMap::unknown(5, 3, 0.1, Pose2D::new(1.0, -2.0, 0.0));
    for (k, v) in [0i8, 10, 40, 60, 90, 100, UNKNOWN, 1, 99, 50, 33, 67]
        .iter()
        .enumerate()
    {
        grid.set((k % 5, k / 5), *v);
    }
    let dir = std::env::temp_dir().join(format!("petrinav-modes-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let yaml = dir.join("raw.yaml");
    map_server::save(&grid, &yaml, MapMode::Raw).unwrap();
    let (back, meta) = map_server::load(&yaml).unwrap();
    assert_eq!(meta.mode, MapMode::Raw);
    assert_eq!(back, grid, "raw mode keeps every value");
    let yaml = dir.join("scale.yaml");
    map_server::save(&grid, &yaml, MapMode::Scale).unwrap();
    let (back, meta) = map_server::load(&yaml).unwrap();
    assert_eq!(meta.mode, MapMode::Scale);
    assert_eq!(back, grid, "scale mode keeps every value");
    let yaml = dir.join("trinary.yaml");
    map_server::save(&grid, &yaml, MapMode::Trinary).unwrap();
    let (back, _) = map_server::load(&yaml).unwrap();
    let want: Vec<i8> = grid
        .cells
        .iter()
        .map(|&v| match v {
            UNKNOWN => UNKNOWN,
            v if v >= 65 => OCCUPIED,
            v if v <= 19 => FREE,
            _ => UNKNOWN,
        })
        .collect();
    assert_eq!(back.cells, want, "trinary keeps unknown cells unknown");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_map_larger_than_the_limit_is_refused_from_its_header() {
    let dir = std::env::temp_dir().join(format!("petrinav-huge-map-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    // A header claiming 20 000 × 20 000 cells, and almost no pixels.
    std::fs::write(dir.join("huge.pgm"), b"P5\n20000 20000\n255\n\x00\x00").unwrap();
    let yaml = dir.join("huge.yaml");
    std::fs::write(
        &yaml,
        "image: huge.pgm\nresolution: 0.05\norigin: [0, 0, 0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n",
    )
    .unwrap();
    let Err(err) = interfaces::map_server::load(&yaml) else {
        panic!("a 20 000 × 20 000 map was loaded");
    };
    let msg = err.to_string();
    assert!(
        msg.contains("huge.pgm") && msg.contains("20000 × 20000"),
        "{msg}"
    );
    assert!(matches!(
        err,
        interfaces::map_server::MapError::TooLarge { .. }
    ));
    std::fs::remove_dir_all(&dir).unwrap();
}
