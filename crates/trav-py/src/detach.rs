//! Running a kernel with the GIL released, and what a thread does when the
//! kernel ends while the interpreter is shutting down.
//!
//! A daemon thread can still be inside a kernel when the main thread
//! finalizes the interpreter (a ROS node's spin thread, a worker left
//! running at Ctrl-C). On Python < 3.14 re-taking the GIL then calls
//! `pthread_exit`, whose forced unwinding runs through this library's Rust
//! frames: undefined behaviour, and on CPython 3.11 a segmentation fault in
//! about one exit in thirty (measured with four daemon threads in kernels
//! at Ctrl-C). Python 3.14 hangs such threads instead; here a thread that
//! finishes a kernel once finalization has begun does the same, before it
//! asks for the GIL: it parks for good, and the process exits around it.
//! The thread that finalizes (the main thread) is never parked.

use pyo3::Python;

/// [`Python::detach`] for a kernel: `f` runs with the GIL released; if the
/// interpreter has begun finalizing when it returns, the calling thread,
/// unless it is the main thread, never comes back (see the module
/// documentation).
pub trait DetachKernel {
    /// Runs `f` without the GIL and returns its result.
    fn run_detached<T: Send, F: FnOnce() -> T + Send>(self, f: F) -> T;
}

impl DetachKernel for Python<'_> {
    fn run_detached<T: Send, F: FnOnce() -> T + Send>(self, f: F) -> T {
        self.detach(|| {
            let out = f();
            if finalizing() && !on_main_thread() {
                loop {
                    std::thread::park();
                }
            }
            out
        })
    }
}

/// Whether the interpreter has begun finalizing: `Py_IsFinalizing` (3.13+)
/// or `_Py_IsFinalizing` (3.9–3.12), looked up once in the process (they
/// are outside the stable ABI this module is built for); false where
/// neither is found, which keeps Python's own behaviour.
#[cfg(unix)]
fn finalizing() -> bool {
    use std::sync::OnceLock;
    type IsFinalizing = unsafe extern "C" fn() -> std::os::raw::c_int;
    static FUNCTION: OnceLock<Option<IsFinalizing>> = OnceLock::new();
    let f = FUNCTION.get_or_init(|| {
        [c"Py_IsFinalizing", c"_Py_IsFinalizing"].into_iter().find_map(|name| {
            // SAFETY: dlsym with RTLD_DEFAULT and a NUL-terminated name only
            // looks the symbol up.
            let p = unsafe { libc::dlsym(libc::RTLD_DEFAULT, name.as_ptr()) };
            // SAFETY: both functions are `int f(void)` in every CPython that
            // exports them.
            (!p.is_null()).then(|| unsafe { std::mem::transmute::<*mut libc::c_void, IsFinalizing>(p) })
        })
    });
    // SAFETY: the function only reads the runtime's finalizing flag; it needs
    // no thread state and no GIL.
    f.is_some_and(|f| unsafe { f() } != 0)
}

#[cfg(not(unix))]
fn finalizing() -> bool {
    false
}

/// Whether this is the process's main thread (the one that finalizes the
/// interpreter in `python`); true where that cannot be told, so that no
/// thread is ever parked there.
fn on_main_thread() -> bool {
    #[cfg(target_os = "linux")]
    {
        // SAFETY: getpid and the gettid system call have no preconditions.
        unsafe { libc::syscall(libc::SYS_gettid) == libc::getpid() as libc::c_long }
    }
    #[cfg(target_os = "macos")]
    {
        // SAFETY: no preconditions.
        unsafe { libc::pthread_main_np() != 0 }
    }
    #[cfg(not(any(target_os = "linux", target_os = "macos")))]
    {
        true
    }
}
