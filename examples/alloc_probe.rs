#![allow(missing_docs, unsafe_code)]
use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicBool, Ordering};
struct A;
static ARMED: AtomicBool = AtomicBool::new(false);
unsafe impl GlobalAlloc for A {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        if ARMED.load(Ordering::Relaxed) { std::process::abort(); }
        unsafe { System.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) { unsafe { System.dealloc(p, l) } }
}
#[global_allocator]
static G: A = A;
fn main() {
    let cfg = setik::config::load_default().unwrap();
    let mut s = cfg.solver().unwrap();
    let mut out = s.output();
    let q = [4.71, 2.84, 0.0, 0.75, 4.62, 4.48, 4.88];
    s.step(&q, &mut out).unwrap();
    ARMED.store(true, Ordering::Relaxed);
    s.step(&q, &mut out).unwrap();
    ARMED.store(false, Ordering::Relaxed);
    println!("no allocation");
}
