//! Every test vector of ../shared/specs/hand-serial-protocols.md, plus
//! random bytes through every decoder (no panic, counted junk).
#![allow(clippy::unwrap_used)]

use dexwm_hw::codec::{dynamixel as dx, ppp, psyonic as ah, xhand as xh};
use rand::{RngExt, SeedableRng};

fn hex(s: &str) -> Vec<u8> {
    s.split_whitespace().map(|b| u8::from_str_radix(b, 16).unwrap()).collect()
}

// ---- PSYONIC -------------------------------------------------------------

#[test]
fn ppp_stuffing_official_vectors() {
    for (logical, stuffed) in
        [("01 02 7D 03 04 7E", "7E 01 02 7D 5D 03 04 7D 5E 7E"), ("7D 7E 7D 7E", "7E 7D 5D 7D 5E 7D 5D 7D 5E 7E")]
    {
        let mut out = Vec::new();
        ppp::stuff(&hex(logical), &mut out);
        assert_eq!(out, hex(stuffed));
        let mut u = ppp::Unstuffer::default();
        assert_eq!(u.push_all(&hex(stuffed)), vec![hex(logical)]);
    }
}

const AH_V1: &str = "7E 12 E7 27 11 00 62 2F 2B 00 D5 32 26 00 A1 31 E1 FF 8C 2B AC FF B2 DC FB FF \
                     65 0C EE 08 A7 01 24 FA 10 F6 C6 03 00 4E 7E";
const AH_V2: &str = "7E 12 16 28 11 00 7D 5E 2F 22 00 DA 32 45 00 73 31 E9 FF 41 2B BF FF 20 DD 08 \
                     00 46 0B C4 06 08 01 97 FA 27 F5 72 03 00 7D 5E 7E";
const AH_V3: &str = "00 7E 11 31 22 E5 FF 84 08 26 00 35 22 FE FF 8A 08 F9 FF 9B 19 12 00 6F E6 10 00 \
                     8A 50 09 BC B0 32 66 A0 0D 62 26 22 7C 10 1E C8 91 5E BD 96 2C 9B 40 4B 94 71 2A \
                     F2 41 0C A6 20 5C F1 21 17 A3 A0 0B 88 44 4E 4C F1 15 00 46 7E 00";

fn close(a: &[f64], b: &[f64], tol: f64) {
    assert!(a.iter().zip(b).all(|(x, y)| (x - y).abs() < tol), "{a:?} vs {b:?}");
}

#[test]
fn ability_captured_replies_decode() {
    let frames = ppp::Unstuffer::default().push_all(&hex(AH_V1));
    assert_eq!(frames.len(), 1);
    let r = ah::decode_reply(&frames[0]).unwrap();
    assert_eq!(r.variant, ah::Variant::V3);
    close(&r.position_deg, &[46.762, 55.528, 59.571, 58.161, 51.033, -41.374], 1e-3);
    assert_eq!(r.current, Some([17, 43, 38, -31, -84, -5]));
    assert_eq!(r.rotor_velocity, Some([3173, 2286, 423, -1500, -2544, 966]));
    assert_eq!(r.limiting, 0);

    let frames = ppp::Unstuffer::default().push_all(&hex(AH_V2));
    assert_eq!(frames[0].len(), 39);
    assert_eq!(frames[0][5], 0x7E);
    assert_eq!(*frames[0].last().unwrap(), 0x7E);
    // Values read off the unstuffed bytes by the spec's layout (variant 3: i16 LE position and
    // current per finger, then rotor velocities), independently of the decoder.
    let r = ah::decode_reply(&frames[0]).unwrap();
    assert_eq!(r.variant, ah::Variant::V3);
    close(&r.position_deg, &[46.977, 55.657, 59.593, 57.950, 50.690, -40.870], 1e-3);
    assert_eq!(r.current, Some([17, 34, 69, -23, -65, 8]));
    assert_eq!(r.rotor_velocity, Some([2886, 1732, 264, -1385, -2777, 882]));
    assert_eq!(r.limiting, 0);

    let frames = ppp::Unstuffer::default().push_all(&hex(AH_V3));
    assert_eq!(frames.len(), 1, "the 00 padding is absorbed");
    let r = ah::decode_reply(&frames[0]).unwrap();
    assert_eq!(r.variant, ah::Variant::V2);
    close(&r.position_deg, &[40.069, 9.980, 40.088, 10.007, 30.007, -29.962], 1e-3);
    assert_eq!(frames[0][71], 0x46);
    assert_eq!(&r.touch.unwrap()[..6], &[138, 149, 188, 811, 102, 218]);
    // The emulator's encoder reproduces the captured frame.
    let raw: [i16; 6] = std::array::from_fn(|k| i16::from_le_bytes([frames[0][1 + 4 * k], frames[0][2 + 4 * k]]));
    let vel: [i16; 6] = std::array::from_fn(|k| i16::from_le_bytes([frames[0][3 + 4 * k], frames[0][4 + 4 * k]]));
    let again = ah::encode_reply(0x11, &raw, &[0; 6], &vel, &r.touch.unwrap(), r.limiting);
    assert_eq!(again, frames[0]);
}

