//! PLY reader: ascii and binary (both byte orders), any element and property layout.
//!
//! The whole body is walked, not only the `vertex` element: an element after it (the bunny
//! scans' `range_grid`) is skipped row by row, so a file truncated there is still reported.

use crate::error::Result;
use crate::limits::{MAX_HEADER_BYTES, MAX_HEADER_ENTRIES, checked_bytes, prealloc};
use crate::mesh::{RawMesh, push_fan};
use crate::parse_error;
use crate::points::{Attributes, RawPoints, color_channel};
use crate::scan::{Tokens, parse_f32, parse_f64, parse_i64, show};

/// How the body is encoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Encoding {
    Ascii,
    BinaryLittleEndian,
    BinaryBigEndian,
}

/// A PLY scalar type.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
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

    fn is_float(self) -> bool {
        matches!(self, Self::F32 | Self::F64)
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Kind {
    Scalar(Scalar),
    List { count: Scalar, item: Scalar },
}

#[derive(Debug, Clone)]
struct Property {
    name: String,
    kind: Kind,
}

#[derive(Debug, Clone)]
struct Element {
    name: String,
    count: u64,
    properties: Vec<Property>,
}

impl Element {
    /// Fewest bytes one row can take: every scalar and list length present, lists empty. In
    /// ascii every property is at least one digit and one separator.
    fn min_row_bytes(&self, encoding: Encoding) -> usize {
        self.properties
            .iter()
            .map(|p| match (encoding, p.kind) {
                (Encoding::Ascii, _) => 2,
                (_, Kind::Scalar(s) | Kind::List { count: s, .. }) => s.size(),
            })
            .sum()
    }

    /// Bytes per row when no property is a list.
    fn fixed_row_bytes(&self) -> Option<usize> {
        self.properties
            .iter()
            .map(|p| match p.kind {
                Kind::Scalar(s) => Some(s.size()),
                Kind::List { .. } => None,
            })
            .sum()
    }
}

#[derive(Debug)]
struct Header {
    encoding: Encoding,
    elements: Vec<Element>,
    /// Byte offset of the body.
    body_offset: usize,
    /// Line number of the body's first line (for ascii error messages).
    body_line: usize,
}

/// Parses a PLY file: the `vertex` element as points (with `nx ny nz` normals and
/// `red green blue` colours when all three are present), and a `face` element's
/// `vertex_indices` (or `vertex_index`) lists as fan-triangulated triangles.
pub(crate) fn parse(bytes: &[u8], name: &str) -> Result<RawMesh> {
    let header = parse_header(bytes, name)?;
    let body = bytes.get(header.body_offset..).unwrap_or_default();
    match header.encoding {
        Encoding::Ascii => {
            let mut src = AsciiSource { tokens: Tokens::new(body, header.body_line, None, name) };
            read_body(&mut src, &header, name)
        }
        Encoding::BinaryLittleEndian | Encoding::BinaryBigEndian => {
            let mut src = BinarySource {
                data: body,
                pos: 0,
                base: header.body_offset,
                big_endian: header.encoding == Encoding::BinaryBigEndian,
            };
            read_body(&mut src, &header, name)
        }
    }
}

fn parse_header(bytes: &[u8], name: &str) -> Result<Header> {
    if bytes.is_empty() {
        return Err(parse_error(name, "empty file"));
    }
    let mut encoding = None;
    let mut elements: Vec<Element> = Vec::new();
    let mut pos = 0;
    let mut line_no = 0;
    loop {
        let rest = bytes.get(pos..).unwrap_or_default();
        let Some(len) = rest.iter().position(|&b| b == b'\n') else {
            return Err(parse_error(
                name,
                format!("the header ends at line {} without `end_header`", line_no + 1),
            ));
        };
        line_no += 1;
        pos += len + 1;
        if pos > MAX_HEADER_BYTES {
            return Err(parse_error(
                name,
                format!("no `end_header` in the first {MAX_HEADER_BYTES} bytes"),
            ));
        }
        let raw = rest.get(..len).unwrap_or_default();
        let err = |msg: String| parse_error(name, format!("line {line_no}: {msg}"));
        let Ok(line) = std::str::from_utf8(raw) else {
            return Err(if line_no == 1 {
                err("not a PLY file: it does not start with `ply`".to_owned())
            } else {
                err("the header is not text".to_owned())
            });
        };
        let mut words = line.split_ascii_whitespace();
        let keyword = words.next().unwrap_or("");
        if line_no == 1 {
            if line.trim() != "ply" {
                return Err(err(format!(
                    "not a PLY file: it starts with `{}`, expected `ply`",
                    show(raw)
                )));
            }
            continue;
        }
        match keyword {
            "" | "comment" | "obj_info" => {}
            "format" => {
                encoding = Some(match words.next() {
                    Some("ascii") => Encoding::Ascii,
                    Some("binary_little_endian") => Encoding::BinaryLittleEndian,
                    Some("binary_big_endian") => Encoding::BinaryBigEndian,
                    other => {
                        return Err(err(format!("unknown format `{}`", other.unwrap_or_default())));
                    }
                });
            }
            "element" => {
                let (Some(el_name), Some(count)) = (words.next(), words.next()) else {
                    return Err(err("`element` needs a name and a count".to_owned()));
                };
                let count = count
                    .parse::<u64>()
                    .map_err(|_| err(format!("element count `{count}` is not a count")))?;
                if elements.len() >= MAX_HEADER_ENTRIES {
                    return Err(err(format!("more than {MAX_HEADER_ENTRIES} elements")));
                }
                elements.push(Element { name: el_name.to_owned(), count, properties: Vec::new() });
            }
            "property" => {
                let property = parse_property(&mut words).map_err(err)?;
                let Some(element) = elements.last_mut() else {
                    return Err(err("`property` before any `element`".to_owned()));
                };
                if element.properties.len() >= MAX_HEADER_ENTRIES {
                    return Err(err(format!("more than {MAX_HEADER_ENTRIES} properties")));
                }
                element.properties.push(property);
            }
            "end_header" => break,
            other => {
                return Err(err(format!("unknown header keyword `{}`", show(other.as_bytes()))));
            }
        }
    }
    let encoding = encoding.ok_or_else(|| parse_error(name, "the header has no `format` line"))?;
    Ok(Header { encoding, elements, body_offset: pos, body_line: line_no + 1 })
}

fn parse_property<'a>(words: &mut impl Iterator<Item = &'a str>) -> Result<Property, String> {
    let scalar = |w: Option<&str>| {
        let w = w.ok_or_else(|| "`property` needs a type and a name".to_owned())?;
        Scalar::parse(w).ok_or_else(|| format!("unknown property type `{}`", show(w.as_bytes())))
    };
    let first = words.next();
    let kind = if first == Some("list") {
        let count = scalar(words.next())?;
        if count.is_float() {
            return Err("a list length must have an integer type".to_owned());
        }
        Kind::List { count, item: scalar(words.next())? }
    } else {
        Kind::Scalar(scalar(first)?)
    };
    let name = words.next().ok_or_else(|| "`property` needs a name".to_owned())?;
    Ok(Property { name: name.to_owned(), kind })
}

