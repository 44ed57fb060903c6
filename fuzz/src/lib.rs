//! A fuzzer of every parser that reads what a user or a device hands dexwm,
//! on stable Rust: seeds from `fuzz/corpus/<target>/` (and files of the
//! repository), mutated by a seeded [`Mutator`], fed to the parser; a panic
//! is a failure, and so is any single allocation over [`ALLOCATION_LIMIT`]
//! (the process aborts, the way an unchecked count taken from a file would
//! take down `dexwm` itself). Inputs that failed once are kept under
//! `fuzz/regressions/<target>/` and replayed by `cargo test -p dexwm-fuzz`.
//!
//! `cargo run --release -p dexwm-fuzz -- --seconds 30` runs every target for
//! that long and prints executions and failures per target.

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::alloc::{GlobalAlloc, Layout, System};
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::{Path, PathBuf};

/// The largest single allocation a parser may make while fuzzed: every input
/// here is under a few hundred kilobytes, so a larger request comes from a
/// count or a size read from the input and trusted.
pub const ALLOCATION_LIMIT: usize = 1 << 30;

/// Refuses (with the standard "memory allocation of N bytes failed" abort)
/// any allocation over [`ALLOCATION_LIMIT`], so that one shows as a crash
/// instead of as a machine swapping.
struct Guard;

// SAFETY: forwards to the system allocator, or returns null, which the
// caller handles as an allocation failure. The only unsafe code of the crate:
// a global allocator cannot be written without it.
#[allow(unsafe_code)]
unsafe impl GlobalAlloc for Guard {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if layout.size() > ALLOCATION_LIMIT {
            return std::ptr::null_mut();
        }
        // SAFETY: the layout is the caller's, unchanged.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: `ptr` came from `System.alloc` with this layout.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        if new_size > ALLOCATION_LIMIT {
            return std::ptr::null_mut();
        }
        // SAFETY: as for `alloc`; `ptr` came from this allocator.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GUARD: Guard = Guard;

/// One parser under test: how an input reaches it.
pub struct Target {
    /// Its name, also its folder under `corpus/` and `regressions/`.
    pub name: &'static str,
    /// What the parser reads.
    pub about: &'static str,
    /// Repository files (relative to the workspace root) that seed it besides its corpus folder.
    pub repo_seeds: &'static [&'static str],
    run: fn(&[u8], &Path),
}

impl Target {
    /// Feeds one input to the parser; `scratch` is a folder for parsers that read files.
    pub fn run(&self, input: &[u8], scratch: &Path) {
        (self.run)(input, scratch)
    }
}

/// Writes `input` as `scratch/input.<ext>` for the parsers that take a path.
fn as_file(input: &[u8], scratch: &Path, ext: &str) -> PathBuf {
    let path = scratch.join(format!("input.{ext}"));
    std::fs::write(&path, input).expect("the scratch folder is writable");
    path
}

fn text(input: &[u8]) -> String {
    String::from_utf8_lossy(input).into_owned()
}

