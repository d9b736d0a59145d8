//! The dataset parser never panics, and the upload route never answers 5xx, whatever the bytes.

use crate::helpers::{csv_1d, csv_3d, spawn_app};
use kincal::dataset::parse_csv;
use proptest::prelude::*;

fn mutated_csv() -> impl Strategy<Value = Vec<u8>> {
    let base = prop_oneof![Just(csv_3d(12).into_bytes()), Just(csv_1d(12).into_bytes())];
    let edits = prop::collection::vec((any::<prop::sample::Index>(), any::<u8>(), 0..3u8), 1..12);
    (base, edits).prop_map(|(mut bytes, edits)| {
        for (at, byte, op) in edits {
            if bytes.is_empty() {
                bytes.push(byte);
                continue;
            }
            let i = at.index(bytes.len());
            match op {
                0 => bytes[i] = byte,
                1 => bytes.insert(i, byte),
                _ => {
                    bytes.remove(i);
                }
            }
        }
        bytes
    })
}

fn any_input() -> impl Strategy<Value = Vec<u8>> {
    prop_oneof![prop::collection::vec(any::<u8>(), 0..400), mutated_csv()]
}

proptest! {
    #[test]
    fn the_parser_never_panics(bytes in any_input()) {
        let _ = parse_csv(&bytes, 1000);
    }
}

#[test]
fn the_upload_route_never_answers_5xx() {
    let rt = tokio::runtime::Runtime::new().unwrap();
    let app = rt.block_on(spawn_app());
    let config = ProptestConfig {
        cases: 64,
        ..ProptestConfig::default()
    };
    proptest!(config, |(bytes in any_input())| {
        let status = rt.block_on(app.post_raw("/api/datasets", "text/csv", bytes)).status();
        prop_assert!(status == 201 || status == 422, "status {}", status);
    });
}