/// Why a value could not be read.
enum Miss {
    /// The input ended.
    End,
    /// The value is malformed; the text says how.
    Bad(String),
}

/// The body, read value by value in one of the encodings.
trait Source {
    /// The next scalar of type `ty`, widened to f64 (exact for every PLY type).
    fn scalar(&mut self, ty: Scalar) -> Result<f64, Miss>;
    /// Skips `n` scalars of type `ty`.
    fn skip(&mut self, ty: Scalar, n: u64) -> Result<(), Miss>;
    /// Skips `rows` rows of an element without lists: `row_bytes` bytes, `scalars` values.
    fn skip_rows(&mut self, rows: u64, row_bytes: usize, scalars: usize) -> Result<(), Miss>;
    /// Bytes left.
    fn remaining(&self) -> usize;
    /// Where the cursor is, for error messages (`line 12`, `byte 340`).
    fn location(&self) -> String;
}

struct AsciiSource<'a> {
    tokens: Tokens<'a>,
}

impl Source for AsciiSource<'_> {
    fn scalar(&mut self, ty: Scalar) -> Result<f64, Miss> {
        let token = self.tokens.next_token().ok_or(Miss::End)?;
        let value = match ty {
            Scalar::F32 => parse_f32(token).map(f64::from),
            Scalar::F64 => parse_f64(token),
            // Integers are exact as i64; some writers print integer properties as `1.0`.
            _ => parse_i64(token).map(|v| v as f64).or_else(|| parse_f64(token)),
        };
        value.ok_or_else(|| Miss::Bad(format!("expected a number, found `{}`", show(token))))
    }

    fn skip(&mut self, _ty: Scalar, n: u64) -> Result<(), Miss> {
        // Bounded by the input: each iteration consumes a token or stops.
        for _ in 0..n {
            self.tokens.next_token().ok_or(Miss::End)?;
        }
        Ok(())
    }

    fn skip_rows(&mut self, rows: u64, _row_bytes: usize, scalars: usize) -> Result<(), Miss> {
        for _ in 0..rows {
            self.skip(Scalar::U8, scalars as u64)?;
        }
        Ok(())
    }

    fn remaining(&self) -> usize {
        self.tokens.remaining()
    }

    fn location(&self) -> String {
        format!("line {}", self.tokens.line())
    }
}

