//! The guide cannot rot (#26): every relative link of `README.md`, `ARCHITECTURE.md`,
//! `docs/*.md` and `hw/PROTOCOL.md` resolves, every example command in them (and in the
//! binary's own `--help` texts) parses with the binary's own grammar, and every page of `docs/`
//! opens with an example. Nothing here runs a command: an example is parsed by
//! `beamtwin::cli::Cli`, the clap definition `main.rs` parses with, and only parsed.
//!
//! The rules (`docs/README.md`, "Keeping the guide true", says the same to a writer):
//!
//! - **Links.** A link without a scheme (`https:`, `mailto:`, …) is relative. Its path, read
//!   from the file's folder (or from the repository root when it starts with `/`), must name a
//!   file or folder inside the repository. A `#fragment` must be a heading anchor of the target
//!   Markdown file made GitHub's way (lower case; letters, digits, `-` and `_` kept, each space
//!   a `-`, everything else dropped; a repeated heading gets `-1`, `-2`, …), or `L<n>` /
//!   `L<n>-L<m>` on a file that is not Markdown.
//! - **Examples.** Any line of a fenced code block (any info string) whose command is
//!   `beamtwin …`, `…/beamtwin …` (e.g. `target/release/beamtwin`) or `cargo run … -p beamtwin
//!   … -- …`. Leading whitespace and a `$ ` prompt are dropped, a line ending in `\` goes on on
//!   the next, words are split as a POSIX shell does (quotes; `#` starts a comment), and the
//!   words split into commands at `&&`, `||`, `;`, `|` and `&`; redirections (`>`, `2>&1`, …)
//!   and leading `NAME=value` assignments are dropped. Each such command's words after
//!   `beamtwin` must parse; `--help` and `--version` count as parsing. So an example is written
//!   as a user would type it: concrete values, no `[optional]` brackets, no `A|B` choices.
//! - **Pages.** Each `docs/*.md` has a fenced code block before its first `##` heading.

use std::collections::{HashMap, HashSet};
use std::path::{Path, PathBuf};

use beamtwin::cli::Cli;
use clap::{CommandFactory, Parser};
use pulldown_cmark::{CodeBlockKind, Event, Tag, TagEnd};

/// The repository root (this crate is `tests/`).
fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("tests/ has a parent")
        .to_path_buf()
}

/// The Markdown files the guide consists of: README, the map, the protocol and `docs/*.md`.
fn guide_files() -> Vec<PathBuf> {
    let root = root();
    let mut files: Vec<PathBuf> = ["README.md", "ARCHITECTURE.md", "hw/PROTOCOL.md"]
        .iter()
        .map(|f| root.join(f))
        .collect();
    let mut docs: Vec<PathBuf> = std::fs::read_dir(root.join("docs"))
        .expect("docs/ exists")
        .map(|e| e.expect("a docs/ entry").path())
        .filter(|p| p.extension().is_some_and(|e| e == "md"))
        .collect();
    docs.sort();
    assert!(!docs.is_empty(), "docs/ holds no Markdown page");
    files.extend(docs);
    files
}

fn read(path: &Path) -> String {
    std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// 1-based line of a byte offset.
fn line_of(text: &str, offset: usize) -> usize {
    text[..offset].bytes().filter(|&b| b == b'\n').count() + 1
}

fn markdown(
    text: &str,
) -> pulldown_cmark::OffsetIter<'_, pulldown_cmark::DefaultBrokenLinkCallback> {
    let options =
        pulldown_cmark::Options::ENABLE_TABLES | pulldown_cmark::Options::ENABLE_STRIKETHROUGH;
    pulldown_cmark::Parser::new_ext(text, options).into_offset_iter()
}

// ------------------------------------------------------------------------------------------
// Anchors and links

/// GitHub's anchor of a heading's text (github-slugger's rule, without a repeat's suffix).
fn slug(heading: &str) -> String {
    heading
        .chars()
        .filter_map(|c| match c {
            ' ' => Some('-'),
            '-' | '_' => Some(c),
            c if c.is_alphanumeric() => Some(c),
            _ => None,
        })
        .flat_map(char::to_lowercase)
        .collect()
}

/// Every heading anchor of a Markdown text, repeats numbered as GitHub numbers them.
fn anchors(text: &str) -> HashSet<String> {
    let mut seen: HashMap<String, usize> = HashMap::new();
    let mut out = HashSet::new();
    let mut heading: Option<String> = None;
    for (event, _) in markdown(text) {
        match event {
            Event::Start(Tag::Heading { .. }) => heading = Some(String::new()),
            Event::Text(t) | Event::Code(t) => {
                if let Some(h) = heading.as_mut() {
                    h.push_str(&t);
                }
            }
            Event::End(TagEnd::Heading(_)) => {
                let base = slug(&heading.take().unwrap_or_default());
                let n = seen.entry(base.clone()).or_insert(0);
                out.insert(if *n == 0 {
                    base.clone()
                } else {
                    format!("{base}-{n}")
                });
                *n += 1;
            }
            _ => {}
        }
    }
    out
}

