//! Helpers for the integration tests: locating the workspace and running the
//! Python reference peers in `peers/` with the venv made by `scripts/setup-peers`.

pub mod peer {
    use std::path::PathBuf;
    use std::process::Command;

    /// The workspace root (parent of this crate).
    pub fn workspace_root() -> PathBuf {
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).parent().expect("tests crate sits in the workspace").to_path_buf()
    }

    /// The shipped T = 5 s, N = 100 swing-up (`trajectories/swingup_T5_N100.json`); if it is
    /// missing, a reference made by the CasADi peer (`mpc_casadi.py make-reference 5 100`), cached in `target/`.
    pub fn swingup_reference_file() -> PathBuf {
        let committed = workspace_root().join("trajectories/swingup_T5_N100.json");
        if committed.exists() {
            return committed;
        }
        let cached = workspace_root().join("target/mpc_peer_reference_T5_N100.json");
        if !cached.exists() {
            let v = run_peer("mpc_casadi.py", &["make-reference".into(), "5".into(), "100".into()], None);
            std::fs::write(&cached, serde_json::to_string(&v).expect("JSON value serializes"))
                .expect("write cached reference");
        }
        cached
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
        run_peer_with_env(script, args, stdin, &[])
    }

    /// [`run_peer`] with extra environment variables for the peer process.
    pub fn run_peer_with_env(
        script: &str,
        args: &[String],
        stdin: Option<&str>,
        env: &[(&str, &str)],
    ) -> serde_json::Value {
        let py = python();
        assert!(
            py.exists(),
            "reference peer venv not found at {} — run scripts/setup-peers (scripts/test does it)",
            py.display()
        );
        let path = workspace_root().join("peers").join(script);
        let mut cmd = Command::new(&py);
        cmd.arg(&path).args(args).envs(env.iter().copied());
        cmd.stdin(std::process::Stdio::piped())
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped());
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
        serde_json::from_slice(&out.stdout).unwrap_or_else(|e| {
            panic!("peer {} printed no JSON ({e}):\n{}", path.display(), String::from_utf8_lossy(&out.stdout))
        })
    }
}

/// Helpers shared by the criterion benchmarks that time a Python peer in the same run.
pub mod bench {
    use serde_json::Value;

    /// CPU time of this thread [s] (excludes time the scheduler gave to other processes).
    pub fn thread_cpu_s() -> f64 {
        let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
        // SAFETY: clock_gettime writes into the timespec we own.
        unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
        ts.tv_sec as f64 + ts.tv_nsec as f64 * 1e-9
    }

    /// The p-quantile of sorted samples by nearest rank (⌈p·n⌉-th smallest).
    pub fn pct(sorted: &[f64], p: f64) -> f64 {
        sorted[((p * sorted.len() as f64).ceil() as usize).clamp(1, sorted.len()) - 1]
    }

    /// One BLAS/OpenMP thread for the peer: our solvers are single-threaded, and on a
    /// shared machine threaded BLAS on 4×4 matrices only adds contention.
    pub const SINGLE_THREAD_BLAS: [(&str, &str); 3] =
        [("OPENBLAS_NUM_THREADS", "1"), ("OMP_NUM_THREADS", "1"), ("MKL_NUM_THREADS", "1")];

    /// Run `peers/<script> args...` with `input` as JSON on stdin and single-threaded BLAS.
    pub fn run_peer_json(script: &str, args: &[&str], input: &Value) -> Value {
        let args: Vec<String> = args.iter().map(|a| a.to_string()).collect();
        crate::peer::run_peer_with_env(script, &args, Some(&input.to_string()), &SINGLE_THREAD_BLAS)
    }

    /// Criterion's median estimate [s] for a benchmark id (its report directory name).
    pub fn criterion_median_s(dir_name: &str) -> Option<f64> {
        let path = crate::peer::workspace_root().join("target/criterion").join(dir_name).join("new/estimates.json");
        let v: Value = serde_json::from_str(&std::fs::read_to_string(path).ok()?).ok()?;
        v["median"]["point_estimate"].as_f64().map(|ns| ns * 1e-9)
    }
}
