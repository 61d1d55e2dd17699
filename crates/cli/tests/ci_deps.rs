//! What a clean machine gets from `.ci/run` and `scripts/setup.sh`, checked without touching this one:
//! `scripts/ci-deps.sh` with a fake `apt-get` (it asks for Chromium only where the browser is missing,
//! and never for npm or Node.js, whatever of them the machine has), and `scripts/fetch_npm_package.py`
//! against a file:// registry (it installs a tarball whose hash matches the lock, and refuses one that
//! does not without writing anything).

use std::path::{Path, PathBuf};
use std::process::Command;

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// A fresh folder under the system's temp dir, removed first if a previous run left it.
fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("mmgrasp-ci-deps-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn executable(path: &Path, body: &str) {
    std::fs::write(path, format!("#!/bin/sh\n{body}\n")).unwrap();
    Command::new("chmod").arg("+x").arg(path).status().unwrap();
}

/// Runs ci-deps.sh with `bin` as the whole PATH (so node and npm are there only when the case puts
/// them there); returns what apt-get was asked.
fn apt_calls(chromium: bool, node: bool, npm: bool) -> String {
    let dir = scratch(&format!("{chromium}-{node}-{npm}"));
    let bin = dir.join("bin");
    std::fs::create_dir_all(&bin).unwrap();
    let log = dir.join("apt.log");
    executable(
        &bin.join("apt-get"),
        &format!("echo \"$@\" >> {}", log.display()),
    );
    if node {
        executable(&bin.join("node"), "echo v20.20.2");
    }
    if npm {
        executable(&bin.join("npm"), "echo 11.19.1");
    }
    let browser = dir.join("chromium");
    if chromium {
        executable(&browser, "true");
    }
    let status = Command::new("/bin/bash")
        .arg(repo().join("scripts/ci-deps.sh"))
        .env("PATH", &bin)
        .env("MMGRASP_CHROMIUM", &browser)
        .env("MMGRASP_APT_GET", bin.join("apt-get"))
        .status()
        .unwrap();
    assert!(
        status.success(),
        "ci-deps.sh failed ({chromium}, {node}, {npm})"
    );
    let calls = std::fs::read_to_string(&log).unwrap_or_default();
    let _ = std::fs::remove_dir_all(&dir);
    calls
}

#[test]
fn ci_installs_only_a_missing_chromium_and_never_npm() {
    for chromium in [false, true] {
        for (node, npm) in [(false, false), (true, false), (true, true)] {
            let calls = apt_calls(chromium, node, npm);
            let case =
                format!("chromium {chromium}, node {node}, npm {npm}: apt-get got {calls:?}");
            assert!(!calls.contains("npm") && !calls.contains("node"), "{case}");
            if chromium {
                assert!(calls.is_empty(), "{case}");
            } else {
                assert_eq!(calls, "update -qq\ninstall -y -qq chromium\n", "{case}");
            }
        }
    }
}

/// A registry folder holding `pkg-1.0.0.tgz` (one file, `package/build/a.js`) and a web folder whose
/// lock pins it with `integrity`; returns (registry, web).
fn registry_and_lock(dir: &Path, integrity_of: impl Fn(&[u8]) -> String) -> (PathBuf, PathBuf) {
    let src = dir.join("src/package/build");
    std::fs::create_dir_all(&src).unwrap();
    std::fs::write(src.join("a.js"), "export const a = 1;\n").unwrap();
    let registry = dir.join("registry");
    std::fs::create_dir_all(registry.join("pkg/-")).unwrap();
    let tgz = registry.join("pkg/-/pkg-1.0.0.tgz");
    let status = Command::new("tar")
        .arg("-czf")
        .arg(&tgz)
        .arg("-C")
        .arg(dir.join("src"))
        .arg("package")
        .status()
        .unwrap();
    assert!(status.success());
    let web = dir.join("web");
    std::fs::create_dir_all(&web).unwrap();
    let integrity = integrity_of(&std::fs::read(&tgz).unwrap());
    let lock = format!(
        r#"{{"packages": {{"node_modules/pkg": {{"version": "1.0.0", "integrity": "{integrity}"}}}}}}"#
    );
    std::fs::write(web.join("package-lock.json"), lock).unwrap();
    (registry, web)
}

fn fetch(registry: &Path, web: &Path) -> std::process::Output {
    Command::new("python3")
        .arg(repo().join("scripts/fetch_npm_package.py"))
        .arg(web)
        .arg("pkg")
        .env(
            "npm_config_registry",
            format!("file://{}", registry.display()),
        )
        .output()
        .unwrap()
}

fn sha512_integrity(bytes: &[u8]) -> String {
    let dir = scratch("hash");
    let file = dir.join("blob");
    std::fs::write(&file, bytes).unwrap();
    let out = Command::new("python3")
        .arg("-c")
        .arg("import base64,hashlib,sys;print(base64.b64encode(hashlib.sha512(open(sys.argv[1],'rb').read()).digest()).decode())")
        .arg(&file)
        .output()
        .unwrap();
    let _ = std::fs::remove_dir_all(&dir);
    format!("sha512-{}", String::from_utf8(out.stdout).unwrap().trim())
}

#[test]
fn npm_packages_install_only_when_the_lock_hash_matches() {
    let dir = scratch("good");
    let (registry, web) = registry_and_lock(&dir, sha512_integrity);
    let out = fetch(&registry, &web);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let installed = web.join("node_modules/pkg/build/a.js");
    assert_eq!(
        std::fs::read_to_string(installed).unwrap(),
        "export const a = 1;\n"
    );
    let _ = std::fs::remove_dir_all(&dir);

    let dir = scratch("bad");
    let (registry, web) = registry_and_lock(&dir, |bytes| {
        let mut tampered = bytes.to_vec();
        tampered.push(0);
        sha512_integrity(&tampered)
    });
    let out = fetch(&registry, &web);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        stderr.contains("does not match the sha512 integrity"),
        "{stderr}"
    );
    assert!(!web.join("node_modules").exists(), "something was written");
    let _ = std::fs::remove_dir_all(&dir);
}