/// `(line, destination)` of every link and image of a Markdown text.
fn links(text: &str) -> Vec<(usize, String)> {
    markdown(text)
        .filter_map(|(event, range)| match event {
            Event::Start(Tag::Link { dest_url, .. })
            | Event::Start(Tag::Image { dest_url, .. }) => {
                Some((line_of(text, range.start), dest_url.to_string()))
            }
            _ => None,
        })
        .collect()
}

fn has_scheme(dest: &str) -> bool {
    match dest.find(':') {
        Some(i) => !dest[..i].contains(['/', '#', '.']) && i > 0,
        None => false,
    }
}

/// `%xx` escapes of a link's path decoded (a space is `%20` in a link).
fn percent_decoded(s: &str) -> String {
    let bytes = s.as_bytes();
    let mut out = Vec::with_capacity(bytes.len());
    let mut i = 0;
    while i < bytes.len() {
        let hex = bytes
            .get(i + 1..i + 3)
            .and_then(|h| std::str::from_utf8(h).ok());
        match (bytes[i], hex.and_then(|h| u8::from_str_radix(h, 16).ok())) {
            (b'%', Some(b)) => {
                out.push(b);
                i += 3;
            }
            (b, _) => {
                out.push(b);
                i += 1;
            }
        }
    }
    String::from_utf8_lossy(&out).into_owned()
}

fn is_line_anchor(frag: &str) -> bool {
    let line = |s: &str| {
        s.strip_prefix('L')
            .is_some_and(|n| !n.is_empty() && n.bytes().all(|b| b.is_ascii_digit()))
    };
    match frag.split_once('-') {
        Some((a, b)) => line(a) && line(b),
        None => line(frag),
    }
}

/// What is wrong with the relative links of `file` (text `text`), inside repository `root`.
fn link_problems(root: &Path, file: &Path, text: &str) -> Vec<String> {
    let root = root.canonicalize().expect("the root exists");
    let mut problems = Vec::new();
    let mut anchor_cache: HashMap<PathBuf, HashSet<String>> = HashMap::new();
    for (line, dest) in links(text) {
        if has_scheme(&dest) {
            continue;
        }
        let at = format!("{}:{line}: link `{dest}`", file.display());
        let (path, frag) = match dest.split_once('#') {
            Some((p, f)) => (p, Some(f)),
            None => (dest.as_str(), None),
        };
        let target = if path.is_empty() {
            file.to_path_buf()
        } else if let Some(from_root) = path.strip_prefix('/') {
            root.join(percent_decoded(from_root))
        } else {
            file.parent()
                .unwrap_or(Path::new("."))
                .join(percent_decoded(path))
        };
        let target = match target.canonicalize() {
            Ok(t) if t.starts_with(&root) => t,
            Ok(t) => {
                problems.push(format!("{at}: {} lies outside the repository", t.display()));
                continue;
            }
            Err(_) => {
                problems.push(format!("{at}: no such file or folder {}", target.display()));
                continue;
            }
        };
        let Some(frag) = frag else { continue };
        if target.extension().is_some_and(|e| e == "md") {
            let known = anchor_cache
                .entry(target.clone())
                .or_insert_with(|| anchors(&read(&target)));
            if !known.contains(&percent_decoded(frag)) {
                problems.push(format!(
                    "{at}: {} has no heading with anchor #{frag}",
                    target.display()
                ));
            }
        } else if !is_line_anchor(frag) {
            problems.push(format!(
                "{at}: #{frag} on a file that is not Markdown (only #L<n> there)"
            ));
        }
    }
    problems
}

// ------------------------------------------------------------------------------------------
// Example commands

/// One example command: where it stands and the words after `beamtwin`.
#[derive(Debug, Clone)]
struct Example {
    line: usize,
    args: Vec<String>,
}

/// The fenced code blocks of a Markdown text: (line of the block's first content line, text).
fn code_blocks(text: &str) -> Vec<(usize, String)> {
    let mut blocks = Vec::new();
    let mut current: Option<(usize, String)> = None;
    for (event, range) in markdown(text) {
        match event {
            Event::Start(Tag::CodeBlock(CodeBlockKind::Fenced(_))) => {
                current = Some((line_of(text, range.start) + 1, String::new()));
            }
            Event::Text(t) => {
                if let Some((_, body)) = current.as_mut() {
                    body.push_str(&t);
                }
            }
            Event::End(TagEnd::CodeBlock) => blocks.extend(current.take()),
            _ => {}
        }
    }
    blocks
}

