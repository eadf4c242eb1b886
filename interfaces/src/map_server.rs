//! ROS `map_server` maps: a YAML file next to a PGM (or PNG) image.
//!
//! The YAML keys are those of Nav2's map server: `image` (relative to the
//! YAML file), `resolution`, `origin: [x, y, yaw]`, `negate`,
//! `occupied_thresh`, `free_thresh` and `mode` (`trinary`, the default,
//! `scale` or `raw`). Other keys (Nav2 writes `map_type`) are ignored, as
//! Nav2 ignores them.
//!
//! A pixel of value v (the mean of its colour channels) has occupancy
//! p = (255 − v)/255, or v/255 with `negate: 1`. Then:
//!
//! - `trinary`: p > occupied_thresh is occupied (100), p < free_thresh is
//!   free (0), anything between is unknown (−1);
//! - `scale`: as trinary at the ends, linear from 0 to 100 in between, and
//!   unknown where the pixel is transparent;
//! - `raw`: the pixel value itself, when it is 0..=100; unknown otherwise.
//!
//! The image's top row is the map's top row; [`GridMap`] keeps ROS's order
//! with row 0 at the bottom.
//!
//! The YAML is read by a small parser for exactly this flat format, so an
//! error names the file, the line and the key.

use std::path::{Path, PathBuf};

use crate::geometry::Pose2D;
use crate::maps::{GridMap, FREE, OCCUPIED, UNKNOWN};

/// How pixel values become occupancy.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MapMode {
    /// Occupied, free or unknown.
    Trinary,
    /// Occupied, free, or linear in between.
    Scale,
    /// Pixel values are occupancy values.
    Raw,
}

/// The contents of a map YAML file.
#[derive(Debug, Clone, PartialEq)]
pub struct MapMetadata {
    /// The image, resolved against the YAML file's folder.
    pub image: PathBuf,
    /// Metres per pixel.
    pub resolution: f64,
    /// Pose of the lower-left pixel.
    pub origin: Pose2D,
    /// White is occupied and black free.
    pub negate: bool,
    /// Occupancy above which a cell is occupied.
    pub occupied_thresh: f64,
    /// Occupancy below which a cell is free.
    pub free_thresh: f64,
    /// How values are read.
    pub mode: MapMode,
}

/// Why a map could not be read or written.
#[derive(Debug, thiserror::Error)]
pub enum MapError {
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// The YAML is malformed or a value is wrong.
    #[error("{path}:{line}: {message}")]
    Yaml {
        /// The YAML file.
        path: PathBuf,
        /// 1-based line, or 0 when a key is missing altogether.
        line: usize,
        /// What was wrong and what was expected.
        message: String,
    },
    /// The image could not be decoded.
    #[error("{path}: cannot decode the map image: {message}")]
    Image {
        /// The image file.
        path: PathBuf,
        /// The decoder's message.
        message: String,
    },
    /// The image has more cells than petrinav loads.
    #[error("{path}: the map is {width} × {height} cells; the most petrinav loads is {max} cells (10 000 × 10 000, 500 m square at 5 cm)")]
    TooLarge {
        /// The image file.
        path: PathBuf,
        /// Its width in cells.
        width: u32,
        /// Its height in cells.
        height: u32,
        /// [`MAX_MAP_CELLS`].
        max: usize,
    },
}

/// The most cells a map may have: 10 000 × 10 000. The simulator's world
/// takes about 13 bytes a cell to keep (18 while it is built), so this is
/// 1.3 GB; anything larger should be tiled.
pub const MAX_MAP_CELLS: usize = 100_000_000;

fn yaml_err(path: &Path, line: usize, message: impl Into<String>) -> MapError {
    MapError::Yaml {
        path: path.to_path_buf(),
        line,
        message: message.into(),
    }
}

/// A scalar or a flow list, with its line.
struct Entry {
    line: usize,
    value: String,
}

fn unquote(s: &str) -> &str {
    let s = s.trim();
    for q in ['"', '\''] {
        if s.len() >= 2 && s.starts_with(q) && s.ends_with(q) {
            return &s[1..s.len() - 1];
        }
    }
    s
}

