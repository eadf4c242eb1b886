//! Reading and writing nets: native TOML, GreatSPN PNPRO, PIPE-style PNML,
//! and Graphviz DOT (write only).
//!
//! The reader is chosen by file extension: `.toml`, `.pnpro`/`.PNPRO`,
//! `.pnml`. Every reader ends in [`crate::model::Net::validate`].

pub mod dot;
pub mod pnml;
pub mod pnpro;
pub mod toml_net;
mod xml;

use std::path::Path;

use thiserror::Error;

use crate::model::Net;

/// A file that could not be read as a net. The message names the file and,
/// where known, the line and the element.
#[derive(Debug, Error, PartialEq)]
#[error("{path}: {message}")]
pub struct FormatError {
    /// The file.
    pub path: String,
    /// What is wrong.
    pub message: String,
}

impl FormatError {
    /// An error in `path`.
    pub fn at(path: &str, message: impl Into<String>) -> Self {
        Self {
            path: path.to_string(),
            message: message.into(),
        }
    }
}

/// Validates a net a reader has assembled; every reader ends here.
fn finish(net: Net, path: &str) -> Result<Net, FormatError> {
    net.validate()
        .map_err(|e| FormatError::at(path, e.to_string()))?;
    Ok(net)
}

/// The formats we read and write.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    /// Native TOML.
    Toml,
    /// GreatSPN project file.
    Pnpro,
    /// PIPE-style PNML.
    Pnml,
    /// PNML with Storm's spellings (write only; reading accepts both).
    PnmlStorm,
    /// Graphviz DOT (write only).
    Dot,
}

impl Format {
    /// The format a path's extension names.
    pub fn from_path(path: &Path) -> Option<Self> {
        let ext = path.extension()?.to_str()?.to_ascii_lowercase();
        Self::from_name(&ext)
    }

    /// The format called `name` (`toml`, `pnpro`, `pnml`, `dot`).
    pub fn from_name(name: &str) -> Option<Self> {
        Some(match name.to_ascii_lowercase().as_str() {
            "toml" => Format::Toml,
            "pnpro" => Format::Pnpro,
            "pnml" | "xml" => Format::Pnml,
            "pnml-storm" => Format::PnmlStorm,
            "dot" | "gv" => Format::Dot,
            _ => return None,
        })
    }
}

/// Integer parameters given on the command line (`--const N=3`).
pub type Constants = Vec<(String, f64)>;

/// Parses `text` in `format`; `path` is for messages only.
pub fn parse(
    text: &str,
    format: Format,
    path: &str,
    consts: &Constants,
) -> Result<Net, FormatError> {
    let no_constants = |what: &str| match consts.first() {
        Some((name, _)) => Err(FormatError::at(
            path,
            format!("--const {name}: {what} nets have no constants or templates"),
        )),
        None => Ok(()),
    };
    match format {
        Format::Toml => {
            no_constants("TOML")?;
            toml_net::read(text, path)
        }
        Format::Pnpro => pnpro::read(text, path, consts),
        Format::Pnml | Format::PnmlStorm => {
            no_constants("PNML")?;
            pnml::read(text, path)
        }
        Format::Dot => Err(FormatError::at(
            path,
            "DOT is an output format; it cannot be read",
        )),
    }
}

/// The largest net file read: 64 MiB, far past any real net (the
/// largest benchmark here is 60 kB), and a bound on what a hostile one
/// (`/dev/zero`) can make the reader hold.
pub const MAX_INPUT_BYTES: u64 = 64 << 20;

/// Reads a net from a file, choosing the reader by extension.
pub fn read_file(path: &Path, consts: &Constants) -> Result<Net, FormatError> {
    use std::io::Read;
    let shown = path.display().to_string();
    let format = Format::from_path(path).ok_or_else(|| {
        FormatError::at(&shown, "unknown extension; expected .toml, .pnpro or .pnml")
    })?;
    let file = std::fs::File::open(path).map_err(|e| FormatError::at(&shown, e.to_string()))?;
    let mut bytes = Vec::new();
    file.take(MAX_INPUT_BYTES + 1)
        .read_to_end(&mut bytes)
        .map_err(|e| FormatError::at(&shown, e.to_string()))?;
    if bytes.len() as u64 > MAX_INPUT_BYTES {
        return Err(FormatError::at(
            &shown,
            format!("larger than {} MiB: not a net file", MAX_INPUT_BYTES >> 20),
        ));
    }
    let text = String::from_utf8(bytes).map_err(|e| {
        FormatError::at(
            &shown,
            format!(
                "not UTF-8 text (invalid byte at offset {})",
                e.utf8_error().valid_up_to()
            ),
        )
    })?;
    parse(&text, format, &shown, consts)
}

/// Writes a net in `format`.
pub fn write(net: &Net, format: Format) -> String {
    match format {
        Format::Toml => toml_net::write(net),
        Format::Pnpro => pnpro::write(net),
        Format::Pnml => pnml::write(net, pnml::Dialect::Pipe),
        Format::PnmlStorm => pnml::write(net, pnml::Dialect::Storm),
        Format::Dot => dot::net(net),
    }
}
