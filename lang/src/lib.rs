//! gmpc-lang: the `.gpm` language front end — text to a typed syntax tree with spans, and
//! diagnostics (no semantics, no rendering, no IO).
