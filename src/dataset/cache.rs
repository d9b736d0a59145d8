//! Parsed datasets kept in memory, keyed by their stored contents. A stored dataset never
//! changes, and every job parses its dataset twice (at submission, to check the job, and in the
//! worker), so the second parse of a job, and every parse of a dataset many jobs share, is a
//! copy from here. The key is the whole `Source` (bytes and reading options): an entry is
//! served only for equal contents, so nothing can go stale and no entry needs retiring when a
//! dataset is deleted. Bounded in entries and bytes; a large file is never kept (its parse
//! dwarfs the copy anyway).

use super::{Dataset, DatasetError, Source};
use std::collections::hash_map::RandomState;
use std::hash::BuildHasher;
use std::sync::{Arc, LazyLock, Mutex};

/// Most datasets kept.
const ENTRIES: usize = 64;
/// Most bytes kept, counting each entry's file and parsed arrays.
const BYTES: usize = 64 * 1024 * 1024;
/// A file larger than this is parsed every time.
const LARGEST: usize = 2 * 1024 * 1024;

struct Entry {
    hash: u64,
    key: Arc<Source>,
    max_rows: usize,
    parsed: Arc<Dataset>,
    bytes: usize,
    /// Of the last use, for eviction (larger: more recent).
    used: u64,
}

#[derive(Default)]
struct Cache {
    entries: Vec<Entry>,
    bytes: usize,
    clock: u64,
}

static CACHE: LazyLock<Mutex<Cache>> = LazyLock::new(Default::default);
static HASHER: LazyLock<RandomState> = LazyLock::new(RandomState::new);

fn source_bytes(s: &Source) -> usize {
    s.data.len() + s.positions.iter().map(Vec::len).sum::<usize>()
}

fn hash_of(s: &Source, max_rows: usize) -> u64 {
    HASHER.hash_one((s, max_rows))
}

fn dataset_bytes(d: &Dataset) -> usize {
    let labels = |c: &Option<Vec<String>>| {
        c.as_ref()
            .map_or(0, |v| v.iter().map(|s| s.len() + 24).sum::<usize>())
    };
    8 * (d.q_deg.len() + d.values.len() + d.lines.len())
        + labels(&d.group)
        + labels(&d.pose)
        + labels(&d.test)
        + labels(&d.target)
}

fn lock() -> std::sync::MutexGuard<'static, Cache> {
    CACHE.lock().unwrap_or_else(|e| e.into_inner())
}

/// `source.parse(max_rows)`, from memory when these contents were parsed before. Errors are
/// not kept (a refused file is parsed again, and refused again, with the same message).
pub fn parse(source: &Source, max_rows: usize) -> Result<Arc<Dataset>, DatasetError> {
    if source_bytes(source) > LARGEST {
        return source.parse(max_rows).map(Arc::new);
    }
    let hash = hash_of(source, max_rows);
    {
        let mut cache = lock();
        cache.clock += 1;
        let now = cache.clock;
        if let Some(e) = cache
            .entries
            .iter_mut()
            .find(|e| e.hash == hash && e.max_rows == max_rows && *e.key == *source)
        {
            e.used = now;
            return Ok(e.parsed.clone());
        }
    }
    let parsed = Arc::new(source.parse(max_rows)?);
    keep(hash, source, max_rows, parsed.clone());
    Ok(parsed)
}

fn keep(hash: u64, source: &Source, max_rows: usize, parsed: Arc<Dataset>) {
    let bytes = source_bytes(source) + dataset_bytes(&parsed);
    if bytes > BYTES / 8 {
        return;
    }
    let mut cache = lock();
    if cache
        .entries
        .iter()
        .any(|e| e.hash == hash && *e.key == *source)
    {
        return;
    }
    while !cache.entries.is_empty()
        && (cache.entries.len() >= ENTRIES || cache.bytes + bytes > BYTES)
    {
        let oldest = (0..cache.entries.len())
            .min_by_key(|&i| cache.entries[i].used)
            .expect("not empty");
        let gone = cache.entries.swap_remove(oldest);
        cache.bytes -= gone.bytes;
    }
    cache.clock += 1;
    let used = cache.clock;
    cache.bytes += bytes;
    cache.entries.push(Entry {
        hash,
        key: Arc::new(source.clone()),
        max_rows,
        parsed,
        bytes,
        used,
    });
}

#[cfg(test)]
mod tests {
    use super::*;

    fn source(text: &str) -> Source {
        Source {
            data: text.as_bytes().to_vec(),
            ..Default::default()
        }
    }

    const CSV: &str = "q1,q2,q3,q4,q5,q6,x,y,z\n1,2,3,4,5,6,7,8,9\n2,3,4,5,6,7,8,9,10\n";

    #[test]
    fn a_second_parse_of_equal_contents_is_the_first_ones_result() {
        // Contents no other test uses, so that the first parse here is a miss.
        let s = source(&format!("{CSV}3,4,5,6,7,8,9,10,11.25\n"));
        let a = parse(&s, usize::MAX).unwrap();
        let b = parse(&s.clone(), usize::MAX).unwrap();
        assert!(Arc::ptr_eq(&a, &b), "parsed again");
        assert_eq!(*a, s.parse(usize::MAX).unwrap());
    }

    #[test]
    fn other_contents_options_or_limits_are_parsed_on_their_own() {
        let s = source(&format!("{CSV}3,4,5,6,7,8,9,10,11.5\n"));
        let a = parse(&s, usize::MAX).unwrap();
        let mut metres = s.clone();
        metres.options.length_unit = super::super::LengthUnit::M;
        let b = parse(&metres, usize::MAX).unwrap();
        assert_eq!(b.values[0], 7000.0, "read in metres");
        assert_eq!(a.values[0], 7.0);
        assert!(parse(&s, 2).is_err(), "the row limit is part of the key");
        let other = source(&format!("{CSV}3,4,5,6,7,8,9,10,11.75\n"));
        assert_eq!(parse(&other, usize::MAX).unwrap().values[8], 11.75);
    }

    #[test]
    fn a_refused_file_is_refused_every_time() {
        let s = source("q1,q2\n1,x\n");
        let first = parse(&s, usize::MAX).unwrap_err().to_string();
        assert_eq!(parse(&s, usize::MAX).unwrap_err().to_string(), first);
    }
}