#[test]
fn ability_host_frames_match_the_vendor_encoder() {
    let deg = |d: [f64; 6]| d.map(ah::degrees_to_raw);
    let cases: [(Vec<u8>, &str); 8] = [
        (
            ah::control_frame(0x50, ah::Mode::Position, ah::Variant::V1, &deg([30.0, 30.0, 30.0, 30.0, 30.0, -30.0])),
            "7E 50 10 99 19 99 19 99 19 99 19 99 19 67 E6 D9 7E",
        ),
        (
            ah::control_frame(0x50, ah::Mode::Position, ah::Variant::V2, &deg([10.0, 20.0, 45.0, 90.0, 60.0, -80.0])),
            "7E 50 11 88 08 10 11 66 26 CC 4C 32 33 BD BB 6D 7E",
        ),
        (ah::short_frame(0x50, 0xA2), "7E 50 A2 0E 7E"),
        (ah::short_frame(0x50, 0xA0), "7E 50 A0 10 7E"),
        (ah::short_frame(0x50, ah::EXIT_API), "7E 50 7C 34 7E"),
        (
            {
                let mut f = vec![0x50, 0x1D, 0x01, 0xFF];
                f.push(ah::checksum(&f));
                f
            },
            "7E 50 1D 01 FF 93 7E",
        ),
        (ah::register_read_frame(0x50, 0x3D), "7E 50 DA 3D 00 00 00 99 7E"),
        (
            ah::control_frame(0x50, ah::Mode::Position, ah::Variant::V3, &[0; 6]),
            "7E 50 12 00 00 00 00 00 00 00 00 00 00 00 00 9E 7E",
        ),
    ];
    for (logical, wire) in cases {
        let mut out = Vec::new();
        ppp::stuff(&logical, &mut out);
        assert_eq!(out, hex(wire));
        assert!(ah::checksum_ok(&logical));
    }
}

// ---- Dynamixel -----------------------------------------------------------

#[test]
fn dynamixel_crc_check_value() {
    assert_eq!(dx::crc16(b"123456789"), 0xFEE8);
}

