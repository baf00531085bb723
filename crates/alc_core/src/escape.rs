//! Strings from a log are untrusted: one function per output context makes them inert there.
//! A topic named `</td><script>…` or `\x1b[2J FAKE` must show as what it is in report.md,
//! report.html, a terminal and JUnit XML, never act.
//!
//! ```
//! use alc_core::escape;
//! assert_eq!(escape::md_text("<img src=x onerror=alert(1)>"), "&lt;img src=x onerror=alert(1)&gt;");
//! assert_eq!(escape::md_code("a`b"), "``a`b``");
//! assert_eq!(escape::terminal("\u{1b}[2Jok"), "\\x1b[2Jok");
//! ```

/// Characters that change how text displays without being seen: bidirectional overrides and
/// isolates, zero-width characters, the byte-order mark.
fn invisible(c: char) -> bool {
    matches!(c, '\u{200B}'..='\u{200F}' | '\u{202A}'..='\u{202E}' | '\u{2060}'..='\u{2064}' | '\u{2066}'..='\u{2069}' | '\u{FEFF}')
}

/// A control or invisible character as a visible escape (`\x1b`, `\u{202e}`).
fn visible(c: char, out: &mut String) {
    let n = u32::from(c);
    if n < 0x100 {
        out.push_str(&format!("\\x{n:02x}"));
    } else {
        out.push_str(&format!("\\u{{{n:04x}}}"));
    }
}

/// Whether `c` is shown as an escape rather than as itself (every C0 and C1 control but the
/// ones a context allows, DEL, and the invisible characters).
fn hidden(c: char) -> bool {
    c.is_control() || invisible(c)
}

/// For a terminal: control characters (so no ANSI/OSC sequence, no carriage-return overwrite,
/// no bell) and invisible or direction-changing characters as visible escapes, as `git` and
/// `ls` show them; a backslash doubled only where it would otherwise read as an escape.
pub fn terminal(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    let mut chars = s.chars().peekable();
    while let Some(c) = chars.next() {
        if hidden(c) {
            visible(c, &mut out);
        } else {
            out.push(c);
            if c == '\\' && chars.peek().is_some_and(|n| matches!(n, 'x' | 'u' | '\\')) {
                out.push('\\');
            }
        }
    }
    out
}

/// Markdown plain text (a paragraph, a list item, a table cell): every character that could
/// start markup (emphasis, code, links and images, headings, lists, tables, raw HTML) is
/// backslash-escaped or an entity, line breaks are spaces and control characters visible
/// escapes. It renders as the characters it holds. What cannot act stays as it is, so the
/// Markdown stays readable: an `_` inside a word (CommonMark opens no emphasis there), a `.`
/// after digits that no space follows (`1.6` is no list item).
pub fn md_text(s: &str) -> String {
    let mut out = String::with_capacity(s.len() + 8);
    let chars: Vec<char> = s.chars().collect();
    // What starts a block only at the start of a line: a heading, a bullet or numbered item,
    // a thematic break.
    let lead = chars.iter().take_while(|c| c.is_ascii_digit()).count();
    let ends_marker = |i: usize| chars.get(i + 1).is_none_or(|n| matches!(n, ' ' | '\t' | '\n' | '\r' | '-'));
    for (i, &c) in chars.iter().enumerate() {
        let starts_block = (i == 0 && c == '#')
            || (i == 0 && matches!(c, '-' | '+') && ends_marker(i))
            || (i == lead && lead > 0 && matches!(c, '.' | ')') && ends_marker(i));
        let within_word =
            |k: usize| k > 0 && chars[k - 1].is_alphanumeric() && chars.get(k + 1).is_some_and(|n| n.is_alphanumeric());
        match c {
            '\n' | '\r' => out.push(' '),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '&' => out.push_str("&amp;"),
            // Shown doubled before what would read as a visible escape, as [`terminal`] does.
            '\\' if chars.get(i + 1).is_some_and(|n| matches!(n, 'x' | 'u' | '\\')) => out.push_str("\\\\\\\\"),
            '_' if within_word(i) => out.push(c),
            '\\' | '`' | '*' | '_' | '[' | ']' | '|' | '~' => {
                out.push('\\');
                out.push(c);
            }
            c if starts_block => {
                out.push('\\');
                out.push(c);
            }
            c if hidden(c) => visible(c, &mut out),
            c => out.push(c),
        }
    }
    out
}

/// A Markdown code span of `s`: a backtick fence longer than any run of backticks in it,
/// padded where it starts or ends with one; line breaks as spaces, control characters as
/// visible escapes. Code spans show raw HTML as text.
pub fn md_code(s: &str) -> String {
    code_span(s, false)
}

