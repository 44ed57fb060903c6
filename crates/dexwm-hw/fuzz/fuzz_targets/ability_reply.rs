#![no_main]
//! PPP unstuffing and Ability Hand reply decoding of arbitrary bytes, under libFuzzer: dexwm-fuzz's target of the same decoder.
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let target = dexwm_fuzz::target("psyonic").expect("a target of dexwm-fuzz");
    target.run(data, &std::env::temp_dir());
});