struct BinarySource<'a> {
    data: &'a [u8],
    pos: usize,
    /// Offset of `data` in the file, so that messages give file offsets.
    base: usize,
    big_endian: bool,
}

impl BinarySource<'_> {
    fn take<const N: usize>(&mut self) -> Result<[u8; N], Miss> {
        let end = self.pos.checked_add(N).ok_or(Miss::End)?;
        let bytes: [u8; N] =
            self.data.get(self.pos..end).and_then(|s| s.try_into().ok()).ok_or(Miss::End)?;
        self.pos = end;
        Ok(bytes)
    }

    fn advance(&mut self, bytes: Option<u64>) -> Result<(), Miss> {
        let end = bytes
            .and_then(|b| usize::try_from(b).ok())
            .and_then(|b| self.pos.checked_add(b))
            .filter(|&e| e <= self.data.len())
            .ok_or(Miss::End)?;
        self.pos = end;
        Ok(())
    }
}

macro_rules! decode {
    ($self:ident, $t:ty) => {{
        let b = $self.take()?;
        f64::from(if $self.big_endian { <$t>::from_be_bytes(b) } else { <$t>::from_le_bytes(b) })
    }};
}

impl Source for BinarySource<'_> {
    fn scalar(&mut self, ty: Scalar) -> Result<f64, Miss> {
        Ok(match ty {
            Scalar::I8 => decode!(self, i8),
            Scalar::U8 => decode!(self, u8),
            Scalar::I16 => decode!(self, i16),
            Scalar::U16 => decode!(self, u16),
            Scalar::I32 => decode!(self, i32),
            Scalar::U32 => decode!(self, u32),
            Scalar::F32 => decode!(self, f32),
            Scalar::F64 => decode!(self, f64),
        })
    }

    fn skip(&mut self, ty: Scalar, n: u64) -> Result<(), Miss> {
        self.advance(n.checked_mul(ty.size() as u64))
    }

    fn skip_rows(&mut self, rows: u64, row_bytes: usize, _scalars: usize) -> Result<(), Miss> {
        self.advance(rows.checked_mul(row_bytes as u64))
    }

    fn remaining(&self) -> usize {
        self.data.len().saturating_sub(self.pos)
    }

    fn location(&self) -> String {
        format!("byte {}", self.base.saturating_add(self.pos))
    }
}

/// What a vertex property feeds.
#[derive(Debug, Clone, Copy)]
enum Slot {
    Position(usize),
    Normal(usize),
    Color(usize),
    Ignore,
}

fn slot_of(property: &str) -> Slot {
    match property {
        "x" => Slot::Position(0),
        "y" => Slot::Position(1),
        "z" => Slot::Position(2),
        "nx" | "normal_x" => Slot::Normal(0),
        "ny" | "normal_y" => Slot::Normal(1),
        "nz" | "normal_z" => Slot::Normal(2),
        "red" | "diffuse_red" => Slot::Color(0),
        "green" | "diffuse_green" => Slot::Color(1),
        "blue" | "diffuse_blue" => Slot::Color(2),
        _ => Slot::Ignore,
    }
}

