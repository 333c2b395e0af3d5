//! No import circles (#26): within each crate of the workspace, no two modules import each other,
//! directly or round a loop. Imports go down. Cargo already refuses circles between crates; this
//! test reads every module of every crate with `syn` and builds the graph cargo does not check.
//!
//! A module's imports are the paths it names outside its `#[cfg(test)]` items — in `use`
//! declarations and in code — resolved to the deepest module they reach (`crate::`, `super::`,
//! `self::` and a child module's bare name). A path that reaches an ancestor module is followed
//! through that ancestor's `pub use` to the module that defines the item (a `lib.rs` or `mod.rs`
//! that only declares and re-exports is no one's dependency). A module's own `pub use` of its
//! descendants is a re-export, not an import.
#![allow(clippy::unwrap_used)]

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use syn::visit::Visit;

/// A module of one crate: its path from the crate root (`[]` is the root).
type Module = Vec<String>;

/// What one file says: the paths it imports (with `pub use` apart) and its `pub use` map.
#[derive(Default)]
struct FileRefs {
    /// Paths named in code and private `use` (each as written, segments).
    imports: Vec<Vec<String>>,
    /// `pub use` paths: the item's name → its path as written.
    reexports: BTreeMap<String, Vec<String>>,
    /// Glob re-exports (`pub use x::*`).
    globs: Vec<Vec<String>>,
}

fn cfg_test(attrs: &[syn::Attribute]) -> bool {
    attrs.iter().any(|a| {
        a.path().is_ident("cfg")
            && a.meta
                .require_list()
                .map(|l| l.tokens.to_string().split_whitespace().any(|t| t == "test"))
                .unwrap_or(false)
    })
}

/// Expand a use tree into (path, name it is known by, glob).
fn expand(tree: &syn::UseTree, prefix: &[String], out: &mut Vec<(Vec<String>, String, bool)>) {
    match tree {
        syn::UseTree::Path(p) => {
            let mut v = prefix.to_vec();
            v.push(p.ident.to_string());
            expand(&p.tree, &v, out);
        }
        syn::UseTree::Name(n) => {
            let name = n.ident.to_string();
            if name == "self" {
                out.push((
                    prefix.to_vec(),
                    prefix.last().cloned().unwrap_or_default(),
                    false,
                ));
            } else {
                let mut v = prefix.to_vec();
                v.push(name.clone());
                out.push((v, name, false));
            }
        }
        syn::UseTree::Rename(r) => {
            let mut v = prefix.to_vec();
            if r.ident != "self" {
                v.push(r.ident.to_string());
            }
            out.push((v, r.rename.to_string(), false));
        }
        syn::UseTree::Glob(_) => out.push((prefix.to_vec(), "*".into(), true)),
        syn::UseTree::Group(g) => {
            for t in &g.items {
                expand(t, prefix, out);
            }
        }
    }
}

struct Collector<'a> {
    refs: &'a mut FileRefs,
}

impl<'ast> Visit<'ast> for Collector<'_> {
    fn visit_item(&mut self, i: &'ast syn::Item) {
        let attrs = match i {
            syn::Item::Mod(m) => &m.attrs,
            syn::Item::Fn(f) => &f.attrs,
            syn::Item::Impl(m) => &m.attrs,
            syn::Item::Use(u) => &u.attrs,
            syn::Item::Struct(s) => &s.attrs,
            syn::Item::Enum(e) => &e.attrs,
            syn::Item::Const(c) => &c.attrs,
            syn::Item::Static(s) => &s.attrs,
            syn::Item::Trait(t) => &t.attrs,
            _ => return syn::visit::visit_item(self, i),
        };
        if cfg_test(attrs) {
            return;
        }
        syn::visit::visit_item(self, i);
    }

    fn visit_item_use(&mut self, u: &'ast syn::ItemUse) {
        let mut out = Vec::new();
        expand(&u.tree, &[], &mut out);
        let public = !matches!(u.vis, syn::Visibility::Inherited);
        for (path, name, glob) in out {
            if public && glob {
                self.refs.globs.push(path);
            } else if public {
                self.refs.reexports.insert(name, path);
            } else {
                self.refs.imports.push(path);
            }
        }
    }

    fn visit_visibility(&mut self, _: &'ast syn::Visibility) {
        // `pub(crate)`, `pub(in crate::x)`: who may see an item, not an import.
    }

    fn visit_path(&mut self, p: &'ast syn::Path) {
        self.refs
            .imports
            .push(p.segments.iter().map(|s| s.ident.to_string()).collect());
        syn::visit::visit_path(self, p);
    }
}

