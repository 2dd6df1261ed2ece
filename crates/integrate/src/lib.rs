//! benzine-integrate (filled by later issues).