/// Strips a `#` comment that is not inside quotes.
fn strip_comment(line: &str) -> &str {
    let mut quote = None;
    for (i, ch) in line.char_indices() {
        match (ch, quote) {
            ('"' | '\'', None) => quote = Some(ch),
            (c, Some(q)) if c == q => quote = None,
            ('#', None) => return &line[..i],
            _ => {}
        }
    }
    line
}

fn parse_entries(path: &Path, text: &str) -> Result<Vec<(String, Entry)>, MapError> {
    let mut out: Vec<(String, Entry)> = Vec::new();
    for (i, raw) in text.lines().enumerate() {
        let line = i + 1;
        let body = strip_comment(raw);
        if body.trim().is_empty() || body.trim() == "---" {
            continue;
        }
        if body.starts_with([' ', '\t']) {
            return Err(yaml_err(
                path,
                line,
                "nested YAML is not part of the map_server format; expected `key: value`",
            ));
        }
        let Some((key, value)) = body.split_once(':') else {
            return Err(yaml_err(
                path,
                line,
                format!("expected `key: value`, found `{}`", body.trim()),
            ));
        };
        let key = key.trim().to_string();
        if out.iter().any(|(k, _)| *k == key) {
            return Err(yaml_err(path, line, format!("key `{key}` appears twice")));
        }
        out.push((
            key,
            Entry {
                line,
                value: value.trim().to_string(),
            },
        ));
    }
    Ok(out)
}

fn number(path: &Path, e: &Entry, key: &str) -> Result<f64, MapError> {
    unquote(&e.value)
        .parse::<f64>()
        .ok()
        .filter(|v| v.is_finite())
        .ok_or_else(|| {
            yaml_err(
                path,
                e.line,
                format!("`{key}` must be a number, found `{}`", e.value),
            )
        })
}

/// Reads a map YAML file (not the image).
pub fn read_metadata(yaml: &Path) -> Result<MapMetadata, MapError> {
    let text = std::fs::read_to_string(yaml).map_err(|source| MapError::Io {
        path: yaml.to_path_buf(),
        source,
    })?;
    parse_metadata(yaml, &text)
}

/// Parses map YAML text; `yaml` names the file for errors and anchors the
/// image path.
pub fn parse_metadata(yaml: &Path, text: &str) -> Result<MapMetadata, MapError> {
    let entries = parse_entries(yaml, text)?;
    let get = |key: &str| entries.iter().find(|(k, _)| k == key).map(|(_, e)| e);
    let need =
        |key: &str| get(key).ok_or_else(|| yaml_err(yaml, 0, format!("missing key `{key}`")));
    let image_entry = need("image")?;
    let image_name = unquote(&image_entry.value);
    if image_name.is_empty() {
        return Err(yaml_err(
            yaml,
            image_entry.line,
            "`image` is empty; expected the image file name",
        ));
    }
    let image = yaml
        .parent()
        .unwrap_or_else(|| Path::new("."))
        .join(image_name);
    let res_entry = need("resolution")?;
    let resolution = number(yaml, res_entry, "resolution")?;
    if resolution <= 0.0 {
        return Err(yaml_err(
            yaml,
            res_entry.line,
            "`resolution` must be positive (metres per pixel)",
        ));
    }
    let origin_entry = need("origin")?;
    let list = origin_entry
        .value
        .strip_prefix('[')
        .and_then(|s| s.strip_suffix(']'))
        .ok_or_else(|| {
            yaml_err(
                yaml,
                origin_entry.line,
                format!(
                    "`origin` must be `[x, y, yaw]`, found `{}`",
                    origin_entry.value
                ),
            )
        })?;
    let parts: Vec<&str> = list.split(',').map(str::trim).collect();
    if parts.len() != 3 {
        return Err(yaml_err(
            yaml,
            origin_entry.line,
            format!(
                "`origin` must have 3 numbers [x, y, yaw], found {}",
                parts.len()
            ),
        ));
    }
    let mut o = [0.0; 3];
    for (k, p) in parts.iter().enumerate() {
        o[k] = p
            .parse::<f64>()
            .ok()
            .filter(|v| v.is_finite())
            .ok_or_else(|| {
                yaml_err(
                    yaml,
                    origin_entry.line,
                    format!("`origin` entry `{p}` is not a number"),
                )
            })?;
    }
    let negate = match get("negate") {
        None => false,
        Some(e) => match unquote(&e.value) {
            "0" | "false" | "False" => false,
            "1" | "true" | "True" => true,
            v => {
                return Err(yaml_err(
                    yaml,
                    e.line,
                    format!("`negate` must be 0 or 1, found `{v}`"),
                ))
            }
        },
    };
    let thresh = |key: &str| -> Result<f64, MapError> {
        let e = need(key)?;
        let v = number(yaml, e, key)?;
        if !(0.0..=1.0).contains(&v) {
            return Err(yaml_err(
                yaml,
                e.line,
                format!("`{key}` must lie in [0, 1], found {v}"),
            ));
        }
        Ok(v)
    };
    let occupied_thresh = thresh("occupied_thresh")?;
    let free_thresh = thresh("free_thresh")?;
    if free_thresh > occupied_thresh {
        let line = get("free_thresh").map_or(0, |e| e.line);
        return Err(yaml_err(
            yaml,
            line,
            format!("`free_thresh` {free_thresh} exceeds `occupied_thresh` {occupied_thresh}"),
        ));
    }
    let mode = match get("mode") {
        None => MapMode::Trinary,
        Some(e) => match unquote(&e.value) {
            "trinary" => MapMode::Trinary,
            "scale" => MapMode::Scale,
            "raw" => MapMode::Raw,
            v => {
                return Err(yaml_err(
                    yaml,
                    e.line,
                    format!("`mode` must be trinary, scale or raw, found `{v}`"),
                ))
            }
        },
    };
    Ok(MapMetadata {
        image,
        resolution,
        origin: Pose2D::new(o[0], o[1], o[2]),
        negate,
        occupied_thresh,
        free_thresh,
        mode,
    })
}

