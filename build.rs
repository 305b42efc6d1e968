//! Records the git commit shoal is built from (when built from a checkout) for the provenance
//! block of `summary.json` (`SHOAL_GIT_COMMIT`, empty when there is no git or no checkout).

use std::process::Command;

fn git(args: &[&str]) -> Option<String> {
    let out = Command::new("git").args(args).output().ok()?;
    out.status
        .success()
        .then(|| String::from_utf8_lossy(&out.stdout).trim().to_string())
}

fn main() {
    let commit = git(&["rev-parse", "HEAD"]).unwrap_or_default();
    let dirty = !commit.is_empty()
        && git(&["status", "--porcelain", "--untracked-files=no"]).is_some_and(|s| !s.is_empty());
    let value = if dirty {
        format!("{commit}-dirty")
    } else {
        commit
    };
    println!("cargo:rustc-env=SHOAL_GIT_COMMIT={value}");
    // A new commit or a checkout changes HEAD or the index; an edit changes what is built.
    for path in [
        ".git/HEAD",
        ".git/index",
        "src",
        "shaders",
        "assets",
        "Cargo.toml",
    ] {
        if std::path::Path::new(path).exists() {
            println!("cargo:rerun-if-changed={path}");
        }
    }
    if let Some(head) = std::fs::read_to_string(".git/HEAD").ok().and_then(|h| {
        h.strip_prefix("ref: ")
            .map(|r| format!(".git/{}", r.trim()))
    }) {
        println!("cargo:rerun-if-changed={head}");
    }
}
