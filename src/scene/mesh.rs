//! OBJ mesh loading (tobj) and validation.
//!
//! (Being written: see the module map in README.md.)