/// The occupancy value of one pixel: `shade` is the mean of the colour
/// channels (0..=255) and `alpha` the opacity (0..=255).
pub fn cell_value(meta: &MapMetadata, shade: f64, alpha: u8) -> i8 {
    if meta.mode == MapMode::Raw {
        return if shade <= 100.0 {
            shade.round() as i8
        } else {
            UNKNOWN
        };
    }
    let occ = if meta.negate { shade } else { 255.0 - shade } / 255.0;
    if occ > meta.occupied_thresh {
        OCCUPIED
    } else if occ < meta.free_thresh {
        FREE
    } else if meta.mode == MapMode::Scale && alpha == 255 {
        let ratio = (occ - meta.free_thresh) / (meta.occupied_thresh - meta.free_thresh);
        (ratio * 100.0).round().clamp(0.0, 100.0) as i8
    } else {
        UNKNOWN
    }
}

/// Loads the map a YAML file describes.
pub fn load(yaml: &Path) -> Result<(GridMap, MapMetadata), MapError> {
    let meta = read_metadata(yaml)?;
    // The header alone says how big it is: refuse before decoding.
    let (width, height) = image::ImageReader::open(&meta.image)
        .and_then(|r| r.with_guessed_format())
        .map_err(|source| MapError::Io {
            path: meta.image.clone(),
            source,
        })?
        .into_dimensions()
        .map_err(|e| MapError::Image {
            path: meta.image.clone(),
            message: e.to_string(),
        })?;
    if (width as usize).saturating_mul(height as usize) > MAX_MAP_CELLS {
        return Err(MapError::TooLarge {
            path: meta.image.clone(),
            width,
            height,
            max: MAX_MAP_CELLS,
        });
    }
    let img = image::open(&meta.image).map_err(|e| match e {
        image::ImageError::IoError(source)
            if source.kind() == std::io::ErrorKind::UnexpectedEof =>
        {
            MapError::Image {
                path: meta.image.clone(),
                message: "the file is truncated: it holds fewer pixels than its header says".into(),
            }
        }
        image::ImageError::IoError(source) => MapError::Io {
            path: meta.image.clone(),
            source,
        },
        other => MapError::Image {
            path: meta.image.clone(),
            message: other.to_string(),
        },
    })?;
    let (width, height) = (img.width() as usize, img.height() as usize);
    let mut grid = GridMap::unknown(width, height, meta.resolution, meta.origin);
    match img {
        image::DynamicImage::ImageLuma8(g) => {
            for (x, y, p) in g.enumerate_pixels() {
                let v = cell_value(&meta, f64::from(p.0[0]), 255);
                grid.set((x as usize, height - 1 - y as usize), v);
            }
        }
        other => {
            let rgba = other.to_rgba8();
            for (x, y, p) in rgba.enumerate_pixels() {
                let [r, g, b, a] = p.0;
                let shade = (f64::from(r) + f64::from(g) + f64::from(b)) / 3.0;
                let v = cell_value(&meta, shade, a);
                grid.set((x as usize, height - 1 - y as usize), v);
            }
        }
    }
    Ok((grid, meta))
}

