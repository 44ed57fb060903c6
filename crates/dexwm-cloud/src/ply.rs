//! PLY point clouds: target shapes and exported states.
//!
//! Reads ASCII, binary little-endian and binary big-endian files with any
//! scalar property types and any other elements (faces are skipped); writes
//! ASCII or binary little-endian with float32 properties.

use crate::error::{CloudError, Result};
use std::io::Write;
use std::path::Path;

/// A point cloud with optional per-point scalar properties.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Cloud {
    /// Point positions.
    pub points: Vec<[f32; 3]>,
    /// Extra per-point properties (name, one value per point), in file order.
    pub properties: Vec<(String, Vec<f32>)>,
}

impl Cloud {
    /// A cloud of bare points.
    pub fn from_points(points: Vec<[f32; 3]>) -> Self {
        Self { points, properties: Vec::new() }
    }

    /// The values of property `name`, if present.
    pub fn property(&self, name: &str) -> Option<&[f32]> {
        self.properties.iter().find(|(n, _)| n == name).map(|(_, v)| v.as_slice())
    }
}

/// How a PLY body is encoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PlyEncoding {
    /// Human-readable text.
    Ascii,
    /// Binary, little-endian.
    BinaryLittleEndian,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Format {
    Ascii,
    Binary { little_endian: bool },
}

#[derive(Debug, Clone, Copy)]
enum Scalar {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    F32,
    F64,
}

impl Scalar {
    fn parse(name: &str) -> Option<Self> {
        Some(match name {
            "char" | "int8" => Self::I8,
            "uchar" | "uint8" => Self::U8,
            "short" | "int16" => Self::I16,
            "ushort" | "uint16" => Self::U16,
            "int" | "int32" => Self::I32,
            "uint" | "uint32" => Self::U32,
            "float" | "float32" => Self::F32,
            "double" | "float64" => Self::F64,
            _ => return None,
        })
    }

    fn size(self) -> usize {
        match self {
            Self::I8 | Self::U8 => 1,
            Self::I16 | Self::U16 => 2,
            Self::I32 | Self::U32 | Self::F32 => 4,
            Self::F64 => 8,
        }
    }

    fn read(self, b: &[u8], le: bool) -> f64 {
        macro_rules! num {
            ($t:ty, $n:literal) => {{
                let mut a = [0u8; $n];
                a.copy_from_slice(&b[..$n]);
                (if le { <$t>::from_le_bytes(a) } else { <$t>::from_be_bytes(a) }) as f64
            }};
        }
        match self {
            Self::I8 => b[0] as i8 as f64,
            Self::U8 => b[0] as f64,
            Self::I16 => num!(i16, 2),
            Self::U16 => num!(u16, 2),
            Self::I32 => num!(i32, 4),
            Self::U32 => num!(u32, 4),
            Self::F32 => num!(f32, 4),
            Self::F64 => num!(f64, 8),
        }
    }
}

#[derive(Debug, Clone)]
enum Property {
    Scalar { name: String, ty: Scalar },
    List { count: Scalar, item: Scalar },
}

#[derive(Debug, Clone)]
struct Element {
    name: String,
    count: usize,
    properties: Vec<Property>,
}

impl Element {
    /// The fewest bytes one row takes: a digit and a separator per value in
    /// ASCII, the scalar sizes in binary (a list at least its count).
    fn least_bytes(&self, format: Format) -> usize {
        self.properties
            .iter()
            .map(|p| match (format, p) {
                (Format::Ascii, _) => 2,
                (Format::Binary { .. }, Property::Scalar { ty, .. }) => ty.size(),
                (Format::Binary { .. }, Property::List { count, .. }) => count.size(),
            })
            .sum()
    }
}

/// Reads a PLY file. The `vertex` element must have `x`, `y` and `z`; every
/// coordinate must be finite.
pub fn read_ply(path: impl AsRef<Path>) -> Result<Cloud> {
    let path = path.as_ref();
    let bytes = std::fs::read(path).map_err(|e| CloudError::io(path, e))?;
    parse_ply(&bytes, path)
}

