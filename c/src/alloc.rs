//! The library's global allocator: the system's, with a small per-thread cache of freed small
//! blocks in front of it.
//!
//! A call through a client asks iceoryx2 for a request loan, and iceoryx2 allocates one small
//! block of shared state per loan (an `Rc`), freed when the answer has been read. With this
//! cache the block comes back from the thread's cache on the next call instead of from
//! `malloc`: after a warm-up, a call of a documented size reaches neither `malloc` nor `free`
//! (a real-time caller's thread does not contend on the heap's locks). Blocks of at most
//! [`MAX_SMALL`] bytes are rounded up to their 16-byte size class; each class keeps at most
//! [`PER_CLASS`] blocks per thread (a thread that ends leaves at most 8 KiB in its cache).

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

/// The largest block the cache keeps.
pub const MAX_SMALL: usize = 128;
/// Size classes (16, 32, …, [`MAX_SMALL`] bytes).
const CLASSES: usize = MAX_SMALL / 16;
/// Blocks kept per class and thread.
pub const PER_CLASS: usize = 8;

/// One thread's cache: per class, a stack of free blocks.
struct Cache {
    len: [Cell<u8>; CLASSES],
    blocks: [[Cell<*mut u8>; PER_CLASS]; CLASSES],
}

thread_local! {
    // Const-initialised and without a destructor: reaching it never allocates.
    static CACHE: Cache = const {
        Cache {
            len: [const { Cell::new(0) }; CLASSES],
            blocks: [const { [const { Cell::new(std::ptr::null_mut()) }; PER_CLASS] }; CLASSES],
        }
    };
}

/// The size class of `layout`, if the cache serves it.
fn class_of(layout: Layout) -> Option<usize> {
    (layout.size() <= MAX_SMALL && layout.align() <= 16).then(|| layout.size().max(1).div_ceil(16) - 1)
}

/// The layout a block of class `k` is allocated with.
fn class_layout(k: usize) -> Layout {
    // 16-aligned sizes 16..=128: always a valid layout.
    Layout::from_size_align((k + 1) * 16, 16).unwrap_or(Layout::new::<[u128; 1]>())
}

/// The system allocator behind a per-thread cache of small blocks.
pub struct CachingAlloc;

// SAFETY: every block handed out is a block of `System` of at least the requested size and
// alignment (small ones of their class's layout, which covers any layout of that class), and
// every block taken back is either kept for a later request of the same class or returned to
// `System` with the layout it was allocated with.
unsafe impl GlobalAlloc for CachingAlloc {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        match class_of(layout) {
            Some(k) => {
                let cached = CACHE
                    .try_with(|c| {
                        let n = c.len[k].get() as usize;
                        (n > 0).then(|| {
                            c.len[k].set((n - 1) as u8);
                            c.blocks[k][n - 1].get()
                        })
                    })
                    .ok()
                    .flatten();
                // SAFETY: a nonzero layout of System.
                cached.unwrap_or_else(|| unsafe { System.alloc(class_layout(k)) })
            }
            // SAFETY: the caller's layout, handed on.
            None => unsafe { System.alloc(layout) },
        }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        match class_of(layout) {
            Some(k) => {
                let kept = CACHE
                    .try_with(|c| {
                        let n = c.len[k].get() as usize;
                        (n < PER_CLASS)
                            .then(|| {
                                c.blocks[k][n].set(ptr);
                                c.len[k].set((n + 1) as u8);
                            })
                            .is_some()
                    })
                    .unwrap_or(false);
                if !kept {
                    // SAFETY: the block was allocated by System with its class's layout.
                    unsafe { System.dealloc(ptr, class_layout(k)) }
                }
            }
            // SAFETY: allocated by System with this layout.
            None => unsafe { System.dealloc(ptr, layout) },
        }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        let new = Layout::from_size_align(new_size, layout.align());
        match (class_of(layout), new.clone().ok().and_then(class_of)) {
            // Both large: the system's own realloc.
            // SAFETY: allocated by System with `layout`; the caller's new size.
            (None, None) if new.is_ok() => unsafe { System.realloc(ptr, layout, new_size) },
            // Same class: the block already holds the new size.
            (Some(a), Some(b)) if a == b => ptr,
            _ => {
                let Ok(new) = new else { return std::ptr::null_mut() };
                // SAFETY: a valid layout; the copy stays within both blocks.
                unsafe {
                    let p = self.alloc(new);
                    if !p.is_null() {
                        std::ptr::copy_nonoverlapping(ptr, p, layout.size().min(new_size));
                        self.dealloc(ptr, layout);
                    }
                    p
                }
            }
        }
    }
}

#[global_allocator]
static GLOBAL: CachingAlloc = CachingAlloc;
