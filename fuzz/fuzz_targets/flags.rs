//! Fuzz the flag parsers with the structure-aware generator
//! (`volshade_settings::flag_grammar`): any bytes become values shaped like
//! each flag's; every one must parse or be refused in one short line,
//! never panic.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Err(why) = volshade_settings::flag_grammar::check_all(data) {
        panic!("{why}");
    }
});
