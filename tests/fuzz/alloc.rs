//! A global allocator that counts each thread's live bytes and their peak (the fuzz loop
//! checks the peak per input), and refuses outright any single request above
//! [`HARD_LIMIT`], after saying which target and input asked: a header count that sized a
//! buffer would otherwise take the machine's memory before anything could be checked.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::io::Write;

/// No parser needs a single buffer this large for the fuzz seeds (a few hundred KB).
pub const HARD_LIMIT: usize = 1 << 30;

thread_local! {
    static LIVE: Cell<isize> = const { Cell::new(0) };
    static PEAK: Cell<isize> = const { Cell::new(0) };
    static BASE: Cell<isize> = const { Cell::new(0) };
    static TARGET: Cell<&'static str> = const { Cell::new("") };
    static INPUT: Cell<u64> = const { Cell::new(0) };
}

pub struct CountingAlloc;

fn grow(by: isize) {
    // `try_with`: during thread teardown the slots may be gone; counting stops there.
    let _ = LIVE.try_with(|live| {
        let now = live.get() + by;
        live.set(now);
        let _ = PEAK.try_with(|peak| peak.set(peak.get().max(now)));
    });
}

/// Writes "<target> input <k> asked for <n> bytes" without allocating.
fn report(size: usize) {
    let target = TARGET.try_with(Cell::get).unwrap_or("");
    let input = INPUT.try_with(Cell::get).unwrap_or(0);
    let mut buf = [0u8; 160];
    let mut at = 0;
    let mut put = |bytes: &[u8]| {
        let n = bytes.len().min(buf.len() - at);
        buf[at..at + n].copy_from_slice(&bytes[..n]);
        at += n;
    };
    let digits = |mut v: u64, put: &mut dyn FnMut(&[u8])| {
        let mut d = [0u8; 20];
        let mut i = d.len();
        loop {
            i -= 1;
            d[i] = b'0' + (v % 10) as u8;
            v /= 10;
            if v == 0 {
                break;
            }
        }
        put(&d[i..]);
    };
    put(b"fuzz: target ");
    put(target.as_bytes());
    put(b" input ");
    digits(input, &mut put);
    put(b" asked for ");
    digits(size as u64, &mut put);
    put(b" bytes in one allocation\n");
    let _ = std::io::stderr().write_all(&buf[..at]);
}

unsafe impl GlobalAlloc for CountingAlloc {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if layout.size() > HARD_LIMIT {
            report(layout.size());
            return std::ptr::null_mut();
        }
        let p = unsafe { System.alloc(layout) };
        if !p.is_null() {
            grow(layout.size() as isize);
        }
        p
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        if layout.size() > HARD_LIMIT {
            report(layout.size());
            return std::ptr::null_mut();
        }
        let p = unsafe { System.alloc_zeroed(layout) };
        if !p.is_null() {
            grow(layout.size() as isize);
        }
        p
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) };
        grow(-(layout.size() as isize));
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        if new_size > HARD_LIMIT {
            report(new_size);
            return std::ptr::null_mut();
        }
        let p = unsafe { System.realloc(ptr, layout, new_size) };
        if !p.is_null() {
            grow(new_size as isize - layout.size() as isize);
        }
        p
    }
}

/// Starts a new input's peak at the current live bytes.
pub fn reset_peak() {
    let live = LIVE.with(Cell::get);
    BASE.with(|b| b.set(live));
    PEAK.with(|p| p.set(live));
}

/// Bytes above the input's start this thread held at most since [`reset_peak`].
pub fn peak() -> usize {
    (PEAK.with(Cell::get) - BASE.with(Cell::get)).max(0) as usize
}

/// Which target and input the hard-limit message names.
pub fn set_context(target: &'static str, input: u64) {
    TARGET.with(|t| t.set(target));
    INPUT.with(|i| i.set(input));
}
