#![no_main]
//! PPP unstuffing and Ability reply decoding of arbitrary bytes.
use dexwm_hw::codec::{ppp, psyonic};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let mut u = ppp::Unstuffer::default();
    for frame in u.push_all(data) {
        let _ = psyonic::decode_reply(&frame);
    }
});
