//! Text that came from outside (a network peer, a viewer, a file), made safe to print and to
//! record: the one cleaning rule for every such string (#24).

/// `s` with control characters escaped (`\n`, `\u{1b}`, …) and at most `max_chars` characters
/// kept; a longer text is cut and ends with its length.
pub fn printable(s: &str, max_chars: usize) -> String {
    let mut out = String::new();
    for (n, c) in s.chars().enumerate() {
        if n == max_chars {
            out.push_str(&format!("… ({} characters)", s.chars().count()));
            break;
        }
        if c.is_control() || reorders_text(c) {
            out.extend(c.escape_default());
        } else {
            out.push(c);
        }
    }
    out
}

/// Invisible characters that change how a terminal or viewer shows the text around them: the
/// bidirectional overrides and isolates (U+202E turns a line around), zero-width ones, the BOM.
fn reorders_text(c: char) -> bool {
    matches!(c, '\u{200B}'..='\u{200F}' | '\u{202A}'..='\u{202E}' | '\u{2066}'..='\u{2069}' | '\u{FEFF}')
}

#[cfg(test)]
mod tests {
    use super::printable;

    #[test]
    fn control_characters_are_escaped_and_long_text_cut() {
        assert_eq!(printable("gain", 64), "gain");
        assert_eq!(printable("a\u{1b}[2Jb\n", 64), "a\\u{1b}[2Jb\\n");
        let long = "x".repeat(30_000);
        let p = printable(&long, 64);
        assert!(p.starts_with(&"x".repeat(64)));
        assert!(p.ends_with("… (30000 characters)"), "{p}");
        assert!(p.chars().count() < 100);
        assert_eq!(printable("ü€", 1), "ü… (2 characters)");
        assert_eq!(printable("a\u{202e}b\u{200b}", 64), "a\\u{202e}b\\u{200b}");
    }
}