#[test]
fn dynamixel_official_and_computed_packets() {
    let cases: Vec<(Vec<u8>, &str)> = vec![
        (dx::ping(1), "FF FF FD 00 01 03 00 01 19 4E"),
        (dx::encode_status(1, 0, &[0x06, 0x04, 0x26]), "FF FF FD 00 01 07 00 55 00 06 04 26 65 5D"),
        (dx::ping(dx::BROADCAST), "FF FF FD 00 FE 03 00 01 31 42"),
        (dx::encode_status(2, 0, &[0x06, 0x04, 0x26]), "FF FF FD 00 02 07 00 55 00 06 04 26 6F 6D"),
        (dx::read(1, 132, 4), "FF FF FD 00 01 07 00 02 84 00 04 00 1D 15"),
        (dx::encode_status(1, 0, &166u32.to_le_bytes()), "FF FF FD 00 01 08 00 55 00 A6 00 00 00 8C C0"),
        (dx::write(1, 116, &512u32.to_le_bytes()), "FF FF FD 00 01 09 00 03 74 00 00 02 00 00 CA 89"),
        (dx::encode_status(1, 0, &[]), "FF FF FD 00 01 04 00 55 00 A1 0C"),
        (dx::encode(1, dx::inst::ACTION, &[]), "FF FF FD 00 01 03 00 05 02 CE"),
        (dx::encode(1, dx::inst::REBOOT, &[]), "FF FF FD 00 01 03 00 08 2F 4E"),
        (dx::sync_read(132, 4, &[1, 2], false), "FF FF FD 00 FE 09 00 82 84 00 04 00 01 02 CE FA"),
        (dx::encode_status(2, 0, &2079u32.to_le_bytes()), "FF FF FD 00 02 08 00 55 00 1F 08 00 00 BA BE"),
        (
            dx::sync_write(116, 4, &[(1, &150u32.to_le_bytes()), (2, &170u32.to_le_bytes())]).unwrap(),
            "FF FF FD 00 FE 11 00 83 74 00 04 00 01 96 00 00 00 02 AA 00 00 00 82 87",
        ),
        (
            dx::encode(dx::BROADCAST, dx::inst::BULK_READ, &hex("01 90 00 02 00 02 92 00 01 00")),
            "FF FF FD 00 FE 0D 00 92 01 90 00 02 00 02 92 00 01 00 1A 05",
        ),
        (dx::sync_read(132, 4, &[3, 7, 4], true), "FF FF FD 00 FE 0A 00 8A 84 00 04 00 03 07 04 20 F2"),
        (dx::write(1, 64, &[1]), "FF FF FD 00 01 06 00 03 40 00 01 DB 66"),
        (dx::write(1, 64, &[0]), "FF FF FD 00 01 06 00 03 40 00 00 DE E6"),
        (dx::write(1, 11, &[5]), "FF FF FD 00 01 06 00 03 0B 00 05 5C E3"),
        (dx::ping(0), "FF FF FD 00 00 03 00 01 1A DA"),
        (dx::write(0, 116, &2048u32.to_le_bytes()), "FF FF FD 00 00 09 00 03 74 00 00 08 00 00 55 69"),
        (dx::write(0, 102, &350u16.to_le_bytes()), "FF FF FD 00 00 07 00 03 66 00 5E 01 4D 71"),
        (dx::read(3, 126, 10), "FF FF FD 00 03 07 00 02 7E 00 0A 00 3A D9"),
        (dx::write(1, 116, &[0xFF, 0xFF, 0xFD, 0x00]), "FF FF FD 00 01 0A 00 03 74 00 FF FF FD FD 00 21 E7"),
        (
            dx::encode_status(3, 0, &hex("FF FF FD FF FF FF 00 08 00 00")),
            "FF FF FD 00 03 0F 00 55 00 FF FF FD FD FF FF FF 00 08 00 00 46 7C",
        ),
        (dx::encode_status(1, 0x80, &1024u32.to_le_bytes()), "FF FF FD 00 01 08 00 55 80 00 04 00 00 EF 84"),
        (dx::encode_status(1, 3, &[]), "FF FF FD 00 01 04 00 55 03 AB 0C"),
        (
            dx::sync_write(11, 1, &(0u8..16).map(|id| (id, &[5u8][..])).collect::<Vec<_>>()).unwrap(),
            "FF FF FD 00 FE 27 00 83 0B 00 01 00 00 05 01 05 02 05 03 05 04 05 05 05 06 05 07 05 08 05 09 05 0A 05 0B 05 0C 05 0D 05 0E 05 0F 05 DC 1B",
        ),
        (
            dx::sync_read(126, 10, &(0u8..16).collect::<Vec<_>>(), true),
            "FF FF FD 00 FE 17 00 8A 7E 00 0A 00 00 01 02 03 04 05 06 07 08 09 0A 0B 0C 0D 0E 0F 69 75",
        ),
        (
            dx::sync_read(126, 10, &(0u8..16).collect::<Vec<_>>(), false),
            "FF FF FD 00 FE 17 00 82 7E 00 0A 00 00 01 02 03 04 05 06 07 08 09 0A 0B 0C 0D 0E 0F E0 3D",
        ),
    ];
    for (got, want) in &cases {
        assert_eq!(got, &hex(want), "{want}");
    }
    // LEAP: Sync Write Goal Position 2048 to IDs 0–15 (94 bytes).
    let data = 2048u32.to_le_bytes();
    let p = dx::sync_write(116, 4, &(0u8..16).map(|id| (id, &data[..])).collect::<Vec<_>>()).unwrap();
    assert_eq!(p.len(), 94);
    assert_eq!(&p[..12], &hex("FF FF FD 00 FE 57 00 83 74 00 04 00")[..]);
    assert_eq!(&p[92..], &hex("D1 B0")[..]);
    // Every packet parses back, in one stream with junk between.
    let mut stream = vec![0x00, 0xFF, 0x12];
    for (got, _) in &cases {
        stream.extend(got);
        stream.extend([0x00, 0xFD]);
    }
    let mut parser = dx::Parser::default();
    let parsed: Vec<dx::Packet> = stream.chunks(7).flat_map(|c| parser.push(c)).collect();
    assert_eq!(parsed.len(), cases.len());
    assert_eq!(parser.stats.crc_errors, 0);
    // The RX stuffing vector un-stuffs to its logical parameters.
    let rx = &parsed[23];
    assert_eq!(rx.status().unwrap(), (0, &hex("FF FF FD FF FF FF 00 08 00 00")[..]));
}