/// Every target.
pub const TARGETS: &[Target] = &[
    Target {
        name: "ply",
        about: "point clouds (dexwm_data::parse_ply: ASCII and binary PLY)",
        repo_seeds: &["examples/targets/X.ply", "examples/targets/press.ply"],
        run: |input, _| {
            let _ = dexwm_data::parse_ply(input, Path::new("input.ply"));
        },
    },
    Target {
        name: "safetensors",
        about: "world-model weights (dexwm_graph::DpiNet::from_safetensors)",
        repo_seeds: &["models/pushing.safetensors"],
        run: |input, _| {
            let _ = dexwm_graph::DpiNet::from_safetensors(input, Path::new("input.safetensors"));
        },
    },
    Target {
        name: "mcap",
        about: "datasets (dexwm_data::DatasetReader: MCAP metadata, episodes, attachments)",
        repo_seeds: &[],
        run: |input, scratch| {
            let path = as_file(input, scratch, "mcap");
            if let Ok(reader) = dexwm_data::DatasetReader::open(&path) {
                for e in 0..reader.episodes().len() {
                    let _ = reader.episode(e);
                }
            }
        },
    },
    Target {
        name: "urdf",
        about: "hand models (URDF text, then a hand built from it with the default spec)",
        repo_seeds: &["crates/dexwm-kin/hands/ability/hand.urdf", "crates/dexwm-kin/hands/leap/hand.urdf"],
        run: |input, scratch| {
            let urdf = text(input);
            let resolver = dexwm_kin::MeshResolver::default();
            if let Ok(model) =
                dexwm_kin::KinematicModel::from_urdf_str(&urdf, Path::new("input.urdf"), scratch, &resolver)
            {
                let spec = dexwm_kin::HandSpec::default_for("fuzzed");
                let _ = dexwm_kin::Hand::new(model, urdf, spec, PathBuf::from("default"));
            }
        },
    },
    Target {
        name: "hand_spec",
        about: "hand specs (dexwm_kin::HandSpec::from_toml), then a built-in hand built with it",
        repo_seeds: &["crates/dexwm-kin/hands/ability/hand.toml", "crates/dexwm-kin/hands/xhand/hand.toml"],
        run: |input, scratch| {
            if let Ok(spec) = dexwm_kin::HandSpec::from_toml(&text(input), Path::new("input.toml")) {
                let (urdf, _) = dexwm_kin::builtin_sources("ability").expect("a built-in hand");
                let resolver = dexwm_kin::MeshResolver::default();
                if let Ok(model) =
                    dexwm_kin::KinematicModel::from_urdf_str(urdf, Path::new("ability.urdf"), scratch, &resolver)
                {
                    let _ = dexwm_kin::Hand::new(model, urdf.to_owned(), spec, PathBuf::from("input.toml"));
                }
            }
        },
    },
    Target {
        name: "cameras",
        about: "camera calibration JSON (dexwm_data::perception::read_cameras)",
        repo_seeds: &[],
        run: |input, scratch| {
            let _ = dexwm_data::perception::read_cameras(as_file(input, scratch, "json"));
        },
    },
    Target {
        name: "depth_png",
        about: "16-bit depth images (dexwm_data::perception::read_depth_png)",
        repo_seeds: &[],
        run: |input, scratch| {
            let _ = dexwm_data::perception::read_depth_png(as_file(input, scratch, "png"));
        },
    },
    Target {
        name: "stl",
        about: "STL meshes of URDF links (dexwm_kin::load_mesh)",
        repo_seeds: &[],
        run: |input, scratch| {
            let _ = dexwm_kin::load_mesh(&as_file(input, scratch, "stl"), [1.0; 3]);
        },
    },
    Target {
        name: "obj",
        about: "OBJ meshes of URDF links (dexwm_kin::load_mesh)",
        repo_seeds: &[],
        run: |input, scratch| {
            let _ = dexwm_kin::load_mesh(&as_file(input, scratch, "obj"), [1.0; 3]);
        },
    },
    Target {
        name: "dae",
        about: "COLLADA meshes of URDF links (dexwm_kin::load_mesh)",
        repo_seeds: &[],
        run: |input, scratch| {
            let _ = dexwm_kin::load_mesh(&as_file(input, scratch, "dae"), [1.0; 3]);
        },
    },
    Target {
        name: "psyonic",
        about: "Ability Hand replies (PPP unstuffing, then psyonic::decode_reply)",
        repo_seeds: &[],
        run: |input, _| {
            use dexwm_hw::codec::{ppp, psyonic};
            let mut unstuffer = ppp::Unstuffer::default();
            for frame in unstuffer.push_all(input) {
                let _ = psyonic::decode_reply(&frame);
            }
        },
    },
    Target {
        name: "dynamixel",
        about: "Dynamixel protocol 2.0 status packets (LEAP Hand), in chunks as a serial port delivers them",
        repo_seeds: &[],
        run: |input, _| {
            use dexwm_hw::codec::dynamixel as dx;
            let split = input.first().copied().unwrap_or(1).max(1) as usize;
            let mut parser = dx::Parser::default();
            for chunk in input.chunks(split) {
                for packet in parser.push(chunk) {
                    let _ = packet.status();
                    let _ = dx::fast_sync_read_entries(&packet, 16);
                    let _ = dx::fast_sync_read_entries(&packet, 4);
                }
            }
            let _ = dx::unstuff(input);
        },
    },
    Target {
        name: "xhand",
        about: "XHand frames (xhand::Parser, then xhand::decode_state)",
        repo_seeds: &[],
        run: |input, _| {
            use dexwm_hw::codec::xhand as xh;
            let mut parser = xh::Parser::default();
            for frame in parser.push(input) {
                let _ = xh::decode_state(&frame.data);
            }
        },
    },
];