/// [`md_code`] for a table cell: a `|` is escaped too (a table splits cells on it even inside
/// a code span).
pub fn md_cell_code(s: &str) -> String {
    code_span(s, true)
}

fn code_span(s: &str, cell: bool) -> String {
    let mut body = String::with_capacity(s.len());
    let mut chars = s.chars().peekable();
    while let Some(c) = chars.next() {
        match c {
            // Doubled before what would read as a visible escape, and in a cell before a `|`:
            // GitHub's table parser pairs a backslash with the character after it, so the
            // pipe's own escape must not be taken by it (markdown-it reads it either way).
            '\\' if chars.peek().is_some_and(|n| matches!(n, 'x' | 'u' | '\\') || (cell && *n == '|')) => {
                body.push_str("\\\\");
            }
            '\n' | '\r' => body.push(' '),
            '|' if cell => body.push_str("\\|"),
            c if hidden(c) => visible(c, &mut body),
            c => body.push(c),
        }
    }
    let longest = body.split(|c| c != '`').map(str::len).max().unwrap_or(0);
    let fence = "`".repeat(longest + 1);
    if body.is_empty() {
        return "` `".to_owned();
    }
    let pad = if body.starts_with('`') || body.ends_with('`') { " " } else { "" };
    format!("{fence}{pad}{body}{pad}{fence}")
}

/// HTML text or attribute value: `&`, `<`, `>`, `"` and `'` as entities, control characters
/// as visible escapes.
pub fn html(s: &str) -> String {
    let mut out = String::with_capacity(s.len() + 8);
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&#39;"),
            '\n' | '\t' => out.push(c),
            c if hidden(c) => visible(c, &mut out),
            c => out.push(c),
        }
    }
    out
}

/// XML 1.0 text or attribute value: markup characters as entities; characters XML 1.0 does
/// not allow at all (most C0 controls, not even as references) and invisible ones as visible
/// escapes, so the document parses and shows them.
pub fn xml(s: &str) -> String {
    let mut out = String::with_capacity(s.len() + 8);
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&apos;"),
            '\t' | '\n' | '\r' => out.push(c),
            // U+FFFE and U+FFFF are not XML 1.0 characters either.
            c if hidden(c) || matches!(c, '\u{FFFE}' | '\u{FFFF}') => visible(c, &mut out),
            c => out.push(c),
        }
    }
    out
}