fn is_operator(word: &str) -> bool {
    matches!(word, "&&" | "||" | ";" | "|" | "&")
}

/// A redirection word, and whether its target is the next word (`>` `file`) or glued to it.
fn redirection(word: &str) -> Option<bool> {
    let rest = word.trim_start_matches(|c: char| c.is_ascii_digit() || c == '&');
    let op = ["&>>", ">>", ">&", "<<", ">", "<"]
        .into_iter()
        .find(|op| rest.starts_with(op))?;
    Some(rest.len() == op.len())
}

/// The words after `beamtwin` when `words` is a beamtwin command, else `None`.
fn beamtwin_args(words: &[String]) -> Option<Vec<String>> {
    // Leading `NAME=value` words are the environment, not the command.
    let is_assignment = |w: &String| w.contains('=') && !w.starts_with('-');
    let first = words.iter().position(|w| !is_assignment(w))?;
    let words = &words[first..];
    let program = words.first()?;
    if program == "beamtwin" || program.ends_with("/beamtwin") {
        return Some(words[1..].to_vec());
    }
    if program == "cargo" && words.get(1).is_some_and(|w| w == "run") {
        let dashes = words.iter().position(|w| w == "--")?;
        let cargo = &words[..dashes];
        let names_it = cargo
            .windows(2)
            .any(|w| (w[0] == "-p" || w[0] == "--package") && w[1] == "beamtwin")
            || cargo
                .iter()
                .any(|w| w == "--package=beamtwin" || w == "-pbeamtwin");
        return names_it.then(|| words[dashes + 1..].to_vec());
    }
    None
}

/// The example commands of a Markdown text, or what could not be read.
fn examples(text: &str) -> (Vec<Example>, Vec<String>) {
    let mut found = Vec::new();
    let mut problems = Vec::new();
    for (first_line, body) in code_blocks(text) {
        let mut logical = String::new();
        let mut start = first_line;
        for (i, raw) in body.lines().enumerate() {
            if logical.is_empty() {
                start = first_line + i;
            }
            let line = raw.trim_start();
            let line = line.strip_prefix("$ ").unwrap_or(line);
            if let Some(cont) = line.strip_suffix('\\') {
                logical.push_str(cont);
                logical.push(' ');
                continue;
            }
            logical.push_str(line);
            let whole = std::mem::take(&mut logical);
            if !whole.contains("beamtwin") {
                continue;
            }
            let Some(words) = shlex::split(&whole) else {
                problems.push(format!("line {start}: unbalanced quotes in `{whole}`"));
                continue;
            };
            let mut command: Vec<String> = Vec::new();
            let mut skip_next = false;
            for word in words.into_iter().chain(std::iter::once(";".to_string())) {
                if skip_next {
                    skip_next = false;
                } else if is_operator(&word) {
                    if let Some(args) = beamtwin_args(&command) {
                        found.push(Example { line: start, args });
                    }
                    command.clear();
                } else if let Some(separate) = redirection(&word) {
                    skip_next = separate;
                } else {
                    command.push(word);
                }
            }
        }
    }
    (found, problems)
}

/// Why `args` does not parse as a beamtwin command line, or `None` when it does.
fn parse_problem(args: &[String]) -> Option<String> {
    let argv = std::iter::once("beamtwin".to_string()).chain(args.iter().cloned());
    match Cli::try_parse_from(argv) {
        Ok(_) => None,
        Err(e)
            if matches!(
                e.kind(),
                clap::error::ErrorKind::DisplayHelp | clap::error::ErrorKind::DisplayVersion
            ) =>
        {
            None
        }
        Err(e) => Some(
            e.to_string()
                .lines()
                .next()
                .unwrap_or("does not parse")
                .to_string(),
        ),
    }
}

/// What is wrong with the example commands of a Markdown text (`origin` names it).
fn example_problems(origin: &str, text: &str) -> Vec<String> {
    let (found, mut problems) = examples(text);
    problems
        .iter_mut()
        .for_each(|p| *p = format!("{origin}: {p}"));
    for ex in found {
        if let Some(why) = parse_problem(&ex.args) {
            problems.push(format!(
                "{origin}:{}: `beamtwin {}`: {why}",
                ex.line,
                ex.args.join(" ")
            ));
        }
    }
    problems
}

