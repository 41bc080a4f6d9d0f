//! A report as a list of blocks, written once and rendered twice: as Markdown and as one
//! self-contained HTML page (inline CSS, figures inlined as SVG, no external resources).

use std::path::Path;

use anyhow::{Context, Result};

/// One block of the report. Text is plain (no markup); the renderers escape it.
#[derive(Clone, Debug)]
pub enum Block {
    Heading(usize, String),
    Paragraph(String),
    List(Vec<String>),
    Table {
        header: Vec<String>,
        rows: Vec<Vec<String>>,
    },
    /// A figure under `figures/<stem>.svg`, with a caption.
    Figure {
        stem: String,
        title: String,
        caption: String,
    },
    /// Preformatted text (e.g. the config), collapsed in HTML.
    Code {
        summary: String,
        text: String,
    },
}

/// The Markdown text of `blocks`.
pub fn to_markdown(blocks: &[Block]) -> String {
    let mut out = String::new();
    for block in blocks {
        match block {
            Block::Heading(level, text) => {
                out += &format!("{} {}\n\n", "#".repeat((*level).clamp(1, 6)), text);
            }
            Block::Paragraph(text) => out += &format!("{text}\n\n"),
            Block::List(items) => {
                for item in items {
                    out += &format!("- {item}\n");
                }
                out += "\n";
            }
            Block::Table { header, rows } => {
                let cell = |s: &String| s.replace('|', "\\|").replace('\n', " ");
                out += &format!(
                    "| {} |\n",
                    header.iter().map(cell).collect::<Vec<_>>().join(" | ")
                );
                out += &format!(
                    "|{}\n",
                    numeric_columns(header.len(), rows)
                        .iter()
                        .map(|&numeric| if numeric { " ---: |" } else { " --- |" })
                        .collect::<String>()
                );
                for row in rows {
                    out += &format!(
                        "| {} |\n",
                        row.iter().map(cell).collect::<Vec<_>>().join(" | ")
                    );
                }
                out += "\n";
            }
            Block::Figure {
                stem,
                title,
                caption,
            } => {
                out += &format!("![{title}](figures/{stem}.svg)\n\n*{caption}* (PNG: [figures/{stem}.png](figures/{stem}.png))\n\n");
            }
            Block::Code { summary, text } => {
                out += &format!("{summary}:\n\n```toml\n{}\n```\n\n", text.trim_end());
            }
        }
    }
    out
}

