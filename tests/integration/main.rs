//! Cross-crate tests: plan, fly, estimate, score, and the external tools (evo, rerun).

mod end_to_end;
mod evo;
mod tools;
