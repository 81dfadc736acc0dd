//! A report as plain blocks (headings, paragraphs, lists, tables, figures), rendered to
//! Markdown and to one self-contained HTML page from the same content, so the two never
//! disagree. Inline text may use `code` spans and **bold**; the HTML escapes everything else.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use base64::Engine as _;

use crate::PlotError;

/// A whole report.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Document {
    pub title: String,
    pub blocks: Vec<Block>,
}

/// One piece of a report.
#[derive(Debug, Clone, PartialEq)]
pub enum Block {
    /// A heading of level 2 or deeper (the title is level 1).
    Heading(u8, String),
    Paragraph(String),
    List(Vec<String>),
    Table(Table),
    Figure(Figure),
}

/// A table of already formatted cells; every row has as many cells as the header.
#[derive(Debug, Clone, PartialEq)]
pub struct Table {
    pub header: Vec<String>,
    pub rows: Vec<Vec<String>>,
}

/// A figure: a PNG (embedded in the HTML page) and optionally the same figure as SVG, both
/// as paths relative to the report's folder.
#[derive(Debug, Clone, PartialEq)]
pub struct Figure {
    pub png: PathBuf,
    pub svg: Option<PathBuf>,
    pub caption: String,
}

impl Table {
    pub fn to_markdown(&self) -> String {
        let row = |cells: &[String]| format!("| {} |\n", cells.join(" | "));
        let mut out = row(&self.header);
        out.push_str(&row(&vec!["---".to_string(); self.header.len()]));
        for r in &self.rows {
            out.push_str(&row(r));
        }
        out
    }
}

impl Document {
    pub fn new(title: impl Into<String>) -> Self {
        Document {
            title: title.into(),
            blocks: Vec::new(),
        }
    }

    pub fn heading(&mut self, level: u8, text: impl Into<String>) {
        self.blocks.push(Block::Heading(level.max(2), text.into()));
    }

    pub fn paragraph(&mut self, text: impl Into<String>) {
        self.blocks.push(Block::Paragraph(text.into()));
    }

    pub fn list<S: Into<String>>(&mut self, items: impl IntoIterator<Item = S>) {
        self.blocks
            .push(Block::List(items.into_iter().map(Into::into).collect()));
    }

    pub fn table(&mut self, table: Table) {
        self.blocks.push(Block::Table(table));
    }

    pub fn figure(&mut self, figure: Figure) {
        self.blocks.push(Block::Figure(figure));
    }

    /// The report as Markdown; figures link to their files.
    pub fn to_markdown(&self) -> String {
        let mut out = format!("# {}\n", self.title);
        for block in &self.blocks {
            out.push('\n');
            match block {
                Block::Heading(level, text) => {
                    let _ = writeln!(out, "{} {text}", "#".repeat(usize::from(*level)));
                }
                Block::Paragraph(text) => {
                    let _ = writeln!(out, "{text}");
                }
                Block::List(items) => {
                    for item in items {
                        let _ = writeln!(out, "- {item}");
                    }
                }
                Block::Table(t) => out.push_str(&t.to_markdown()),
                Block::Figure(f) => {
                    let _ = write!(out, "![{}]({})", f.caption, url(&f.png));
                    if let Some(svg) = &f.svg {
                        let _ = write!(out, " ([SVG]({}))", url(svg));
                    }
                    let _ = writeln!(out, "\n\n*{}*", f.caption);
                }
            }
        }
        out
    }

    /// The report as one HTML page with every PNG embedded (base64), read from `dir`, the
    /// report's folder; SVG versions are linked.
    pub fn to_html(&self, dir: &Path) -> Result<String, PlotError> {
        let mut out =
            String::from("<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n");
        let _ = writeln!(out, "<title>{}</title>", escape(&self.title));
        out.push_str(STYLE);
        let _ = writeln!(out, "</head>\n<body>\n<h1>{}</h1>", inline(&self.title));
        for block in &self.blocks {
            match block {
                Block::Heading(level, text) => {
                    let _ = writeln!(out, "<h{level}>{}</h{level}>", inline(text));
                }
                Block::Paragraph(text) => {
                    let _ = writeln!(out, "<p>{}</p>", inline(text));
                }
                Block::List(items) => {
                    out.push_str("<ul>\n");
                    for item in items {
                        let _ = writeln!(out, "<li>{}</li>", inline(item));
                    }
                    out.push_str("</ul>\n");
                }
                Block::Table(t) => {
                    out.push_str("<table>\n<thead><tr>");
                    for h in &t.header {
                        let _ = write!(out, "<th>{}</th>", inline(h));
                    }
                    out.push_str("</tr></thead>\n<tbody>\n");
                    for r in &t.rows {
                        out.push_str("<tr>");
                        for c in r {
                            let _ = write!(out, "<td>{}</td>", inline(c));
                        }
                        out.push_str("</tr>\n");
                    }
                    out.push_str("</tbody>\n</table>\n");
                }
                Block::Figure(f) => {
                    let path = dir.join(&f.png);
                    let bytes = std::fs::read(&path).map_err(|source| PlotError::Io {
                        path: path.clone(),
                        source,
                    })?;
                    let data = base64::engine::general_purpose::STANDARD.encode(bytes);
                    let _ = write!(
                        out,
                        "<figure>\n<img src=\"data:image/png;base64,{data}\" alt=\"{}\">\n<figcaption>{}",
                        escape(&f.caption),
                        inline(&f.caption)
                    );
                    if let Some(svg) = &f.svg {
                        let _ = write!(out, " (<a href=\"{}\">SVG</a>)", escape(&url(svg)));
                    }
                    out.push_str("</figcaption>\n</figure>\n");
                }
            }
        }
        out.push_str("</body>\n</html>\n");
        Ok(out)
    }
}