/// Parses PLY bytes; `path` only names the source in errors.
pub fn parse_ply(bytes: &[u8], path: &Path) -> Result<Cloud> {
    let err = |place: String, reason: String| CloudError::Ply { path: path.to_path_buf(), place, reason };
    let (format, elements, body_start) = parse_header(bytes).map_err(|(place, reason)| err(place, reason))?;
    let vertex_at = elements
        .iter()
        .position(|e| e.name == "vertex")
        .ok_or_else(|| err("header".into(), "no `element vertex`".into()))?;
    let vertex = &elements[vertex_at];
    let body = &bytes[body_start..];
    // Counts come from the file: size buffers by what its body can hold, not by
    // the count (a header may claim 10^17 vertices); a short body is then
    // reported at the first missing row.
    let least = vertex.least_bytes(format).max(1);
    let capacity = vertex.count.min(body.len() / least);
    let mut columns: Vec<(String, Vec<f32>)> = Vec::new();
    for p in &vertex.properties {
        match p {
            Property::Scalar { name, .. } => columns.push((name.clone(), Vec::with_capacity(capacity))),
            Property::List { .. } => {
                return Err(err("header".into(), "list properties on `vertex` are not supported".into()));
            }
        }
    }
    let axis = |n: &str| columns.iter().position(|(c, _)| c == n);
    let (Some(ix), Some(iy), Some(iz)) = (axis("x"), axis("y"), axis("z")) else {
        return Err(err("header".into(), "element vertex lacks one of the properties x, y, z".into()));
    };

    let mut source = match format {
        Format::Ascii => Source::Ascii {
            tokens: std::str::from_utf8(body)
                .map_err(|e| err("body".into(), format!("not text: {e}")))?
                .split_ascii_whitespace(),
        },
        Format::Binary { little_endian } => Source::Binary { bytes: body, pos: 0, le: little_endian },
    };
    for (ei, element) in elements.iter().enumerate() {
        // An element without properties has no bytes to read, however many rows it claims.
        let rows = if element.properties.is_empty() { 0 } else { element.count };
        for row in 0..rows {
            let place = || format!("{} {row}", element.name);
            for (pi, p) in element.properties.iter().enumerate() {
                match p {
                    Property::Scalar { ty, .. } => {
                        let v = source.next(*ty).map_err(|r| err(place(), r))?;
                        // `vertex` has scalar properties only, so property pi is column pi.
                        if ei == vertex_at {
                            columns[pi].1.push(v as f32);
                        }
                    }
                    Property::List { count, item } => {
                        let n = source.next(*count).map_err(|r| err(place(), r))?;
                        if !(n >= 0.0 && n.fract() == 0.0) {
                            return Err(err(place(), format!("list length {n} is not a count")));
                        }
                        for _ in 0..n as usize {
                            source.next(*item).map_err(|r| err(place(), r))?;
                        }
                    }
                }
            }
        }
    }
    if let Source::Ascii { tokens } = &mut source
        && let Some(extra) = tokens.next()
    {
        return Err(err(
            "body".into(),
            format!("data continues after the last element (at {extra:?}): the header's counts are wrong"),
        ));
    }
    if let Source::Binary { bytes, pos, .. } = &source
        && *pos != bytes.len()
    {
        return Err(err(
            "body".into(),
            format!("{} bytes after the last element: the header's counts are wrong", bytes.len() - pos),
        ));
    }
    let mut points = Vec::with_capacity(vertex.count);
    for i in 0..vertex.count {
        let p = [columns[ix].1[i], columns[iy].1[i], columns[iz].1[i]];
        if p.iter().any(|c| !c.is_finite()) {
            return Err(err(format!("vertex {i}"), format!("coordinates {p:?} are not finite")));
        }
        points.push(p);
    }
    let properties = columns.into_iter().filter(|(n, _)| !matches!(n.as_str(), "x" | "y" | "z")).collect();
    Ok(Cloud { points, properties })
}

enum Source<'a> {
    Ascii { tokens: std::str::SplitAsciiWhitespace<'a> },
    Binary { bytes: &'a [u8], pos: usize, le: bool },
}

impl Source<'_> {
    fn next(&mut self, ty: Scalar) -> std::result::Result<f64, String> {
        match self {
            Source::Ascii { tokens } => {
                let t = tokens.next().ok_or("unexpected end of file: fewer elements than the header says")?;
                t.parse::<f64>().map_err(|_| format!("{t:?} is not a number"))
            }
            Source::Binary { bytes, pos, le } => {
                let n = ty.size();
                if *pos + n > bytes.len() {
                    return Err("unexpected end of file: fewer elements than the header says".into());
                }
                let v = ty.read(&bytes[*pos..], *le);
                *pos += n;
                Ok(v)
            }
        }
    }
}

type HeaderError = (String, String);