/// Every subcommand's `--help` text after its options (where the examples are), by path.
fn help_texts() -> Vec<(String, String)> {
    fn walk(cmd: &clap::Command, path: &str, out: &mut Vec<(String, String)>) {
        for text in [cmd.get_after_help(), cmd.get_after_long_help()]
            .into_iter()
            .flatten()
        {
            out.push((path.to_string(), text.to_string()));
        }
        for sub in cmd.get_subcommands() {
            walk(sub, &format!("{path} {}", sub.get_name()), out);
        }
    }
    let mut out = Vec::new();
    walk(&Cli::command(), "beamtwin", &mut out);
    out
}

// ------------------------------------------------------------------------------------------
// The checks of the repository's guide

#[test]
fn every_relative_link_of_the_guide_resolves() {
    let root = root();
    let problems: Vec<String> = guide_files()
        .iter()
        .flat_map(|f| link_problems(&root, f, &read(f)))
        .collect();
    assert!(
        problems.is_empty(),
        "broken links:\n{}",
        problems.join("\n")
    );
}

#[test]
fn every_example_command_of_the_guide_parses() {
    let root = root();
    let mut problems = Vec::new();
    let mut count = 0;
    for file in guide_files() {
        let text = read(&file);
        count += examples(&text).0.len();
        let origin = file
            .strip_prefix(&root)
            .unwrap_or(&file)
            .display()
            .to_string();
        problems.extend(example_problems(&origin, &text));
    }
    assert!(
        problems.is_empty(),
        "examples that do not parse:\n{}",
        problems.join("\n")
    );
    // The README's first command is there, and the pages hold examples at all.
    let readme = examples(&read(&root.join("README.md"))).0;
    assert!(
        readme.iter().any(|e| e.args == ["demo"]),
        "README.md lost `cargo run --release -p beamtwin -- demo`: {readme:?}"
    );
    assert!(
        count >= 50,
        "only {count} example commands found in the guide"
    );
}

#[test]
fn every_example_in_the_binarys_help_parses() {
    let mut problems = Vec::new();
    let mut count = 0;
    for (path, text) in help_texts() {
        // The help text is not Markdown: each line is one example when it starts with one.
        let block = format!("```\n{text}\n```\n");
        count += examples(&block).0.len();
        problems.extend(example_problems(&format!("`{path} --help`"), &block));
    }
    assert!(
        problems.is_empty(),
        "help examples that do not parse:\n{}",
        problems.join("\n")
    );
    assert!(count >= 19, "only {count} examples in the help texts");
}

#[test]
fn every_docs_page_opens_with_an_example() {
    let root = root();
    let mut problems = Vec::new();
    for file in guide_files()
        .into_iter()
        .filter(|f| f.starts_with(root.join("docs")))
    {
        let text = read(&file);
        let mut ok = false;
        for (event, _) in markdown(&text) {
            match event {
                Event::Start(Tag::CodeBlock(CodeBlockKind::Fenced(_))) => {
                    ok = true;
                    break;
                }
                Event::Start(Tag::Heading { level, .. })
                    if level > pulldown_cmark::HeadingLevel::H1 =>
                {
                    break
                }
                _ => {}
            }
        }
        if !ok {
            problems.push(file.display().to_string());
        }
    }
    assert!(
        problems.is_empty(),
        "pages without an example before their first section:\n{}",
        problems.join("\n")
    );
}

// ------------------------------------------------------------------------------------------
// The checker checked: what it must refuse, it refuses

fn block(lines: &str) -> String {
    format!("Some text.\n\n```sh\n{lines}\n```\n")
}