const STYLE: &str = "
body { font-family: 'DejaVu Sans', Verdana, sans-serif; max-width: 1200px; margin: 2em auto;
       padding: 0 1em; color: #222; line-height: 1.45; }
h1 { border-bottom: 2px solid #1f77b4; padding-bottom: .2em; }
h2 { margin-top: 2em; border-bottom: 1px solid #ccc; }
table { border-collapse: collapse; margin: 1em 0; font-size: 0.92em; }
th, td { border: 1px solid #ccc; padding: .3em .6em; }
td.num { text-align: right; font-variant-numeric: tabular-nums; }
th { background: #eef3f8; }
tr:nth-child(even) td { background: #fafafa; }
figure { margin: 1.5em 0; }
figure svg { max-width: 100%; height: auto; border: 1px solid #eee; }
figcaption { font-style: italic; color: #555; }
pre { background: #f6f6f6; padding: 1em; overflow-x: auto; }
";

/// The HTML page of `blocks`; every figure's SVG is read from `figures_dir` and inlined.
pub fn to_html(title: &str, blocks: &[Block], figures_dir: &Path) -> Result<String> {
    let mut body = String::new();
    for block in blocks {
        match block {
            Block::Heading(level, text) => {
                let l = (*level).clamp(1, 6);
                body += &format!("<h{l}>{}</h{l}>\n", escape(text));
            }
            Block::Paragraph(text) => body += &format!("<p>{}</p>\n", escape(text)),
            Block::List(items) => {
                body += "<ul>\n";
                for item in items {
                    body += &format!("<li>{}</li>\n", escape(item));
                }
                body += "</ul>\n";
            }
            Block::Table { header, rows } => {
                body += "<table>\n<thead><tr>";
                for h in header {
                    body += &format!("<th>{}</th>", escape(h));
                }
                body += "</tr></thead>\n<tbody>\n";
                let numeric = numeric_columns(header.len(), rows);
                for row in rows {
                    body += "<tr>";
                    for (i, c) in row.iter().enumerate() {
                        let class = if numeric.get(i) == Some(&true) {
                            " class=\"num\""
                        } else {
                            ""
                        };
                        body += &format!("<td{class}>{}</td>", escape(c));
                    }
                    body += "</tr>\n";
                }
                body += "</tbody>\n</table>\n";
            }
            Block::Figure {
                stem,
                title,
                caption,
            } => {
                let path = figures_dir.join(format!("{stem}.svg"));
                let svg = std::fs::read_to_string(&path)
                    .with_context(|| format!("reading {} to inline it", path.display()))?;
                body += &format!(
                    "<figure id=\"{}\" aria-label=\"{}\">\n{}\n<figcaption>{}</figcaption>\n</figure>\n",
                    escape(stem),
                    escape(title),
                    inline_svg(&svg),
                    escape(caption)
                );
            }
            Block::Code { summary, text } => {
                body += &format!(
                    "<details><summary>{}</summary>\n<pre>{}</pre>\n</details>\n",
                    escape(summary),
                    escape(text)
                );
            }
        }
    }
    Ok(format!(
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n<title>{}</title>\n<style>{STYLE}</style>\n</head>\n<body>\n{body}</body>\n</html>\n",
        escape(title)
    ))
}

/// An SVG document made fit for inlining: no XML declaration, and a `viewBox` so CSS can
/// scale it.
fn inline_svg(svg: &str) -> String {
    let mut s = svg.trim();
    if s.starts_with("<?xml") {
        if let Some(end) = s.find("?>") {
            s = s[end + 2..].trim_start();
        }
    }
    let mut s = s.to_string();
    if !s.contains("viewBox") {
        if let (Some(w), Some(h)) = (attribute(&s, "width"), attribute(&s, "height")) {
            s = s.replacen("<svg", &format!("<svg viewBox=\"0 0 {w} {h}\""), 1);
        }
    }
    s
}

/// The value of attribute `name` on the root `<svg` element.
fn attribute(svg: &str, name: &str) -> Option<String> {
    let start = svg.find("<svg")?;
    let tag_end = start + svg[start..].find('>')?;
    let tag = &svg[start..tag_end];
    let key = format!(" {name}=\"");
    let at = tag.find(&key)? + key.len();
    let len = tag[at..].find('"')?;
    Some(tag[at..at + len].to_string())
}

/// Which columns hold numbers (right-aligned): all but the first whose every cell, "—" aside,
/// starts like a number.
fn numeric_columns(width: usize, rows: &[Vec<String>]) -> Vec<bool> {
    let looks_numeric = |c: &str| {
        let c = c.trim();
        c.is_empty()
            || c == "—"
            || c.starts_with(|ch: char| ch.is_ascii_digit())
            || (c.starts_with(['-', '+']) && c[1..].starts_with(|ch: char| ch.is_ascii_digit()))
    };
    (0..width)
        .map(|i| {
            i > 0
                && rows
                    .iter()
                    .all(|r| r.get(i).is_none_or(|c| looks_numeric(c)))
        })
        .collect()
}

/// HTML-escapes text.
pub fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn svg_gets_a_view_box_and_loses_its_declaration() {
        let s = inline_svg(
            "<?xml version=\"1.0\"?>\n<svg width=\"10\" height=\"20\" xmlns=\"x\"></svg>",
        );
        assert!(s.starts_with("<svg viewBox=\"0 0 10 20\""));
    }

    #[test]
    fn markdown_tables_escape_pipes() {
        let md = to_markdown(&[Block::Table {
            header: vec!["a".into(), "b".into()],
            rows: vec![vec!["x|y".into(), "1".into()]],
        }]);
        assert!(md.contains("| x\\|y | 1 |"));
    }
}