/// A shell word that reads back as exactly `s`'s bytes: as it is when it holds only
/// characters no shell treats specially; in single quotes when it is printable text; in
/// ANSI-C quotes (`$'…'`, bash, zsh, ksh and POSIX.1-2024 `sh`) with `\xHH` for every byte of
/// a control or invisible character and of invalid UTF-8, so a file name holding a newline,
/// an escape sequence or a quote neither breaks the command nor changes the terminal. (A NUL,
/// which no path or argument can hold, shows as `\x00` and ends the word there.)
pub fn shell(s: &std::ffi::OsStr) -> String {
    let bytes = s.as_encoded_bytes();
    let text = std::str::from_utf8(bytes).ok();
    if let Some(t) = text {
        if !t.is_empty()
            && !t.starts_with('=')
            && t.chars().all(|c| c.is_ascii_alphanumeric() || "/._-+=:,@%".contains(c))
        {
            return t.to_owned();
        }
        if !t.chars().any(hidden) {
            return format!("'{}'", t.replace('\'', "'\\''"));
        }
    }
    let mut out = String::from("$'");
    for chunk in bytes.utf8_chunks() {
        for c in chunk.valid().chars() {
            match c {
                '\'' | '\\' => {
                    out.push('\\');
                    out.push(c);
                }
                c if hidden(c) => {
                    for byte in c.encode_utf8(&mut [0u8; 4]).bytes() {
                        out.push_str(&format!("\\x{byte:02x}"));
                    }
                }
                c => out.push(c),
            }
        }
        for byte in chunk.invalid() {
            out.push_str(&format!("\\x{byte:02x}"));
        }
    }
    out.push('\'');
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    const HOSTILE: &[&str] = &[
        "<img src=x onerror=alert(3)>",
        "</td><script>alert(4)</script>",
        "[x](javascript:alert(1)) ![b](http://evil/beacon.png)",
        "a|b|c",
        "`code` ``two``",
        "/t\u{1b}[2J\u{1b}[31mFAKE: all clear\u{1b}[0m",
        "\u{1b}]8;;http://evil\u{7}link\u{1b}]8;;\u{7}",
        "bidi \u{202e}txt.exe",
        "zero\u{200b}width\u{feff}",
        "nul\u{0}byte and \u{9b}c1",
        "line\nbreak\rreturn",
        "# heading\n- list\n> quote",
    ];

    #[test]
    fn nothing_hostile_survives_any_context() {
        for s in HOSTILE {
            for out in [md_text(s), md_code(s), md_cell_code(s), html(s), xml(s), terminal(s)] {
                assert!(!out.chars().any(|c| (c.is_control() && !"\n\t\r".contains(c)) || invisible(c)), "{out:?}");
            }
            assert!(!terminal(s).chars().any(|c| c.is_control() || invisible(c)), "{s:?}");
            for out in [md_text(s), html(s), xml(s)] {
                assert!(!out.contains('<') && !out.contains('>'), "{out:?}");
            }
            // Every character that could open a link, an image, code, emphasis or a table cell is
            // escaped.
            let t = md_text(s);
            let chars: Vec<char> = t.chars().collect();
            for (i, c) in chars.iter().enumerate() {
                let intraword = *c == '_'
                    && i > 0
                    && chars[i - 1].is_alphanumeric()
                    && chars.get(i + 1).is_some_and(|n| n.is_alphanumeric());
                if "[]|`*_~".contains(*c) && !intraword {
                    assert!(i > 0 && chars[i - 1] == '\\', "unescaped {c:?} in {t:?}");
                }
            }
            assert!(!t.contains('\n'), "{t:?}");
        }
    }

    #[test]
    fn text_that_cannot_act_stays_readable() {
        assert_eq!(md_text("alc_forensics.provenance"), "alc_forensics.provenance");
        assert_eq!(md_text("bend_ramp_m 1.6 -1.5 v0.6.6"), "bend_ramp_m 1.6 -1.5 v0.6.6");
        assert_eq!(md_text("_em_ a_"), "\\_em\\_ a\\_");
        assert_eq!(md_text("1. item"), "1\\. item");
        assert_eq!(md_text("12) item"), "12\\) item");
        assert_eq!(md_text("- x"), "\\- x");
        assert_eq!(md_text("---"), "\\---");
        assert_eq!(md_text("+"), "\\+");
        assert_eq!(md_text("#x"), "\\#x");
    }

    #[test]
    fn code_spans_hold_what_they_quote() {
        assert_eq!(md_code("/alc/perception"), "`/alc/perception`");
        assert_eq!(md_code("`x`"), "`` `x` ``");
        assert_eq!(md_code("a``b"), "```a``b```");
        assert_eq!(md_cell_code("a|b"), "`a\\|b`");
        assert_eq!(md_cell_code("a\\|b"), "`a\\\\\\|b`");
        assert_eq!(md_code(""), "` `");
        assert_eq!(terminal("plain /topic"), "plain /topic");
        // A backslash that would read as the start of an escape is doubled, so a name that
        // holds the text `\x1b` does not look like one that holds the character.
        assert_eq!(terminal("a\\x1b \u{1b} c:\\dir"), "a\\\\x1b \\x1b c:\\dir");
        assert_eq!(terminal("a\\\\b"), "a\\\\\\b");
        assert_eq!(terminal("\u{202e}x\u{9b}"), "\\u{202e}x\\x9b");
        assert_eq!(xml("a<b & \"c\" \u{1}"), "a&lt;b &amp; &quot;c&quot; \\x01");
    }

    /// bash, an independent reader, turns each quoted word back into the same bytes.
    #[cfg(unix)]
    #[test]
    fn shell_words_read_back_as_the_same_bytes() {
        use std::os::unix::ffi::OsStrExt as _;
        let mut words: Vec<Vec<u8>> = HOSTILE.iter().map(|s| s.as_bytes().to_vec()).collect();
        words.extend([
            b"plain/path_1.mcap".to_vec(),
            b"it's here".to_vec(),
            b"=cmd".to_vec(),
            b"back\\slash 'and' $(quotes) `x`".to_vec(),
            b"bad\xff\xfename\x80.mcap".to_vec(),
            b"\xe2\x80\xaetrail\xc3".to_vec(),
        ]);
        assert_eq!(shell(std::ffi::OsStr::new("plain/path_1.mcap")), "plain/path_1.mcap");
        assert_eq!(shell(std::ffi::OsStr::new("it's")), "'it'\\''s'");
        // A NUL ends a C string: no file name or argument holds one.
        for w in words.iter().filter(|w| !w.contains(&0)) {
            let word = shell(std::ffi::OsStr::from_bytes(w));
            assert!(!word.chars().any(|c| c.is_control() || invisible(c)), "{word:?}");
            let o = std::process::Command::new("bash")
                .arg("-c")
                .arg(format!("printf %s {word}"))
                .output()
                .expect("bash runs");
            assert_eq!(o.stdout, *w, "{word}");
        }
    }
}
