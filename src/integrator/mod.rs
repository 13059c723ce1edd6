//! Stiff and non-stiff integrators for y' = f(t, y) (being written; see radau5).