/// The module a file is, from its path under the crate's source folder.
fn module_of(src: &Path, file: &Path) -> Module {
    let rel = file.strip_prefix(src).unwrap().with_extension("");
    let mut m: Module = rel
        .components()
        .map(|c| c.as_os_str().to_string_lossy().into_owned())
        .collect();
    if matches!(m.last().map(String::as_str), Some("lib" | "main" | "mod")) {
        m.pop();
    }
    m
}

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            rust_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

/// One crate's modules and what each imports: module → (imported module → a path that did it).
type Graph = BTreeMap<Module, BTreeMap<Module, String>>;

/// The import graph of the crate whose root file is `root` (`src/lib.rs` or `src/main.rs`);
/// files of the other root in the same folder are another crate and left out.
fn graph(src: &Path, root: &str) -> Graph {
    let mut files = Vec::new();
    rust_files(src, &mut files);
    let other = if root == "lib.rs" {
        "main.rs"
    } else {
        "lib.rs"
    };
    files.retain(|f| f.strip_prefix(src).unwrap() != Path::new(other));
    let mut refs: BTreeMap<Module, FileRefs> = BTreeMap::new();
    for f in &files {
        let text = std::fs::read_to_string(f).unwrap();
        let ast = syn::parse_file(&text).unwrap_or_else(|e| panic!("{}: {e}", f.display()));
        let mut r = FileRefs::default();
        Collector { refs: &mut r }.visit_file(&ast);
        refs.insert(module_of(src, f), r);
    }
    let modules: BTreeSet<Module> = refs.keys().cloned().collect();
    // The deepest module `full` reaches, and how many segments that took.
    let deepest = |full: &[String]| -> (Module, usize) {
        (0..=full.len())
            .rev()
            .find(|&k| modules.contains(&full[..k]))
            .map(|k| (full[..k].to_vec(), k))
            .unwrap()
    };
    // `path` as written in `m`, made absolute from the crate root (None: another crate, std).
    let absolute = |m: &Module, path: &[String]| -> Option<Vec<String>> {
        let first = path.first()?;
        let mut base: Vec<String> = match first.as_str() {
            "crate" => Vec::new(),
            "self" | "super" => m.clone(),
            child if modules.contains(&[m.as_slice(), &[child.to_string()]].concat()) => m.clone(),
            _ => return None,
        };
        let mut rest = path;
        if first == "crate" || first == "self" {
            rest = &path[1..];
        }
        while rest.first().is_some_and(|s| s == "super") {
            base.pop();
            rest = &rest[1..];
        }
        Some([base, rest.to_vec()].concat())
    };
    let mut g = Graph::new();
    for (m, r) in &refs {
        let edges = g.entry(m.clone()).or_default();
        for path in &r.imports {
            let Some(full) = absolute(m, path) else {
                continue;
            };
            if full.is_empty() {
                continue; // `crate` itself names no item
            }
            let (mut t, k) = deepest(&full);
            // An ancestor reached: follow its re-export of the item to where it is defined.
            for _ in 0..8 {
                if !(m.starts_with(&t) && k < full.len() && t != *m) {
                    break;
                }
                let ancestor = &refs[&t];
                let item = &full[t.len()..];
                let Some(via) = ancestor.reexports.get(&item[0]) else {
                    break;
                };
                let Some(target) = absolute(&t, via) else {
                    break;
                };
                let (next, _) = deepest(&target);
                if next == t {
                    break;
                }
                t = next;
            }
            if t != *m {
                edges.entry(t).or_insert_with(|| path.join("::"));
            }
        }
    }
    g
}

/// The import circles of `g`: each strongly connected set of two or more modules.
fn circles(g: &Graph) -> Vec<Vec<Module>> {
    // Tarjan's algorithm, iterative enough for a crate's few hundred modules (recursion is fine).
    struct T<'a> {
        g: &'a Graph,
        index: BTreeMap<Module, usize>,
        low: BTreeMap<Module, usize>,
        stack: Vec<Module>,
        on: BTreeSet<Module>,
        next: usize,
        out: Vec<Vec<Module>>,
    }
    fn visit(t: &mut T<'_>, v: &Module) {
        t.index.insert(v.clone(), t.next);
        t.low.insert(v.clone(), t.next);
        t.next += 1;
        t.stack.push(v.clone());
        t.on.insert(v.clone());
        let ws: Vec<Module> =
            t.g.get(v)
                .map(|e| e.keys().cloned().collect())
                .unwrap_or_default();
        for w in ws {
            if !t.index.contains_key(&w) {
                visit(t, &w);
                let l = t.low[v].min(t.low[&w]);
                t.low.insert(v.clone(), l);
            } else if t.on.contains(&w) {
                let l = t.low[v].min(t.index[&w]);
                t.low.insert(v.clone(), l);
            }
        }
        if t.low[v] == t.index[v] {
            let mut comp = Vec::new();
            loop {
                let w = t.stack.pop().unwrap();
                t.on.remove(&w);
                let done = w == *v;
                comp.push(w);
                if done {
                    break;
                }
            }
            if comp.len() > 1 {
                t.out.push(comp);
            }
        }
    }
    let mut t = T {
        g,
        index: BTreeMap::new(),
        low: BTreeMap::new(),
        stack: Vec::new(),
        on: BTreeSet::new(),
        next: 0,
        out: Vec::new(),
    };
    for v in g.keys() {
        if !t.index.contains_key(v) {
            visit(&mut t, v);
        }
    }
    t.out
}