/// The target called `name`.
pub fn target(name: &str) -> Option<&'static Target> {
    TARGETS.iter().find(|t| t.name == name)
}

/// The fuzz crate's folder (corpus and regressions live under it).
pub fn fuzz_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The files of `dir`, sorted by name (none where it does not exist).
fn files_in(dir: &Path) -> Vec<PathBuf> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .map(|entries| entries.filter_map(|e| e.ok().map(|e| e.path())).filter(|p| p.is_file()).collect())
        .unwrap_or_default();
    files.sort();
    files
}

/// The seeds of `target`: its corpus folder, then its repository files.
pub fn seeds(target: &Target) -> std::io::Result<Vec<(PathBuf, Vec<u8>)>> {
    let root = fuzz_dir();
    let mut paths = files_in(&root.join("corpus").join(target.name));
    paths.extend(target.repo_seeds.iter().map(|p| root.join("..").join(p)));
    paths.into_iter().map(|p| std::fs::read(&p).map(|bytes| (p, bytes))).collect()
}

/// The inputs that once failed `target`, kept to be replayed.
pub fn regressions(target: &Target) -> std::io::Result<Vec<(PathBuf, Vec<u8>)>> {
    let paths = files_in(&fuzz_dir().join("regressions").join(target.name));
    paths.into_iter().map(|p| std::fs::read(&p).map(|bytes| (p, bytes))).collect()
}

/// Numbers that break parsers that trust them, as text.
const TEXT_NUMBERS: &[&str] =
    &["0", "-1", "99999999999999999", "4294967295", "18446744073709551615", "1e308", "-1e308", "nan", "inf", "-0"];
/// Bytes that matter to the formats here (delimiters, escapes, signs, extremes).
const BYTES: &[u8] =
    &[0, 1, 0x7d, 0x7e, 0x7f, 0x80, 0xff, b'9', b'-', b'.', b' ', b'\n', b'<', b'>', b'"', b'=', 0x55, 0xaa];

/// Seeded mutations of byte strings: bit flips, chosen bytes, deletions,
/// duplications, truncations, numbers in text replaced by extreme ones,
/// binary counts overwritten by extreme integers, and splices of two seeds.
pub struct Mutator {
    rng: ChaCha8Rng,
}

impl Mutator {
    /// A mutator whose whole sequence of outputs is fixed by `seed`.
    pub fn new(seed: u64) -> Self {
        Self { rng: ChaCha8Rng::seed_from_u64(seed) }
    }

    /// One to four mutations of `input`; `other` is a second seed to splice from.
    pub fn mutate(&mut self, input: &[u8], other: &[u8]) -> Vec<u8> {
        let mut out = input.to_vec();
        for _ in 0..self.rng.random_range(1..=4) {
            self.once(&mut out, other);
        }
        out
    }

    fn index(&mut self, len: usize) -> usize {
        if len == 0 { 0 } else { self.rng.random_range(0..len) }
    }

