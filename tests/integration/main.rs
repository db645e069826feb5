//! The one integration target: replay test, binary smoke runs, golden checks.

mod replay;