#[test]
fn a_wrong_flag_subcommand_or_value_in_an_example_fails_the_check() {
    let good = "beamtwin simulate --controller apf --excite tap --duration 2 -o run.mcap";
    assert_eq!(example_problems("t.md", &block(good)), Vec::<String>::new());
    assert_eq!(examples(&block(good)).0.len(), 1);

    for bad in [
        "beamtwin simulate --controller apf --excite tap --durration 2 -o run.mcap", // a flag
        "beamtwin simulat --controller apf -o run.mcap",                             // a subcommand
        "beamtwin simulate --controller apf -o run.mcap --speed 1000",               // out of range
        "beamtwin simulate --controller apf",                                        // -o missing
        "cargo run --release -p beamtwin -- demo --no-vidoe",                        // via cargo
        "target/release/beamtwin demo --jsn",                                        // by path
        "BEAMTWIN_NO_RT=1 beamtwin run --backend twin -o r.mcap --controler apf",    // after NAME=v
        "beamtwin modes > m.txt && beamtwin tune --segmnts 10 -o t.toml",            // chained
        "beamtwin simulate --controller apf \\\n    --excite tap --durration 2 -o run.mcap", // continued
        "  $ beamtwin identify --jsn tap.mcap", // a prompt
    ] {
        let problems = example_problems("t.md", &block(bad));
        assert_eq!(problems.len(), 1, "`{bad}` must fail once: {problems:?}");
        assert!(
            problems[0].starts_with("t.md:4: `beamtwin "),
            "{problems:?}"
        );
    }
    // The wrong word is named.
    let p = example_problems("t.md", &block("beamtwin modes --segmnts 10"));
    assert!(p[0].contains("--segmnts"), "{p:?}");
    // Not examples: a comment, another program, a redirect target, help.
    for fine in [
        "ls out/ # beamtwin --no-such-flag",
        "echo beamtwin --no-such-flag",
        "beamtwin modes --json > beamtwin--bad.json 2>&1",
        "beamtwin simulate --help",
        "beamtwin serve --live &",
    ] {
        assert_eq!(
            example_problems("t.md", &block(fine)),
            Vec::<String>::new(),
            "`{fine}`"
        );
    }
    // A toml or indented fence in a list is a code block like any other.
    let listed = "- item\n\n  ```sh\n  beamtwin keygen --outptu rig.key\n  ```\n";
    assert_eq!(example_problems("t.md", listed).len(), 1);
    // Unbalanced quotes are a problem, not a silent skip.
    assert_eq!(
        example_problems("t.md", &block("beamtwin modes --beam 'x.toml")).len(),
        1
    );
}

#[test]
fn every_example_of_the_guide_is_really_parsed() {
    // Each example found in the guide, with one wrong flag added, must fail: the checker does
    // not skip what it collects.
    for file in guide_files() {
        for ex in examples(&read(&file)).0 {
            if ex
                .args
                .iter()
                .any(|a| a == "--help" || a == "-h" || a == "--version")
            {
                continue;
            }
            let mut bad = ex.args.clone();
            bad.push("--no-such-flag-26".into());
            assert!(
                parse_problem(&bad).is_some(),
                "{}:{}: `beamtwin {}` still parses with a wrong flag",
                file.display(),
                ex.line,
                bad.join(" ")
            );
        }
    }
}

#[test]
fn anchors_are_made_the_way_github_makes_them() {
    assert_eq!(
        slug("Live view and run console (`--live`, `--console`)"),
        "live-view-and-run-console---live---console"
    );
    assert_eq!(
        slug("What `modes` shows for the default rig (N = 20, h = 1 ms)"),
        "what-modes-shows-for-the-default-rig-n--20-h--1-ms"
    );
    assert_eq!(
        slug("Sweeps: the linear twin, robustness maps, Slurm"),
        "sweeps-the-linear-twin-robustness-maps-slurm"
    );
    assert_eq!(slug("Δt and ζ_1"), "δt-and-ζ_1");
    let a = anchors("# Top\n\n## Notes\n\ntext\n\n## Notes\n\n### *Emphasis* and `code`\n");
    for want in ["top", "notes", "notes-1", "emphasis-and-code"] {
        assert!(a.contains(want), "{want} in {a:?}");
    }
}

#[test]
fn a_broken_link_or_anchor_fails_the_check() {
    let dir = std::env::temp_dir().join(format!("beamtwin-docs-check-{}", std::process::id()));
    std::fs::create_dir_all(dir.join("sub")).unwrap();
    std::fs::write(dir.join("b.md"), "# B\n\n## Real heading\n").unwrap();
    std::fs::write(dir.join("sub/c.rs"), "fn main() {}\n").unwrap();
    let a = "# A\n\n## Own\n\n\
        [ok](b.md) [ok](b.md#real-heading) [ok](#own) [ok](sub/) [ok](sub/c.rs#L1-L2) \
        [ok](https://example.invalid/x.md) [ok](/b.md) ![ok](b.md)\n\n\
        [bad](b.md#unreal) [bad](missing.md) [bad](#nowhere) [bad](sub/c.rs#main) [bad](../../../etc/hostname)\n";
    std::fs::write(dir.join("a.md"), a).unwrap();
    let problems = link_problems(&dir, &dir.join("a.md"), a);
    let _ = std::fs::remove_dir_all(&dir);
    assert_eq!(problems.len(), 5, "{problems:#?}");
    for (p, want) in
        problems
            .iter()
            .zip(["#unreal", "missing.md", "#nowhere", "#main", "etc/hostname"])
    {
        assert!(
            p.contains(want) && p.contains("a.md:7:"),
            "{p} should name {want} on line 7"
        );
    }
}