    fn once(&mut self, out: &mut Vec<u8>, other: &[u8]) {
        let len = out.len();
        match self.rng.random_range(0..9) {
            0 if len > 0 => {
                let i = self.index(len);
                out[i] ^= 1 << self.rng.random_range(0..8);
            }
            1 if len > 0 => {
                let i = self.index(len);
                out[i] = BYTES[self.index(BYTES.len())];
            }
            2 if len > 0 => {
                let start = self.index(len);
                let end = (start + self.rng.random_range(1..=64)).min(len);
                out.drain(start..end);
            }
            3 if len > 0 => {
                let start = self.index(len);
                let end = (start + self.rng.random_range(1..=64)).min(len);
                let chunk = out[start..end].to_vec();
                let at = self.index(len + 1);
                out.splice(at..at, chunk);
            }
            4 => {
                let keep = self.index(len + 1);
                out.truncate(keep);
            }
            5 => {
                // A run of ASCII digits (a count, a size, a coordinate) becomes an extreme number.
                let start = self.index(len);
                if let Some(offset) = out.get(start..).and_then(|rest| rest.iter().position(u8::is_ascii_digit)) {
                    let begin = start + offset;
                    let end = begin + out[begin..].iter().take_while(|b| b.is_ascii_digit()).count();
                    let number = TEXT_NUMBERS[self.index(TEXT_NUMBERS.len())].as_bytes().to_vec();
                    out.splice(begin..end, number);
                }
            }
            6 if len >= 4 => {
                // A binary count or length becomes an extreme integer.
                let values: [u64; 6] = [0, u32::MAX as u64, i32::MAX as u64, u64::MAX, 1 << 40, 0x8000_0000];
                let value = values[self.index(values.len())].to_le_bytes();
                let width = if len >= 8 && self.rng.random_bool(0.5) { 8 } else { 4 };
                let at = self.index(len - width + 1);
                out[at..at + width].copy_from_slice(&value[..width]);
            }
            7 if !other.is_empty() => {
                let cut = self.index(len + 1);
                let from = self.index(other.len());
                out.truncate(cut);
                out.extend_from_slice(&other[from..]);
            }
            _ => {
                let i = self.index(len + 1);
                let byte = self.rng.random::<u8>();
                out.insert(i, byte);
            }
        }
    }
}

/// What a run of one target found.
#[derive(Debug, Default)]
pub struct Report {
    /// Inputs fed to the parser.
    pub executions: u64,
    /// Inputs that made it panic, with the panic message.
    pub failures: Vec<(Vec<u8>, String)>,
}

/// Feeds `input` to `target`, returning the panic message if it panicked.
pub fn execute(target: &Target, input: &[u8], scratch: &Path) -> Option<String> {
    catch_unwind(AssertUnwindSafe(|| target.run(input, scratch))).err().map(|payload| {
        payload
            .downcast_ref::<String>()
            .cloned()
            .or_else(|| payload.downcast_ref::<&str>().map(|s| s.to_string()))
            .unwrap_or_else(|| "panic without a message".into())
    })
}

/// Runs `target` on mutations of its seeds until `budget` says stop (called
/// with the executions so far); `before` sees each input first (to keep the
/// input in flight where the process may abort on it).
pub fn fuzz(
    target: &Target,
    seed: u64,
    scratch: &Path,
    mut budget: impl FnMut(u64) -> bool,
    mut before: impl FnMut(&[u8]),
) -> std::io::Result<Report> {
    let mut seeds: Vec<Vec<u8>> = seeds(target)?.into_iter().map(|(_, bytes)| bytes).collect();
    seeds.extend(regressions(target)?.into_iter().map(|(_, bytes)| bytes));
    if seeds.is_empty() {
        seeds.push(Vec::new());
    }
    let mut mutator = Mutator::new(seed);
    let mut pick = ChaCha8Rng::seed_from_u64(seed ^ 0x5eed);
    let mut report = Report::default();
    while budget(report.executions) {
        let a = pick.random_range(0..seeds.len());
        let b = pick.random_range(0..seeds.len());
        let input = mutator.mutate(&seeds[a], &seeds[b]);
        before(&input);
        if let Some(message) = execute(target, &input, scratch) {
            report.failures.push((input, message));
        }
        report.executions += 1;
    }
    Ok(report)
}

thread_local! {
    static QUIET: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

/// Silences panic messages on this thread while `f` runs (a fuzzer expects
/// panics and reports them itself). The hook is installed once and asks a
/// per-thread flag, so threads fuzzing side by side (parallel tests) cannot
/// leave each other's hook behind; other threads keep the usual message.
pub fn quietly<R>(f: impl FnOnce() -> R) -> R {
    static INSTALL: std::sync::Once = std::sync::Once::new();
    INSTALL.call_once(|| {
        let default = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            if !QUIET.get() {
                default(info)
            }
        }));
    });
    struct Restore(bool);
    impl Drop for Restore {
        fn drop(&mut self) {
            QUIET.set(self.0);
        }
    }
    let _restore = Restore(QUIET.replace(true));
    f()
}

/// A short name for an input (FNV-1a of its bytes), for files of failures.
pub fn input_name(input: &[u8]) -> String {
    let hash = input.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, &b| (h ^ b as u64).wrapping_mul(0x0100_0000_01b3));
    format!("crash-{hash:016x}")
}