fn name(m: &Module) -> String {
    if m.is_empty() {
        "(root)".into()
    } else {
        m.join("::")
    }
}

/// Every circle of `g`, in words: each module of it and what it imports from the others.
fn describe(krate: &str, g: &Graph) -> Vec<String> {
    circles(g)
        .iter()
        .map(|c| {
            let mut s = format!("{krate}: a circle of {} modules:", c.len());
            for m in c {
                for (t, via) in &g[m] {
                    if c.contains(t) {
                        s += &format!("\n    {} -> {} (`{via}`)", name(m), name(t));
                    }
                }
            }
            s
        })
        .collect()
}

/// The workspace's crates: (name, source folder, root file), from each member's folder.
fn crates() -> Vec<(String, PathBuf, &'static str)> {
    let ws = Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap()
        .to_path_buf();
    let manifest = std::fs::read_to_string(ws.join("Cargo.toml")).unwrap();
    let line = manifest
        .lines()
        .find(|l| l.trim_start().starts_with("members"))
        .expect("the workspace's members");
    let members: Vec<String> = line
        .split('"')
        .skip(1)
        .step_by(2)
        .map(str::to_string)
        .collect();
    assert!(members.len() >= 5, "members: {members:?}");
    let mut out = Vec::new();
    for m in members {
        let src = ws.join(&m).join("src");
        for root in ["lib.rs", "main.rs"] {
            if src.join(root).exists() {
                out.push((format!("{m} ({root})"), src.clone(), root));
            }
        }
    }
    out
}

#[test]
fn no_two_modules_of_any_crate_import_each_other_directly_or_round_a_loop() {
    let mut found = Vec::new();
    let mut modules = 0;
    for (krate, src, root) in crates() {
        let g = graph(&src, root);
        modules += g.len();
        found.extend(describe(&krate, &g));
    }
    assert!(modules > 50, "only {modules} modules read");
    assert!(found.is_empty(), "{}", found.join("\n"));
}

#[test]
fn the_check_sees_a_circle_through_a_re_export_and_a_bare_child_name() {
    let d = std::env::temp_dir().join(format!("imports-check-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(d.join("a")).unwrap();
    let write = |p: &str, t: &str| std::fs::write(d.join(p), t).unwrap();
    // lib declares and re-exports only; a::x uses the root's re-export of y's item; y uses x.
    write("lib.rs", "pub mod a;\npub mod y;\npub use y::Thing;\n");
    write("a/mod.rs", "pub mod x;\n");
    write("a/x.rs", "pub struct X;\npub fn f(_: crate::Thing) {}\n");
    write(
        "y.rs",
        "pub struct Thing;\npub fn g() -> crate::a::x::X { crate::a::x::X }\n",
    );
    let g = graph(&d, "lib.rs");
    let found = describe("demo", &g);
    assert_eq!(found.len(), 1, "{found:?}");
    assert!(
        found[0].contains("a::x -> y (`crate::Thing`)") && found[0].contains("y -> a::x"),
        "{}",
        found[0]
    );
    // The same without y's use of x: no circle; a test module's use does not count.
    write(
        "y.rs",
        "pub struct Thing;\n#[cfg(test)]\nmod tests { fn g() -> crate::a::x::X { crate::a::x::X } }\n",
    );
    assert!(describe("demo", &graph(&d, "lib.rs")).is_empty());
    // A parent that uses its child in code (not only declares it) is a dependency: with the
    // child importing the parent's own item, a circle.
    write(
        "lib.rs",
        "pub mod a;\npub mod y;\npub struct Root;\npub fn h() { y::g(); }\n",
    );
    write("y.rs", "pub fn g() { let _ = crate::Root; }\n");
    let found = describe("demo", &graph(&d, "lib.rs"));
    assert!(
        found.len() == 1 && found[0].contains("(root) -> y (`y::g`)"),
        "{found:?}"
    );
    std::fs::remove_dir_all(&d).ok();
}