fn parse_header(bytes: &[u8]) -> std::result::Result<(Format, Vec<Element>, usize), HeaderError> {
    let mut pos = 0;
    let mut lines = 0;
    let mut format = None;
    let mut elements: Vec<Element> = Vec::new();
    loop {
        let Some(nl) = bytes[pos..].iter().position(|&b| b == b'\n') else {
            return Err(("header".into(), "no `end_header` line".into()));
        };
        lines += 1;
        let place = format!("header line {lines}");
        let line = std::str::from_utf8(&bytes[pos..pos + nl]).map_err(|_| (place.clone(), "not text".to_string()))?;
        pos += nl + 1;
        let words: Vec<&str> = line.split_ascii_whitespace().collect();
        if lines == 1 {
            if words != ["ply"] {
                return Err((place, "the file does not start with `ply`".into()));
            }
            continue;
        }
        match words.as_slice() {
            [] | ["comment", ..] | ["obj_info", ..] => {}
            ["format", f, _version] => {
                format = Some(match *f {
                    "ascii" => Format::Ascii,
                    "binary_little_endian" => Format::Binary { little_endian: true },
                    "binary_big_endian" => Format::Binary { little_endian: false },
                    other => return Err((place, format!("unknown format {other:?}"))),
                })
            }
            ["element", name, count] => {
                let count =
                    count.parse().map_err(|_| (place.clone(), format!("element count {count:?} is not a number")))?;
                elements.push(Element { name: name.to_string(), count, properties: Vec::new() });
            }
            ["property", "list", count, item, _name] => {
                let (Some(count), Some(item)) = (Scalar::parse(count), Scalar::parse(item)) else {
                    return Err((place, format!("unknown list types {count:?} {item:?}")));
                };
                let e = elements.last_mut().ok_or((place.clone(), "property before any element".into()))?;
                e.properties.push(Property::List { count, item });
            }
            ["property", ty, name] => {
                let ty = Scalar::parse(ty).ok_or((place.clone(), format!("unknown property type {ty:?}")))?;
                let e = elements.last_mut().ok_or((place.clone(), "property before any element".into()))?;
                e.properties.push(Property::Scalar { name: name.to_string(), ty });
            }
            ["end_header"] => break,
            _ => return Err((place, format!("cannot parse {line:?}"))),
        }
    }
    let format = format.ok_or(("header".to_string(), "no `format` line".to_string()))?;
    Ok((format, elements, pos))
}

/// Writes `cloud` as PLY with float32 properties x, y, z and then the extra
/// properties. Errors on non-finite points or properties of the wrong length.
pub fn write_ply(path: impl AsRef<Path>, cloud: &Cloud, encoding: PlyEncoding) -> Result<()> {
    let path = path.as_ref();
    let bytes = encode_ply(cloud, encoding).map_err(|(place, reason)| CloudError::Ply {
        path: path.to_path_buf(),
        place,
        reason,
    })?;
    std::fs::write(path, bytes).map_err(|e| CloudError::io(path, e))
}

/// Encodes `cloud` as PLY bytes.
fn encode_ply(cloud: &Cloud, encoding: PlyEncoding) -> std::result::Result<Vec<u8>, HeaderError> {
    let n = cloud.points.len();
    if let Some((i, p)) = cloud.points.iter().enumerate().find(|(_, p)| p.iter().any(|c| !c.is_finite())) {
        return Err((format!("vertex {i}"), format!("coordinates {p:?} are not finite")));
    }
    for (name, values) in &cloud.properties {
        if values.len() != n {
            return Err(("header".into(), format!("property {name:?} has {} values for {n} points", values.len())));
        }
        if name.is_empty() || name.contains(char::is_whitespace) || matches!(name.as_str(), "x" | "y" | "z") {
            return Err(("header".into(), format!("property name {name:?} is empty, has spaces or repeats x/y/z")));
        }
    }
    let mut out = Vec::with_capacity(64 + n * 12 * (1 + cloud.properties.len()));
    let format = match encoding {
        PlyEncoding::Ascii => "ascii",
        PlyEncoding::BinaryLittleEndian => "binary_little_endian",
    };
    let w = &mut out;
    let _ = writeln!(w, "ply\nformat {format} 1.0\ncomment written by dexwm\nelement vertex {n}");
    for axis in ["x", "y", "z"] {
        let _ = writeln!(w, "property float {axis}");
    }
    for (name, _) in &cloud.properties {
        let _ = writeln!(w, "property float {name}");
    }
    let _ = writeln!(w, "end_header");
    for (i, p) in cloud.points.iter().enumerate() {
        let row = p.iter().copied().chain(cloud.properties.iter().map(|(_, v)| v[i]));
        match encoding {
            PlyEncoding::Ascii => {
                let text: Vec<String> = row.map(|v| v.to_string()).collect();
                let _ = writeln!(w, "{}", text.join(" "));
            }
            PlyEncoding::BinaryLittleEndian => {
                for v in row {
                    w.extend_from_slice(&v.to_le_bytes());
                }
            }
        }
    }
    Ok(out)
}
