//! benzine-io (filled by later issues).