/// The pixel map_saver writes for a cell, by mode: trinary writes 0 for
/// occupied (≥ `occupied` percent), 254 for free (≤ `free` percent) and 205
/// for the rest; scale writes the occupancy as a shade (unknown cells are
/// made transparent by the caller); raw writes the value itself, 255 when
/// unknown.
fn pixel_for(v: i8, mode: MapMode, free: i8, occupied: i8) -> u8 {
    match mode {
        MapMode::Trinary => {
            if v == UNKNOWN {
                205
            } else if v >= occupied {
                0
            } else if v <= free {
                254
            } else {
                205
            }
        }
        MapMode::Scale => {
            if v == UNKNOWN {
                205
            } else {
                (255.0 - f64::from(v) * 255.0 / 100.0).round() as u8
            }
        }
        MapMode::Raw => {
            if v == UNKNOWN {
                255
            } else {
                v as u8
            }
        }
    }
}

/// Writes `grid` as `<stem>.yaml` and an image, as ROS's map_saver does
/// (thresholds 0.65 and 0.196, so that the unknown shade 205 reads back as
/// unknown). Trinary and raw maps are PGM; scale maps are PNG with unknown
/// cells transparent, since a PGM shade cannot tell them from known ones,
/// and with thresholds 1 and 0, so that every value in between reads back
/// as itself: a scale map round-trips exactly.
/// Each file goes through a temporary file and a rename, so a failed save
/// leaves the old map intact.
pub fn save(grid: &GridMap, yaml: &Path, mode: MapMode) -> Result<(), MapError> {
    let image_path = yaml.with_extension(if mode == MapMode::Scale { "png" } else { "pgm" });
    let image_name = image_path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "map.pgm".into());
    let (occ, free) = if mode == MapMode::Scale {
        (1.0, 0.0)
    } else {
        (0.65, 0.196)
    };
    let (free_pct, occ_pct) = ((free * 100.0) as i8, (occ * 100.0) as i8);
    let rows = || {
        (0..grid.height)
            .rev()
            .flat_map(move |row| (0..grid.width).map(move |col| (col, row)))
    };
    let bytes = if mode == MapMode::Scale {
        let mut pixels = Vec::with_capacity(grid.width * grid.height * 2);
        for cell in rows() {
            let v = grid.get(cell).unwrap_or(UNKNOWN);
            pixels.push(pixel_for(v, mode, free_pct, occ_pct));
            pixels.push(if v == UNKNOWN { 0 } else { 255 });
        }
        let img = image::GrayAlphaImage::from_raw(grid.width as u32, grid.height as u32, pixels)
            .ok_or_else(|| MapError::Image {
                path: image_path.clone(),
                message: "the grid's size does not match its cells".into(),
            })?;
        let mut out = std::io::Cursor::new(Vec::new());
        image::DynamicImage::ImageLumaA8(img)
            .write_to(&mut out, image::ImageFormat::Png)
            .map_err(|e| MapError::Image {
                path: image_path.clone(),
                message: e.to_string(),
            })?;
        out.into_inner()
    } else {
        let mut bytes =
            format!("P5\n# petrinav map\n{} {}\n255\n", grid.width, grid.height).into_bytes();
        for cell in rows() {
            let v = grid.get(cell).unwrap_or(UNKNOWN);
            bytes.push(pixel_for(v, mode, free_pct, occ_pct));
        }
        bytes
    };
    let mode_name = match mode {
        MapMode::Trinary => "trinary",
        MapMode::Scale => "scale",
        MapMode::Raw => "raw",
    };
    let o = grid.origin;
    let text = format!(
        "image: {image_name}\nmode: {mode_name}\nresolution: {}\norigin: [{}, {}, {}]\nnegate: 0\noccupied_thresh: {occ}\nfree_thresh: {free}\n",
        grid.resolution, o.x, o.y, o.theta
    );
    write_atomic(&image_path, &bytes)?;
    write_atomic(yaml, text.as_bytes())
}

fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), MapError> {
    replace_file(path, bytes).map_err(|source| MapError::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// Replaces the file at `path` with `bytes` atomically: they go to a
/// temporary file beside it, named for this process and this write (so
/// that two saves at once, say one abandoned at its deadline and still
/// running and the next, never write into the same temporary), synced to
/// the disk, then renamed over `path`. Readers see the old file or the new
/// one, never a part. A write that fails removes its temporary.
pub(crate) fn replace_file(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    use std::io::Write;
    use std::sync::atomic::{AtomicU64, Ordering};
    static WRITES: AtomicU64 = AtomicU64::new(0);
    let n = WRITES.fetch_add(1, Ordering::Relaxed);
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(format!(".{}.{n}.tmp~", std::process::id()));
    let tmp = PathBuf::from(tmp);
    let written = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    if written.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    written
}

#[cfg(test)]
mod tests {
    use super::*;

    fn meta(text: &str) -> Result<MapMetadata, MapError> {
        parse_metadata(Path::new("/maps/m.yaml"), text)
    }

    const GOOD: &str = "image: m.pgm\nresolution: 0.05\norigin: [-1.0, 2, 0.5]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196 # comment\nmap_type: occupancy\n";

    #[test]
    fn metadata_reads_every_map_server_key() {
        let m = meta(GOOD).unwrap();
        assert_eq!(m.image, PathBuf::from("/maps/m.pgm"));
        assert_eq!(m.resolution, 0.05);
        assert_eq!((m.origin.x, m.origin.y, m.origin.theta), (-1.0, 2.0, 0.5));
        assert!(!m.negate);
        assert_eq!((m.occupied_thresh, m.free_thresh), (0.65, 0.196));
        assert_eq!(m.mode, MapMode::Trinary);
    }

    #[test]
    fn bad_metadata_names_the_line_and_the_key() {
        let e = meta(&GOOD.replace("0.05", "fast")).unwrap_err().to_string();
        assert!(e.starts_with("/maps/m.yaml:2:"), "{e}");
        assert!(e.contains("`resolution` must be a number"), "{e}");
        let e = meta(&GOOD.replace("[-1.0, 2, 0.5]", "[1, 2]"))
            .unwrap_err()
            .to_string();
        assert!(e.contains(":3:") && e.contains("3 numbers"), "{e}");
        let e = meta(&GOOD.replace("negate: 0", "negate: maybe"))
            .unwrap_err()
            .to_string();
        assert!(e.contains(":4:") && e.contains("`negate`"), "{e}");
        let e = meta(&GOOD.replace("image: m.pgm\n", ""))
            .unwrap_err()
            .to_string();
        assert!(e.contains("missing key `image`"), "{e}");
        let e = meta(&format!("{GOOD}mode: fuzzy\n"))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains(":8:") && e.contains("trinary, scale or raw"),
            "{e}"
        );
    }

    #[test]
    fn pixel_rules_follow_map_server() {
        let mut m = meta(GOOD).unwrap();
        assert_eq!(cell_value(&m, 0.0, 255), OCCUPIED);
        assert_eq!(cell_value(&m, 254.0, 255), FREE);
        assert_eq!(cell_value(&m, 205.0, 255), UNKNOWN);
        m.negate = true;
        assert_eq!(cell_value(&m, 0.0, 255), FREE);
        assert_eq!(cell_value(&m, 255.0, 255), OCCUPIED);
        m.negate = false;
        m.mode = MapMode::Scale;
        // occ = (255 - 127.5)/255 = 0.5: (0.5 - 0.196)/(0.65 - 0.196) of the way.
        let v = cell_value(&m, 127.5, 255);
        assert_eq!(v, ((0.5 - 0.196) / (0.65 - 0.196) * 100.0f64).round() as i8);
        assert_eq!(cell_value(&m, 127.5, 0), UNKNOWN);
        m.mode = MapMode::Raw;
        assert_eq!(cell_value(&m, 42.0, 255), 42);
        assert_eq!(cell_value(&m, 200.0, 255), UNKNOWN);
    }
}
