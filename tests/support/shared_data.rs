//! The real measurements beside the checkout (`../shared/data/real`, see its README). They carry
//! no licence, so they do not ship in the repository: on a clone without them, each test that
//! reads them says in one line that it is skipped and why (on stderr, past the harness's output
//! capture, and appended to `$KINCAL_SKIP_LOG`, which `scripts/test` counts). With
//! `KINCAL_REQUIRE_REAL_DATA=1` (CI, which has the data) a missing set fails the test instead.
//!
//! Included with `#[macro_use] #[path = ".../support/shared_data.rs"] mod shared_data;`; a test
//! opens with `need_shared_data!();`.

use std::io::Write;
use std::path::Path;

/// Where the real data sets are.
pub const REAL_DATA: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/data/real");

/// Whether the real data is here; when it is not, the calling test is reported as skipped (or
/// fails, when `KINCAL_REQUIRE_REAL_DATA` is set).
pub fn present() -> bool {
    if Path::new(REAL_DATA).is_dir() {
        return true;
    }
    let test = std::thread::current().name().unwrap_or("a test").to_owned();
    let why =
        format!("{REAL_DATA} is not there (the real measurements do not ship with the repository)");
    let required =
        std::env::var("KINCAL_REQUIRE_REAL_DATA").is_ok_and(|v| !v.is_empty() && v != "0");
    assert!(
        !required,
        "{test} needs the real data: {why}, and KINCAL_REQUIRE_REAL_DATA is set"
    );
    let line = format!("SKIPPED {test}: {why}\n");
    let _ = std::io::stderr().write_all(line.as_bytes());
    if let Some(log) = std::env::var_os("KINCAL_SKIP_LOG")
        && let Ok(mut f) = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(log)
    {
        let _ = f.write_all(line.as_bytes());
    }
    false
}

/// Returns from the calling test, reported as skipped, when the real data is not there.
macro_rules! need_shared_data {
    () => {
        if !$crate::shared_data::present() {
            return;
        }
    };
}
