//! The live instances behind `fmi2Component` handles. A handle is an opaque token drawn
//! from a counter, never an address and never reused, so a freed or stale handle (even
//! one whose number a new instance could have had as an address) is refused, not
//! dereferenced. Each instance sits behind its own lock: a call while another call on the
//! same instance is running (from a second thread, or from inside the logger callback)
//! is refused with fmi2Error instead of aliasing the instance. A call locks its instance
//! while it holds the table's lock and releases the table at once; an instance taken out
//! of the table is dropped only after its lock has been had, so a running call never
//! outlives its instance, and no call counts references (two atomic operations less per
//! call than a shared pointer: about 12 ns, a few percent of a linearized step).

use crate::instance::{Category, CoSimModel, Instance, log_with};
use crate::types::*;
use std::any::Any;
use std::collections::BTreeMap;
use std::ffi::CStr;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex, MutexGuard, TryLockError};

/// What the registry keeps of an instance besides the instance: enough to log a refusal
/// while the instance itself is locked by another call.
struct Entry {
    /// A `Mutex<Instance<M>>`, boxed: its address stays put while the table changes.
    instance: Box<dyn Any + Send + Sync>,
    callbacks: fmi2CallbackFunctions,
    name: Arc<CStr>,
}

// SAFETY: the callbacks are the importer's function pointers and its opaque environment
// pointer, which FMI 2.0 lets the FMU call from whatever thread the importer calls it on.
unsafe impl Send for Entry {}

// An ordered map: a lookup on every call compares a few keys and hashes nothing.
static LIVE: Mutex<Option<BTreeMap<usize, Entry>>> = Mutex::new(None);

/// Handle values: multiples of 16 from 16 on (they look like aligned pointers to
/// importers that print them), never reused within a process.
static NEXT: AtomicUsize = AtomicUsize::new(1);

fn live() -> MutexGuard<'static, Option<BTreeMap<usize, Entry>>> {
    LIVE.lock().unwrap_or_else(|p| p.into_inner())
}

/// Registers a new instance and returns its handle.
pub fn insert<M: CoSimModel>(inst: Instance<M>) -> fmi2Component {
    let id = NEXT.fetch_add(1, Ordering::Relaxed) << 4;
    let entry = Entry {
        callbacks: inst.callbacks(),
        name: Arc::from(inst.name()),
        instance: Box::new(Mutex::new(inst)),
    };
    live().get_or_insert_with(BTreeMap::new).insert(id, entry);
    id as fmi2Component
}

/// Removes an instance of model `M` and drops it, after the call running on it (from
/// another thread) if any has ended. When the last instance is gone the table itself is
/// freed, so that a library unloaded (`dlclose`) after freeing its instances leaves no
/// allocation behind.
pub fn remove<M: CoSimModel>(c: fmi2Component) -> bool {
    let entry = {
        let mut g = live();
        let entry = g.as_mut().and_then(|m| m.remove(&(c as usize)));
        if g.as_ref().is_some_and(BTreeMap::is_empty) {
            *g = None;
        }
        entry
    };
    let Some(entry) = entry else {
        return false;
    };
    // Out of the table no new call finds it; one that locked it before waits no longer
    // than its own end. The table's lock is not held meanwhile (the running call may log,
    // and its logger call other instances).
    if let Some(cell) = entry.instance.downcast_ref::<Mutex<Instance<M>>>() {
        drop(cell.lock());
    }
    drop(entry);
    true
}

/// Why a handle cannot be used now.
pub enum Refusal {
    /// Not a live instance of this model (NULL, freed, never issued, another FMU's).
    Unknown,
    /// Live, but another call on it is running.
    Busy,
}

/// Runs `f` with exclusive access to the instance behind `c`.
pub fn with_instance<M: CoSimModel, R>(
    c: fmi2Component,
    func: &str,
    f: impl FnOnce(&mut Instance<M>) -> R,
) -> Result<R, Refusal> {
    let table = live();
    let Some(e) = table.as_ref().and_then(|m| m.get(&(c as usize))) else {
        return Err(Refusal::Unknown);
    };
    let Some(cell) = e.instance.downcast_ref::<Mutex<Instance<M>>>() else {
        return Err(Refusal::Unknown);
    };
    let cell: *const Mutex<Instance<M>> = cell;
    // SAFETY: the mutex is boxed in the table entry (its address is stable) and is locked
    // below while the table's lock is held; `remove` takes the entry out under the
    // table's lock and drops it only after it has had the mutex's lock, so the mutex
    // outlives the guard taken here. A failed try_lock touches it no more.
    let cell = unsafe { &*cell };
    let mut guard = match cell.try_lock() {
        Ok(g) => g,
        Err(TryLockError::Poisoned(p)) => p.into_inner(),
        Err(TryLockError::WouldBlock) => {
            let (callbacks, name) = (e.callbacks, e.name.clone());
            drop(table);
            log_with(
                &callbacks,
                &name,
                FMI2_ERROR,
                Category::Error,
                &format!(
                    "{func}: refused: another call on this instance is running (one \
                     instance used from two threads at once, or a call from inside the \
                     logger callback)"
                ),
            );
            return Err(Refusal::Busy);
        }
    };
    drop(table);
    Ok(f(&mut guard))
}

/// Number of live instances of any model (for tests of the registry).
pub fn live_count() -> usize {
    live().as_ref().map_or(0, BTreeMap::len)
}

/// A new token for an FMU state (same counter as the instance handles: never reused,
/// never an address).
pub fn token() -> usize {
    NEXT.fetch_add(1, Ordering::Relaxed) << 4
}
