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
                    // A `|` splits cells unless escaped; text made inert by `alc_core::escape`
                    // already escapes its own.
                    let cell = |c: &str| {
                        let mut out = String::with_capacity(c.len());
                        let mut prev = '\0';
                        for ch in c.chars() {
                            if ch == '|' && prev != '\\' {
                                out.push('\\');
                            }
                            out.push(if ch == '\n' { ' ' } else { ch });
                            prev = ch;
                        }
                        out
                    };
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
                    // A fence longer than any run of backticks in the text, so none closes it.
                    let longest = t.split(|c| c != '`').map(str::len).max().unwrap_or(0);
                    let fence = "`".repeat(longest.max(2) + 1);
                    let _ = writeln!(s, "{fence}\n{}\n{fence}", t.trim_end());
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
            "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n<meta http-equiv=\"Content-Security-Policy\" content=\"{CSP}\">\n<title>{}</title>\n<style>\n{}\n</style>\n</head>\n<body>\n<h1>{}</h1>\n",
            plain(&self.title),
            CSS,
            inline(&self.title)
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

/// No script of any kind, no fetch: the page's own inline styles and its `data:` images only.
const CSP: &str = "default-src 'none'; style-src 'unsafe-inline'; img-src data:; base-uri 'none'; form-action 'none'";

const CSS: &str = "body{font-family:system-ui,-apple-system,'DejaVu Sans',sans-serif;max-width:1240px;margin:2em auto;padding:0 1em;color:#222;line-height:1.45}\n\
h1{font-size:1.6em;border-bottom:2px solid #ccc;padding-bottom:.2em}h2{margin-top:1.6em;border-bottom:1px solid #ddd}\n\
table{border-collapse:collapse;margin:.6em 0;font-size:.92em}th,td{border:1px solid #ccc;padding:.25em .55em;text-align:left;vertical-align:top}\n\
th{background:#f3f3f3}tr:nth-child(even) td{background:#fafafa}code{background:#f3f3f3;padding:0 .2em;border-radius:3px}\n\
pre{background:#f6f6f6;padding:.8em;overflow-x:auto;font-size:.85em}figure{margin:1em 0}img{max-width:100%;border:1px solid #ddd}\n\
figcaption{color:#555;font-size:.9em}";

fn esc(s: &str) -> String {
    alc_core::escape::html(s)
}

/// The document's inline text (our Markdown subset: backslash escapes, the entities
/// `alc_core::escape::md_text` writes, code spans with any backtick fence, `**bold**`) as HTML,
/// every character of the text escaped.
fn inline(s: &str) -> String {
    let chars: Vec<char> = s.chars().collect();
    let mut out = String::with_capacity(s.len() + 16);
    let mut bold = false;
    let mut i = 0;
    while i < chars.len() {
        let c = chars[i];
        match c {
            '\\' if chars.get(i + 1).is_some_and(char::is_ascii_punctuation) => {
                out.push_str(&esc(&chars[i + 1].to_string()));
                i += 2;
            }
            '&' => {
                let rest: String = chars[i..chars.len().min(i + 6)].iter().collect();
                match ["&lt;", "&gt;", "&amp;", "&quot;"].iter().find(|e| rest.starts_with(**e)) {
                    Some(e) => {
                        out.push_str(e);
                        i += e.len();
                    }
                    None => {
                        out.push_str("&amp;");
                        i += 1;
                    }
                }
            }
            '`' => {
                let n = chars[i..].iter().take_while(|c| **c == '`').count();
                // The closing fence: the next run of exactly n backticks.
                let mut j = i + n;
                let close = loop {
                    if j >= chars.len() {
                        break None;
                    }
                    if chars[j] == '`' {
                        let m = chars[j..].iter().take_while(|c| **c == '`').count();
                        if m == n {
                            break Some(j);
                        }
                        j += m;
                    } else {
                        j += 1;
                    }
                };
                match close {
                    Some(j) => {
                        let mut body: String = chars[i + n..j].iter().collect();
                        if body.len() > 2 && body.starts_with(' ') && body.ends_with(' ') && body.trim() != "" {
                            body = body[1..body.len() - 1].to_owned();
                        }
                        let _ = write!(out, "<code>{}</code>", esc(&body.replace("\\|", "|")));
                        i = j + n;
                    }
                    None => {
                        out.push_str(&"`".repeat(n));
                        i += n;
                    }
                }
            }
            '*' if chars.get(i + 1) == Some(&'*') => {
                out.push_str(if bold { "</strong>" } else { "<strong>" });
                bold = !bold;
                i += 2;
            }
            c => {
                out.push_str(&esc(&c.to_string()));
                i += 1;
            }
        }
    }
    if bold {
        out.push_str("</strong>");
    }
    out
}

/// The inline text without markup, for the page's `<title>`.
fn plain(s: &str) -> String {
    let html = inline(s);
    let mut out = String::new();
    let mut tag = false;
    for c in html.chars() {
        match c {
            '<' => tag = true,
            '>' => tag = false,
            c if !tag => out.push(c),
            _ => {}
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
