#![no_main]
//! Dynamixel packet parsing, status and Fast Sync Read decoding of arbitrary bytes, split at every length.
use dexwm_hw::codec::dynamixel as dx;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let split = data.first().copied().unwrap_or(1).max(1) as usize;
    let mut parser = dx::Parser::default();
    for chunk in data.chunks(split) {
        for p in parser.push(chunk) {
            let _ = p.status();
            let _ = dx::fast_sync_read_entries(&p, 10);
            let _ = dx::fast_sync_read_entries(&p, 4);
        }
    }
    let _ = dx::unstuff(data);
});