const STYLE: &str = "<style>
body { font-family: 'DejaVu Sans', Helvetica, Arial, sans-serif; max-width: 1100px; margin: 2em auto; padding: 0 1em; color: #222; line-height: 1.45; }
table { border-collapse: collapse; margin: 1em 0; font-size: 0.9em; }
th, td { border: 1px solid #bbb; padding: 0.25em 0.6em; text-align: right; }
th:first-child, td:first-child { text-align: left; }
thead th { background: #eef; }
figure { margin: 1.5em 0; }
figure img { max-width: 100%; border: 1px solid #ddd; }
figcaption { font-style: italic; font-size: 0.9em; }
code { background: #f4f4f4; padding: 0 0.2em; }
</style>
";

/// A relative path as a URL path: forward slashes on every platform.
fn url(p: &Path) -> String {
    p.components()
        .map(|c| c.as_os_str().to_string_lossy())
        .collect::<Vec<_>>()
        .join("/")
}

fn escape(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for c in text.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            _ => out.push(c),
        }
    }
    out
}

/// Escaped text with `code` spans and **bold** turned into HTML; an unpaired marker stays
/// as written.
fn inline(text: &str) -> String {
    let mut out = String::new();
    let mut rest = text;
    loop {
        let code = rest.find('`');
        let bold = rest.find("**");
        let (at, marker, tag) = match (code, bold) {
            (Some(c), Some(b)) if b < c => (b, "**", "b"),
            (Some(c), _) => (c, "`", "code"),
            (None, Some(b)) => (b, "**", "b"),
            (None, None) => break,
        };
        let after = &rest[at + marker.len()..];
        let Some(end) = after.find(marker) else { break };
        out.push_str(&escape(&rest[..at]));
        let _ = write!(out, "<{tag}>{}</{tag}>", escape(&after[..end]));
        rest = &after[end + marker.len()..];
    }
    out.push_str(&escape(rest));
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(dir: &Path) -> Document {
        let mut doc = Document::new("Study <1>");
        doc.heading(2, "Tables");
        doc.paragraph("One-step is `narx-sp`, **not** a simulation & more.");
        doc.list(["a", "b < c"]);
        doc.table(Table {
            header: vec!["set".into(), "MSE".into()],
            rows: vec![vec!["sine5".into(), "1.000e-6".into()]],
        });
        std::fs::write(dir.join("f.png"), b"\x89PNG fake").unwrap();
        doc.figure(Figure {
            png: "f.png".into(),
            svg: Some("f.svg".into()),
            caption: "A figure".into(),
        });
        doc
    }

    #[test]
    fn markdown_has_every_block() {
        let dir = tempfile::tempdir().unwrap();
        let md = sample(dir.path()).to_markdown();
        assert!(md.starts_with("# Study <1>\n"));
        assert!(md.contains("\n## Tables\n"));
        assert!(md.contains("| set | MSE |\n| --- | --- |\n| sine5 | 1.000e-6 |\n"));
        assert!(md.contains("- b < c\n"));
        assert!(md.contains("![A figure](f.png) ([SVG](f.svg))"));
    }

    #[test]
    fn html_escapes_embeds_and_marks_up() {
        let dir = tempfile::tempdir().unwrap();
        let html = sample(dir.path()).to_html(dir.path()).unwrap();
        assert!(html.contains("<h1>Study &lt;1&gt;</h1>"));
        assert!(html.contains("<code>narx-sp</code>, <b>not</b> a simulation &amp; more."));
        assert!(html.contains("<li>b &lt; c</li>"));
        assert!(html.contains("<td>sine5</td><td>1.000e-6</td>"));
        let encoded = base64::engine::general_purpose::STANDARD.encode(b"\x89PNG fake");
        assert!(html.contains(&format!("data:image/png;base64,{encoded}")));
        assert!(html.contains("<a href=\"f.svg\">SVG</a>"));
    }

    #[test]
    fn unpaired_markers_stay_literal() {
        assert_eq!(inline("a ` b ** c"), "a ` b ** c");
        assert_eq!(inline("x `<y>` z"), "x <code>&lt;y&gt;</code> z");
    }

    #[test]
    fn a_missing_figure_file_is_named() {
        let dir = tempfile::tempdir().unwrap();
        let mut doc = Document::new("t");
        doc.figure(Figure {
            png: "missing.png".into(),
            svg: None,
            caption: "c".into(),
        });
        let err = doc.to_html(dir.path()).unwrap_err().to_string();
        assert!(err.contains("missing.png"), "{err}");
    }
}