/// A list length or a vertex index read as f64: a non-negative integer that fits in u32.
fn as_index(value: f64, what: &str) -> Result<u32, Miss> {
    if value.is_finite() && value >= 0.0 && value.fract() == 0.0 && value <= f64::from(u32::MAX) {
        // Checked above: integral and within u32.
        Ok(value as u32)
    } else {
        Err(Miss::Bad(format!("{what} {value} is not a non-negative 32-bit integer")))
    }
}

fn read_body<S: Source>(src: &mut S, header: &Header, name: &str) -> Result<RawMesh> {
    let mut mesh = RawMesh::default();
    let mut seen_vertex = false;
    for element in &header.elements {
        let min_row = element.min_row_bytes(header.encoding);
        let needed = checked_bytes(name, &element.name, element.count, min_row)?;
        // An ascii file may omit the separator after its last value.
        let available =
            src.remaining().saturating_add(usize::from(header.encoding == Encoding::Ascii));
        if needed > available {
            return Err(parse_error(
                name,
                format!(
                    "{}: the header declares {} `{}` rows of at least {min_row} bytes, but only \
                     {} bytes remain",
                    src.location(),
                    element.count,
                    element.name,
                    src.remaining()
                ),
            ));
        }
        let at_row = |src: &S, row: u64, miss: Miss| {
            let what = match miss {
                Miss::End => "unexpected end of data".to_owned(),
                Miss::Bad(why) => why,
            };
            parse_error(
                name,
                format!(
                    "{}: element `{}` row {row} of {}: {what}",
                    src.location(),
                    element.name,
                    element.count
                ),
            )
        };
        if element.name == "vertex" && !seen_vertex {
            seen_vertex = true;
            mesh.points = read_vertices(src, element, name, min_row, &at_row)?;
        } else if element.name == "face" && !mesh.has_faces {
            mesh.has_faces = true;
            read_faces(src, element, min_row, &mut mesh.triangles, &at_row)?;
        } else if min_row == 0 {
            // Rows without properties occupy no bytes, whatever their count.
        } else if let Some(row_bytes) = element.fixed_row_bytes() {
            let scalars = element.properties.len();
            src.skip_rows(element.count, row_bytes, scalars).map_err(|m| at_row(src, 0, m))?;
        } else {
            for row in 0..element.count {
                for p in &element.properties {
                    skip_property(src, p.kind).map_err(|m| at_row(src, row, m))?;
                }
            }
        }
    }
    if !seen_vertex {
        return Err(parse_error(name, "the header declares no `vertex` element"));
    }
    Ok(mesh)
}

fn skip_property<S: Source>(src: &mut S, kind: Kind) -> Result<(), Miss> {
    match kind {
        Kind::Scalar(ty) => src.skip(ty, 1),
        Kind::List { count, item } => {
            let n = as_index(src.scalar(count)?, "list length")?;
            src.skip(item, u64::from(n))
        }
    }
}

fn read_vertices<S: Source>(
    src: &mut S,
    element: &Element,
    name: &str,
    min_row: usize,
    at_row: &impl Fn(&S, u64, Miss) -> crate::Error,
) -> Result<RawPoints> {
    let slots: Vec<(Kind, Slot)> =
        element.properties.iter().map(|p| (p.kind, slot_of(&p.name))).collect();
    let has = |want: fn(Slot) -> Option<usize>| {
        let mut seen = [false; 3];
        for (kind, slot) in &slots {
            if let (Kind::Scalar(_), Some(i)) = (kind, want(*slot))
                && let Some(s) = seen.get_mut(i)
            {
                *s = true;
            }
        }
        seen == [true; 3]
    };
    let position = |s| match s {
        Slot::Position(i) => Some(i),
        _ => None,
    };
    if !has(position) {
        return Err(parse_error(
            name,
            "the `vertex` element lacks one of the scalar properties x, y, z",
        ));
    }
    let attributes = Attributes {
        normals: has(|s| match s {
            Slot::Normal(i) => Some(i),
            _ => None,
        }),
        colors: has(|s| match s {
            Slot::Color(i) => Some(i),
            _ => None,
        }),
    };
    let mut points =
        RawPoints::with_capacity(prealloc(element.count, src.remaining(), min_row), attributes);
    for row in 0..element.count {
        let mut p = [0f32; 3];
        let mut n = [0f32; 3];
        let mut c = [0u8; 3];
        for &(kind, slot) in &slots {
            match kind {
                Kind::Scalar(ty) => {
                    let v = src.scalar(ty).map_err(|m| at_row(src, row, m))?;
                    // Casts: f64 to f32 rounds (saturating to ±inf, later dropped).
                    match slot {
                        Slot::Position(i) => set(&mut p, i, v as f32),
                        Slot::Normal(i) => set(&mut n, i, v as f32),
                        Slot::Color(i) => set(&mut c, i, color_channel(v, ty.is_float())),
                        Slot::Ignore => {}
                    }
                }
                Kind::List { .. } => skip_property(src, kind).map_err(|m| at_row(src, row, m))?,
            }
        }
        points.push(p, n, c);
    }
    Ok(points)
}

