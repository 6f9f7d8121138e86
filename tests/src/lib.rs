//! Integration tests crate: the tests live in tests/tests/*.rs.
