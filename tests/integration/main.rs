//! The one integration target: replay test, binary smoke runs, golden checks.

mod cli;
mod ppo;
mod replay;
mod run_dir;