#[test]
fn dynamixel_fast_sync_read_replies() {
    let official =
        hex("FF FF FD 00 FE 19 00 55 00 03 A6 00 00 00 84 08 00 07 1F 08 00 00 16 CA 00 04 FF 03 00 00 D1 9E");
    let computed = hex(
        "FF FF FD 00 FE 1D 00 55 00 00 64 00 0A 00 00 00 00 08 00 00 75 29 00 01 CE FF FD FF FF FF 00 0C 00 00 BF 9C",
    );
    for (bytes, len, want) in
        [(&official, 4, vec![(3u8, 166i64), (7, 2079), (4, 1023)]), (&computed, 10, vec![(0u8, 2048i64), (1, 3072)])]
    {
        let packets = dx::Parser::default().push(bytes);
        assert_eq!(packets.len(), 1);
        let entries = dx::fast_sync_read_entries(&packets[0], len).unwrap();
        let got: Vec<(u8, i64)> = entries
            .iter()
            .map(|(id, _, d)| (*id, i32::from_le_bytes(d[len - 4..len].try_into().unwrap()) as i64))
            .collect();
        assert_eq!(got, want);
        let rebuilt = dx::encode_fast_sync_status(&entries);
        assert_eq!(&rebuilt, bytes);
    }
    // Currents and velocities of the computed vector.
    let packets = dx::Parser::default().push(&computed);
    let e = dx::fast_sync_read_entries(&packets[0], 10).unwrap();
    assert_eq!(i16::from_le_bytes([e[1].2[0], e[1].2[1]]), -50);
    assert_eq!(i32::from_le_bytes(e[1].2[2..6].try_into().unwrap()), -3);
}

#[test]
fn dynamixel_stuffing_round_trips() {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
    for _ in 0..2000 {
        let n = rng.random_range(0..40);
        // Bytes drawn from a small alphabet so FF FF FD patterns are common.
        let region: Vec<u8> = (0..n).map(|_| [0xFF, 0xFD, 0x00, 0x55][rng.random_range(0..4)]).collect();
        assert_eq!(dx::unstuff(&dx::stuff(&region)), region);
        let packet = dx::encode(1, dx::inst::WRITE, &region);
        let parsed = dx::Parser::default().push(&packet);
        assert_eq!(parsed.len(), 1, "{region:02X?}");
        assert_eq!(parsed[0].params, region);
    }
}

// ---- XHand ---------------------------------------------------------------

#[test]
fn xhand_crc_and_computed_frames() {
    assert_eq!(xh::crc16_xmodem(b"123456789"), 0x31C3);
    assert_eq!(xh::encode(xh::HeaderOrder::H55AA, 0xFE, 0x80, 0x13, &[]), hex("55 AA FE 80 13 00 00 EF C3"));
    assert_eq!(xh::encode(xh::HeaderOrder::HAA55, 0xFE, 0x80, 0x13, &[]), hex("AA 55 FE 80 13 00 00 21 32"));
    for (pos, crc, first) in [
        (0.0f32, "3F 64", "00 00 64 00 00 00 0A 00 00 00 00 00 2C 01 03 00 00 00 00 00 00 00 00 00"),
        (0.5, "F0 75", "00 00 64 00 00 00 0A 00 00 00 00 3F 2C 01 03 00 00 00 00 00 00 00 00 00"),
    ] {
        let mut data = Vec::new();
        for id in 0..12u16 {
            xh::JointCommand::position(id, pos).encode(&mut data);
        }
        let f = xh::encode(xh::HeaderOrder::H55AA, 0xFE, 0x80, 0x02, &data);
        assert_eq!(f.len(), 297);
        assert_eq!(&f[..7], &hex("55 AA FE 80 02 20 01")[..]);
        assert_eq!(&f[7..31], &hex(first)[..]);
        assert_eq!(&f[295..], &hex(crc)[..]);
        let parsed = xh::Parser::default().push(&f);
        assert_eq!(parsed.len(), 1);
        assert_eq!(xh::JointCommand::decode(&parsed[0].data[24..48]), xh::JointCommand::position(1, pos));
    }
}

// ---- Random bytes through every decoder -----------------------------------

#[test]
fn random_bytes_never_panic_any_decoder() {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
    let (mut u, mut d, mut x) = (ppp::Unstuffer::default(), dx::Parser::default(), xh::Parser::default());
    let alphabet = [0x7E, 0x7D, 0xFF, 0xFD, 0x00, 0x55, 0xAA, 0x12, 0x11];
    for round in 0..20_000 {
        let n = rng.random_range(1..64);
        let chunk: Vec<u8> = (0..n)
            .map(|_| if round % 2 == 0 { rng.random() } else { alphabet[rng.random_range(0..alphabet.len())] })
            .collect();
        for f in u.push_all(&chunk) {
            let _ = ah::decode_reply(&f);
        }
        for p in d.push(&chunk) {
            let _ = p.status();
            let _ = dx::fast_sync_read_entries(&p, rng.random_range(0..12));
        }
        for f in x.push(&chunk) {
            let _ = xh::decode_state(&f.data);
        }
    }
    assert!(d.stats.skipped > 0 && x.stats.skipped > 0);
}
