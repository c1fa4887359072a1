//! Helpers for the integration tests: locating the workspace and running the
//! Python reference peers in `peers/` with the venv made by `scripts/setup-peers`.

pub mod peer {
    use std::path::PathBuf;
    use std::process::Command;

    /// The workspace root (parent of this crate).
    pub fn workspace_root() -> PathBuf {
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).parent().expect("tests crate sits in the workspace").to_path_buf()
    }

    /// The Python interpreter of the peer venv (`ACROBOT_PEER_PYTHON` overrides).
    pub fn python() -> PathBuf {
        if let Ok(p) = std::env::var("ACROBOT_PEER_PYTHON") {
            return PathBuf::from(p);
        }
        workspace_root().join(".venv-peers/bin/python")
    }

    /// Run `peers/<script>` with `args`, feeding `stdin` (if any), and parse its
    /// stdout as one JSON value. Panics (fails the test) with a clear message when
    /// the venv is missing or the script fails.
    pub fn run_peer(script: &str, args: &[String], stdin: Option<&str>) -> serde_json::Value {
        let py = python();
        assert!(
            py.exists(),
            "reference peer venv not found at {} — run scripts/setup-peers (scripts/test does it)",
            py.display()
        );
        let path = workspace_root().join("peers").join(script);
        let mut cmd = Command::new(&py);
        cmd.arg(&path).args(args);
        cmd.stdin(std::process::Stdio::piped()).stdout(std::process::Stdio::piped()).stderr(std::process::Stdio::piped());
        let mut child = cmd.spawn().unwrap_or_else(|e| panic!("cannot start {}: {e}", py.display()));
        if let Some(input) = stdin {
            use std::io::Write;
            child.stdin.take().expect("stdin piped").write_all(input.as_bytes()).expect("write peer stdin");
        } else {
            drop(child.stdin.take());
        }
        let out = child.wait_with_output().expect("peer runs");
        assert!(
            out.status.success(),
            "peer {} failed ({}):\n{}",
            path.display(),
            out.status,
            String::from_utf8_lossy(&out.stderr)
        );
        serde_json::from_slice(&out.stdout)
            .unwrap_or_else(|e| panic!("peer {} printed no JSON ({e}):\n{}", path.display(), String::from_utf8_lossy(&out.stdout)))
    }
}