fn set<T>(values: &mut [T; 3], i: usize, v: T) {
    if let Some(slot) = values.get_mut(i) {
        *slot = v;
    }
}

fn read_faces<S: Source>(
    src: &mut S,
    element: &Element,
    min_row: usize,
    triangles: &mut Vec<[u32; 3]>,
    at_row: &impl Fn(&S, u64, Miss) -> crate::Error,
) -> Result<()> {
    let indices = element.properties.iter().position(|p| {
        matches!(p.kind, Kind::List { .. })
            && (p.name == "vertex_indices" || p.name == "vertex_index")
    });
    triangles.reserve(prealloc(element.count, src.remaining(), min_row));
    let mut corners = Vec::new();
    for row in 0..element.count {
        for (k, p) in element.properties.iter().enumerate() {
            match (p.kind, Some(k) == indices) {
                (Kind::List { count, item }, true) => {
                    let n = src
                        .scalar(count)
                        .and_then(|v| as_index(v, "list length"))
                        .map_err(|m| at_row(src, row, m))?;
                    corners.clear();
                    for _ in 0..n {
                        let i = src
                            .scalar(item)
                            .and_then(|v| as_index(v, "vertex index"))
                            .map_err(|m| at_row(src, row, m))?;
                        corners.push(i);
                    }
                    push_fan(triangles, &corners);
                }
                _ => skip_property(src, p.kind).map_err(|m| at_row(src, row, m))?,
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::error::Error;

    fn ascii(body: &str) -> Vec<u8> {
        format!(
            "ply\nformat ascii 1.0\ncomment c\nelement vertex 2\nproperty float x\n\
             property float y\nproperty float z\nend_header\n{body}"
        )
        .into_bytes()
    }

    fn msg(r: Result<RawMesh>) -> String {
        r.map(|_| ()).unwrap_err().to_string()
    }

    /// A binary file with every scalar type, a list inside the vertex element, colours as
    /// uchar, and a trailing element with lists.
    fn binary(big_endian: bool) -> Vec<u8> {
        let order = if big_endian { "big" } else { "little" };
        let mut b = format!(
            "ply\r\nformat binary_{order}_endian 1.0\r\nobj_info x\r\nelement vertex 2\r\n\
             property double x\r\nproperty list uchar int junk\r\nproperty float32 y\r\n\
             property int16 z\r\nproperty uchar red\r\nproperty uint8 green\r\n\
             property uchar blue\r\nproperty float nx\r\nproperty float ny\r\n\
             property float nz\r\nproperty char c\r\nproperty ushort us\r\n\
             property uint u\r\nelement range_grid 3\r\nproperty list uchar int vertex_indices\r\n\
             end_header\r\n"
        )
        .into_bytes();
        let put = |b: &mut Vec<u8>, le: &[u8], be: &[u8]| {
            b.extend_from_slice(if big_endian { be } else { le })
        };
        for (i, x) in [1.5f64, -2.0].into_iter().enumerate() {
            put(&mut b, &x.to_le_bytes(), &x.to_be_bytes());
            b.push(2);
            for v in [7i32, 8] {
                put(&mut b, &v.to_le_bytes(), &v.to_be_bytes());
            }
            let y = 0.25f32 * i as f32;
            put(&mut b, &y.to_le_bytes(), &y.to_be_bytes());
            let z = -3i16;
            put(&mut b, &z.to_le_bytes(), &z.to_be_bytes());
            b.extend_from_slice(&[10, 20, 30]);
            for n in [0f32, 0.0, 1.0] {
                put(&mut b, &n.to_le_bytes(), &n.to_be_bytes());
            }
            b.push(0xff);
            put(&mut b, &9u16.to_le_bytes(), &9u16.to_be_bytes());
            put(&mut b, &9u32.to_le_bytes(), &9u32.to_be_bytes());
        }
        for n in [0u8, 1, 0] {
            b.push(n);
            for _ in 0..n {
                put(&mut b, &5i32.to_le_bytes(), &5i32.to_be_bytes());
            }
        }
        b
    }

    #[test]
    fn reads_ascii_with_crlf_and_trailing_spaces() {
        let text = "ply\r\nformat ascii 1.0\r\nelement vertex 2\r\nproperty float x\r\n\
                    property float y\r\nproperty float z\r\nelement range_grid 3\r\n\
                    property list uchar int vertex_indices\r\nend_header\r\n\
                    1 2 3 \r\n4 5 6 \r\n0\r\n1 1 \r\n0\r\n";
        let m = parse(text.as_bytes(), "m").unwrap();
        assert_eq!(m.points.len(), 2);
        assert_eq!(m.points.positions[1].z, 6.0);
        assert!(!m.has_faces);
    }

    #[test]
    fn reads_binary_in_both_byte_orders_with_every_type() {
        for big in [false, true] {
            let m = parse(&binary(big), "m").unwrap();
            let p = &m.points;
            assert_eq!(p.len(), 2);
            assert_eq!(p.positions[0].coords.as_slice(), &[1.5, 0.0, -3.0]);
            assert_eq!(p.positions[1].coords.as_slice(), &[-2.0, 0.25, -3.0]);
            assert_eq!(p.colors.as_ref().unwrap()[1], [10, 20, 30]);
            assert_eq!(p.normals.as_ref().unwrap()[0].z, 1.0);
        }
    }

    #[test]
    fn reads_faces_and_fan_triangulates() {
        let text = "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\n\
                    property float z\nproperty float confidence\nelement face 2\n\
                    property list uchar int vertex_index\nend_header\n\
                    0 0 0 1\n1 0 0 1\n1 1 0 1\n0 1 0 1\n4 0 1 2 3\n3 0 1 2\n";
        let m = parse(text.as_bytes(), "m").unwrap();
        assert!(m.has_faces);
        assert_eq!(m.triangles, vec![[0, 1, 2], [0, 2, 3], [0, 1, 2]]);
    }

    #[test]
    fn float_colours_scale_from_unit_range() {
        let text = "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\n\
                    property float z\nproperty float red\nproperty float green\n\
                    property float blue\nend_header\n0 0 0 1 0.5 0\n";
        let m = parse(text.as_bytes(), "m").unwrap();
        assert_eq!(m.points.colors.unwrap()[0], [255, 128, 0]);
    }

    #[test]
    fn rejects_wrong_magic_and_empty_input() {
        assert!(msg(parse(b"", "m")).contains("empty file"));
        let e = msg(parse(b"PLX\nformat ascii 1.0\nend_header\n", "m"));
        assert!(e.contains("line 1: not a PLY file"), "{e}");
        let e = msg(parse(&[0xff, 0xfe, b'\n'], "m"));
        assert!(e.contains("not a PLY file"), "{e}");
        let e = msg(parse(b"ply\nformat ascii 1.0\n", "m"));
        assert!(e.contains("without `end_header`"), "{e}");
    }

    #[test]
    fn rejects_unknown_types_and_keywords() {
        let text = "ply\nformat ascii 1.0\nelement vertex 1\nproperty float128 x\nend_header\n";
        let e = msg(parse(text.as_bytes(), "m"));
        assert!(e.contains("line 4: unknown property type `float128`"), "{e}");
        let text = "ply\nformat ascii 1.0\nbogus\nend_header\n";
        assert!(msg(parse(text.as_bytes(), "m")).contains("unknown header keyword"));
        let text = "ply\nformat ascii 2.0\nproperty float x\nend_header\n";
        assert!(msg(parse(text.as_bytes(), "m")).contains("before any `element`"));
        let text = "ply\nformat utf8 1.0\nend_header\n";
        assert!(msg(parse(text.as_bytes(), "m")).contains("unknown format"));
        let text = "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nend_header\n1\n";
        assert!(msg(parse(text.as_bytes(), "m")).contains("lacks one of"));
    }

    #[test]
    fn rejects_truncated_bodies() {
        let e = msg(parse(&ascii("1.5 2.5 3.5\n4 5"), "m"));
        assert!(e.contains("line 10: element `vertex` row 1 of 2: unexpected end"), "{e}");
        let e = msg(parse(&ascii("1 2 3\n4 5"), "m"));
        assert!(e.contains("rows of at least 6 bytes, but only 9 bytes remain"), "{e}");
        let full = binary(false);
        for cut in [1, 5, 40] {
            let e = msg(parse(&full[..full.len() - cut], "m"));
            assert!(e.contains("byte") && e.starts_with("m: "), "{e}");
        }
    }

    #[test]
    fn rejects_huge_counts_before_allocating() {
        let text = "ply\nformat binary_little_endian 1.0\nelement vertex 1000000000000\n\
                    property float x\nproperty float y\nproperty float z\nend_header\n\
                    0123456789ab";
        let e = msg(parse(text.as_bytes(), "m"));
        assert!(e.contains("declares 1000000000000 `vertex` rows"), "{e}");
        let text = "ply\nformat ascii 1.0\nelement vertex 1000000000000\nproperty float x\n\
                    property float y\nproperty float z\nend_header\n1 2 3\n";
        assert!(msg(parse(text.as_bytes(), "m")).contains("only 6 bytes remain"));
        let text = "ply\nformat binary_little_endian 1.0\nelement vertex 18446744073709551615\n\
                    property double x\nproperty double y\nproperty double z\nend_header\n";
        assert!(msg(parse(text.as_bytes(), "m")).contains("overflows"));
        // A list claiming 4 billion items in a tiny body.
        let mut b = b"ply\nformat binary_little_endian 1.0\nelement vertex 1\n\
                      property list uint float junk\nproperty float x\nproperty float y\n\
                      property float z\nend_header\n"
            .to_vec();
        b.extend_from_slice(&u32::MAX.to_le_bytes());
        b.extend_from_slice(&[0; 12]);
        let e = msg(parse(&b, "m"));
        assert!(e.contains("row 0 of 1: unexpected end"), "{e}");
    }

    #[test]
    fn rejects_non_numeric_tokens_with_the_line() {
        let e = msg(parse(&ascii("1 2 3\n4 five 6\n"), "m"));
        assert!(e.contains("line 10") && e.contains("`five`"), "{e}");
        let text = "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n\
                    property float z\nelement face 1\nproperty list uchar int vertex_indices\n\
                    end_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 -2\n";
        assert!(msg(parse(text.as_bytes(), "m")).contains("vertex index -2"));
    }

    #[test]
    fn keeps_non_finite_points_for_the_caller_to_drop() {
        let m = parse(&ascii("nan 2 3\n4 inf 6\n"), "m").unwrap();
        assert_eq!(m.points.len(), 2);
        assert!(m.points.positions[0].x.is_nan());
        let err = m.points.finish("m", crate::Format::Ply).unwrap_err();
        assert!(matches!(err, Error::Parse { .. }));
    }

    #[test]
    fn zero_property_elements_with_huge_counts_cost_nothing() {
        let text = "ply\nformat binary_little_endian 1.0\nelement nothing 1000000000000000\n\
                    element vertex 1\nproperty float x\nproperty float y\nproperty float z\n\
                    end_header\n";
        let mut b = text.as_bytes().to_vec();
        b.extend_from_slice(&[0; 12]);
        assert_eq!(parse(&b, "m").unwrap().points.len(), 1);
    }
}
