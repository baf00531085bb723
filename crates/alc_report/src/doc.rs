//! A small document model the Markdown and HTML reports are both rendered from, so the two
//! always say the same thing.

use std::fmt::Write as _;

/// One block of a report.
#[derive(Debug, Clone, PartialEq)]
pub enum Block {
    Heading(u8, String),
    Para(String),
    /// A bulleted list.
    List(Vec<String>),
    Table {
        head: Vec<String>,
        rows: Vec<Vec<String>>,
    },
    /// A plot: alt text, path relative to the report, the PNG bytes (inlined in HTML).
    Image {
        alt: String,
        path: String,
        png: Vec<u8>,
    },
    Code(String),
}

/// A document: a title and blocks.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Doc {
    pub title: String,
    pub blocks: Vec<Block>,
}

impl Doc {
    pub fn new(title: impl Into<String>) -> Self {
        Doc { title: title.into(), blocks: Vec::new() }
    }
    pub fn h(&mut self, level: u8, text: impl Into<String>) {
        self.blocks.push(Block::Heading(level, text.into()));
    }
    pub fn p(&mut self, text: impl Into<String>) {
        self.blocks.push(Block::Para(text.into()));
    }
    pub fn list(&mut self, items: Vec<String>) {
        if !items.is_empty() {
            self.blocks.push(Block::List(items));
        }
    }
    pub fn table(&mut self, head: &[&str], rows: Vec<Vec<String>>) {
        self.blocks.push(Block::Table { head: head.iter().map(|s| (*s).to_owned()).collect(), rows });
    }

    /// GitHub-flavoured Markdown.
    pub fn markdown(&self) -> String {
        let mut s = format!("# {}\n", self.title);
        for b in &self.blocks {
            s.push('\n');
            match b {
                Block::Heading(l, t) => {
                    let _ = writeln!(s, "{} {}", "#".repeat(usize::from(*l).clamp(2, 6)), t);
                }
                Block::Para(t) => {
                    let _ = writeln!(s, "{t}");
                }
                Block::List(items) => {
                    for i in items {
                        let _ = writeln!(s, "- {i}");
                    }
                }
                Block::Table { head, rows } => {
                    let cell = |c: &str| c.replace('|', "\\|").replace('\n', " ");
                    let _ = writeln!(s, "| {} |", head.iter().map(|h| cell(h)).collect::<Vec<_>>().join(" | "));
                    let _ = writeln!(s, "|{}", "---|".repeat(head.len()));
                    for r in rows {
                        let _ = writeln!(s, "| {} |", r.iter().map(|c| cell(c)).collect::<Vec<_>>().join(" | "));
                    }
                }
                Block::Image { alt, path, .. } => {
                    let _ = writeln!(s, "![{alt}]({path})");
                }
                Block::Code(t) => {
                    let _ = writeln!(s, "```\n{}\n```", t.trim_end());
                }
            }
        }
        s
    }

    /// One self-contained HTML page (inline CSS, plots inlined as base64 PNG).
    pub fn html(&self) -> String {
        use base64::Engine as _;
        let mut s = String::new();
        let _ = write!(
            s,
            "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n<title>{}</title>\n<style>\n{}\n</style>\n</head>\n<body>\n<h1>{}</h1>\n",
            esc(&self.title),
            CSS,
            esc(&self.title)
        );
        for b in &self.blocks {
            match b {
                Block::Heading(l, t) => {
                    let l = (*l).clamp(2, 6);
                    let _ = writeln!(s, "<h{l}>{}</h{l}>", inline(t));
                }
                Block::Para(t) => {
                    let _ = writeln!(s, "<p>{}</p>", inline(t));
                }
                Block::List(items) => {
                    s.push_str("<ul>\n");
                    for i in items {
                        let _ = writeln!(s, "<li>{}</li>", inline(i));
                    }
                    s.push_str("</ul>\n");
                }
                Block::Table { head, rows } => {
                    s.push_str("<table>\n<thead><tr>");
                    for h in head {
                        let _ = write!(s, "<th>{}</th>", inline(h));
                    }
                    s.push_str("</tr></thead>\n<tbody>\n");
                    for r in rows {
                        s.push_str("<tr>");
                        for c in r {
                            let _ = write!(s, "<td>{}</td>", inline(c));
                        }
                        s.push_str("</tr>\n");
                    }
                    s.push_str("</tbody>\n</table>\n");
                }
                Block::Image { alt, png, .. } => {
                    let _ = writeln!(
                        s,
                        "<figure><img alt=\"{}\" src=\"data:image/png;base64,{}\"><figcaption>{}</figcaption></figure>",
                        esc(alt),
                        base64::engine::general_purpose::STANDARD.encode(png),
                        esc(alt)
                    );
                }
                Block::Code(t) => {
                    let _ = writeln!(s, "<pre><code>{}</code></pre>", esc(t.trim_end()));
                }
            }
        }
        s.push_str("</body>\n</html>\n");
        s
    }
}

const CSS: &str = "body{font-family:system-ui,-apple-system,'DejaVu Sans',sans-serif;max-width:1240px;margin:2em auto;padding:0 1em;color:#222;line-height:1.45}\n\
h1{font-size:1.6em;border-bottom:2px solid #ccc;padding-bottom:.2em}h2{margin-top:1.6em;border-bottom:1px solid #ddd}\n\
table{border-collapse:collapse;margin:.6em 0;font-size:.92em}th,td{border:1px solid #ccc;padding:.25em .55em;text-align:left;vertical-align:top}\n\
th{background:#f3f3f3}tr:nth-child(even) td{background:#fafafa}code{background:#f3f3f3;padding:0 .2em;border-radius:3px}\n\
pre{background:#f6f6f6;padding:.8em;overflow-x:auto;font-size:.85em}figure{margin:1em 0}img{max-width:100%;border:1px solid #ddd}\n\
figcaption{color:#555;font-size:.9em}";

fn esc(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;").replace('"', "&quot;")
}

/// Escapes and turns `code` spans and **bold** into HTML.
fn inline(s: &str) -> String {
    let mut out = String::new();
    for (i, part) in esc(s).split('`').enumerate() {
        if i % 2 == 1 {
            let _ = write!(out, "<code>{part}</code>");
        } else {
            for (j, seg) in part.split("**").enumerate() {
                if j % 2 == 1 {
                    let _ = write!(out, "<strong>{seg}</strong>");
                } else {
                    out.push_str(seg);
                }
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn both_renderings_carry_the_content_and_escape_it() {
        let mut d = Doc::new("T <1>");
        d.h(2, "Section");
        d.p("a `b|c` and **d**");
        d.table(&["x", "y"], vec![vec!["1|2".into(), "<3>".into()]]);
        d.blocks.push(Block::Image { alt: "plot".into(), path: "plots/p.png".into(), png: vec![1, 2, 3] });
        let md = d.markdown();
        assert!(md.starts_with("# T <1>\n"));
        assert!(md.contains("| 1\\|2 | <3> |"));
        assert!(md.contains("![plot](plots/p.png)"));
        let html = d.html();
        assert!(html.contains("<title>T &lt;1&gt;</title>"));
        assert!(html.contains("<code>b|c</code>") && html.contains("<strong>d</strong>"));
        assert!(html.contains("<td>&lt;3&gt;</td>"));
        assert!(html.contains("src=\"data:image/png;base64,AQID\""), "inlined, no external reference");
        assert!(!html.contains("plots/p.png"));
    }
}
