//! Physics validation tests, one binary.
