//! A small element tree over quick-xml, so the PNPRO and PNML readers can
//! walk a document and report errors with line numbers.

use quick_xml::events::{BytesStart, Event};
use quick_xml::Reader;

use super::FormatError;

/// One XML element.
#[derive(Debug, Clone, Default)]
pub(crate) struct Element {
    pub(crate) name: String,
    pub(crate) attrs: Vec<(String, String)>,
    pub(crate) children: Vec<Element>,
    pub(crate) text: String,
    pub(crate) line: usize,
}

impl Element {
    pub(crate) fn attr(&self, key: &str) -> Option<&str> {
        self.attrs
            .iter()
            .find(|(k, _)| k == key)
            .map(|(_, v)| v.as_str())
    }

    /// The attribute `key`, or an error in `path` naming the element and line.
    pub(crate) fn required(&self, key: &str, path: &str) -> Result<&str, FormatError> {
        self.attr(key).ok_or_else(|| {
            FormatError::at(
                path,
                format!(
                    "line {}: <{}> without the `{key}` attribute",
                    self.line, self.name
                ),
            )
        })
    }

    pub(crate) fn child(&self, name: &str) -> Option<&Element> {
        self.children.iter().find(|c| c.name == name)
    }

    pub(crate) fn children_named<'a>(&'a self, name: &'a str) -> impl Iterator<Item = &'a Element> {
        self.children.iter().filter(move |c| c.name == name)
    }

    /// Depth-first search for the first element called `name`.
    pub(crate) fn find(&self, name: &str) -> Option<&Element> {
        if self.name == name {
            return Some(self);
        }
        self.children.iter().find_map(|c| c.find(name))
    }
}

fn line_of(text: &str, pos: usize) -> usize {
    text.as_bytes()[..pos.min(text.len())]
        .iter()
        .filter(|&&b| b == b'\n')
        .count()
        + 1
}

fn open(e: &BytesStart<'_>, text: &str, pos: usize, path: &str) -> Result<Element, FormatError> {
    let line = line_of(text, pos);
    let mut el = Element {
        name: String::from_utf8_lossy(e.local_name().as_ref()).into_owned(),
        line,
        ..Element::default()
    };
    for a in e.attributes() {
        let a =
            a.map_err(|err| FormatError::at(path, format!("line {line}: bad attribute: {err}")))?;
        let v = a.unescape_value().map_err(|err| {
            FormatError::at(path, format!("line {line}: bad attribute value: {err}"))
        })?;
        el.attrs.push((
            String::from_utf8_lossy(a.key.local_name().as_ref()).into_owned(),
            v.into_owned(),
        ));
    }
    Ok(el)
}

/// Parses a whole document into its root element.
pub(crate) fn parse(text: &str, path: &str) -> Result<Element, FormatError> {
    let mut reader = Reader::from_str(text);
    let mut stack: Vec<Element> = vec![Element {
        name: "#document".into(),
        ..Element::default()
    }];
    loop {
        let pos = reader.buffer_position() as usize;
        let ev = reader.read_event().map_err(|e| {
            FormatError::at(
                path,
                format!(
                    "line {}: malformed XML: {e}",
                    line_of(text, reader.buffer_position() as usize)
                ),
            )
        })?;
        match ev {
            Event::Start(e) => stack.push(open(&e, text, pos, path)?),
            Event::Empty(e) => {
                let el = open(&e, text, pos, path)?;
                if let Some(top) = stack.last_mut() {
                    top.children.push(el);
                }
            }
            Event::End(_) => {
                let done = stack.pop();
                match (done, stack.last_mut()) {
                    (Some(el), Some(parent)) => parent.children.push(el),
                    _ => {
                        return Err(FormatError::at(
                            path,
                            format!("line {}: unbalanced closing tag", line_of(text, pos)),
                        ))
                    }
                }
            }
            Event::Text(t) => {
                if let Some(top) = stack.last_mut() {
                    let s = t.unescape().map_err(|e| {
                        FormatError::at(path, format!("line {}: bad text: {e}", line_of(text, pos)))
                    })?;
                    top.text.push_str(&s);
                }
            }
            Event::CData(t) => {
                if let Some(top) = stack.last_mut() {
                    top.text.push_str(&String::from_utf8_lossy(&t));
                }
            }
            Event::Eof => break,
            _ => {}
        }
    }
    if stack.len() != 1 {
        return Err(FormatError::at(
            path,
            "unexpected end of file: an element is not closed",
        ));
    }
    let doc = stack.pop().unwrap_or_default();
    Ok(doc)
}

/// Escapes text for an attribute value or element content.
pub(crate) fn escape(s: &str) -> String {
    quick_xml::escape::escape(s).into_owned()
}
