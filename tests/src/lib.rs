//! benzine physics validation suite: see `validation/`.
