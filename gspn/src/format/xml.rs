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

/// The deepest elements may nest. PNML and PNPRO files nest a handful
/// deep; a limit keeps the walks over the tree (and dropping it) from
/// overflowing the stack on a hostile file.
pub(crate) const MAX_DEPTH: usize = 256;

/// Line numbers of byte offsets that only move forward, counted
/// incrementally: counting from the start of the file for every element
/// made reading quadratic (a 2 MB file took 30 s).
struct Lines<'a> {
    text: &'a [u8],
    pos: usize,
    line: usize,
}

impl Lines<'_> {
    /// The 1-based line of byte `pos`; `pos` must not go backwards (an
    /// earlier one is answered with the current line).
    fn at(&mut self, pos: usize) -> usize {
        let pos = pos.min(self.text.len());
        if pos > self.pos {
            self.line += self.text[self.pos..pos]
                .iter()
                .filter(|&&b| b == b'\n')
                .count();
            self.pos = pos;
        }
        self.line
    }
}

fn open(e: &BytesStart<'_>, line: usize, path: &str) -> Result<Element, FormatError> {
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
    let mut lines = Lines {
        text: text.as_bytes(),
        pos: 0,
        line: 1,
    };
    let mut stack: Vec<Element> = vec![Element {
        name: "#document".into(),
        ..Element::default()
    }];
    loop {
        let pos = reader.buffer_position() as usize;
        let ev = match reader.read_event() {
            Ok(ev) => ev,
            Err(e) => {
                let line = lines.at(reader.buffer_position() as usize);
                return Err(FormatError::at(
                    path,
                    format!("line {line}: malformed XML: {e}"),
                ));
            }
        };
        let line = lines.at(pos);
        match ev {
            Event::Start(e) => {
                if stack.len() > MAX_DEPTH {
                    return Err(FormatError::at(
                        path,
                        format!("line {line}: elements nest more than {MAX_DEPTH} deep"),
                    ));
                }
                stack.push(open(&e, line, path)?)
            }
            Event::Empty(e) => {
                let el = open(&e, line, path)?;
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
                            format!("line {line}: unbalanced closing tag"),
                        ))
                    }
                }
            }
            Event::Text(t) => {
                if let Some(top) = stack.last_mut() {
                    let s = t.unescape().map_err(|e| {
                        FormatError::at(path, format!("line {line}: bad text: {e}"))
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn xml_line_numbers_are_counted_once_and_stay_right() {
        let text = "<a>\n<b/>\n\n<c x=\"1\"/>\n</a>";
        let doc = parse(text, "t").unwrap();
        let a = &doc.children[0];
        assert_eq!((a.line, a.children[0].line, a.children[1].line), (1, 2, 4));
        let err = parse("<a>\n\n</b>", "t").unwrap_err();
        assert!(err.message.starts_with("line 3:"), "{err}");
        // 2 MB of elements on many lines: linear, well under a second.
        let big: String = (0..100_000).map(|i| format!("<p id=\"{i}\"/>\n")).collect();
        let t0 = std::time::Instant::now();
        let doc = parse(&format!("<net>\n{big}</net>"), "t").unwrap();
        assert_eq!(doc.children[0].children[99_999].line, 100_001);
        assert!(t0.elapsed().as_secs_f64() < 2.0);
    }

    #[test]
    fn deeply_nested_elements_are_refused_not_a_stack_overflow() {
        let n = 1_000_000;
        let text = format!("{}{}", "<a>".repeat(n), "</a>".repeat(n));
        let err = parse(&text, "deep.pnml").unwrap_err();
        assert!(err.to_string().contains("nest more than"), "{err}");
        let ok = format!("{}{}", "<a>".repeat(MAX_DEPTH), "</a>".repeat(MAX_DEPTH));
        assert!(parse(&ok, "t").is_ok());
    }
}
