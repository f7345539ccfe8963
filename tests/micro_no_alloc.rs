//! Proof that the micro-interpreter never touches the heap: a counting global allocator
//! records every allocation made on this thread while `Model::from_bytes`,
//! `Interpreter::new` and `invoke` run, for every fixture model.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicUsize, Ordering};

use tflite_rs::micro::{ElementType, Interpreter, Model};

struct Counting;

static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

thread_local! {
    static COUNTING: Cell<bool> = const { Cell::new(false) };
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if COUNTING.with(|c| c.get()) {
            ALLOCATIONS.fetch_add(1, Ordering::SeqCst);
        }
        // SAFETY: forwarding the caller's layout to the system allocator unchanged.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: `ptr` came from `System.alloc` with this layout.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        if COUNTING.with(|c| c.get()) {
            ALLOCATIONS.fetch_add(1, Ordering::SeqCst);
        }
        // SAFETY: `ptr` came from `System.alloc` with this layout.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn counted<R>(f: impl FnOnce() -> R) -> (R, usize) {
    let before = ALLOCATIONS.load(Ordering::SeqCst);
    COUNTING.with(|c| c.set(true));
    let r = f();
    COUNTING.with(|c| c.set(false));
    (r, ALLOCATIONS.load(Ordering::SeqCst) - before)
}

fn fixture_models() -> Vec<std::path::PathBuf> {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/models");
    let mut out = Vec::new();
    for sub in ["official", "reference", "ours", "quantizer"] {
        if let Ok(rd) = std::fs::read_dir(root.join(sub)) {
            for e in rd.flatten() {
                if e.path().extension().is_some_and(|x| x == "tflite") {
                    out.push(e.path());
                }
            }
        }
    }
    out.sort();
    out
}

#[test]
fn counting_allocator_sees_what_it_should() {
    // The counter itself works: a Vec allocation is seen.
    let (_v, n) = counted(|| vec![1u8; 100]);
    assert_eq!(n, 1);
}

#[test]
fn load_prepare_and_invoke_allocate_nothing() {
    let models = fixture_models();
    assert!(!models.is_empty(), "no fixture models found");
    let mut ran = 0;
    for path in &models {
        let bytes = std::fs::read(path).unwrap();
        let (model, n) = counted(|| Model::from_bytes(&bytes));
        assert_eq!(n, 0, "{}: from_bytes allocated", path.display());
        let Ok(model) = model else { continue };
        let mut arena = vec![0u8; model.arena_size()];
        let (interp, n) = counted(|| Interpreter::new(&model, &mut arena));
        assert_eq!(n, 0, "{}: Interpreter::new allocated", path.display());
        let mut interp = interp.unwrap();
        let input = model.input(0).unwrap();
        let (r, n) = counted(|| {
            match input.element_type() {
                ElementType::F32 => interp.input_f32_mut(0).unwrap().fill(0.5),
                ElementType::I8 => interp.input_i8_mut(0).unwrap().fill(3),
                _ => {}
            }
            interp.invoke()
        });
        assert_eq!(n, 0, "{}: invoke allocated", path.display());
        r.unwrap();
        ran += 1;
    }
    assert!(
        ran >= models.len() / 2,
        "only {ran} of {} models ran",
        models.len()
    );
}
