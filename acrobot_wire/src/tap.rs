//! A TAP device (`/dev/net/tun`, `TUNSETIFF` with `IFF_TAP | IFF_NO_PI`): every read is one
//! Ethernet frame sent by the kernel out of the interface, every write one frame received by it.
//! The interface is created in the network namespace of the calling thread.

use std::os::fd::{AsRawFd, FromRawFd, OwnedFd, RawFd};

use crate::{Result, WireError};

const TUNSETIFF: libc::c_ulong = 0x4004_54ca;
const IFF_TAP: libc::c_short = 0x0002;
const IFF_NO_PI: libc::c_short = 0x1000;

#[repr(C)]
struct IfReq {
    name: [libc::c_char; libc::IFNAMSIZ],
    flags: libc::c_short,
    _pad: [u8; 22],
}

/// An open TAP device.
#[derive(Debug)]
pub struct Tap {
    fd: OwnedFd,
    pub name: String,
}

impl Tap {
    /// Create TAP interface `name` in the calling thread's network namespace (needs CAP_NET_ADMIN).
    pub fn create(name: &str) -> Result<Self> {
        if name.is_empty() || name.len() >= libc::IFNAMSIZ || !name.bytes().all(|b| b.is_ascii_alphanumeric()) {
            return Err(WireError::BadField {
                field: "tap name".into(),
                reason: format!("`{name}`: 1..15 ASCII letters/digits"),
            });
        }
        // SAFETY: open(2) with a NUL-terminated path; the result is checked.
        let raw = unsafe { libc::open(c"/dev/net/tun".as_ptr(), libc::O_RDWR | libc::O_CLOEXEC | libc::O_NONBLOCK) };
        if raw < 0 {
            return Err(WireError::os("open /dev/net/tun"));
        }
        // SAFETY: `raw` is a fresh descriptor we own.
        let fd = unsafe { OwnedFd::from_raw_fd(raw) };
        let mut req = IfReq { name: [0; libc::IFNAMSIZ], flags: IFF_TAP | IFF_NO_PI, _pad: [0; 22] };
        for (d, s) in req.name.iter_mut().zip(name.bytes()) {
            *d = s as libc::c_char;
        }
        // SAFETY: TUNSETIFF takes a pointer to a `struct ifreq` (name + flags), which IfReq lays out.
        if unsafe { libc::ioctl(fd.as_raw_fd(), TUNSETIFF as _, &mut req as *mut IfReq) } < 0 {
            return Err(WireError::os(format!("TUNSETIFF {name}")));
        }
        Ok(Tap { fd, name: name.into() })
    }

    pub fn raw(&self) -> RawFd {
        self.fd.as_raw_fd()
    }
}

/// Wait up to `timeout_ms` for `fd` to be readable.
pub fn poll_readable(fd: RawFd, timeout_ms: i32) -> bool {
    let mut p = libc::pollfd { fd, events: libc::POLLIN, revents: 0 };
    // SAFETY: one valid pollfd.
    let n = unsafe { libc::poll(&mut p, 1, timeout_ms) };
    n > 0 && (p.revents & libc::POLLIN) != 0
}

/// One frame from `fd` into `buf` (None: nothing to read now).
pub fn read_frame(fd: RawFd, buf: &mut [u8]) -> Option<usize> {
    // SAFETY: `buf` is valid for `buf.len()` bytes.
    let n = unsafe { libc::read(fd, buf.as_mut_ptr().cast(), buf.len()) };
    (n > 0).then_some(n as usize)
}

/// Write one frame; false when the kernel refused it.
pub fn write_frame(fd: RawFd, frame: &[u8]) -> bool {
    // SAFETY: `frame` is valid for its length.
    let n = unsafe { libc::write(fd, frame.as_ptr().cast(), frame.len()) };
    n == frame.len() as isize
}
