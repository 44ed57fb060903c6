#![no_main]
//! XHand frame parsing and state decoding of arbitrary bytes.
use dexwm_hw::codec::xhand as xh;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let mut parser = xh::Parser::default();
    for f in parser.push(data) {
        let _ = xh::decode_state(&f.data);
    }
});
