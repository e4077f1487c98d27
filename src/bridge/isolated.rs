//! A native call that may crash, run in a forked child so that a crash costs the call and not
//! the process.
//!
//! CGAL 5.5's `PMP::experimental::remove_almost_degenerate_faces` can reach a border halfedge's
//! null face on some meshes and read past its arrays (a segfault in `is_needle_triangle_face`,
//! seen once in CI on the lund-mini reconstruct test); the assertions that would catch it are
//! compiled out with the rest of CGAL's (`NDEBUG`, for speed). The child shares the parent's
//! memory copy-on-write, runs only the computation, writes its result to a pipe and leaves by
//! `_exit`; glibc's `fork` keeps `malloc` usable in it, and no other thread exists there.

/// Runs `f` in a child process and returns what it wrote, or why it gave nothing: a signal
/// (a crash), a panic, or a failed `fork`, `pipe` or `waitpid`.
#[cfg(unix)]
pub fn in_child(f: impl FnOnce() -> Vec<u8>) -> Result<Vec<u8>, String> {
    use std::io::{Read, Write};
    use std::os::fd::FromRawFd;

    let os_error = |what: &str| format!("{what}: {}", std::io::Error::last_os_error());
    let mut fds = [0; 2];
    // Close-on-exec, as std's own descriptors: a process another thread spawns meanwhile must
    // not hold the write end open, or the read below would wait for that process to end.
    // SAFETY: `fds` has room for the two descriptors `pipe2` writes.
    if unsafe { libc::pipe2(fds.as_mut_ptr(), libc::O_CLOEXEC) } != 0 {
        return Err(os_error("pipe"));
    }
    // SAFETY: each descriptor is fresh from `pipe` and owned by exactly one `File` below.
    let (mut reader, writer) = unsafe {
        (
            std::fs::File::from_raw_fd(fds[0]),
            std::fs::File::from_raw_fd(fds[1]),
        )
    };
    // SAFETY: the child runs only `f` and the write, then `_exit`s without unwinding into the
    // parent's frames or running its destructors and exit handlers.
    let pid = unsafe { libc::fork() };
    if pid < 0 {
        return Err(os_error("fork"));
    }
    if pid == 0 {
        drop(reader);
        let mut writer = writer;
        let code = match std::panic::catch_unwind(std::panic::AssertUnwindSafe(f)) {
            Ok(bytes) => i32::from(writer.write_all(&bytes).is_err()),
            Err(_) => 2,
        };
        // SAFETY: ends the child at once, as the comment on `fork` says.
        unsafe { libc::_exit(code) };
    }
    drop(writer);
    let mut bytes = Vec::new();
    let read = reader.read_to_end(&mut bytes);
    let mut status = 0;
    loop {
        // SAFETY: `pid` is this process's own child, `status` a valid out-pointer.
        if unsafe { libc::waitpid(pid, &mut status, 0) } == pid {
            break;
        }
        if std::io::Error::last_os_error().kind() != std::io::ErrorKind::Interrupted {
            return Err(os_error("waitpid"));
        }
    }
    if libc::WIFSIGNALED(status) {
        return Err(format!("crashed (signal {})", libc::WTERMSIG(status)));
    }
    match libc::WEXITSTATUS(status) {
        0 => read
            .map(|_| bytes)
            .map_err(|e| format!("reading its result: {e}")),
        1 => Err("could not write its result".into()),
        _ => Err("panicked".into()),
    }
}

/// Without `fork`, in this process.
#[cfg(not(unix))]
pub fn in_child(f: impl FnOnce() -> Vec<u8>) -> Result<Vec<u8>, String> {
    Ok(f())
}

/// Little-endian `u32`s, each list led by its length: how results cross the pipe.
pub fn put_u32s(out: &mut Vec<u8>, values: &[u32]) {
    out.extend_from_slice(&(values.len() as u32).to_le_bytes());
    for v in values {
        out.extend_from_slice(&v.to_le_bytes());
    }
}

/// Reads a list [`put_u32s`] wrote at `*at`, moving `*at` past it; `None` if the bytes end early.
pub fn take_u32s(bytes: &[u8], at: &mut usize) -> Option<Vec<u32>> {
    let word = |at: &mut usize| {
        let word = bytes.get(*at..*at + 4)?;
        *at += 4;
        Some(u32::from_le_bytes(word.try_into().ok()?))
    };
    let len = word(at)? as usize;
    if bytes.len().saturating_sub(*at) < 4 * len {
        return None;
    }
    (0..len).map(|_| word(at)).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_childs_result_comes_back() {
        let mut bytes = Vec::new();
        put_u32s(&mut bytes, &[7, 0, u32::MAX]);
        let back = in_child(|| bytes.clone()).unwrap();
        let mut at = 0;
        assert_eq!(take_u32s(&back, &mut at), Some(vec![7, 0, u32::MAX]));
        assert_eq!(at, back.len());
        assert_eq!(take_u32s(&back[..8], &mut 0), None, "cut short");
    }

    #[cfg(unix)]
    #[test]
    fn a_crash_or_a_panic_in_the_child_is_an_error_here() {
        // (std's SIGSEGV handler lets a raised SIGSEGV return; C++'s std::terminate aborts.)
        let crash = in_child(|| std::process::abort());
        assert_eq!(
            crash.unwrap_err(),
            format!("crashed (signal {})", libc::SIGABRT)
        );
        let panic = in_child(|| panic!("in the child"));
        assert_eq!(panic.unwrap_err(), "panicked");
        // The parent goes on.
        assert_eq!(in_child(|| vec![1, 2, 3]).unwrap(), [1, 2, 3]);
    }
}
