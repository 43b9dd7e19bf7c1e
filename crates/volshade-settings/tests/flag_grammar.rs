//! The flag parsers under the structure-aware generator
//! (`volshade_settings::flag_grammar`, also the `flags` cargo-fuzz
//! target): values shaped like each flag's, hostile numbers and words mixed
//! in. None panics; every refusal is one line that does not quote a long
//! value whole.

use std::panic::{catch_unwind, AssertUnwindSafe};
use volshade_settings::flag_grammar::{check, check_all, value, Bytes, Flag};

/// A deterministic byte stream (xorshift), so CI repeats the same run.
fn bytes(seed: u64, n: usize) -> Vec<u8> {
    let mut x = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
    (0..n)
        .map(|_| {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            (x >> 24) as u8
        })
        .collect()
}

#[test]
fn every_flag_parser_refuses_in_one_line_and_never_panics() {
    let mut parsed = [0usize; Flag::ALL.len()];
    let mut refused = [0usize; Flag::ALL.len()];
    for seed in 0..20_000u64 {
        let data = bytes(seed, 64);
        for (i, &flag) in Flag::ALL.iter().enumerate() {
            let text = value(flag, &mut Bytes::new(&data));
            let outcome = catch_unwind(AssertUnwindSafe(|| check(flag, &text)));
            match outcome {
                Err(_) => panic!("{flag:?} panicked on {text:?}"),
                Ok(Err(why)) => panic!("{why}"),
                Ok(Ok(())) => {}
            }
            match flag.parse(&text) {
                Ok(()) => parsed[i] += 1,
                Err(_) => refused[i] += 1,
            }
        }
        // And the mixed stream the fuzz target reads.
        match catch_unwind(|| check_all(&data)) {
            Err(_) => panic!("seed {seed}: a parser panicked"),
            Ok(Err(why)) => panic!("seed {seed}: {why}"),
            Ok(Ok(())) => {}
        }
    }
    // The generator reaches both sides of every parser.
    for (i, flag) in Flag::ALL.iter().enumerate() {
        assert!(
            parsed[i] > 0 && refused[i] > 0,
            "{flag:?}: {} parsed, {} refused",
            parsed[i],
            refused[i]
        );
    }
}
