//! The arm's socket thread encodes a `servo_jp` and a `jaw/servo_jp` datagram every stream
//! period: encoding must not touch the heap. Counted with a global allocator, on this thread
//! only: the test harness's own thread allocates while a test runs (it failed about one run in
//! two when every thread was counted).

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicUsize, Ordering};

use dvrk::protocol::{self, Datagram};

struct Counting;

static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);
thread_local! {
    static WATCHING: Cell<bool> = const { Cell::new(false) };
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if WATCHING.with(|w| w.get()) {
            ALLOCATIONS.fetch_add(1, Ordering::SeqCst);
        }
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.alloc(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn encoding_every_datagram_allocates_nothing() {
    let mut out = Datagram::new();
    let goal = [0.1, -0.2, 0.123456789012345, 3.0, -1.0, 1e-17];
    let before = ALLOCATIONS.load(Ordering::SeqCst);
    WATCHING.with(|w| w.set(true));
    for i in 0..1_000 {
        let t = i as f64 * 1e-3;
        protocol::encode_servo_jp(&goal, &mut out).unwrap();
        protocol::encode_jaw_servo_jp(t, &mut out).unwrap();
        protocol::encode_measured_js(&goal, &goal, t, &mut out).unwrap();
        protocol::encode_jaw_measured_js(t, t, &mut out).unwrap();
    }
    WATCHING.with(|w| w.set(false));
    assert_eq!(ALLOCATIONS.load(Ordering::SeqCst) - before, 0);
    assert!(out.starts_with("{\"jaw/measured_js\""));
}
