//! benzine-sph (filled by later issues).
