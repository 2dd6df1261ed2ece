//! The threads backend (being written).
