//! Unnamed network namespaces held by file descriptors.
//!
//! A network namespace is a per-thread attribute in Linux: [`NetNs::new`] lets a short-lived
//! thread call `unshare(CLONE_NEWNET)`, open `/proc/thread-self/ns/net` and exit; the descriptor
//! keeps the namespace alive (no `ip netns add`, no bind mount under `/run/netns`, so nothing can
//! outlive the processes that use it). [`NetNs::in_thread`] runs a closure on a thread that has
//! entered the namespace (sockets and TAP devices made there belong to it);
//! [`NetNs::command`] gives a `Command` whose child enters the namespace between fork and exec.

use std::os::fd::{AsRawFd, FromRawFd, OwnedFd};
use std::os::unix::process::CommandExt;
use std::process::Command;
use std::sync::Arc;

use crate::{Result, WireError};

/// A network namespace (cheap to clone: the descriptor is shared).
#[derive(Clone, Debug)]
pub struct NetNs {
    fd: Arc<OwnedFd>,
}

impl NetNs {
    /// A new, empty network namespace (only a down `lo`), with `lo` brought up.
    pub fn new() -> Result<Self> {
        let fd = std::thread::spawn(|| -> Result<OwnedFd> {
            // SAFETY: unshare(2) affects only this thread, which exits right after.
            if unsafe { libc::unshare(libc::CLONE_NEWNET) } != 0 {
                return Err(WireError::os("unshare(CLONE_NEWNET) (needs root inside the private namespace)"));
            }
            let raw = unsafe { libc::open(c"/proc/thread-self/ns/net".as_ptr(), libc::O_RDONLY | libc::O_CLOEXEC) };
            if raw < 0 {
                return Err(WireError::os("open /proc/thread-self/ns/net"));
            }
            // SAFETY: a fresh descriptor we own.
            Ok(unsafe { OwnedFd::from_raw_fd(raw) })
        })
        .join()
        .map_err(|_| WireError::Setup("namespace thread panicked".into()))??;
        let ns = NetNs { fd: Arc::new(fd) };
        ns.ip(&["link", "set", "lo", "up"])?;
        Ok(ns)
    }

    /// The namespace's descriptor (shared).
    pub fn fd(&self) -> Arc<OwnedFd> {
        self.fd.clone()
    }

    /// Run `f` on a new thread that has entered this namespace; its result.
    pub fn in_thread<R: Send + 'static>(&self, f: impl FnOnce() -> R + Send + 'static) -> Result<R> {
        let fd = self.fd.clone();
        std::thread::spawn(move || -> Result<R> {
            enter(fd.as_raw_fd()).map_err(|source| WireError::Os { what: "setns".into(), source })?;
            Ok(f())
        })
        .join()
        .map_err(|_| WireError::Setup("namespace thread panicked".into()))?
    }

    /// Enter this namespace on the calling thread (for a thread that lives inside it).
    pub fn enter_current_thread(&self) -> Result<()> {
        enter(self.fd.as_raw_fd()).map_err(|source| WireError::Os { what: "setns".into(), source })
    }

    /// `program` to be run inside this namespace.
    pub fn command(&self, program: impl AsRef<std::ffi::OsStr>) -> Command {
        let mut cmd = Command::new(program);
        in_netns(&mut cmd, self.fd.clone());
        cmd
    }

    /// `ip ARGS` inside the namespace; an error with its stderr when it fails.
    pub fn ip(&self, args: &[&str]) -> Result<()> {
        self.run("ip", args)
    }

    /// `program ARGS` inside the namespace; an error with its stderr when it fails.
    pub fn run(&self, program: &str, args: &[&str]) -> Result<()> {
        let out = self
            .command(program)
            .args(args)
            .output()
            .map_err(|source| WireError::Os { what: format!("{program} {}", args.join(" ")), source })?;
        if out.status.success() {
            Ok(())
        } else {
            Err(WireError::Setup(format!(
                "`{program} {}` failed: {}",
                args.join(" "),
                String::from_utf8_lossy(&out.stderr).trim()
            )))
        }
    }
}

/// Make `cmd`'s child enter the namespace `fd` before exec (the fd is inherited across fork).
pub fn in_netns(cmd: &mut Command, fd: Arc<OwnedFd>) {
    let raw = fd.as_raw_fd();
    // SAFETY: only setns(2), async-signal-safe, runs between fork and exec. `fd` stays open in the
    // parent while the Command exists (the Arc is moved into the closure).
    unsafe {
        cmd.pre_exec(move || {
            let _keep = &fd;
            enter(raw)
        });
    }
}

fn enter(raw: i32) -> std::io::Result<()> {
    // SAFETY: setns(2) on a namespace descriptor.
    if unsafe { libc::setns(raw, libc::CLONE_NEWNET) } != 0 {
        return Err(std::io::Error::last_os_error());
    }
    Ok(())
}

/// Whether the kernel has the `netem` qdisc: tried on `lo` of a throwaway namespace.
pub fn netem_available() -> bool {
    match NetNs::new() {
        Ok(ns) => ns.run("tc", &["qdisc", "add", "dev", "lo", "root", "netem", "delay", "1ms"]).is_ok(),
        Err(_) => false,
    }
}
