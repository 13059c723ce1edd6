//! The live instances behind `fmi2Component` handles. A handle is an opaque token drawn
//! from a counter, never an address and never reused, so a freed or stale handle (even
//! one whose number a new instance could have had as an address) is refused, not
//! dereferenced. Each instance sits behind its own lock: a call while another call on the
//! same instance is running (from a second thread, or from inside the logger callback)
//! is refused with fmi2Error instead of aliasing the instance.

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
    instance: Arc<dyn Any + Send + Sync>,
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
        instance: Arc::new(Mutex::new(inst)),
    };
    live().get_or_insert_with(BTreeMap::new).insert(id, entry);
    id as fmi2Component
}

/// Removes an instance; it is dropped when no call holds it any longer. When the last
/// instance is gone the table itself is freed, so that a library unloaded (`dlclose`)
/// after freeing its instances leaves no allocation behind.
pub fn remove(c: fmi2Component) -> bool {
    let mut g = live();
    let removed = g.as_mut().and_then(|m| m.remove(&(c as usize))).is_some();
    if g.as_ref().is_some_and(BTreeMap::is_empty) {
        *g = None;
    }
    removed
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
    let cell = {
        let g = live();
        let Some(e) = g.as_ref().and_then(|m| m.get(&(c as usize))) else {
            return Err(Refusal::Unknown);
        };
        e.instance.clone()
    };
    let Ok(cell) = cell.downcast::<Mutex<Instance<M>>>() else {
        return Err(Refusal::Unknown);
    };
    let mut guard = match cell.try_lock() {
        Ok(g) => g,
        Err(TryLockError::Poisoned(p)) => p.into_inner(),
        Err(TryLockError::WouldBlock) => {
            // The logger and name from the registry again (only on this path).
            let logger = live()
                .as_ref()
                .and_then(|m| m.get(&(c as usize)))
                .map(|e| (e.callbacks, e.name.clone()));
            if let Some((callbacks, name)) = logger {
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
            }
            return Err(Refusal::Busy);
        }
    };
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
